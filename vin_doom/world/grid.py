"""The navigation grid: a plan resampled to square cells in map units.

Map frame (shared by geometry, WAD, metadata and env): cell ``(row, col)`` of a
grid with ``rows`` rows covers ``x in [col*cell, (col+1)*cell]`` and
``y in [(rows-1-row)*cell, (rows-row)*cell]``: north is up, so the 3-D map is
the picture seen from above, not its mirror image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from vin_doom.plans.plan import PlanError, PlanMask


def remove_diagonal_contacts(free: np.ndarray) -> np.ndarray:
    """Clear free cells that touch other free cells only through a corner.

    A 2x2 block ``[[F, W], [W, F]]`` would make two wall loops share a vertex
    (a zero-width passage no player fits through); dropping the free cell with
    fewer free 4-neighbours removes the pinch without opening anything new.
    """
    free = free.copy()
    while True:
        a, b = free[:-1, :-1], free[:-1, 1:]
        c, d = free[1:, :-1], free[1:, 1:]
        main = a & d & ~b & ~c  # free on the main diagonal only
        anti = b & c & ~a & ~d
        if not (main.any() or anti.any()):
            return free
        padded = np.pad(free, 1).astype(np.int8)
        degree = padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
        for r, c0 in zip(*np.nonzero(main)):
            if not (free[r, c0] and free[r + 1, c0 + 1]):
                continue
            pick = (r, c0) if degree[r, c0] <= degree[r + 1, c0 + 1] else (r + 1, c0 + 1)
            free[pick] = False
        for r, c0 in zip(*np.nonzero(anti)):
            if not (free[r, c0 + 1] and free[r + 1, c0]):
                continue  # an earlier fix in this pass already opened or closed it
            pick = (r, c0 + 1) if degree[r, c0 + 1] <= degree[r + 1, c0] else (r + 1, c0)
            free[pick] = False


#: Map units per navigation cell: fine enough for 0.8 m doorways at 64 units/m,
#: coarse enough that an apartment is a few hundred cells across.
NAV_CELL_UNITS = 8
#: The Doom player's collision radius in map units.
PLAYER_RADIUS = 16
#: Cells of wall kept around the free space after cropping.
CROP_MARGIN_CELLS = 2
#: A region counts (a cut-off room, a pocket worth a warning) from this many
#: cells: 4096 square units, 1 m² at 64 units/m. Smaller ones are slivers.
MIN_CUT_OFF_CELLS = 64
#: Wall islands smaller than this (cells, i.e. about 0.5 m x 0.5 m at 64 units/m)
#: standing free inside a room are leftovers of text or symbols, not pillars.
MAX_SPECK_CELLS = 16
#: Largest grid we build (Doom vertex coordinates are 16-bit).
MAX_GRID_CELLS_SIDE = 4000


@dataclass(frozen=True)
class NavGrid:
    """Navigable cells of a scene in the map frame described in this module's docstring.

    ``px_per_cell`` and ``origin_px`` map cells back onto the source plan:
    cell ``(r, c)`` covers plan pixels rows ``origin_px[0] + r*px_per_cell`` ..
    ``+ (r+1)*px_per_cell`` (likewise columns).
    """

    free: np.ndarray
    cell: int = NAV_CELL_UNITS
    px_per_cell: float = 1.0
    origin_px: tuple[int, int] = (0, 0)

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape

    def cell_centre(self, row: float, col: float) -> tuple[float, float]:
        """Map (x, y) of the centre of cell (row, col)."""
        rows = self.free.shape[0]
        return ((col + 0.5) * self.cell, (rows - row - 0.5) * self.cell)

    def cell_at(self, x: float, y: float) -> tuple[int, int]:
        """The (row, col) of the cell containing map point (x, y)."""
        rows = self.free.shape[0]
        return (math.floor(rows - y / self.cell), math.floor(x / self.cell))

    def plan_px_to_cell(self, row_px: float, col_px: float) -> tuple[int, int]:
        return (
            int(np.floor((row_px - self.origin_px[0]) / self.px_per_cell)),
            int(np.floor((col_px - self.origin_px[1]) / self.px_per_cell)),
        )

    def to_plan_pixels(self, shape: tuple[int, int]) -> np.ndarray:
        """The navigable cells drawn back onto the source plan's pixel grid."""
        rows = np.floor((np.arange(shape[0]) - self.origin_px[0]) / self.px_per_cell).astype(int)
        cols = np.floor((np.arange(shape[1]) - self.origin_px[1]) / self.px_per_cell).astype(int)
        row_ok = (rows >= 0) & (rows < self.free.shape[0])
        col_ok = (cols >= 0) & (cols < self.free.shape[1])
        picked = self.free[np.clip(rows, 0, self.free.shape[0] - 1)][
            :, np.clip(cols, 0, self.free.shape[1] - 1)
        ]
        return picked & row_ok[:, None] & col_ok[None, :]

    def clearance(self) -> np.ndarray:
        """Distance in map units from each free cell's centre to the nearest wall edge."""
        padded = np.pad(self.free, 1)
        distance = ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * self.cell
        return np.where(self.free, distance - self.cell / 2, 0.0)

    def box_clearance(self) -> np.ndarray:
        """Chessboard distance (map units) from each cell's centre to the nearest wall edge.

        Doom collides the player as an axis-aligned square, not a disc: near a
        wall corner it needs more room diagonally than its radius.
        """
        padded = np.pad(self.free, 1)
        cells = ndimage.distance_transform_cdt(padded, metric="chessboard")[1:-1, 1:-1]
        return np.where(self.free, (cells - 0.5) * self.cell, 0.0)

    def reachable(self, radius: float = PLAYER_RADIUS) -> np.ndarray:
        """Cells where the centre of a square body of this half-width fits, touching no wall."""
        return self.box_clearance() >= radius


def resample(free: np.ndarray, px_per_cell: float) -> np.ndarray:
    """Area-average a pixel mask onto cells of ``px_per_cell`` pixels; free if >= half free."""
    if px_per_cell == 1:
        return free.copy()
    height, width = free.shape
    rows, cols = int(np.ceil(height / px_per_cell)), int(np.ceil(width / px_per_cell))
    row_edges = np.minimum(np.round(np.arange(rows + 1) * px_per_cell).astype(int), height)
    col_edges = np.minimum(np.round(np.arange(cols + 1) * px_per_cell).astype(int), width)
    integral = np.zeros((height + 1, width + 1), dtype=np.int64)
    integral[1:, 1:] = np.cumsum(np.cumsum(free, axis=0), axis=1)
    r0, r1 = row_edges[:-1, None], row_edges[1:, None]
    c0, c1 = col_edges[None, :-1], col_edges[None, 1:]
    count = integral[r1, c1] - integral[r0, c1] - integral[r1, c0] + integral[r0, c0]
    area = np.maximum((r1 - r0) * (c1 - c0), 1)
    return count * 2 >= area


def fill_specks(free: np.ndarray, max_cells: int = MAX_SPECK_CELLS) -> np.ndarray:
    """Turn small (4-connected) wall islands that touch no other wall into floor."""
    # Imported here: the envs import this module but only the build fills specks.
    from skimage.morphology import remove_small_holes

    return remove_small_holes(free, max_size=max_cells)


def largest_component(free: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """The largest 4-connected free region and the sizes (cells) of the others."""
    labels, count = ndimage.label(free)
    if count == 0:
        return free.copy(), []
    sizes = np.bincount(labels.ravel())[1:]
    keep = int(np.argmax(sizes)) + 1
    others = sorted((int(s) for i, s in enumerate(sizes, start=1) if i != keep), reverse=True)
    return labels == keep, others


def grid_from_mask(
    mask: PlanMask,
    *,
    cell: int = NAV_CELL_UNITS,
    player_radius: float = PLAYER_RADIUS,
) -> tuple[NavGrid, list[str]]:
    """Resample a plan mask to navigation cells and keep the scene's one connected region.

    Returns the grid and warnings (dropped pockets). Raises `PlanError` when nothing
    navigable is left or a doorway is too narrow for the player to pass.
    """
    px_per_cell = cell / mask.units_per_px
    if not px_per_cell > 0:
        raise PlanError("invalid scale")
    free = resample(mask.free, px_per_cell)
    if max(free.shape) > MAX_GRID_CELLS_SIDE:
        raise PlanError(
            f"plan is {free.shape[1] * cell} x {free.shape[0] * cell} map units; at most "
            f"{MAX_GRID_CELLS_SIDE * cell} per side fits a Doom map (give a smaller scale)"
        )
    free = remove_diagonal_contacts(fill_specks(free))
    free, pockets = largest_component(free)
    if not free.any():
        raise PlanError("no navigable space at this scale")
    warnings = []
    pockets = [size for size in pockets if size >= MIN_CUT_OFF_CELLS]  # others are slivers
    if pockets:
        warnings.append(
            f"dropped {len(pockets)} disconnected pocket(s) of "
            f"{', '.join(_describe_area(size * cell**2, mask) for size in pockets)}; "
            "the scene is the largest connected region"
        )
    rows, cols = np.nonzero(free)
    r0, c0 = int(rows.min()), int(cols.min())  # in the padded array: the margin's start
    margin = CROP_MARGIN_CELLS
    free = np.pad(free, margin)[
        r0 : int(rows.max()) + 1 + 2 * margin, c0 : int(cols.max()) + 1 + 2 * margin
    ]
    origin = (round((r0 - margin) * px_per_cell), round((c0 - margin) * px_per_cell))
    grid = NavGrid(free=free, cell=cell, px_per_cell=px_per_cell, origin_px=origin)
    _check_passable(grid, player_radius)
    return grid, warnings


def _describe_area(square_units: float, mask: PlanMask) -> str:
    if mask.px_per_m:
        units_per_m = mask.px_per_m * mask.units_per_px
        return f"{square_units / units_per_m**2:.1f} m²"
    return f"{square_units:.0f} square map units"


def _check_passable(grid: NavGrid, player_radius: float) -> None:
    """Every room must be reachable by the player, not just connected by a crack."""
    reachable = grid.reachable(player_radius)
    if not reachable.any():
        raise PlanError(
            f"no place is wide enough for the player ({2 * player_radius:.0f} map units); "
            "the plan's scale is too small"
        )
    _, others = largest_component(reachable)
    cut_off = [size for size in others if size >= MIN_CUT_OFF_CELLS]
    if cut_off:
        area = sum(cut_off) * grid.cell**2
        raise PlanError(
            f"a doorway is narrower than the player ({2 * player_radius:.0f} map units): "
            f"{len(cut_off)} region(s) of {area} square units cannot be reached"
        )


def geodesic_distance(
    reachable: np.ndarray,
    source: tuple[int, int],
    cell: float,
    *,
    costs: np.ndarray | None = None,
) -> np.ndarray:
    """Shortest-path length (map units, 8-connected) from ``source`` over reachable cells.

    ``costs`` (per cell, default 1) weights the path, e.g. to keep it off walls.
    Unreachable cells are ``inf``.
    """
    from skimage.graph import MCP_Geometric

    if costs is None:
        costs = np.where(reachable, 1.0, np.inf)
    distance, _ = MCP_Geometric(costs).find_costs([source])
    return np.where(reachable, distance * cell, np.inf)

"""The paper's ASCII mazes ('X' = wall, ' ' = free) as a `PlanMask`.

The authors' generator drew each wall as a zero-thickness line joining the
centres of two 4-adjacent 'X' cells of a 96-unit grid. We keep that geometry
(same cell size, walls on the same lines) but give walls a small thickness so
the navigable area is a raster mask like any other plan. The release's grids
are hand-typed and ragged; `parse_ascii_grid` copes with what is there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vin_doom.plans.plan import PlanError, PlanMask

#: Map units per grid cell in the authors' maps.
GRID_CELL_UNITS = 96
#: Resolution of the synthesised mask; 8 divides 96 and the 48-unit cell centre.
MASK_UNITS_PER_PX = 8
#: Our walls are 16 units thick, centred on the authors' zero-thickness lines.
WALL_HALF_THICKNESS_UNITS = 8
WALL_CHARS = frozenset("X#")
GOAL_CHARS = frozenset("G")
FREE_CHARS = frozenset(" .") | GOAL_CHARS
MAX_GRID_SIDE = 200


def parse_ascii_grid(text: str) -> tuple[np.ndarray, tuple[int, int] | None, list[str]]:
    """Parse grid text into (wall[row, col], goal cell or None, warnings).

    Handles ragged rows (short rows are padded with free cells, trailing blanks
    dropped) and the spaced 'X X X' style of four_3 (every other column blank
    in every row), which is collapsed to one character per cell.
    """
    warnings: list[str] = []
    lines = [line.rstrip("\r\n") for line in text.splitlines()]
    while lines and not lines[-1].strip():
        lines.pop()
    while lines and not lines[0].strip():
        lines.pop(0)
    if not lines:
        raise PlanError("empty grid")
    bad = sorted({ch for line in lines for ch in line} - WALL_CHARS - FREE_CHARS)
    if bad:
        raise PlanError(
            f"unexpected character(s) {''.join(bad)!r} (use 'X' wall, ' ' free, 'G' goal)"
        )
    lines = [line.rstrip() for line in lines]
    if _is_spaced(lines):
        lines = [line[::2] for line in lines]
        warnings.append("spaced 'X X X' layout collapsed to one character per cell")
    width = max(len(line) for line in lines)
    if len({len(line) for line in lines}) > 1:
        warnings.append(f"ragged rows padded to {width} columns")
    if len(lines) > MAX_GRID_SIDE or width > MAX_GRID_SIDE:
        raise PlanError(
            f"grid of {len(lines)}x{width} cells exceeds {MAX_GRID_SIDE}x{MAX_GRID_SIDE}"
        )
    rows = [line.ljust(width) for line in lines]
    cells = np.array([list(row) for row in rows])
    wall = np.isin(cells, list(WALL_CHARS))
    goals = np.argwhere(np.isin(cells, list(GOAL_CHARS)))
    if len(goals) > 1:
        raise PlanError(f"{len(goals)} goal markers 'G'; expected at most one")
    goal = (int(goals[0][0]), int(goals[0][1])) if len(goals) else None
    return wall, goal, warnings


def _is_spaced(lines: list[str]) -> bool:
    """True when every odd column of every row is blank (and there is content)."""
    odd = [line[1::2] for line in lines]
    return all(not chunk.strip() for chunk in odd) and max(len(line) for line in lines) > 1


def wall_lines_mask(wall: np.ndarray) -> np.ndarray:
    """Rasterise walls as thick lines between centres of 4-adjacent wall cells.

    Returns ``blocked[y_px, x_px]`` at `MASK_UNITS_PER_PX`, one extra grid cell
    of margin on every side so the outside of the outer wall is connected.
    """
    rows, cols = wall.shape
    px_per_cell = GRID_CELL_UNITS // MASK_UNITS_PER_PX
    half = WALL_HALF_THICKNESS_UNITS // MASK_UNITS_PER_PX
    centre = px_per_cell // 2
    blocked = np.zeros(((rows + 2) * px_per_cell, (cols + 2) * px_per_cell), dtype=bool)
    padded = np.pad(wall, 1)

    def centre_px(index: np.ndarray) -> np.ndarray:
        return index * px_per_cell + centre

    # Horizontal wall lines: cell (r, c) and (r, c+1) both walls.
    for r, c in np.argwhere(padded[:, :-1] & padded[:, 1:]):
        y, x0, x1 = centre_px(r), centre_px(c), centre_px(c + 1)
        blocked[y - half : y + half, x0 - half : x1 + half] = True
    for r, c in np.argwhere(padded[:-1, :] & padded[1:, :]):
        x, y0, y1 = centre_px(c), centre_px(r), centre_px(r + 1)
        blocked[y0 - half : y1 + half, x - half : x + half] = True
    return blocked


def ascii_to_mask(text: str) -> PlanMask:
    """Convert grid text into a `PlanMask`; outside the outer wall is not free."""
    from scipy import ndimage

    wall, goal, warnings = parse_ascii_grid(text)
    if not wall.any():
        raise PlanError("grid has no wall cells")
    blocked = wall_lines_mask(wall)
    labels, _ = ndimage.label(~blocked)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    free = ~blocked & ~np.isin(labels, border[border > 0])
    # A block of 2x2 or more 'X' cells encloses empty squares between its wall
    # lines; they are solid wall in the plan, not pockets of floor.
    px_per_cell = GRID_CELL_UNITS // MASK_UNITS_PER_PX
    free_cell_px = np.kron(np.pad(~wall, 1), np.ones((px_per_cell, px_per_cell), dtype=bool))
    labels, _ = ndimage.label(free)
    floor_labels = np.unique(labels[free & free_cell_px])
    free &= np.isin(labels, floor_labels[floor_labels > 0])
    if not free.any():
        raise PlanError("no enclosed free space: the walls do not close any room")
    goal_px = None
    if goal is not None:
        row, col = ((g + 1) * px_per_cell + px_per_cell / 2 for g in goal)
        goal_px = (row, col)
    return PlanMask(
        free=free,
        units_per_px=float(MASK_UNITS_PER_PX),
        px_per_m=None,
        goal_px=goal_px,
        warnings=tuple(warnings),
    )


def load_ascii_plan(path: Path) -> PlanMask:
    """Read a grid file; undecodable bytes are a `PlanError`, not a crash."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise PlanError(f"not a text grid ({error.reason} at byte {error.start})") from None
    except OSError as error:
        raise PlanError(f"cannot read: {error.strerror}") from None
    return ascii_to_mask(text)

"""Wall linedefs of a one-sector Doom map, traced from the navigation grid.

The grid (see `vin_doom.world.grid` for the map frame) says which cells are floor.
The map has a single sector, so every wall is a one-sided linedef whose front
side faces the floor; that is all the WAD writer needs. This module turns the
boolean grid into closed loops of integer vertices with the floor on the right
of every directed edge, merges straight runs into one line, optionally
straightens slanted staircases, and validates the result the way the engine
would choke on it (crossings, shared vertices, degenerate edges).

Pure geometry: numpy only, no vizdoom/omgifol/gymnasium.

Internally loops are traced in *grid units* (one unit per cell, vertex ``(X, Y)``
is the corner ``x = X*cell, y = Y*cell`` of the map frame) so that every test is
exact integer arithmetic; they are scaled to map units only on the way out.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np

Point = tuple[int, int]
Loop = tuple[Point, ...]

#: Doom stores vertex coordinates as signed 16-bit integers.
DOOM_COORD_MIN = -(2**15)
DOOM_COORD_MAX = 2**15 - 1

#: Default Douglas-Peucker tolerance in cells. A 45-degree staircase of unit
#: steps deviates 1/sqrt(2) ~ 0.707 cells from its chord, so 0.75 straightens it,
#: while a genuine one-cell jog (deviation >= 1 cell) is kept.
DEFAULT_SIMPLIFY_TOLERANCE = 0.75

#: A chord must replace at least this many corners. A lone unit step (one corner
#: between two vertices one cell away) is a notch or a pillar's corner rather
#: than a slanted wall; chamfering it would only shave half a cell off a doorway.
_MIN_REPLACED_CORNERS = 2

#: Candidate segment pairs tested per numpy batch: bounds peak memory when a map
#: has many long walls whose bounding boxes overlap everything.
_PAIR_BATCH = 1 << 20

#: Above this many (bounding-box cells x path vertices) the flip test of a
#: chord switches from plain Python to numpy, whose per-call overhead only pays
#: off for long slopes.
_PYTHON_FLIP_WORK = 4096

#: A rectilinear loop has at least this many corners; one that has no more cannot
#: lose the `_MIN_REPLACED_CORNERS` a chord needs and still be a polygon.
_RECTANGLE_CORNERS = 4

# Direction codes of unit boundary edges (any four distinct values would do).
_EAST, _WEST, _NORTH, _SOUTH = 0, 1, 2, 3
_NO_EDGE = -1


class GeometryError(ValueError):
    """Loops that would not make a valid Doom map. ``str(error)`` names the defect."""


# --------------------------------------------------------------------------- public API


def wall_loops(
    free: np.ndarray,
    cell: int,
    *,
    simplify_tolerance: float = DEFAULT_SIMPLIFY_TOLERANCE,
) -> list[Loop]:
    """Closed wall loops (map units) bounding the free cells of ``free``.

    One loop per boundary component, outer boundaries clockwise and holes
    counter-clockwise (y up), i.e. the floor is on the right of every edge,
    which is where Doom expects a one-sided linedef's front side. Cells outside
    the array count as wall. Vertices are listed without repeating the first;
    straight runs are one edge. With ``simplify_tolerance > 0`` staircases that
    deviate at most ``simplify_tolerance * cell`` from a straight chord become
    that chord, as long as no cell centre changes side and the loop set stays
    valid; a loop for which that fails keeps its rectilinear form.

    Raises ValueError for diagonal-only contacts (clean with
    `vin_doom.world.grid.remove_diagonal_contacts`) or a map too large for Doom.
    """
    free = np.asarray(free)
    if free.ndim != 2 or free.dtype != bool:
        raise ValueError("free must be a 2-D bool array")
    if isinstance(cell, bool) or not isinstance(cell, (int, np.integer)) or cell <= 0:
        raise ValueError(f"cell must be a positive integer, got {cell!r}")
    if not (math.isfinite(simplify_tolerance) and simplify_tolerance >= 0):
        raise ValueError(f"simplify_tolerance must be finite and >= 0, got {simplify_tolerance}")
    cell = int(cell)
    rows, cols = free.shape
    if max(rows, cols) * cell > DOOM_COORD_MAX:
        raise GeometryError(
            f"a {rows}x{cols} grid at {cell} units per cell exceeds Doom's coordinate "
            f"range ({DOOM_COORD_MAX})"
        )
    _check_diagonal_contacts(free)

    rect = _trace_corner_loops(free)
    if simplify_tolerance == 0:
        return [_as_loop(pts * cell) for pts in rect]

    final = []
    simplified: set[int] = set()
    for k, pts in enumerate(rect):
        simple = _simplify_loop(pts, simplify_tolerance)
        if len(simple) == len(pts):
            final.append(pts)
        elif len(simple) >= 3 and np.sign(_area2(simple)) == np.sign(_area2(pts)):
            final.append(simple)
            simplified.add(k)
        else:
            final.append(pts)
    # Simplification is local; only the whole set can tell whether a chord now
    # crosses a neighbouring loop. Revert offenders until the set is clean.
    while simplified:
        bad: set[int] = set()
        for owners, _message in _defects(final):
            bad.update(owners)
        bad &= simplified
        if not bad:
            break
        for k in bad:
            final[k] = rect[k]
        simplified -= bad
    return [_as_loop(pts * cell) for pts in final]


def validate_loops(loops: Sequence[Loop]) -> None:
    """Raise `GeometryError` naming the first defect that would break the map.

    Checks, per loop: at least 3 vertices, integer coordinates within Doom's
    int16 range, no zero-length edge, no two consecutive collinear edges, no
    repeated vertex, non-zero area; and over all loops: no two edges that cross,
    overlap or touch, except consecutive edges of one loop at their shared
    vertex. Orientation is not checked (a single loop of either sign is a valid
    polygon); `wall_loops` guarantees it.
    """
    arrays = []
    for k, loop in enumerate(loops):
        arr = np.asarray(loop)
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
            raise GeometryError(f"loop {k} is not a sequence of (x, y) points")
        integral = np.issubdtype(arr.dtype, np.integer) or (
            np.issubdtype(arr.dtype, np.number) and bool(np.all(arr == np.round(arr)))
        )
        if not integral:
            raise GeometryError(f"loop {k} has non-integer coordinates")
        arrays.append(arr.astype(np.int64))
    defects = _defects(arrays)
    if defects:
        raise GeometryError(defects[0][1])


def point_in_free_region(loops: Sequence[Loop], x: float, y: float) -> bool:
    """Whether ``(x, y)`` is inside the region bounded by ``loops`` (even-odd rule).

    Even-odd needs no orientation, so it also works for hand-made loops in tests.
    Points exactly on an edge may go either way.
    """
    if not loops:
        return False
    starts = np.concatenate([np.asarray(loop, dtype=np.float64) for loop in loops])
    ends = np.concatenate([np.roll(np.asarray(loop, dtype=np.float64), -1, 0) for loop in loops])
    ax, ay = starts[:, 0], starts[:, 1]
    bx, by = ends[:, 0], ends[:, 1]
    straddle = (ay > y) != (by > y)
    dy = np.where(straddle, by - ay, 1.0)
    x_cross = ax + (y - ay) * (bx - ax) / dy
    return bool(np.count_nonzero(straddle & (x < x_cross)) % 2)


def signed_area(loop: Loop) -> float:
    """Shoelace area in map units squared: negative for clockwise (y up)."""
    return _area2(np.asarray(loop, dtype=np.int64)) / 2


# --------------------------------------------------------------------------- tracing


def _check_diagonal_contacts(free: np.ndarray) -> None:
    """Refuse 2x2 blocks whose free (or wall) cells meet only at a corner.

    Such a vertex would carry two wall loops at once (a zero-width passage);
    padding cannot create one, so the raw array is enough to look at.
    """
    a, b = free[:-1, :-1], free[:-1, 1:]
    c, d = free[1:, :-1], free[1:, 1:]
    pinch = (a & d & ~b & ~c) | (b & c & ~a & ~d)
    if pinch.any():
        r, c0 = np.argwhere(pinch)[0]
        raise ValueError(
            f"free cells touch only diagonally in the 2x2 block at row {r}, col {c0}; "
            "clean the grid with vin_doom.world.grid.remove_diagonal_contacts first"
        )


def _trace_corner_loops(free: np.ndarray) -> list[np.ndarray]:
    """Rectilinear boundary loops in grid units, corners only, floor on the right.

    Unit edges between a free and a wall cell are found with array slicing and
    directed so the free cell is on the right. Without diagonal contacts every
    grid vertex has at most one outgoing edge, so "next vertex" is a plain array;
    pointer doubling skips the straight runs, and only the corners are walked
    in Python. Each loop starts at its lowest (then leftmost) corner.
    """
    rows, cols = free.shape
    width = cols + 1  # vertices per grid line; vertex id = Y * width + X
    padded = np.pad(free, 1)
    above, below = padded[:-1, 1:-1], padded[1:, 1:-1]  # line i is y = rows - i
    left, right = padded[1:-1, :-1], padded[1:-1, 1:]  # line j is x = j

    starts, ends, dirs = [], [], []

    def add(start: np.ndarray, step: int, code: int) -> None:
        starts.append(start)
        ends.append(start + step)
        dirs.append(np.full(start.shape, code, dtype=np.int8))

    line, col = np.nonzero(below & ~above)  # floor to the south: run east
    add((rows - line) * width + col, 1, _EAST)
    line, col = np.nonzero(above & ~below)  # floor to the north: run west
    add((rows - line) * width + col + 1, -1, _WEST)
    row, x = np.nonzero(right & ~left)  # floor to the east: run north
    add((rows - 1 - row) * width + x, width, _NORTH)
    row, x = np.nonzero(left & ~right)  # floor to the west: run south
    add((rows - row) * width + x, -width, _SOUTH)

    start = np.concatenate(starts)
    if start.size == 0:
        return []
    end = np.concatenate(ends)
    code = np.concatenate(dirs)
    n_vertices = (rows + 1) * width
    nxt = np.full(n_vertices, _NO_EDGE, dtype=np.int64)
    out_dir = np.full(n_vertices, _NO_EDGE, dtype=np.int8)
    in_dir = np.full(n_vertices, _NO_EDGE, dtype=np.int8)
    nxt[start] = end
    out_dir[start] = code
    in_dir[end] = code
    is_corner = np.zeros(n_vertices, dtype=bool)
    is_corner[start] = in_dir[start] != out_dir[start]

    jump = nxt.copy()  # invariant: jump[v] lies between v and the corner after v
    pending = start[~is_corner[jump[start]]]
    while pending.size:
        jump[pending] = jump[jump[pending]]
        pending = pending[~is_corner[jump[pending]]]

    corners = np.flatnonzero(is_corner)
    succ = np.searchsorted(corners, jump[corners]).tolist()
    seen = bytearray(len(corners))
    xy = np.stack([corners % width, corners // width], axis=1)
    loops = []
    for first in range(len(corners)):
        if seen[first]:
            continue
        members = []
        cur = first
        while not seen[cur]:
            seen[cur] = 1
            members.append(cur)
            cur = succ[cur]
        loops.append(xy[members])
    return loops


def _as_loop(pts: np.ndarray) -> Loop:
    return tuple((int(x), int(y)) for x, y in pts.tolist())


def _area2(pts: np.ndarray) -> int:
    """Twice the signed (shoelace) area; exact for integer vertices."""
    x, y = pts[:, 0], pts[:, 1]
    return int(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


# --------------------------------------------------------------------------- simplification


def _simplify_loop(pts: np.ndarray, tol: float) -> np.ndarray:
    """Douglas-Peucker on one closed rectilinear loop, keeping original vertices.

    A chord replaces a run of corners only if every corner is within ``tol``
    cells of it, it replaces at least `_MIN_REPLACED_CORNERS`, and no cell
    centre ends up on the other side (`_chord_flips_cell`). Corners whose legs
    are both longer than ``2*sqrt(2)*tol`` can never be within ``tol`` of a chord
    together with their neighbours (the triangle they span is too wide), so they
    are pinned up front and DP only runs on the chains between them, which both
    saves time and keeps room corners as they are.

    The chains are short Python lists: per-chord numpy calls would cost more
    in overhead than the arithmetic they do.
    """
    n = len(pts)
    if n <= _RECTANGLE_CORNERS:  # dropping 2 corners would leave no polygon
        return pts
    legs_out = np.abs(np.diff(pts, axis=0, append=pts[:1])).sum(1)
    legs_in = np.concatenate([legs_out[-1:], legs_out[:-1]])
    pin_length = 2 * math.sqrt(2) * tol
    pinned = (legs_in > pin_length) & (legs_out > pin_length)
    keep = pinned.tolist()
    anchors = np.flatnonzero(pinned).tolist()
    if not anchors:
        far = int(np.argmax(((pts - pts[0]) ** 2).sum(1)))
        anchors = [0, far]
        keep[0] = keep[far] = True
    ring = [tuple(p) for p in pts.tolist()] * 2  # ring[i:j+1] is the path i..j, j < i + n
    for i, j in zip(anchors, [*anchors[1:], anchors[0] + n]):
        _douglas_peucker(ring, i, j, tol, keep)
    _merge_split_points(ring, tol, keep, pinned.tolist())
    return pts[np.array(keep)]


def _douglas_peucker(ring: list[Point], i: int, j: int, tol: float, keep: list[bool]) -> None:
    """Mark in ``keep`` (indices mod n) the vertices DP keeps strictly inside i..j."""
    n = len(keep)
    stack = [(i, j)]
    while stack:
        i, j = stack.pop()
        if j - i - 1 < _MIN_REPLACED_CORNERS:
            for m in range(i + 1, j):
                keep[m % n] = True
            continue
        m, dev = _farthest(ring, i, j)
        if dev <= tol and not _chord_flips_cell(ring[i : j + 1], tol):
            continue
        keep[m % n] = True
        stack.append((i, m))
        stack.append((m, j))


def _merge_split_points(
    ring: list[Point], tol: float, keep: list[bool], pinned: list[bool]
) -> None:
    """Drop kept vertices whose two chords can become one.

    DP splits at the farthest vertex from an arbitrary chord (the start anchors,
    or a lone pinned corner whose chord has zero length), which can land in the
    middle of a slope; such a vertex passes the same acceptance test as any
    chord once its kept neighbours are joined. This also removes a split point
    that ended up exactly collinear with its neighbours. A linked list over the
    kept vertices keeps this linear in their number.
    """
    n = len(keep)
    kept = [v for v in range(n) if keep[v]]
    count = len(kept)
    before = {v: kept[k - 1] for k, v in enumerate(kept)}
    after = {v: kept[(k + 1) % count] for k, v in enumerate(kept)}
    changed = True
    while changed and count > 3:
        changed = False
        for v in kept:
            if not keep[v] or pinned[v] or count <= 3:
                continue
            i = before[v]
            j = i + (after[v] - i) % n
            if j - i - 1 < _MIN_REPLACED_CORNERS or _farthest(ring, i, j)[1] > tol:
                continue
            if _chord_flips_cell(ring[i : j + 1], tol):
                continue
            keep[v] = False
            count -= 1
            after[before[v]] = after[v]
            before[after[v]] = before[v]
            changed = True


def _farthest(ring: list[Point], i: int, j: int) -> tuple[int, float]:
    """Index in (i, j) of the vertex farthest from segment ring[i]-ring[j], and its distance."""
    ax, ay = ring[i]
    dx, dy = ring[j][0] - ax, ring[j][1] - ay
    length2 = dx * dx + dy * dy
    best, arg = -1.0, i + 1
    for m in range(i + 1, j):
        px, py = ring[m][0] - ax, ring[m][1] - ay
        dot = px * dx + py * dy
        if dot <= 0 or not length2:
            d2 = px * px + py * py
        elif dot >= length2:
            d2 = (px - dx) ** 2 + (py - dy) ** 2
        else:
            off = px * dy - py * dx  # exact integer cross product
            d2 = off * off / length2
        if d2 > best:
            best, arg = d2, m
    return arg, math.sqrt(best)


def _chord_flips_cell(path: list[Point], tol: float) -> bool:
    """Whether replacing ``path`` by its chord moves some cell centre across the wall.

    The path plus the chord back to its start bounds the area that changes side;
    a cell centre strictly inside it (even-odd) would turn floor into wall or
    wall into floor. Centres exactly on the chord (every one along a 45-degree
    staircase) stay put. That area lies within ``tol`` of the chord, which
    prefilters the candidates. Exact: coordinates are doubled so centres are odd
    integers and vertices even ones. Small paths (the usual case) are tested in
    plain Python, large ones with numpy; both compute the same thing.
    """
    xs = [p[0] for p in path]
    ys = [p[1] for p in path]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    if x1 == x0 or y1 == y0:
        return False
    if (x1 - x0) * (y1 - y0) * len(path) > _PYTHON_FLIP_WORK:
        return _chord_flips_cell_np(np.array(path, dtype=np.int64), tol)
    poly = [(2 * x, 2 * y) for x, y in path]
    ax, ay = poly[0]
    bx, by = poly[-1]
    dx, dy = bx - ax, by - ay
    limit = 2 * tol * math.hypot(dx, dy)  # |side| / |d| is the doubled distance
    edges = list(zip(poly, poly[1:] + poly[:1]))  # the last edge is the chord back to a
    for cx in range(2 * x0 + 1, 2 * x1, 2):
        for cy in range(2 * y0 + 1, 2 * y1, 2):
            side = dx * (cy - ay) - dy * (cx - ax)
            if abs(side) > limit:
                continue
            if (
                side == 0
                and (cx - ax) * dx + (cy - ay) * dy >= 0 >= (cx - bx) * dx + (cy - by) * dy
            ):
                continue  # on the chord
            inside = False
            for (ex, ey), (fx, fy) in edges:
                if (ey > cy) != (fy > cy):
                    t = (cx - ex) * (fy - ey) - (cy - ey) * (fx - ex)
                    if t * (fy - ey) < 0:
                        inside = not inside
            if inside:
                return True
    return False


def _chord_flips_cell_np(path: np.ndarray, tol: float) -> bool:
    """`_chord_flips_cell` vectorised, for long slopes."""
    lo = path.min(0)
    hi = path.max(0)
    xs = np.arange(lo[0], hi[0]) * 2 + 1
    ys = np.arange(lo[1], hi[1]) * 2 + 1
    if xs.size == 0 or ys.size == 0:
        return False
    px, py = (g.ravel() for g in np.meshgrid(xs, ys))
    poly = path * 2
    a, b = poly[0], poly[-1]
    d = b - a
    side = d[0] * (py - a[1]) - d[1] * (px - a[0])
    near = np.abs(side) <= 2 * tol * math.hypot(d[0], d[1])
    on_chord = (side == 0) & ((px - a[0]) * d[0] + (py - a[1]) * d[1] >= 0)
    on_chord &= (px - b[0]) * d[0] + (py - b[1]) * d[1] <= 0
    cand = near & ~on_chord
    if not cand.any():
        return False
    px, py = px[cand][:, None], py[cand][:, None]
    ax, ay = poly[:, 0], poly[:, 1]
    bx, by = np.roll(ax, -1), np.roll(ay, -1)
    straddle = (ay > py) != (by > py)
    t = (px - ax) * (by - ay) - (py - ay) * (bx - ax)
    crossings = np.count_nonzero(straddle & (t * (by - ay) < 0), axis=1)
    return bool((crossings % 2).any())


# --------------------------------------------------------------------------- validation


def _defects(loops: Sequence[np.ndarray]) -> list[tuple[tuple[int, ...], str]]:
    """Every defect as (indices of the loops at fault, message), loop defects first.

    A loop with zero area always also touches itself (a simple polygon cannot
    have zero area), and the contact names the more useful culprit, so zero
    area is only reported for loops whose contacts came out clean.
    """
    local, flat = _local_defects(loops)
    found: list[tuple[tuple[int, ...], str]] = [((k,), local[k]) for k in sorted(local)]
    sound = [k for k in range(len(loops)) if k not in local]
    contacts = _contact_defects(loops, sound)
    found.extend(contacts)
    touched = {k for owners, _ in contacts for k in owners}
    found.extend(((k,), f"loop {k} has zero area") for k in flat if k not in touched)
    return found


def _local_defects(loops: Sequence[np.ndarray]) -> tuple[dict[int, str], list[int]]:
    """The first defect of each loop broken on its own, and the sound loops of zero area.

    Vectorised over all loops at once: maps can have thousands of small loops.
    """
    found: dict[int, str] = {}
    sizes = np.array([len(p) for p in loops], dtype=np.int64)
    for k in np.flatnonzero(sizes < 3).tolist():
        found[k] = f"loop {k} has {sizes[k]} vertices; a polygon needs at least 3"
    which = np.flatnonzero(sizes >= 3)
    if which.size == 0:
        return found, []
    pts = np.concatenate([loops[k] for k in which.tolist()])
    size = sizes[which]
    offset = np.cumsum(size) - size
    owner = np.repeat(which, size)
    index = np.arange(len(pts)) - np.repeat(offset, size)  # position within its loop
    nxt = np.arange(1, len(pts) + 1)
    nxt[offset + size - 1] = offset
    prv = np.arange(-1, len(pts) - 1)
    prv[offset] = offset + size - 1

    def report(rows: np.ndarray, describe: Callable[[int, int, Point], str]) -> None:
        for r in rows.tolist():
            k = int(owner[r])
            if k not in found:
                found[k] = describe(k, int(index[r]), tuple(pts[r].tolist()))

    report(
        np.flatnonzero(((pts < DOOM_COORD_MIN) | (pts > DOOM_COORD_MAX)).any(1)),
        lambda k, i, p: f"loop {k} vertex {i} {p} is outside Doom's int16 range",
    )
    d = pts[nxt] - pts
    report(
        np.flatnonzero((d == 0).all(1)),
        lambda k, i, p: f"loop {k} edge {i} at {p} has zero length",
    )
    d_in = d[prv]
    cross = d_in[:, 0] * d[:, 1] - d_in[:, 1] * d[:, 0]
    report(
        np.flatnonzero(cross == 0),
        lambda k, i, p: f"loop {k}: the edges meeting at vertex {i} {p} are collinear",
    )
    order = np.lexsort((pts[:, 1], pts[:, 0], owner))
    same = (owner[order][1:] == owner[order][:-1]) & (pts[order][1:] == pts[order][:-1]).all(1)
    report(order[1:][same], lambda k, i, p: f"loop {k} repeats vertex {p} (again at {i})")
    twice_area = np.add.reduceat(pts[:, 0] * pts[nxt, 1] - pts[nxt, 0] * pts[:, 1], offset)
    flat = [k for k in which[twice_area == 0].tolist() if k not in found]
    return found, flat


def _contact_defects(
    loops: Sequence[np.ndarray], which: Sequence[int]
) -> list[tuple[tuple[int, ...], str]]:
    """Edges (of the loops in ``which``) that cross, overlap or touch illegally.

    Candidate pairs come from a uniform bucket grid (each edge is entered in
    every bucket its bounding box covers, buckets about as large as a typical
    edge), so the work grows with the number of edges rather than its square.
    Candidates are filtered on bounding boxes and tested exactly with integer
    orientations.
    """
    if not which:
        return []
    a = np.concatenate([loops[k] for k in which])
    b = np.concatenate([np.roll(loops[k], -1, 0) for k in which])
    owner = np.concatenate([np.full(len(loops[k]), k) for k in which])
    index = np.concatenate([np.arange(len(loops[k])) for k in which])
    size = np.concatenate([np.full(len(loops[k]), len(loops[k])) for k in which])
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    bucket = max(1, int(np.median((hi - lo).max(1))))
    first = (lo - lo.min(0)) // bucket
    last = (hi - lo.min(0)) // bucket
    span = last - first + 1
    cover = span[:, 0] * span[:, 1]
    edge = np.repeat(np.arange(len(a)), cover)
    local = np.arange(len(edge)) - np.repeat(np.cumsum(cover) - cover, cover)
    cx = first[edge, 0] + local % span[edge, 0]
    cy = first[edge, 1] + local // span[edge, 0]
    key = cx * (int(last[:, 1].max()) + 1) + cy
    order = np.argsort(key, kind="stable")
    key, edge = key[order], edge[order]
    group_end = np.searchsorted(key, key, side="right")
    counts = group_end - np.arange(len(key)) - 1  # later entries in the same bucket

    found: dict[tuple[int, int], str] = {}
    cum = np.cumsum(counts)
    bounds = [*np.searchsorted(cum, np.arange(0, int(cum[-1]), _PAIR_BATCH)).tolist(), len(key)]
    for start, stop in itertools.pairwise(bounds):
        c = counts[start:stop]
        if stop <= start or not c.any():
            continue
        pos = np.repeat(np.arange(start, stop), c)
        partner = pos + 1 + np.arange(len(pos)) - np.repeat(np.cumsum(c) - c, c)
        ii, jj = edge[pos], edge[partner]
        ok = ((lo[ii] <= hi[jj]) & (lo[jj] <= hi[ii])).all(1)
        gap = np.abs(index[ii] - index[jj])
        ok &= ~((owner[ii] == owner[jj]) & ((gap == 1) | (gap == size[ii] - 1)))
        ii, jj = ii[ok], jj[ok]
        if ii.size == 0:
            continue
        p1, p2, q1, q2 = a[ii], b[ii], a[jj], b[jj]
        o1, o2 = _orient(p1, p2, q1), _orient(p1, p2, q2)
        o3, o4 = _orient(q1, q2, p1), _orient(q1, q2, p2)
        hit = (o1 * o2 <= 0) & (o3 * o4 <= 0)
        kinds = np.where((o1 == 0) & (o2 == 0), 2, np.where((o1 * o2 == 0) | (o3 * o4 == 0), 1, 0))
        for e, f, kind in zip(ii[hit].tolist(), jj[hit].tolist(), kinds[hit].tolist()):
            if owner[e] > owner[f]:
                e, f = f, e
            la, lb = int(owner[e]), int(owner[f])
            if (la, lb) in found:
                continue
            verb = ("cross", "touch", "overlap")[kind]
            ea, eb = int(index[e]), int(index[f])
            if la == lb:
                found[(la, lb)] = f"loop {la} intersects itself: its edges {ea} and {eb} {verb}"
            else:
                found[(la, lb)] = (
                    f"loops {la} and {lb} {verb}: edge {ea} of {la}, edge {eb} of {lb}"
                )
    return [((la, lb) if la != lb else (la,), msg) for (la, lb), msg in sorted(found.items())]


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Sign of the turn p -> q -> r for rows of integer points (exact in int64)."""
    cross = (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])
    return np.sign(cross)

"""Tests for vin_doom.world.geometry: grid -> wall loops, loop validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vin_doom.world import geometry
from vin_doom.world.geometry import (
    DEFAULT_SIMPLIFY_TOLERANCE,
    GeometryError,
    Loop,
    _chord_flips_cell,
    _chord_flips_cell_np,
    point_in_free_region,
    signed_area,
    validate_loops,
    wall_loops,
)
from vin_doom.world.grid import remove_diagonal_contacts

CELL = 8
MAX_SIDE = 24
LARGE_SIDE = 300


def parse(text: str) -> np.ndarray:
    """'.' is floor, '#' is wall; one row per line, top row first."""
    rows = [line.strip() for line in text.strip().splitlines()]
    return np.array([[ch == "." for ch in row] for row in rows], dtype=bool)


def edges(loop: Loop) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    return [(loop[i], loop[(i + 1) % len(loop)]) for i in range(len(loop))]


def corner_count(free: np.ndarray) -> int:
    """Grid vertices where the boundary turns: 2x2 windows with 1 or 3 free cells."""
    p = np.pad(free, 1).astype(int)
    window = p[:-1, :-1] + p[:-1, 1:] + p[1:, :-1] + p[1:, 1:]
    return int(np.count_nonzero((window == 1) | (window == 3)))


def is_free_at(free: np.ndarray, x: float, y: float, cell: int) -> bool:
    """Whether the map point (x, y) lies in a free cell (outside the array is wall)."""
    rows, cols = free.shape
    col = int(np.floor(x / cell))
    row = rows - 1 - int(np.floor(y / cell))
    return 0 <= row < rows and 0 <= col < cols and bool(free[row, col])


def cell_centres(free: np.ndarray, cell: int):
    rows, cols = free.shape
    for r in range(rows):
        for c in range(cols):
            yield r, c, (c + 0.5) * cell, (rows - 1 - r + 0.5) * cell


def on_some_edge(loops: list[Loop], x: float, y: float) -> bool:
    """Exact test (coordinates doubled to integers) for a point lying on a wall."""
    px, py = round(2 * x), round(2 * y)
    for loop in loops:
        for (ax, ay), (bx, by) in edges(loop):
            ax, ay, bx, by = 2 * ax, 2 * ay, 2 * bx, 2 * by
            cross = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
            inside = min(ax, bx) <= px <= max(ax, bx) and min(ay, by) <= py <= max(ay, by)
            if cross == 0 and inside:
                return True
    return False


def diagonal_edges(loops: list[Loop]) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    return [(a, b) for loop in loops for a, b in edges(loop) if a[0] != b[0] and a[1] != b[1]]


def random_rooms(side: int, seed: int) -> np.ndarray:
    """A plausible apartment: rectangular rooms, partition walls with doors,
    pillars and a few 45-degree cuts (bay windows), cleaned of pinches."""
    rng = np.random.default_rng(seed)
    free = np.zeros((side, side), dtype=bool)
    for _ in range(side // 5):
        h, w = rng.integers(side // 30, side // 5, 2)
        r, c = rng.integers(2, side - side // 5 - 2, 2)
        free[r : r + h, c : c + w] = True
    for _ in range(side // 8):
        r, c = rng.integers(2, side - 2, 2)
        length = int(rng.integers(side // 10, side // 2))
        door = int(rng.integers(0, length))
        if rng.random() < 0.5:
            free[r : r + 2, c : c + length] = False
            free[r : r + 2, c + door : c + door + 6] = True
        else:
            free[r : r + length, c : c + 2] = False
            free[r + door : r + door + 6, c : c + 2] = True
    rr, cc = np.indices(free.shape)
    for _ in range(8):
        r, c = rng.integers(side // 10, side - side // 10, 2)
        k = int(rng.integers(4, side // 10))
        sr, sc = rng.choice([-1, 1], 2)
        free[(sr * (rr - r) + sc * (cc - c) > 0) & (abs(rr - r) < k) & (abs(cc - c) < k)] = False
    return remove_diagonal_contacts(free)


# --------------------------------------------------------------------------- unit tests


def test_single_free_cell_is_a_clockwise_square() -> None:
    free = parse("""
        ###
        #.#
        ###
    """)
    loops = wall_loops(free, CELL)
    assert len(loops) == 1
    loop = loops[0]
    assert len(loop) == 4
    assert signed_area(loop) == -(CELL**2)  # negative: clockwise with y up
    assert set(loop) == {(CELL, CELL), (CELL, 2 * CELL), (2 * CELL, 2 * CELL), (2 * CELL, CELL)}


def test_map_frame_north_is_up() -> None:
    free = parse("""
        .#
        ##
    """)  # row 0 is the top of the picture, so the free cell is at the top left
    (loop,) = wall_loops(free, CELL)
    assert set(loop) == {(0, CELL), (CELL, CELL), (CELL, 2 * CELL), (0, 2 * CELL)}


@pytest.mark.parametrize("tolerance", [0.0, DEFAULT_SIMPLIFY_TOLERANCE])
def test_rectangle_has_four_vertices(tolerance: float) -> None:
    free = np.ones((3, 5), dtype=bool)
    (loop,) = wall_loops(free, CELL, simplify_tolerance=tolerance)
    assert len(loop) == 4
    assert signed_area(loop) == -15 * CELL**2


@pytest.mark.parametrize("tolerance", [0.0, DEFAULT_SIMPLIFY_TOLERANCE])
def test_l_shape_has_six_vertices(tolerance: float) -> None:
    free = parse("""
        ..##
        ..##
        ....
        ....
    """)
    (loop,) = wall_loops(free, CELL, simplify_tolerance=tolerance)
    assert len(loop) == 6
    assert signed_area(loop) == -12 * CELL**2
    assert not diagonal_edges([loop])


def test_single_cell_notch_is_not_chamfered() -> None:
    """A lone unit step is a notch, not a slanted wall: its corner survives."""
    free = np.ones((6, 6), dtype=bool)
    free[0, 5] = False
    (loop,) = wall_loops(free, CELL)
    assert len(loop) == 6
    assert not diagonal_edges([loop])


def test_room_with_wall_island_gives_outer_cw_and_hole_ccw() -> None:
    free = parse("""
        ######
        #....#
        #.##.#
        #.##.#
        #....#
        ######
    """)
    loops = wall_loops(free, CELL)
    assert len(loops) == 2
    areas = sorted(signed_area(loop) for loop in loops)
    assert areas == [-16 * CELL**2, 4 * CELL**2]  # outer clockwise, hole counter-clockwise
    validate_loops(loops)


def test_two_separate_rooms() -> None:
    free = parse("""
        ..#...
        ..#...
    """)
    loops = wall_loops(free, CELL)
    assert len(loops) == 2
    assert all(len(loop) == 4 and signed_area(loop) < 0 for loop in loops)
    validate_loops(loops)


def test_45_degree_staircase_becomes_one_diagonal_edge() -> None:
    side, steps = 14, 10
    free = np.ones((side, side), dtype=bool)
    rows, cols = np.indices(free.shape)
    free[cols - rows > side - steps - 1] = False  # cut the top-right corner at 45 degrees
    rectilinear = wall_loops(free, CELL, simplify_tolerance=0)
    assert len(rectilinear[0]) == 4 + 2 * steps - 1 + 1  # the staircase corners
    (loop,) = wall_loops(free, CELL)
    diagonal = diagonal_edges([loop])
    assert len(diagonal) == 1
    (ax, ay), (bx, by) = diagonal[0]
    assert abs(bx - ax) == abs(by - ay) == steps * CELL
    assert len(loop) == 5
    validate_loops([loop])
    # The chord runs through the centres of the cut cells: half of each changes side.
    assert signed_area(loop) == pytest.approx(-(free.sum() + steps / 2) * CELL**2)


def test_simplify_tolerance_zero_keeps_the_staircase() -> None:
    free = np.tril(np.ones((10, 10), dtype=bool))
    (loop,) = wall_loops(free, CELL, simplify_tolerance=0)
    assert not diagonal_edges([loop])
    assert len(loop) == corner_count(free)
    (simple,) = wall_loops(free, CELL)
    assert len(simple) == 3  # a right triangle
    assert set(simple) <= set(loop)  # simplification only drops vertices


def test_loops_that_break_the_set_fall_back_to_rectilinear(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Only the offending simplified loop is reverted; the others keep their form."""
    free = parse("..#..###..")
    exact = wall_loops(free, CELL, simplify_tolerance=0)
    calls = []

    def fake_simplify(pts: np.ndarray, tol: float) -> np.ndarray:
        calls.append(len(calls))
        if len(calls) == 1:  # first room: a triangle reaching the middle room's corner
            return pts[:3] + np.array([1, 0])
        if len(calls) == 3:  # last room: a harmless triangle
            return pts[:3]
        return pts

    monkeypatch.setattr(geometry, "_simplify_loop", fake_simplify)
    loops = wall_loops(free, CELL)
    assert loops[0] == exact[0]  # touched the middle room: reverted
    assert loops[1] == exact[1]
    assert loops[2] == exact[2][:3]  # valid on its own and with the others: kept
    validate_loops(loops)


def test_empty_and_full_grids() -> None:
    assert wall_loops(np.zeros((4, 4), dtype=bool), CELL) == []
    (loop,) = wall_loops(np.ones((4, 7), dtype=bool), CELL)
    assert set(loop) == {(0, 0), (0, 4 * CELL), (7 * CELL, 4 * CELL), (7 * CELL, 0)}


@pytest.mark.parametrize("block", [[[True, False], [False, True]], [[False, True], [True, False]]])
def test_diagonal_contact_is_refused(block: list[list[bool]]) -> None:
    free = np.array(block, dtype=bool)
    with pytest.raises(ValueError, match="diagonal"):
        wall_loops(free, CELL)
    wall_loops(remove_diagonal_contacts(free), CELL)  # the documented remedy works


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError):
        wall_loops(np.ones((2, 2), dtype=int), CELL)
    with pytest.raises(ValueError):
        wall_loops(np.ones((2, 2), dtype=bool), 0)
    with pytest.raises(ValueError):
        wall_loops(np.ones((2, 2), dtype=bool), CELL, simplify_tolerance=-1)
    with pytest.raises(GeometryError, match="range"):
        wall_loops(np.ones((5000, 1), dtype=bool), CELL)


def test_validate_accepts_good_loops() -> None:
    outer = ((0, 0), (0, 30), (30, 30), (30, 0))
    hole = ((10, 10), (20, 10), (20, 20), (10, 20))
    triangle = ((40, 0), (40, 10), (50, 0))
    validate_loops([outer, hole, triangle])


@pytest.mark.parametrize(
    ("loops", "match"),
    [
        ([((0, 0), (10, 10), (10, 0), (0, 10))], "itself"),  # bow-tie
        (
            [((0, 0), (0, 10), (10, 10), (10, 0)), ((5, 5), (5, 15), (15, 15), (15, 5))],
            "loops 0 and 1 cross",
        ),
        ([((0, 0), (0, 10), (10, 10), (10, 0)), ((0, 0), (0, 10), (10, 10), (10, 0))], "overlap"),
        ([((0, 0), (0, 10), (10, 10), (10, 0)), ((10, 10), (10, 20), (20, 20))], "touch"),
        ([((0, 0), (0, 10), (10, 10), (10, 10), (10, 0))], "zero length"),
        ([((0, 0), (0, 5), (0, 10), (10, 10), (10, 0))], "collinear"),
        ([((0, 0), (0, 10), (10, 10), (10, 0), (0, 10), (-10, 10))], "repeats"),
        ([((0, 0), (10, 10))], "at least 3"),
        ([((0, 0), (0, 40000), (10, 0))], "int16"),
        ([((0, 0), (0, 10.5), (10, 0))], "integer"),
    ],
)
def test_validate_names_the_defect(loops: list[Loop], match: str) -> None:
    with pytest.raises(GeometryError, match=match):
        validate_loops(loops)


def test_geometry_error_is_a_value_error() -> None:
    assert issubclass(GeometryError, ValueError)


def test_point_in_free_region_even_odd() -> None:
    outer = ((0, 0), (0, 30), (30, 30), (30, 0))
    hole = ((10, 10), (20, 10), (20, 20), (10, 20))
    assert point_in_free_region([outer, hole], 5, 5)
    assert not point_in_free_region([outer, hole], 15, 15)
    assert not point_in_free_region([outer, hole], 35, 5)
    assert not point_in_free_region([], 0, 0)


def test_a_large_rooms_grid_gives_valid_loops() -> None:
    # How long this takes is benchmarks/build_wads.py's business, not a test's.
    free = random_rooms(LARGE_SIDE, seed=0)
    loops = wall_loops(free, CELL)
    validate_loops(loops)
    assert diagonal_edges(loops)  # the bay windows were straightened
    area = sum(signed_area(loop) for loop in loops)
    assert area == pytest.approx(-free.sum() * CELL**2, rel=0.01)


# --------------------------------------------------------------------------- properties

shapes = st.tuples(st.integers(1, MAX_SIDE), st.integers(1, MAX_SIDE))
noise_grids = arrays(np.bool_, shapes).map(remove_diagonal_contacts)


@st.composite
def blob_grids(draw: st.DrawFn) -> np.ndarray:
    """Unions of rectangles and half-planes: long straight walls and slopes."""
    rows, cols = draw(shapes)
    rr, cc = np.indices((rows, cols))
    free = np.zeros((rows, cols), dtype=bool)
    for _ in range(draw(st.integers(1, 4))):
        r0, r1 = sorted(draw(st.tuples(st.integers(0, rows), st.integers(0, rows))))
        c0, c1 = sorted(draw(st.tuples(st.integers(0, cols), st.integers(0, cols))))
        piece = (rr >= r0) & (rr < r1) & (cc >= c0) & (cc < c1)
        if draw(st.booleans()):  # cut it with a slope
            a, b = draw(st.sampled_from([(1, 1), (1, -1), (1, 2), (2, 1), (1, 3)]))
            piece &= a * rr + b * cc >= draw(st.integers(-MAX_SIDE, 2 * MAX_SIDE))
        free = (free | piece) if draw(st.booleans()) else (free & ~piece)
    return remove_diagonal_contacts(free)


grids = st.one_of(noise_grids, blob_grids())
PROPERTY_SETTINGS = settings(max_examples=150, deadline=None)


@PROPERTY_SETTINGS
@given(grids)
def test_rectilinear_loops_are_exact(free: np.ndarray) -> None:
    loops = wall_loops(free, CELL, simplify_tolerance=0)
    validate_loops(loops)
    assert sum(len(loop) for loop in loops) == corner_count(free)  # no collinear run missed
    assert sum(signed_area(loop) for loop in loops) == -int(free.sum()) * CELL**2
    quarter = CELL / 4
    for a, b in (e for loop in loops for e in edges(loop)):
        length = abs(b[0] - a[0]) + abs(b[1] - a[1])
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        for step in range(0, length, CELL):  # every cell along the edge
            mx, my = a[0] + ux * (step + CELL / 2), a[1] + uy * (step + CELL / 2)
            right = (mx + uy * quarter, my - ux * quarter)
            left = (mx - uy * quarter, my + ux * quarter)
            assert is_free_at(free, *right, CELL), (a, b)
            assert not is_free_at(free, *left, CELL), (a, b)
    for r, c, x, y in cell_centres(free, CELL):
        assert point_in_free_region(loops, x, y) == free[r, c], (r, c)


@PROPERTY_SETTINGS
@given(grids)
def test_simplified_loops_are_valid_and_faithful(free: np.ndarray) -> None:
    exact = wall_loops(free, CELL, simplify_tolerance=0)
    loops = wall_loops(free, CELL)
    validate_loops(loops)
    original_vertices = {p for loop in exact for p in loop}
    assert {p for loop in loops for p in loop} <= original_vertices
    assert len(loops) == len(exact)
    removed = len(original_vertices) - sum(len(loop) for loop in loops)
    area = sum(signed_area(loop) for loop in loops)
    # Each dropped corner moves at most a fraction of a cell across the wall.
    assert abs(area + int(free.sum()) * CELL**2) <= removed * CELL**2 / 2
    for r, c, x, y in cell_centres(free, CELL):
        if not on_some_edge(loops, x, y):
            assert point_in_free_region(loops, x, y) == free[r, c], (r, c)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(1, 3)), min_size=2, max_size=12))
def test_flip_test_python_and_numpy_agree(steps: list[tuple[int, int]]) -> None:
    """The two implementations of the chord test must agree on any lattice path."""
    moves = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    path = [(0, 0)]
    for direction, length in steps:
        dx, dy = moves[direction]
        path.append((path[-1][0] + dx * length, path[-1][1] + dy * length))
    if path[-1] == path[0]:
        return
    tolerance = DEFAULT_SIMPLIFY_TOLERANCE
    expected = _chord_flips_cell_np(np.array(path, dtype=np.int64), tolerance)
    assert _chord_flips_cell(path, tolerance) == expected

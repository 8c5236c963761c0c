import numpy as np
import pytest
from conftest import reference_path
from scipy import ndimage

from vin_doom.plans.ascii import (
    GRID_CELL_UNITS,
    MASK_UNITS_PER_PX,
    ascii_to_mask,
    parse_ascii_grid,
)
from vin_doom.plans.load import load_plan
from vin_doom.plans.plan import PlanError
from vin_doom.world.grid import grid_from_mask

PX_PER_CELL = GRID_CELL_UNITS // MASK_UNITS_PER_PX

ROOM = "XXXXX\nX   X\nX   X\nXXXXX\n"


def test_parse_room():
    wall, goal, warnings = parse_ascii_grid(ROOM)
    assert wall.shape == (4, 5)
    assert wall[0].all() and not wall[1, 1:4].any()
    assert goal is None and warnings == []


def test_ragged_rows_are_padded_with_a_warning():
    wall, _, warnings = parse_ascii_grid("XXXX\nX  X   \nX\nXXXX\n\n")
    assert wall.shape == (4, 4)
    assert not wall[2, 1:].any()
    assert any("ragged" in w for w in warnings)


def test_spaced_layout_is_collapsed():
    spaced = "X X X X\nX     X\nX X X X\n"
    wall, _, warnings = parse_ascii_grid(spaced)
    assert wall.shape == (3, 4)
    assert wall[0].all() and not wall[1, 1:3].any()
    assert any("spaced" in w for w in warnings)


def test_goal_marker_position():
    mask = ascii_to_mask("XXXXX\nX G X\nX   X\nXXXXX\n")
    row, col = mask.goal_px
    # one cell of margin, then cell (1, 2), centre of the cell
    assert (row, col) == ((1 + 1.5) * PX_PER_CELL, (2 + 1.5) * PX_PER_CELL)
    assert mask.free[int(row), int(col)]


@pytest.mark.parametrize(
    "text, reason",
    [
        ("", "empty"),
        ("   \n   \n", "empty"),
        ("XXX\nX?X\nXXX\n", "unexpected character"),
        (".....\n.....\n", "no wall"),
        ("X X\n   \nX X\n", "no enclosed"),
        ("XXXX\nXG X\nX GX\nXXXX\n", "2 goal markers"),
    ],
)
def test_bad_grids_raise_plan_error(text, reason):
    with pytest.raises(PlanError, match=reason):
        ascii_to_mask(text)


def test_walls_are_on_the_authors_lines():
    """Wall lines run through cell centres: the room interior spans centre to centre."""
    mask = ascii_to_mask(ROOM)
    free_cols = np.nonzero(mask.free.any(axis=0))[0]
    # Inner span between the wall lines of columns 0 and 4: 4 cells, minus one
    # wall half-thickness on each side.
    span_units = (free_cols.max() - free_cols.min() + 1) * MASK_UNITS_PER_PX
    assert span_units == 4 * GRID_CELL_UNITS - 16


def test_solid_wall_blocks_are_not_pockets():
    text = "XXXXXX\nX    X\nX XX X\nX XX X\nX    X\nXXXXXX\n"
    mask = ascii_to_mask(text)
    assert ndimage.label(mask.free)[1] == 1


def test_non_utf8_file_is_a_plan_error(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_bytes(b"\xff\xfe\x00X")
    with pytest.raises(PlanError, match="not a text grid"):
        load_plan(path)


def test_unknown_suffix_is_a_plan_error(tmp_path):
    path = tmp_path / "plan.docx"
    path.write_text("x")
    with pytest.raises(PlanError, match="unsupported plan type"):
        load_plan(path)


def test_every_reference_grid_imports():
    folder = reference_path("grids")
    grids = sorted(folder.glob("*/*.txt"))
    assert len(grids) == 80
    for path in grids:
        grid, _ = grid_from_mask(load_plan(path))
        assert grid.free.any(), path
        assert ndimage.label(grid.free)[1] == 1, path


@pytest.mark.parametrize("name", ["three/three_3", "three/three_11", "four/four_13"])
def test_known_unreachable_pockets_are_dropped_with_a_warning(name):
    path = reference_path("grids", f"{name}.txt")
    _, warnings = grid_from_mask(load_plan(path))
    assert any("dropped 1 disconnected pocket" in w for w in warnings)


def test_known_layout_defects_are_handled():
    spaced = load_plan(reference_path("grids", "four", "four_3.txt"))
    assert any("spaced" in w for w in spaced.warnings)
    assert spaced.free.shape == load_plan(reference_path("grids", "four", "four_1.txt")).free.shape
    assert load_plan(reference_path("grids", "three", "three_3.txt")).free.shape[0] == 23 * 12
    assert load_plan(reference_path("grids", "three", "three_7.txt")).free.shape[0] == 21 * 12
    one_6 = load_plan(reference_path("grids", "one", "one_6.txt"))
    one_7 = load_plan(reference_path("grids", "one", "one_7.txt"))
    assert np.array_equal(one_6.free, one_7.free)

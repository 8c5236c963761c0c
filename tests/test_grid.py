import numpy as np
import pytest

from vin_doom.plans.plan import PlanError, PlanMask
from vin_doom.world.grid import (
    NavGrid,
    geodesic_distance,
    grid_from_mask,
    largest_component,
    remove_diagonal_contacts,
    resample,
)


def room_mask(height=40, width=60, units_per_px=8.0, **kw) -> PlanMask:
    free = np.zeros((height, width), bool)
    free[5:-5, 5:-5] = True
    return PlanMask(free=free, units_per_px=units_per_px, **kw)


def test_remove_diagonal_contacts_never_adds_free_cells():
    rng = np.random.default_rng(0)
    for _ in range(100):
        free = rng.random((12, 12)) < 0.55
        cleaned = remove_diagonal_contacts(free)
        assert not (cleaned & ~free).any()
        a, b, c, d = cleaned[:-1, :-1], cleaned[:-1, 1:], cleaned[1:, :-1], cleaned[1:, 1:]
        assert not ((a & d & ~b & ~c) | (b & c & ~a & ~d)).any()


def test_resample_majority_and_identity():
    free = np.zeros((8, 8), bool)
    free[:, :5] = True
    out = resample(free, 4.0)
    assert out.shape == (2, 2)
    assert out[:, 0].all() and not out[:, 1].any()  # 1 of 4 columns free -> wall
    assert np.array_equal(resample(free, 1), free)


def test_largest_component_reports_the_others():
    free = np.zeros((10, 10), bool)
    free[1:5, 1:5] = True
    free[7:9, 7:9] = True
    keep, others = largest_component(free)
    assert keep.sum() == 16 and others == [4]


def test_grid_crops_with_margin_and_maps_back_to_plan_pixels():
    free = np.zeros((40, 60), bool)
    free[4:36, 6:56] = True  # aligned to the 2-pixel cells
    mask = PlanMask(free=free, units_per_px=4.0)  # two plan pixels per 8-unit cell
    grid, warnings = grid_from_mask(mask)
    assert warnings == []
    assert grid.px_per_cell == 2.0
    assert not grid.free[:2].any() and not grid.free[:, :2].any()
    back = grid.to_plan_pixels(mask.free.shape)
    assert np.array_equal(back, mask.free)


def test_frame_is_north_up():
    free = np.zeros((4, 3), bool)
    free[0, 0] = True
    grid = NavGrid(free=free, cell=8)
    assert grid.cell_centre(0, 0) == (4.0, 28.0)  # top-left cell is at the top of the map
    assert grid.cell_at(4.0, 28.0) == (0, 0)


def test_pockets_are_dropped_with_a_warning():
    free = np.zeros((40, 80), bool)
    free[5:35, 5:40] = True
    free[5:20, 50:70] = True
    grid, warnings = grid_from_mask(PlanMask(free=free, units_per_px=8.0))
    assert grid.free.sum() == 30 * 35
    assert len(warnings) == 1 and "dropped 1 disconnected pocket" in warnings[0]


def test_narrow_doorway_is_an_error():
    free = np.zeros((30, 62), bool)
    free[5:25, 5:30] = True
    free[5:25, 32:57] = True
    free[14:16, 30:32] = True  # a 16-unit doorway: narrower than the 32-unit player
    with pytest.raises(PlanError, match="doorway is narrower than the player"):
        grid_from_mask(PlanMask(free=free, units_per_px=8.0))
    free[12:18, 30:32] = True  # 48 units: passable
    grid_from_mask(PlanMask(free=free, units_per_px=8.0))


def test_too_small_for_the_player():
    free = np.zeros((10, 10), bool)
    free[4:6, 2:8] = True  # 16 units wide corridor
    with pytest.raises(PlanError, match="wide enough for the player"):
        grid_from_mask(PlanMask(free=free, units_per_px=8.0))


def test_empty_mask():
    with pytest.raises(PlanError, match="no navigable space"):
        grid_from_mask(PlanMask(free=np.zeros((5, 5), bool), units_per_px=8.0))


def test_geodesic_distance_goes_around_walls():
    free = np.ones((20, 20), bool)
    free[2:20, 10] = False  # a wall with a gap at the top
    d = geodesic_distance(free, (19, 0), 8.0)
    straight = 19 * 8.0
    assert d[19, 19] > 2 * straight * 0.9
    assert (
        np.isinf(geodesic_distance(free & ~np.eye(20, dtype=bool), (0, 1), 8)[19, 18]) is np.False_
    )
    assert d[19, 1] == pytest.approx(8.0)


def test_small_wall_specks_become_floor_but_pillars_stay():
    from vin_doom.world.grid import fill_specks

    free = np.zeros((30, 30), bool)
    free[2:28, 2:28] = True
    free[5:7, 5:7] = False  # 4 cells: a leftover of text
    free[15:21, 15:21] = False  # 36 cells: a pillar
    free[2:4, 10:12] = False  # small, but attached to the outer wall: a wall stub
    cleaned = fill_specks(free)
    assert cleaned[5:7, 5:7].all()
    assert not cleaned[15:21, 15:21].any()
    assert not cleaned[2:4, 10:12].any()

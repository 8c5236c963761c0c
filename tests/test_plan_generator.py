"""The procedural plans: deterministic, and their ground truth is a sane apartment."""

from __future__ import annotations

import io
from itertools import pairwise

import numpy as np
import pytest
from scipy import ndimage as ndi

from vin_doom.plans.generator import generate_plan, generate_plan_set, plan_seed

CASES = [(k, seed) for k in (1, 2, 3, 4) for seed in (0, 1, 7)]


def _png(plan) -> bytes:
    buf = io.BytesIO()
    plan.image.save(buf, format="PNG")
    return buf.getvalue()


@pytest.fixture(scope="module")
def plans():
    return {case: generate_plan(*case) for case in CASES}


def test_same_seed_same_pixels(plans) -> None:
    again = generate_plan(3, 1)
    assert _png(again) == _png(plans[(3, 1)])
    assert np.array_equal(again.free, plans[(3, 1)].free)
    assert again.rooms == plans[(3, 1)].rooms


def test_different_seed_different_plan(plans) -> None:
    assert _png(plans[(2, 0)]) != _png(plans[(2, 1)])
    assert not np.array_equal(plans[(2, 0)].free, plans[(2, 1)].free)


@pytest.mark.parametrize("case", CASES)
def test_image_format(plans, case) -> None:
    plan = plans[case]
    assert plan.image.mode == "RGB"
    assert plan.image.size == (800, 800)
    assert plan.free.shape == (800, 800) and plan.free.dtype == bool
    assert 40.0 <= plan.px_per_m <= 55.0


@pytest.mark.parametrize("case", CASES)
def test_free_is_one_closed_component(plans, case) -> None:
    free = plans[case].free
    _, count = ndi.label(free)  # default structure: 4-connectivity
    assert count == 1
    assert not (free[0].any() or free[-1].any() or free[:, 0].any() or free[:, -1].any())


@pytest.mark.parametrize("case", CASES)
def test_rooms_and_doors(plans, case) -> None:
    bedrooms, _ = case
    plan = plans[case]
    kinds = [r.kind for r in plan.rooms]
    assert kinds.count("bedroom") == bedrooms
    assert kinds.count("living") == 1 and kinds.count("kitchen") == 1
    assert 1 <= kinds.count("bath") <= 2
    for room in plan.rooms:
        assert plan.free[room.centre], room
    min_px = 0.7 * plan.px_per_m
    assert len(plan.doors) >= len(plan.rooms) - 1
    for door in plan.doors:
        c0, r0, c1, r1 = door.rect
        assert door.width_px >= min_px
        assert door.width_px == max(c1 - c0, r1 - r0)
        assert plan.free[r0:r1, c0:c1].all()
    # The entrance is drawn as a gap but is not navigable floor.
    c0, r0, c1, r1 = plan.entrance.rect
    assert plan.entrance.width_px >= min_px
    assert not plan.free[r0:r1, c0:c1].any()


@pytest.mark.parametrize("case", CASES)
def test_walls_are_drawn_where_free_is_false(plans, case) -> None:
    """Wall ink (grey g, g+1, g+3) never lies on free floor, and free floor is
    bounded by walls almost everywhere (elsewhere by windows and door gaps)."""
    plan = plans[case]
    r, g, b = np.moveaxis(np.asarray(plan.image).astype(int), 2, 0)
    wall_like = (g == r + 1) & (b == r + 3) & (r >= 90) & (r <= 110)
    assert not (wall_like & plan.free).any()
    ring = ndi.binary_dilation(plan.free) & ~plan.free
    assert wall_like[ring].mean() > 0.5


def test_room_count_grows_with_bedrooms(plans) -> None:
    means = [np.mean([len(plans[(k, s)].rooms) for s in (0, 1, 7)]) for k in (1, 2, 3, 4)]
    assert all(a < b for a, b in pairwise(means)), means
    areas = [
        np.mean([plans[(k, s)].free.sum() / plans[(k, s)].px_per_m ** 2 for s in (0, 1, 7)])
        for k in (1, 2, 3, 4)
    ]
    assert all(a < b for a, b in pairwise(areas)), areas


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        generate_plan(5, 0)
    with pytest.raises(ValueError):
        generate_plan(0, 0)


def test_plan_set(tmp_path) -> None:
    paths = generate_plan_set(tmp_path, per_set=1, seed=3)
    assert [p.name for p in paths] == [f"{k}bed-01.png" for k in (1, 2, 3, 4)]
    assert paths[1].read_bytes() == _png(generate_plan(2, plan_seed(3, 2, 1)))
    assert all(p.stat().st_size < 150_000 for p in paths)

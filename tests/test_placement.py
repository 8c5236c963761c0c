import numpy as np
import pytest

from vin_doom.plans.plan import PlanError
from vin_doom.world.grid import NavGrid, geodesic_distance
from vin_doom.world.placement import (
    MIN_GOAL_CLEARANCE,
    MIN_START_GOAL_DISTANCE,
    START_CLEARANCE,
    choose_goal,
    line_of_sight,
    place,
)


def two_room_grid() -> NavGrid:
    """A small room (left) and a big room (right) joined by a doorway."""
    free = np.zeros((50, 110), bool)
    free[2:48, 2:40] = True
    free[2:48, 42:108] = True
    free[20:30, 40:42] = True
    return NavGrid(free=free, cell=8)


def test_goal_is_far_from_walls_and_deterministic():
    grid = two_room_grid()
    goal = choose_goal(grid)
    assert grid.clearance()[goal] >= MIN_GOAL_CLEARANCE
    assert choose_goal(grid) == goal


def test_goal_is_remote():
    grid = two_room_grid()
    reachable = grid.reachable()
    goal = choose_goal(grid)
    mean_from_goal = np.mean(geodesic_distance(reachable, goal, 8)[reachable])
    centre = (25, 75)
    assert mean_from_goal > np.mean(geodesic_distance(reachable, centre, 8)[reachable])


def test_marker_is_used_and_checked():
    grid = two_room_grid()
    assert choose_goal(grid, (25, 75)) == (25, 75)
    with pytest.raises(PlanError, match="outside the navigable space"):
        choose_goal(grid, (25, 41 - 40))
    with pytest.raises(PlanError, match="outside the navigable space"):
        choose_goal(grid, (500, 500))
    with pytest.raises(PlanError, match="from a wall"):
        choose_goal(grid, (3, 75))


def test_room_too_small_for_goal():
    free = np.zeros((12, 12), bool)
    free[2:10, 2:10] = True
    with pytest.raises(PlanError, match="large enough for the goal"):
        choose_goal(NavGrid(free=free, cell=8))


def test_starts_are_spread_away_from_goal_with_varied_headings():
    grid = two_room_grid()
    placement = place(grid, start_count=32)
    assert len(placement.starts) == 32
    reachable = grid.reachable()
    goal_cell = grid.cell_at(*placement.goal)
    to_goal = geodesic_distance(reachable, goal_cell, 8)
    clearance = grid.clearance()
    for start in placement.starts:
        cell = grid.cell_at(start.x, start.y)
        assert clearance[cell] >= START_CLEARANCE
        assert to_goal[cell] >= MIN_START_GOAL_DISTANCE
    cells = {grid.cell_at(s.x, s.y)[1] < 41 for s in placement.starts}
    assert cells == {True, False}  # starts in both rooms
    assert len({s.angle for s in placement.starts}) > 24
    assert place(grid, start_count=32) == placement


def test_spawn_sees_and_faces_the_goal():
    grid = two_room_grid()
    placement = place(grid)
    spawn = placement.spawn
    assert line_of_sight(grid, (spawn.x, spawn.y), placement.goal)
    dx, dy = placement.goal[0] - spawn.x, placement.goal[1] - spawn.y
    assert abs((np.degrees(np.arctan2(dy, dx)) - spawn.angle + 180) % 360 - 180) <= 1


def test_line_of_sight_blocked_by_wall():
    grid = two_room_grid()
    left = grid.cell_centre(5, 10)
    right = grid.cell_centre(5, 80)
    assert not line_of_sight(grid, left, right)
    assert line_of_sight(grid, grid.cell_centre(25, 10), grid.cell_centre(25, 80))

"""A scripted agent that walks the geodesic shortest path to the goal.

It knows the map (the scene's navigable grid) and its own pose, so it is the
upper bound a learning agent is compared with, and the check that the 3-D map
and the grid agree: if the grid says a doorway is passable, the oracle must get
through it in the real engine.
"""

from __future__ import annotations

import math

import numpy as np

from vin_doom.world.grid import PLAYER_RADIUS, NavGrid, geodesic_distance

#: Action indices of the scenario's buttons (MOVE_FORWARD, TURN_LEFT, TURN_RIGHT).
FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2
#: Keep this much more than the player's radius from walls when planning.
PLANNING_MARGIN = 6
#: Relative cost of walking where clearance is under the planning margin.
NEAR_WALL_COST = 4.0
#: How many cells down the path the oracle aims.
LOOKAHEAD_CELLS = 5
#: Heading error (degrees) under which it walks instead of turning.
HEADING_TOLERANCE_DEG = 20.0


class GeodesicOracle:
    """Chooses forward / turn from (x, y, angle) to follow the shortest path."""

    def __init__(self, grid: NavGrid, goal: tuple[float, float]) -> None:
        self.grid = grid
        reachable = grid.reachable()
        goal_cell = grid.cell_at(*goal)
        reachable[goal_cell] = True  # the goal cell is reachable by definition
        self.distance = geodesic_distance(reachable, goal_cell, grid.cell)
        # Planning field: cells near walls cost more, so the path keeps to the
        # middle of doorways, yet a doorway narrower than the margin stays usable.
        roomy = grid.reachable(PLAYER_RADIUS + PLANNING_MARGIN)
        costs = np.where(roomy, 1.0, np.where(reachable, NEAR_WALL_COST, np.inf))
        self._plan = geodesic_distance(reachable, goal_cell, grid.cell, costs=costs)
        self._reachable = reachable

    def waypoint(self, x: float, y: float) -> tuple[float, float]:
        """The farthest of the next few cells down the path that is reachable in a
        straight line without the player's box touching a wall."""
        row, col = self.grid.cell_at(x, y)
        path = []
        for _ in range(LOOKAHEAD_CELLS):
            r0, c0 = max(row - 1, 0), max(col - 1, 0)
            window = self._plan[r0 : row + 2, c0 : col + 2]
            r, c = np.unravel_index(int(np.argmin(window)), window.shape)
            if (r0 + r, c0 + c) == (row, col):
                break
            row, col = r0 + r, c0 + c
            path.append(self.grid.cell_centre(row, col))
        for target in reversed(path[1:]):
            if self._clear_line((x, y), target):
                return target
        return path[0] if path else self.grid.cell_centre(row, col)

    def _clear_line(self, start: tuple[float, float], end: tuple[float, float]) -> bool:
        steps = max(int(math.dist(start, end) / (self.grid.cell / 2)), 1)
        for t in np.linspace(0.0, 1.0, steps + 1):
            cell = self.grid.cell_at(
                start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1])
            )
            if not self._reachable[cell]:
                return False
        return True

    def act(self, x: float, y: float, angle: float) -> int:
        tx, ty = self.waypoint(x, y)
        wanted = math.degrees(math.atan2(ty - y, tx - x))
        error = (wanted - angle + 180.0) % 360.0 - 180.0
        if error > HEADING_TOLERANCE_DEG:
            return TURN_LEFT
        if error < -HEADING_TOLERANCE_DEG:
            return TURN_RIGHT
        return FORWARD

    def distance_to_goal(self, x: float, y: float) -> float:
        return float(self.distance[self.grid.cell_at(x, y)])

"""A scripted agent that walks the geodesic shortest path to the goal.

It knows the map (the scene's navigable grid) and its own pose, so it is the
upper bound a learning agent is compared with, and the check that the 3-D map
and the grid agree: if the grid says a doorway is passable, the oracle must get
through it in the real engine.
"""

from __future__ import annotations

import math

import numpy as np

from vin_doom.grid import PLAYER_RADIUS, NavGrid, geodesic_distance

#: Action indices of the scenario's buttons (MOVE_FORWARD, TURN_LEFT, TURN_RIGHT).
FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2
#: Keep this much more than the player's radius from walls when planning.
PLANNING_MARGIN = 6
#: How many cells down the path the oracle aims.
LOOKAHEAD_CELLS = 4
#: Heading error (degrees) under which it walks instead of turning.
HEADING_TOLERANCE_DEG = 20.0


class GeodesicOracle:
    """Chooses forward / turn from (x, y, angle) to follow the shortest path."""

    def __init__(self, grid: NavGrid, goal: tuple[float, float]) -> None:
        self.grid = grid
        walkable = grid.reachable(PLAYER_RADIUS + PLANNING_MARGIN)
        goal_cell = grid.cell_at(*goal)
        walkable[goal_cell] = True  # the goal cell is walkable by definition
        self.distance = geodesic_distance(walkable | grid.reachable(), goal_cell, grid.cell)
        self._walkable_distance = np.where(walkable, self.distance, np.inf)

    def waypoint(self, x: float, y: float) -> tuple[float, float]:
        """A few cells down the steepest-descent path: close enough not to cut corners."""
        row, col = self.grid.cell_at(x, y)
        for _ in range(LOOKAHEAD_CELLS):
            r0, c0 = max(row - 1, 0), max(col - 1, 0)
            window = self._walkable_distance[r0 : row + 2, c0 : col + 2]
            if not np.isfinite(window).any():  # pushed off the planned corridor: any free cell
                window = self.distance[r0 : row + 2, c0 : col + 2]
            r, c = np.unravel_index(int(np.argmin(window)), window.shape)
            if (r0 + r, c0 + c) == (row, col):
                break
            row, col = r0 + r, c0 + c
        return self.grid.cell_centre(row, col)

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

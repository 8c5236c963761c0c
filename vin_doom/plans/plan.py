"""A floor plan as the converter understood it: which pixels are navigable floor.

Every input format (raster images, the paper's ASCII grids) ends up as a
`PlanMask`; everything downstream (grid, geometry, WAD) only sees this.
This module imports neither vizdoom nor omgifol nor gymnasium.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vin_doom.plans.dimensions import DrawingScale

#: Map units per metre for plans given in metres (images). The Doom player is
#: 32 units wide (0.5 m at this scale, robot-sized) and a 0.8 m doorway is 51 units.
DEFAULT_UNITS_PER_M = 64.0

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff", ".webp")
GRID_SUFFIXES = (".txt",)
PLAN_SUFFIXES = IMAGE_SUFFIXES + GRID_SUFFIXES


class PlanError(ValueError):
    """A plan that cannot become a scene. ``str(error)`` is a one-line reason."""


@dataclass(frozen=True)
class ScaleEvidence:
    """Every scale an image plan offers, whichever was used.

    ``drawing``: the dimension numbers and room areas read from the image;
    ``wall_px``: the measured wall thickness and ``walls_px_per_m`` the scale it gives
    at the assumed wall thickness; ``areas_px_per_m`` the scale at which the floor
    found has the printed rooms' total area; ``navigable_m2`` that floor at the scale used.
    """

    drawing: DrawingScale
    wall_px: float
    walls_px_per_m: float
    areas_px_per_m: float | None = None
    navigable_m2: float | None = None


@dataclass(frozen=True)
class PlanMask:
    """Navigable floor of one plan at the plan's own resolution.

    ``free[row, col]`` is True where the player may stand (inside the apartment,
    not wall). Row 0 is the top of the picture. Pockets (disconnected free
    regions) may still be present: the grid step keeps the largest one.
    """

    free: np.ndarray
    units_per_px: float
    px_per_m: float | None = None
    goal_px: tuple[float, float] | None = None  # (row, col) of a goal marker
    warnings: tuple[str, ...] = field(default=())
    scale_note: str = ""  # how px_per_m was found, for reports
    #: Where px_per_m came from: "dimensions", "areas", "walls", "given" ("" for grids).
    scale_source: str = ""
    #: What each source says, for `vin inspect` (None for grids).
    evidence: ScaleEvidence | None = None

    def __post_init__(self) -> None:
        if self.free.dtype != bool or self.free.ndim != 2:
            raise TypeError("PlanMask.free must be a 2-D bool array")
        if not self.units_per_px > 0:
            raise ValueError("units_per_px must be positive")

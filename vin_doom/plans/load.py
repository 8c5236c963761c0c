"""`load_plan`: any supported plan file, image or ASCII grid, as a `PlanMask`."""

from __future__ import annotations

from pathlib import Path

from vin_doom.plans.ascii import load_ascii_plan
from vin_doom.plans.image import load_image_plan
from vin_doom.plans.plan import (
    DEFAULT_UNITS_PER_M,
    GRID_SUFFIXES,
    IMAGE_SUFFIXES,
    PLAN_SUFFIXES,
    PlanError,
    PlanMask,
)


def load_plan(
    path: Path,
    *,
    units_per_m: float = DEFAULT_UNITS_PER_M,
    px_per_m: float | None = None,
) -> PlanMask:
    """Read an ASCII grid (``.txt``) or a floor-plan image into a `PlanMask`.

    Raises `PlanError` with a one-line reason for anything that is not a usable plan.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in GRID_SUFFIXES:
        return load_ascii_plan(path)
    if suffix in IMAGE_SUFFIXES:
        return load_image_plan(path, units_per_m=units_per_m, px_per_m=px_per_m)
    raise PlanError(
        f"unsupported plan type {suffix or '(no suffix)'!r}; expected one of "
        f"{', '.join(PLAN_SUFFIXES)}"
    )

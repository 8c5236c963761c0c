"""`vin inspect`: what the converter made of one plan, in words and as a mask."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from vin_doom.files import atomic_path
from vin_doom.plans.load import load_plan
from vin_doom.plans.plan import DEFAULT_UNITS_PER_M
from vin_doom.world.grid import grid_from_mask


def inspect_plan(
    plan: Path,
    *,
    units_per_m: float = DEFAULT_UNITS_PER_M,
    px_per_m: float | None = None,
    mask_out: Path | None = None,
) -> list[str]:
    """Summary lines; writes the final navigable mask at the plan's resolution if asked."""
    mask = load_plan(Path(plan), units_per_m=units_per_m, px_per_m=px_per_m)
    grid, warnings = grid_from_mask(mask)
    height, width = mask.free.shape
    lines = [f"plan: {plan} ({width} x {height} px)"]
    if mask.px_per_m is not None:
        lines.append(
            f"scale: {mask.px_per_m:.1f} px/m ({mask.scale_note}), "
            f"{mask.units_per_px:.3f} map units/px"
        )
    else:
        lines.append(f"scale: {mask.units_per_px:g} map units/px (grid)")
    area_units = float(grid.free.sum()) * grid.cell**2
    if mask.px_per_m is not None:
        lines.append(f"navigable area: {area_units / (units_per_m**2):.1f} m²")
    else:
        lines.append(f"navigable area: {area_units:.0f} square map units")
    extent = (grid.shape[1] * grid.cell, grid.shape[0] * grid.cell)
    lines.append(
        f"map: {extent[0]} x {extent[1]} units, grid {grid.shape[1]} x {grid.shape[0]} cells"
    )
    lines.append(
        f"goal marker: {'yes' if mask.goal_px is not None else 'none (chosen automatically)'}"
    )
    lines.extend(f"warning: {w}" for w in (*mask.warnings, *warnings))
    if mask_out is not None:
        navigable = grid.to_plan_pixels((height, width))
        image = Image.fromarray((navigable * np.uint8(255)).astype(np.uint8), "L")
        with atomic_path(Path(mask_out)) as temporary:
            image.save(temporary, format="PNG")
        lines.append(f"mask: {mask_out}")
    return lines

"""`vin inspect`: what the converter made of one plan, in words, as a mask and as an overlay.

The report says where the scale came from and how well its sources agree, so a
person can trust (or correct with ``--px-per-m``) a conversion before training on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from vin_doom.files import atomic_path
from vin_doom.plans.load import load_plan
from vin_doom.plans.plan import DEFAULT_UNITS_PER_M, IMAGE_SUFFIXES, PlanMask
from vin_doom.world.geometry import Loop, wall_loops
from vin_doom.world.grid import NavGrid, grid_from_mask
from vin_doom.world.placement import Placement, place

FLOOR_TINT = (40, 170, 90)
FLOOR_ALPHA = 0.35
WALL_LINE = (200, 30, 30)
GOAL = (230, 0, 0)
START = (40, 90, 200)
AGREE = (0, 140, 0)
OUTLIER = (230, 120, 0)
UNMATCHED = (150, 150, 150)


@dataclass(frozen=True)
class Conversion:
    """One plan through the converter's stages, everything the report and overlay show."""

    plan: Path
    mask: PlanMask
    grid: NavGrid
    grid_warnings: tuple[str, ...]
    placement: Placement
    loops: list[Loop]
    units_per_m: float


def convert(plan: Path, *, units_per_m: float, px_per_m: float | None) -> Conversion:
    """Read ``plan`` and build its grid, goal, starts and walls (no files written)."""
    mask = load_plan(Path(plan), units_per_m=units_per_m, px_per_m=px_per_m)
    grid, warnings = grid_from_mask(mask)
    marker = grid.plan_px_to_cell(*mask.goal_px) if mask.goal_px is not None else None
    placement = place(grid, marker)
    loops = wall_loops(grid.free, grid.cell)
    return Conversion(Path(plan), mask, grid, tuple(warnings), placement, loops, units_per_m)


def inspect_plan(
    plan: Path,
    *,
    units_per_m: float = DEFAULT_UNITS_PER_M,
    px_per_m: float | None = None,
    mask_out: Path | None = None,
    overlay_out: Path | None = None,
) -> list[str]:
    """Summary lines; writes the final navigable mask and the overlay if asked."""
    conversion = convert(plan, units_per_m=units_per_m, px_per_m=px_per_m)
    mask, grid = conversion.mask, conversion.grid
    height, width = mask.free.shape
    lines = [f"plan: {plan} ({width} x {height} px)", *scale_lines(conversion)]
    extent = (grid.shape[1] * grid.cell, grid.shape[0] * grid.cell)
    lines.append(
        f"map: {extent[0]} x {extent[1]} units, grid {grid.shape[1]} x {grid.shape[0]} cells"
    )
    lines.append(
        f"goal marker: {'yes' if mask.goal_px is not None else 'none (chosen automatically)'}"
    )
    lines.extend(f"warning: {w}" for w in (*mask.warnings, *conversion.grid_warnings))
    if mask_out is not None:
        navigable = grid.to_plan_pixels((height, width))
        image = Image.fromarray((navigable * np.uint8(255)).astype(np.uint8), "L")
        with atomic_path(Path(mask_out)) as temporary:
            image.save(temporary, format="PNG")
        lines.append(f"mask: {mask_out}")
    if overlay_out is not None:
        picture = overlay(conversion)
        with atomic_path(Path(overlay_out)) as temporary:
            picture.save(temporary, format="PNG")
        lines.append(f"overlay: {overlay_out}")
    return lines


def scale_lines(conversion: Conversion) -> list[str]:
    """The scale, its source and what every other source says; the floor area."""
    mask, grid = conversion.mask, conversion.grid
    area_units = float(grid.free.sum()) * grid.cell**2
    if mask.px_per_m is None:
        return [
            f"scale: {mask.units_per_px:g} map units/px (grid)",
            f"navigable area: {area_units:.0f} square map units",
        ]
    lines = [
        f"scale: {mask.px_per_m:.1f} px/m from {mask.scale_source} ({mask.scale_note}), "
        f"{mask.units_per_px:.3f} map units/px"
    ]
    area = area_units / conversion.units_per_m**2
    evidence = mask.evidence
    if evidence is None:
        return [*lines, f"navigable area: {area:.1f} m²"]
    drawing = evidence.drawing
    if drawing.spans:
        spread = f", spread {drawing.spread:.1%}" if drawing.spread is not None else ""
        fit = f"{drawing.px_per_m:.1f} px/m" if drawing.px_per_m else drawing.problem
        lines.append(
            f"dimensions: {drawing.inliers} of {len(drawing.spans)} spans agree{spread}: {fit}"
        )
        lines.extend(
            f"  {s.value_mm} mm over {s.length_px:.0f} px = {s.px_per_m:.1f} px/m"
            f"{'' if s.inlier else '  (outlier)'}"
            for s in drawing.spans
        )
    elif mask.scale_source != "given":
        lines.append(f"dimensions: {drawing.problem}")
    if drawing.unmatched:
        lines.append(
            "numbers on no dimension line: " + ", ".join(t.text for t in drawing.unmatched)
        )
    wall_m = evidence.wall_px / mask.px_per_m
    lines.append(
        f"walls: {evidence.wall_px:.1f} px thick, {wall_m:.2f} m at this scale "
        f"({evidence.walls_px_per_m:.1f} px/m if they were "
        f"{evidence.wall_px / evidence.walls_px_per_m:g} m)"
    )
    printed = drawing.printed_area_m2
    if mask.scale_source == "given":
        lines.append(f"navigable area: {area:.1f} m²")
    elif printed is None:
        lines.append(f"navigable area: {area:.1f} m² (no room areas printed)")
    else:
        lines.append(
            f"navigable area: {area:.1f} m² against {printed:.1f} m² of printed room areas "
            f"({area / printed - 1:+.0%}; {len(drawing.areas)} labels; the areas alone "
            f"give {evidence.areas_px_per_m:.1f} px/m)"
        )
    return lines


def overlay(conversion: Conversion) -> Image.Image:
    """The plan with the navigable floor tinted, the walls, goal and starts, and each
    dimension reading drawn where it was read (green agreeing, orange outlier)."""
    mask, grid = conversion.mask, conversion.grid
    if conversion.plan.suffix.lower() in IMAGE_SUFFIXES:
        with Image.open(conversion.plan) as image:
            base = np.asarray(image.convert("RGB"), dtype=np.float32)
    else:
        base = np.full((*mask.free.shape, 3), 255.0, np.float32)
    floor = grid.to_plan_pixels(mask.free.shape)
    base[floor] = (1 - FLOOR_ALPHA) * base[floor] + FLOOR_ALPHA * np.array(FLOOR_TINT)
    picture = Image.fromarray(base.round().astype(np.uint8))
    draw = ImageDraw.Draw(picture)
    to_px = _map_to_plan(grid)
    for loop in conversion.loops:
        points = [to_px(x, y) for x, y in (*loop, loop[0])]
        draw.line(points, fill=WALL_LINE, width=2)
    for start in conversion.placement.starts:
        col, row = to_px(start.x, start.y)
        draw.ellipse((col - 2, row - 2, col + 2, row + 2), fill=START)
    col, row = to_px(*conversion.placement.goal)
    radius = 64 / grid.cell * grid.px_per_cell  # the success ring
    draw.ellipse((col - radius, row - radius, col + radius, row + radius), outline=GOAL, width=2)
    if mask.evidence is not None:
        _draw_readings(draw, mask)
    return picture


def _map_to_plan(grid: NavGrid):
    """Map units (x, y) to plan pixels (col, row): the inverse of the grid's resampling."""
    rows = grid.shape[0]

    def to_px(x: float, y: float) -> tuple[float, float]:
        col = grid.origin_px[1] + x / grid.cell * grid.px_per_cell
        row = grid.origin_px[0] + (rows - y / grid.cell) * grid.px_per_cell
        return col, row

    return to_px


def _draw_readings(draw: ImageDraw.ImageDraw, mask: PlanMask) -> None:
    """Each span as a bar along its line with its px/m; unmatched numbers boxed in grey."""
    font = ImageFont.load_default(size=10)
    drawing = mask.evidence.drawing
    for span in drawing.spans:
        colour = AGREE if span.inlier else OUTLIER
        a, b = span.ends
        if span.vertical:
            points = [(span.line, a), (span.line, b)]
            label_at = (span.line + 4, (a + b) / 2)
        else:
            points = [(a, span.line), (b, span.line)]
            label_at = ((a + b) / 2, span.line + 3)
        draw.line(points, fill=colour, width=3)
        for col, row in points:
            draw.ellipse((col - 3, row - 3, col + 3, row + 3), outline=colour, width=2)
        draw.rectangle(span.box, outline=colour)
        draw.text(label_at, f"{span.px_per_m:.1f}", fill=colour, font=font)
    for text in drawing.unmatched:
        draw.rectangle(text.box, outline=UNMATCHED, width=2)
    for area in drawing.areas:
        draw.rectangle(area.box, outline=START)

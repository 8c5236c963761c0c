"""How well the scale is read from the drawing: pixels per metre against the truth, per plan.

Run: python benchmarks/plan_scale.py [--plans plans] [--varied N] [--reference DIR] [--out FILE]

Truth: for generated plans the generator's own scale (the plan is drawn again from its
name's seed); for the reference JPEGs the overall dimension lines annotated by hand in
tests/data/reference_annotations. Also the navigable area of the scene's grid against
the sum of the printed room areas, and the seconds each plan took (OCR included).
Prints a Markdown table (and writes it to --out).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from vin_doom.plans.generator import generate_plan, generate_plan_set, plan_seed, varied_style
from vin_doom.plans.load import load_plan
from vin_doom.world.grid import grid_from_mask

REPO = Path(__file__).resolve().parents[1]
ANNOTATIONS = REPO / "tests" / "data" / "reference_annotations"


def generated_truth(path: Path, varied: bool) -> tuple[float, str]:
    """(true px/m, style in words) of a generated plan named ``{k}bed-{nn}.png``."""
    bedrooms, index = int(path.stem[0]), int(path.stem.split("-")[1])
    seed = plan_seed(0, bedrooms, index)
    style = varied_style(seed) if varied else None
    plan = generate_plan(bedrooms, seed, style=style)
    if style is None:
        return plan.px_per_m, "plain"
    face = Path(style.font).stem if style.font else "default"
    labels = ("areas" if style.areas else "no areas") + ("" if style.dimensions else ", no dims")
    return (
        plan.px_per_m,
        f"{style.exterior_wall_m:g} m walls, {face} {style.dim_font_px}px, {labels}",
    )


def reference_truth(path: Path) -> tuple[float, str]:
    dims = json.loads((ANNOTATIONS / f"{path.stem}.json").read_text())["overall_dimensions"]
    pixels = sum(d["to_px"] - d["from_px"] for d in dims)
    return pixels / sum(d["mm"] / 1000 for d in dims), "reference JPEG"


def row(path: Path, truth: float, style: str) -> tuple[str, float, bool]:
    started = time.perf_counter()
    mask = load_plan(path)
    grid, _ = grid_from_mask(mask)
    seconds = time.perf_counter() - started
    drawing = mask.evidence.drawing
    area = grid.free.sum() * grid.cell**2 / (mask.px_per_m * mask.units_per_px) ** 2
    printed = drawing.printed_area_m2
    error = mask.px_per_m / truth - 1
    area_text = f"{area:.1f}" + (f" / {printed:.1f} ({area / printed - 1:+.0%})" if printed else "")
    spans = f"{drawing.inliers}/{len(drawing.spans)}"
    line = (
        f"| {path.stem} | {style} | {truth:.2f} | {mask.px_per_m:.2f} | {error:+.1%} | "
        f"{mask.scale_source} | {spans} | {area_text} | {seconds:.1f} |"
    )
    within = abs(error) <= 0.03 and (printed is None or abs(area / printed - 1) <= 0.15)
    return line, seconds, within


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=Path, default=REPO / "plans")
    parser.add_argument("--varied", type=int, default=0, help="also N varied plans per set")
    parser.add_argument("--reference", type=Path, default=REPO.parent / "shared/vin-reference")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    cases = [(p, *generated_truth(p, False)) for p in sorted(args.plans.glob("*.png"))]
    if args.varied:
        folder = Path(tempfile.mkdtemp(prefix="vin-varied-"))
        for p in generate_plan_set(folder, per_set=args.varied, varied=True):
            cases.append((p, *generated_truth(p, True)))
    jpegs = sorted((args.reference / "floorplans").glob("*.jpg"))
    cases += [(p, *reference_truth(p)) for p in jpegs if (ANNOTATIONS / f"{p.stem}.json").exists()]
    header = [
        "| plan | drawn with | truth px/m | read px/m | error | source | spans agreeing | "
        "navigable m² / printed m² | s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines, seconds, good = list(header), [], 0
    for path, truth, style in cases:
        line, took, within = row(path, truth, style)
        lines.append(line)
        seconds.append(took)
        good += within
        print(line, flush=True)
    summary = (
        f"\n{good} of {len(cases)} plans within 3% of the true scale and, where room areas are "
        f"printed, 15% of their area; {sum(seconds) / len(seconds):.2f} s per plan on one core"
    )
    print(summary)
    if args.out is not None:
        args.out.write_text("\n".join(lines) + "\n" + summary + "\n")


if __name__ == "__main__":
    main()

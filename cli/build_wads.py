"""``vin build-wads``: floor plans to ViZDoom scenarios."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from vin_doom.plans.plan import DEFAULT_UNITS_PER_M

from .common import PxPerM, UnitsPerM, fail, progress_bar, say


def build_wads(
    plans: Annotated[
        Path, typer.Argument(help="Folder of plans (images and .txt grids) or one plan.")
    ],
    out: Annotated[Path, typer.Option(help="Output folder for the scenarios.")] = Path("wads"),
    units_per_m: UnitsPerM = DEFAULT_UNITS_PER_M,
    px_per_m: PxPerM = None,
    jobs: Annotated[int, typer.Option(help="Parallel build processes (0 = one per core).")] = 0,
    view: Annotated[
        bool, typer.Option(help="Render the first-person half of each preview with ViZDoom.")
    ] = True,
) -> None:
    """Convert every floor plan in PLANS into wads/<scene>.wad, .cfg, .json and .png."""
    from vin_doom.build.scenes import BuildOptions, BuildResult, build_folder, find_plans

    if plans.is_dir():
        plan_files = find_plans(plans)
        if not plan_files:
            fail(f"{plans}: no plan files (.png, .jpg, .txt, ...) in this folder")
    elif plans.is_file():
        plan_files = [plans]
    else:
        fail(f"{plans}: no such file or folder")
    options = BuildOptions(units_per_m=units_per_m, px_per_m=px_per_m, first_person_preview=view)
    started = time.perf_counter()
    with progress_bar("building", len(plan_files)) as bar:

        def report(result: BuildResult) -> None:
            bar.advance(result.scene)
            for warning in result.warnings:
                bar.warn(f"{result.plan}: {warning}")
            if result.error:
                bar.error(result.error)

        batch = build_folder(plan_files, out, options, jobs=jobs or None, on_result=report)
    elapsed = time.perf_counter() - started
    aliases = ", ".join(f"{alias}->{scene}" for alias, scene in batch.aliases.items())
    built = len(batch.results) - len(batch.failed)
    say(
        f"built {built} of {len(batch.results)} scene(s) into {out}/ in {elapsed:.1f} s"
        + (f"; aliases: {aliases}" if aliases else "")
    )
    if batch.failed:
        raise typer.Exit(1)

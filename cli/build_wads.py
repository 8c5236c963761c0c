"""``vin build-wads``: floor plans to ViZDoom scenarios."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from vin_doom.plans.plan import DEFAULT_UNITS_PER_M

if TYPE_CHECKING:
    from vin_doom.build.scenes import BuildOptions

from vin_doom.signals import terminate_as_interrupt

from .common import (
    PxPerM,
    UnitsPerM,
    check_output,
    fail,
    one_line_errors,
    progress_bar,
    say,
)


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
    obstacles: Annotated[
        int,
        typer.Option(
            help="Green towers built into each map, placed from the scene's name (the same "
            "every build), for plain ViZDoom users of the obstacle variant.",
            min=0,
        ),
    ] = 0,
) -> None:
    """Convert every floor plan in PLANS into wads/<scene>.wad, .cfg, .json and .png.

    Ctrl-C or SIGTERM stops the build cleanly: the workers end, their staging folders
    go, the scenes finished so far are indexed, and the exit status is 130 or 143.
    """
    progress = _Progress()
    with (
        one_line_errors(outputs={"--out": out}, interrupted=lambda: _stopped(progress, out)),
        terminate_as_interrupt(),
    ):
        from vin_doom.build.scenes import BuildOptions

        options = BuildOptions(
            units_per_m, px_per_m, first_person_preview=view, obstacles=obstacles
        )
        _build(plans, out, options, jobs, progress)


@dataclass
class _Progress:
    """How far a build got: the plans to build and the results so far."""

    total: int = 0
    done: list = field(default_factory=list)


def _build(
    plans: Path,
    out: Path,
    options: BuildOptions,
    jobs: int,
    progress: _Progress,
) -> None:
    from vin_doom.build.scenes import BuildResult, build_folder, find_plans

    if plans.is_dir():
        plan_files = find_plans(plans)
        if not plan_files:
            fail(f"{plans}: no plan files (.png, .jpg, .txt, ...) in this folder")
    elif plans.is_file():
        plan_files = [plans]
    else:
        fail(f"{plans}: no such file or folder")
    check_output("--out", out, folder=True)
    started = time.perf_counter()
    progress.total = len(plan_files)
    with progress_bar("building", len(plan_files)) as bar:

        def report(result: BuildResult) -> None:
            progress.done.append(result)
            bar.advance(result.scene)
            for warning in result.warnings:
                bar.warn(f"{result.plan}: {warning}")
            if result.error:
                bar.error(result.error)

        batch = build_folder(plan_files, out, options, jobs=jobs or None, on_result=report)
        for warning in batch.warnings:
            bar.warn(warning)
    elapsed = time.perf_counter() - started
    aliases = ", ".join(f"{alias}->{scene}" for alias, scene in batch.aliases.items())
    built = len(batch.results) - len(batch.failed)
    say(
        f"built {built} of {len(batch.results)} scene(s) into {out}/ in {elapsed:.1f} s"
        + (f"; aliases: {aliases}" if aliases else "")
    )
    if batch.failed:
        raise typer.Exit(1)


def _stopped(progress: _Progress, out: Path) -> str:
    """What an interrupted build leaves: the scenes built, and what ``out``'s index holds."""
    from vin_doom.doom.folders import INDEX_FILE, SceneIndexError, read_index

    if not progress.total:
        return "nothing was built"
    try:
        count = len(read_index(out).scenes) if (out / INDEX_FILE).is_file() else 0
    except SceneIndexError:
        count = 0
    built = sum(r.ok for r in progress.done)
    indexed = f"{out / INDEX_FILE} lists the {count} scene(s) there" if count else "none indexed"
    return f"built {built} of {progress.total} scene(s) into {out}/ before it stopped; {indexed}"

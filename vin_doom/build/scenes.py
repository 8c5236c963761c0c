"""`vin build-wads`: every plan in a folder becomes a stock ViZDoom scenario.

Per plan: ``<scene>.wad``, ``<scene>.cfg``, ``<scene>.json`` and ``<scene>.png``.
A plan that fails gets a one-line error and leaves no file behind; the others
still build. Scenes are staged in a private folder and moved into place whole.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from vin_doom.build.preview import compose_preview, first_person_view, top_view
from vin_doom.doom.folders import (
    INDEX_FILE,
    SceneNotFoundError,
    find_scene_config,
    not_found,
    wads_dirs,
)
from vin_doom.doom.scenario import GOAL_FREE_WAD, SceneInfo, config_text
from vin_doom.doom.wad import write_wad
from vin_doom.files import write_atomic
from vin_doom.plans.load import load_plan
from vin_doom.plans.plan import DEFAULT_UNITS_PER_M, PLAN_SUFFIXES, PlanError
from vin_doom.plans.sets import CANONICAL_SCENES
from vin_doom.world.geometry import Loop, wall_loops
from vin_doom.world.grid import grid_from_mask
from vin_doom.world.placement import place

SCENE_SUFFIXES = (".wad", GOAL_FREE_WAD, ".cfg", ".json", ".png")


@dataclass(frozen=True)
class BuildOptions:
    units_per_m: float = DEFAULT_UNITS_PER_M
    px_per_m: float | None = None
    first_person_preview: bool = True


@dataclass(frozen=True)
class BuildResult:
    plan: Path
    scene: str
    outputs: tuple[Path, ...] = ()
    warnings: tuple[str, ...] = ()
    error: str | None = None
    linedefs: int = 0
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass
class BatchResult:
    results: list[BuildResult] = field(default_factory=list)
    aliases: dict[str, str] = field(default_factory=dict)

    @property
    def failed(self) -> list[BuildResult]:
        return [r for r in self.results if not r.ok]


def find_plans(folder: Path) -> list[Path]:
    """Plan files directly in ``folder`` (images and ``.txt`` grids), sorted by name."""
    return sorted(
        p for p in Path(folder).iterdir() if p.is_file() and p.suffix.lower() in PLAN_SUFFIXES
    )


def build_scene(plan: Path, out_dir: Path, options: BuildOptions = BuildOptions()) -> BuildResult:
    """Build one plan into ``out_dir``; errors become ``BuildResult.error``, never raise."""
    started = time.perf_counter()
    plan = Path(plan)
    scene = plan.stem
    out_dir = Path(out_dir)
    staging = None
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{scene}-", dir=out_dir))
        info, loops, warnings = _design_scene(plan, options)
        write_wad(loops, info.placement, staging / f"{scene}.wad")
        write_wad(loops, info.placement, staging / f"{scene}{GOAL_FREE_WAD}", with_goal=False)
        (staging / f"{scene}.cfg").write_text(config_text(scene, f"{scene}.wad"))
        (staging / f"{scene}.json").write_text(info.to_json())
        view = first_person_view(staging / f"{scene}.cfg") if options.first_person_preview else None
        title = f"{scene}  ({len(info.placement.starts)} starts, {info.linedefs} walls)"
        preview = compose_preview(title, top_view(info.grid, loops, info.placement), view)
        preview.save(staging / f"{scene}.png")
        outputs = []
        for suffix in SCENE_SUFFIXES:
            target = out_dir / f"{scene}{suffix}"
            os.replace(staging / f"{scene}{suffix}", target)
            outputs.append(target)
        return BuildResult(
            plan=plan,
            scene=scene,
            outputs=tuple(outputs),
            warnings=tuple(warnings),
            linedefs=info.linedefs,
            seconds=time.perf_counter() - started,
        )
    except PlanError as error:
        return BuildResult(plan=plan, scene=scene, error=f"{plan}: {error}")
    except Exception as error:  # a bug or engine failure must not stop the batch
        return BuildResult(plan=plan, scene=scene, error=f"{plan}: {type(error).__name__}: {error}")
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


def build_missing(scene: str, wads_dir: Path | None = None) -> list[BuildResult]:
    """Build each scene that ``scene`` names (a name, or a comma list) and no wads folder
    has yet, from the plan of that name in the ``plans/`` folder beside a wads folder.

    Globs name built scenes only and are skipped. Returns what was built; raises
    `SceneNotFoundError` for a scene with no plan, or one whose plan fails to build.
    """
    built = []
    for name in filter(None, (part.strip() for part in scene.split(","))):
        if any(c in name for c in "*?[") or find_scene_config(name, wads_dir) is not None:
            continue
        plan, folder = _plan_for(name, wads_dir)
        result = build_scene(plan, folder)
        if not result.ok:
            raise SceneNotFoundError(f"scene {name!r}: building it failed: {result.error}")
        built.append(result)
    return built


def _plan_for(name: str, wads_dir: Path | None) -> tuple[Path, Path]:
    """The plan called ``name`` beside the first wads folder that has one, and that folder."""
    for folder in wads_dirs(wads_dir):
        plans = folder.parent / "plans"
        matches = [p for p in find_plans(plans) if p.stem == name] if plans.is_dir() else []
        if matches:
            return matches[0], folder
    raise not_found(name, wads_dir)


def _design_scene(
    plan: Path, options: BuildOptions
) -> tuple[SceneInfo, list[Loop], tuple[str, ...]]:
    """Plan -> mask -> grid -> placement and wall loops, all in memory."""
    try:
        source_bytes = plan.read_bytes()
    except OSError as error:
        raise PlanError(f"cannot read: {error.strerror}") from None
    mask = load_plan(plan, units_per_m=options.units_per_m, px_per_m=options.px_per_m)
    grid, grid_warnings = grid_from_mask(mask)
    marker = grid.plan_px_to_cell(*mask.goal_px) if mask.goal_px is not None else None
    placement = place(grid, marker)
    loops = wall_loops(grid.free, grid.cell)
    warnings = (*mask.warnings, *grid_warnings)
    info = SceneInfo(
        name=plan.stem,
        source=plan.name,
        source_sha256=hashlib.sha256(source_bytes).hexdigest(),
        grid=grid,
        placement=placement,
        px_per_m=mask.px_per_m,
        units_per_m=options.units_per_m if mask.px_per_m is not None else None,
        linedefs=sum(len(loop) for loop in loops),
        warnings=tuple(warnings),
        scale_source=mask.scale_source or None,
    )
    return info, loops, warnings


def _build_one(args: tuple[Path, Path, BuildOptions]) -> BuildResult:
    return build_scene(*args)


def build_folder(
    plans: Iterable[Path],
    out_dir: Path,
    options: BuildOptions = BuildOptions(),
    *,
    jobs: int | None = None,
    on_result: Callable[[BuildResult], None] | None = None,
) -> BatchResult:
    """Build many plans (in ``jobs`` processes), then write aliases and the index."""
    plans = list(plans)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = jobs or min(os.cpu_count() or 1, len(plans) or 1)
    batch = BatchResult()
    work = [(p, out_dir, options) for p in plans]
    if jobs == 1:
        results = map(_build_one, work)
    else:
        pool = ProcessPoolExecutor(max_workers=jobs)
        results = pool.map(_build_one, work)
    try:
        for result in results:
            batch.results.append(result)
            if on_result is not None:
                on_result(result)
    finally:
        if jobs != 1:
            pool.shutdown()
    built = {r.scene for r in batch.results if r.ok}
    for alias, scene in CANONICAL_SCENES.items():
        if scene in built and alias not in built:
            write_atomic(out_dir / f"{alias}.cfg", config_text(alias, f"{scene}.wad"))
            batch.aliases[alias] = scene
    _write_index(out_dir, batch)
    return batch


def _write_index(out_dir: Path, batch: BatchResult) -> None:
    """``index.json``: every scene in the folder and the canonical aliases."""
    index_path = out_dir / INDEX_FILE
    previous = json.loads(index_path.read_text()) if index_path.exists() else {}
    scenes = set(previous.get("scenes", [])) | {r.scene for r in batch.results if r.ok}
    scenes = sorted(s for s in scenes if (out_dir / f"{s}.json").exists())
    aliases = {**previous.get("aliases", {}), **batch.aliases}
    aliases = {a: s for a, s in sorted(aliases.items()) if s in scenes}
    text = json.dumps({"scenes": scenes, "aliases": aliases}, indent=1) + "\n"
    write_atomic(index_path, text)

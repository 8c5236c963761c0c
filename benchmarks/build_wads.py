"""How long `vin build-wads` takes on the shipped plans, and where the time goes.

Run: python benchmarks/build_wads.py [--plans plans] [--limit N]

Prints wall-clock seconds for the whole set on 1 and on all cores, with and
without the ViZDoom-rendered first-person preview, and as a baseline measured
in the same run the bare cost of starting ViZDoom on each built scene and
rendering one frame (what the preview must pay at least).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from vin_doom.build.scenes import BuildOptions, build_folder, find_plans
from vin_doom.data import SHIPPED_PLANS
from vin_doom.doom.engine import Engine


def timed_build(plans: list[Path], jobs: int, view: bool) -> tuple[float, Path]:
    out = Path(tempfile.mkdtemp(prefix="vin-bench-"))
    started = time.perf_counter()
    batch = build_folder(plans, out, BuildOptions(first_person_preview=view), jobs=jobs)
    seconds = time.perf_counter() - started
    if batch.failed:
        raise SystemExit(f"{len(batch.failed)} plan(s) failed: {batch.failed[0].error}")
    return seconds, out


def engine_baseline(out: Path, scenes: list[str]) -> float:
    started = time.perf_counter()
    for scene in scenes:
        with Engine(out / f"{scene}.cfg") as engine:
            engine.game.new_episode()
            engine.game.get_state()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=Path, default=SHIPPED_PLANS)
    parser.add_argument("--limit", type=int, default=0, help="only the first N plans")
    args = parser.parse_args()
    plans = find_plans(args.plans)[: args.limit or None]
    cores = os.cpu_count() or 1
    print(f"{len(plans)} plans, {cores} cores")
    rows = []
    for jobs in (1, cores):
        for view in (False, True):
            seconds, out = timed_build(plans, jobs, view)
            rows.append((jobs, view, seconds))
            print(
                f"  jobs={jobs} preview_view={view!s:5}  {seconds:6.1f} s  "
                f"{1000 * seconds / len(plans):6.0f} ms/plan"
            )
    baseline = engine_baseline(out, [p.stem for p in plans])
    serial_view = next(s for j, v, s in rows if j == 1 and v)
    parallel_view = next(s for j, v, s in rows if j == cores and v)
    print(f"baseline: ViZDoom start + one frame per scene, 1 core: {baseline:.1f} s")
    print(f"ratio build (1 core, with view) / baseline: {serial_view / baseline:.2f}")
    print(f"speed-up {cores} cores vs 1 (with view): {serial_view / parallel_view:.2f}x")


if __name__ == "__main__":
    main()

"""The paper's experiments (Section 5): training from scratch (Fig. 6) and transfer (Fig. 7).

Transfer ``SOURCE:TARGET`` (``2bed:1bed``; ``2bed+3bed:4bed`` for two sources), the
protocol of Sec. 5.2.2: the tutors of TS and ATS are trained in the source maze(s), then
each agent is trained in the target maze, TS and ATS starting from their tutor (fine-tuned,
or frozen with ``freeze_tutor``) and A2C from scratch, the baseline. From scratch ``SET``:
the three agents trained in the set's test maze. A set's maze is its canonical scene
(``1bed`` -> ``1bed-01``); the paper's test mazes are one per set too.

Choices the paper leaves open (`vin_doom.experiments.config.ExperimentConfig` holds the
settings; its ``train`` is the `A2CConfig` every run shares):

- One tutor per model and source, trained with seed 0 and shared by every seed of the target
  runs: the spread over seeds is then the spread of the fine-tuning, not of the tutor.
- Tutors are cached under ``<runs>/tutors/<model>-<source>-f<frames>/`` and reused by every
  experiment that needs the same tutor; a run folder that already holds a finished run of
  the same settings is reused, an unfinished one is resumed (`vin_doom.agents.trainer.train`).
- A finished run leaves its weights alone in ``policy.pt`` (`save_policy`, a third of the
  checkpoint), and a folder holding ``policy.pt``, ``progress.csv`` and ``eval.json`` counts as
  finished without its checkpoint: an experiment's runs can be committed, and one spread over
  machines or sessions summarised, without the optimizer state. Tutors are read from it.
- Each run is evaluated after training on ``eval_episodes`` episodes whose starts come from
  one seed shared by all runs (paired comparison).

Runs go through a process pool of ``jobs`` workers, and each run starts its own
``num_envs`` env workers: ``jobs * num_envs`` should not exceed the cores. With ``executor``
``ray`` they are Ray tasks instead, each asking for ``num_envs`` CPUs
(`vin_doom.experiments.executors`, which says what a cluster needs). Either way the tutors
finish before the runs that start from them, and the summary is made here from the run
folders.
Outputs land in the experiment folder: one folder per run (``progress.csv``,
``checkpoint.pt``, ``policy.pt``, ``eval.json``), ``curves.png`` (reward) and
``success.png`` (success rate), ``summary.json`` and ``summary.md``
(`vin_doom.experiments.results`).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vin_doom.agents.checkpoint import (
    CHECKPOINT_NAME,
    CheckpointError,
    load_checkpoint,
    save_policy,
)
from vin_doom.agents.config import TUTORED, A2CConfig
from vin_doom.agents.evaluate import evaluate
from vin_doom.agents.trainer import check_resumable, train
from vin_doom.experiments.config import ExperimentConfig
from vin_doom.experiments.executors import Executor, ExecutorError, open_executor
from vin_doom.experiments.results import (
    EVAL_NAME,
    plot_panels,
    summarize_panel,
    summary_markdown,
)
from vin_doom.files import write_atomic
from vin_doom.plans.sets import CANONICAL_SCENES, SETS

#: The four transfer pairs of the paper's Fig. 7.
PAPER_PAIRS = ("2bed:1bed", "2bed:4bed", "3bed:1bed", "3bed:4bed")
#: Seed of the evaluation episodes' starts, the same for every run.
EVAL_SEED = 100_000
#: A finished run's weights without the optimizer state (`save_policy`).
POLICY_NAME = "policy.pt"


@dataclass(frozen=True)
class RunSpec:
    """One training run (and its evaluation): a `vin train` plus `vin eval`."""

    model: str
    scene: str
    seed: int
    frames: int
    out: Path
    tutor: Path | None = None
    eval_scene: str | None = None

    def train_config(self, config: ExperimentConfig) -> A2CConfig:
        """The experiment's shared training settings with this run's own."""
        return dataclasses.replace(
            config.train,
            model=self.model,
            scene=self.scene,
            frames=self.frames,
            seed=self.seed,
            tutor=str(self.tutor) if self.tutor else None,
            freeze_tutor=config.train.freeze_tutor and self.tutor is not None,
            out=str(self.out),
        )


# -- names --------------------------------------------------------------------------------


def parse_pair(pair: str) -> tuple[tuple[str, ...], str]:
    """``"2bed+3bed:4bed"`` -> ``(("2bed", "3bed"), "4bed")``; ValueError when malformed."""
    source, sep, target = pair.partition(":")
    sources = tuple(s for s in source.split("+") if s)
    if not sep or not sources or not target or ":" in target:
        raise ValueError(f"transfer pair {pair!r}: expected SOURCE:TARGET such as 2bed:1bed")
    for name in (*sources, target):
        if name not in SETS:
            raise ValueError(f"transfer pair {pair!r}: {name!r} is not one of {', '.join(SETS)}")
    if target in sources:
        raise ValueError(f"transfer pair {pair!r}: the target is also a source")
    return sources, target


def parse_sets(text: str) -> tuple[str, ...]:
    """``"1bed,2bed"`` -> ``("1bed", "2bed")``; ValueError for an unknown set."""
    sets = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in sets if s not in SETS]
    if bad or not sets:
        raise ValueError(f"sets {text!r}: choose from {', '.join(SETS)}")
    return sets


def maze(set_name: str) -> str:
    """The scene a set's experiments run in: its canonical scene (``1bed`` -> ``1bed-01``)."""
    return CANONICAL_SCENES[set_name]


def source_scene(sources: Sequence[str]) -> str:
    """One source maze, or a scene set of several (one drawn per episode)."""
    return ",".join(maze(s) for s in sources)


# -- plans of runs --------------------------------------------------------------------------


def tutor_spec(model: str, sources: Sequence[str], config: ExperimentConfig) -> RunSpec:
    """The tutor run of ``model`` in ``sources``: seed 0, cached under ``<runs>/tutors``."""
    name = f"{model}-{'+'.join(sources)}-f{config.tutor_budget}"
    return RunSpec(
        model=model,
        scene=source_scene(sources),
        seed=0,
        frames=config.tutor_budget,
        out=config.runs_dir / "tutors" / name,
    )


def transfer_specs(pair: str, config: ExperimentConfig, out: Path) -> list[RunSpec]:
    """The target runs of one transfer pair (tutors: `tutor_spec`)."""
    sources, target = parse_pair(pair)
    specs = []
    for model in config.models:
        tutor = None
        if model in TUTORED:
            tutor = tutor_spec(model, sources, config).out / POLICY_NAME
        for seed in range(config.seeds):
            specs.append(
                RunSpec(
                    model, maze(target), seed, config.train.frames, out / f"{model}-s{seed}", tutor
                )
            )
    return specs


def scratch_specs(set_name: str, config: ExperimentConfig, out: Path) -> list[RunSpec]:
    """The from-scratch runs in one set's maze: every model, every seed."""
    return [
        RunSpec(model, maze(set_name), seed, config.train.frames, out / f"{model}-s{seed}")
        for model in config.models
        for seed in range(config.seeds)
    ]


# -- running ------------------------------------------------------------------------------


def run_one(spec: RunSpec, config: ExperimentConfig, progress: bool = False) -> Path:
    """Train ``spec`` unless its folder holds that run finished (its checkpoint, or its
    ``policy.pt`` alone); then save its weights and evaluate it, once each."""
    train_config = spec.train_config(config)
    checkpoint, policy = spec.out / CHECKPOINT_NAME, spec.out / POLICY_NAME
    evaluation = spec.out / EVAL_NAME
    updates = train_config.num_updates
    if checkpoint.exists():
        if updates_done(checkpoint, train_config) < updates:
            train(train_config, resume=True, progress=progress)
            for older in (evaluation, policy):  # they are of an older model
                older.unlink(missing_ok=True)
    elif policy.exists():
        done = updates_done(policy, train_config)
        if done < updates:
            raise CheckpointError(
                f"{policy}: the weights of an unfinished run (update {done} of {updates}) and "
                f"no {CHECKPOINT_NAME} to resume it from"
            )
    else:
        train(train_config, progress=progress)
    if not policy.exists():
        save_policy(checkpoint, policy)
    if config.eval_episodes and not evaluation.exists():
        result = evaluate(policy, spec.eval_scene or spec.scene, config.eval_episodes, EVAL_SEED)
        result.pop("per_episode", None)
        write_atomic(evaluation, json.dumps(result, indent=2, default=str))
    return spec.out


def updates_done(path: Path, config: A2CConfig) -> int:
    """The updates the checkpoint or policy at ``path`` has done; `CheckpointError` unless it
    was trained with ``config``'s settings."""
    data = load_checkpoint(path)
    check_resumable(data["config"], config, path)
    return int(data["update"])


def run_all(
    specs: Sequence[RunSpec],
    config: ExperimentConfig,
    *,
    say: Callable[[str], None] = lambda message: None,
    executor: Executor | None = None,
) -> list[Path]:
    """Run ``specs`` on ``executor`` (`vin_doom.experiments.executors`; each run asks for a
    CPU per env worker), or in this process one after another when None."""
    if executor is None:
        done = []
        for index, spec in enumerate(specs, 1):
            say(
                f"[{index}/{len(specs)}] {spec.model} in {spec.scene}, seed {spec.seed}: {spec.out}"
            )
            done.append(run_one(spec, config, progress=True))
        return done
    train = config.train.resolved()
    gpus = 1 if train.device == "cuda" else 0
    futures = {
        executor.submit(run_one, spec, config, cpus=train.num_envs, gpus=gpus): spec
        for spec in specs
    }
    for index, future in enumerate(concurrent.futures.as_completed(futures), 1):
        spec = futures[future]
        future.result()  # a failed run stops the experiment with its own error
        if not (spec.out / POLICY_NAME).is_file():
            raise ExecutorError(
                f"{spec.out}: the run finished elsewhere but its weights are not here: the "
                "run folders must be on a filesystem that this machine shares"
            )
        say(f"[{index}/{len(specs)}] done: {spec.model} in {spec.scene}, seed {spec.seed}")
    return [spec.out for spec in specs]


def _executor(config: ExperimentConfig) -> AbstractContextManager[Executor | None]:
    """The executor an experiment's stages share (None: this process, for one local job)."""
    return open_executor(config.executor, config.jobs, config.ray_address)


def _panel_runs(specs: Sequence[RunSpec]) -> dict[str, list[Path]]:
    runs: dict[str, list[Path]] = {}
    for spec in specs:
        runs.setdefault(spec.model, []).append(spec.out)
    return runs


def _finish(
    title: str,
    out: Path,
    panels: dict[str, list[RunSpec]],
    config: ExperimentConfig,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Summaries and figures of finished panels, written into ``out``."""
    budgets = {name: float(config.train.frames) for name in panels}
    runs = {name: _panel_runs(specs) for name, specs in panels.items()}
    summary = {
        "title": title,
        "settings": config.settings(),
        **(extra or {}),
        "panels": {
            name: summarize_panel(panel, budgets[name], config.thresholds)
            for name, panel in runs.items()
        },
    }
    out.mkdir(parents=True, exist_ok=True)
    plot_panels(runs, budgets, out / "curves.png")
    plot_panels(
        runs, budgets, out / "success.png", metric="success", ylabel="success rate (last 100)"
    )
    write_atomic(out / "summary.json", json.dumps(summary, indent=2))
    write_atomic(out / "summary.md", summary_markdown(summary))
    return summary


def transfer(
    pairs: Sequence[str],
    config: ExperimentConfig,
    out: Path | None = None,
    *,
    say: Callable[[str], None] = lambda message: None,
) -> Path:
    """Run the transfer experiment of each pair (tutors first), then summarise into ``out``
    (default ``<runs>/transfer-2bed-1bed``, or ``<runs>/transfer-paper`` for several)."""
    config.check()
    parsed = [parse_pair(p) for p in pairs]
    if out is None:
        slug = pairs[0].replace(":", "-") if len(pairs) == 1 else "paper"
        out = config.runs_dir / f"transfer-{slug}"
    tutors = {
        (model, sources): tutor_spec(model, sources, config)
        for sources, _ in parsed
        for model in config.models
        if model in TUTORED
    }
    panels = {}
    for pair in pairs:
        folder = out if len(pairs) == 1 else out / pair.replace(":", "-")
        panels[pair] = transfer_specs(pair, config, folder)
    say(f"{len(tutors)} tutor run(s) in the source maze(s), then the target runs")
    with _executor(config) as executor:
        run_all(list(tutors.values()), config, say=say, executor=executor)
        targets = [s for specs in panels.values() for s in specs]
        run_all(targets, config, say=say, executor=executor)
    extra = {"tutors": {f"{m}:{'+'.join(s)}": str(t.out) for (m, s), t in tutors.items()}}
    _finish(f"Transfer: {', '.join(pairs)}", out, panels, config, extra)
    return out


def scratch(
    sets: Sequence[str],
    config: ExperimentConfig,
    out: Path | None = None,
    *,
    say: Callable[[str], None] = lambda message: None,
) -> Path:
    """The three agents from scratch in each set's maze (Fig. 6), summarised into ``out``."""
    config.check()
    out = out or config.runs_dir / f"scratch-{'-'.join(sets)}"
    panels = {s: scratch_specs(s, config, out / s) for s in sets}
    with _executor(config) as executor:
        run_all([s for specs in panels.values() for s in specs], config, say=say, executor=executor)
    _finish(f"From scratch: {', '.join(sets)}", out, panels, config)
    return out

"""Reading training runs back: learning curves, the paper's summary metrics, figures, tables.

A run folder holds ``progress.csv`` (written by `vin_doom.agents.trainer.train`) and, once
evaluated, ``eval.json`` (`vin_doom.agents.evaluate.evaluate`). This module only reads them:
it knows nothing of how the runs were made (`vin_doom.experiments.paper` does).

Metrics of one run, all against *game frames* (agent steps x frame skip, all envs):

- ``final_success``, ``final_spl``: of the evaluation episodes after training when there
  are some, else of the last 100 training episodes;
- ``reward_auc``: the area under the training reward curve (the episodic return averaged
  over the last 100 episodes) divided by the frame budget, i.e. the mean return over
  training: higher means it learned sooner, the paper's "learns faster" in one number;
- ``frames_to_50``, ``frames_to_80`` (one per threshold, `threshold_key`): the first game
  frame at which the training success rate (last 100 episodes, once at least
  `MIN_EPISODES` have finished) reached the threshold; ``None`` if it never did. Training
  success, not evaluation success: the runs log it every few updates for free, while an
  evaluation curve would cost a greedy evaluation per point.

Over seeds each metric is reported as mean, standard deviation (ddof=1), min and max. The
speed-up of a tutored model (TS, ATS) over A2C is A2C's mean frames to a threshold over
the model's, with the spread of the ratio over every pair of their seeds.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vin_doom.agents.config import TUTORED
from vin_doom.agents.progress import PROGRESS_NAME

#: A run's evaluation after training, beside its ``progress.csv``.
EVAL_NAME = "eval.json"
#: Points of the common frame grid the seeds' curves are interpolated on.
GRID_POINTS = 200
#: Finished episodes before a success rate counts for `frames_to_threshold` (one lucky
#: first episode is a success rate of 1).
MIN_EPISODES = 20
#: How figures and tables name the models (`vin_doom.agents.config.MODELS`).
MODEL_LABELS = {"a2c": "A2C", "ts": "TS", "ats": "ATS"}
MODEL_COLOURS = {"a2c": "tab:blue", "ts": "tab:green", "ats": "tab:red"}
#: Curve metrics that are rates in [0, 1].
RATES = ("success", "spl")


@dataclass(frozen=True)
class Curve:
    """One run's learning curve, one point per logged update."""

    frames: np.ndarray
    reward: np.ndarray
    success: np.ndarray
    spl: np.ndarray
    episodes: np.ndarray

    def at(self, grid: np.ndarray, metric: str, min_episodes: int = 1) -> np.ndarray:
        """``metric`` interpolated on ``grid``; NaN before ``min_episodes`` have finished and
        after the run's last logged point (a shorter run is not extended flat)."""
        values = getattr(self, metric)
        known = np.isfinite(values) & (self.episodes >= min_episodes)
        if not known.any():
            return np.full(len(grid), np.nan)
        out = np.interp(grid, self.frames[known], values[known])
        out[(grid < self.frames[known][0]) | (grid > self.frames[known][-1])] = np.nan
        return out


def read_curve(progress: Path) -> Curve:
    """The curve in a ``progress.csv``; ValueError (naming the file) if it has no rows."""
    with Path(progress).open(newline="") as file:
        rows = list(csv.DictReader(file))
    if not rows:
        raise ValueError(f"{progress}: no training rows yet")

    def column(name: str) -> np.ndarray:
        return np.array([float(r[name]) if r[name] not in ("", "nan") else np.nan for r in rows])

    return Curve(
        frames=column("game_frames"),
        reward=column("episodic_return"),
        success=column("success_rate"),
        spl=column("spl"),
        episodes=column("episodes"),
    )


def frames_to_threshold(
    curve: Curve, threshold: float, min_episodes: int = MIN_EPISODES
) -> float | None:
    """First game frame at which the success rate, over at least ``min_episodes`` finished
    episodes, reached ``threshold``; None if never."""
    counted = curve.episodes >= min_episodes
    reached = np.flatnonzero(counted & (np.nan_to_num(curve.success, nan=-1.0) >= threshold))
    return float(curve.frames[reached[0]]) if len(reached) else None


def reward_auc(curve: Curve, budget: float) -> float:
    """Area under the reward curve over ``[0, budget]`` frames, divided by ``budget``.

    Before the first finished episode the curve counts as its first known value: no run is
    rewarded or punished for the length of its first episode.
    """
    grid = np.linspace(0.0, budget, GRID_POINTS)
    values = curve.at(grid, "reward")
    known = np.isfinite(values)
    if not known.any():
        return float("nan")
    values[~known & (grid < grid[known][0])] = values[known][0]
    values = np.where(np.isfinite(values), values, values[known][-1])
    return float(np.trapezoid(values, grid) / budget)


def threshold_key(threshold: float) -> str:
    """The metric of the frames to ``threshold``: ``frames_to_80`` for 0.8."""
    return f"frames_to_{round(threshold * 100)}"


def run_metrics(run_dir: Path, budget: float, thresholds: Sequence[float]) -> dict[str, Any]:
    """The metrics of one run folder (see the module docstring)."""
    curve = read_curve(run_dir / PROGRESS_NAME)
    metrics: dict[str, Any] = {
        "run": str(run_dir),
        "frames": float(curve.frames[-1]),
        "train_success": _finite(curve.success[-1]),
        "train_spl": _finite(curve.spl[-1]),
        "reward_auc": reward_auc(curve, budget),
        **{threshold_key(t): frames_to_threshold(curve, t) for t in thresholds},
    }
    evaluation = run_dir / EVAL_NAME
    if evaluation.is_file():
        data = json.loads(evaluation.read_text())
        metrics["eval_episodes"] = data["episodes"]
        metrics["final_success"] = data["success_rate"]["mean"]
        metrics["final_spl"] = data["spl"]["mean"]
    else:
        metrics["eval_episodes"] = 0
        metrics["final_success"] = metrics["train_success"]
        metrics["final_spl"] = metrics["train_spl"]
    return metrics


def spread(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, sd (ddof=1), min, max and n of the known values; ``missing`` counts Nones."""
    known = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    out: dict[str, Any] = {"n": len(known), "missing": len(values) - len(known)}
    if len(known):
        out.update(
            mean=float(known.mean()),
            sd=float(known.std(ddof=1)) if len(known) > 1 else 0.0,
            min=float(known.min()),
            max=float(known.max()),
        )
    return out


METRICS = ("final_success", "final_spl", "reward_auc")


def summarize_panel(
    runs: Mapping[str, Sequence[Path]], budget: float, thresholds: Sequence[float]
) -> dict[str, Any]:
    """Per model: each seed's metrics and their spread; each tutored model's speed-ups over
    A2C, per threshold."""
    keys = [threshold_key(t) for t in thresholds]
    models: dict[str, Any] = {}
    for model, run_dirs in runs.items():
        per_run = [run_metrics(d, budget, thresholds) for d in run_dirs]
        models[model] = {
            "runs": per_run,
            **{m: spread([r[m] for r in per_run]) for m in (*METRICS, *keys)},
        }
    speedups = {
        model: {key: speedup(models[model]["runs"], models["a2c"]["runs"], key, budget)
                for key in keys}
        for model in TUTORED
        if model in models and "a2c" in models
    }  # fmt: skip
    return {"models": models, "speedups": speedups}


def speedup(
    runs: Sequence[Mapping[str, Any]],
    a2c_runs: Sequence[Mapping[str, Any]],
    key: str,
    budget: float,
) -> dict[str, Any]:
    """A2C's mean frames to a threshold (metric ``key``) over the model's, and the spread of
    that ratio over every (A2C seed, model seed) pair.

    A seed that never reached the threshold counts as the budget, which makes the ratio a
    bound rather than an estimate: ``kind`` says which (``estimate``, ``lower_bound`` when
    only A2C has such seeds, ``upper_bound`` when only the model has, ``undefined``
    otherwise).
    """

    def frames(of: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, bool]:
        values = [r[key] for r in of]
        censored = any(v is None for v in values)
        return np.array([budget if v is None else v for v in values], dtype=float), censored

    model, model_censored = frames(runs)
    a2c, a2c_censored = frames(a2c_runs)
    kind = {
        (False, False): "estimate",
        (False, True): "lower_bound",
        (True, False): "upper_bound",
        (True, True): "undefined",
    }[(model_censored, a2c_censored)]
    pairs = [a / m for a in a2c for m in model if m > 0]
    ratio = float(a2c.mean() / model.mean()) if model.mean() > 0 else None
    return {"frames_ratio": ratio, "kind": kind, "pairs": spread(pairs)}


# -- figures ------------------------------------------------------------------------------


def plot_panels(
    panels: Mapping[str, Mapping[str, Sequence[Path]]],
    budgets: Mapping[str, float],
    path: Path,
    *,
    metric: str = "reward",
    ylabel: str = "episodic reward (last 100 episodes)",
) -> Path:
    """One panel per experiment (2 columns when there are several, as the paper's Fig. 6
    and 7): per model the mean over seeds, a band of +-1 sd and each seed as a thin line,
    against game frames, from the point where `MIN_EPISODES` episodes have finished.

    A rate's band stops at 0 and 1: seeds that split into learners and non-learners give
    an sd that would otherwise reach past both."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vin_doom.files import atomic_path

    names = list(panels)
    columns = 1 if len(names) == 1 else 2
    rows = math.ceil(len(names) / columns)
    figure, axes = plt.subplots(
        rows, columns, figsize=(5.2 * columns, 3.6 * rows), squeeze=False, constrained_layout=True
    )
    for axis, name in zip(axes.flat, names, strict=False):
        grid = np.linspace(0.0, budgets[name], GRID_POINTS)
        for model, run_dirs in panels[name].items():
            curves = np.array(
                [read_curve(d / PROGRESS_NAME).at(grid, metric, MIN_EPISODES) for d in run_dirs]
            )
            # All-NaN columns (before any seed finished an episode) are expected, not news.
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", category=RuntimeWarning)
                mean = np.nanmean(curves, axis=0)
                sd = np.nanstd(curves, axis=0, ddof=1) if len(curves) > 1 else 0 * mean
            colour = MODEL_COLOURS.get(model)
            seeds = f"{len(run_dirs)} seed{'s' if len(run_dirs) > 1 else ''}"
            label = f"{MODEL_LABELS.get(model, model)} ({seeds})"
            low, high = mean - sd, mean + sd
            if metric in RATES:
                low, high = np.clip(low, 0.0, 1.0), np.clip(high, 0.0, 1.0)
            axis.plot(grid, mean, color=colour, label=label, linewidth=1.6)
            axis.fill_between(grid, low, high, color=colour, alpha=0.15, linewidth=0)
            if len(curves) > 1:
                axis.plot(grid, curves.T, color=colour, linewidth=0.6, alpha=0.5)
        axis.set_title(name)
        axis.set_xlabel("game frames")
        axis.set_ylabel(ylabel)
        axis.grid(alpha=0.3)
        axis.legend(loc="best", fontsize="small")
    for axis in list(axes.flat)[len(names) :]:
        axis.set_visible(False)
    with atomic_path(Path(path)) as temporary:
        figure.savefig(temporary, dpi=120, format=Path(path).suffix.lstrip(".") or "png")
    plt.close(figure)
    return Path(path)


# -- tables -------------------------------------------------------------------------------


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """``summary.md``: the settings, then one table per panel, then the speed-ups."""
    settings = summary["settings"]
    thresholds = [float(t) for t in settings["thresholds"]]
    lines = [
        f"# {summary['title']}",
        "",
        "Settings: " + ", ".join(f"{k}={_setting(v)}" for k, v in settings.items()),
        "",
        "Figures are mean ± sd over seeds [min, max]. Frames are game frames (agent steps x "
        "frame skip, all envs). Final success and SPL: "
        + (
            f"{settings['eval_episodes']} evaluation episodes per run after training"
            if settings.get("eval_episodes")
            else "the last 100 training episodes"
        )
        + "; AUC: mean training reward over the budget; frames to X%: first frame the "
        "training success rate (last 100 episodes) reached X%, 'n/k' seeds reached it.",
        "",
    ]
    for name, panel in summary["panels"].items():
        lines += [f"## {name}", "", *_panel_table(panel, thresholds)]
        lines += _speedup_lines(panel.get("speedups", {}), thresholds)
        lines.append("")
    return "\n".join(lines)


def _panel_table(panel: Mapping[str, Any], thresholds: Sequence[float]) -> list[str]:
    heads = "".join(f" frames to {t:.0%} |" for t in thresholds)
    lines = [
        f"| model | seeds | final success | final SPL | reward AUC |{heads}",
        "| --- | --- | --- | --- | --- |" + " --- |" * len(thresholds),
    ]
    for model, data in panel["models"].items():
        cells = ""
        for threshold in thresholds:
            frames = data[threshold_key(threshold)]
            cells += f" {_fmt(frames, integer=True)} ({frames['n']}/{len(data['runs'])}) |"
        lines.append(
            f"| {MODEL_LABELS.get(model, model)} | {len(data['runs'])} | "
            f"{_fmt(data['final_success'])} | {_fmt(data['final_spl'])} | "
            f"{_fmt(data['reward_auc'])} |{cells}"
        )
    return lines


def _speedup_lines(
    speedups: Mapping[str, Mapping[str, Any]], thresholds: Sequence[float]
) -> list[str]:
    if not speedups:
        return []
    bound = {"estimate": "", "lower_bound": " (at least)", "upper_bound": " (at most)"}
    lines = [
        "",
        "Speed-up over A2C: A2C's mean frames to X% / the model's; over every pair of seeds "
        "the ratio's mean ± sd [min, max]. A seed that never reached X% counts as the budget.",
        "",
    ]
    for model, per_key in speedups.items():
        cells = []
        for threshold in thresholds:
            data = per_key[threshold_key(threshold)]
            if data["kind"] == "undefined" or data["frames_ratio"] is None:
                cells.append(f"to {threshold:.0%}: undefined (seeds of both missed it)")
            else:
                cells.append(
                    f"to {threshold:.0%}: {data['frames_ratio']:.2f}x{bound[data['kind']]} "
                    f"(pairs {_fmt(data['pairs'])})"
                )
        lines.append(f"- {MODEL_LABELS.get(model, model)}: " + "; ".join(cells))
    return lines


def _setting(value: Any) -> str:
    return ",".join(str(v) for v in value) if isinstance(value, list | tuple) else str(value)


def _fmt(stats: Mapping[str, Any], *, integer: bool = False) -> str:
    if not stats.get("n"):
        return "-"
    if integer:
        return (
            f"{stats['mean']:,.0f} ± {stats['sd']:,.0f} [{stats['min']:,.0f}, {stats['max']:,.0f}]"
        )
    return f"{stats['mean']:.2f} ± {stats['sd']:.2f} [{stats['min']:.2f}, {stats['max']:.2f}]"


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None

"""Summary metrics, tables and figures of training runs (pure: synthetic progress.csv files)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from vin_doom.agents.progress import CSV_FIELDS
from vin_doom.experiments.results import (
    frames_to_threshold,
    plot_panels,
    read_curve,
    reward_auc,
    run_metrics,
    speedup,
    spread,
    summarize_panel,
    summary_markdown,
)


def write_run(
    folder: Path, frames, reward, success, spl=None, evaluation=None, episodes=None
) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "progress.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, CSV_FIELDS)
        writer.writeheader()
        for i, (f, r, s) in enumerate(zip(frames, reward, success, strict=True)):
            row = {k: 0 for k in CSV_FIELDS}
            row.update(
                update=i + 1,
                game_frames=f,
                episodic_return=r,
                success_rate=s,
                spl=(spl[i] if spl else float(s) / 2),
                episodes=(episodes[i] if episodes else (i + 1) * 20),
            )
            writer.writerow(row)
    if evaluation is not None:
        (folder / "eval.json").write_text(json.dumps(evaluation))
    return folder


def test_read_curve_keeps_nan_before_the_first_episode_and_after_the_end(tmp_path: Path) -> None:
    run = write_run(tmp_path / "r", [100, 200, 300], ["nan", 1.0, 2.0], ["nan", 0.0, 0.5])
    curve = read_curve(run / "progress.csv")
    assert np.isnan(curve.reward[0]) and curve.reward[2] == 2.0
    grid = np.array([50.0, 200.0, 250.0, 300.0, 400.0])
    values = curve.at(grid, "reward")
    assert np.isnan(values[0]) and values[1] == 1.0 and values[2] == pytest.approx(1.5)
    assert values[3] == 2.0 and np.isnan(values[4])  # a shorter run is not extended flat


def test_empty_progress_names_the_file(tmp_path: Path) -> None:
    run = write_run(tmp_path / "empty", [], [], [])
    with pytest.raises(ValueError, match=r"empty.*no training rows"):
        read_curve(run / "progress.csv")


def test_frames_to_threshold_is_the_first_crossing(tmp_path: Path) -> None:
    run = write_run(tmp_path / "r", [10, 20, 30, 40], [0, 0, 0, 0], [0.1, 0.6, 0.4, 0.9])
    curve = read_curve(run / "progress.csv")
    assert frames_to_threshold(curve, 0.5) == 20
    assert frames_to_threshold(curve, 0.95) is None


def test_frames_to_threshold_ignores_a_lucky_first_episode(tmp_path: Path) -> None:
    # The first row: one episode, a success.
    run = write_run(tmp_path / "r", [10, 20, 30], [0, 0, 0], [1.0, 0.2, 0.9], episodes=[1, 40, 60])
    assert frames_to_threshold(read_curve(run / "progress.csv"), 0.8) == 30


def test_reward_auc_is_the_mean_reward_over_the_budget(tmp_path: Path) -> None:
    flat = read_curve(write_run(tmp_path / "a", [0, 1000], [3.0, 3.0], [0, 0]) / "progress.csv")
    assert reward_auc(flat, 1000) == pytest.approx(3.0)
    ramp = read_curve(write_run(tmp_path / "b", [0, 1000], [0.0, 2.0], [0, 0]) / "progress.csv")
    assert reward_auc(ramp, 1000) == pytest.approx(1.0, rel=1e-3)
    # A run that stopped early is extended by its last value, not by zeros.
    short = read_curve(write_run(tmp_path / "c", [0, 500], [2.0, 2.0], [0, 0]) / "progress.csv")
    assert reward_auc(short, 1000) == pytest.approx(2.0)


def test_spread_counts_missing_values() -> None:
    stats = spread([1.0, 3.0, None])
    assert stats == {
        "n": 2,
        "missing": 1,
        "mean": 2.0,
        "sd": pytest.approx(math.sqrt(2)),
        "min": 1.0,
        "max": 3.0,
    }
    assert spread([None]) == {"n": 0, "missing": 1}


def test_run_metrics_prefer_the_evaluation(tmp_path: Path) -> None:
    evaluation = {"episodes": 20, "success_rate": {"mean": 0.75}, "spl": {"mean": 0.5}}
    run = write_run(tmp_path / "r", [100, 200], [1, 2], [0.2, 0.4], evaluation=evaluation)
    metrics = run_metrics(run, 200, (0.3, 0.5))
    assert metrics["final_success"] == 0.75 and metrics["train_success"] == 0.4
    assert metrics["frames_to_30"] == 200 and metrics["eval_episodes"] == 20
    assert metrics["frames_to_50"] is None


def fast_and_slow(tmp_path: Path) -> dict[str, list[Path]]:
    frames = [0, 250, 500, 750, 1000]
    runs: dict[str, list[Path]] = {"a2c": [], "ats": []}
    for seed in range(2):
        runs["ats"].append(
            write_run(tmp_path / f"ats-{seed}", frames, [0, 2, 4, 5, 5], [0, 0.5, 0.8, 0.9, 0.9])
        )
        runs["a2c"].append(
            write_run(tmp_path / f"a2c-{seed}", frames, [0, 0, 1, 2, 3], [0, 0.1, 0.2, 0.5, 0.6])
        )
    return runs


def test_panel_summary_and_speedup(tmp_path: Path) -> None:
    panel = summarize_panel(fast_and_slow(tmp_path), 1000, (0.5, 0.8))
    assert panel["models"]["ats"]["frames_to_50"]["mean"] == 250
    assert panel["models"]["a2c"]["frames_to_50"]["mean"] == 750
    assert panel["models"]["ats"]["frames_to_80"]["mean"] == 500
    assert panel["models"]["a2c"]["frames_to_80"] == {"n": 0, "missing": 2}
    assert list(panel["speedups"]) == ["ats"]  # no TS in this panel
    to_50 = panel["speedups"]["ats"]["frames_to_50"]
    assert to_50["frames_ratio"] == 3.0 and to_50["kind"] == "estimate"
    assert to_50["pairs"]["mean"] == 3.0 and to_50["pairs"]["n"] == 4
    assert (
        panel["models"]["ats"]["reward_auc"]["mean"] > panel["models"]["a2c"]["reward_auc"]["mean"]
    )


def test_speedup_is_a_bound_when_a2c_never_reached(tmp_path: Path) -> None:
    runs = fast_and_slow(tmp_path)
    panel = summarize_panel(runs, 1000, (0.85,))  # ATS reaches 0.85 at 750; A2C never
    to_85 = panel["speedups"]["ats"]["frames_to_85"]
    assert to_85["kind"] == "lower_bound"
    assert to_85["frames_ratio"] == pytest.approx(1000 / 750)


def test_speedup_spread_is_over_every_pair_of_seeds() -> None:
    model = [{"k": 100.0}, {"k": 200.0}]
    a2c = [{"k": 400.0}, {"k": None}]  # the second never reached: counts as the budget
    data = speedup(model, a2c, "k", budget=800)
    assert data["frames_ratio"] == pytest.approx(600 / 150) and data["kind"] == "lower_bound"
    assert data["pairs"]["min"] == 2.0 and data["pairs"]["max"] == 8.0
    assert data["pairs"]["mean"] == pytest.approx((4 + 2 + 8 + 4) / 4)


def test_markdown_and_figure(tmp_path: Path) -> None:
    runs = fast_and_slow(tmp_path)
    summary = {
        "title": "Transfer: 2bed:1bed",
        "settings": {"frames": 1000, "thresholds": [0.5, 0.8], "eval_episodes": 0},
        "panels": {"2bed:1bed": summarize_panel(runs, 1000, (0.5, 0.8))},
    }
    text = summary_markdown(summary)
    assert "| ATS | 2 |" in text and "(2/2)" in text and "(0/2)" in text
    assert "thresholds=0.5,0.8" in text and "frames to 80% |" in text
    assert "- ATS: to 50%: 3.00x (pairs 3.00" in text and "to 80%: 2.00x (at least)" in text
    figure = plot_panels(
        {"2bed:1bed": runs, "3bed:1bed": runs},
        {"2bed:1bed": 1000, "3bed:1bed": 1000},
        tmp_path / "curves.png",
    )
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rates = plot_panels(
        {"2bed:1bed": runs}, {"2bed:1bed": 1000}, tmp_path / "s.png", metric="success"
    )
    assert rates.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".curves.png*"))

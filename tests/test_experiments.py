"""The experiments' plans of runs (pure) and a real tiny transfer and from-scratch run."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from vin_doom.agents.checkpoint import CheckpointError
from vin_doom.agents.config import A2CConfig
from vin_doom.experiments.config import ExperimentConfig
from vin_doom.experiments.paper import (
    parse_pair,
    parse_sets,
    run_one,
    scratch,
    source_scene,
    transfer,
    transfer_specs,
    tutor_spec,
)


def test_parse_pair() -> None:
    assert parse_pair("2bed:1bed") == (("2bed",), "1bed")
    assert parse_pair("2bed+3bed:4bed") == (("2bed", "3bed"), "4bed")
    for bad in ("2bed", "2bed:", ":1bed", "2bed:1bed:3bed", "5bed:1bed", "1bed:1bed"):
        with pytest.raises(ValueError, match="transfer pair"):
            parse_pair(bad)


def test_parse_sets() -> None:
    assert parse_sets("1bed, 4bed") == ("1bed", "4bed")
    with pytest.raises(ValueError, match="choose from"):
        parse_sets("1bed,6bed")


def test_transfer_plan_shares_one_cached_tutor_per_model(tmp_path: Path) -> None:
    config = ExperimentConfig(seeds=2, runs_dir=tmp_path, tutor_frames=1000)
    specs = transfer_specs("2bed:1bed", config, tmp_path / "t")
    assert [(s.model, s.seed) for s in specs] == [
        ("a2c", 0), ("a2c", 1), ("ts", 0), ("ts", 1), ("ats", 0), ("ats", 1)
    ]  # fmt: skip
    assert all(s.scene == "1bed-01" for s in specs)
    assert [s.tutor for s in specs if s.model == "a2c"] == [None, None]
    ats_tutor = tutor_spec("ats", ("2bed",), config)
    assert {s.tutor for s in specs if s.model == "ats"} == {ats_tutor.out / "policy.pt"}
    assert ats_tutor.scene == "2bed-01" and ats_tutor.out.name == "ats-2bed-f1000"
    assert source_scene(("2bed", "3bed")) == "2bed-01,3bed-01"


def test_config_rejects_nonsense() -> None:
    for bad in (
        {"models": ("a2c", "dqn")},
        {"seeds": 0},
        {"thresholds": (0.5, 1.5)},
        {"thresholds": ()},
    ):
        with pytest.raises(ValueError):
            ExperimentConfig(**bad).check()


def test_runs_share_the_training_settings_and_set_their_own(tmp_path: Path) -> None:
    train = A2CConfig(frames=1000, gamma=0.9, freeze_tutor=True)
    config = ExperimentConfig(train=train, seeds=1, runs_dir=tmp_path)
    runs = {s.model: s.train_config(config) for s in transfer_specs("2bed:1bed", config, tmp_path)}
    assert {r.gamma for r in runs.values()} == {0.9} and {r.frames for r in runs.values()} == {1000}
    assert runs["ats"].freeze_tutor and not runs["a2c"].freeze_tutor  # a2c has no tutor
    assert runs["a2c"].tutor is None and runs["ats"].tutor.endswith("ats-2bed-f1000/policy.pt")
    assert runs["ts"].out == str(tmp_path / "ts-s0") and runs["ts"].scene == "1bed-01"


def test_settings_record_the_summary_keys_and_any_changed_training_setting() -> None:
    assert list(ExperimentConfig().settings()) == [
        "frames", "tutor_frames", "seeds", "models", "num_envs", "num_steps", "lr", "shaping",
        "freeze_tutor", "thresholds", "eval_episodes", "jobs", "runs_dir",
    ]  # fmt: skip
    settings = ExperimentConfig(train=A2CConfig(frames=300, gamma=0.9)).settings()
    assert settings["frames"] == settings["tutor_frames"] == 300 and settings["gamma"] == 0.9


def test_cli_experiment_options_land_in_the_config(tmp_path: Path, monkeypatch) -> None:
    """In-process, the experiment replaced: each option sets its field, and the defaults of
    `vin eval --paper` are `ExperimentConfig`'s."""
    from typer.testing import CliRunner
    from vin_doom.cli import app

    from vin_doom.experiments import paper

    seen = {}

    def fake_transfer(pairs, config, out=None, *, say):
        seen.update(pairs=pairs, config=config, out=out)
        (tmp_path / "summary.md").write_text("## summary\n")
        return tmp_path

    monkeypatch.setattr(paper, "transfer", fake_transfer)
    result = CliRunner().invoke(app, ["eval", "--paper"])
    assert result.exit_code == 0, result.output
    assert seen["config"] == ExperimentConfig() and seen["pairs"] == list(paper.PAPER_PAIRS)
    args = [
        "eval", "--transfer", "2bed:1bed, 3bed:1bed", "--frames", "1000", "--envs", "1",
        "--steps", "5", "--freeze-tutor", "--tutor-frames", "2000", "--seeds", "2",
        "--models", "a2c,ats", "--jobs", "2", "--thresholds", "0.7,0.9", "--episodes", "7",
        "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "t"), "--algo", "a2c",
        "--shaping", "0", "--checkpoint-every", "3",
    ]  # fmt: skip
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    train = A2CConfig(
        frames=1000,
        num_envs=1,
        num_steps=5,
        freeze_tutor=True,
        algo="a2c",
        shaping=0.0,
        checkpoint_every=3,
    )
    assert seen["config"] == ExperimentConfig(
        train=train, tutor_frames=2000, seeds=2, models=("a2c", "ats"), thresholds=(0.7, 0.9),
        eval_episodes=7, jobs=2, runs_dir=tmp_path / "runs",
    )  # fmt: skip
    assert seen["pairs"] == ["2bed:1bed", "3bed:1bed"] and seen["out"] == tmp_path / "t"
    assert "## summary" in result.output


def test_cli_bad_thresholds_are_one_line_errors(tmp_path: Path) -> None:
    from typer.testing import CliRunner
    from vin_doom.cli import app

    runs = ["--runs", str(tmp_path / "runs")]
    for typed, reason in (("0.5,x", "separated by commas"), ("0.5,1.5", "in (0, 1]")):
        result = CliRunner().invoke(
            app, ["eval", "--scratch", "1bed", "--thresholds", typed, *runs]
        )
        assert result.exit_code == 1 and reason in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "runs").exists()  # nothing started


def tiny(runs_dir: Path, num_steps: int = 5, **changes) -> ExperimentConfig:
    """160 frames a run, one seed, one env worker, one evaluation episode."""
    train = A2CConfig(frames=160, num_envs=1, num_steps=num_steps)
    return ExperimentConfig(
        train=train, tutor_frames=160, seeds=1, eval_episodes=1, runs_dir=runs_dir, **changes
    )


@pytest.mark.engine
def test_tiny_transfer_writes_every_output_and_reuses_runs(tmp_path: Path) -> None:
    config = tiny(tmp_path)
    out = transfer(["2bed:1bed"], config)
    assert out == tmp_path / "transfer-2bed-1bed"
    for name in ("curves.png", "success.png", "summary.md", "summary.json"):
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    panel = summary["panels"]["2bed:1bed"]
    assert set(panel["models"]) == {"a2c", "ts", "ats"}
    assert panel["models"]["ats"]["runs"][0]["eval_episodes"] == 1
    for name in ("checkpoint.pt", "policy.pt"):
        assert (tmp_path / "tutors" / "ats-2bed-f160" / name).is_file()
    for model in ("a2c", "ts", "ats"):
        assert (out / f"{model}-s0" / "progress.csv").is_file()
    # A second call finds every run finished: nothing is trained again.
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/checkpoint.pt")}
    transfer(["2bed:1bed"], config)
    assert stamps == {p: p.stat().st_mtime_ns for p in out.glob("*/checkpoint.pt")}
    # A folder that kept its policy.pt, progress.csv and eval.json alone (as committed, or
    # copied from another machine) is finished too: the summary is remade from it.
    for checkpoint in [*out.glob("*/checkpoint.pt"), *tmp_path.glob("tutors/*/checkpoint.pt")]:
        checkpoint.unlink()
    (out / "summary.json").unlink()
    transfer(["2bed:1bed"], config)
    assert json.loads((out / "summary.json").read_text())["panels"] == summary["panels"]
    assert not list(tmp_path.rglob("checkpoint.pt"))


@pytest.mark.engine
def test_run_with_other_settings_in_the_folder_is_refused(tmp_path: Path) -> None:
    config = tiny(tmp_path)
    spec = tutor_spec("a2c", ("1bed",), config)
    run_one(spec, config)
    changed = tiny(tmp_path, num_steps=4)
    with pytest.raises(Exception, match="num_steps"):
        run_one(spec, changed)
    (spec.out / "checkpoint.pt").unlink()  # the weights alone are checked the same way
    with pytest.raises(CheckpointError, match="num_steps"):
        run_one(spec, changed)
    longer = dataclasses.replace(config, tutor_frames=320)
    with pytest.raises(CheckpointError, match=r"unfinished run .* no checkpoint\.pt"):
        run_one(dataclasses.replace(spec, frames=320), longer)


@pytest.mark.engine
def test_tiny_scratch_two_sets_two_jobs(tmp_path: Path) -> None:
    config = tiny(tmp_path, jobs=2, models=("a2c", "ats"))
    out = scratch(["1bed", "2bed"], config)
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["panels"]) == ["1bed", "2bed"]
    assert (out / "2bed" / "ats-s0" / "eval.json").is_file()
    assert "## 2bed" in (out / "summary.md").read_text()


@pytest.mark.engine
def test_cli_paper_transfer_at_a_tiny_budget(tmp_path: Path) -> None:
    from conftest import vin

    cwd = tmp_path / "cwd"
    cwd.mkdir()
    result = vin(
        "eval", "--paper", "--frames", "160", "--seeds", "1", "--envs", "1", "--steps", "5",
        "--episodes", "1", "--models", "a2c,ats", "--runs", str(tmp_path / "runs"), cwd=cwd,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    out = tmp_path / "runs" / "transfer-paper"
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["panels"]) == ["2bed:1bed", "2bed:4bed", "3bed:1bed", "3bed:4bed"]
    assert (out / "3bed-4bed" / "ats-s0" / "eval.json").is_file()
    assert sorted(p.name for p in (tmp_path / "runs" / "tutors").iterdir()) == [
        "ats-2bed-f160",
        "ats-3bed-f160",
    ]  # one tutor per source, shared by both of its pairs
    assert "## 3bed:4bed" in result.stdout
    assert list(cwd.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--transfer", "5bed:1bed"], "'5bed' is not one of"),
        (["--transfer", "2bed:1bed", "--scratch", "1bed"], "exclude each other"),
        (["--scratch", "1bed,9bed"], "choose from"),
        (["--transfer", "2bed:1bed", "--models", "a2c,dqn"], "models must be"),
        ([], "give --checkpoint"),
    ],
)
def test_cli_experiment_errors_are_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    from conftest import error_lines, vin

    result = vin("eval", *args, "--runs", str(tmp_path / "runs"), cwd=tmp_path)
    assert result.returncode == 1
    assert error_lines(result) == [result.stderr.strip()] and message in result.stderr
    assert not (tmp_path / "runs").exists()

"""`vin train` and `vin eval` as a user runs them: real subprocesses, real ViZDoom."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from conftest import error_lines, vin
from typer.testing import CliRunner

from vin_doom.agents.config import A2CConfig


@pytest.mark.engine
def test_train_then_eval_ats_on_1bed(tmp_path):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    run = tmp_path / "run"
    result = vin(
        "train", "--model", "ats", "--scene", "1bed", "--frames", "2000", "--envs", "2",
        "--steps", "5", "--out", str(run), cwd=cwd,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "50 updates (500 agent steps, 2000 game frames)" in result.stderr
    with (run / "progress.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert rows and int(rows[-1]["game_frames"]) == 2000 and float(rows[-1]["fps"]) > 0
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run)).Reload()
    assert {"charts/SPS", "losses/value_loss", "losses/entropy"} <= set(events.Tags()["scalars"])
    assert events.Scalars("charts/SPS")[-1].step == 500  # agent steps, as CleanRL
    data = torch.load(run / "checkpoint.pt", weights_only=True)
    assert data["model"] == "ats" and data["update"] == 50

    result = vin("eval", "--checkpoint", str(run / "checkpoint.pt"), "--episodes", "3", cwd=cwd)
    assert result.returncode == 0, result.stderr
    assert "3 episodes" in result.stdout
    assert any(line.startswith("success") for line in result.stdout.splitlines())
    assert any(line.startswith("SPL") for line in result.stdout.splitlines())

    (tmp_path / "bad.pt").write_bytes(b"\x00garbage")
    result = vin("eval", "--checkpoint", str(tmp_path / "bad.pt"), cwd=cwd)
    assert result.returncode == 1
    assert error_lines(result) == [result.stderr.strip()], result.stderr
    assert "not a readable checkpoint" in result.stderr

    result = vin("train", "--model", "ts", "--out", str(run), "--resume", cwd=cwd)
    assert result.returncode == 1
    assert error_lines(result) == [result.stderr.strip()], result.stderr
    assert "model='ats', not 'ts'" in result.stderr
    assert sorted(p.name for p in cwd.iterdir()) == []


@pytest.mark.engine
def test_train_and_eval_in_colour(tmp_path):
    run = tmp_path / "run"
    result = vin(
        "train", "--model", "a2c", "--scene", "1bed", "--frames", "160", "--envs", "1",
        "--steps", "5", "--colour", "--out", str(run), cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = torch.load(run / "checkpoint.pt", weights_only=True)
    assert data["config"]["colour"] is True
    assert data["model_state"]["extractor.net.0.weight"].shape[1] == 12  # 4 frames x RGB
    checkpoint = str(run / "checkpoint.pt")
    result = vin("eval", "--checkpoint", checkpoint, "--episodes", "1", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    result = vin(
        "train", "--model", "a2c", "--scene", "1bed", "--frames", "160", "--envs", "1",
        "--steps", "5", "--out", str(run), "--resume", cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 1 and "colour=True, not False" in result.stderr


def test_train_refuses_a_tutor_for_a2c(tmp_path):
    result = vin("train", "--model", "a2c", "--freeze-tutor", "--out", str(tmp_path), cwd=tmp_path)
    assert result.returncode == 1
    assert error_lines(result) == [result.stderr.strip()], result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_train_unknown_scene_is_one_error_line(tmp_path):
    result = vin("train", "--scene", "nosuch", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert result.returncode == 1
    assert error_lines(result) == [result.stderr.strip()], result.stderr
    assert "scene 'nosuch' not found" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


#: A small A2C run in 1bed that logs every update (the signal tests' shape).
SMALL_RUN = (
    "train", "--algo", "a2c", "--model", "a2c", "--scene", "1bed", "--envs", "2", "--steps",
    "5", "--log-every", "1",
)  # fmt: skip


def training_started(args: list[str], run: Path, cwd: Path, updates: int = 3) -> subprocess.Popen:
    """`vin train` started in the background, returned once ``updates`` rows are logged."""
    executable = shutil.which("vin") or str(Path(sys.executable).with_name("vin"))
    process = subprocess.Popen([executable, *args], cwd=cwd, stderr=subprocess.PIPE, text=True)
    progress, deadline = run / "progress.csv", time.monotonic() + 240
    while time.monotonic() < deadline and process.poll() is None:
        if progress.exists() and len(progress.read_text().splitlines()) > updates:
            break
        time.sleep(0.2)
    return process


@pytest.mark.engine
def test_sigterm_saves_a_checkpoint_that_resumes(tmp_path):
    """A scheduler's stop (SIGTERM) saves as Ctrl-C does: exit 143, a checkpoint, --resume."""
    run = tmp_path / "run"
    args = [*SMALL_RUN, "--checkpoint-every", "100000", "--out", str(run)]
    process = training_started([*args, "--frames", "10000000"], run, tmp_path)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 143, stderr
    assert "continue with --resume" in stderr and "Traceback" not in stderr
    saved = torch.load(run / "checkpoint.pt", weights_only=True)["update"]
    assert saved >= 3
    frames = (saved + 2) * 2 * 5 * 4  # two more updates
    result = vin(*args, "--frames", str(frames), "--resume", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert torch.load(run / "checkpoint.pt", weights_only=True)["update"] == saved + 2


def test_train_options_land_in_their_config_fields(monkeypatch, tmp_path):
    """In-process, the trainer replaced: each option sets its `A2CConfig` field."""
    from vin_doom.cli import app

    from vin_doom.agents import trainer
    from vin_doom.build import scenes

    seen = {}

    def fake_train(config, resume=False):
        seen.update(config=config, resume=resume)
        return SimpleNamespace(
            update=1, agent_steps=2, game_frames=8, wall_time=0.0, checkpoint="checkpoint.pt"
        )

    monkeypatch.setattr(trainer, "train", fake_train)
    monkeypatch.setattr(scenes, "build_missing", lambda scene: seen.setdefault("built", scene))
    args = [
        "train", "--model", "ts", "--envs", "3", "--steps", "7", "--gamma", "0.9",
        "--no-overlap", "--frame-skip", "2", "--out", str(tmp_path), "--resume",
    ]  # fmt: skip
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert seen["config"] == A2CConfig(
        model="ts", num_envs=3, num_steps=7, gamma=0.9, overlap=False, frame_skip=2,
        out=str(tmp_path),
    )  # fmt: skip
    assert type(seen["config"].model) is str  # a choice arrives as its plain name
    assert seen["resume"] is True and seen["built"] == "1bed"
    assert "trained 1 updates (2 agent steps, 8 game frames)" in result.output
    seen.clear()
    refused = CliRunner().invoke(app, ["train", "--model", "dqn"])
    assert refused.exit_code == 2 and seen == {}  # a usage error: nothing built or trained


def test_train_algo_ppo_takes_ppo_s_defaults_and_explicit_values_win(monkeypatch, tmp_path):
    """In-process, the trainer replaced: ``--algo ppo`` leaves the per-algorithm settings to
    PPO's defaults, and an option given wins over them."""
    from vin_doom.cli import app

    from vin_doom.agents import trainer
    from vin_doom.agents.config import ALGO_DEFAULTS
    from vin_doom.build import scenes

    seen = []

    def fake_train(config, resume=False):
        seen.append(config)
        return SimpleNamespace(
            update=1, agent_steps=2, game_frames=8, wall_time=0.0, checkpoint="checkpoint.pt"
        )

    monkeypatch.setattr(trainer, "train", fake_train)
    monkeypatch.setattr(scenes, "build_missing", lambda scene: None)
    out = ["--out", str(tmp_path)]
    runs = (["--algo", "ppo"], ["--algo", "ppo", "--lr", "1e-3", "--envs", "3"], ["--algo", "a2c"])
    for args in (*runs, []):
        result = CliRunner().invoke(app, ["train", *args, *out])
        assert result.exit_code == 0, result.output
    ppo, explicit, a2c, default = (config.resolved() for config in seen)
    assert default == ppo  # PPO is the default algorithm
    assert ppo.algo == "ppo" and type(ppo.algo) is str
    assert {name: getattr(ppo, name) for name in ALGO_DEFAULTS["ppo"]} == ALGO_DEFAULTS["ppo"]
    assert (ppo.lr, ppo.num_envs, ppo.num_steps) == (5e-4, 8, 128)
    assert (explicit.lr, explicit.num_envs, explicit.num_steps) == (1e-3, 3, 128)
    assert (a2c.algo, a2c.lr, a2c.num_envs, a2c.num_steps) == ("a2c", 7e-4, 2, 20)
    assert (a2c.reward_scale, a2c.aux_weights) == (1.0, {})
    ppo_args = [
        "--algo", "ppo", "--gae-lambda", "0.9", "--clip-coef", "0.2", "--update-epochs", "3",
        "--num-minibatches", "2", "--no-clip-vloss", "--target-kl", "0.02", "--no-anneal-lr",
    ]  # fmt: skip
    assert CliRunner().invoke(app, ["train", *ppo_args, *out]).exit_code == 0
    assert seen[-1] == A2CConfig(
        algo="ppo", gae_lambda=0.9, clip_coef=0.2, update_epochs=3, num_minibatches=2,
        clip_vloss=False, target_kl=0.02, anneal_lr=False, out=str(tmp_path),
    )  # fmt: skip
    assert CliRunner().invoke(app, ["train", "--algo", "dqn"]).exit_code == 2
    assert CliRunner().invoke(app, ["train", "--update-epochs", "0"]).exit_code == 2


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (the env workers sit under the fork server)."""
    listing = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    children = set(map(int, listing.split()))
    return children.union(*(descendants(child) for child in children))


@pytest.mark.engine
def test_training_goes_on_when_an_engine_dies(tmp_path):
    from test_env_api import cmdline, wait_gone

    run = tmp_path / "run"
    process = training_started([*SMALL_RUN, "--frames", "16000", "--out", str(run)], run, tmp_path)
    below = descendants(process.pid)
    engines = sorted(p for p in below if Path(cmdline(p).split(" ")[0]).name == "vizdoom")
    assert len(engines) == 2, engines
    os.kill(engines[0], signal.SIGKILL)
    assert not wait_gone({engines[0]})
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    assert "it goes on with a new engine" in stderr and "400 updates" in stderr


@pytest.mark.engine
@pytest.mark.parametrize(("jobs", "seeds"), [(1, 2), (2, 1), (2, 3)])
def test_sigterm_stops_an_experiment_whose_rerun_resumes_it(tmp_path, jobs, seeds):
    """`vin eval --scratch` on SIGTERM: each run in flight checkpoints (in this process, or
    in the pool's workers, an idle one among them or a run queued behind), no other run
    starts, exit 143 with one line, no process of its left; the same command again
    resumes the runs to their budget."""
    from test_env_api import wait_gone

    runs = tmp_path / "runs"
    args = [
        "eval", "--scratch", "1bed", "--models", "a2c", "--seeds", str(seeds), "--jobs",
        str(jobs), "--algo", "a2c", "--envs", "2", "--steps", "5", "--frames", "12000",
        "--episodes", "1", "--runs", str(runs),
    ]  # fmt: skip
    in_flight = min(jobs, seeds)
    executable = shutil.which("vin") or str(Path(sys.executable).with_name("vin"))
    process = subprocess.Popen([executable, *args], cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and process.poll() is None:
        logged = [p for p in runs.rglob("progress.csv") if len(p.read_text().splitlines()) > 2]
        if len(logged) >= in_flight:
            break
        time.sleep(0.2)
    below = descendants(process.pid)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 143, stderr
    assert "terminated: run the same command again" in stderr and "Traceback" not in stderr
    assert not wait_gone(below)
    saved = {
        path.parent.name: torch.load(path, weights_only=True)["update"]
        for path in runs.rglob("checkpoint.pt")
    }
    assert len(saved) == in_flight and all(0 < u < 300 for u in saved.values()), saved
    result = vin(*args, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    done = [torch.load(p, weights_only=True)["update"] for p in runs.rglob("checkpoint.pt")]
    assert done == [300] * seeds

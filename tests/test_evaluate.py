"""`vin_doom.agents.evaluate` on vector envs: the episodes (episode i from seed + i) spread
over the envs, results in episode order, equal to the sequential path with greedy actions;
on a fake env (no engine) and on a real scene."""

from __future__ import annotations

import functools
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from vin_doom.agents import evaluate as evaluate_module
from vin_doom.agents.checkpoint import build_model, save_checkpoint
from vin_doom.agents.config import A2CConfig
from vin_doom.agents.evaluate import DEFAULT_EVAL_ENVS, evaluate
from vin_doom.agents.models import NUM_ACTIONS
from vin_doom.envs.vector import VinVectorEnv

SIZE, STACK = 84, 4
#: The seeds every `Walk` was reset with, in this process (a `SyncVectorEnv`'s envs).
RESETS: list[int | None] = []


class Walk(gym.Env):
    """No engine. An episode of 2 to 8 steps (drawn from the reset's seed) over frames that
    depend on the actions taken, so that two runs agree only if they act alike: the reward
    sums the actions, success is an even sum at the last step (terminated, else truncated)."""

    observation_space = spaces.Box(0, 255, (STACK, SIZE, SIZE), np.uint8)
    action_space = spaces.Discrete(NUM_ACTIONS)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        RESETS.append(seed)
        self.length = int(self.np_random.integers(2, 9))
        self.frame = self.np_random.integers(0, 256, self.observation_space.shape, np.uint8)
        self.steps, self.actions = 0, 0
        return self.frame, {}

    def step(self, action):
        self.steps += 1
        self.actions += int(action)
        self.frame = np.roll(self.frame, 7 * int(action) + 1, axis=2)
        end = self.steps == self.length
        success = end and self.actions % 2 == 0
        info = {"steps": self.steps, "success": success, "spl": 1.0 / self.steps * success}
        return self.frame, 0.5 * int(action) + 0.1, success, end and not success, info


def walk(config, scene) -> gym.Env:
    return Walk()


def walk_workers(config, scene, num_envs) -> VinVectorEnv:
    """Walks in two worker processes (forked: the test's class needs no import there)."""
    return VinVectorEnv([Walk] * num_envs, context="fork", workers=2, copy=False)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """An untrained A2C model (seeded) with fp32 convolutions, saved as a checkpoint."""
    config = A2CConfig(model="a2c", precision="fp32", frame_size=SIZE, stack=STACK).as_dict()
    torch.manual_seed(0)
    model = build_model(config)
    return save_checkpoint(
        tmp_path_factory.mktemp("ckpt") / "untrained.pt",
        model=model,
        optimizer=torch.optim.Adam(model.parameters()),
        config=config,
        update=0,
        agent_steps=0,
        game_frames=0,
        wall_time=0.0,
    )


@pytest.mark.parametrize("envs", ["sync", "workers"])
def test_greedy_vectorised_episodes_equal_the_sequential_ones(checkpoint, envs):
    sequential = evaluate(checkpoint, "walk", 9, seed=5, greedy=True, make_env=walk, num_envs=1)
    factory = {"make_env": walk} if envs == "sync" else {"make_envs": walk_workers}
    vectorised = evaluate(checkpoint, "walk", 9, seed=5, greedy=True, num_envs=4, **factory)
    episodes = sequential["per_episode"]
    assert [e["seed"] for e in episodes] == list(range(5, 14))
    assert len({e["steps"] for e in episodes}) > 2, "episodes of one length end all at once"
    assert {e["success"] for e in episodes} == {True, False}
    assert vectorised["per_episode"] == episodes
    for name in ("success_rate", "spl", "reward", "length_steps", "length_frames"):
        assert vectorised[name] == sequential[name], name


def test_each_episode_is_started_once_from_its_seed(checkpoint):
    RESETS.clear()
    result = evaluate(checkpoint, "walk", 11, seed=3, make_env=walk, num_envs=4)
    assert [e["seed"] for e in result["per_episode"]] == list(range(3, 14))
    # the idle envs' autoresets (no seed) aside, each episode's seed once
    assert sorted(s for s in RESETS if s is not None) == list(range(3, 14))


def test_sampled_actions_are_reproducible(checkpoint):
    def run(seed, num_envs=4):
        return evaluate(checkpoint, "walk", 8, seed=seed, make_env=walk, num_envs=num_envs)

    first = run(0)["per_episode"]
    assert run(0)["per_episode"] == first
    assert [e["seed"] for e in first] == list(range(8))
    assert [e["seed"] for e in run(0, num_envs=1)["per_episode"]] == list(range(8))


def test_no_more_envs_than_episodes(checkpoint):
    made = []

    def envs(config, scene, num_envs):
        made.append(num_envs)
        return SyncVectorEnv([Walk] * num_envs)

    result = evaluate(checkpoint, "walk", 3, make_envs=envs, num_envs=8)
    assert made == [3] and result["episodes"] == len(result["per_episode"]) == 3

    def same_step(config, scene, num_envs):
        return SyncVectorEnv([Walk] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP)

    with pytest.raises(ValueError, match="NEXT_STEP"):
        evaluate(checkpoint, "walk", 3, make_envs=same_step)
    with pytest.raises(ValueError, match="num_envs"):
        evaluate(checkpoint, "walk", 3, make_envs=envs, num_envs=0)
    with pytest.raises(ValueError, match="episodes"):
        evaluate(checkpoint, "walk", 0, make_envs=envs)


def test_importing_evaluate_imports_neither_torch_nor_scipy():
    """Vector env workers import the module for their env factory (`_training_env`)."""
    code = (
        "import sys, vin_doom.agents.evaluate; "
        "print([m for m in ('torch', 'scipy', 'vizdoom') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_eval_help_documents_envs():
    import typer
    from vin_doom.cli import app

    command = typer.main.get_command(app).commands["eval"]
    envs = next(p for p in command.params if p.name == "envs")
    assert envs.opts == ["--envs"] and f"default {DEFAULT_EVAL_ENVS}" in envs.help


@pytest.mark.engine
def test_vectorised_evaluation_equals_sequential_on_a_real_scene(
    checkpoint, in_tmp_cwd, monkeypatch
):
    """1bed, greedy fp32: the default vector env (workers, shared memory) runs the episodes
    the sequential path runs; then ``vin eval --envs`` writes them in episode order."""
    from typer.testing import CliRunner
    from vin_doom.cli import app

    short = functools.partial(evaluate_module._training_env, max_episode_steps=15)
    monkeypatch.setattr(evaluate_module, "_training_env", short)  # the workers' too
    sequential = evaluate(checkpoint, "1bed", 5, seed=2, greedy=True, num_envs=1)
    vectorised = evaluate(checkpoint, "1bed", 5, seed=2, greedy=True, num_envs=3)
    episodes = sequential["per_episode"]
    assert [e["seed"] for e in episodes] == [2, 3, 4, 5, 6]
    assert all(e["steps"] <= 15 and e["frames"] == 4 * e["steps"] for e in episodes)
    assert vectorised["per_episode"] == episodes

    args = ["eval", "--checkpoint", str(checkpoint), "--episodes", "3", "--envs", "2"]
    out = CliRunner().invoke(app, [*args, "--json", "eval.json"])
    assert out.exit_code == 0, out.output
    data = json.loads((in_tmp_cwd / "eval.json").read_text())
    assert [e["seed"] for e in data["per_episode"]] == [0, 1, 2]
    (in_tmp_cwd / "eval.json").unlink()

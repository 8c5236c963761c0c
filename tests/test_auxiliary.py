"""Auxiliary losses: the target maps the training env returns, the loss, the heads, and a
head that learns on test_a2c.py's toy corridor (no ViZDoom)."""

from __future__ import annotations

import csv
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.vector import SyncVectorEnv
from gymnasium.wrappers import RecordEpisodeStatistics
from test_a2c import (  # the corridor and its helpers; _single_thread is an autouse fixture
    LENGTH,
    Corridor,
    _single_thread,  # noqa: F401
    config,
    evaluate_success,
    same_parameters,
)

from vin_doom.agents.auxiliary import TARGET_SCALES, auxiliary_loss
from vin_doom.agents.checkpoint import build_model, load_checkpoint, model_from_checkpoint
from vin_doom.agents.config import AUX_WEIGHTS, A2CConfig
from vin_doom.agents.trainer import train
from vin_doom.envs.env import LABEL_GOAL, LABEL_WALL, pointgoal
from vin_doom.envs.wrappers import (
    AUX_SHAPES,
    AUX_SIZE,
    AUX_SOURCES,
    AUX_TARGETS,
    POINTGOAL_RANGE,
    encode_pointgoal,
    wrap_for_training,
)

# -- the target maps ----------------------------------------------------------------------


class Buffers(gym.Env):
    """A stand-in for `VinEnv`'s Dict observation: random RGB, depth and labels buffers
    (120 x 160), the goal's pixels in a known block: labelled, and pure red in the RGB frame,
    whose other pixels are never redder than green."""

    def __init__(self) -> None:
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (120, 160, 3), np.uint8),
                "depth": spaces.Box(0, 255, (120, 160), np.uint8),
                "labels": spaces.Box(0, 3, (120, 160), np.uint8),
                "pointgoal": spaces.Box(-4.0, 2000.0, (2,), np.float32),
            }
        )
        self.action_space = spaces.Discrete(3)

    def _obs(self):
        rng = self.np_random
        labels = np.full((120, 160), LABEL_WALL, np.uint8)
        labels[:60, :80] = LABEL_GOAL  # the top-left quarter
        rgb = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
        rgb[..., 0] = np.minimum(rgb[..., 0], rgb[..., 1])
        rgb[:60, :80] = (200, 0, 0)
        return {
            "rgb": rgb,
            "depth": rng.integers(0, 256, (120, 160), dtype=np.uint8),
            "labels": labels,
            "pointgoal": np.array([256.0, math.pi / 3], np.float32),  # 4 m, 60 degrees left
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        return self._obs(), 0.0, False, False, {}


def test_targets_leave_the_frames_as_they_are_and_map_depth_and_goal():
    plain = wrap_for_training(Buffers(), stack=3)
    both = wrap_for_training(Buffers(), stack=3, targets=("depth", "goal"))
    frames, _ = plain.reset(seed=4)
    observation, _ = both.reset(seed=4)
    assert set(observation) == {"frames", "depth", "goal"}
    assert both.observation_space["depth"].shape == AUX_SIZE == observation["goal"].shape
    for _ in range(2):
        frames = plain.step(0)[0]
        observation = both.step(0)[0]
    assert np.array_equal(observation["frames"], frames)  # the policy's input is unchanged
    height, width = AUX_SIZE
    goal = observation["goal"]
    assert (goal[: height // 2, : width // 2] == 255).all() and goal.sum() == 255 * goal.size // 4
    # The latest frame's depth, averaged over blocks: about the uniform mean of 0..255.
    assert 120 < observation["depth"].mean() < 135


def test_colour_frames_are_the_same_with_targets_as_without():
    plain = wrap_for_training(Buffers(), stack=2, colour=True)
    both = wrap_for_training(Buffers(), stack=2, colour=True, targets=("goal",))
    plain.reset(seed=1)
    both.reset(seed=1)
    frames, observation = plain.step(0)[0], both.step(0)[0]
    assert frames.shape == both.observation_space["frames"].shape == (6, 84, 84)
    assert np.array_equal(observation["frames"], frames)


def test_the_pointgoal_target_is_distance_cosine_and_sine():
    env = wrap_for_training(Buffers(), stack=2, targets=("pointgoal", "goal"))
    observation, _ = env.reset(seed=0)
    assert observation["pointgoal"].shape == AUX_SHAPES["pointgoal"] == (1, 3)
    assert observation["pointgoal"].tolist() == [[64, 191, 238]]  # a quarter of the range
    far_behind = encode_pointgoal(np.array([5 * POINTGOAL_RANGE, -math.pi], np.float32))
    assert far_behind.tolist() == [[255, 0, 128]]
    # east of a player facing north: a quarter turn clockwise, on either side of +-pi
    assert pointgoal(np.array([0, 0, math.pi / 2]), (3.0, 0.0)).tolist() == pytest.approx(
        [3.0, -math.pi / 2]
    )
    # behind and a little to the left of a player facing just north of east: under +pi
    assert pointgoal(np.array([0, 0, 0.1]), (-1.0, -0.01))[1] == pytest.approx(
        math.pi - 0.09, abs=1e-4
    )


def test_unknown_or_unobserved_targets_are_refused():
    with pytest.raises(ValueError, match="unknown auxiliary targets"):
        wrap_for_training(Buffers(), targets=("normals",))
    env = Buffers()
    env.observation_space = spaces.Dict({"rgb": env.observation_space["rgb"]})
    with pytest.raises(ValueError, match="depth"):
        wrap_for_training(env, targets=("goal", "depth"))
    assert set(wrap_for_training(env, targets=("goal",)).observation_space) == {"frames", "goal"}


def test_every_target_has_a_source_a_scale_and_a_weight():
    assert set(AUX_TARGETS) == set(AUX_SOURCES) == set(TARGET_SCALES) == set(AUX_WEIGHTS)


# -- the loss and the heads ---------------------------------------------------------------


def test_loss_by_hand():
    targets = {"depth": torch.tensor([[[0, 64]], [[16, 16]]], dtype=torch.uint8)}  # (2, 1, 2)
    predictions = {"depth": torch.tensor([[[0.0, 1.0]], [[1.0, 0.5]]])}
    # Scaled by 32 and clipped at 1: [[0, 1]], [[0.5, 0.5]]; squared errors per sample: 0, 0.125.
    total, logged = auxiliary_loss(predictions, targets, {"depth": 2.0})
    assert logged["depth_loss"] == pytest.approx(0.0625)
    assert total.item() == pytest.approx(0.125)
    _, masked = auxiliary_loss(predictions, targets, {"depth": 1.0}, torch.tensor([0.0, 1.0]))
    assert masked["depth_loss"] == pytest.approx(0.125)
    zero, none = auxiliary_loss(predictions, targets, {})
    assert zero.item() == 0.0 and none == {}


def test_a_weight_adds_its_head_and_leaves_the_other_weights_as_they_were():
    plain = A2CConfig(model="ats", algo="a2c").as_dict()  # a2c: no auxiliary loss by default
    torch.manual_seed(0)
    without = build_model(plain)
    torch.manual_seed(0)
    with_heads = build_model({**plain, "aux_depth": 0.5})
    assert list(with_heads.aux_heads) == ["depth"] and not list(without.aux_heads)
    mine = {k: v for k, v in with_heads.state_dict().items() if not k.startswith("aux_heads")}
    assert mine.keys() == without.state_dict().keys()
    assert all(torch.equal(mine[k], without.state_dict()[k]) for k in mine)
    *_, predictions = with_heads.evaluate_actions(torch.zeros((2, 4, 84, 84), dtype=torch.uint8))
    assert predictions["depth"].shape == (2, *AUX_SIZE)
    with pytest.raises(ValueError, match="auxiliary"):
        A2CConfig(aux_goal=-1.0).check()


# -- learning -----------------------------------------------------------------------------


class DepthCorridor(gym.ObservationWrapper):
    """The corridor, its depth target the distance to the goal: a map whose value falls
    as the agent walks on (a function of what the frames show, as real depth is)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = spaces.Dict(
            {"frames": env.observation_space, "depth": spaces.Box(0, 255, AUX_SIZE, np.uint8)}
        )

    def observation(self, observation):
        left = LENGTH - 1 - self.env.unwrapped.position
        return {"frames": observation, "depth": np.full(AUX_SIZE, 6 * left, np.uint8)}


def depth_corridors(cfg: A2CConfig) -> SyncVectorEnv:
    return SyncVectorEnv(
        [lambda: RecordEpisodeStatistics(DepthCorridor(Corridor()))] * cfg.num_envs
    )


@pytest.mark.parametrize("algo", ["a2c", "ppo"])
def test_the_depth_head_learns_and_the_agent_still_does(tmp_path, algo):
    updates = 60
    cfg = config(
        tmp_path, algo, algo=algo, aux_depth=1.0, frames=updates * 40, num_envs=4,
        num_steps=10, num_minibatches=2, log_every=1, reward_scale=1.0,
    )  # fmt: skip
    result = train(cfg, make_envs=depth_corridors, progress=False)
    rows = csv.DictReader((tmp_path / algo / "progress.csv").open())
    losses = [float(r["depth_loss"]) for r in rows]
    # A row per update: PPO's 8 minibatch steps an update bring most of the fall into its
    # first rows, and at its constant lr the last rows stay noisy. Against the first rows'
    # mean, since where the CPU computes in fp32 rather than bf16 those rows differ.
    assert losses[-1] < np.mean(losses[:3]) / 5, losses
    # The checkpoint builds its head back; the policy plays the corridor without targets.
    data = load_checkpoint(result.checkpoint)
    assert list(model_from_checkpoint(data).aux_heads) == ["depth"]
    assert evaluate_success(tmp_path, result.checkpoint) >= 0.9


def test_resume_with_a_head_equals_uninterrupted(tmp_path):
    def part(name, updates):
        return config(
            tmp_path, name, algo="ppo", aux_depth=1.0, num_minibatches=2,
            frames=updates * 10, checkpoint_every=5, anneal_lr=False,
        )  # fmt: skip

    whole = train(part("whole", 20), make_envs=depth_corridors, progress=False)
    train(part("parts", 10), make_envs=depth_corridors, progress=False)
    resumed = train(part("parts", 20), resume=True, make_envs=depth_corridors, progress=False)
    assert resumed.update == 20 and same_parameters(whole.model, resumed.model)


def test_a_model_with_heads_refuses_envs_without_targets(tmp_path):
    from test_a2c import corridor_envs

    with pytest.raises(ValueError, match="auxiliary targets"):
        train(config(tmp_path, aux_depth=1.0), make_envs=corridor_envs, progress=False)

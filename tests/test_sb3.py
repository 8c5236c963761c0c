"""A real RL client: Stable-Baselines3 trains and predicts on the VIN env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from vin_doom.envs.wrappers import wrap_for_training

sb3 = pytest.importorskip(
    "stable_baselines3", reason="stable-baselines3 is a test extra: pip install -e '.[test]'"
)

pytestmark = pytest.mark.engine

#: Enough steps for several 200-step episodes to end (no wall-clock assertion: CI machines
#: are shared).
TIMESTEPS = 2_000


def test_a2c_cnn_policy_trains_and_predicts(in_tmp_cwd):
    import torch
    from stable_baselines3.common.env_checker import check_env

    torch.manual_seed(0)
    # Short episodes so that several end (and are recorded) within the budget.
    env = wrap_for_training(
        gym.make("vin_doom/VIN-1bed-v0", observations=("rgb",), max_episode_steps=200)
    )
    try:
        check_env(env, warn=True)  # SB3's own checker on the wrapped env
        assert env.observation_space.shape == (4, 84, 84)
        model = sb3.A2C("CnnPolicy", env, n_steps=8, seed=0, device="cpu", verbose=0)
        model.learn(total_timesteps=TIMESTEPS)
        assert model.num_timesteps >= TIMESTEPS
        assert len(model.ep_info_buffer) >= TIMESTEPS // 200 - 1
        obs, _ = env.reset(seed=0)
        action, _ = model.predict(obs, deterministic=True)
        assert env.action_space.contains(int(action))
        actions, _ = model.predict(np.stack([obs, obs]), deterministic=True)
        assert actions.shape == (2,)
    finally:
        env.close()

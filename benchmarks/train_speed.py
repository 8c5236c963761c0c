"""Training throughput of `vin train` against Stable-Baselines3 A2C, same run, same setup.

Run: python benchmarks/train_speed.py [--frames 40000] [--envs 2] [--steps 5]

Both train A2C on the same env (`make_training_env("1bed")`: 4 stacked 84x84 grayscale
frames, frame skip 4), the same network (vin-doom's A2C net: four convolutions, a 512-unit
layer, linear actor and critic heads; SB3 gets it as its features extractor with empty
`net_arch`), the same number of worker processes and the same n-step rollout. As the
ceiling, the same vector env stepped with random actions and no learning is timed too.
Figures are game frames per second (agent steps x frame skip, summed over envs), wall
clock including the first reset. SB3 runs twice: with torch's default thread count (what a
user gets) and with one thread, as `vin train` uses, so the learners compare like for like.
The ceiling uses vin-doom's vector env; SB3 uses its own SubprocVecEnv.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
import torch

from vin_doom.agents.a2c import A2CConfig, train
from vin_doom.agents.models import make_model
from vin_doom.vector import make_vector_env
from vin_doom.wrappers import make_training_env

FRAME_SKIP = 4


def vin_fps(frames: int, envs: int, steps: int, overlap: bool) -> float:
    out = tempfile.mkdtemp(prefix="vin-train-bench-")
    config = A2CConfig(
        model="a2c",
        scene="1bed",
        frames=frames,
        num_envs=envs,
        num_steps=steps,
        overlap=overlap,
        out=out,
    )
    started = time.perf_counter()
    result = train(config, progress=False)
    return result.game_frames / (time.perf_counter() - started)


def sb3_fps(frames: int, envs: int, steps: int, threads: int) -> float:
    from stable_baselines3 import A2C
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.vec_env import SubprocVecEnv

    class VinA2CFeatures(BaseFeaturesExtractor):
        """vin-doom's A2C trunk (extractor + 512-unit layer) as SB3 features."""

        def __init__(self, observation_space, features_dim: int = 512) -> None:
            super().__init__(observation_space, features_dim)
            self.net = make_model("a2c")  # its own heads stay unused: SB3 adds its own

        def forward(self, observations: torch.Tensor) -> torch.Tensor:
            return self.net.hidden(self.net.features(observations))  # SB3 scaled to [0, 1]

    vec = make_vec_env(
        make_training_env,
        n_envs=envs,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "forkserver"},
    )
    model = A2C(
        "CnnPolicy",
        vec,
        n_steps=steps,
        policy_kwargs={"features_extractor_class": VinA2CFeatures, "net_arch": []},
        seed=0,
        device="cpu",
    )
    torch.set_num_threads(threads)
    started = time.perf_counter()
    model.learn(total_timesteps=frames // FRAME_SKIP)
    seconds = time.perf_counter() - started
    vec.close()
    return model.num_timesteps * FRAME_SKIP / seconds


def random_fps(frames: int, envs: int) -> float:
    vec = make_vector_env("1bed", num_envs=envs, seed=0)
    rng = np.random.default_rng(0)
    started = time.perf_counter()
    vec.reset(seed=0)
    for _ in range(frames // (FRAME_SKIP * envs)):
        vec.step(rng.integers(0, 3, envs))
    seconds = time.perf_counter() - started
    vec.close()
    return frames / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40_000)
    parser.add_argument("--envs", type=int, default=2)
    parser.add_argument("--steps", type=int, default=5)
    args = parser.parse_args()
    print(
        f"{args.frames} game frames, {args.envs} envs, n-steps {args.steps}, {os.cpu_count()} cores"
    )
    default_threads = torch.get_num_threads()  # vin train sets 1 for the whole process
    ceiling = random_fps(args.frames, args.envs)
    ours = vin_fps(args.frames, args.envs, args.steps, overlap=True)
    ours_sync = vin_fps(args.frames, args.envs, args.steps, overlap=False)
    theirs = sb3_fps(args.frames, args.envs, args.steps, default_threads)
    theirs_one = sb3_fps(args.frames, args.envs, args.steps, 1)
    print(f"  random actions (ceiling)          {ceiling:7.0f} game frames/s")
    print(f"  vin train (A2C, 1 torch thread)   {ours:7.0f} game frames/s")
    print(f"  vin train --no-overlap            {ours_sync:7.0f} game frames/s")
    print(f"  SB3 A2C, same net, {default_threads} threads     {theirs:7.0f} game frames/s")
    print(f"  SB3 A2C, same net, 1 thread      {theirs_one:7.0f} game frames/s")
    print(
        f"vin / SB3 {ours / theirs:.2f}x (SB3 as installed), {ours / theirs_one:.2f}x "
        f"(SB3 on 1 thread too); vin / ceiling {ours / ceiling:.2f}"
    )
    print(f"vin --no-overlap / SB3 {ours_sync / theirs:.2f}x, {ours_sync / theirs_one:.2f}x")


if __name__ == "__main__":
    main()

"""Training throughput of `vin train` against Stable-Baselines3 A2C, same run, same setup.

Run: python benchmarks/train_speed.py [--frames 40000] [--envs 2] [--steps 20] [--repeats 3]

Both train A2C on the same env (`make_training_env("1bed")`: 4 stacked 84x84 grayscale
frames, frame skip 4), the same network (vin-doom's A2C net: four convolutions, a 512-unit
layer, linear actor and critic heads; SB3 gets it as its features extractor with empty
`net_arch`), the same number of worker processes and the same n-step rollout. As the
ceiling, the same vector env stepped with random actions and no learning is timed too.
Figures are game frames per second (agent steps x frame skip, summed over envs), wall
clock including the first reset. SB3 runs twice: with torch's default thread count (what a
user gets) and with one thread, as `vin train` uses, so the learners compare like for like.
`vin train` runs twice too: as installed (the update overlapped with the next rollout, bf16
convolutions where the CPU has them) and with ``overlap=False, precision="fp32"``, the
strictly synchronous float32 A2C that SB3 computes. The ceiling uses vin-doom's vector
env; SB3 uses its own SubprocVecEnv. Each setup runs ``--repeats`` times, in a rotating
order so that a slow spell of the machine does not hit one setup only; medians are printed,
and the ratio's range over the repeats (each repeat's runs side by side).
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


def vin_fps(frames: int, envs: int, steps: int, overlap: bool, precision: str) -> float:
    out = tempfile.mkdtemp(prefix="vin-train-bench-")
    config = A2CConfig(
        model="a2c",
        scene="1bed",
        frames=frames,
        num_envs=envs,
        num_steps=steps,
        overlap=overlap,
        precision=precision,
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
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        f"{args.frames} game frames, {args.envs} envs, n-steps {args.steps}, "
        f"{args.repeats} repeats, {os.cpu_count()} cores"
    )
    threads = torch.get_num_threads()  # vin train sets 1 for the whole process
    frames, envs, steps = args.frames, args.envs, args.steps
    setups = {
        "random actions (ceiling)": lambda: random_fps(frames, envs),
        "vin train (as installed)": lambda: vin_fps(frames, envs, steps, True, "auto"),
        "vin train --no-overlap, fp32": lambda: vin_fps(frames, envs, steps, False, "fp32"),
        f"SB3 A2C, {threads} threads (default)": lambda: sb3_fps(frames, envs, steps, threads),
        "SB3 A2C, 1 thread": lambda: sb3_fps(frames, envs, steps, 1),
    }
    names = list(setups)
    fps: dict[str, list[float]] = {name: [] for name in names}
    for repeat in range(args.repeats):
        for name in names[repeat % len(names) :] + names[: repeat % len(names)]:
            fps[name].append(setups[name]())
            torch.set_num_threads(threads)
    for name in names:
        runs = " ".join(f"{f:.0f}" for f in fps[name])
        print(f"  {name:34s} {np.median(fps[name]):7.0f} game frames/s  ({runs})")
    ours, strict = names[1], names[2]
    for mine in (ours, strict):
        for theirs in names[3:]:
            ratios = np.divide(fps[mine], fps[theirs])
            print(
                f"{mine} / {theirs}: {np.median(fps[mine]) / np.median(fps[theirs]):.2f}x "
                f"(per repeat {ratios.min():.2f}-{ratios.max():.2f})"
            )
    print(f"{ours} / ceiling: {np.median(fps[ours]) / np.median(fps[names[0]]):.2f}")


if __name__ == "__main__":
    main()

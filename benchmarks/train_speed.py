"""Training throughput of `vin train` against Stable-Baselines3 A2C, same run, same setup.

Run: python benchmarks/train_speed.py [--frames 40000] [--envs 2] [--steps 20] [--repeats 3]
     [--only "ppo (defaults),SB3 PPO"]

Both train A2C on the same env (`make_training_env("1bed")`: 4 stacked 84x84 grayscale
frames, frame skip 4), the same network (vin-doom's A2C net: four convolutions, a 512-unit
layer, linear actor and critic heads; SB3 gets it as its features extractor with empty
`net_arch`), the same number of worker processes and the same n-step rollout. As the
ceiling, the same vector env stepped with random actions and no learning is timed too.
Figures are game frames per second (agent steps x frame skip, summed over envs) in the
steady state: from the first update past ``--warmup`` of the budget (10%) to the end, for
both trainers, so that neither is charged for starting processes and engines, importing
torch's compiler (the first Adam) or warming caches. The whole run, start-up included
(everything `vin train` does; for SB3 the vector env, the model and ``learn``), is printed
too. SB3 runs twice: with torch's default thread count (what a
user gets) and with one thread, as `vin train` uses, so the learners compare like for like.
`vin train` runs twice too: as installed (the update overlapped with the next rollout, bf16
convolutions where the CPU has them) and with ``overlap=False, precision="fp32"``, the
strictly synchronous float32 A2C that SB3 computes. The ceiling uses vin-doom's vector
env; SB3 uses its own SubprocVecEnv. Each setup runs ``--repeats`` times, in a rotating
order so that a slow spell of the machine does not hit one setup only; medians are printed,
and the ratio's range over the repeats (each repeat's runs side by side). `vin train`'s
PPO (its defaults: 8 envs x 128 steps, synchronous, no auxiliary loss; with more threads
for the update; overlapped; decoupled; with the auxiliary losses) is timed in the same
rotation and divided by SB3's PPO (CleanRL's Atari settings on 8 envs, its NatureCNN: the
learning benchmark's baseline, `learning.py`), not by SB3's A2C.
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vin_doom.agents.config import A2CConfig
from vin_doom.agents.models import make_model
from vin_doom.agents.progress import PROGRESS_NAME
from vin_doom.agents.trainer import train
from vin_doom.envs.vector import make_vector_env, preload_worker_modules
from vin_doom.envs.wrappers import make_training_env

FRAME_SKIP = 4
#: SB3 PPO with CleanRL's Atari settings, the learning benchmark's (`learning.py`) baseline.
SB3_PPO = {
    "n_steps": 128,
    "batch_size": 256,
    "n_epochs": 4,
    "clip_range": 0.1,
    "gae_lambda": 0.95,
    "learning_rate": 2.5e-4,
    "ent_coef": 0.01,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
}
SB3_ENVS = 8
CEILING = "random actions (ceiling)"
VIN_A2C = "vin train --algo a2c"
VIN_PPO = "vin train --algo ppo"


class Rate:
    """Game frames and seconds of one run: whole (start-up included) and steady state."""

    def __init__(self, frames: int, seconds: float, marks: list[tuple[float, int]]) -> None:
        self.total = frames / seconds
        # marks: (seconds since the run started, game frames done) after some updates
        (t0, f0), (t1, f1) = marks[0], marks[-1]
        self.steady = (f1 - f0) / (t1 - t0)


def steady_marks(marks: list[tuple[float, int]], warmup: float) -> list[tuple[float, int]]:
    """The marks from the first one past ``warmup`` of the frames on."""
    budget = marks[-1][1]
    return [m for m in marks if m[1] >= warmup * budget]


def vin_rate(frames: int, warmup: float, **settings: Any) -> Rate:
    """`vin train` of the A2C model in 1bed with ``settings`` (`A2CConfig` fields)."""
    out = tempfile.mkdtemp(prefix="vin-train-bench-")
    config = A2CConfig(model="a2c", scene="1bed", frames=frames, out=out, **settings)
    started = time.perf_counter()
    result = train(config, progress=False)
    seconds = time.perf_counter() - started
    with (Path(out) / PROGRESS_NAME).open() as rows:  # a row every log_every updates
        marks = [(float(r["wall_time"]), int(r["game_frames"])) for r in csv.DictReader(rows)]
    return Rate(result.game_frames, seconds, steady_marks(marks, warmup))


def vin_a2c_policy() -> dict[str, Any]:
    """SB3 ``policy_kwargs`` whose features are vin-doom's A2C trunk (extractor + 512-unit
    layer) and whose heads are SB3's own, linear on them (``net_arch=[]``)."""
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class VinA2CFeatures(BaseFeaturesExtractor):
        def __init__(self, observation_space, features_dim: int = 512) -> None:
            super().__init__(observation_space, features_dim)
            self.net = make_model("a2c")  # its own heads stay unused: SB3 adds its own

        def forward(self, observations: torch.Tensor) -> torch.Tensor:
            return self.net.hidden(self.net.features(observations))  # SB3 scaled to [0, 1]

    return {"features_extractor_class": VinA2CFeatures, "net_arch": []}


def sb3_rate(
    frames: int, envs: int, steps: int, threads: int, warmup: float, algo: str = "a2c"
) -> Rate:
    """SB3 A2C with vin-doom's A2C net, or (``algo="ppo"``) SB3 PPO("CnnPolicy") with the rest
    of `SB3_PPO`, as the learning benchmark runs it; ``envs`` x ``steps`` rollouts."""
    from stable_baselines3 import A2C, PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    class Marks(BaseCallback):
        """(seconds, game frames) after each update, as vin's progress rows."""

        def __init__(self) -> None:
            super().__init__()
            self.marks: list[tuple[float, int]] = []

        def _on_step(self) -> bool:
            return True

        def _on_rollout_start(self) -> None:  # the previous rollout's update is done
            self.marks.append((time.perf_counter(), self.num_timesteps * FRAME_SKIP))

    torch.set_num_threads(threads)
    started = time.perf_counter()
    vec = make_vec_env(
        make_training_env,
        n_envs=envs,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "forkserver"},
    )
    if algo == "ppo":
        settings = {**SB3_PPO, "n_steps": steps}
        model = PPO("CnnPolicy", vec, seed=0, device="cpu", **settings)
    else:
        model = A2C(
            "CnnPolicy", vec, n_steps=steps, policy_kwargs=vin_a2c_policy(), seed=0, device="cpu"
        )
    marks = Marks()
    model.learn(total_timesteps=frames // FRAME_SKIP, callback=marks)
    ended = time.perf_counter()
    vec.close()
    done = model.num_timesteps * FRAME_SKIP
    steady = steady_marks([*marks.marks, (ended, done)], warmup)
    return Rate(done, ended - started, steady)


def random_rate(frames: int, envs: int, warmup: float) -> Rate:
    started = time.perf_counter()
    vec = make_vector_env("1bed", num_envs=envs, seed=0)
    rng = np.random.default_rng(0)
    vec.reset(seed=0)
    marks = []
    steps = frames // (FRAME_SKIP * envs)
    for step in range(steps):
        vec.step(rng.integers(0, 3, envs))
        marks.append((time.perf_counter(), (step + 1) * FRAME_SKIP * envs))
    seconds = time.perf_counter() - started
    vec.close()
    return Rate(steps * FRAME_SKIP * envs, seconds, steady_marks(marks, warmup))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40_000)
    parser.add_argument("--envs", type=int, default=2)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--warmup", type=float, default=0.1, help="share of the frames left out of the steady rate"
    )
    parser.add_argument(
        "--only", help="time only the setups whose name holds one of these (comma-separated)"
    )
    args = parser.parse_args()
    preload_worker_modules()  # as `vin train` does
    print(
        f"{args.frames} game frames, {args.envs} envs, n-steps {args.steps}, "
        f"{args.repeats} repeats, {os.cpu_count()} cores; game frames/s"
    )
    threads = torch.get_num_threads()  # vin train sets 1 for the whole process
    frames, envs, steps, warmup = args.frames, args.envs, args.steps, args.warmup
    a2c = {"algo": "a2c", "num_envs": envs, "num_steps": steps}
    ppo = {"algo": "ppo", "log_every": 1}  # its updates are 25x larger: a row each
    # The setups each ratio divides, by name, so that --only and the table's order can change.
    ceiling, ours, strict = CEILING, VIN_A2C, f"{VIN_A2C} --no-overlap, fp32"
    sb3_a2c = [f"SB3 A2C, {threads} threads (default)", "SB3 A2C, 1 thread"]
    sb3_ppo = f"SB3 PPO (CleanRL Atari), {threads} threads"
    setups = {
        ceiling: lambda: random_rate(frames, envs, warmup),
        ours: lambda: vin_rate(frames, warmup, **a2c),
        strict: lambda: vin_rate(frames, warmup, **a2c, overlap=False, precision="fp32"),
        sb3_a2c[0]: lambda: sb3_rate(frames, envs, steps, threads, warmup),
        sb3_a2c[1]: lambda: sb3_rate(frames, envs, steps, 1, warmup),
        # PPO's own defaults (8 envs x 128 steps, synchronous, no auxiliary loss): reported,
        # not compared with SB3's A2C, whose rollout is another shape.
        f"{VIN_PPO} (defaults)": lambda: vin_rate(frames, warmup, **ppo),
        # The synchronous update may use the cores its waiting env workers leave idle.
        f"{VIN_PPO} --update-threads 2": lambda: vin_rate(frames, warmup, **ppo, update_threads=2),
        # What the overlap would gain (1bed learns worse with the lag), the decoupled ratio's
        # extra forward pass with it, and the auxiliary losses (the labels buffer, two heads).
        f"{VIN_PPO} --overlap": lambda: vin_rate(frames, warmup, **ppo, overlap=True),
        f"{VIN_PPO} --overlap --decoupled": lambda: vin_rate(
            frames, warmup, **ppo, overlap=True, decoupled=True
        ),
        f"{VIN_PPO} --aux-depth 1 --aux-goal 1": lambda: vin_rate(
            frames, warmup, **ppo, aux_depth=1.0, aux_goal=1.0
        ),
        # The learning benchmark's baseline, without its learning: bar 2's speed ratio.
        sb3_ppo: lambda: sb3_rate(frames, SB3_ENVS, SB3_PPO["n_steps"], threads, warmup, "ppo"),
    }
    all_names = list(setups)
    if args.only:
        parts = args.only.split(",")
        setups = {name: run for name, run in setups.items() if any(p in name for p in parts)}
        if not setups:
            parser.error(f"--only {args.only!r} names no setup of: {', '.join(all_names)}")
    names = list(setups)
    rates: dict[str, list[Rate]] = {name: [] for name in names}
    for repeat in range(args.repeats):
        for name in names[repeat % len(names) :] + names[: repeat % len(names)]:
            rates[name].append(setups[name]())
            torch.set_num_threads(threads)
    vin_ppo = [name for name in all_names if name.startswith(VIN_PPO)]
    for kind in ("steady", "total"):
        fps = {name: [getattr(r, kind) for r in rates[name]] for name in names}
        title = "steady state" if kind == "steady" else "whole run, start-up included"
        print(f"{title}:")
        for name in names:
            runs = " ".join(f"{f:.0f}" for f in fps[name])
            print(f"  {name:34s} {np.median(fps[name]):7.0f}  ({runs})")
        for mine in (name for name in (ours, strict) if name in fps):
            for theirs in (name for name in sb3_a2c if name in fps):
                ratios = np.divide(fps[mine], fps[theirs])
                print(
                    f"  {mine} / {theirs}: {np.median(fps[mine]) / np.median(fps[theirs]):.2f}x "
                    f"(per repeat {ratios.min():.2f}-{ratios.max():.2f})"
                )
        for mine in (name for name in vin_ppo if name in fps and sb3_ppo in fps):
            ratios = np.divide(fps[mine], fps[sb3_ppo])
            print(
                f"  {mine} / SB3 PPO: {np.median(fps[mine]) / np.median(fps[sb3_ppo]):.2f}x "
                f"(per repeat {ratios.min():.2f}-{ratios.max():.2f})"
            )
        if ours in fps and ceiling in fps:
            print(f"  {ours} / ceiling: {np.median(fps[ours]) / np.median(fps[ceiling]):.2f}")


if __name__ == "__main__":
    main()

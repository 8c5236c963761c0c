"""Sample efficiency and speed of `vin train` against Stable-Baselines3 PPO, side by side.

Run: python benchmarks/learning.py [--scene 4bed] [--frames 1000000] [--seeds 0,1]
     [--only vin,sb3] [--model a2c] [--algo ppo] [--sb3-net nature] [--out runs/learning]

Both train on the same env (`make_training_env(scene, shaping=1)`: 4 stacked 84x84
grayscale frames, frame skip 4, the geodesic shaping), for the same budget in game frames,
and are evaluated on the same starts: episodes ``--eval-seed + i`` for i < ``--episodes``,
sampled actions (what `vin eval` does). vin-doom runs as a user runs it, through `vin train`
and `vin eval`; SB3 is its PPO("CnnPolicy") with CleanRL's Atari settings (8 envs, 128-step
rollouts, minibatches of 256, 4 epochs, clip 0.1, GAE 0.95, lr 2.5e-4, entropy 0.01). The
table gives, per run, the evaluation success rate with its 95% Wilson interval, SPL, the
wall time of training and its game frames/s, and the frames/s ratio of vin-doom to SB3.
``--sb3-net vin`` gives SB3 vin-doom's A2C trunk in place of its NatureCNN (three
convolutions where the paper's net has four), so that a gap in learning can be put on the
network or on the trainer.
Runs are done one after another (never two at once), so their speeds compare.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from train_speed import FRAME_SKIP, SB3_ENVS, SB3_PPO, vin_a2c_policy

from vin_doom.agents.evaluate import wilson_interval
from vin_doom.envs.wrappers import make_training_env


def vin_run(args: argparse.Namespace, seed: int, out: Path) -> dict:
    """`vin train` then `vin eval --json`, as a user types them."""
    vin = str(Path(sys.executable).with_name("vin"))
    run = out / f"vin-{args.algo}-{args.model}-{args.scene}-s{seed}"
    started = time.perf_counter()
    train = [vin, "train", "--algo", args.algo, "--model", args.model, "--scene", args.scene]
    train += ["--frames", str(args.frames), "--seed", str(seed), "--out", str(run)]
    if (run / "checkpoint.pt").exists():
        train.append("--resume")
    subprocess.run(train, check=True)
    seconds = time.perf_counter() - started
    report = run / "eval.json"
    subprocess.run(
        [
            vin,
            "eval",
            "--checkpoint",
            str(run / "checkpoint.pt"),
            "--scene",
            args.scene,
            "--episodes",
            str(args.episodes),
            "--seed",
            str(args.eval_seed),
            "--json",
            str(report),
        ],
        check=True,
    )
    result = json.loads(report.read_text())
    return {
        "who": f"vin {args.algo} {args.model}",
        "seed": seed,
        "seconds": seconds,
        "successes": sum(e["success"] for e in result["per_episode"]),
        "spl": result["spl"]["mean"],
    }


def sb3_run(args: argparse.Namespace, seed: int, out: Path) -> dict:
    """SB3 PPO with CleanRL's Atari settings, then the same evaluation episodes."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    torch.manual_seed(seed)
    started = time.perf_counter()
    vec = make_vec_env(
        lambda: make_training_env(args.scene, shaping=1.0),
        n_envs=SB3_ENVS,
        seed=seed,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": "forkserver"},
    )
    policy = vin_a2c_policy() if args.sb3_net == "vin" else None
    model = PPO(
        "CnnPolicy", vec, seed=seed, device="cpu", verbose=0, policy_kwargs=policy, **SB3_PPO
    )
    model.learn(total_timesteps=args.frames // FRAME_SKIP)
    vec.close()
    seconds = time.perf_counter() - started
    name = f"sb3-ppo{'-vin-net' if args.sb3_net == 'vin' else ''}-{args.scene}-s{seed}"
    model.save(out / name)
    episodes = sb3_evaluate(model, args)
    (out / f"{name}-eval.json").write_text(json.dumps(episodes))
    return {
        "who": "SB3 PPO" if args.sb3_net == "nature" else "SB3 PPO, vin net",
        "seed": seed,
        "seconds": seconds,
        "successes": sum(e["success"] for e in episodes),
        "spl": float(np.mean([e["spl"] for e in episodes])),
    }


def sb3_evaluate(model, args: argparse.Namespace) -> list[dict]:
    """Episodes ``eval_seed + i`` with sampled actions, as `vin eval` runs them."""
    env = make_training_env(args.scene)
    episodes = []
    try:
        for i in range(args.episodes):
            obs, info = env.reset(seed=args.eval_seed + i)
            done = False
            while not done:
                action, _ = model.predict(obs, deterministic=False)
                obs, _, terminated, truncated, info = env.step(int(action))
                done = terminated or truncated
            episodes.append({"success": bool(info["success"]), "spl": float(info.get("spl", 0))})
    finally:
        env.close()
    return episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="4bed")
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--only", default="vin,sb3", help="which trainers: vin, sb3 or both")
    parser.add_argument("--model", default="a2c", help="vin-doom's model: a2c, ts or ats")
    parser.add_argument("--algo", default="ppo", help="vin-doom's algorithm: ppo or a2c")
    parser.add_argument(
        "--sb3-net", default="nature", choices=("nature", "vin"), help="SB3's network"
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--eval-seed", type=int, default=100_000)
    parser.add_argument("--out", type=Path, default=Path("runs/learning"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    runners = {"vin": vin_run, "sb3": sb3_run}
    rows = []
    for seed in (int(s) for s in args.seeds.split(",")):
        for name in args.only.split(","):
            rows.append(runners[name](args, seed, args.out))
            print(json.dumps(rows[-1]), flush=True)
    print(
        f"\n{args.scene}, {args.frames} game frames, {args.episodes} evaluation episodes "
        f"from seed {args.eval_seed}, {os.cpu_count()} cores"
    )
    print(
        f"{'trainer':<20}{'seed':>5}{'success':>9}{'95% CI':>16}{'SPL':>7}{'wall s':>9}"
        f"{'frames/s':>10}"
    )
    for row in rows:
        low, high = wilson_interval(row["successes"], args.episodes)
        rate = args.frames / row["seconds"]
        print(
            f"{row['who']:<20}{row['seed']:>5}{row['successes'] / args.episodes:>9.2f}"
            f"{f'[{low:.2f}, {high:.2f}]':>16}{row['spl']:>7.2f}{row['seconds']:>9.0f}"
            f"{rate:>10.0f}"
        )
    speeds = {r["who"]: [] for r in rows}
    for row in rows:
        speeds[row["who"]].append(args.frames / row["seconds"])
    vin = [v for k, v in speeds.items() if k.startswith("vin")]
    if vin and "SB3 PPO" in speeds:
        ratio = np.median(vin[0]) / np.median(speeds["SB3 PPO"])
        print(f"frames/s, vin-doom / SB3 PPO: {ratio:.2f}x (medians over seeds)")


if __name__ == "__main__":
    main()

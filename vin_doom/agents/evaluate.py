"""Evaluate a trained checkpoint: success rate, SPL, reward and episode length with 95% CIs.

Episodes run one at a time in one env (the checkpoint's preprocessing: frame size, stack,
frame skip); episode ``i`` is reset with seed ``seed + i``, as in ``vin play``, so two
checkpoints evaluated with the same seed meet the same starts.

Actions are *sampled* from the policy by default (``greedy=False``): the agents are trained
as stochastic policies and the paper reports no greedy evaluation; an argmax policy of a
memoryless (frame-stack) agent can lock into a turning loop in a spot where its sampled
policy recovers. ``greedy=True`` takes the most probable action instead.

`evaluate_scenes` runs `evaluate` on each scene of a scene set (``4bed-1*``: plans held
out of training, for generalisation), the same episodes per scene, and pools them.

Intervals: Wilson score for the success rate (a proportion, sensible at 0 and 1 and for
few episodes), normal ``mean +- 1.96 * sd / sqrt(n)`` for SPL (clipped to [0, 1]), reward
and length (NaN for fewer than two episodes).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from scipy.stats import binomtest
from torch.distributions import Categorical

from vin_doom.agents.checkpoint import load_checkpoint, model_from_checkpoint

#: The standard normal's 97.5% quantile: a two-sided 95% interval is mean +- Z95 sd.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95% Wilson score interval of a proportion ``successes / n``; NaN for ``n == 0``."""
    if n == 0:
        return (float("nan"), float("nan"))
    interval = binomtest(successes, n).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(interval.low), float(interval.high))


def normal_interval(values: np.ndarray, z: float = Z95) -> tuple[float, float]:
    """``mean +- z * standard error``; NaN for fewer than two values."""
    if len(values) < 2:
        return (float("nan"), float("nan"))
    mean, half = float(np.mean(values)), z * float(np.std(values, ddof=1)) / math.sqrt(len(values))
    return (mean - half, mean + half)


def _estimate(mean: float, interval: tuple[float, float]) -> dict[str, float]:
    return {"mean": float(mean), "low": float(interval[0]), "high": float(interval[1])}


def _success_estimate(successes: int, n: int) -> dict[str, float]:
    """The success rate with its Wilson interval."""
    return _estimate(successes / n, wilson_interval(successes, n))


def _spl_estimate(spls: np.ndarray) -> dict[str, float]:
    """The mean SPL with its normal interval, clipped to SPL's range [0, 1]."""
    low, high = normal_interval(spls)
    return _estimate(spls.mean(), (max(low, 0.0), min(high, 1.0)))


def evaluate(
    checkpoint: Path,
    scene: str,
    episodes: int,
    seed: int = 0,
    *,
    greedy: bool = False,
    make_env: Callable[[dict[str, Any], str], gym.Env] | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` episodes of the checkpoint's agent in ``scene``.

    Returns ``{"checkpoint", "model", "scene", "episodes", "greedy", "success_rate", "spl",
    "reward", "length_steps", "length_frames", "per_episode"}``; each metric is
    ``{"mean", "low", "high"}`` (95% CI). Lengths are in agent steps and in game frames
    (steps x the checkpoint's frame skip). ``make_env(config, scene)`` builds the env
    (default `vin_doom.envs.wrappers.make_training_env` with the checkpoint's preprocessing).
    Raises `CheckpointError` for an unusable checkpoint.
    """
    if episodes < 1:
        raise ValueError("episodes must be >= 1")
    data = load_checkpoint(Path(checkpoint))
    model = model_from_checkpoint(data)
    return _evaluate_model(checkpoint, data, model, scene, episodes, seed, greedy, make_env)


def _evaluate_model(
    checkpoint: Path,
    data: dict[str, Any],
    model: torch.nn.Module,
    scene: str,
    episodes: int,
    seed: int,
    greedy: bool,
    make_env: Callable[[dict[str, Any], str], gym.Env] | None,
) -> dict[str, Any]:
    """`evaluate` with the checkpoint already loaded (`evaluate_scenes` loads it once:
    building a model costs seconds of weight initialisation)."""
    config = data["config"]
    # One env in this process, its engine in another: one torch thread, as in training (see
    # `A2CConfig.torch_threads`).
    torch.set_num_threads(1)
    env = (make_env or _training_env)(config, scene)
    generator = torch.Generator().manual_seed(seed)
    try:
        per_episode = [
            _run_episode(env, model, seed + i, greedy, generator, int(config["frame_skip"]))
            for i in range(episodes)
        ]
    finally:
        env.close()
    column = {k: np.array([e[k] for e in per_episode], dtype=float) for k in per_episode[0]}
    result: dict[str, Any] = {
        "checkpoint": str(checkpoint),
        "model": data["model"],
        "scene": scene,
        "episodes": episodes,
        "greedy": greedy,
        "success_rate": _success_estimate(int(column["success"].sum()), episodes),
        "spl": _spl_estimate(column["spl"]),
    }
    for name, key in (("reward", "reward"), ("length_steps", "steps"), ("length_frames", "frames")):
        result[name] = _estimate(column[key].mean(), normal_interval(column[key]))
    result["per_episode"] = per_episode
    return result


def _run_episode(
    env: gym.Env,
    model: torch.nn.Module,
    seed: int,
    greedy: bool,
    generator: torch.Generator,
    frame_skip: int,
) -> dict[str, Any]:
    """One episode from ``env.reset(seed=seed)``: its seed, success, SPL, reward and length."""
    obs, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        with torch.no_grad():
            logits, _ = model(torch.as_tensor(np.asarray(obs))[None])
        if greedy:
            action = int(logits.argmax(dim=1))
        else:
            probs = Categorical(logits=logits).probs
            action = int(torch.multinomial(probs, 1, generator=generator))
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        done = terminated or truncated
    steps = int(info.get("steps", 0))
    return {
        "seed": seed,
        "success": bool(info.get("success", False)),
        "spl": float(info.get("spl", 0.0)),
        "reward": total,
        "steps": steps,
        "frames": int(info.get("tics", steps * frame_skip)),
    }


def _training_env(config: dict[str, Any], scene: str) -> gym.Env:
    from vin_doom.envs.wrappers import make_training_env

    size = int(config["frame_size"])
    return make_training_env(
        scene, size=(size, size), stack=int(config["stack"]), frame_skip=int(config["frame_skip"])
    )


def format_table(result: dict[str, Any]) -> list[str]:
    """The metrics as aligned text lines (what ``vin eval`` prints)."""
    lines = [
        f"{result['model']} on {result['scene']}: {result['episodes']} episodes, "
        f"{'greedy' if result['greedy'] else 'sampled'} actions",
        f"{'metric':<14}{'mean':>10}{'95% CI':>22}",
    ]
    for name, label in (
        ("success_rate", "success"),
        ("spl", "SPL"),
        ("reward", "reward"),
        ("length_steps", "steps"),
        ("length_frames", "frames"),
    ):
        m = result[name]
        ci = "" if math.isnan(m["low"]) else f"[{m['low']:.3f}, {m['high']:.3f}]"
        lines.append(f"{label:<14}{m['mean']:>10.3f}{ci:>22}")
    return lines


def evaluate_scenes(
    checkpoint: Path,
    pattern: str,
    episodes_per_scene: int,
    seed: int = 0,
    *,
    greedy: bool = False,
    make_env: Callable[[dict[str, Any], str], gym.Env] | None = None,
) -> dict[str, Any]:
    """`evaluate` on each scene of ``pattern`` (see `vin_doom.envs.scene.resolve_scenes`).

    Every scene gets the same episodes and seeds, so scenes compare on equal terms. The
    checkpoint is loaded once and each scene's env is closed before the next one starts.
    Returns ``{"checkpoint", "model", "pattern", "scenes", "episodes_per_scene",
    "episodes", "greedy", "success_rate", "spl", "per_scene"}``: ``per_scene`` maps each
    scene to its `evaluate` result; ``success_rate`` (Wilson CI) and ``spl`` pool every
    episode of every scene.
    """
    from vin_doom.envs.scene import resolve_scenes

    if episodes_per_scene < 1:
        raise ValueError("episodes must be >= 1")
    scenes = resolve_scenes(pattern)
    data = load_checkpoint(Path(checkpoint))
    model = model_from_checkpoint(data)
    per_scene = {
        scene: _evaluate_model(
            checkpoint, data, model, scene, episodes_per_scene, seed, greedy, make_env
        )
        for scene in scenes
    }
    episodes = [e for result in per_scene.values() for e in result["per_episode"]]
    successes = sum(e["success"] for e in episodes)
    spls = np.array([e["spl"] for e in episodes], dtype=float)
    return {
        "checkpoint": str(checkpoint),
        "model": next(iter(per_scene.values()))["model"],
        "pattern": pattern,
        "scenes": scenes,
        "episodes_per_scene": episodes_per_scene,
        "episodes": len(episodes),
        "greedy": greedy,
        "success_rate": _success_estimate(successes, len(episodes)),
        "spl": _spl_estimate(spls),
        "per_scene": per_scene,
    }


def format_scene_table(result: dict[str, Any]) -> list[str]:
    """An `evaluate_scenes` result as aligned lines: one row per scene, then ``all``."""
    width = max(len("scene"), *(len(s) for s in result["scenes"]))
    lines = [
        f"{result['model']} on {result['pattern']}: {len(result['scenes'])} scenes x "
        f"{result['episodes_per_scene']} episodes, "
        f"{'greedy' if result['greedy'] else 'sampled'} actions",
        f"{'scene':<{width}}{'success':>10}{'95% CI':>18}{'SPL':>8}",
    ]
    rows = [(scene, r) for scene, r in result["per_scene"].items()] + [("all", result)]
    for name, r in rows:
        rate = r["success_rate"]
        ci = f"[{rate['low']:.3f}, {rate['high']:.3f}]"
        lines.append(f"{name:<{width}}{rate['mean']:>10.3f}{ci:>18}{r['spl']['mean']:>8.3f}")
    return lines


def to_json(result: dict[str, Any]) -> str:
    """A result as strict JSON: NaN (an interval of one episode) becomes null."""

    def clean(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v) for v in value]
        if isinstance(value, float) and not math.isfinite(value):
            return None
        return value

    return json.dumps(clean(result), indent=1, allow_nan=False) + "\n"

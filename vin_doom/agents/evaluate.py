"""Evaluate a trained checkpoint: success rate, SPL, reward and episode length with 95% CIs.

Episode ``i`` is reset with seed ``seed + i``, as in ``vin play``, so two checkpoints
evaluated with the same seed meet the same starts. The envs have the checkpoint's
preprocessing (frame size, stack, frame skip), the model its precision.

The episodes run ``num_envs`` at a time (default `DEFAULT_EVAL_ENVS`) in a
`vin_doom.envs.vector.VinVectorEnv` (NEXT_STEP autoreset, one worker process per core,
observations in shared memory), with one forward pass per vector step for every env in
an episode (the model traced at the vector env's batch size). Env ``k`` starts episode
``k``; an env whose episode ends is reset (with a ``reset_mask``, not by autoreset) with
the seed of the first episode not started yet, and once every episode has started it
idles: the vector env still steps it, its steps are ignored. Results are kept by episode
index, so ``per_episode`` is in episode order whichever ended first. ``num_envs=1`` runs
the episodes one after another in one env in this process (the sequential path). With
greedy actions both paths run the same episodes (the same success, steps, reward and SPL),
up to the batched forward pass rounding differently from a batch of one, which could flip
only an action whose logit equals another's to rounding.

Actions are *sampled* from the policy by default (``greedy=False``): the agents are trained
as stochastic policies and the paper reports no greedy evaluation; an argmax policy of a
memoryless (frame-stack) agent can lock into a turning loop in a spot where its sampled
policy recovers. ``greedy=True`` takes the most probable action instead. Samples come from
one ``torch.Generator`` seeded with ``seed``: the vectorised path draws for all its envs at
once, in another order than the sequential one, so sampled episodes differ between the two
paths and between numbers of envs (each is reproducible).

`evaluate_scenes` runs `evaluate` on each scene of a scene set (``4bed-1*``: plans held
out of training, for generalisation), the same episodes per scene, and pools them.

Intervals: Wilson score for the success rate (a proportion, sensible at 0 and 1 and for
few episodes), normal ``mean +- 1.96 * sd / sqrt(n)`` for SPL (clipped to [0, 1]), reward
and length (NaN for fewer than two episodes).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

# torch and scipy are imported where they are used: the vector env workers import this
# module (their env factory is `_training_env`) and need neither.
if TYPE_CHECKING:
    import torch

#: The standard normal's 97.5% quantile: a two-sided 95% interval is mean +- Z95 sd.
Z95 = 1.959963984540054
#: Envs `evaluate` runs side by side by default (``vin eval --envs``): enough that the
#: batched forward pass costs little per env and that both cores step envs.
DEFAULT_EVAL_ENVS = 16

#: ``make_env(config, scene)``: one env with the checkpoint's preprocessing.
MakeEnv = Callable[[dict[str, Any], str], gym.Env]
#: ``make_envs(config, scene, num_envs)``: a vector env of such envs, NEXT_STEP autoreset.
MakeEnvs = Callable[[dict[str, Any], str, int], VectorEnv]


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95% Wilson score interval of a proportion ``successes / n``; NaN for ``n == 0``."""
    from scipy.stats import binomtest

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


@dataclass(frozen=True)
class _Plan:
    """What `evaluate` runs in each scene: the episodes and seeds, how actions are chosen,
    and the envs (``make_env`` for one env, ``make_envs`` for a vector env)."""

    episodes: int
    seed: int
    greedy: bool
    num_envs: int
    make_env: MakeEnv | None
    make_envs: MakeEnvs | None
    obstacles: int | None = None  # None: as the checkpoint trained

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError("episodes must be >= 1")
        if self.obstacles is not None and self.obstacles < 0:
            raise ValueError(f"obstacles must be >= 0, got {self.obstacles}")
        if self.num_envs < 1:
            raise ValueError("num_envs must be >= 1")


def evaluate(
    checkpoint: Path,
    scene: str,
    episodes: int,
    seed: int = 0,
    *,
    greedy: bool = False,
    make_env: MakeEnv | None = None,
    num_envs: int = DEFAULT_EVAL_ENVS,
    make_envs: MakeEnvs | None = None,
    obstacles: int | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` episodes of the checkpoint's agent in ``scene``, ``num_envs`` at a
    time (1: one after another in one env in this process; see the module docstring), with
    ``obstacles`` towers per episode (default: as many as the checkpoint trained with).

    Returns ``{"checkpoint", "model", "scene", "episodes", "greedy", "success_rate", "spl",
    "reward", "length_steps", "length_frames", "hits", "per_episode"}``; each metric is
    ``{"mean", "low", "high"}`` (95% CI). Lengths are in agent steps and in game frames
    (steps x the checkpoint's frame skip). ``make_env(config, scene)`` builds one env
    (default `vin_doom.envs.wrappers.make_training_env` with the checkpoint's preprocessing);
    with ``num_envs > 1`` a given ``make_env``'s envs run in this process (a
    `SyncVectorEnv`), and ``make_envs(config, scene, num_envs)``, if given, builds the
    vector env instead (default: a `VinVectorEnv` of the default env). Raises
    `CheckpointError` for an unusable checkpoint.
    """
    plan = _Plan(episodes, seed, greedy, num_envs, make_env, make_envs, obstacles)
    data, model = _load(checkpoint)
    return _evaluate_model(checkpoint, data, model, scene, plan)


def _load(checkpoint: Path) -> tuple[dict[str, Any], torch.nn.Module]:
    from vin_doom.agents.checkpoint import load_checkpoint, model_from_checkpoint

    data = load_checkpoint(Path(checkpoint))
    return data, model_from_checkpoint(data)


def _evaluate_model(
    checkpoint: Path, data: dict[str, Any], model: torch.nn.Module, scene: str, plan: _Plan
) -> dict[str, Any]:
    """`evaluate` with the checkpoint already loaded (`evaluate_scenes` loads it once:
    building a model costs seconds of weight initialisation)."""
    import torch

    config = data["config"]
    if plan.obstacles is not None:
        config = {**config, "obstacles": plan.obstacles}
    # The envs step in other processes (engines, vector env workers): one torch thread, as
    # in training (see `A2CConfig.torch_threads`).
    torch.set_num_threads(1)
    policy = _Policy(model, plan.greedy, torch.Generator().manual_seed(plan.seed))
    frame_skip = int(config["frame_skip"])
    num_envs = min(plan.num_envs, plan.episodes)
    if num_envs == 1:
        env = (plan.make_env or _training_env)(config, scene)
        try:
            per_episode = [
                _run_episode(env, policy, plan.seed + i, frame_skip) for i in range(plan.episodes)
            ]
        finally:
            env.close()
    else:
        envs = _vector_envs(plan, config, scene, num_envs)
        try:
            per_episode = _run_vectorised(envs, policy, plan, frame_skip)
        finally:
            envs.close()
    obstacles = int(config.get("obstacles", 0))
    return _summary(checkpoint, data, scene, plan.greedy, per_episode, obstacles)


def _summary(
    checkpoint: Path,
    data: dict[str, Any],
    scene: str,
    greedy: bool,
    per_episode: list[dict[str, Any]],
    obstacles: int = 0,
) -> dict[str, Any]:
    """`evaluate`'s result: the metrics of ``per_episode`` with their intervals."""
    episodes = len(per_episode)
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
    for name, key in (
        ("reward", "reward"),
        ("length_steps", "steps"),
        ("length_frames", "frames"),
        ("hits", "hits"),
    ):
        result[name] = _estimate(column[key].mean(), normal_interval(column[key]))
    result["obstacles"] = obstacles
    result["per_episode"] = per_episode
    return result


@dataclass(frozen=True)
class _Policy:
    """The checkpoint's agent acting: greedy, or sampling from ``generator``."""

    model: torch.nn.Module
    greedy: bool
    generator: torch.Generator
    #: Traces of the model (`vin_doom.agents.models.traced`) by the batch size they are fixed to.
    traces: dict[int, Callable[..., Any]] = field(default_factory=dict)

    def trace(self, observations: np.ndarray) -> None:
        """Trace the model at ``observations``' batch size: the vector env's, that of most
        steps. A trace computes the same numbers as the model, without the Python of its
        modules, a large share of the forward pass at this batch."""
        import torch

        from vin_doom.agents.models import traced

        self.traces[len(observations)] = traced(self.model, torch.as_tensor(observations))

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        """The actions of a batch of observations, from one forward pass."""
        import torch
        from torch.distributions import Categorical

        forward = self.traces.get(len(observations), self.model)
        with torch.no_grad():
            logits, _ = forward(torch.as_tensor(observations))
        if self.greedy:
            return logits.argmax(dim=1).numpy()
        probs = Categorical(logits=logits).probs
        return torch.multinomial(probs, 1, generator=self.generator)[:, 0].numpy()


def _run_episode(env: gym.Env, policy: _Policy, seed: int, frame_skip: int) -> dict[str, Any]:
    """One episode from ``env.reset(seed=seed)``: its seed, success, SPL, reward and length."""
    obs, info = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action = int(policy(np.asarray(obs)[None])[0])
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return _episode_result(seed, info, total, frame_skip)


def _run_vectorised(
    envs: VectorEnv, policy: _Policy, plan: _Plan, frame_skip: int
) -> list[dict[str, Any]]:
    """The plan's episodes on ``envs`` (NEXT_STEP autoreset), each env taking the first
    episode not started yet when its own ends; results in episode order."""
    mode = envs.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if mode != AutoresetMode.NEXT_STEP:  # the final infos would be elsewhere
        raise ValueError(f"evaluation needs NEXT_STEP autoreset, the vector env has {mode}")
    n = envs.num_envs
    episode = np.arange(n)  # the episode each env runs; -1 once none is left for it
    totals = np.zeros(n)
    results: list[dict[str, Any]] = [{} for _ in range(plan.episodes)]
    obs, _ = envs.reset(seed=[plan.seed + k for k in range(n)])
    policy.trace(obs)
    started = n
    while (episode >= 0).any():
        active = episode >= 0
        actions = np.zeros(n, dtype=np.int64)  # an idle env's action is ignored
        actions[active] = policy(obs if active.all() else obs[active])
        obs, rewards, terminated, truncated, infos = envs.step(actions)
        totals[active] += rewards[active]
        restart = np.zeros(n, dtype=bool)
        for k in np.flatnonzero(active & (terminated | truncated)):
            i = int(episode[k])
            results[i] = _episode_result(plan.seed + i, _env_info(infos, k), totals[k], frame_skip)
            totals[k] = 0.0
            restart[k] = started < plan.episodes
            episode[k] = started if restart[k] else -1
            started += int(restart[k])
        if restart.any():
            # Reset now with the next episode's seed: autoreset would draw the start from
            # the env's own generator, not from the episode's seed.
            seeds = [plan.seed + int(episode[k]) if restart[k] else None for k in range(n)]
            obs, _ = envs.reset(seed=seeds, options={"reset_mask": restart})
    return results


def _env_info(infos: dict[str, Any], k: int) -> dict[str, Any]:
    """Env ``k``'s entries of vector infos (gymnasium's format: ``key`` an array over the
    envs, ``_key`` the mask of those that have it); nested dicts are left out."""
    masks = {key[1:]: mask for key, mask in infos.items() if key.startswith("_")}
    return {
        key: infos[key][k]
        for key, mask in masks.items()
        if mask[k] and key in infos and not isinstance(infos[key], dict)
    }


def _episode_result(
    seed: int, info: dict[str, Any], total: float, frame_skip: int
) -> dict[str, Any]:
    """An episode's row of ``per_episode``, from its last info and its summed reward."""
    steps = int(info.get("steps", 0))
    return {
        "seed": seed,
        "success": bool(info.get("success", False)),
        "spl": float(info.get("spl", 0.0)),
        "reward": float(total),
        "steps": steps,
        "frames": int(info.get("tics", steps * frame_skip)),
        "hits": int(info.get("hits", 0)),
    }


def _training_env(config: dict[str, Any], scene: str, **env_kwargs: Any) -> gym.Env:
    """The env of both paths: the checkpoint's preprocessing and task (obstacles, reward
    preset) on ``scene``; ``env_kwargs`` go to `make_training_env` too (tests shorten the
    episodes)."""
    from vin_doom.agents.config import env_settings
    from vin_doom.envs.wrappers import make_training_env

    return make_training_env(scene, **env_settings(config), **env_kwargs)


def _vector_envs(plan: _Plan, config: dict[str, Any], scene: str, num_envs: int) -> VectorEnv:
    """``plan.make_envs``'s vector env; else ``plan.make_env``'s envs in this process (a
    caller's factory need not pickle); else `_training_env` in a `VinVectorEnv`."""
    if plan.make_envs is not None:
        return plan.make_envs(config, scene, num_envs)
    if plan.make_env is not None:
        return SyncVectorEnv([functools.partial(plan.make_env, config, scene)] * num_envs)
    from vin_doom.envs.vector import VinVectorEnv

    # `_training_env` looked up now, so that the workers run what the sequential path runs.
    # The observations are read before the next step: views of shared memory, no copies.
    make = functools.partial(_training_env, config, scene)
    return VinVectorEnv([make] * num_envs, copy=False)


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
        *([("hits", "hits")] if result.get("obstacles") else []),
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
    make_env: MakeEnv | None = None,
    num_envs: int = DEFAULT_EVAL_ENVS,
    make_envs: MakeEnvs | None = None,
    obstacles: int | None = None,
) -> dict[str, Any]:
    """`evaluate` on each scene of ``pattern`` (see `vin_doom.envs.scene.resolve_scenes`).

    Every scene gets the same episodes and seeds, so scenes compare on equal terms. The
    checkpoint is loaded once and each scene's envs are closed before the next one starts
    (``num_envs``, ``make_env``, ``make_envs`` and ``obstacles`` as in `evaluate`).
    Returns ``{"checkpoint", "model", "pattern", "scenes", "episodes_per_scene",
    "episodes", "greedy", "success_rate", "spl", "per_scene"}``: ``per_scene`` maps each
    scene to its `evaluate` result; ``success_rate`` (Wilson CI) and ``spl`` pool every
    episode of every scene.
    """
    from vin_doom.envs.scene import resolve_scenes

    plan = _Plan(episodes_per_scene, seed, greedy, num_envs, make_env, make_envs, obstacles)
    scenes = resolve_scenes(pattern)
    data, model = _load(checkpoint)
    per_scene = {scene: _evaluate_model(checkpoint, data, model, scene, plan) for scene in scenes}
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

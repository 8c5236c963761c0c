"""Many VIN envs at once: one worker process per env, each with its own engine.

`make_vector_env` builds a gymnasium `AsyncVectorEnv` (or `SyncVectorEnv`) of
`make_training_env` (stacked grayscale frames) or of raw `VinEnv` (Dict
observations, ``wrappers=False``). `VinEnv` starts ViZDoom lazily in ``reset``,
so each engine is started inside the worker that owns it; the env factories
are module-level `functools.partial` objects, picklable under any
multiprocessing start method.

Workers are started with ``forkserver`` by default: the parent may hold
threads (torch, a running engine) that ``fork`` would copy in an undefined
state, and ``forkserver`` starts workers from a clean, single-threaded
process about as fast as ``fork`` (see ``benchmarks/env_speed.py``).
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
from gymnasium.utils import seeding
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv, VectorEnv

DEFAULT_CONTEXT = "forkserver"


def _make_worker_env(
    index: int, seed: int | None, wrappers: bool, scene: str, kwargs: dict[str, Any]
) -> gym.Env:
    """Runs in the worker: make env ``index``; seed its generator with ``seed + index``."""
    if wrappers:
        from vin_doom.wrappers import make_training_env

        env = make_training_env(scene, **kwargs)
    else:
        from vin_doom.env import VinEnv

        env = VinEnv(scene, **kwargs)
    if seed is not None:
        # The first reset() without a seed already draws from this stream.
        env.unwrapped.np_random, _ = seeding.np_random(seed + index)
    return env


def make_vector_env(
    scene: str = "1bed",
    num_envs: int = 2,
    *,
    asynchronous: bool = True,
    seed: int | None = None,
    wrappers: bool = True,
    context: str | None = DEFAULT_CONTEXT,
    **kwargs: Any,
) -> VectorEnv:
    """``num_envs`` envs on ``scene``; ``kwargs`` go to `make_training_env` (or to
    `VinEnv` when ``wrappers=False``).

    ``asynchronous``: one worker process per env (`AsyncVectorEnv`, started with
    multiprocessing ``context``), else all in this process (`SyncVectorEnv`).
    ``seed``: env ``i`` draws its starts from ``seed + i`` from the first
    ``reset()`` on (``reset(seed=s)`` reseeds as usual), and the action space is
    seeded with ``seed``. Autoreset is gymnasium's default (next-step).
    Call ``close()``: it stops every worker and its engine.
    """
    if num_envs < 1:
        raise ValueError("num_envs must be >= 1")
    fns = [
        functools.partial(_make_worker_env, i, seed, wrappers, scene, dict(kwargs))
        for i in range(num_envs)
    ]
    if asynchronous:
        envs: VectorEnv = AsyncVectorEnv(fns, context=context)
    else:
        envs = SyncVectorEnv(fns)
    if seed is not None:
        envs.action_space.seed(seed)
    return envs

"""Training checkpoints that ``torch.load(path, weights_only=True)`` reads back.

A checkpoint is one dict of tensors and primitives (no pickled custom objects):

- ``format``, ``version``: what this file is (`FORMAT`, `VERSION`).
- ``model``: the model's name (``a2c``, ``ts``, ``ats``); ``model_state``: its ``state_dict``.
- ``optimizer_state``: the Adam ``state_dict`` (absent from a policy file, `save_policy`).
- ``config``: the `A2CConfig` as a dict of primitives (paths as strings), its per-algorithm
  defaults resolved (`A2CConfig.as_dict`).
- ``update``, ``agent_steps``, ``game_frames``, ``wall_time``, ``episodes``: progress so far.
- ``rng``: torch, NumPy and Python RNG states (`rng_state`).
- ``recent_episodes``: the episode statistics window of the progress log.

Files are written atomically (`vin_doom.files.atomic_path`): a crash while saving leaves the
previous checkpoint intact, and the next save removes the temporary file it left. A save
that fails (a full disk) is an OSError naming the checkpoint. Anything wrong with a file
(unreadable, not a checkpoint, another model, other shapes, a config field past
`CONFIG_LIMITS`) is a `CheckpointError` with a one-line message.
"""

from __future__ import annotations

import io
import random
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from vin_doom.agents.config import AUX_WEIGHTS, TUTORED, observation_channels
from vin_doom.agents.models import (
    ActorCritic,
    make_model,
    resolve_precision,
    state_dict_mismatch,
)
from vin_doom.agents.progress import naming
from vin_doom.envs.wrappers import AUX_SHAPES
from vin_doom.files import write_atomic

FORMAT = "vin-doom/a2c-checkpoint"
VERSION = 1
#: The file a run keeps its latest checkpoint in, inside the run folder.
CHECKPOINT_NAME = "checkpoint.pt"
_REQUIRED = ("model", "model_state", "config", "update", "agent_steps")
#: What only training needs: a policy file (`save_policy`) leaves these out.
TRAINING_STATE = ("optimizer_state", "rng", "recent_episodes")
#: The largest value of each config field that sizes a model or what it sees: past these a
#: config is damaged or hostile (``frame_size=100000`` asks for a 20 TB model). Frames are
#: the screen scaled down, and ViZDoom's screens are at most 1920 pixels wide.
CONFIG_LIMITS = {"frame_size": 1024, "stack": 64, "frame_skip": 1000}


class CheckpointError(Exception):
    """A checkpoint that cannot be used: unreadable, not ours, or for another model/shape."""


def rng_state() -> dict[str, Any]:
    """torch, NumPy (global) and Python ``random`` states, as tensors and primitives."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {
            "bit_generator": str(name),
            "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": _to_lists(random.getstate()),
    }


def set_rng_state(state: Mapping[str, Any]) -> None:
    """Restore what `rng_state` returned."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(
        (
            n["bit_generator"],
            n["keys"].numpy().astype(np.uint32),
            n["pos"],
            n["has_gauss"],
            n["cached_gaussian"],
        )
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def _to_lists(value: Any) -> Any:
    return [_to_lists(v) for v in value] if isinstance(value, tuple) else value


def save_checkpoint(
    path: Path,
    *,
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    config: Mapping[str, Any],
    update: int,
    agent_steps: int,
    game_frames: int,
    wall_time: float,
    episodes: int = 0,
    recent_episodes: list[list[float]] | None = None,
    reward_stats: dict[str, float] | None = None,
    advantage_stats: dict[str, float] | None = None,
    curriculum: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint to ``path`` atomically; returns ``path``. ``reward_stats``,
    ``advantage_stats`` and ``curriculum``: the states of
    `vin_doom.agents.reward_norm.RewardNormalizer`,
    `vin_doom.agents.advantage_norm.AdvantageNormalizer` and
    `vin_doom.agents.curriculum.Curriculum`, in runs that have them."""
    path = Path(path)
    data = {
        "format": FORMAT,
        "version": VERSION,
        "model": str(config["model"]),
        "model_state": {k: v.detach().clone() for k, v in model.state_dict().items()},
        "optimizer_state": optimizer.state_dict(),
        "config": dict(config),
        "update": int(update),
        "agent_steps": int(agent_steps),
        "game_frames": int(game_frames),
        "wall_time": float(wall_time),
        "episodes": int(episodes),
        "rng": rng_state(),
        "recent_episodes": [list(map(float, e)) for e in recent_episodes or []],
    }
    states = (
        ("reward_stats", reward_stats),
        ("advantage_stats", advantage_stats),
        ("curriculum", curriculum),
    )
    for name, state in states:
        if state is not None:
            data[name] = dict(state)
    _write(path, data)
    return path


def _write(path: Path, data: dict[str, Any]) -> None:
    """``torch.save`` to ``path`` atomically, the temporary files a killed save left there
    removed first; OSErrors name ``path``. Serialised in memory, then written: a failed
    write is then the OSError it is (torch's file writer makes it a RuntimeError)."""
    buffer = io.BytesIO()
    torch.save(data, buffer)
    with naming(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_parts(path)
        write_atomic(path, buffer.getvalue())


def remove_stale_parts(path: Path) -> list[Path]:
    """Remove the temporary files of ``path`` (``.<name>.<random>.part`` beside it) that a
    save killed midway left; returns them. Only one process writes a run's checkpoint (the
    run folder's lock, `vin_doom.agents.progress.run_folder`), so none is a live one."""
    pattern = re.compile(rf"\.{re.escape(path.name)}\.[^.]+\.part")
    stale = [p for p in path.parent.glob(".*.part") if pattern.fullmatch(p.name)]
    for part in stale:
        part.unlink(missing_ok=True)
    return stale


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read and check a checkpoint (``weights_only=True``); `CheckpointError` if unusable."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # zip, pickle and EOF errors alike: a damaged or foreign file
        first = str(error).strip().splitlines()[0] if str(error).strip() else ""
        raise CheckpointError(
            f"{path}: not a readable checkpoint ({type(error).__name__}: {first[:160]})"
        ) from error
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a vin-doom training checkpoint")
    if data.get("version") != VERSION:
        raise CheckpointError(
            f"{path}: checkpoint version {data.get('version')!r}, this code reads {VERSION}"
        )
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks {', '.join(missing)}")
    data["path"] = str(path)
    return data


def save_policy(checkpoint: Path, path: Path) -> Path:
    """The checkpoint's policy alone: the same format without the optimizer and RNG states,
    a third of the size. `vin eval` and ``--tutor`` read it; ``--resume`` cannot."""
    data = load_checkpoint(checkpoint)
    policy = {k: v for k, v in data.items() if k not in (*TRAINING_STATE, "path")}
    path = Path(path)
    _write(path, policy)
    return path


def check_resumable_file(data: Mapping[str, Any]) -> None:
    """Raise `CheckpointError` for a loaded file that lacks what resuming needs."""
    missing = [k for k in TRAINING_STATE[:2] if k not in data]
    if missing:
        raise CheckpointError(
            f"{data.get('path', 'checkpoint')}: a policy file (no {', '.join(missing)}) "
            "cannot be resumed; resume from the run's checkpoint.pt"
        )


def check_config_limits(config: Mapping[str, Any]) -> None:
    """Raise ValueError naming the first field of ``config`` in `CONFIG_LIMITS` that is not
    an integer from 1 to its limit (fields it lacks are left to those who read them)."""
    for name, most in CONFIG_LIMITS.items():
        value = config.get(name, 1)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
            raise ValueError(f"{name}={value!r} is implausible: expected an integer 1 to {most}")


def build_model(config: Mapping[str, Any], device: torch.device | str = "cpu") -> ActorCritic:
    """The (untrained) model a config describes, on ``device``: ``model``, ``stack``,
    ``frame_size``, ``precision`` (fp32 for configs older than it; ``auto`` as ``device``
    computes) and a head per auxiliary loss weighted. A config past `CONFIG_LIMITS` is a
    ValueError, before anything is allocated: new runs, ``--resume``, ``vin eval`` and
    tutors all make their model here."""
    check_config_limits(config)
    size = int(config["frame_size"])
    name = str(config["model"])
    channels = observation_channels(int(config["stack"]), bool(config.get("colour", False)))
    model = make_model(name, in_channels=channels, frame_size=(size, size))
    model.precision = resolve_precision(str(config.get("precision", "fp32")), device)
    targets = [t for t, name in AUX_WEIGHTS.items() if float(config.get(name, 0.0)) > 0]
    model.add_aux_heads({target: AUX_SHAPES[target] for target in targets})
    return model.to(device)


def load_model_state(model: nn.Module, state: Mapping[str, torch.Tensor], source: str) -> None:
    """``model.load_state_dict(state, strict=True)``, with a one-line `CheckpointError`
    naming missing, unexpected and mis-shaped keys when the state does not fit."""
    problems = state_dict_mismatch(model.state_dict(), state)
    if problems:
        raise CheckpointError(f"{source}: weights do not fit the model: {problems}")
    model.load_state_dict(dict(state), strict=True)


def model_from_checkpoint(data: Mapping[str, Any]) -> ActorCritic:
    """The trained model of a loaded checkpoint (eval mode)."""
    source = str(data.get("path", "checkpoint"))
    try:
        model = build_model(data["config"])
    except (KeyError, ValueError, TypeError) as error:
        raise CheckpointError(f"{source}: config describes no model ({error})") from error
    load_model_state(model, data["model_state"], source)
    return model.eval()


def tutor_state(data: Mapping[str, Any]) -> dict[str, torch.Tensor]:
    """The tutor weights (``tutor.*`` keys, prefix removed) of a TS/ATS checkpoint."""
    source = str(data.get("path", "checkpoint"))
    if data["model"] not in TUTORED:
        raise CheckpointError(
            f"{source}: an {data['model']} checkpoint has no tutor; a tutor comes from a "
            "ts or ats checkpoint"
        )
    prefix = "tutor."
    return {k[len(prefix) :]: v for k, v in data["model_state"].items() if k.startswith(prefix)}

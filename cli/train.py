"""``vin train``: one training run. Its options are `A2CConfig`'s fields (`TRAINING`).

Under torchrun each process is a rank of one distributed run
(`vin_doom.agents.distributed`): ``--envs`` is per rank, ``--frames`` the run's; rank 0
alone checks ``--out``, holds it and writes there, and says what was trained.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Annotated, Any

import typer

from vin_doom.agents.config import ALGOS, DEVICES, MODELS, PRECISIONS, A2CConfig
from vin_doom.doom.rewards import REWARD_PRESETS
from vin_doom.signals import terminate_as_interrupt

from .common import (
    check_output,
    fail,
    one_line_errors,
    say,
    start_env_server,
)
from .settings import Settings, opt, with_settings

#: The help panel of the hyperparameters rarely changed (after the everyday options).
TUNING = "Hyperparameters"
#: The options in `TUNING`: PPO's among them, and those that count something (at least 1).
TUNED = (
    "gamma",
    "reward_scale",
    "advantage_ema",
    "anneal_lr",
    "adam_eps",
    "ent_coef",
    "vf_coef",
    "value_huber",
    "max_grad_norm",
    "gae_lambda",
    "clip_coef",
    "clip_vloss",
    "target_kl",
    "decoupled",
    "update_threads",
)
TUNED_COUNTS = (
    "update_epochs",
    "num_minibatches",
    "frame_skip",
    "frame_size",
    "stack",
    "torch_threads",
    "log_every",
)
#: Where an `A2CConfig` field's option differs from ``--field-name``, is bounded or tuning.
OPTIONS = {
    "model": opt(choices=MODELS),
    "algo": opt(choices=ALGOS),
    "precision": opt(choices=PRECISIONS),
    "device": opt(choices=DEVICES),
    "rewards": opt(choices=tuple(REWARD_PRESETS)),
    "obstacles": opt(min=0),
    "frames": opt(min=1),
    "num_envs": opt("--envs", min=1),
    "num_steps": opt("--steps", min=1),
    "checkpoint_every": opt(min=1),
    **{name: opt(rich_help_panel=TUNING) for name in TUNED},
    **{name: opt(min=1, rich_help_panel=TUNING) for name in TUNED_COUNTS},
}
#: Every field of `A2CConfig` is an option of ``vin train``.
TRAINING = Settings(A2CConfig, OPTIONS)


@with_settings(TRAINING)
def train(
    resume: Annotated[bool, typer.Option(help="Continue the checkpoint in --out.")] = False,
    **settings: Any,
) -> None:
    """Train an A2C, TS or ATS agent with A2C or PPO; checkpoint.pt and progress.csv go to
    --out. Under torchrun, one run over all its processes: --envs each, --frames in all."""
    config = A2CConfig(**TRAINING.values(settings))
    run_dir, before = config.run_dir, _files(config.run_dir)
    # Under torchrun, rank 0 speaks for the run (as `vin_doom.agents.distributed.launched`
    # reads it; that module imports torch, which waits until the env server started).
    main = os.environ.get("RANK", "0") in ("", "0")

    def left_behind() -> str | None:  # on Ctrl-C or SIGTERM
        if _files(run_dir) != before:
            return None  # the trainer saved a checkpoint and said so
        return f"before the first update; nothing written to {run_dir}"

    with (
        one_line_errors(outputs={"--out": run_dir}, interrupted=left_behind if main else None),
        terminate_as_interrupt(),
    ):
        if main:
            check_output("--out", run_dir, folder=True)
        start_env_server()
        result = _train(config, resume)
    if main:
        say(
            f"trained {result.update} updates ({result.agent_steps} agent steps, "
            f"{result.game_frames} game frames) in {result.wall_time:.1f} s; "
            f"checkpoint {result.checkpoint}"
        )


def _train(config: A2CConfig, resume: bool) -> Any:
    """The run, its folder held throughout: a second run on it is refused before it
    writes a byte (`vin_doom.agents.progress.run_folder`). Distributed: the ranks join
    first (so that none waits for one that failed before), then rank 0 holds the folder
    and builds a missing scene while the others wait (a shared folder, or the scene built
    on every machine beforehand, serves the other machines)."""
    from vin_doom.agents.distributed import DistributedError, joined
    from vin_doom.agents.progress import run_folder
    from vin_doom.files import LockedError

    try:
        with joined(config.device) as world:
            hold = run_folder(config.run_dir) if world.is_main else contextlib.nullcontext()
            with hold:
                from vin_doom.agents.checkpoint import CheckpointError
                from vin_doom.agents.trainer import TrainingFault
                from vin_doom.agents.trainer import train as run_training
                from vin_doom.build.scenes import build_missing

                try:
                    world.from_main(lambda: bool(build_missing(config.scene)))  # before any worker
                    return run_training(config, resume=resume)
                except (CheckpointError, TrainingFault, DistributedError) as error:
                    fail(str(error))
    except LockedError as error:
        fail(f"--out {config.run_dir}: another run writes here ({error})")
    except DistributedError as error:  # joining the other ranks
        fail(str(error))


def _files(folder: Path) -> dict[str, int]:
    """Name -> modification time of the files in ``folder`` but the hidden ones (the lock,
    temporary files); empty if there is no such folder."""
    try:
        return {p.name: p.stat().st_mtime_ns for p in folder.iterdir() if p.name[0] != "."}
    except OSError:
        return {}

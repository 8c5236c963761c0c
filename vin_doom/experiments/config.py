"""The settings of one experiment (`ExperimentConfig`): an `A2CConfig` that every run
shares, and the experiment's own budget, seeds and evaluation.

No torch here: the command line builds ``vin eval``'s experiment options from these fields
and their ``metadata["help"]``, and ``vin --help`` must stay fast.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vin_doom.agents.config import MODELS, A2CConfig

#: Where the runs go (`vin_doom.experiments.executors`): this machine's process pool, or Ray.
EXECUTORS = ("local", "ray")

#: Game frames per run of an experiment, tutors included unless told otherwise: 4bed needs
#: about 700k before A2C from scratch passes 50% training success (docs/results.md).
EXPERIMENT_FRAMES = 1_000_000
#: Evaluation episodes: ``vin eval``'s default, and each experiment run's after training.
EVAL_EPISODES = 100
#: Training settings each run sets for itself (which agent, where, which seed, which tutor).
PER_RUN = ("model", "scene", "seed", "tutor", "out")
#: Training settings a summary always records; any other only where it is not the default.
SUMMARY_TRAINING = ("frames", "num_envs", "num_steps", "lr", "shaping", "freeze_tutor")


def _help(default: Any, text: str) -> Any:
    return field(default=default, metadata={"help": text})


@dataclass
class ExperimentConfig:
    """Budget and settings shared by every run of an experiment; each field's
    ``metadata["help"]`` says what it is."""

    train: A2CConfig = field(
        default_factory=lambda: A2CConfig(frames=EXPERIMENT_FRAMES),
        metadata={"help": "Training settings of every run (`PER_RUN` fields are each run's)."},
    )
    tutor_frames: int | None = _help(
        None, "Game frames per tutor run (default: as many as every other run)."
    )
    seeds: int = _help(3, "Seeds per model (0, 1, ...).")
    models: tuple[str, ...] = _help(MODELS, f"Agents to train (a subset of {', '.join(MODELS)}).")
    thresholds: tuple[float, ...] = _help(
        (0.5, 0.8), "Success rates whose first crossings are reported (frames to each)."
    )
    eval_episodes: int = _help(
        EVAL_EPISODES, "Evaluation episodes per run after training (0: none)."
    )
    jobs: int = _help(1, "Runs at a time (each with its own env workers).")
    executor: str = _help(
        "local",
        "Where the runs go: local (--jobs at a time on this machine) or ray (one Ray task per "
        "run asking for --envs CPUs, as many at once as the cluster has free; it needs "
        "vin-doom's ray extra).",
    )
    ray_address: str | None = _help(
        None,
        "With --executor ray, the cluster to connect to (ray.init's address: auto, HOST:6379, "
        "ray://HOST:10001; default $RAY_ADDRESS, else a Ray instance started here for the "
        "experiment).",
    )
    runs_dir: Path = field(
        default_factory=lambda: Path("runs"),
        metadata={"help": "Folder of the runs and of the cached tutors."},
    )

    @property
    def tutor_budget(self) -> int:
        """Game frames per tutor run: ``tutor_frames``, or the runs' ``train.frames``."""
        return self.tutor_frames if self.tutor_frames is not None else self.train.frames

    def check(self) -> None:
        """Raise ValueError for settings that cannot run."""
        unknown = set(self.models) - set(MODELS)
        if unknown or not self.models:
            raise ValueError(f"models must be a non-empty subset of {', '.join(MODELS)}")
        if self.tutor_budget < 1:
            raise ValueError("tutor_frames must be >= 1")
        for name in ("seeds", "jobs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        if self.eval_episodes < 0:
            raise ValueError("eval_episodes must be >= 0")
        if not self.thresholds or not all(0 < t <= 1 for t in self.thresholds):
            raise ValueError("thresholds must be one or more success rates in (0, 1]")
        self._check_executor()
        # The shared settings alone: a tutor is each run's own, and so is freezing it.
        dataclasses.replace(self.train, tutor=None, freeze_tutor=False).check()

    def _check_executor(self) -> None:
        if self.executor not in EXECUTORS:
            raise ValueError(f"unknown executor {self.executor!r}; choose {', '.join(EXECUTORS)}")
        if self.executor != "ray" and self.ray_address is not None:
            raise ValueError("ray_address is the ray executor's: choose executor ray")
        if self.executor == "ray" and self.jobs != 1:
            raise ValueError(
                "jobs bounds the local pool: on Ray each run asks for num_envs CPUs and the "
                "cluster's free CPUs decide how many run at once"
            )

    def settings(self) -> dict[str, Any]:
        """What a summary records: the experiment's fields and the shared training settings."""
        defaults = A2CConfig().as_dict()
        training = {
            name: value
            for name, value in self.train.as_dict().items()
            if name not in PER_RUN and (name in SUMMARY_TRAINING or value != defaults[name])
        }
        return {
            "frames": training.pop("frames"),
            "tutor_frames": self.tutor_budget,
            "seeds": self.seeds,
            "models": ",".join(self.models),
            **training,
            "thresholds": list(self.thresholds),
            "eval_episodes": self.eval_episodes,
            "jobs": self.jobs,
            **({"executor": self.executor} if self.executor != "local" else {}),
            "runs_dir": str(self.runs_dir),
        }

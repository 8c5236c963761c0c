"""The hyperparameters of one training run (`A2CConfig`) and the names they choose from.

No torch here: the command line builds ``vin train``'s options from `A2CConfig`'s fields and
their ``metadata["help"]``, and ``vin --help`` must stay fast.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The paper's three agents: A2C, tutor-student and attention-based tutor-student.
MODELS = ("a2c", "ts", "ats")
#: What a model's feature extractors compute in (`vin_doom.agents.models.ActorCritic.precision`):
#: bf16 is bfloat16 autocast; the weights, the heads and Adam stay float32, so values and
#: log-probabilities keep float32 resolution.
MODEL_PRECISIONS = ("fp32", "bf16")
#: What a config may ask for; ``auto`` is bf16 where the CPU has native bfloat16.
PRECISIONS = ("auto", *MODEL_PRECISIONS)


def choices(names: tuple[str, ...]) -> str:
    """``("a", "b", "c")`` -> ``"a, b or c"`` (for error messages)."""
    return f"{', '.join(names[:-1])} or {names[-1]}" if len(names) > 1 else "".join(names)


def _help(default: Any, text: str) -> Any:
    return field(default=default, metadata={"help": text})


@dataclass
class A2CConfig:
    """Hyperparameters of one training run; each field's ``metadata["help"]`` says what it is."""

    model: str = _help("ats", "Agent: a2c, ts (tutor-student) or ats (attention tutor-student).")
    scene: str = _help("1bed", "Scene to train in: a canonical scene (1bed) or a plan (4bed-07).")
    frames: int = _help(
        1_000_000, "Budget in game frames (= agent steps x frame skip, summed over envs)."
    )
    num_envs: int = _help(2, "Parallel envs (spread over one worker process per core).")
    num_steps: int = _help(
        20,
        "n of the n-step rollout per env and update (the A2C paper uses 5; longer rollouts "
        "mean fewer updates per frame, which a CPU learner needs to keep up with the envs).",
    )
    gamma: float = _help(0.99, "Discount factor.")
    normalize_advantages: bool = _help(
        False,
        "Standardise the advantages of each update (mean 0, std 1 over its valid steps), "
        "as PPO implementations do.",
    )
    lr: float = _help(7e-4, "Adam learning rate.")
    adam_eps: float = _help(1e-5, "Adam epsilon.")
    ent_coef: float = _help(0.01, "Entropy bonus weight.")
    vf_coef: float = _help(0.5, "Value loss weight.")
    max_grad_norm: float = _help(0.5, "Gradient norm clip.")
    frame_skip: int = _help(4, "Game frames (tics) per agent step.")
    shaping: float = _help(
        1.0,
        "Weight of the env's potential-based geodesic shaping (0: the paper's sparse reward).",
    )
    frame_size: int = _help(84, "Height and width of the grayscale frames.")
    stack: int = _help(4, "Frames stacked into one observation.")
    seed: int = _help(0, "Seed of the model init, the env resets and the action sampling.")
    torch_threads: int = _help(
        1,
        "torch's intra-op threads. 1: the env workers own the other cores, and torch's "
        "spinning threads slow down badly on a core they share with a worker.",
    )
    tutor: str | None = _help(None, "TS/ATS checkpoint whose tutor to load (ts/ats only).")
    freeze_tutor: bool = _help(False, "Keep the tutor's weights fixed (ts/ats only).")
    out: str | None = _help(None, "Run folder; default runs/<model>-<scene>-s<seed>.")
    checkpoint_every: int = _help(
        100, "Updates per segment: a checkpoint and an env reset at each segment boundary."
    )
    log_every: int = _help(10, "Updates between rows of progress.csv.")
    precision: str = _help(
        "auto",
        "Arithmetic of the convolutions: bf16 (bfloat16 autocast; the heads, weights and Adam "
        "stay float32), fp32, or auto: bf16 where the CPU has native bfloat16 (AMX/AVX512-BF16).",
    )
    overlap: bool = _help(
        True,
        "Train on each rollout in a background thread while the envs collect the next one "
        "(the policy that acts lags one update behind, as in A3C); False: strictly synchronous.",
    )

    @classmethod
    def help(cls, name: str) -> str:
        """The help text of field ``name`` (for the command line)."""
        return next(f.metadata["help"] for f in dataclasses.fields(cls) if f.name == name)

    @property
    def run_dir(self) -> Path:
        """The run folder: ``out``, or ``runs/<model>-<scene>-s<seed>``."""
        if self.out:
            return Path(self.out)
        # A scene set's pattern makes a poor folder name: 4bed-* -> 4bed-all, a,b -> a+b.
        scene = re.sub(r"[^\w.+-]+", "_", self.scene.replace("*", "all").replace(",", "+"))
        return Path("runs") / f"{self.model}-{scene}-s{self.seed}"

    @property
    def steps_per_update(self) -> int:
        """Agent steps per update."""
        return self.num_steps * self.num_envs

    @property
    def frames_per_update(self) -> int:
        """Game frames per update."""
        return self.steps_per_update * self.frame_skip

    @property
    def num_updates(self) -> int:
        """Updates to reach ``frames`` (rounded up)."""
        return math.ceil(self.frames / self.frames_per_update)

    def check(self) -> None:
        """Raise ValueError for settings that cannot train."""
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}; choose {choices(MODELS)}")
        for name in (
            "frames",
            "num_envs",
            "num_steps",
            "frame_skip",
            "frame_size",
            "stack",
            "torch_threads",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        if self.checkpoint_every < 1 or self.log_every < 1:
            raise ValueError("checkpoint_every and log_every must be >= 1")
        if self.precision not in PRECISIONS:
            raise ValueError(f"unknown precision {self.precision!r}; choose {choices(PRECISIONS)}")
        if (self.tutor or self.freeze_tutor) and self.model == "a2c":
            raise ValueError("--tutor and --freeze-tutor need a ts or ats model (a2c has no tutor)")
        from vin_doom.envs.scene import SceneNotFoundError, is_scene_set, resolve_scenes

        if is_scene_set(self.scene):  # fail now, not in the env workers
            try:
                resolve_scenes(self.scene)
            except (SceneNotFoundError, ValueError) as error:
                raise ValueError(f"scene set {self.scene!r}: {error}") from None

    def as_dict(self) -> dict[str, Any]:
        """The fields as a dict of primitives (what a checkpoint stores)."""
        return dataclasses.asdict(self)

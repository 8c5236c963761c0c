"""The hyperparameters of one training run (`A2CConfig`) and the names they choose from.

No torch here: the command line builds ``vin train``'s options from `A2CConfig`'s fields and
their ``metadata["help"]``, and ``vin --help`` must stay fast.

Per-algorithm defaults. A setting whose good value depends on the algorithm (`ALGO_DEFAULTS`:
the learning rate, the rollout's shape, ...) defaults to None, "the algorithm's default";
`A2CConfig.resolved` fills it in. `A2CConfig.check`, the counts (`A2CConfig.num_updates`) and
`A2CConfig.as_dict` (what a checkpoint stores) see the resolved values, and so does the
training loop, which resolves its config first. An explicit value always wins.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vin_doom.doom.rewards import REWARD_PRESETS

#: The paper's three agents: A2C, tutor-student and attention-based tutor-student.
MODELS = ("a2c", "ts", "ats")
#: The models with a tutor (TS, ATS): they can start from one trained elsewhere.
TUTORED = ("ts", "ats")
#: What a model's feature extractors compute in (`vin_doom.agents.models.ActorCritic.precision`):
#: bf16 is bfloat16 autocast; the weights, the heads and Adam stay float32, so values and
#: log-probabilities keep float32 resolution.
MODEL_PRECISIONS = ("fp32", "bf16")
#: What a config may ask for; ``auto`` is bf16 where the CPU has native bfloat16.
PRECISIONS = ("auto", *MODEL_PRECISIONS)
#: Where the learner's updates run; ``auto`` is CUDA when torch sees a GPU.
DEVICES = ("auto", "cpu", "cuda")
#: Training algorithms: synchronous advantage actor-critic, proximal policy optimisation.
ALGOS = ("a2c", "ppo")
#: The one source of the settings whose default is the algorithm's (the fields are None
#: until `A2CConfig.resolved`). A2C's are this repository's; PPO's start from CleanRL's Atari PPO.
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "a2c": {
        "num_envs": 2,
        "num_steps": 20,
        "lr": 7e-4,
        "anneal_lr": False,
        "normalize_advantages": False,
        "reward_scale": 1.0,
        "aux_depth": 0.0,
        "aux_goal": 0.0,
        "aux_pointgoal": 0.0,
        "overlap": True,
    },
    "ppo": {
        "num_envs": 8,
        "num_steps": 128,
        # Twice CleanRL's 2.5e-4, at which 4 of 15 1bed runs had not learned by 500k frames.
        "lr": 5e-4,
        # Synchronous, at a constant lr and without the auxiliary losses: in 1bed each of
        # those, put back alone, cost seed 1 half its success or more (docs/results.md).
        "anneal_lr": False,
        "normalize_advantages": True,
        "reward_scale": 1.0,
        "aux_depth": 0.0,
        "aux_goal": 0.0,
        "aux_pointgoal": 0.0,
        "overlap": False,
    },
}
#: The defaults of the paper's sparse reward (``shaping`` 0), per model, over the
#: algorithm's: every run without the start-distance curriculum rose to 0.2-0.5 training
#: success in 4bed and fell back, and the A2C model, which has no tutor, learned with it only
#: beside the auxiliary losses (docs/results.md). Measured with PPO.
SPARSE_DEFAULTS: dict[str, dict[str, Any]] = {
    "a2c": {"curriculum": True, "aux_depth": 1.0, "aux_goal": 1.0},
    "ts": {"curriculum": True},
    "ats": {"curriculum": True},
}
#: Auxiliary target (`vin_doom.envs.wrappers.AUX_TARGETS`) -> the field holding its weight.
AUX_WEIGHTS = {"depth": "aux_depth", "goal": "aux_goal", "pointgoal": "aux_pointgoal"}
#: The settings only PPO reads.
PPO_FIELDS = (
    "gae_lambda",
    "clip_coef",
    "update_epochs",
    "num_minibatches",
    "clip_vloss",
    "target_kl",
    "decoupled",
)


def observation_channels(stack: int, colour: bool) -> int:
    """Channels of one observation: ``stack`` frames of one (grey) or three (RGB) each."""
    return stack * (3 if colour else 1)


def env_settings(config: Mapping[str, Any]) -> dict[str, Any]:
    """What a run's envs are made with (`make_training_env`'s preprocessing and task), from
    its config as a checkpoint stores it: training and `vin eval` both read them here. A
    config from before a field existed reads that field's value of the time."""
    size = int(config["frame_size"])
    return {
        "size": (size, size),
        "stack": int(config["stack"]),
        "colour": bool(config.get("colour", False)),
        "frame_skip": int(config["frame_skip"]),
        "obstacles": int(config.get("obstacles", 0)),
        "rewards": config.get("rewards", "paper"),
    }


def choices(names: tuple[str, ...]) -> str:
    """``("a", "b", "c")`` -> ``"a, b or c"`` (for error messages)."""
    return f"{', '.join(names[:-1])} or {names[-1]}" if len(names) > 1 else "".join(names)


def _help(default: Any, text: str) -> Any:
    return field(default=default, metadata={"help": text})


def _shown(value: Any) -> str:
    """A default as help text writes it: 7e-4, 2.5e-4, 128, on/off."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, float) and 0 < abs(value) < 1e-2:
        mantissa, exponent = f"{value:.3e}".split("e")
        return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"
    return str(value)


def _sparse_shown(name: str) -> str:
    """Where `SPARSE_DEFAULTS` sets field ``name``, as help text writes it."""
    shown = [
        f"{_shown(values[name])} for the {model} model"
        for model, values in SPARSE_DEFAULTS.items()
        if name in values
    ]
    return f"; with --shaping 0 (the sparse reward), {', '.join(shown)}" if shown else ""


def _per_algo(name: str, text: str) -> Any:
    """A field defaulting to None, "its algorithm's default" (`ALGO_DEFAULTS`, and
    `SPARSE_DEFAULTS` under the sparse reward), which the help text lists."""
    shown = ", ".join(f"{algo} {_shown(values[name])}" for algo, values in ALGO_DEFAULTS.items())
    return field(default=None, metadata={"help": f"{text} Default: {shown}{_sparse_shown(name)}."})


@dataclass
class A2CConfig:
    """Hyperparameters of one training run, A2C or PPO (the name is older than PPO); each
    field's ``metadata["help"]`` says what it is."""

    model: str = _help("ats", "Agent: a2c, ts (tutor-student) or ats (attention tutor-student).")
    algo: str = _help(
        "ppo", "Training algorithm: a2c (n-step returns) or ppo (GAE, clipped surrogate)."
    )
    scene: str = _help("1bed", "Scene to train in: a canonical scene (1bed) or a plan (4bed-07).")
    frames: int = _help(
        1_000_000, "Budget in game frames (= agent steps x frame skip, summed over envs)."
    )
    stop_success: float | None = _help(
        None,
        "Stop before the budget once the training success rate of the last 100 finished "
        "episodes reaches this (e.g. 0.95); the checkpoint is then the run's last.",
    )
    num_envs: int | None = _per_algo(
        "num_envs", "Parallel envs (spread over one worker process per core)."
    )
    num_steps: int | None = _per_algo(
        "num_steps",
        "Steps per env and rollout, one rollout per update (A2C: the n of its n-step returns; "
        "the A2C paper uses 5, and longer rollouts mean fewer updates per frame, which a CPU "
        "learner needs to keep up with the envs).",
    )
    gamma: float = _help(0.99, "Discount factor.")
    reward_scale: float | None = _per_algo(
        "reward_scale",
        "Factor on the rewards the learner sees (not on the logged returns): PPO's value clip "
        "and the gradient clip assume returns of order 1, and the env's are of order 10.",
    )
    reward_norm: bool = _help(
        False,
        "Divide the learner's rewards by a running std of the discounted return (after "
        "--reward-scale; Gymnasium's NormalizeReward, once per rollout): a scale per scene.",
    )
    curriculum: bool | None = _help(
        None,
        "Start-distance curriculum: episodes start among the --curriculum-start share of "
        "start cells nearest the goal, doubled whenever training success there reaches "
        "--curriculum-target, up to all of them. Default: on with --shaping 0 (the sparse "
        "reward), where runs without it rise and fall back (docs/results.md); off with the "
        "shaping, which needs none.",
    )
    curriculum_start: float = _help(0.1, "Curriculum: the first share of the start cells.")
    curriculum_target: float = _help(
        0.8, "Curriculum: the training success at a share that widens it."
    )
    normalize_advantages: bool | None = _per_algo(
        "normalize_advantages",
        "Standardise the advantages (mean 0, std 1 over the valid steps): of each update "
        "(a2c), of each minibatch (ppo).",
    )
    advantage_ema: float | None = _help(
        None,
        "Standardise the advantages with a moving average of every rollout's mean and "
        "variance, this weight on the newest, instead of each batch's own: a rollout without "
        "a rare reward (the sparse reward's arrival) then keeps its small scale rather than "
        "its noise being blown up to std 1 (vin_doom.agents.advantage_norm). Default off.",
    )
    lr: float | None = _per_algo("lr", "Adam learning rate.")
    anneal_lr: bool | None = _per_algo(
        "anneal_lr", "Decay the learning rate linearly to 0 over the run's updates."
    )
    adam_eps: float = _help(1e-5, "Adam epsilon.")
    ent_coef: float = _help(0.01, "Entropy bonus weight.")
    vf_coef: float = _help(0.5, "Value loss weight.")
    value_huber: float | None = _help(
        None,
        "Value loss: squared error up to this error, linear past it (twice the Huber loss, so "
        "the two agree below it), which bounds the gradient of a return the critic cannot "
        "yet predict. Default off: squared error throughout.",
    )
    max_grad_norm: float = _help(0.5, "Gradient norm clip.")
    gae_lambda: float = _help(0.95, "PPO: lambda of the generalised advantage estimate (GAE).")
    clip_coef: float = _help(
        0.1, "PPO: clip range of the probability ratio (and of the value change)."
    )
    update_epochs: int = _help(4, "PPO: passes over each rollout per update.")
    num_minibatches: int = _help(4, "PPO: minibatches each pass splits the rollout into.")
    clip_vloss: bool = _help(True, "PPO: clip the value loss around the rollout's values.")
    target_kl: float | None = _help(
        None, "PPO: end an update's passes once the approximate KL exceeds this (default off)."
    )
    decoupled: bool = _help(
        False,
        "PPO with overlap: clip the ratio against the policy the update starts from, each "
        "sample weighted by that policy's probability of its action over the acting policy's "
        "(decoupled PPO, Hilton et al. 2021); off: clip against the acting policy, a whole "
        "update behind.",
    )
    aux_depth: float | None = _per_algo(
        "aux_depth",
        "Weight of the auxiliary depth loss: a head predicts a coarse depth map of the frame "
        "(Mirowski et al. 2017). 0: no head. A loss only; the policy still sees pixels alone.",
    )
    aux_goal: float | None = _per_algo(
        "aux_goal",
        "Weight of the auxiliary goal loss: a head predicts where the goal's pixels are (the "
        "red pillar's, by colour). 0: no head.",
    )
    aux_pointgoal: float | None = _per_algo(
        "aux_pointgoal",
        "Weight of the auxiliary pointgoal loss: a head predicts where the goal is from the "
        "player (distance and bearing, which the frames show only through where they are "
        "taken). 0: no head.",
    )
    frame_skip: int = _help(4, "Game frames (tics) per agent step.")
    shaping: float = _help(
        1.0,
        "Weight of the env's potential-based geodesic shaping (0: the paper's sparse reward).",
    )
    obstacles: int = _help(
        0, "Green towers placed at random in each episode (0: the empty apartments)."
    )
    rewards: str = _help(
        "paper",
        "Reward preset: paper (+10 on arrival) or vizdoomaze (+1, the release with obstacles); "
        "both -0.0001 per tic and -0.01 per obstacle hit.",
    )
    frame_size: int = _help(84, "Height and width of the frames the policy sees.")
    stack: int = _help(4, "Frames stacked into one observation.")
    colour: bool = _help(
        False,
        "See RGB frames (3 channels each) instead of the paper's grey ones: the red goal "
        "pillar stands out by its colour.",
    )
    seed: int = _help(0, "Seed of the model init, the env resets and the action sampling.")
    torch_threads: int = _help(
        1,
        "torch's intra-op threads. 1: the env workers own the other cores, and torch's "
        "spinning threads slow down badly on a core they share with a worker.",
    )
    update_threads: int | None = _help(
        None,
        "torch's threads during a synchronous update (--no-overlap), while the env workers "
        "wait for it idle; default: --torch-threads.",
    )
    tutor: str | None = _help(None, "TS/ATS checkpoint whose tutor to load (ts/ats only).")
    freeze_tutor: bool = _help(False, "Keep the tutor's weights fixed (ts/ats only).")
    out: str | None = _help(
        None, "Run folder; default runs/<model>-<scene>-s<seed> (ppo: runs/<model>-ppo-...)."
    )
    checkpoint_every: int = _help(
        100, "Updates per segment: a checkpoint and an env reset at each segment boundary."
    )
    log_every: int = _help(10, "Updates between rows of progress.csv.")
    precision: str = _help(
        "auto",
        "Arithmetic of the convolutions: bf16 (bfloat16 autocast; the heads, weights and Adam "
        "stay float32), fp32, or auto: bf16 where the CPU has native bfloat16 (AMX/AVX512-BF16).",
    )
    device: str = _help(
        "auto",
        "Where the updates run: cuda, cpu, or auto (cuda when torch sees a GPU). The envs and "
        "the acting policy stay on the CPU; each update's rollout moves to the device.",
    )
    overlap: bool | None = _per_algo(
        "overlap",
        "Train on each rollout in a background thread while the envs collect the next one "
        "(the policy that acts lags one update behind, as in A3C); off: strictly synchronous.",
    )

    @classmethod
    def help(cls, name: str) -> str:
        """The help text of field ``name`` (for the command line)."""
        return next(f.metadata["help"] for f in dataclasses.fields(cls) if f.name == name)

    @classmethod
    def default(cls, name: str) -> Any:
        """The default of field ``name`` (None for a per-algorithm one)."""
        return next(f.default for f in dataclasses.fields(cls) if f.name == name)

    def resolved(self) -> A2CConfig:
        """This config with each setting left None set to its default: ``model``'s
        `SPARSE_DEFAULTS` under the sparse reward, else ``algo``'s (`ALGO_DEFAULTS`), else
        no curriculum; itself if there is none (an unknown algo is `check`'s to refuse)."""
        sparse = SPARSE_DEFAULTS.get(self.model, {}) if self.shaping == 0 else {}
        defaults = {"curriculum": False, **ALGO_DEFAULTS.get(self.algo, {}), **sparse}
        missing = {name: value for name, value in defaults.items() if getattr(self, name) is None}
        return dataclasses.replace(self, **missing) if missing else self

    @property
    def run_dir(self) -> Path:
        """The run folder: ``out``, or ``runs/<model>[-<algo>]-<scene>-s<seed>``."""
        if self.out:
            return Path(self.out)
        # A scene set's pattern makes a poor folder name: 4bed-* -> 4bed-all, a,b -> a+b.
        scene = re.sub(r"[^\w.+-]+", "_", self.scene.replace("*", "all").replace(",", "+"))
        # a2c runs keep the folder names they had before there was another algorithm.
        algo = "" if self.algo == "a2c" else f"-{self.algo}"
        return Path("runs") / f"{self.model}{algo}-{scene}-s{self.seed}"

    @property
    def aux_weights(self) -> dict[str, float]:
        """Auxiliary target -> its loss weight, for the targets trained (weight > 0)."""
        resolved = self.resolved()
        weights = {target: getattr(resolved, name) for target, name in AUX_WEIGHTS.items()}
        return {target: weight for target, weight in weights.items() if weight > 0}

    @property
    def batch_normalized_advantages(self) -> bool:
        """Whether the update standardises the advantages with its own batch's statistics:
        ``normalize_advantages``, unless ``advantage_ema`` has the loop do it (running)."""
        return bool(self.resolved().normalize_advantages) and self.advantage_ema is None

    @property
    def steps_per_update(self) -> int:
        """Agent steps per update."""
        resolved = self.resolved()
        return resolved.num_steps * resolved.num_envs

    @property
    def frames_per_update(self) -> int:
        """Game frames per update."""
        return self.steps_per_update * self.frame_skip

    @property
    def num_updates(self) -> int:
        """Updates to reach ``frames`` (rounded up)."""
        return math.ceil(self.frames / self.frames_per_update)

    def learning_rate(self, update: int) -> float:
        """The learning rate of update ``update`` (from 0): ``lr``, or with ``anneal_lr``
        CleanRL's ``lr * (1 - update / num_updates)``; a function of the index alone, so a
        resumed run sets the rates the uninterrupted one did."""
        resolved = self.resolved()
        lr = float(resolved.lr)
        return lr * (1.0 - update / resolved.num_updates) if resolved.anneal_lr else lr

    def check(self) -> None:
        """Raise ValueError for settings that cannot train."""
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}; choose {choices(MODELS)}")
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose {choices(ALGOS)}")
        resolved = self.resolved()
        for name in (
            "frames",
            "num_envs",
            "num_steps",
            "frame_skip",
            "frame_size",
            "stack",
            "torch_threads",
            "update_epochs",
            "num_minibatches",
        ):
            if getattr(resolved, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        if self.update_threads is not None and self.update_threads < 1:
            raise ValueError("update_threads must be >= 1")
        if self.stop_success is not None and not 0 < self.stop_success <= 1:
            raise ValueError("stop_success must be in (0, 1]")
        if not 0 <= self.gae_lambda <= 1:
            raise ValueError("gae_lambda must be in [0, 1]")
        if any(getattr(resolved, name) < 0 for name in AUX_WEIGHTS.values()):
            raise ValueError("auxiliary loss weights must be >= 0")
        if self.advantage_ema is not None and not 0 < self.advantage_ema <= 1:
            raise ValueError("advantage_ema must be in (0, 1]")
        if self.advantage_ema is not None and self.normalize_advantages is False:
            raise ValueError(
                "--advantage-ema standardises the advantages: drop --no-normalize-advantages"
            )
        if not resolved.reward_scale > 0:
            raise ValueError("reward_scale must be > 0")
        if self.value_huber is not None and not self.value_huber > 0:
            raise ValueError("value_huber must be > 0")
        if not 0 < resolved.curriculum_start <= 1:
            raise ValueError("curriculum_start must be in (0, 1]")
        if not 0 < resolved.curriculum_target <= 1:
            raise ValueError("curriculum_target must be in (0, 1]")
        if self.obstacles < 0:
            raise ValueError("obstacles must be >= 0")
        if self.rewards not in REWARD_PRESETS:
            raise ValueError(f"unknown rewards {self.rewards!r}; choose {choices(REWARD_PRESETS)}")
        if self.checkpoint_every < 1 or self.log_every < 1:
            raise ValueError("checkpoint_every and log_every must be >= 1")
        if self.device not in DEVICES:
            raise ValueError(f"unknown device {self.device!r}; choose {choices(DEVICES)}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"unknown precision {self.precision!r}; choose {choices(PRECISIONS)}")
        if (self.tutor or self.freeze_tutor) and self.model not in TUTORED:
            raise ValueError("--tutor and --freeze-tutor need a ts or ats model (a2c has no tutor)")
        from vin_doom.envs.scene import SceneNotFoundError, is_scene_set, resolve_scenes

        if is_scene_set(self.scene):  # fail now, not in the env workers
            try:
                resolve_scenes(self.scene)
            except (SceneNotFoundError, ValueError) as error:
                raise ValueError(f"scene set {self.scene!r}: {error}") from None

    def as_dict(self) -> dict[str, Any]:
        """The fields, per-algorithm defaults resolved, as a dict of primitives (what a
        checkpoint stores)."""
        return dataclasses.asdict(self.resolved())

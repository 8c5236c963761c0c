"""Synchronous advantage actor-critic (A2C) for the paper's three agents, CleanRL style.

"Fast Transfer Navigation for Autonomous Robots", Section 3.1 (A2C, Eq. 1-2) and 5.1 (Adam).
`train` is one loop, readable top to bottom: preallocated ``(num_steps, num_envs)`` rollout
tensors, the rollout, n-step returns in a reversed loop (`n_step_returns`), the loss, the Adam
step, logging and checkpoints. The model is a parameter: A2C, TS and ATS share the loop.

Counting. An *agent step* is one action of one env; a *game frame* is one engine tic, and an
action lasts ``frame_skip`` tics, so ``game_frames = agent_steps * frame_skip`` and one update
is ``num_steps * num_envs`` agent steps. ``frames`` (the budget) counts game frames, like the
Atari literature. Autoreset steps (below) are counted too: the env was stepped.

Autoreset. Gymnasium 1.x vector envs autoreset in ``NEXT_STEP`` mode: the step after an
episode's last step ignores the action and returns the new episode's first observation with
reward 0 and no done. That step is no transition of either episode: it is masked out of the
loss (``valid`` is False) and no return crosses it. The observation the agent saw at it is
the *final* observation of the finished episode, so its value estimate is what a truncated
episode (the env's timeout) bootstraps from; a terminated episode (the goal) bootstraps zero.

Exact resume by design. Training runs in segments of ``checkpoint_every`` updates. At each
segment start every env is reset with seeds derived from ``(seed, update)``, in uninterrupted
and resumed runs alike, and a checkpoint (model, Adam, RNG states) is written at each segment
end, so resuming from it replays exactly what the uninterrupted run does (deterministic CPU
torch). A checkpoint written at another point (Ctrl-C, or the last one when more frames are
asked for later) resumes with a fresh segment at its update: correct training, not bit-exact.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import logging
import math
import re
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv
from torch import nn

from vin_doom.agents.checkpoint import (
    CHECKPOINT_NAME,
    CheckpointError,
    build_model,
    load_checkpoint,
    load_model_state,
    save_checkpoint,
    set_rng_state,
    tutor_state,
)
from vin_doom.agents.models import (
    ActorCritic,
    TutorStudentNet,
    resolve_precision,
    sample_action,
    traced,
)

log = logging.getLogger(__name__)

PROGRESS_NAME = "progress.csv"
#: Episodes in the window behind the logged return, success rate and SPL.
RECENT_EPISODES = 100
CSV_FIELDS = (
    "update",
    "agent_steps",
    "game_frames",
    "wall_time",
    "sps",
    "fps",
    "episodes",
    "episodic_return",
    "episodic_length",
    "success_rate",
    "spl",
    "loss",
    "policy_loss",
    "value_loss",
    "entropy",
    "grad_norm",
)
#: Config fields that may differ between a checkpoint and the run that resumes it.
RESUMABLE_CHANGES = ("frames", "out", "log_every", "torch_threads")
#: What a checkpoint written before a field existed was trained with.
VALUES_BEFORE_THE_FIELD = {"overlap": False, "precision": "fp32", "normalize_advantages": False}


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
        "n of the n-step rollout per env and update (the A2C paper's 5 updates 4x as often, "
        "which costs frames/s on a CPU; 20 is what reached 80% in 1bed here).",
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
        "torch's intra-op threads. 1: the env workers own the other cores, and torch's spinning "
        "threads on a busy core made one forward pass 50x slower here.",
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
        return self.steps_per_update * self.frame_skip

    @property
    def num_updates(self) -> int:
        """Updates to reach ``frames`` (rounded up)."""
        return math.ceil(self.frames / self.frames_per_update)

    def check(self) -> None:
        """Raise ValueError for settings that cannot train."""
        if self.model not in ("a2c", "ts", "ats"):
            raise ValueError(f"unknown model {self.model!r}; choose a2c, ts or ats")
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
        resolve_precision(self.precision)  # ValueError when unknown
        if (self.tutor or self.freeze_tutor) and self.model == "a2c":
            raise ValueError("--tutor and --freeze-tutor need a ts or ats model (a2c has no tutor)")
        from vin_doom.envs.scene import SceneNotFoundError, is_scene_set, resolve_scenes

        if is_scene_set(self.scene):  # fail now, not in the env workers
            try:
                resolve_scenes(self.scene)
            except (SceneNotFoundError, ValueError) as error:
                raise ValueError(f"scene set {self.scene!r}: {error}") from None

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class TrainResult:
    """What `train` did."""

    model: ActorCritic
    update: int
    agent_steps: int
    game_frames: int
    wall_time: float
    episodes: int
    checkpoint: Path
    progress: Path
    last_row: dict[str, float] = field(default_factory=dict)


def make_training_envs(config: A2CConfig) -> VectorEnv:
    """The default envs: `vin_doom.envs.vector.make_vector_env` of training envs on the scene."""
    from vin_doom.envs.vector import make_vector_env

    return make_vector_env(
        config.scene,
        config.num_envs,
        seed=config.seed,
        size=(config.frame_size, config.frame_size),
        stack=config.stack,
        frame_skip=config.frame_skip,
        shaping=config.shaping,
    )


def n_step_returns(
    rewards: torch.Tensor,
    values: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    valid: torch.Tensor,
    next_value: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """n-step returns of a ``(num_steps, num_envs)`` rollout, bootstrapped from ``next_value``
    (the value of the observation after the last step).

    Step ``t``'s return is ``r_t + gamma * R_{t+1}``, where ``R_{t+1}`` is 0 if step ``t``
    terminated, the value of the observation after it (``values[t + 1]``, or ``next_value``
    at the rollout's end) if it was truncated, and the next step's return otherwise. An
    invalid (autoreset) step gets its own value as return: zero advantage (it is also masked
    out of the loss) and nothing flows across it, as the step before it always ended.
    """
    returns = torch.zeros_like(rewards)
    future = next_value
    for t in reversed(range(rewards.shape[0])):
        value_after = next_value if t == rewards.shape[0] - 1 else values[t + 1]
        future = torch.where(truncated[t], value_after, future)
        future = torch.where(terminated[t], torch.zeros_like(future), future)
        future = rewards[t] + gamma * future
        future = torch.where(valid[t], future, values[t])
        returns[t] = future
    return returns


def segment_seeds(seed: int, update: int, num_envs: int) -> list[int]:
    """Reset seeds of the envs at a segment starting at ``update``."""
    state = np.random.SeedSequence([seed, update]).generate_state(num_envs)
    return [int(s) for s in state]


def train(
    config: A2CConfig,
    *,
    resume: bool = False,
    make_envs: Callable[[A2CConfig], VectorEnv] | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train ``config.model`` with A2C; checkpoints and ``progress.csv`` go to the run folder.

    ``resume`` continues the run folder's checkpoint (its config must match ``config`` except
    for `RESUMABLE_CHANGES`). ``make_envs(config)`` builds the vector env (default
    `make_training_envs`). Ctrl-C saves a checkpoint, closes the envs and re-raises.
    """
    config.check()
    torch.set_num_threads(config.torch_threads)
    run_dir = config.run_dir
    checkpoint_path = run_dir / CHECKPOINT_NAME
    progress_path = run_dir / PROGRESS_NAME
    say = _Sayer(progress)

    # -- model, optimizer, or the checkpoint's ---------------------------------------------
    torch.manual_seed(config.seed)
    model = build_model(config.as_dict())
    start_update, wall_before, episodes = 0, 0.0, 0
    recent: deque[list[float]] = deque(maxlen=RECENT_EPISODES)  # return, length, success, spl
    if resume:
        data = load_checkpoint(checkpoint_path)
        check_resumable(data["config"], config, checkpoint_path)
        load_model_state(model, data["model_state"], str(checkpoint_path))
    else:
        if checkpoint_path.exists():
            raise ValueError(
                f"{checkpoint_path} exists; pass --resume to continue it or choose another --out"
            )
        if config.tutor:
            tutor = load_checkpoint(Path(config.tutor))
            try:
                model.load_tutor(tutor_state(tutor))  # type: ignore[operator]
            except ValueError as error:
                raise CheckpointError(f"{config.tutor}: {error}") from error
    if config.freeze_tutor:
        assert isinstance(model, TutorStudentNet)
        model.freeze_tutor()
    params = [p for p in model.parameters() if p.requires_grad]  # a frozen tutor's are not
    # fused: one kernel per step instead of a loop of elementwise ops per tensor; the
    # unfused CPU Adam was 40% of an A2C update here (sqrt and div over 1.6M weights).
    optimizer = torch.optim.Adam(
        params,
        lr=config.lr,
        eps=config.adam_eps,
        fused=True,
    )
    if resume:
        optimizer.load_state_dict(data["optimizer_state"])
        set_rng_state(data["rng"])
        start_update, wall_before = int(data["update"]), float(data.get("wall_time", 0.0))
        recent.extend(data.get("recent_episodes", []))
        episodes = int(data.get("episodes", 0))
        if start_update % config.checkpoint_every:
            say(f"resuming mid-segment at update {start_update}: correct, not bit-exact")
    if start_update >= config.num_updates:
        say(f"{checkpoint_path} already has {start_update} of {config.num_updates} updates")

    envs = (make_envs or make_training_envs)(config)  # first: a bad scene leaves no run folder
    writer = None
    obs_shape = (config.stack, config.frame_size, config.frame_size)
    n = config.num_envs
    # The rollout's policy: the learner itself, or (overlap) a copy that lags one update
    # behind while the learner trains on the previous rollout in a background thread.
    actor = _behaviour_copy(model) if config.overlap else model
    policy = traced(actor, torch.zeros((n, *obs_shape), dtype=torch.uint8))
    learner = ThreadPoolExecutor(1, thread_name_prefix="vin-learner") if config.overlap else None
    pending: Future[dict[str, float]] | None = None
    update = submitted = start_update
    started = time.perf_counter()

    def elapsed() -> float:
        return wall_before + time.perf_counter() - started

    def checkpoint() -> Path:
        return save_checkpoint(
            checkpoint_path,
            model=model,
            optimizer=optimizer,
            config=config.as_dict(),
            update=update,
            agent_steps=update * config.steps_per_update,
            game_frames=update * config.frames_per_update,
            wall_time=elapsed(),
            episodes=episodes,
            recent_episodes=list(recent),
        )

    row: dict[str, float] = {}

    def finished_update(losses: dict[str, float]) -> None:
        """Count, log and (at a segment end) checkpoint an update whose Adam step is done."""
        nonlocal update, row
        update += 1
        seconds = max(time.perf_counter() - started, 1e-9)
        done_steps = (update - start_update) * config.steps_per_update
        row = {
            "update": update,
            "agent_steps": update * config.steps_per_update,
            "game_frames": update * config.frames_per_update,
            "wall_time": round(elapsed(), 3),
            "sps": round(done_steps / seconds, 2),
            "fps": round(done_steps * config.frame_skip / seconds, 2),
            "episodes": episodes,
            **_episode_stats(recent),
            **losses,
        }
        if update % config.log_every == 0 or update == config.num_updates:
            _append_row(progress_path, row)
            _log_tensorboard(writer, row)
        bar(row)
        if update % config.checkpoint_every == 0:
            checkpoint()

    def wait_for_learner() -> None:
        nonlocal pending
        if pending is not None:
            losses, pending = pending.result(), None
            finished_update(losses)
        if actor is not model:
            _copy_weights(model, actor)

    try:
        _check_envs(envs, n, obs_shape)
        run_dir.mkdir(parents=True, exist_ok=True)
        _prepare_progress_csv(progress_path, keep_until=start_update if resume else None)
        writer = _tensorboard(run_dir, config)
        # Two rollout buffers: with overlap the learner reads one while the envs fill the other.
        rollouts = [Rollout.empty(config.num_steps, n, obs_shape) for _ in range(2)]
        next_obs = torch.zeros((n, *obs_shape), dtype=torch.uint8)
        next_autoreset = torch.zeros(n, dtype=torch.bool)

        with _progress_bar(progress, config, start_update) as bar:
            while submitted < config.num_updates:
                if submitted == start_update or submitted % config.checkpoint_every == 0:
                    # Segment start: the learner catches up (and checkpoints), then every
                    # env starts a new episode from derived seeds.
                    wait_for_learner()
                    reset_obs, _ = envs.reset(seed=segment_seeds(config.seed, submitted, n))
                    next_obs = torch.as_tensor(reset_obs)
                    next_autoreset = torch.zeros(n, dtype=torch.bool)

                rollout = rollouts[submitted % 2]
                for step in range(config.num_steps):  # -- rollout, no gradients ---------
                    rollout.obs[step] = next_obs
                    valid = ~next_autoreset  # False: the env autoresets, action ignored
                    rollout.valid[step] = valid
                    with torch.no_grad():
                        action, log_prob, value = sample_action(*policy(next_obs))
                    rollout.actions[step] = action
                    rollout.log_probs[step] = log_prob
                    rollout.values[step] = value
                    raw_obs, reward, term, trunc, infos = envs.step(action.numpy())
                    next_obs = torch.as_tensor(raw_obs)
                    rollout.rewards[step] = torch.as_tensor(reward, dtype=torch.float32) * valid
                    rollout.terminated[step] = torch.as_tensor(term) & valid
                    rollout.truncated[step] = torch.as_tensor(trunc) & valid
                    next_autoreset = rollout.terminated[step] | rollout.truncated[step]
                    finished = list(_finished_episodes(infos, next_autoreset.numpy()))
                    recent.extend(finished)
                    episodes += len(finished)
                with torch.no_grad():  # -- n-step returns (A2C: no GAE) ----------------
                    next_value = policy(next_obs)[1].flatten()
                rollout.returns = n_step_returns(
                    rollout.rewards,
                    rollout.values,
                    rollout.terminated,
                    rollout.truncated,
                    rollout.valid,
                    next_value,
                    config.gamma,
                )
                submitted += 1
                if learner is None:
                    with _sigint_deferred():  # never checkpoint half an optimizer step
                        losses = learn(model, optimizer, params, rollout, config)
                    finished_update(losses)
                else:
                    wait_for_learner()  # the previous update; the actor takes its weights
                    pending = learner.submit(learn, model, optimizer, params, rollout, config)
            wait_for_learner()
        path = checkpoint()
    except KeyboardInterrupt:
        with contextlib.suppress(Exception):
            wait_for_learner()  # the Adam step in flight completes before the checkpoint
        path = checkpoint()
        say(f"interrupted at update {update}: saved {path}; continue with --resume")
        raise
    finally:
        if learner is not None:
            learner.shutdown(wait=True)
        with contextlib.suppress(Exception):  # workers may already have died of the Ctrl-C
            envs.close()
        if writer is not None:
            writer.close()
    return TrainResult(
        model=model,
        update=update,
        agent_steps=update * config.steps_per_update,
        game_frames=update * config.frames_per_update,
        wall_time=elapsed(),
        episodes=episodes,
        checkpoint=path,
        progress=progress_path,
        last_row=row,
    )


# -- helpers of the loop ------------------------------------------------------------------


@dataclass
class Rollout:
    """One rollout's storage, ``(num_steps, num_envs, ...)`` tensors, preallocated."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor  # of the actions, under the policy that acted
    rewards: torch.Tensor
    values: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    valid: torch.Tensor
    returns: torch.Tensor

    @classmethod
    def empty(cls, num_steps: int, num_envs: int, obs_shape: tuple[int, ...]) -> Rollout:
        shape = (num_steps, num_envs)
        return cls(
            obs=torch.zeros((*shape, *obs_shape), dtype=torch.uint8),
            actions=torch.zeros(shape, dtype=torch.long),
            log_probs=torch.zeros(shape),
            rewards=torch.zeros(shape),
            values=torch.zeros(shape),
            terminated=torch.zeros(shape, dtype=torch.bool),
            truncated=torch.zeros(shape, dtype=torch.bool),
            valid=torch.zeros(shape, dtype=torch.bool),
            returns=torch.zeros(shape),
        )


def learn(
    model: ActorCritic,
    optimizer: torch.optim.Optimizer,
    params: list[nn.Parameter],
    rollout: Rollout,
    config: A2CConfig,
) -> dict[str, float]:
    """One A2C update on ``rollout`` (its returns computed): loss over the valid steps,
    gradient clip, Adam step. Returns the logged losses."""
    mask = rollout.valid.flatten().float()
    count = mask.sum().clamp(min=1.0)
    _, log_prob, entropy, new_value = model.get_action_and_value(
        rollout.obs.flatten(0, 1), rollout.actions.flatten()
    )
    advantages = (rollout.returns - rollout.values).flatten()
    if config.normalize_advantages:
        advantages = _normalized(advantages, mask, count)
    if config.overlap:
        # The rollout came from the actor, one update behind: weight each step by
        # min(1, pi/mu), the truncated importance ratio of IMPALA's V-trace policy
        # gradient, so that a step the last update already made less likely is not
        # pushed again at full weight.
        ratio = (log_prob.detach() - rollout.log_probs.flatten()).exp().clamp(max=1.0)
        advantages = advantages * ratio
    policy_loss = -(advantages * log_prob * mask).sum() / count
    value_loss = ((rollout.returns.flatten() - new_value.flatten()) ** 2 * mask).sum() / count
    entropy_mean = (entropy * mask).sum() / count
    loss = policy_loss + config.vf_coef * value_loss - config.ent_coef * entropy_mean
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    grad_norm = nn.utils.clip_grad_norm_(params, config.max_grad_norm)
    optimizer.step()
    return {
        "loss": loss.item(),
        "policy_loss": policy_loss.item(),
        "value_loss": value_loss.item(),
        "entropy": entropy_mean.item(),
        "grad_norm": float(grad_norm),
    }


def _normalized(values: torch.Tensor, mask: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """``values`` standardised to mean 0 and std 1 over the entries where ``mask`` is 1."""
    mean = (values * mask).sum() / count
    std = (((values - mean) ** 2 * mask).sum() / count).sqrt()
    return (values - mean) / (std + 1e-8)


def _behaviour_copy(model: ActorCritic) -> ActorCritic:
    """A gradient-free copy of ``model`` that collects rollouts while ``model`` learns."""
    actor = copy.deepcopy(model)
    for p in actor.parameters():
        p.requires_grad_(False)
    return actor


@torch.no_grad()
def _copy_weights(source: nn.Module, target: nn.Module) -> None:
    for mine, theirs in zip(target.parameters(), source.parameters()):
        mine.copy_(theirs)
    for mine, theirs in zip(target.buffers(), source.buffers()):
        mine.copy_(theirs)


def check_resumable(saved: dict[str, Any], config: A2CConfig, path: Path) -> None:
    """Raise CheckpointError if the checkpoint at ``path`` (its ``saved`` config) was trained
    with settings other than ``config``'s, `RESUMABLE_CHANGES` apart."""
    current = config.as_dict()
    for key, value in current.items():
        before = saved.get(key, VALUES_BEFORE_THE_FIELD.get(key))
        if key in RESUMABLE_CHANGES or before == value:
            continue
        raise CheckpointError(
            f"{path}: checkpoint was trained with {key}={before!r}, not {value!r}"
        )


def _check_envs(envs: VectorEnv, num_envs: int, obs_shape: tuple[int, ...]) -> None:
    if envs.num_envs != num_envs:
        raise ValueError(f"the vector env has {envs.num_envs} envs, the config {num_envs}")
    shape = tuple(envs.single_observation_space.shape or ())
    if shape != obs_shape:
        raise ValueError(f"env observations are {shape}, the model expects {obs_shape}")
    mode = envs.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if mode != AutoresetMode.NEXT_STEP:
        raise ValueError(f"the vector env autoresets in {mode} mode; train expects NEXT_STEP")


def _finished_episodes(infos: dict[str, Any], done: np.ndarray) -> Iterator[list[float]]:
    """``[return, length, success, spl]`` of each env whose episode ended at this step."""
    episode = infos.get("episode", {})
    for i in np.flatnonzero(done):
        if not infos.get("_episode", np.zeros(len(done), bool))[i]:
            continue
        success = float(infos["success"][i]) if "success" in infos else float("nan")
        spl = float(infos["spl"][i]) if infos.get("_spl", np.zeros(len(done), bool))[i] else 0.0
        yield [float(episode["r"][i]), float(episode["l"][i]), success, spl]


def _episode_stats(recent: deque[list[float]]) -> dict[str, float]:
    if not recent:
        nan = float("nan")
        return {
            "episodic_return": nan,
            "episodic_length": nan,
            "success_rate": nan,
            "spl": nan,
        }
    r, length, success, spl = np.asarray(recent, dtype=float).mean(axis=0)
    return {
        "episodic_return": float(r),
        "episodic_length": float(length),
        "success_rate": float(success),
        "spl": float(spl),
    }


def _prepare_progress_csv(path: Path, keep_until: int | None) -> None:
    """Start the CSV with its header, or (resuming) drop rows after the checkpoint's update."""
    from vin_doom.files import write_atomic

    rows: list[dict[str, str]] = []
    if keep_until is not None and path.exists():
        with path.open(newline="") as file:
            rows = [r for r in csv.DictReader(file) if int(float(r["update"])) <= keep_until]
    lines = [",".join(CSV_FIELDS)] + [",".join(r.get(k, "") for k in CSV_FIELDS) for r in rows]
    write_atomic(path, "\n".join(lines) + "\n")


def _append_row(path: Path, row: dict[str, float]) -> None:
    with path.open("a", newline="") as file:
        csv.DictWriter(file, CSV_FIELDS).writerow(row)


#: progress.csv column -> TensorBoard tag (the same tags for every agent, CleanRL's).
TB_TAGS = {
    "episodic_return": "charts/episodic_return",
    "episodic_length": "charts/episodic_length",
    "success_rate": "charts/success_rate",
    "spl": "charts/spl",
    "sps": "charts/SPS",
    "fps": "charts/game_frames_per_second",
    "loss": "losses/loss",
    "policy_loss": "losses/policy_loss",
    "value_loss": "losses/value_loss",
    "entropy": "losses/entropy",
    "grad_norm": "losses/grad_norm",
}


def _tensorboard(run_dir: Path, config: A2CConfig) -> Any:
    from torch.utils.tensorboard import SummaryWriter  # imports tensorboard: seconds, not at import

    writer = SummaryWriter(str(run_dir))
    table = "\n".join(f"|{k}|{v}|" for k, v in config.as_dict().items())
    writer.add_text("hyperparameters", f"|param|value|\n|-|-|\n{table}")
    return writer


def _log_tensorboard(writer: Any, row: dict[str, float]) -> None:
    if writer is None:
        return
    for column, tag in TB_TAGS.items():
        if not math.isnan(row[column]):
            writer.add_scalar(tag, row[column], int(row["agent_steps"]))


class _Sayer:
    """Log lines: to the logger always, to the console when there is a progress bar."""

    def __init__(self, console: bool) -> None:
        self.console = console

    def __call__(self, message: str) -> None:
        if not message:
            return
        log.info(message)
        if self.console:
            from rich.console import Console

            Console(stderr=True).print(message, highlight=False)


@contextlib.contextmanager
def _progress_bar(enabled: bool, config: A2CConfig, start_update: int) -> Iterator[Callable]:
    """A rich bar in game frames with frames/s, episode return and success rate."""
    if not enabled:
        yield lambda row: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(f"[bold]{config.model}[/bold] {config.scene}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("frames"),
        TimeElapsedColumn(),
        TextColumn("{task.description}"),
        console=Console(stderr=True),
    ) as bar:
        task = bar.add_task(
            "",
            total=config.num_updates * config.frames_per_update,
            completed=start_update * config.frames_per_update,
        )

        def show(row: dict[str, float]) -> None:
            bar.update(
                task,
                completed=row["game_frames"],
                description=(
                    f"{row['fps']:.0f} frames/s  return {row['episodic_return']:.2f}  "
                    f"success {row['success_rate']:.2f}  episodes {row['episodes']}"
                ),
            )

        yield show


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold a Ctrl-C until the block is done (main thread only), then raise it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: received.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt

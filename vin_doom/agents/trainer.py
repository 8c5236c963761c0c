"""The training loop of the paper's three agents, CleanRL style, for A2C and PPO.

`train` is one loop, readable top to bottom: preallocated ``(num_steps, num_envs)`` rollout
tensors (`vin_doom.agents.rollout.Rollout`), the rollout, the algorithm's advantage estimate,
its update (run by a `vin_doom.agents.learner.Learner`), logging (`vin_doom.agents.progress`)
and checkpoints. The model is a parameter: A2C, TS and ATS share the loop. So is the
algorithm, ``config.algo``: two functions (`Algorithm`) of `vin_doom.agents.a2c` (n-step
returns; one gradient step) or `vin_doom.agents.ppo` (GAE; epochs of minibatch steps).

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
torch). The learning rate of an update is a function of its index (`A2CConfig.learning_rate`),
and whatever an algorithm draws at random it draws in the loop's thread, from the generators
the checkpoint saves. A checkpoint written at another point (Ctrl-C, or the last one when more
frames are asked for later) resumes with a fresh segment at its update: correct training, not
bit-exact (more frames also stretch an annealed learning rate's schedule).

Distributed (`vin_doom.agents.distributed`, DD-PPO style). Launched by torchrun, every
process (rank) runs this loop on its share of the run's envs, ``config.num_envs`` each; the
run's config, its counts, its learning rate schedule and its checkpoint are those of one
process with all the ranks' envs, and so are each rank's env seeds and actions. The
learner's gradients are averaged over the ranks, so every rank holds the same model; after
each rollout the ranks share their episodes and stop requests (`TrainingRun.share`). Rank 0
alone writes the run folder. A run on K ranks is one process with K times the envs, up to
the rounding of the gradient sums: its checkpoint resumes on any number of ranks whose envs
add up to its own.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, VectorEnv
from torch import nn

from vin_doom.agents import a2c, distributed, ppo
from vin_doom.agents.advantage_norm import AdvantageNormalizer
from vin_doom.agents.checkpoint import (
    CHECKPOINT_NAME,
    CheckpointError,
    build_model,
    check_resumable_file,
    load_checkpoint,
    load_model_state,
    save_checkpoint,
    set_rng_state,
    tutor_state,
)
from vin_doom.agents.config import PPO_FIELDS, A2CConfig, env_settings, observation_channels
from vin_doom.agents.curriculum import Curriculum
from vin_doom.agents.distributed import DistributedError, World
from vin_doom.agents.learner import Learner, Losses, make_learner
from vin_doom.agents.models import (
    ActorCritic,
    TutorStudentNet,
    resolve_device,
    resolve_precision,
    traced,
)
from vin_doom.agents.progress import (
    PACKAGE_LOGGER,
    PROGRESS_NAME,
    RECENT_EPISODES,
    ProgressLog,
    episode_stats,
    finished_episodes,
    log_to_console,
)
from vin_doom.agents.reward_norm import RewardNormalizer
from vin_doom.agents.rollout import Rollout
from vin_doom.envs.vector import WorkerError
from vin_doom.signals import stop_word

log = logging.getLogger(__name__)

#: A run gives up (checkpoint saved, `TrainingFault`) when engines or env workers had to be
#: started again more than `FAULT_LIMIT` times within `FAULT_WINDOW` seconds: a crash now
#: and then is ViZDoom's lot in long runs, a crash every few seconds is a broken setup.
FAULT_LIMIT = 10
FAULT_WINDOW = 600.0
#: Config fields that may differ between a checkpoint and the run that resumes it.
RESUMABLE_CHANGES = (
    "frames",
    "stop_success",
    "out",
    "log_every",
    "torch_threads",
    "update_threads",
    "device",
)
#: What a checkpoint written before a field existed was trained with.
VALUES_BEFORE_THE_FIELD = {
    "stop_success": None,
    "update_threads": None,
    "colour": False,
    "overlap": False,
    "precision": "fp32",
    "normalize_advantages": False,
    "algo": "a2c",
    "anneal_lr": False,
    "reward_scale": 1.0,
    "reward_norm": False,
    "advantage_ema": None,
    "curriculum": False,
    "curriculum_start": A2CConfig.default("curriculum_start"),
    "curriculum_target": A2CConfig.default("curriculum_target"),
    "aux_depth": 0.0,
    "aux_goal": 0.0,
    "aux_pointgoal": 0.0,
    "obstacles": 0,
    "rewards": "paper",
    # Every run was A2C then, which reads none of PPO's settings: as good as their defaults.
    **{name: A2CConfig.default(name) for name in PPO_FIELDS},
}


@dataclass(frozen=True)
class Algorithm:
    """What the loop asks of a training algorithm.

    ``estimate(rollout, next_value, config)``, in the loop's thread: fill the rollout's
    advantages and returns, ``next_value`` being the value of the observation after it.
    ``learn(model, optimizer, params, rollout, config)``, in the learner's: the update (its
    Adam steps at the learning rate the loop set), returning the logged losses.
    """

    estimate: Callable[[Rollout, torch.Tensor, A2CConfig], None]
    learn: Callable[
        [ActorCritic, torch.optim.Optimizer, list[nn.Parameter], Rollout, A2CConfig], Losses
    ]


#: ``config.algo`` -> its two functions.
ALGORITHMS = {
    "a2c": Algorithm(a2c.estimate, a2c.learn),
    "ppo": Algorithm(ppo.estimate, ppo.learn),
}


class TrainingFault(RuntimeError):
    """Training gave up on its envs (too many restarts, or one that failed); the run's
    checkpoint holds the updates done."""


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


def observation_shape(config: A2CConfig) -> tuple[int, int, int]:
    """``(channels, height, width)`` of the frames the envs of ``config`` return."""
    channels = observation_channels(config.stack, config.colour)
    return channels, config.frame_size, config.frame_size


def make_training_envs(config: A2CConfig) -> VectorEnv:
    """The default envs: `vin_doom.envs.vector.make_vector_env` of training envs on the scene."""
    from vin_doom.envs.vector import make_vector_env

    return make_vector_env(
        config.scene,
        config.num_envs,
        seed=config.seed,
        shaping=config.shaping,
        targets=tuple(config.aux_weights),
        restart_workers=True,
        **env_settings(config.as_dict()),
    )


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
    """Train ``config.model`` with ``config.algo``; checkpoints and ``progress.csv`` go to the
    run folder. ``resume`` continues the run folder's checkpoint (its config must match
    ``config`` except for `RESUMABLE_CHANGES`). ``make_envs(config)`` builds the vector env
    (default `make_training_envs`; it gets the config resolved). ``progress`` shows a bar and
    the log messages on stderr. Ctrl-C saves a checkpoint, closes the envs and re-raises.

    Launched by torchrun, this process is one rank of a distributed run
    (`vin_doom.agents.distributed`): ``config.num_envs`` are its envs, ``make_envs`` gets
    `World.share_of` the run's config, and rank 0 alone writes the run folder.
    """
    config.check()
    config = config.resolved()  # the defaults left to None, from here on and in the checkpoint
    torch.set_num_threads(config.torch_threads)
    with distributed.joined(config.device) as world:
        if progress:
            log_to_console()
            if not world.is_main:  # rank 0 tells what the run does
                logging.getLogger(PACKAGE_LOGGER).setLevel(logging.WARNING)
        config = world.scaled(config)  # the run's: every rank's envs, the counts of them all
        run = TrainingRun.start(config, resume, world)
        # first: a bad scene leaves no run folder
        envs = (make_envs or make_training_envs)(world.share_of(config))
        return _train(run, envs, resume=resume, bar=progress)


def _train(run: TrainingRun, envs: VectorEnv, *, resume: bool, bar: bool) -> TrainResult:
    """`train`'s run on its envs: the updates, then the last checkpoint; on Ctrl-C, SIGTERM
    or a `TrainingFault`, a checkpoint first (`TrainingRun.stop`). A distributed run notes
    those signals until it has stopped and cleaned up (`distributed.stop_requests`)."""
    config, world = run.config, run.world
    n, obs_shape = envs.num_envs, observation_shape(config)
    target_shapes = dict(run.model.aux_shapes)  # a head per weighted auxiliary target
    cpu_precision = resolve_precision(config.precision)  # of an actor copied off a GPU
    learner = make_learner(
        run.model, run.learn, config.overlap, cpu_precision, config.update_threads
    )
    policy = traced(learner.actor, torch.zeros((n, *obs_shape), dtype=torch.uint8))
    run.started = time.perf_counter()
    with distributed.stop_requests(world) as stop_requests:
        try:
            _check_envs(envs, config.num_envs // world.size, obs_shape, target_shapes)
            if world.is_main:
                run.open_log(resume=resume, bar=bar)
            _updates(run, envs, learner, policy, stop_requests)
            run.record(learner.wait())
            path = run.save()
        except (KeyboardInterrupt, TrainingFault, WorkerError) as stop:
            run.stop(learner, stop)
            if isinstance(stop, WorkerError):  # a worker that could not be started again
                raise TrainingFault(f"{stop}; giving up") from stop
            raise
        finally:
            learner.close()
            with contextlib.suppress(Exception):  # workers may already have died of the Ctrl-C
                envs.close()
            run.close_log()
    return run.result(path)


def _updates(
    run: TrainingRun, envs: VectorEnv, learner: Learner, policy: Any, stop_requests: list[int]
) -> None:
    """The loop: the updates from ``run.start_update`` on, each a rollout, its advantages
    and the learner's update. In a distributed run the ranks share their statistics and
    stop requests after each rollout (`TrainingRun.share`)."""
    config, world = run.config, run.world
    n, obs_shape = envs.num_envs, observation_shape(config)
    # Two rollout buffers: with overlap the learner reads one while the envs fill the other.
    target_shapes = dict(run.model.aux_shapes)
    rollouts = [Rollout.empty(config.num_steps, n, obs_shape, target_shapes) for _ in range(2)]
    next_obs, next_targets = torch.zeros((n, *obs_shape), dtype=torch.uint8), {}
    next_autoreset = torch.zeros(n, dtype=torch.bool)
    for iteration in range(run.start_update, config.num_updates):
        if run.solved():
            break
        run.steer(envs)
        if iteration == run.start_update or iteration % config.checkpoint_every == 0:
            # Segment start: the learner catches up (and checkpoints), then every env
            # starts a new episode from derived seeds (this rank's share of them).
            run.record(learner.wait())
            seeds = segment_seeds(config.seed, iteration, config.num_envs)[world.mine(n)]
            next_obs, next_targets = split_observation(envs.reset(seed=seeds)[0])
            next_autoreset = torch.zeros(n, dtype=torch.bool)
            if run.reward_norm is not None:
                run.reward_norm.restart(n)

        rollout = rollouts[iteration % 2]
        rollout.update = iteration
        for step in range(config.num_steps):  # -- rollout, no gradients -------------------
            rollout.observe(step, next_obs, next_targets)
            valid = ~next_autoreset  # False: the env autoresets, action ignored
            rollout.valid[step] = valid
            with torch.no_grad():
                action, log_prob, value = world.sample_action(*policy(next_obs))
            rollout.actions[step] = action
            rollout.log_probs[step] = log_prob
            rollout.values[step] = value
            raw_obs, reward, term, trunc, infos = envs.step(action.numpy())
            next_obs, next_targets = split_observation(raw_obs)
            reward = torch.as_tensor(reward, dtype=torch.float32) * config.reward_scale
            rollout.rewards[step] = reward * valid
            rollout.terminated[step] = torch.as_tensor(term) & valid
            rollout.truncated[step] = torch.as_tensor(trunc) & valid
            next_autoreset = rollout.terminated[step] | rollout.truncated[step]
            run.add_step_infos(infos, next_autoreset.numpy())
        if run.reward_norm is not None:
            run.reward_norm.normalize(rollout, world.total)
        with torch.no_grad():  # -- advantages: n-step returns (a2c) or GAE (ppo) ---------
            next_value = policy(next_obs)[1].flatten()
        run.algorithm.estimate(rollout, next_value, config)
        if run.advantage_norm is not None:
            run.advantage_norm.normalize(rollout, world.total)
        run.share(stop=bool(stop_requests))  # distributed: statistics, and a stop any asked
        # -- the update: its losses come back now, or (overlap) with the next submit -------
        run.record(learner.submit(rollout))


class TrainingRun:
    """The model, the optimizer and the counts of one run: what a checkpoint holds.

    `record` counts a finished update, logs its row and checkpoints at a segment end. In a
    distributed run each rank holds one, alike (``world``: this rank's place); rank 0's
    writes.
    """

    def __init__(
        self,
        config: A2CConfig,
        model: ActorCritic,
        optimizer: torch.optim.Optimizer,
        params: list[nn.Parameter],
        world: World | None = None,
    ) -> None:
        self.config = config
        self.world = world or World()
        self.model = model
        self.optimizer = optimizer
        self.params = params  # the trained ones: a frozen tutor's are not
        self.algorithm = ALGORITHMS[config.algo]
        self.checkpoint_path = config.run_dir / CHECKPOINT_NAME
        self.start_update = self.update = self.episodes = 0
        self.wall_before = 0.0
        self.recent: deque[list[float]] = deque(maxlen=RECENT_EPISODES)  # `finished_episodes`
        self.started = time.perf_counter()
        self.row: dict[str, float] = {}
        self.log: ProgressLog | None = None
        self.restarts = 0  # engines and env workers started again, this process
        self.fault_times: deque[float] = deque()
        #: Distributed: this rank's episodes not yet shared (`share`), and the restarts of
        #: all ranks at the last share.
        self.unshared: list[list[float]] = []
        self.all_restarts = 0
        self.allreduce_before = distributed.allreduce_seconds()
        self.reward_norm = RewardNormalizer(config.gamma) if config.reward_norm else None
        self.advantage_norm = (
            None if config.advantage_ema is None else AdvantageNormalizer(config.advantage_ema)
        )
        self.curriculum = (
            Curriculum(config.curriculum_start, config.curriculum_target)
            if config.curriculum
            else None
        )

    @classmethod
    def start(cls, config: A2CConfig, resume: bool, world: World | None = None) -> TrainingRun:
        """A new run's model (the tutor loaded), or the checkpoint's model, Adam, RNG states
        and counts. Raises `CheckpointError` or ValueError before anything is written. In a
        distributed run rank 0 reads the files and every rank loads what it read."""
        world = world or World()
        path = config.run_dir / CHECKPOINT_NAME
        device = resolve_device(config.device)  # first: no GPU for cuda is a ValueError
        torch.manual_seed(config.seed)
        model = build_model(config.as_dict(), device)
        data, tutor = world.from_main(lambda: _read_start(config, resume, path))
        if data is not None:
            load_model_state(model, data["model_state"], str(path))
        elif tutor is not None:
            try:
                model.load_tutor(tutor)  # type: ignore[operator]
            except ValueError as error:
                raise CheckpointError(f"{config.tutor}: {error}") from error
        if config.freeze_tutor:
            assert isinstance(model, TutorStudentNet)
            model.freeze_tutor()
        params = [p for p in model.parameters() if p.requires_grad]
        # fused: one kernel per step instead of a loop of elementwise ops per tensor, which
        # would be a large share of a CPU update.
        optimizer = torch.optim.Adam(params, lr=config.lr, eps=config.adam_eps, fused=True)
        run = cls(config, model, optimizer, params, world)
        if data is not None:
            optimizer.load_state_dict(data["optimizer_state"])
            set_rng_state(data["rng"])  # rank 0's, every rank's: they draw in lockstep
            run.start_update = run.update = int(data["update"])
            run.wall_before = float(data.get("wall_time", 0.0))
            run.recent.extend(data.get("recent_episodes", []))
            run.episodes = int(data.get("episodes", 0))
            if run.reward_norm is not None:
                run.reward_norm.load(data["reward_stats"])
            if run.advantage_norm is not None:
                run.advantage_norm.load(data["advantage_stats"])
            if run.curriculum is not None:
                run.curriculum.load(data["curriculum"])
            if run.start_update % config.checkpoint_every:
                log.info("resuming mid-segment at update %d: correct, not bit-exact", run.update)
            before = data["config"].get("frames")
            if config.anneal_lr and before != config.frames:
                log.info("frames %s, was %s: the lr anneals to the new end", config.frames, before)
        if run.start_update >= config.num_updates:
            log.info("%s already has %d of %d updates", path, run.update, config.num_updates)
        return run

    def learn(self, rollout: Rollout) -> Losses:
        """The update on ``rollout`` (its advantages estimated), at the learning rate of its
        index; the learner runs it."""
        for group in self.optimizer.param_groups:
            group["lr"] = self.config.learning_rate(rollout.update)
        rollout = rollout.to(self.params[0].device)
        return self.algorithm.learn(self.model, self.optimizer, self.params, rollout, self.config)

    def elapsed(self) -> float:
        """Seconds of training, those before the resumed checkpoint included."""
        return self.wall_before + time.perf_counter() - self.started

    def add_step_infos(self, infos: dict[str, Any], done: np.ndarray) -> None:
        """Count the episodes that ended at a step (`finished_episodes`) into the logged
        statistics, and the restarts: an env that lost its engine, or whose worker process
        died (the vector env starts a new one; that episode is not counted). Raises
        `TrainingFault` past `FAULT_LIMIT` restarts in `FAULT_WINDOW` seconds."""
        for episode in finished_episodes(infos, done):
            if self.world.distributed:  # every rank counts it at the next `share`
                self.unshared.append(episode)
            else:
                self.count(episode)
        faults = [
            f"env {i}: {infos['engine_crashed'][i]}; it goes on with a new engine"
            for i in np.flatnonzero(infos.get("_engine_crashed", []))
        ]
        # A lost worker ends each of its envs' episodes with the same message: one fault.
        lost = np.flatnonzero(infos.get("_worker_crashed", []))
        faults += sorted({f"{infos['worker_crashed'][i]}; started again" for i in lost})
        now = time.monotonic()
        for fault in faults:
            log.warning("%s", fault)
            self.restarts += 1
            self.fault_times.append(now)
        while self.fault_times and now - self.fault_times[0] > FAULT_WINDOW:
            self.fault_times.popleft()
        if len(self.fault_times) > FAULT_LIMIT:
            raise TrainingFault(
                f"{len(self.fault_times)} engine or worker restarts within {FAULT_WINDOW:g} s, "
                f"the last: {faults[-1]}; giving up"
            )

    def count(self, episode: list[float]) -> None:
        """A finished episode (`finished_episodes`) into the statistics and the curriculum."""
        self.recent.append(episode)
        self.episodes += 1
        if self.curriculum is not None:
            success = episode[2]
            self.curriculum.count(success if success == success else 0.0)  # NaN: unknown

    def solved(self) -> bool:
        """``config.stop_success`` reached by a full window of finished episodes, from the
        whole start distribution (a curriculum's near starts do not count). Every rank
        decides alike: after `share` they hold the same episodes."""
        target = self.config.stop_success
        if target is None or len(self.recent) < RECENT_EPISODES:
            return False
        if self.curriculum is not None and not self.curriculum.done():
            return False
        success = episode_stats(self.recent)["success_rate"]
        if not success >= target:  # NaN (an env without success info) never stops a run
            return False
        if self.world.is_main:
            log.info(
                "training success %.2f >= %.2f at update %d: stopped before the budget",
                success,
                target,
                self.update,
            )
        return True

    def steer(self, envs: VectorEnv) -> None:
        """Before a rollout: the curriculum widened if its episodes earned it, and its share
        set on every env (each time: an env whose worker was started again has lost it)."""
        if self.curriculum is None:
            return
        if self.curriculum.widen() and self.world.is_main:
            log.info("curriculum: starts among the nearest %.0f%%", 100 * self.curriculum.share)
        envs.call("set_start_share", self.curriculum.share)

    def share(self, stop: bool) -> None:
        """Distributed: the episodes every rank finished since the last share join every
        rank's statistics (in rank order), the restarts are summed, and once any rank asks
        to ``stop`` every rank raises `StopRequested` here, after the same update."""
        if not self.world.distributed:
            return
        shared = self.world.gather((stop, self.unshared, self.restarts))
        self.unshared = []
        for _, episodes, _ in shared:
            for episode in episodes:
                self.count(episode)
        self.all_restarts = sum(restarts for *_, restarts in shared)
        asked = [rank for rank, (stop, *_) in enumerate(shared) if stop]
        if asked:
            ranks = ", ".join(map(str, asked))
            raise distributed.StopRequested(f"rank {ranks} asked to stop")

    def stop(self, learner: Any, why: BaseException) -> None:
        """Checkpoint the updates done when training stops early (Ctrl-C, SIGTERM, or
        `TrainingFault`), and say how to go on. A distributed run whose ranks lost each
        other saves nothing: the update in flight may be half done."""
        try:
            self.record(learner.wait())  # the Adam step in flight completes before the checkpoint
        except DistributedError:
            raise
        except Exception:
            pass
        path = self.save()
        how = stop_word(why) if isinstance(why, KeyboardInterrupt) else "stopped"
        if self.world.is_main:
            log.info("%s at update %d: saved %s; continue with --resume", how, self.update, path)

    def open_log(self, *, resume: bool, bar: bool) -> None:
        """Start ``progress.csv`` (resuming: keep its rows up to the checkpoint), TensorBoard
        and, if ``bar``, the progress bar."""
        keep_until = self.start_update if resume else None
        self.log = ProgressLog(self.config, self.start_update, keep_until=keep_until, bar=bar)

    def close_log(self) -> None:
        if self.log is not None:
            self.log.close()

    def record(self, losses: Losses | None) -> None:
        """Count, log and (at a segment end) checkpoint an update whose Adam step is done;
        nothing for None (no update finished)."""
        if losses is None:
            return
        config = self.config
        self.update += 1
        seconds = max(time.perf_counter() - self.started, 1e-9)
        done_steps = (self.update - self.start_update) * config.steps_per_update
        self.row = {
            "update": self.update,
            "agent_steps": self.update * config.steps_per_update,
            "game_frames": self.update * config.frames_per_update,
            "wall_time": round(self.elapsed(), 3),
            "sps": round(done_steps / seconds, 2),
            "fps": round(done_steps * config.frame_skip / seconds, 2),
            "episodes": self.episodes,
            "restarts": self.all_restarts if self.world.distributed else self.restarts,
            **episode_stats(self.recent),
            **losses,
        }
        if self.curriculum is not None:
            self.row["start_share"] = self.curriculum.share
        if self.world.distributed:
            allreduce = distributed.allreduce_seconds()
            self.row["allreduce_s"] = round(allreduce - self.allreduce_before, 4)
            self.allreduce_before = allreduce
        if self.log is not None:
            self.log.write(self.row)
        if self.update % config.checkpoint_every == 0:
            self.save()

    def save(self) -> Path:
        """Write the checkpoint of the updates done so far (rank 0 alone); returns its path."""
        if not self.world.is_main:
            return self.checkpoint_path
        return save_checkpoint(
            self.checkpoint_path,
            model=self.model,
            optimizer=self.optimizer,
            config=self.config.as_dict(),
            update=self.update,
            agent_steps=self.update * self.config.steps_per_update,
            game_frames=self.update * self.config.frames_per_update,
            wall_time=self.elapsed(),
            episodes=self.episodes,
            recent_episodes=list(self.recent),
            reward_stats=None if self.reward_norm is None else self.reward_norm.state(),
            advantage_stats=None if self.advantage_norm is None else self.advantage_norm.state(),
            curriculum=None if self.curriculum is None else self.curriculum.state(),
        )

    def result(self, checkpoint: Path) -> TrainResult:
        return TrainResult(
            model=self.model,
            update=self.update,
            agent_steps=self.update * self.config.steps_per_update,
            game_frames=self.update * self.config.frames_per_update,
            wall_time=self.elapsed(),
            episodes=self.episodes,
            checkpoint=checkpoint,
            progress=self.config.run_dir / PROGRESS_NAME,
            last_row=self.row,
        )


# -- helpers of the loop ------------------------------------------------------------------


def _read_start(
    config: A2CConfig, resume: bool, path: Path
) -> tuple[dict[str, Any] | None, dict[str, torch.Tensor] | None]:
    """What a run starts from: ``(checkpoint, None)`` to resume, ``(None, tutor weights)``
    for a new run with a tutor, else ``(None, None)``; `CheckpointError` or ValueError for
    a checkpoint that cannot be resumed or a new run on an old one."""
    if resume:
        data = load_checkpoint(path)
        check_resumable_file(data)
        check_resumable(data["config"], config, path)
        return data, None
    if path.exists():
        raise ValueError(f"{path} exists; pass --resume to continue it or choose another --out")
    if config.tutor:
        return None, tutor_state(load_checkpoint(Path(config.tutor)))
    return None, None


def check_resumable(saved: dict[str, Any], config: A2CConfig, path: Path) -> None:
    """Raise CheckpointError if the checkpoint at ``path`` (its ``saved`` config) was trained
    with settings other than ``config``'s, `RESUMABLE_CHANGES` apart."""
    current = config.as_dict()
    for key, value in current.items():
        before = saved.get(key, VALUES_BEFORE_THE_FIELD.get(key))
        if key in RESUMABLE_CHANGES or before == value:
            continue
        # A distributed run's num_envs is all its ranks' (`distributed.World.scaled`).
        over = " (the envs of all ranks)" if key == "num_envs" and distributed.active() else ""
        raise CheckpointError(
            f"{path}: checkpoint was trained with {key}={before!r}, not {value!r}{over}"
        )


def split_observation(observation: Any) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """A batch of observations -> ``(frames, auxiliary targets)``: an array is frames alone;
    a Dict (`vin_doom.envs.wrappers.wrap_for_training` with targets) has them under
    ``"frames"`` and each target under its name."""
    if not isinstance(observation, dict):
        return torch.as_tensor(observation), {}
    targets = {name: torch.as_tensor(v) for name, v in observation.items() if name != "frames"}
    return torch.as_tensor(observation["frames"]), targets


def _check_envs(
    envs: VectorEnv,
    num_envs: int,
    obs_shape: tuple[int, ...],
    target_shapes: dict[str, tuple[int, int]],
) -> None:
    if envs.num_envs != num_envs:
        raise ValueError(f"the vector env has {envs.num_envs} envs, the config {num_envs}")
    space = envs.single_observation_space
    spaces_ = dict(space.spaces) if isinstance(space, gym.spaces.Dict) else {"frames": space}
    shape = tuple(spaces_["frames"].shape or ()) if "frames" in spaces_ else ()
    if shape != obs_shape:
        raise ValueError(f"env observations are {shape}, the model expects {obs_shape}")
    found = {name: tuple(sub.shape or ()) for name, sub in spaces_.items() if name != "frames"}
    if found != target_shapes:
        raise ValueError(f"env auxiliary targets are {found}, the model expects {target_shapes}")
    mode = envs.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if mode != AutoresetMode.NEXT_STEP:
        raise ValueError(f"the vector env autoresets in {mode} mode; train expects NEXT_STEP")

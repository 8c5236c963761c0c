"""Many VIN envs at once: worker processes, each with its own engines.

`make_vector_env` builds a `VinVectorEnv` (or gymnasium's `SyncVectorEnv`) of
`make_training_env` (stacked grayscale frames) or of raw `VinEnv` (Dict
observations, ``wrappers=False``). `VinEnv` starts ViZDoom lazily in ``reset``,
so each engine is started inside the worker that owns it; the env factories
are module-level `functools.partial` objects, picklable under any
multiprocessing start method.

Why not gymnasium's `AsyncVectorEnv`: there a training env step costs much more CPU
than in one process, the rest being the round trip (each step pickles a tuple with
every env's info dict through the pipe, the parent merges the infos one worker after
another, and every process blocks and wakes). On two cores shared with the trainer,
CPU per step is what sets the rate. `VinVectorEnv` moves a few bytes per step:
observations, rewards and done flags are written by the workers straight into
shared memory; per step the parent sends each worker its actions as raw bytes and
gets back an empty reply unless an episode ended or started (then the infos of
those envs). A worker may own several envs and steps them one after another
(``workers`` < ``num_envs``): one round trip for several env steps, and no more
processes than cores. (CPU per step: ``benchmarks/env_speed.py``.)

Workers are started with ``forkserver`` by default: the parent may hold
threads (torch, a running engine) that ``fork`` would copy in an undefined
state, and ``forkserver`` starts workers from a clean, single-threaded
process. Each worker imports what its envs need, all workers at once. The fork
server's preload list is process-wide, so it is left to the application: one that starts
several vector envs calls `preload_worker_modules` before the first, and later workers
start with the env modules imported.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import multiprocessing
import os
import pickle
import select
import signal
import time
import traceback
from collections.abc import Callable, Sequence
from copy import deepcopy
from multiprocessing.connection import Connection, wait
from typing import Any, NoReturn

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import (
    CloudpickleWrapper,
    batch_space,
    create_shared_memory,
    iterate,
    read_from_shared_memory,
)

from vin_doom.doom.engine import EngineCrashedError
from vin_doom.plans.sets import DEFAULT_SCENE

DEFAULT_CONTEXT = "forkserver"
#: What a worker imports to make and step its envs.
WORKER_MODULES = (
    "vin_doom.envs.vector",
    "vin_doom.envs.scene_set",
    "vin_doom.envs.wrappers",
    "vizdoom",
)


def preload_worker_modules() -> None:
    """Have the fork server import `WORKER_MODULES` once, when it starts. The list is
    process-wide: for applications (the ``vin`` commands), not for libraries."""
    multiprocessing.set_forkserver_preload(list(WORKER_MODULES))


#: Seconds a worker may take to answer one command (an engine start under load takes a
#: few); past it the worker counts as hung and the vector env is closed.
DEFAULT_TIMEOUT = 120.0
#: Seconds `VinVectorEnv.close` waits for a step in flight (a Ctrl-C cut it short, and its
#: reply may be lost with the cut) before it kills the worker.
CLOSE_STEP_TIMEOUT = 10.0

# Parent -> worker commands, the first byte of each message.
_STEP, _STEP_PICKLED, _RESET, _CALL, _CLOSE = b"s", b"S", b"r", b"c", b"x"
# Worker -> parent replies: empty (step done, no infos), or a tag byte and a pickle.
_INFOS, _RESULT, _ERROR = b"i", b"v", b"e"
#: Action spaces sent as raw bytes (anything else is pickled).
_ARRAY_SPACES = (spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary)


class WorkerError(RuntimeError):
    """A vector env worker died or stopped answering; the vector env is closed."""


class _WorkerLost(Exception):
    """A worker died or hung while ``restart_workers`` is on: the caller restarts it."""


class RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker (set as its ``__cause__``)."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return f"\n\nin the vector env worker:\n{self.text}"


def _cpu_count() -> int:
    """Cores this process may run on (a cgroup or ``taskset`` limit counts)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


class VinVectorEnv(VectorEnv):
    """``len(env_fns)`` envs in ``workers`` processes, stepped in parallel.

    Behaves like gymnasium's `AsyncVectorEnv` in ``NEXT_STEP`` autoreset mode: the
    step after an env's episode ended ignores its action and returns the new
    episode's first observation, reward 0 and no done. ``reset(seed=...)`` takes
    None, an int (env ``i`` gets ``seed + i``) or a list, and
    ``options["reset_mask"]`` as gymnasium's vector envs do.

    ``env_fns`` are called in the workers (any callables: they are cloudpickled);
    ``env_fns[0]`` is also called once here, for the spaces and metadata, and closed
    (a `VinEnv` starts no engine before ``reset``). Envs are split into ``workers``
    contiguous blocks (default: one worker per core, at most one per env); a worker
    steps its envs one after another. ``context``: the multiprocessing start method.
    ``pin``: pin worker ``k`` and the engines it starts to core ``k`` (mod the cores
    this process may use); default: when the workers cover all those cores, so that
    no core gets two workers of one vector env while another has none. A worker and
    its engine hand the CPU to each other every step: on one core the hand-off
    needs no cross-core wake-up and finds its caches warm (``benchmarks/env_speed.py``
    compares ``vec 2`` pinned and not); Sample Factory pins its workers likewise.
    ``copy``: return copies of the observations (else views of the shared memory,
    overwritten by the next step).

    Infos are gymnasium's vector format (each key with a ``_key`` mask), as
    `AsyncVectorEnv` gives them, but only for the envs at an episode boundary:
    ``reset`` returns every env's reset info, and ``step`` an env's info when its
    episode ends at that step (``terminated or truncated``: ``episode`` from
    `RecordEpisodeStatistics`, ``success``, ``spl`` ...) or starts (the autoreset
    step: the reset info). On other steps ``infos`` is ``{}``: pickling and merging
    every env's info every step costs CPU that nothing (the trainer included) uses.
    ``all_infos=True`` returns every step's infos, exactly what `SyncVectorEnv` gives.

    An engine that dies during a step (`EngineCrashedError`) ends that env's episode:
    the step comes back truncated, with reward 0, the previous observation and
    ``info["engine_crashed"]`` (the error), and the autoreset step starts a new engine.
    Any other exception in an env is raised here as the same exception, the worker's
    traceback as its ``__cause__``; the worker lives on (``reset()`` to go on, the
    envs of that step are in an undefined state). A worker that dies, or does not
    answer within ``timeout`` seconds, raises `WorkerError` and closes the vector
    env; with ``restart_workers=True`` it is killed and started again instead: in a
    ``step`` its envs come back truncated, with reward 0, the last observation and
    ``info["worker_crashed"]`` (why), and autoreset at the next step, as a crashed
    engine's env does (``worker_restarts`` counts them); in a ``reset`` the new worker's
    envs are reset as asked. ``close()`` closes every env (and its engine) and ends the
    workers.
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        *,
        workers: int | None = None,
        context: str | None = DEFAULT_CONTEXT,
        copy: bool = True,
        all_infos: bool = False,
        timeout: float | None = DEFAULT_TIMEOUT,
        pin: bool | None = None,
        restart_workers: bool = False,
    ) -> None:
        self._processes: list[multiprocessing.process.BaseProcess] = []
        self._conns: list[Connection] = []
        self.restart_workers, self._recovering = restart_workers, False
        #: How many workers were restarted (``restart_workers``).
        self.worker_restarts = 0
        env_fns = list(env_fns)
        self.num_envs = len(env_fns)
        if self.num_envs < 1:
            raise ValueError("VinVectorEnv needs at least one env")
        workers = min(self.num_envs, _cpu_count()) if workers is None else workers
        if not 1 <= workers <= self.num_envs:
            raise ValueError(f"workers must be 1 to num_envs ({self.num_envs}), got {workers}")
        self.copy, self.all_infos, self.timeout = copy, all_infos, timeout
        self._take_spaces(env_fns[0])
        self._ctx = multiprocessing.get_context(context)
        self._memory = self._share_memory(self._ctx)
        self._assign_workers(workers, pin)
        self._worker_fns = [env_fns[block.start : block.stop] for block in self.worker_envs]
        try:
            for k in range(workers):
                process, conn = self._start_worker(k)
                self._processes.append(process)
                self._conns.append(conn)
            self._pollers = [self._poller(k) for k in range(workers)]
            self._gather(range(workers))  # each worker says when its envs are made
        except BaseException:
            self.close(terminate=True)
            raise

    def _take_spaces(self, make_env: Callable[[], gym.Env]) -> None:
        """Spaces and metadata from one env made here and closed at once."""
        dummy = make_env()
        self.metadata = dict(dummy.metadata)
        self.metadata["autoreset_mode"] = self.autoreset_mode = AutoresetMode.NEXT_STEP
        self.render_mode = dummy.render_mode
        self.single_observation_space = dummy.observation_space
        self.single_action_space = dummy.action_space
        dummy.close()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._raw_actions = isinstance(self.single_action_space, _ARRAY_SPACES)

    def _share_memory(self, ctx: multiprocessing.context.BaseContext) -> tuple[Any, Any, Any]:
        """The batch the workers write into (observations, rewards, done flags), and
        this side's views of it."""
        obs_memory = create_shared_memory(self.single_observation_space, self.num_envs, ctx)
        self._obs = read_from_shared_memory(
            self.single_observation_space, obs_memory, self.num_envs
        )
        reward_memory = ctx.RawArray(ctypes.c_double, self.num_envs)
        done_memory = ctx.RawArray(ctypes.c_bool, 2 * self.num_envs)
        self._rewards = np.frombuffer(reward_memory, np.float64)
        self._terminated, self._truncated = np.frombuffer(done_memory, np.bool_).reshape(2, -1)
        return obs_memory, reward_memory, done_memory

    def _assign_workers(self, workers: int, pin: bool | None) -> None:
        """Split the envs into ``workers`` contiguous blocks and choose their cores."""
        #: The envs of each worker: ``worker_envs[k]`` is a range of env indices.
        self.worker_envs = [
            range(int(block[0]), int(block[-1]) + 1)
            for block in np.array_split(np.arange(self.num_envs), workers)
        ]
        self._pending = [False] * workers  # a command sent whose reply is not read yet
        # Workers whose pipe a Ctrl-C or SIGTERM cut mid-message: no command or reply can be
        # told apart there any more, so closing kills them without asking.
        self._out_of_step: set[int] = set()
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_setaffinity") else []
        if pin is None:
            pin = len(cores) > 1 and workers >= len(cores)
        #: The core each worker is pinned to (None: not pinned).
        self.worker_cores = [
            cores[k % len(cores)] if pin and cores else None for k in range(workers)
        ]

    def _start_worker(
        self, k: int, autoreset: bool = False
    ) -> tuple[multiprocessing.process.BaseProcess, Connection]:
        """Start worker ``k`` on its block of envs; its first reply says they are made.
        ``autoreset``: its envs start a new episode at their first step."""
        parent_conn, child_conn = self._ctx.Pipe()
        process = self._ctx.Process(
            target=_worker,
            name=f"VinVectorEnv-worker-{k}",
            args=(
                self.worker_envs[k].start,
                CloudpickleWrapper(functools.partial(_make_all, self._worker_fns[k])),
                child_conn,
                parent_conn,
                self._memory,
                # not the space itself: a Box pickles its bounds, for images more than a
                # pipe holds, so each start would wait for its worker's imports and the
                # workers would start one after another
                _layout(self.single_observation_space),
                self.num_envs,
                self.all_infos,
                self.worker_cores[k],
                autoreset,
            ),
            daemon=True,
        )
        process.start()
        child_conn.close()  # so that a dead worker reads as EOF here
        self._pending[k] = True
        self._out_of_step.discard(k)  # a new pipe
        return process, parent_conn

    def _restart_worker(self, k: int, why: str) -> None:
        """Replace lost worker ``k`` by a new one whose envs autoreset at their next step
        (`restart_workers`). A new worker that cannot make its envs closes the vector env
        with `WorkerError`."""
        old = self._processes[k]
        if old.is_alive():  # hung, not dead
            old.kill()
        old.join(timeout=5)
        self._conns[k].close()
        try:
            self._processes[k], self._conns[k] = self._start_worker(k, autoreset=True)
            self._pollers[k] = self._poller(k)
            self._gather([k])
        except BaseException as error:
            self.close(terminate=True)
            raise WorkerError(f"{why}; starting it again failed: {error}") from error
        self.worker_restarts += 1

    # -- gymnasium API ----------------------------------------------------------------

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the envs (those in ``options["reset_mask"]``, if given); returns the
        observations of all envs and the reset infos."""
        self._check_open()
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        mask = np.ones(self.num_envs, np.bool_)
        if options is not None and "reset_mask" in options:
            options = dict(options)  # gymnasium pops the mask from the caller's dict; we don't
            mask = _check_reset_mask(options.pop("reset_mask"), self.num_envs)
        messages = {}
        for k, block in enumerate(self.worker_envs):
            jobs = [(i - block.start, seeds[i]) for i in block if mask[i]]
            if jobs:
                messages[k] = _RESET + pickle.dumps((jobs, options), pickle.HIGHEST_PROTOCOL)
        infos, lost = self._command(messages, list(messages))
        for k, why in lost.items():  # the new worker's envs start where they were asked to
            self._restart_worker(k, why)
            more, again = self._command({k: messages[k]}, [k])
            if again:
                self.close(terminate=True)
                raise WorkerError(f"{again[k]} right after its restart; the vector env is closed")
            infos = self._merge_infos(infos, more)
        return self._observations(), infos

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env (NEXT_STEP autoreset); infos as the class docstring says."""
        self._check_open()
        if self._raw_actions:
            batch = np.asarray(actions, dtype=self.action_space.dtype)
            if batch.shape != self.action_space.shape:
                raise ValueError(
                    f"actions of shape {batch.shape}, expected {self.action_space.shape}"
                )
            messages = [_STEP + batch[b.start : b.stop].tobytes() for b in self.worker_envs]
        else:
            single = list(iterate(self.action_space, actions))
            messages = [
                _STEP_PICKLED + pickle.dumps(single[b.start : b.stop]) for b in self.worker_envs
            ]
        infos, lost = self._command(dict(enumerate(messages)), self._send_order())
        for k, why in lost.items():
            self._restart_worker(k, why)
            block = self.worker_envs[k]
            self._rewards[block.start : block.stop] = 0.0
            self._terminated[block.start : block.stop] = False
            self._truncated[block.start : block.stop] = True
            for i in block:
                infos = self._add_info(infos, {"worker_crashed": why}, i)
        return (
            self._observations(),
            self._rewards.copy(),
            self._terminated.copy(),
            self._truncated.copy(),
            infos,
        )

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """``env.get_wrapper_attr(name)(*args, **kwargs)`` in every env (the attribute
        itself where it is not callable), in env order."""
        return self._call(name, args, kwargs, invoke=True)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Attribute ``name`` of every env (through its wrappers), in env order."""
        return self._call(name, (), {}, invoke=False)

    def render(self) -> tuple[Any, ...] | None:
        return self.call("render")

    @property
    def processes(self) -> list[multiprocessing.process.BaseProcess]:
        """The worker processes, worker ``k`` owning envs ``worker_envs[k]``."""
        return list(self._processes)

    def close_extras(self, timeout: float | None = None, terminate: bool = False) -> None:
        """Ask each worker to close its envs (``timeout`` seconds, default the command
        timeout), then end it; ``terminate``: don't ask, kill (engines die with it)."""
        timeout = timeout if timeout is not None else self.timeout or DEFAULT_TIMEOUT
        if not terminate:
            asked = []
            for k, conn in enumerate(self._conns):
                if k in self._out_of_step:
                    continue
                with contextlib.suppress(Exception):  # dead or hung: killed below
                    if self._pending[k]:  # e.g. Ctrl-C mid-step: let that step finish
                        self._receive(k, timeout=min(timeout, CLOSE_STEP_TIMEOUT), closing=True)
                    conn.send_bytes(_CLOSE)
                    asked.append(k)
            for k in asked:
                with contextlib.suppress(Exception):
                    self._receive(k, timeout=timeout, closing=True)
        for process in self._processes:
            if process.pid is None:  # never started
                continue
            if not terminate:
                process.join(timeout=5)
            if process.is_alive():
                process.kill()
            process.join(timeout=5)
        for conn in self._conns:
            conn.close()
        self._processes, self._conns = [], []

    def __enter__(self) -> VinVectorEnv:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        # Garbage collection at exit: no waiting for polite replies.
        if not getattr(self, "closed", True) and getattr(self, "_processes", None):
            with contextlib.suppress(Exception):
                self.close(terminate=True)

    # -- talking to workers -----------------------------------------------------------

    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError("the vector env is closed")

    def _observations(self) -> Any:
        if not self.copy:
            return self._obs
        return self._obs.copy() if isinstance(self._obs, np.ndarray) else deepcopy(self._obs)

    def _call(self, name: str, args: tuple, kwargs: dict, invoke: bool) -> tuple[Any, ...]:
        self._check_open()
        message = _CALL + pickle.dumps((name, args, kwargs, invoke))
        for k in range(len(self.worker_envs)):
            self._send(k, message)
        results: list[Any] = []
        for value in self._gather(range(len(self.worker_envs)), results=True):
            results.extend(value)
        return tuple(results)

    def _send_order(self) -> list[int]:
        """Workers in the order to send them a step: those pinned to the core this thread
        runs on last. A woken worker preempts the sender on its core until its step is
        done; sent first, it would hold back the others' actions, and the steps of two
        pinned workers ran one after the other instead of side by side."""
        order = list(range(len(self.worker_envs)))
        here = _current_cpu()
        if here is None:
            return order
        return sorted(order, key=lambda k: self.worker_cores[k] == here)

    def _command(
        self, messages: dict[int, bytes], order: Sequence[int]
    ) -> tuple[dict[str, Any], dict[int, str]]:
        """Send worker ``k`` its ``messages[k]`` (in ``order``) and gather the replies; with
        `restart_workers`, also the workers lost on the way: {k: why}, for the caller to
        restart."""
        lost: dict[int, str] = {}
        self._recovering = self.restart_workers
        try:
            for k in order:
                try:
                    self._send(k, messages[k])
                except _WorkerLost as error:
                    lost[k] = str(error)
            infos = self._gather([k for k in order if k not in lost], lost=lost)
        finally:
            self._recovering = False
        return infos, lost

    def _merge_infos(self, infos: dict[str, Any], more: dict[str, Any]) -> dict[str, Any]:
        """``infos`` with the vector infos ``more`` of other envs added (their ``_key`` masks)."""
        for key, values in more.items():
            if key.startswith("_"):
                continue
            for i in np.flatnonzero(more[f"_{key}"]):
                infos = self._add_info(infos, {key: values[i]}, int(i))
        return infos

    def _send(self, k: int, message: bytes) -> None:
        if self._pending[k]:  # the reply to a command interrupted here (Ctrl-C): drop it
            self._receive(k)
        try:
            self._conns[k].send_bytes(message)
        except (BrokenPipeError, ConnectionResetError, OSError):
            self._fail(k, "died")  # its end of the pipe is closed
        except BaseException:
            self._out_of_step.add(k)
            raise
        self._pending[k] = True

    def _gather(
        self, workers: Sequence[int], results: bool = False, lost: dict[int, str] | None = None
    ) -> Any:
        """Read the replies of ``workers``, all of them (so that every pipe is in step)
        before raising the first worker exception; infos merged in env order. ``lost``
        collects the workers that died or hung (`restart_workers` only)."""
        infos: dict[str, Any] = {}
        values: list[Any] = []
        error: BaseException | None = None
        for k in workers:
            try:
                reply = self._receive(k)
            except _WorkerLost as why:
                assert lost is not None
                lost[k] = str(why)
                continue
            tag, payload = reply[:1], reply[1:]
            if tag == _INFOS:
                for i, info in pickle.loads(payload):
                    infos = self._add_info(infos, info, i)
            elif tag == _RESULT:
                values.append(pickle.loads(payload))
            elif tag == _ERROR and error is None:
                error, text = pickle.loads(payload)
                error.__cause__ = RemoteTraceback(text)
        if error is not None:
            raise error
        return values if results else infos

    def _poller(self, k: int) -> Any:
        """A poll object on worker ``k``'s pipe and on its process sentinel (readable once
        it exited): one cheap syscall per reply that also notices a dead worker."""
        if not hasattr(select, "poll"):
            return None
        poller = select.poll()
        poller.register(self._conns[k].fileno(), select.POLLIN)
        poller.register(self._processes[k].sentinel, select.POLLIN)
        return poller

    def _receive(self, k: int, timeout: float | None = None, closing: bool = False) -> bytes:
        """Worker ``k``'s reply. ``closing``: plain `TimeoutError`/`EOFError` instead of
        closing the vector env (close itself is asking)."""
        timeout = self.timeout if timeout is None else timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                if closing:
                    raise TimeoutError
                self._fail(k, f"did not answer within {timeout:g} s")
            readable, exited = self._wait(k, left)
            if readable:
                break
            if exited:
                if closing:
                    raise EOFError
                self._fail(k, "died")
        try:
            reply = self._conns[k].recv_bytes()
        except (EOFError, OSError):  # readable because the worker's end closed: it died
            if closing:
                raise
            self._fail(k, "died")
        except BaseException:
            self._out_of_step.add(k)
            raise
        self._pending[k] = False
        return reply

    def _wait(self, k: int, seconds: float | None) -> tuple[bool, bool]:
        """Block until worker ``k``'s pipe is readable or it exits, or ``seconds`` pass;
        returns (pipe readable, worker exited)."""
        conn, sentinel = self._conns[k], self._processes[k].sentinel
        poller = self._pollers[k] if getattr(self, "_pollers", None) else None
        if poller is None:
            ready = wait([conn, sentinel], seconds)
            return conn in ready, sentinel in ready
        events = poller.poll(None if seconds is None else max(1, math.ceil(seconds * 1000)))
        fds = {fd for fd, _ in events}
        return conn.fileno() in fds, sentinel in fds

    def _fail(self, k: int, what: str) -> NoReturn:
        process = self._processes[k]
        process.join(timeout=0.5)
        code = process.exitcode
        block = self.worker_envs[k]
        how = f" (exit code {code})" if code is not None else ""
        message = (
            f"vector env worker {k} (pid {process.pid}, envs {block.start}-{block.stop - 1}) "
            f"{what}{how}"
        )
        if self._recovering:
            raise _WorkerLost(message)
        self.close(terminate=True)
        raise WorkerError(f"{message}; the vector env is closed")


def _load_sched_getcpu() -> Callable[[], int] | None:
    try:
        return ctypes.CDLL(None, use_errno=True).sched_getcpu
    except (OSError, AttributeError):  # not glibc/Linux
        return None


_sched_getcpu = _load_sched_getcpu()


def _current_cpu() -> int | None:
    """The core the calling thread runs on now (Linux), else None."""
    if _sched_getcpu is None:
        return None
    cpu = int(_sched_getcpu())
    return cpu if cpu >= 0 else None


def _check_reset_mask(mask: Any, num_envs: int) -> np.ndarray:
    if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (num_envs,)):
        raise ValueError(f"options['reset_mask'] must be a bool array of shape ({num_envs},)")
    if not mask.any():
        raise ValueError("options['reset_mask'] resets no env")
    return mask


# -- the worker ---------------------------------------------------------------------------


def _make_all(env_fns: Sequence[Callable[[], gym.Env]]) -> list[gym.Env]:
    return [fn() for fn in env_fns]


def _write(view: Any, index: int, value: Any) -> None:
    """Put one env's observation into the shared batch (nested for Dict/Tuple spaces)."""
    if isinstance(view, dict):
        for key, sub in view.items():
            _write(sub, index, value[key])
    elif isinstance(view, tuple):
        for sub, part in zip(view, value):
            _write(sub, index, part)
    else:
        view[index] = value


def _layout(space: gym.Space) -> Any:
    """What fixes a space's shared-memory batch: the shape and dtype of each leaf."""
    if isinstance(space, spaces.Dict):
        return tuple((key, _layout(sub)) for key, sub in space.spaces.items())
    if isinstance(space, spaces.Tuple):
        return tuple(_layout(sub) for sub in space.spaces)
    return tuple(space.shape or ()), np.dtype(space.dtype).str


def _worker(
    first: int,
    make_envs: CloudpickleWrapper,
    conn: Connection,
    parent_conn: Connection,
    memory: tuple[Any, Any, Any],
    layout: Any,
    num_envs: int,
    all_infos: bool,
    core: int | None,
    autoreset: bool,
) -> None:
    """Serve the parent's commands for envs ``first, first + 1, ...`` until told to close
    or the parent goes away (its end of the pipe closes). ``autoreset``: the envs' first
    step resets them (a worker started again in place of a lost one)."""
    # Ctrl-C reaches the whole process group: the parent decides, then closes us.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_conn.close()
    if core is not None:  # before any env exists: its engine inherits the affinity
        with contextlib.suppress(OSError):  # a core taken away since: run unpinned
            os.sched_setaffinity(0, {core})
    envs: list[gym.Env] = []
    try:
        envs = make_envs()
        _check_layouts(envs, first, layout)
        served = _WorkerEnvs(envs, first, memory, num_envs, all_infos)
        served.autoreset = [autoreset] * len(envs)
        conn.send_bytes(b"")  # ready
        _serve(conn, served)
    except Exception as error:  # making the envs failed: say why, then exit
        with contextlib.suppress(Exception):
            conn.send_bytes(_error_reply(error))
    finally:
        for env in envs:
            with contextlib.suppress(Exception):
                env.close()
        conn.close()


def _check_layouts(envs: Sequence[gym.Env], first: int, layout: Any) -> None:
    for j, env in enumerate(envs):
        if _layout(env.observation_space) != layout:
            raise ValueError(
                f"env {first + j}'s observation space {env.observation_space} does not "
                f"match env 0's (shapes and dtypes {layout})"
            )


def _serve(conn: Connection, served: _WorkerEnvs) -> None:
    """Answer each command (an env's exception is sent as the reply) until _CLOSE or
    until the parent is gone."""
    while True:
        try:
            message = conn.recv_bytes()
        except (EOFError, OSError):
            return  # the parent is gone
        try:
            if message[:1] == _CLOSE:
                served.close()
                conn.send_bytes(b"")
                return
            reply = served.run(message)
        except Exception as error:
            reply = _error_reply(error)
        conn.send_bytes(reply)


class _WorkerEnvs:
    """A worker's envs and its views of the shared batch: runs the parent's commands."""

    def __init__(
        self,
        envs: list[gym.Env],
        first: int,
        memory: tuple[Any, Any, Any],
        num_envs: int,
        all_infos: bool,
    ) -> None:
        obs_memory, reward_memory, done_memory = memory
        self.envs, self.first, self.all_infos = envs, first, all_infos
        self.obs = read_from_shared_memory(envs[0].observation_space, obs_memory, num_envs)
        self.rewards = np.frombuffer(reward_memory, np.float64)
        self.terminated, self.truncated = np.frombuffer(done_memory, np.bool_).reshape(2, -1)
        self.action_space = envs[0].action_space
        self.autoreset = [False] * len(envs)

    def run(self, message: bytes) -> bytes:
        """The reply to one command other than _CLOSE."""
        command = message[:1]
        if command == _STEP:
            actions = np.frombuffer(message, self.action_space.dtype, offset=1)
            return self.step(actions.reshape(len(self.envs), *self.action_space.shape).copy())
        if command == _STEP_PICKLED:
            return self.step(pickle.loads(message[1:]))
        if command == _RESET:
            return self.reset(*pickle.loads(message[1:]))
        if command == _CALL:
            return self.call(*pickle.loads(message[1:]))
        raise RuntimeError(f"unknown vector env command {command!r}")

    def step(self, actions: Sequence[Any]) -> bytes:
        """Step each env, or reset it where its episode ended at the last step."""
        infos = []
        for j, env in enumerate(self.envs):
            i = self.first + j
            if self.autoreset[j]:
                observation, info = env.reset()
                reward, term, trunc = 0.0, False, False
                boundary = True
            else:
                try:
                    observation, reward, term, trunc, info = env.step(actions[j])
                except EngineCrashedError as error:
                    # Long ViZDoom runs do lose an engine now and then. The episode ends
                    # here, truncated: the last observation (in the batch already) is what
                    # a learner bootstraps from, and the autoreset starts a new engine.
                    self.autoreset[j] = True
                    self.rewards[i], self.terminated[i], self.truncated[i] = 0.0, False, True
                    infos.append((i, {"engine_crashed": str(error)}))
                    continue
                boundary = term or trunc
            self.autoreset[j] = term or trunc
            _write(self.obs, i, observation)
            self.rewards[i], self.terminated[i], self.truncated[i] = reward, term, trunc
            if info and (boundary or self.all_infos):
                infos.append((i, info))
        return _INFOS + pickle.dumps(infos, pickle.HIGHEST_PROTOCOL) if infos else b""

    def reset(self, jobs: list[tuple[int, int | None]], options: dict[str, Any] | None) -> bytes:
        infos = []
        for j, seed in jobs:
            observation, info = self.envs[j].reset(seed=seed, options=options)
            self.autoreset[j] = False
            i = self.first + j
            _write(self.obs, i, observation)
            self.terminated[i] = self.truncated[i] = False
            infos.append((i, info))
        return _INFOS + pickle.dumps(infos, pickle.HIGHEST_PROTOCOL)

    def call(self, name: str, args: tuple, kwargs: dict, invoke: bool) -> bytes:
        values = []
        for env in self.envs:
            value = env.get_wrapper_attr(name)
            values.append(value(*args, **kwargs) if invoke and callable(value) else value)
        return _RESULT + pickle.dumps(values, pickle.HIGHEST_PROTOCOL)

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _error_reply(error: BaseException) -> bytes:
    text = traceback.format_exc()
    try:
        return _ERROR + pickle.dumps((error, text), pickle.HIGHEST_PROTOCOL)
    except Exception:  # an exception that does not pickle: keep its message
        return _ERROR + pickle.dumps((RuntimeError(repr(error)), text))


# -- the factory --------------------------------------------------------------------------


def _make_worker_env(
    index: int, seed: int | None, wrappers: bool, scene: str, kwargs: dict[str, Any]
) -> gym.Env:
    """Runs in the worker: make env ``index``; seed its generator with ``seed + index``."""
    if wrappers:
        from vin_doom.envs.wrappers import make_training_env

        env = make_training_env(scene, **kwargs)
    else:
        from vin_doom.envs.scene_set import make_scene_env

        env = make_scene_env(scene, **kwargs)
    if seed is not None:
        # The first reset() without a seed already draws from this stream.
        env.unwrapped.np_random, _ = seeding.np_random(seed + index)
    return env


def make_env_fns(
    scene: str = DEFAULT_SCENE,
    num_envs: int = 2,
    *,
    seed: int | None = None,
    wrappers: bool = True,
    **kwargs: Any,
) -> list[Callable[[], gym.Env]]:
    """The picklable env factories `make_vector_env` uses, for any vector env class
    (gymnasium's `AsyncVectorEnv` takes them too)."""
    if num_envs < 1:
        raise ValueError("num_envs must be >= 1")
    return [
        functools.partial(_make_worker_env, i, seed, wrappers, scene, dict(kwargs))
        for i in range(num_envs)
    ]


def make_vector_env(
    scene: str = DEFAULT_SCENE,
    num_envs: int = 2,
    *,
    asynchronous: bool = True,
    seed: int | None = None,
    wrappers: bool = True,
    context: str | None = DEFAULT_CONTEXT,
    workers: int | None = None,
    restart_workers: bool = False,
    **kwargs: Any,
) -> VectorEnv:
    """``num_envs`` envs on ``scene``; ``kwargs`` go to `make_training_env` (or to
    `VinEnv` when ``wrappers=False``).

    ``asynchronous``: a `VinVectorEnv`, envs spread over ``workers`` processes
    (default one per core, at most one per env) started with multiprocessing
    ``context``; else all in this process (`SyncVectorEnv`). ``restart_workers``: see
    `VinVectorEnv`.
    ``seed``: env ``i`` draws its starts from ``seed + i`` from the first
    ``reset()`` on (``reset(seed=s)`` reseeds as usual), and the action space is
    seeded with ``seed``. Autoreset is gymnasium's default (next-step).
    Call ``close()``: it stops every worker and its engines.
    """
    fns = make_env_fns(scene, num_envs, seed=seed, wrappers=wrappers, **kwargs)
    if asynchronous:
        envs: VectorEnv = VinVectorEnv(
            fns, workers=workers, context=context, restart_workers=restart_workers
        )
    else:
        envs = SyncVectorEnv(fns)
    if seed is not None:
        envs.action_space.seed(seed)
    return envs

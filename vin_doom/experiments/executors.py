"""Where an experiment's runs go: this machine's process pool, or a Ray cluster.

An executor has one method, ``submit(fn, *args, cpus=1, gpus=0)``, which starts
``fn(*args)`` somewhere and returns a `concurrent.futures.Future` of its result; ``cpus`` and
``gpus`` are what the call occupies while it runs (a run: one core per env worker). The
experiments (`vin_doom.experiments.paper`) submit the runs of one stage, the tutors and then
the runs that start from them, and wait for the whole stage before the next.

- `LocalPool`: ``jobs`` worker processes on this machine (a fork server's), as
  ``vin eval --jobs N`` always ran; ``cpus`` is not looked at: ``jobs`` bounds the runs.
- `RayExecutor`: one Ray task per call, asking for ``cpus`` CPUs (at most a node's) and
  ``gpus`` GPUs, on the cluster at ``address`` (``ray.init``'s: ``auto``, ``HOST:6379``,
  ``ray://HOST:10001``; None: ``$RAY_ADDRESS``, else a Ray instance started on this
  machine and stopped after). Ray decides how many run at once from the cluster's free
  CPUs. Ray is imported only here, only when this executor opens: it is the optional extra
  ``pip install 'vin-doom[ray]'``.

What the Ray executor needs of a cluster: every node has vin-doom (the same version)
installed, because a task names its function by module (``fn`` must be importable, as
`vin_doom.experiments.paper.run_one` is); and the folders the runs write (``--runs``,
``--out``) and this process's working folder are on a filesystem that every node mounts
at the same path. A task runs in this process's working folder (a relative ``--runs`` or
``./wads`` means the same on every node) with this process's ``$VIN_DOOM_WADS``; a node
that lacks the folder fails the task with an `ExecutorError` saying so. The run-folder lock
(`vin_doom.agents.progress.run_folder`, an ``flock``) then holds across nodes where the
shared filesystem supports ``flock`` between machines (Linux's NFS client does; Lustre and
BeeGFS only where mounted with it on): two experiments that share a tutor then never train
it at once.

On an error, Ctrl-C or SIGTERM, the calls not started are cancelled. The local pool's runs
in flight get SIGTERM, checkpoint and end; the same command resumes them. Ray's tasks are
killed (a run's folder is resumable from its last checkpoint) and a Ray instance this
executor started is stopped.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from typing import Any, Protocol, TypeVar

from vin_doom.doom.folders import WADS_VARIABLE
from vin_doom.experiments.config import EXECUTORS
from vin_doom.signals import Terminated, raise_terminated

T = TypeVar("T")

#: The environment variables a Ray task gets from the process that submits it.
FORWARDED = (WADS_VARIABLE,)
RAY_HINT = "pip install 'vin-doom[ray]'"


class ExecutorError(RuntimeError):
    """An executor cannot run the calls: its engine is missing or unreachable, or a cluster
    node cannot see the folders the runs share."""


class Executor(Protocol):
    """Runs calls somewhere and hands back futures of their results."""

    def submit(
        self, fn: Callable[..., T], /, *args: Any, cpus: int = 1, gpus: int = 0
    ) -> concurrent.futures.Future[T]: ...


class LocalPool:
    """``jobs`` worker processes on this machine, started by a fork server."""

    def __init__(self, pool: concurrent.futures.ProcessPoolExecutor) -> None:
        self._pool = pool

    def submit(
        self, fn: Callable[..., T], /, *args: Any, cpus: int = 1, gpus: int = 0
    ) -> concurrent.futures.Future[T]:
        return self._pool.submit(_pool_call, fn, *args)


#: In a pool worker: a call runs now; the pool's submitter asked it to stop (SIGTERM).
_CALL_RUNNING, _STOPPING = threading.Event(), threading.Event()


def _pool_worker_setup() -> None:
    """A pool worker's signals: SIGINT ignored (the submitter decides, so a terminal's
    Ctrl-C reaches a run once, not twice); SIGTERM `_stop`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop)


def _stop(number: int, frame: object) -> None:
    """SIGTERM in a pool worker: the call under way meets `Terminated` as a run meets Ctrl-C
    (it checkpoints and ends) and a call queued after it never starts. An idle worker
    waits for the pool's shutdown: a worker that left by itself would break the pool, and
    the pool would then kill the others mid-checkpoint."""
    _STOPPING.set()
    if _CALL_RUNNING.is_set():
        raise_terminated(number, frame)


def _pool_call(fn: Callable[..., T], *args: Any) -> T:
    if _STOPPING.is_set():
        raise Terminated
    _CALL_RUNNING.set()
    try:
        return fn(*args)
    finally:
        _CALL_RUNNING.clear()


@contextmanager
def local_pool(jobs: int) -> Iterator[LocalPool]:
    """A `LocalPool` of ``jobs`` workers, shut down (its runs waited for) on leaving. If
    the block raises (a run failed, Ctrl-C, SIGTERM), the calls not started are cancelled
    and the workers get SIGTERM: the runs in flight checkpoint and end, resumable."""
    context = multiprocessing.get_context("forkserver")
    pool = concurrent.futures.ProcessPoolExecutor(
        jobs, mp_context=context, initializer=_pool_worker_setup
    )
    try:
        yield LocalPool(pool)
    except BaseException:
        for worker in multiprocessing.active_children():  # the pool's workers, this process's
            with suppress(ProcessLookupError):
                os.kill(worker.pid, signal.SIGTERM)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def import_ray() -> Any:
    """The ``ray`` module, or `ExecutorError` saying how to install it."""
    try:
        import ray
    except ImportError as error:
        raise ExecutorError(f"the ray executor needs Ray: {RAY_HINT} ({error})") from None
    return ray


def in_folder(
    folder: str, environ: Mapping[str, str | None], fn: Callable[..., T], *args: Any
) -> T:
    """``fn(*args)`` in ``folder`` with ``environ`` set (None: unset): a Ray task, as in its
    submitter. The worker process, which Ray reuses, gets its own folder and values back."""
    before = os.getcwd(), {name: os.environ.get(name) for name in environ}
    try:
        os.chdir(folder)
    except OSError as error:
        raise ExecutorError(
            f"{folder}: not found on Ray node {socket.gethostname()} ({error.strerror}): "
            "the working folder and the run folders must be on a filesystem every node shares"
        ) from None
    try:
        _set_environ(environ)
        return fn(*args)
    finally:
        _set_environ(before[1])
        os.chdir(before[0])


def _set_environ(values: Mapping[str, str | None]) -> None:
    for name, value in values.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


class RayExecutor:
    """Each call a Ray task (see the module's docstring); a context manager."""

    def __init__(self, address: str | None = None, cpus_per_run: int | None = None) -> None:
        self.address = address
        #: CPUs each call asks for instead of its own ``cpus`` (None: the call's).
        self.cpus_per_run = cpus_per_run
        self._ray: Any = None
        self._started = False
        self._refs: list[Any] = []

    def __enter__(self) -> RayExecutor:
        ray = import_ray()
        if not ray.is_initialized():  # else a caller's own ray.init() stands
            where = self.address or os.environ.get("RAY_ADDRESS")  # None: start one here
            try:
                check_reachable(where)
                # "local": a new instance, not the last `ray start` cluster that Ray's own
                # None would look up in /tmp/ray (there even after that cluster died).
                ray.init(address=self.address or (None if where else "local"))
            except ConnectionError as error:
                cluster = f"the Ray cluster at {where}" if where else "a local Ray instance"
                raise ExecutorError(f"cannot reach {cluster}: {error}") from None
            self._started = True
        self._ray = ray
        self._task = ray.remote(in_folder)
        self._folder = os.getcwd()
        self._environ = {name: os.environ.get(name) for name in FORWARDED}
        return self

    def largest_node(self) -> int:
        """The CPUs of the cluster's largest node now (0 when Ray lists none)."""
        nodes = [n for n in self._ray.nodes() if n.get("Alive")]
        return int(max((n.get("Resources", {}).get("CPU", 0) for n in nodes), default=0))

    def submit(
        self, fn: Callable[..., T], /, *args: Any, cpus: int = 1, gpus: int = 0
    ) -> concurrent.futures.Future[T]:
        cpus = self.cpus_per_run or cpus
        largest = self.largest_node()
        if largest:  # a task asking for more than any node has would wait forever
            cpus = min(cpus, largest)
        task = self._task.options(num_cpus=cpus, num_gpus=gpus)
        ref = task.remote(self._folder, self._environ, fn, *args)
        self._refs.append(ref)
        return _original_error(ref.future(), self._ray)

    def __exit__(self, kind: Any, error: Any, trace: Any) -> None:
        if error is not None:
            for ref in self._refs:
                with suppress(Exception):  # finished, or its node is gone
                    self._ray.cancel(ref, force=True)
        if self._started:
            self._ray.shutdown()
        self._refs.clear()


def check_reachable(address: str | None) -> None:
    """ConnectionError if nothing listens at a ``HOST:PORT`` address: Ray itself would retry
    for minutes. Other addresses (``auto``, ``ray://...``, None) are Ray's to try."""
    text = address or ""
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or "://" in text:
        return
    try:
        socket.create_connection((host, int(port)), timeout=10).close()
    except OSError as error:
        raise ConnectionError(error.strerror or str(error)) from None


def _original_error(future: concurrent.futures.Future[T], ray: Any) -> concurrent.futures.Future[T]:
    """``future`` with a task's own exception instead of Ray's wrapper of it (whose text
    holds the remote traceback); Ray's own failures (a node lost) as `ExecutorError`."""
    plain: concurrent.futures.Future[T] = concurrent.futures.Future()

    def copy(done: concurrent.futures.Future[T]) -> None:
        error = done.exception()
        if error is None:
            plain.set_result(done.result())
        elif isinstance(error, ray.exceptions.RayTaskError) and error.cause is not None:
            plain.set_exception(error.cause)
        elif isinstance(error, ray.exceptions.RayError):
            plain.set_exception(ExecutorError(f"Ray: {error}"))
        else:
            plain.set_exception(error)

    future.add_done_callback(copy)
    return plain


@contextmanager
def open_executor(
    name: str, jobs: int = 1, address: str | None = None
) -> Iterator[Executor | None]:
    """The executor ``name`` (`EXECUTORS`): ``local`` is a `LocalPool` of ``jobs`` workers,
    or None for one job (the caller runs the calls itself, one after another); ``ray`` a
    `RayExecutor` on the cluster at ``address``."""
    if name == "ray":
        with RayExecutor(address) as executor:
            yield executor
    elif name == "local":
        if jobs == 1:
            yield None
        else:
            with local_pool(jobs) as pool:
                yield pool
    else:
        raise ValueError(f"unknown executor {name!r}; choose {', '.join(EXECUTORS)}")

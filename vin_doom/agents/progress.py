"""What training reports: ``progress.csv``, TensorBoard scalars, a rich progress bar, and
the log messages on the console.

One row per update (`CSV_FIELDS`): counts, throughput, the statistics of the last
`RECENT_EPISODES` episodes and the update's losses. Every ``log_every``-th row (and the last)
goes to ``progress.csv`` and TensorBoard; every row moves the bar. PPO's own statistics
(`PPO_COLUMNS`) are the last columns, empty in an A2C run's rows and in files older than
them: readers take columns by name, so every file reads alike.

One run writes to a run folder at a time: `run_folder` holds its lock (`LOCK_NAME`) while
the log is open, and ``vin train`` from before anything is written, so a second run on the
same folder is refused before it touches a file. A write that fails (a full disk, a
read-only folder) is an OSError naming the file (`naming`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import logging
import math
import os
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from vin_doom.agents.config import AUX_WEIGHTS, A2CConfig
from vin_doom.files import locked, write_atomic

PROGRESS_NAME = "progress.csv"
#: The lock file of a run folder (`run_folder`).
LOCK_NAME = ".lock"
#: Episodes in the window behind the logged return, success rate and SPL.
RECENT_EPISODES = 100
#: The columns only a PPO update fills (`vin_doom.agents.ppo.learn`): the last ones.
PPO_COLUMNS = ("approx_kl", "clipfrac")
#: The auxiliary losses (`vin_doom.agents.auxiliary`), unweighted; empty in a run without.
AUX_COLUMNS = tuple(f"{target}_loss" for target in AUX_WEIGHTS)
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
    *PPO_COLUMNS,
    *AUX_COLUMNS,
    "restarts",  # engines and env workers started again after a crash, this process
    "allreduce_s",  # distributed: rank 0's seconds in gradient all-reduces this update
    "start_share",  # curriculum: the share of the start cells, those nearest the goal
)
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
    "approx_kl": "losses/approx_kl",
    "clipfrac": "losses/clipfrac",
    **{column: f"losses/{column}" for column in AUX_COLUMNS},
    "restarts": "charts/restarts",
    "allreduce_s": "perf/allreduce_seconds",
    "start_share": "charts/start_share",
}
#: The logger whose messages `log_to_console` shows: this package's.
PACKAGE_LOGGER = "vin_doom"


# -- the run folder -----------------------------------------------------------------------

#: The run folders this process holds (`run_folder`), with how many holds each.
_HELD: dict[str, int] = {}


@contextlib.contextmanager
def run_folder(run_dir: Path) -> Iterator[Path]:
    """Hold ``run_dir`` (made if missing) for this process's run: its `LOCK_NAME` locked,
    or `vin_doom.files.LockedError` naming the process that holds it. Holding it again in
    the same process is a no-op (``vin train`` holds it, then the log it opens). A folder
    that holds nothing else when the outermost hold ends (the run failed before writing)
    loses the lock file, and is removed if this made it."""
    run_dir = Path(run_dir)
    key = os.path.realpath(run_dir)
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield run_dir
        finally:
            _HELD[key] -= 1
        return
    made = not run_dir.exists()
    with naming(run_dir):
        run_dir.mkdir(parents=True, exist_ok=True)
    lock = run_dir / LOCK_NAME
    with locked(lock):
        _HELD[key] = 1
        try:
            yield run_dir
        finally:
            del _HELD[key]
            if [p.name for p in run_dir.iterdir()] == [LOCK_NAME]:
                lock.unlink(missing_ok=True)
                if made:
                    with contextlib.suppress(OSError):  # another run's lock file came in
                        run_dir.rmdir()


@contextlib.contextmanager
def naming(path: Path) -> Iterator[None]:
    """An OSError inside names ``path``: a failed write names no file, and a failed
    temporary file (`vin_doom.files.atomic_path`) one the user never asked for."""
    try:
        yield
    except OSError as error:
        if error.errno is None:
            raise
        raise OSError(error.errno, error.strerror, str(path)) from error


# -- episodes -----------------------------------------------------------------------------


def finished_episodes(infos: dict[str, Any], done: np.ndarray) -> Iterator[list[float]]:
    """``[return, length, success, spl]`` of each env whose episode ended at this step."""
    episode = infos.get("episode", {})
    for i in np.flatnonzero(done):
        if not infos.get("_episode", np.zeros(len(done), bool))[i]:
            continue
        success = float(infos["success"][i]) if "success" in infos else float("nan")
        spl = float(infos["spl"][i]) if infos.get("_spl", np.zeros(len(done), bool))[i] else 0.0
        yield [float(episode["r"][i]), float(episode["l"][i]), success, spl]


def episode_stats(recent: deque[list[float]]) -> dict[str, float]:
    """Mean return, length, success rate and SPL of the ``recent`` episodes (NaN if none)."""
    names = ("episodic_return", "episodic_length", "success_rate", "spl")
    if not recent:
        return dict.fromkeys(names, float("nan"))
    means = np.asarray(recent, dtype=float).mean(axis=0)
    return {name: float(mean) for name, mean in zip(names, means)}


# -- progress.csv -------------------------------------------------------------------------


def _csv_writer(file: Any) -> csv.DictWriter:
    return csv.DictWriter(file, CSV_FIELDS, restval="", extrasaction="ignore", lineterminator="\n")


def prepare_progress_csv(path: Path, keep_until: int | None) -> None:
    """Start the CSV with its header, or (resuming) drop rows after the checkpoint's update."""
    rows: list[dict[str, str]] = []
    if keep_until is not None and path.exists():
        with path.open(newline="") as file:
            rows = [r for r in csv.DictReader(file) if int(float(r["update"])) <= keep_until]
    text = io.StringIO()
    writer = _csv_writer(text)
    writer.writeheader()
    writer.writerows(rows)
    with naming(path):
        write_atomic(path, text.getvalue())


def append_row(path: Path, row: dict[str, float]) -> None:
    """Append one row to the CSV that `prepare_progress_csv` started."""
    with naming(path), path.open("a", newline="") as file:
        _csv_writer(file).writerow(row)


# -- TensorBoard --------------------------------------------------------------------------


def open_tensorboard(run_dir: Path, config: A2CConfig) -> Any:
    """A ``SummaryWriter`` in ``run_dir`` with the hyperparameters as a text table."""
    from torch.utils.tensorboard import SummaryWriter  # imports tensorboard: only when training

    writer = SummaryWriter(str(run_dir))
    table = "\n".join(f"|{k}|{v}|" for k, v in config.as_dict().items())
    writer.add_text("hyperparameters", f"|param|value|\n|-|-|\n{table}")
    return writer


def events_file(writer: Any) -> Path:
    """The event file a ``SummaryWriter`` writes (its folder if the writer hides it)."""
    event_writer = getattr(getattr(writer, "file_writer", None), "event_writer", None)
    return Path(getattr(event_writer, "_file_name", writer.log_dir))


@contextlib.contextmanager
def quiet_writer_threads() -> Iterator[None]:
    """Inside, an OSError in TensorBoard's writer thread (a full disk) prints no traceback:
    the writer raises it again in the main thread at its next write or at ``close``,
    where it becomes one error line."""
    previous = threading.excepthook

    def hook(args: Any) -> None:
        if not (
            isinstance(args.exc_value, OSError)
            and type(args.thread).__module__.startswith("tensorboard")
        ):
            previous(args)

    threading.excepthook = hook
    try:
        yield
    finally:
        threading.excepthook = previous


def log_tensorboard(writer: Any, row: dict[str, float]) -> None:
    """The row's `TB_TAGS` scalars (NaN and missing ones left out), at its agent step."""
    for column, tag in TB_TAGS.items():
        value = row.get(column, math.nan)
        if not math.isnan(value):
            writer.add_scalar(tag, value, int(row["agent_steps"]))


# -- console ------------------------------------------------------------------------------


class ConsoleHandler(logging.StreamHandler):  # type: ignore[type-arg]
    """Each message one line on ``sys.stderr`` as it is at the time: never wrapped (rich
    would wrap at 80 columns into a pipe), and above a live progress bar, which redirects
    ``sys.stderr`` to print there. A warning starts ``warning:``, an error ``error:``."""

    def __init__(self) -> None:
        super().__init__()
        self.setFormatter(logging.Formatter("%(message)s"))

    @property
    def stream(self) -> Any:  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, value: Any) -> None:
        pass  # always the current sys.stderr

    def format(self, record: logging.LogRecord) -> str:
        text = " ".join(super().format(record).split("\n"))
        if record.levelno >= logging.ERROR:
            return f"error: {text}"
        return f"warning: {text}" if record.levelno >= logging.WARNING else text


def log_to_console() -> None:
    """Show this package's INFO messages on stderr, a line each (once per process)."""
    logger = logging.getLogger(PACKAGE_LOGGER)
    if any(isinstance(h, ConsoleHandler) for h in logger.handlers):
        return
    logger.addHandler(ConsoleHandler())
    if logger.level == logging.NOTSET:
        logger.setLevel(logging.INFO)


@contextlib.contextmanager
def progress_bar(
    enabled: bool, config: A2CConfig, start_update: int
) -> Iterator[Callable[[dict[str, float]], None]]:
    """A rich bar in game frames with frames/s, episode return and success rate; yields the
    function that shows a row (a no-op when not ``enabled``)."""
    if not enabled:
        yield lambda row: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(f"[bold]{config.model}[/bold] {config.algo} {config.scene}"),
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


class ProgressLog:
    """Where the rows of a run go: `prepare_progress_csv` on opening, then `write` per update.

    ``keep_until``: the update a resumed run continues from (its later rows are dropped), or
    None for a new run. Opening holds the run folder (`run_folder`) before it writes there;
    `close` stops the bar and the TensorBoard writer and lets the folder go.
    """

    def __init__(
        self, config: A2CConfig, start_update: int, *, keep_until: int | None, bar: bool
    ) -> None:
        self.path = config.run_dir / PROGRESS_NAME
        self._config = config
        with contextlib.ExitStack() as stack:  # what opened is closed if the rest fails
            stack.enter_context(run_folder(config.run_dir))  # first: refused, nothing written
            prepare_progress_csv(self.path, keep_until)
            stack.enter_context(quiet_writer_threads())
            with naming(config.run_dir):
                writer = open_tensorboard(config.run_dir, config)
            self._writer, self._events = writer, events_file(writer)
            stack.callback(self._close_writer)
            self._show = stack.enter_context(progress_bar(bar, config, start_update))
            self._stack = stack.pop_all()

    def write(self, row: dict[str, float]) -> None:
        """Show ``row``; to the CSV and TensorBoard every ``log_every`` updates and at the end."""
        update = int(row["update"])
        if update % self._config.log_every == 0 or update == self._config.num_updates:
            append_row(self.path, row)
            with naming(self._events):
                log_tensorboard(self._writer, row)
        self._show(row)

    def _close_writer(self) -> None:
        with naming(self._events):
            self._writer.close()

    def close(self) -> None:
        """Stop the bar, close TensorBoard's writer and let go of the run folder."""
        self._stack.close()

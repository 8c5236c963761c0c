"""What the commands share: the console, the one-line error, the checks of output locations,
option types and a progress bar.

Nothing here imports torch or ViZDoom: ``vin --help`` imports every command module.
"""

from __future__ import annotations

import contextlib
import multiprocessing.forkserver
import os
import re
import signal
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from vin_doom.signals import Terminated, stop_word

#: stderr: what a command says about its work; stdout holds its results. Every message is
#: one physical line whatever the terminal's width (``grep '^error:'`` sees it whole): rich
#: wraps at 80 columns when stderr is not a terminal.
console = Console(stderr=True, soft_wrap=True)

UnitsPerM = Annotated[
    float, typer.Option(help="Map units per metre for image plans.", min=8.0, max=512.0)
]
PxPerM = Annotated[
    float | None,
    typer.Option(help="Image pixels per metre; estimated from wall thickness when omitted."),
]
#: A temporary file of `vin_doom.files.atomic_path`: ``.<target name>.<random>.part``.
TEMPORARY = re.compile(r"\.(?P<target>.+)\.[^.]+\.part")


def one_line(text: str) -> str:
    """``text`` with its line breaks (and the blanks around them) made single spaces."""
    return re.sub(r"\s*[\r\n]+\s*", " ", str(text).strip())


def say(message: str) -> None:
    """One message on stderr, one line, printed as given (no highlighting, no markup read
    into it)."""
    console.print(escape(one_line(message)), highlight=False)


def fail(message: str) -> NoReturn:
    """One ``error:`` line however long (no wrapping, no markup read into it), exit 1."""
    console.print(f"[red]error:[/red] {escape(one_line(message))}", highlight=False)
    raise typer.Exit(1)


def named_path(error: OSError) -> Path | None:
    """The path an OSError is about, as the user knows it: a temporary file of
    `vin_doom.files.atomic_path` (``.<name>.<random>.part``) as its target; None when the
    error names none (a failed write) or carries a message of its own instead of a reason."""
    named = error.filename2 if error.filename2 is not None else error.filename
    if named is None or not error.strerror:
        return None
    path = Path(os.fsdecode(named))
    temporary = TEMPORARY.fullmatch(path.name)
    return path.with_name(temporary["target"]) if temporary else path


def os_error_text(error: OSError, outputs: Mapping[str, Path | None] | None = None) -> str:
    """``<path>: <reason>`` for an OSError that names a path (`named_path`), with
    ``--option`` before it where it is one of ``outputs``; the reason without
    ``[Errno n]``. An error naming none: its reason (or message) alone."""
    path, reason = named_path(error), error.strerror or str(error)
    if path is None:
        return reason
    for option, output in (outputs or {}).items():
        if output is not None and os.path.abspath(output) == os.path.abspath(path):
            return f"{option} {output}: {reason}"
    return f"{path}: {reason}"


@contextlib.contextmanager
def one_line_errors(
    *errors: type[BaseException],
    prefix: str = "",
    outputs: Mapping[str, Path | None] | None = None,
    interrupted: Callable[[], str | None] | None = None,
) -> Iterator[None]:
    """Turn ``errors`` (and ValueError, OSError) raised inside into one ``error:`` line and
    exit code 1, Ctrl-C into exit code 130 and `Terminated` into 143 (128 + the signal),
    without a traceback.

    ``prefix`` starts the line, unless the error is an OSError naming a file: then the line
    names that file (`os_error_text`, ``outputs`` naming the options of output paths).
    ``interrupted()``, on Ctrl-C or SIGTERM, says what the command leaves behind: a line
    ``interrupted: <that>`` (or ``terminated: ...``); None, nothing (the command said it).
    """
    try:
        yield
    except typer.Exit:
        raise
    except OSError as error:  # a path it names stands for itself, without the prefix
        text = os_error_text(error, outputs)
        fail(text if named_path(error) is not None else f"{prefix}{text}")
    except (ValueError, *errors) as error:
        fail(f"{prefix}{error}")
    except KeyboardInterrupt as stop:
        what = stop_word(stop)
        detail = interrupted() if interrupted is not None else None
        if detail:
            say(f"{what}: {detail}")
        raise typer.Exit(128 + signal.SIGTERM if isinstance(stop, Terminated) else 130) from None


def output_problem(path: Path, *, folder: bool = False) -> str | None:
    """Why ``path`` cannot be written, or None: a file whose folder must exist, or
    (``folder``) a folder, made with its parents if missing."""
    path = Path(path)
    if path.exists() and folder != path.is_dir():
        return "is a file, not a folder" if folder else "is a folder, not a file"
    base = path if folder else path.parent
    existing = next(p for p in (base, *base.parents) if p.exists() or p == Path("."))
    if not existing.is_dir():
        return f"{existing} is a file, not a folder"
    if existing != base and not folder:
        return f"no folder {base}"
    if not os.access(existing, os.W_OK | os.X_OK):
        read_only = os.statvfs(existing).f_flag & os.ST_RDONLY
        why = "read-only file system" if read_only else "permission denied"
        return f"{existing} is not writable ({why})"
    return None


def check_output(option: str, path: Path | None, *, folder: bool = False) -> None:
    """Fail with one line naming ``option``, ``path`` and the reason when `output_problem`
    finds one: before the work, so that a bad output location costs a second, not a run."""
    problem = None if path is None else output_problem(path, folder=folder)
    if problem:
        fail(f"{option} {path}: {problem}")


def start_env_server() -> None:
    """Start the fork server of the env workers now (`vin_doom.envs.vector`), with what it
    preloads, SIGINT ignored in it from its first instruction: a Ctrl-C while it imports
    ViZDoom would print its traceback otherwise (it ignores SIGINT only once it serves).
    The fork server passes the disposition on to the workers, which ignore SIGINT anyway."""
    from vin_doom.envs.vector import preload_worker_modules

    preload_worker_modules()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited through exec
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, previous)


@dataclass
class ProgressBar:
    """A bar of ``total`` items on stderr (see `progress_bar`)."""

    progress: Progress
    task: int

    def advance(self, description: str) -> None:
        """One item done; ``description`` names it beside the bar."""
        self.progress.advance(self.task)
        self.progress.update(self.task, description=description)

    def warn(self, message: str) -> None:
        """A ``warning:`` line above the bar."""
        text = f"[yellow]warning:[/yellow] {escape(one_line(message))}"
        self.progress.console.print(text, highlight=False, soft_wrap=True)

    def error(self, message: str) -> None:
        """An ``error:`` line above the bar (the work goes on)."""
        text = f"[red]error:[/red] {escape(one_line(message))}"
        self.progress.console.print(text, highlight=False, soft_wrap=True)


@contextlib.contextmanager
def progress_bar(label: str, total: int) -> Iterator[ProgressBar]:
    """A transient bar: ``label``, the bar, done/total, time elapsed and the last item."""
    with Progress(
        TextColumn(f"[bold]{escape(label)}[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.description}"),
        console=console,
        transient=True,
    ) as progress:
        yield ProgressBar(progress, progress.add_task("", total=total))

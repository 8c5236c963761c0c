"""What the commands share: the console, the one-line error, option types and a progress bar.

Nothing here imports torch or ViZDoom: ``vin --help`` imports every command module.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

#: stderr: what a command says about its work; stdout holds its results.
console = Console(stderr=True)

UnitsPerM = Annotated[
    float, typer.Option(help="Map units per metre for image plans.", min=8.0, max=512.0)
]
PxPerM = Annotated[
    float | None,
    typer.Option(help="Image pixels per metre; estimated from wall thickness when omitted."),
]


def say(message: str) -> None:
    """One message on stderr, printed as given (no highlighting, no markup read into it)."""
    console.print(escape(message), highlight=False)


def fail(message: str) -> NoReturn:
    """One ``error:`` line however long (no wrapping, no markup read into it), exit 1."""
    console.print(f"[red]error:[/red] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(1)


class Terminated(KeyboardInterrupt):
    """SIGTERM, inside `terminate_as_interrupt`: a KeyboardInterrupt, so that what saves and
    cleans up on Ctrl-C does so on a scheduler's stop too (Slurm, Kubernetes, systemd)."""


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Inside, SIGTERM raises `Terminated` in the main thread (exit code 143 through
    `one_line_errors`)."""

    def interrupt(number: int, frame: object) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def one_line_errors(*errors: type[BaseException], prefix: str = "") -> Iterator[None]:
    """Turn ``errors`` (and ValueError, FileNotFoundError) raised inside into one ``error:``
    line and exit code 1, Ctrl-C into exit code 130 and `Terminated` into 143 (128 + the
    signal), without a traceback."""
    try:
        yield
    except (ValueError, FileNotFoundError, *errors) as error:
        fail(f"{prefix}{error}")
    except Terminated:
        raise typer.Exit(128 + signal.SIGTERM) from None
    except KeyboardInterrupt:
        raise typer.Exit(130) from None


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
        self.progress.console.print(f"[yellow]warning:[/yellow] {escape(message)}", highlight=False)

    def error(self, message: str) -> None:
        """An ``error:`` line above the bar (the work goes on)."""
        self.progress.console.print(f"[red]error:[/red] {escape(message)}", highlight=False)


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

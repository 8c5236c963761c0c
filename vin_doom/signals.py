"""A scheduler's stop met as Ctrl-C is: SIGTERM raises `Terminated`, a KeyboardInterrupt, so
that what checkpoints and cleans up on Ctrl-C does so on SIGTERM too (Slurm, Kubernetes and
systemd stop jobs with it), and what reports the stop can tell the two apart."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator


class Terminated(KeyboardInterrupt):
    """SIGTERM, where `raise_terminated` handles it."""


def raise_terminated(number: int, frame: object) -> None:
    """A SIGTERM handler: raise `Terminated` in the main thread."""
    raise Terminated


def stop_word(stop: BaseException) -> str:
    """How a log line names the stop: ``terminated`` (SIGTERM) or ``interrupted``."""
    return "terminated" if isinstance(stop, Terminated) else "interrupted"


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Inside, SIGTERM raises `Terminated`; the handler before is put back after."""
    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)

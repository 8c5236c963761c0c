"""Starting ViZDoom so that it leaves nothing behind.

The engine writes ``_vizdoom.ini`` and a ``_vizdoom/`` folder into the current
working directory of the process that calls ``init()``. `Engine` points the ini
at a private scratch folder and runs ``init()`` from inside it, then removes
the folder on `close`. ``init()`` is serialised: changing directory is
process-wide, and many engines starting at once is also where ViZDoom is most
fragile.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import vizdoom as vzd

_INIT_LOCK = threading.Lock()


@contextlib.contextmanager
def _working_directory(path: str) -> Iterator[None]:
    previous = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(previous)


class Engine:
    """A running `vizdoom.DoomGame` loaded from a scenario ``.cfg``.

    ``configure`` may change the game (resolution, buffers, args) before init.
    Use as a context manager or call `close`.
    """

    def __init__(
        self,
        config: Path,
        *,
        configure: Callable[[vzd.DoomGame], None] | None = None,
        seed: int | None = None,
    ) -> None:
        self._scratch = tempfile.mkdtemp(prefix="vin-doom-engine-")
        try:
            game = vzd.DoomGame()
            game.load_config(str(Path(config).resolve()))
            game.set_doom_config_path(os.path.join(self._scratch, "_vizdoom.ini"))
            game.set_window_visible(False)
            if configure is not None:
                configure(game)
            if seed is not None:
                game.set_seed(seed)
            with _INIT_LOCK, _working_directory(self._scratch):
                game.init()
        except BaseException:
            shutil.rmtree(self._scratch, ignore_errors=True)
            raise
        self.game = game

    def close(self) -> None:
        game = getattr(self, "game", None)
        if game is not None:
            game.close()
            self.game = None
        shutil.rmtree(self._scratch, ignore_errors=True)

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

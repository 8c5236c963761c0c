"""The navigation grid: a plan resampled to square cells in map units.

Map frame (shared by geometry, WAD, metadata and env): cell ``(row, col)`` of a
grid with ``rows`` rows covers ``x in [col*cell, (col+1)*cell]`` and
``y in [(rows-1-row)*cell, (rows-row)*cell]``: north is up, so the 3-D map is
the picture seen from above, not its mirror image.
"""

from __future__ import annotations

import numpy as np


def remove_diagonal_contacts(free: np.ndarray) -> np.ndarray:
    """Clear free cells that touch other free cells only through a corner.

    A 2x2 block ``[[F, W], [W, F]]`` would make two wall loops share a vertex
    (a zero-width passage no player fits through); dropping the free cell with
    fewer free 4-neighbours removes the pinch without opening anything new.
    """
    free = free.copy()
    while True:
        a, b = free[:-1, :-1], free[:-1, 1:]
        c, d = free[1:, :-1], free[1:, 1:]
        main = a & d & ~b & ~c  # free on the main diagonal only
        anti = b & c & ~a & ~d
        if not (main.any() or anti.any()):
            return free
        padded = np.pad(free, 1).astype(np.int8)
        degree = padded[:-2, 1:-1] + padded[2:, 1:-1] + padded[1:-1, :-2] + padded[1:-1, 2:]
        for r, c0 in zip(*np.nonzero(main)):
            if not (free[r, c0] and free[r + 1, c0 + 1]):
                continue
            pick = (r, c0) if degree[r, c0] <= degree[r + 1, c0 + 1] else (r + 1, c0 + 1)
            free[pick] = False
        for r, c0 in zip(*np.nonzero(anti)):
            if not (free[r, c0 + 1] and free[r + 1, c0]):
                continue  # an earlier fix in this pass already opened or closed it
            pick = (r, c0 + 1) if degree[r, c0 + 1] <= degree[r + 1, c0] else (r + 1, c0)
            free[pick] = False

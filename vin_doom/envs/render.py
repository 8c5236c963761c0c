"""Pictures of an episode: the player's first-person view beside the map from above.

`TopDownMap` draws a scene seen from above (floor, walls, goal ring) once and
caches it; each frame only copies that picture and adds the path walked so far
and the player. `render_frame` is what `VinEnv.render()` returns in
``render_mode="rgb_array"``. The build previews (`vin_doom.build.preview`) draw their
top view with the same class.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from vin_doom.world.geometry import Loop, wall_loops
from vin_doom.world.grid import NavGrid
from vin_doom.world.placement import GOAL_RADIUS

MARGIN = 10
BACKGROUND = (255, 255, 255)
FLOOR = (236, 214, 170)
WALL = (70, 60, 55)
GOAL = (220, 20, 20)
PATH = (40, 90, 200)
PLAYER = (0, 150, 60)
PLAYER_OUTLINE = (0, 60, 25)
TEXT = (255, 255, 255)
#: The first-person half of a frame, (width, height); the map is a square as tall.
VIEW_SIZE = (320, 240)
#: Doom caps a player's speed at 30 map units per tic (MAXMOVE): a longer jump
#: between two path points of one step is a teleport, and the line is broken there.
MAX_MOVE_PER_TIC = 30
#: Attribute of the env under which `render_frame` caches its `TopDownMap`.
_CACHE_ATTRIBUTE = "_vin_render_map"

Markers = Callable[[ImageDraw.ImageDraw, "TopDownMap"], None]


class TopDownMap:
    """A scene from above, north (+y) up, scaled to fit a ``side`` x ``side`` square.

    ``loops`` are the scene's wall loops in map units (`vin_doom.world.geometry.wall_loops`).
    `image` (floor, walls, goal) is drawn on first use and kept; `frame` adds a
    path and the player to a copy of it.
    """

    def __init__(
        self,
        grid: NavGrid,
        loops: Sequence[Loop],
        goal: tuple[float, float],
        *,
        side: int = VIEW_SIZE[1],
        margin: int = MARGIN,
    ) -> None:
        self.grid = grid
        self.loops = tuple(loops)
        self.goal = (float(goal[0]), float(goal[1]))
        self.side = side
        self.margin = margin
        self.width_units = grid.shape[1] * grid.cell
        self.height_units = grid.shape[0] * grid.cell
        self.scale = (side - 2 * margin) / max(self.width_units, self.height_units)

    def to_px(self, x: float, y: float) -> tuple[float, float]:
        """Map units to pixel coordinates of the square (y flipped: north up)."""
        return (self.margin + x * self.scale, self.margin + (self.height_units - y) * self.scale)

    def draw(self, markers: Markers | None = None) -> Image.Image:
        """A fresh picture: floor, walls, then ``markers(draw, self)``, then the goal on top."""
        grid = self.grid
        image = Image.new("RGB", (self.side, self.side), BACKGROUND)
        draw = ImageDraw.Draw(image)
        floor = Image.fromarray(np.where(grid.free[..., None], FLOOR, BACKGROUND).astype(np.uint8))
        size = (
            max(round(self.width_units * self.scale), 1),
            max(round(self.height_units * self.scale), 1),
        )
        image.paste(floor.resize(size, Image.Resampling.NEAREST), (self.margin, self.margin))
        for loop in self.loops:
            points = [self.to_px(x, y) for x, y in loop]
            draw.line([*points, points[0]], fill=WALL, width=2)
        if markers is not None:
            markers(draw, self)
        gx, gy = self.to_px(*self.goal)
        r = max(GOAL_RADIUS * self.scale, 3)
        draw.ellipse([gx - r, gy - r, gx + r, gy + r], outline=GOAL, width=2)
        draw.ellipse([gx - 3, gy - 3, gx + 3, gy + 3], fill=GOAL)
        return image

    @functools.cached_property
    def image(self) -> Image.Image:
        """The static map (floor, walls, goal), drawn once."""
        return self.draw()

    def with_goal(self, goal: tuple[float, float]) -> TopDownMap:
        """The same map with another goal (the walls are not traced again)."""
        return TopDownMap(self.grid, self.loops, goal, side=self.side, margin=self.margin)

    def frame(
        self,
        path: Sequence[tuple[float, float]],
        pose: Sequence[float] | None,
        *,
        max_jump: float | None = None,
    ) -> Image.Image:
        """The static map with ``path`` (map points) as a line and the player at
        ``pose`` = (x, y, heading in radians, counter-clockwise from east).
        Consecutive points more than ``max_jump`` apart (a teleport) are not joined."""
        image = self.image.copy()
        draw = ImageDraw.Draw(image)
        if len(path) >= 2:
            points = np.asarray(path, dtype=np.float64)
            xy = np.empty_like(points)
            xy[:, 0] = self.margin + points[:, 0] * self.scale
            xy[:, 1] = self.margin + (self.height_units - points[:, 1]) * self.scale
            breaks = []
            if max_jump is not None:
                jumps = np.hypot(*np.diff(points, axis=0).T) > max_jump
                breaks = (np.flatnonzero(jumps) + 1).tolist()
            for run in np.split(xy, breaks):
                if len(run) >= 2:
                    draw.line(run.ravel().tolist(), fill=PATH, width=2)
        if pose is not None:
            x, y = self.to_px(float(pose[0]), float(pose[1]))
            heading = float(pose[2])
            size = max(4.0, self.side / 40)

            def corner(angle: float, length: float) -> tuple[float, float]:
                return (x + length * math.cos(angle), y - length * math.sin(angle))

            spread = math.radians(140)
            draw.polygon(
                [
                    corner(heading, 1.8 * size),
                    corner(heading + spread, size),
                    corner(heading - spread, size),
                ],
                fill=PLAYER,
                outline=PLAYER_OUTLINE,
            )
        return image


def scene_map(env: Any) -> TopDownMap:
    """The env's `TopDownMap`, drawn on first use and cached on the env object.

    The goal is the env's current one (``env._goal``: the ``authors`` task draws a
    new goal each episode), else the scene's; a new goal redraws the map once.
    """
    info = env.scene.info
    goal = getattr(env, "_goal", None)
    goal = info.placement.goal if goal is None else goal
    goal = (float(goal[0]), float(goal[1]))
    cached = getattr(env, _CACHE_ATTRIBUTE, None)
    if cached is not None and cached.grid is info.grid:
        if cached.goal == goal:
            return cached
        topdown = cached.with_goal(goal)
    else:
        grid = info.grid
        topdown = TopDownMap(grid, wall_loops(grid.free, grid.cell), goal)
    setattr(env, _CACHE_ATTRIBUTE, topdown)
    return topdown


def render_frame(env: Any, view: np.ndarray | None) -> np.ndarray:
    """One (H, W, 3) uint8 picture: the first-person ``view`` scaled to `VIEW_SIZE`
    beside the map from above with the path so far and the player.

    ``view`` is the env's rgb observation, or None where there is none (the
    episode is over, or rgb is not observed): the view half is then black with a
    line of text. Reads the env's scene and its private ``_path``, ``_pose``,
    ``_goal`` and ``_success`` (VinEnv exposes no public episode state).
    """
    topdown = scene_map(env)
    success = bool(getattr(env, "_success", False))
    view_image = _view(view, "goal reached" if success else "no view")
    if view is not None and success:
        _caption(view_image, "goal reached")
    max_jump = MAX_MOVE_PER_TIC * getattr(env, "frame_skip", 1)
    top = topdown.frame(getattr(env, "_path", ()), getattr(env, "_pose", None), max_jump=max_jump)
    height = max(view_image.height, top.height)
    out = np.full((height, view_image.width + top.width, 3), BACKGROUND, np.uint8)
    vy = (height - view_image.height) // 2
    ty = (height - top.height) // 2
    out[vy : vy + view_image.height, : view_image.width] = np.asarray(view_image)
    out[ty : ty + top.height, view_image.width :] = np.asarray(top)
    return out


def _view(view: np.ndarray | None, missing: str) -> Image.Image:
    width, height = VIEW_SIZE
    if view is None:
        image = Image.new("RGB", VIEW_SIZE, (0, 0, 0))
        _caption(image, missing, centre=True)
        return image
    view = np.asarray(view, dtype=np.uint8)
    h, w = view.shape[:2]
    if (w, h) == VIEW_SIZE:
        return Image.fromarray(view)
    if width % w == 0 and height % h == 0 and width // w == height // h:
        k = width // w  # integer upscale: nearest neighbour, the cheapest
        return Image.fromarray(np.repeat(np.repeat(view, k, axis=0), k, axis=1))
    return Image.fromarray(view).resize(VIEW_SIZE, Image.Resampling.BILINEAR)


@functools.lru_cache(maxsize=1)
def _font() -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=18)


def _caption(image: Image.Image, text: str, *, centre: bool = False) -> None:
    draw = ImageDraw.Draw(image)
    font = _font()
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    x = (image.width - (right - left)) / 2
    y = (image.height - (bottom - top)) / 2 if centre else 8
    if not centre:
        draw.rectangle([0, 0, image.width, y + bottom + 6], fill=(0, 0, 0))
    draw.text((x - left, y - top), text, fill=TEXT, font=font)

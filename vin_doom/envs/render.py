"""Pictures of an episode: the player's first-person view beside the map from above.

`TopDownMap` draws a scene seen from above (floor, walls, goal ring) once and
caches it; each frame only copies that picture and adds the path walked so far
and the player. `render_frame` is what `VinEnv.render()` returns in
``render_mode="rgb_array"``. The build previews (`vin_doom.build.preview`) draw their
top view with the same class.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from vin_doom.world.geometry import wall_loops
from vin_doom.world.topdown import BACKGROUND, SIDE, TopDownMap

TEXT = (255, 255, 255)
#: The first-person half of a frame, (width, height): as tall as the map beside it.
VIEW_SIZE = (320, SIDE)
#: Doom caps a player's speed at 30 map units per tic (MAXMOVE): a longer jump
#: between two path points of one step is a teleport, and the line is broken there.
MAX_MOVE_PER_TIC = 30
#: Attribute of the env under which `render_frame` caches its `TopDownMap`.
_CACHE_ATTRIBUTE = "_vin_render_map"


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

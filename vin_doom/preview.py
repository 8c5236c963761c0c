"""A scene's preview picture: the map from above beside the player's first view.

The top-down half is drawn from the scene's own geometry (walls, goal ring,
starts and their headings, the spawn); the first-person half is rendered by
ViZDoom from the single-player spawn, which faces the goal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from vin_doom.geometry import Loop
from vin_doom.grid import NavGrid
from vin_doom.placement import GOAL_RADIUS, Placement

TOP_VIEW_SIDE = 400
MARGIN = 10
BACKGROUND = (255, 255, 255)
FLOOR = (236, 214, 170)
WALL = (70, 60, 55)
GOAL = (220, 20, 20)
START = (40, 90, 200)
SPAWN = (0, 150, 60)
TITLE_HEIGHT = 22


def top_view(grid: NavGrid, loops: Sequence[Loop], placement: Placement) -> Image.Image:
    """The map seen from above, north up, scaled to fit `TOP_VIEW_SIDE` pixels."""
    width_units, height_units = grid.shape[1] * grid.cell, grid.shape[0] * grid.cell
    scale = (TOP_VIEW_SIDE - 2 * MARGIN) / max(width_units, height_units)
    image = Image.new("RGB", (TOP_VIEW_SIDE, TOP_VIEW_SIDE), BACKGROUND)
    draw = ImageDraw.Draw(image)

    def to_px(x: float, y: float) -> tuple[float, float]:
        return (MARGIN + x * scale, MARGIN + (height_units - y) * scale)

    floor = Image.fromarray(np.where(grid.free[..., None], FLOOR, BACKGROUND).astype(np.uint8))
    size = (max(round(width_units * scale), 1), max(round(height_units * scale), 1))
    image.paste(floor.resize(size, Image.Resampling.NEAREST), (MARGIN, MARGIN))
    for loop in loops:
        points = [to_px(x, y) for x, y in loop]
        draw.line([*points, points[0]], fill=WALL, width=2)
    for start in placement.starts:
        _arrow(draw, to_px(start.x, start.y), start.angle, START, 3)
    spawn = placement.spawn
    _arrow(draw, to_px(spawn.x, spawn.y), spawn.angle, SPAWN, 5)
    gx, gy = to_px(*placement.goal)
    r = max(GOAL_RADIUS * scale, 3)
    draw.ellipse([gx - r, gy - r, gx + r, gy + r], outline=GOAL, width=2)
    draw.ellipse([gx - 3, gy - 3, gx + 3, gy + 3], fill=GOAL)
    return image


def _arrow(draw: ImageDraw.ImageDraw, at: tuple[float, float], angle: int, colour, size: float):
    x, y = at
    a = math.radians(angle)
    tip = (x + 2.5 * size * math.cos(a), y - 2.5 * size * math.sin(a))
    draw.line([at, tip], fill=colour, width=2)
    draw.ellipse([x - size / 2, y - size / 2, x + size / 2, y + size / 2], fill=colour)


def first_person_view(config: Path) -> Image.Image:
    """What the player sees at the single-player spawn (no deathmatch: fixed start)."""
    import vizdoom as vzd

    from vin_doom.engine import Engine

    def configure(game: vzd.DoomGame) -> None:
        game.clear_game_args()
        game.set_screen_resolution(vzd.ScreenResolution.RES_400X300)
        game.set_screen_format(vzd.ScreenFormat.RGB24)
        game.set_depth_buffer_enabled(False)
        game.set_labels_buffer_enabled(False)

    with Engine(config, configure=configure, seed=0) as engine:
        engine.game.new_episode()
        frame = engine.game.get_state().screen_buffer
    return Image.fromarray(np.ascontiguousarray(frame))


def compose_preview(title: str, top: Image.Image, view: Image.Image | None) -> Image.Image:
    """Top view and first-person view side by side under a title line."""
    width = top.width + (view.width if view is not None else 0)
    height = TITLE_HEIGHT + max(top.height, view.height if view is not None else 0)
    canvas = Image.new("RGB", (width, height), BACKGROUND)
    canvas.paste(top, (0, TITLE_HEIGHT))
    if view is not None:
        canvas.paste(view, (top.width, TITLE_HEIGHT + (top.height - view.height) // 2))
    draw = ImageDraw.Draw(canvas)
    draw.text((MARGIN, 4), title, fill=(0, 0, 0), font=ImageFont.load_default(size=14))
    return canvas

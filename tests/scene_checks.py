"""Checks shared by the shipped-scene and reference-grid tests: run a built scene."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vin_doom.doom.engine import Engine
from vin_doom.doom.scenario import MAP_EXIT_REWARD, read_scene_info
from vin_doom.world.oracle import GeodesicOracle

FRAME_SKIP = 4
MAX_STEPS = 525  # the 2100-tic timeout at frame skip 4
GOAL_THING = "TallRedColumn"


def oracle_episodes(folder: Path, scene: str, episodes: int, seed: int = 0) -> list[str]:
    """Drive the geodesic oracle from random deathmatch starts; return failures."""
    info = read_scene_info(folder / f"{scene}.json")
    oracle = GeodesicOracle(info.grid, info.placement.goal)
    buttons = np.eye(3, dtype=int).tolist()
    failures = []
    with Engine(folder / f"{scene}.cfg", seed=seed) as engine:
        game = engine.game
        for episode in range(episodes):
            game.new_episode()
            x, y = game.get_state().game_variables[:2]
            start, total, steps, saw_goal = (round(x), round(y)), 0.0, 0, False
            while not game.is_episode_finished() and steps < MAX_STEPS:
                state = game.get_state()
                x, y, _, angle = state.game_variables[:4]
                saw_goal |= any(label.object_name == GOAL_THING for label in state.labels)
                total += game.make_action(buttons[oracle.act(x, y, angle)], FRAME_SKIP)
                steps += 1
            if game.is_episode_timeout_reached() or total < MAP_EXIT_REWARD - 1:
                failures.append(f"{scene} episode {episode}: from {start}, reward {total:.3f}")
            elif not saw_goal:  # it walked up to the pillar: the labels buffer must show it
                failures.append(f"{scene} episode {episode}: goal never in the labels buffer")
    return failures


def _episodes_job(args: tuple[Path, str, int, int]) -> list[str]:
    return oracle_episodes(*args)


def oracle_episodes_everywhere(
    folder: Path, scenes: list[str], episodes: int, seed: int = 0
) -> list[str]:
    """`oracle_episodes` for many scenes, on every core; returns all failures."""
    import os
    from concurrent.futures import ProcessPoolExecutor

    work = [(folder, scene, episodes, seed) for scene in scenes]
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        return [failure for failures in pool.map(_episodes_job, work) for failure in failures]

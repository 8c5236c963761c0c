"""Built scenarios in the real engine: stock ViZDoom loads them and the task works."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
import pytest

from vin_doom.build.scenes import build_scene
from vin_doom.doom.engine import Engine
from vin_doom.doom.scenario import EPISODE_TIMEOUT_TICS, MAP_EXIT_REWARD, read_scene_info
from vin_doom.world.oracle import GeodesicOracle

if TYPE_CHECKING:  # imported in the tests: collecting them must not need ViZDoom
    import vizdoom as vzd

pytestmark = pytest.mark.engine

TWO_ROOMS = """\
XXXXXXXXXXXXX
X     X     X
X     X     X
X           X
X     X     X
X     X     X
XXXXXXXXXXXXX
"""
FRAME_SKIP = 4


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    plan = folder / "tworooms.txt"
    plan.write_text(TWO_ROOMS)
    result = build_scene(plan, folder / "wads")
    assert result.ok, result.error
    return folder / "wads", read_scene_info(folder / "wads" / "tworooms.json")


def run_oracle(game: vzd.DoomGame, oracle: GeodesicOracle, max_steps: int = 600):
    """One episode driven by the oracle; returns (total reward, steps, start position)."""
    buttons = np.eye(3, dtype=int).tolist()
    x, y, _, angle = game.get_state().game_variables[:4]
    start = (x, y)
    total, steps = 0.0, 0
    while not game.is_episode_finished() and steps < max_steps:
        x, y, _, angle = game.get_state().game_variables[:4]
        total += game.make_action(buttons[oracle.act(x, y, angle)], FRAME_SKIP)
        steps += 1
    return total, steps, start


def test_stock_vizdoom_runs_the_cfg(scene, tmp_path, monkeypatch):
    """No vin_doom code: DoomGame().load_config() and play."""
    import vizdoom as vzd

    folder, info = scene
    monkeypatch.chdir(tmp_path)  # stock ViZDoom writes _vizdoom.ini here; keep it in tmp
    game = vzd.DoomGame()
    game.load_config(str(folder / "tworooms.cfg"))
    game.set_seed(7)
    game.init()
    try:
        assert game.get_available_buttons() == [
            vzd.Button.MOVE_FORWARD,
            vzd.Button.TURN_LEFT,
            vzd.Button.TURN_RIGHT,
        ]
        assert game.is_depth_buffer_enabled() and game.is_labels_buffer_enabled()
        assert game.get_episode_timeout() == EPISODE_TIMEOUT_TICS
        starts = {(s.x, s.y) for s in info.placement.starts}
        seen = set()
        for _ in range(8):
            game.new_episode()
            state = game.get_state()
            assert state.depth_buffer is not None and state.labels_buffer is not None
            x, y = state.game_variables[:2]
            assert (round(x), round(y)) in starts  # a deathmatch start of the map
            seen.add((round(x), round(y)))
        assert len(seen) >= 3, "random starts: 8 episodes should not all start in one place"
    finally:
        game.close()


def test_goal_is_in_the_labels_buffer_when_in_view(scene, in_tmp_cwd):
    folder, info = scene

    def single_player(game: vzd.DoomGame) -> None:
        game.clear_game_args()  # spawn at the player-1 start, which faces the goal

    with Engine(folder / "tworooms.cfg", configure=single_player) as engine:
        engine.game.new_episode()
        state = engine.game.get_state()
        x, y = state.game_variables[:2]
        assert (round(x), round(y)) == (info.placement.spawn.x, info.placement.spawn.y)
        goal_labels = [label for label in state.labels if label.object_name == "TallRedColumn"]
        assert len(goal_labels) == 1
        assert (state.labels_buffer == goal_labels[0].value).sum() > 10
        # The pillar stands where the metadata says.
        assert goal_labels[0].object_position_x == pytest.approx(info.placement.goal[0], abs=1)
        assert goal_labels[0].object_position_y == pytest.approx(info.placement.goal[1], abs=1)
        # Turned away, it is out of view and out of the labels.
        for _ in range(12):
            engine.game.make_action([0, 1, 0], FRAME_SKIP)
        names = [label.object_name for label in engine.game.get_state().labels]
        assert "TallRedColumn" not in names


def test_oracle_reaches_goal_and_episode_ends_with_reward(scene, in_tmp_cwd):
    folder, info = scene
    oracle = GeodesicOracle(info.grid, info.placement.goal)
    with Engine(folder / "tworooms.cfg", seed=3) as engine:
        for _ in range(5):
            engine.game.new_episode()
            reward, steps, start = run_oracle(engine.game, oracle)
            assert engine.game.is_episode_finished(), f"stuck after {steps} steps from {start}"
            assert not engine.game.is_episode_timeout_reached()
            assert MAP_EXIT_REWARD - 1 < reward <= MAP_EXIT_REWARD


def test_timeout_ends_the_episode_with_living_penalty(scene, in_tmp_cwd):
    folder, _ = scene

    def short_timeout(game: vzd.DoomGame) -> None:
        game.set_episode_timeout(200)

    with Engine(folder / "tworooms.cfg", configure=short_timeout) as engine:
        engine.game.new_episode()
        total = 0.0
        while not engine.game.is_episode_finished():
            total += engine.game.make_action([0, 1, 0], FRAME_SKIP)
        assert engine.game.is_episode_timeout_reached()
        assert total == pytest.approx(-0.0001 * 200, rel=0.05)


def test_engine_leaves_no_files_and_no_process(scene, in_tmp_cwd):
    folder, _ = scene
    engine = Engine(folder / "tworooms.cfg")
    engine.game.new_episode()
    engine.close()
    assert not any(p.name.startswith("_vizdoom") for p in in_tmp_cwd.iterdir())
    assert os.listdir(in_tmp_cwd) == []

"""Episode pictures (`vin_doom.envs.render`) and recording them (`vin_doom.envs.play`,
`vin play`)."""

from __future__ import annotations

import dataclasses
import importlib.util
import itertools
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import vin
from PIL import Image, ImageSequence

from vin_doom.build.preview import TITLE_HEIGHT, TOP_VIEW_SIDE, top_view
from vin_doom.doom.scenario import read_scene_info
from vin_doom.envs import render
from vin_doom.envs.env import VinEnv
from vin_doom.envs.episode import Episode
from vin_doom.envs.play import OracleAgent, RandomAgent, record_episodes, save_animation
from vin_doom.envs.render import VIEW_SIZE, EpisodeRenderer, render_frame, scene_map
from vin_doom.world.geometry import wall_loops
from vin_doom.world.placement import START_CLEARANCE
from vin_doom.world.topdown import PATH, PLAYER

WADS = Path(__file__).resolve().parents[1] / "wads"
FRAME_SHAPE = (VIEW_SIZE[1], VIEW_SIZE[0] + VIEW_SIZE[1], 3)


def _env(**kwargs) -> VinEnv:
    """An env whose engine is never started: enough for drawing."""
    return VinEnv("1bed", wads_dir=WADS, render_mode="rgb_array", **kwargs)


def _roomy_cells(env: VinEnv) -> np.ndarray:
    """The (row, col) cells with room for a start, in the grid's order."""
    return np.argwhere(env.scene.info.grid.box_clearance() >= START_CLEARANCE)


def _walk(env: VinEnv, n: int = 4) -> Episode:
    """The env's episode as if walked: a path of short steps (20 units) through a few
    roomy cells, the player at its end facing north."""
    grid = env.scene.info.grid
    cells = _roomy_cells(env)
    cells = cells[:: len(cells) // n][:n]
    corners = [grid.cell_centre(int(r), int(c)) for r, c in cells]
    path = [corners[0]]
    for a, b in itertools.pairwise(corners):
        k = max(math.ceil(math.dist(a, b) / 20), 1)
        path += [
            (a[0] + (b[0] - a[0]) * i / k, a[1] + (b[1] - a[1]) * i / k) for i in range(1, k + 1)
        ]
    pose = (*path[-1], math.radians(90))
    return dataclasses.replace(env.episode, path=tuple(path), pose=pose)


@pytest.fixture
def wall_loop_calls(monkeypatch) -> list[tuple]:
    """The arguments of each wall tracing `vin_doom.envs.render` does during the test."""
    calls: list[tuple] = []

    def counting_wall_loops(*args, **kwargs):
        calls.append(args)
        return wall_loops(*args, **kwargs)

    monkeypatch.setattr(render, "wall_loops", counting_wall_loops)
    return calls


def _view(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (120, 160, 3), dtype=np.uint8)


def _colour_mask(frame: np.ndarray, colour) -> np.ndarray:
    return np.all(frame == np.array(colour, np.uint8), axis=-1)


def test_render_frame_shape_dtype_and_view_half():
    env = _env()
    view = _view()
    frame = render_frame(env.scene, _walk(env), view)
    assert frame.shape == FRAME_SHAPE and frame.dtype == np.uint8
    # 160x120 is doubled with nearest neighbour into the left 320x240.
    assert np.array_equal(frame[:, : VIEW_SIZE[0]], view.repeat(2, axis=0).repeat(2, axis=1))


def test_render_frame_is_deterministic():
    first, second = _env(), _env()
    assert np.array_equal(
        render_frame(first.scene, _walk(first), _view()),
        render_frame(second.scene, _walk(second), _view()),
    )


def test_path_and_player_are_drawn_where_they_are():
    env = _env()
    episode = _walk(env)
    path = episode.path
    view = _view()
    walked = render_frame(env.scene, episode, view)
    episode = dataclasses.replace(episode, path=path[:1])
    unwalked = render_frame(env.scene, episode, view)
    assert not np.array_equal(walked, unwalked)
    topdown = scene_map(env.scene)
    map_half = walked[:, VIEW_SIZE[0] :]
    on_path = _colour_mask(map_half, PATH)
    assert not _colour_mask(unwalked[:, VIEW_SIZE[0] :], PATH).any()
    for (x0, y0), (x1, y1) in itertools.pairwise(path):
        # The middle of every segment is drawn in the path colour (within a pixel).
        px, py = topdown.to_px((x0 + x1) / 2, (y0 + y1) / 2)
        window = on_path[round(py) - 1 : round(py) + 2, round(px) - 1 : round(px) + 2]
        assert window.any(), f"segment {(x0, y0)} -> {(x1, y1)} not drawn at {(px, py)}"
    # The player arrow points along its heading: north (up) here, then east.
    px, py = topdown.to_px(*path[-1])
    rows, cols = np.nonzero(_colour_mask(map_half, PLAYER))
    assert rows.size and py - rows.min() > 1.5 * (rows.max() - py)  # the tip is up
    episode = dataclasses.replace(episode, pose=(*episode.pose[:2], 0.0))
    east = render_frame(env.scene, episode, view)
    rows, cols = np.nonzero(_colour_mask(east[:, VIEW_SIZE[0] :], PLAYER))
    assert cols.max() - px > 1.5 * (px - cols.min())  # the tip is to the right


def test_a_teleport_breaks_the_path():
    env = _env()
    grid = env.scene.info.grid
    (r0, c0), (r1, c1) = _roomy_cells(env)[[0, -1]]
    a, b = grid.cell_centre(int(r0), int(c0)), grid.cell_centre(int(r1), int(c1))
    assert math.dist(a, b) > render.MAX_MOVE_PER_TIC * env.frame_skip
    # One step apart, farther than a player can move: a teleport.
    episode = dataclasses.replace(env.episode, path=(a, b), pose=None)
    frame = render_frame(env.scene, episode, _view(), frame_skip=env.frame_skip)
    px, py = scene_map(env.scene).to_px((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    assert not _colour_mask(frame[:, VIEW_SIZE[0] :], PATH).any()
    # Now the jump is within reach: one line.
    frame = render_frame(env.scene, episode, _view(), frame_skip=1000)
    assert _colour_mask(frame[:, VIEW_SIZE[0] :], PATH)[
        round(py) - 1 : round(py) + 2, round(px) - 1 : round(px) + 2
    ].any()


def test_a_new_goal_redraws_the_map_without_retracing_walls():
    env = _env()
    renderer = EpisodeRenderer(env.scene)
    first = renderer.scene_map(env.episode.goal)
    goal = (env.episode.goal[0] + 100.0, env.episode.goal[1])
    second = renderer.scene_map(goal)
    assert second is not first and second.loops is first.loops and second.goal == goal
    assert not np.array_equal(np.asarray(first.image), np.asarray(second.image))
    assert renderer.scene_map(goal) is second
    assert scene_map(env.scene, goal, second) is second


def test_static_map_is_drawn_once_per_env(wall_loop_calls):
    calls = wall_loop_calls
    env = _env()
    for _ in range(3):
        env.render()
    assert len(calls) == 1
    renderer = EpisodeRenderer(env.scene)
    episode = _walk(env)
    for seed in range(3):
        renderer.frame(episode, _view(seed))
    assert len(calls) == 2
    assert renderer.scene_map() is renderer.scene_map()
    assert EpisodeRenderer(_env().scene).scene_map() is not renderer.scene_map()  # one each


def test_no_view_is_black_with_a_caption():
    env = _env()
    episode = dataclasses.replace(_walk(env), terminated=True)
    view_half = render_frame(env.scene, episode, None)[:, : VIEW_SIZE[0]]
    black = np.all(view_half == 0, axis=-1)
    assert 0.9 < black.mean() < 1.0  # black, but for the words "goal reached"


def test_top_view_reproduces_the_shipped_preview():
    """`preview.top_view` draws through `TopDownMap`: the committed preview's map half."""
    info = read_scene_info(WADS / "1bed-01.json")
    drawn = top_view(info.grid, wall_loops(info.grid.free, info.grid.cell), info.placement)
    with Image.open(WADS / "1bed-01.png") as shipped:
        box = (0, TITLE_HEIGHT, TOP_VIEW_SIDE, TITLE_HEIGHT + TOP_VIEW_SIDE)
        assert shipped.convert("RGB").crop(box).tobytes() == drawn.tobytes()


def test_save_animation_writes_a_looping_gif_atomically(tmp_path):
    frames = [np.full((8, 10, 3), 40 * i, np.uint8) for i in range(4)]
    out = save_animation(frames, tmp_path / "a.gif", fps=10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]
    with Image.open(out) as gif:
        assert gif.n_frames == 4 and gif.info["loop"] == 0 and gif.info["duration"] == 100
        assert [np.asarray(f.convert("RGB"))[0, 0, 0] for f in ImageSequence.Iterator(gif)] == [
            0,
            40,
            80,
            120,
        ]


def test_save_animation_refuses_what_it_cannot_write(tmp_path):
    frames = [np.zeros((8, 10, 3), np.uint8)]
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        save_animation(frames, tmp_path / "a.avi")
    with pytest.raises(ValueError, match="does not exist"):
        save_animation(frames, tmp_path / "missing" / "a.gif")
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(ValueError, match="imageio-ffmpeg"):
            save_animation(frames, tmp_path / "a.mp4")
    assert list(tmp_path.iterdir()) == []


def test_save_animation_writes_an_mp4_that_reads_back(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the test extra installs it")
    frames = [np.full((30, 42, 3), 20 * i, np.uint8) for i in range(6)]  # odd sizes on purpose
    path = save_animation(frames, tmp_path / "episode.mp4", fps=6)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    back = [np.frombuffer(f, np.uint8).reshape(30, 42, 3) for f in reader]
    assert meta["size"] == (42, 30) and len(back) == 6
    assert [round(float(f.mean()) / 20) for f in back] == [0, 1, 2, 3, 4, 5]  # order kept
    assert [p.name for p in tmp_path.iterdir()] == ["episode.mp4"]


@pytest.mark.engine
def test_record_episodes_with_any_callable_agent(in_tmp_cwd, wall_loop_calls):
    calls = wall_loop_calls
    env = VinEnv("1bed", wads_dir=WADS, render_mode="rgb_array")
    info = env.scene.info
    oracle = OracleAgent(info.grid, info.placement.goal)
    seen = []

    def agent(obs, info):  # what a checkpoint policy looks like to record_episodes
        seen.append(info["steps"])
        return oracle(obs, info)

    try:
        frames, stats = record_episodes(env, agent, episodes=1, seed=0)
        assert len(calls) == 1, "the env draws its scene's walls once, for every frame"
        random_frames, random_stats = record_episodes(env, RandomAgent(3, seed=0), 1, seed=0)
    finally:
        env.close()
    (episode,) = stats
    assert episode.success and 0 < episode.spl <= 1
    assert len(frames) == episode.steps + 1 == len(seen) + 1
    assert all(f.shape == FRAME_SHAPE and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[-1])
    assert len(random_frames) == random_stats[0].steps + 1
    assert len(calls) == 1, "and keeps its map from one recording to the next"


def _vin(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return vin(*args, cwd=cwd, timeout=120, env={"VIN_DOOM_WADS": str(WADS)})


@pytest.mark.engine
def test_vin_play_records_the_oracle_to_a_gif(tmp_path):
    result = _vin("play", "--scene", "1bed", "--agent", "oracle", "--out", "ep.gif", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["ep.gif"]  # no _vizdoom*, no temp file
    (line,) = result.stdout.splitlines()
    assert line.startswith("episode 0: success,") and "SPL" in line
    with Image.open(tmp_path / "ep.gif") as gif:
        assert gif.n_frames > 5 and gif.size == (FRAME_SHAPE[1], FRAME_SHAPE[0])
        assert gif.info["loop"] == 0


def test_vin_play_unknown_scene_is_one_error_line(tmp_path):
    result = _vin("play", "--scene", "nosuch", "--out", "ep.gif", cwd=tmp_path)
    assert result.returncode == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: scene 'nosuch' not found")
    assert list(tmp_path.iterdir()) == []

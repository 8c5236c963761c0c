"""The Gymnasium API of the VIN env: registration, checker, seeding, spaces, errors,
truncation, the oracle's success, wrappers, vector envs, and clean-up."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest

import vin_doom
from vin_doom.envs.env import LABEL_GOAL
from vin_doom.envs.vector import make_vector_env
from vin_doom.envs.wrappers import (
    GrayscaleFrame,
    PixelObservation,
    ResizeFrame,
    StackedColour,
    goal_pixels,
    grayscale,
    make_training_env,
    share_map,
    wrap_for_training,
)
from vin_doom.world.oracle import GeodesicOracle

IDS = [k for k in gym.registry if k.startswith("vin_doom/")]
TURN_LEFT = 1  # never moves: cannot reach the goal by chance


def vizdoom_children(pid: int | None = None) -> set[int]:
    """Live ViZDoom engine processes that are children of ``pid`` (default: this process)."""
    pid = os.getpid() if pid is None else pid
    found = set()
    listing = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    for child in map(int, listing.split()):
        if alive(child) and "vizdoom" in cmdline(child):
            found.add(child)
    return found


def cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def alive(pid: int) -> bool:
    """Exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(") ", 1)[1].split()[0] not in "ZX"
    except (OSError, IndexError):
        return False


def wait_gone(pids: set[int], timeout: float = 5.0) -> set[int]:
    deadline = time.monotonic() + timeout
    while (left := {p for p in pids if alive(p)}) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


@pytest.fixture
def make_env(in_tmp_cwd):
    """``make_env(**kwargs)`` -> a `VinEnv` on 1bed, closed after the test."""
    from vin_doom.envs.env import VinEnv

    made = []

    def factory(scene="1bed", **kwargs):
        made.append(VinEnv(scene, **kwargs))
        return made[-1]

    yield factory
    for env in made:
        env.close()


# -- registration ---------------------------------------------------------------------


def test_registered_ids():
    assert set(IDS) == {"vin_doom/VIN-v0"} | {f"vin_doom/VIN-{n}bed-v0" for n in range(1, 5)}
    assert gym.spec("vin_doom/VIN-v0").kwargs == {"scene": "1bed"}
    assert gym.spec("vin_doom/VIN-3bed-v0").kwargs == {"scene": "3bed"}
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "vin_doom.envs.env:VinEnv"
        assert spec.max_episode_steps is None  # the env truncates; no TimeLimit from make


def test_import_is_cheap():
    code = "import sys, vin_doom; assert 'vizdoom' not in sys.modules, 'vizdoom imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.engine
@pytest.mark.parametrize("env_id", IDS)
def test_make_every_id(env_id, in_tmp_cwd):
    env = gym.make(env_id)
    try:
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        # The alias resolves to its scene: 1bed -> 1bed-01.
        assert env.unwrapped.scene.name.startswith(gym.spec(env_id).kwargs["scene"])
        assert not any(isinstance(w, gym.wrappers.TimeLimit) for w in wrappers_of(env))
    finally:
        env.close()
    assert env.unwrapped.engine is None


def wrappers_of(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


# -- checker, seeding, spaces ---------------------------------------------------------


@pytest.mark.engine
def test_check_env(make_env):
    from gymnasium.utils.env_checker import check_env

    env = make_env()
    with pytest.warns(UserWarning, match="render"):  # only: render modes need a spec
        check_env(env.unwrapped)


@pytest.mark.engine
def test_reset_is_reproducible(make_env):
    env = make_env()
    first, info = env.reset(seed=3)
    again, info_again = env.reset(seed=3)
    for key in first:
        np.testing.assert_array_equal(first[key], again[key], err_msg=key)
    assert info == info_again
    poses = {tuple(np.round(env.reset(seed=s)[0]["pose"], 1)) for s in range(5)}
    assert len(poses) == 5, "different seeds should start in different places"
    # Without a seed the generator goes on: not a repeat of the last start.
    assert tuple(np.round(env.reset()[0]["pose"], 1)) not in poses


@pytest.mark.engine
def test_observation_subsets(make_env):
    env = make_env(observations=("pose",))
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"pose"} and obs["pose"].shape == (3,)
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(0)
    assert set(obs) == {"pose"}

    env = make_env(observations=("pose", "pointgoal"))
    obs, _ = env.reset(seed=0)
    goal = env.episode.goal
    for action in (1, 1, 0):  # the bearing follows the heading and the position
        (x, y, heading), (distance, bearing) = obs["pose"], obs["pointgoal"]
        assert distance == pytest.approx(math.dist((x, y), goal), rel=1e-5)
        turned = (heading + bearing - math.atan2(goal[1] - y, goal[0] - x)) % (2 * math.pi)
        assert min(turned, 2 * math.pi - turned) < 1e-4
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(action)

    env = make_env(observations=("automap", "depth"), resolution=(320, 240))
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"automap", "depth"}
    assert obs["automap"].shape == (240, 320, 3) and obs["automap"].dtype == np.uint8
    assert obs["depth"].shape == (240, 320)
    assert obs["automap"].std() > 0
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"observations": ()}, "observations"),
        ({"observations": ("rgb", "sound")}, "observations"),
        ({"resolution": (100, 100)}, "resolution"),
        ({"frame_skip": 0}, "frame_skip"),
        ({"render_mode": "human"}, "render_mode"),
        ({"task": "chess"}, "task"),
        ({"min_start_distance": 1e6}, "no start cell"),
    ],
)
def test_invalid_arguments(kwargs, message, in_tmp_cwd):
    from vin_doom.envs.env import VinEnv

    with pytest.raises(ValueError, match=message):
        VinEnv("1bed", **kwargs)


@pytest.mark.engine
def test_step_before_reset_and_invalid_actions(make_env):
    env = make_env()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for action in (3, -1, 1.5, "forward", [0]):
        with pytest.raises(ValueError, match="invalid action"):
            env.step(action)
    env.step(np.int64(2))  # numpy integers are fine


# -- episodes ---------------------------------------------------------------------------


@pytest.mark.engine
def test_truncation(make_env):
    env = make_env(max_episode_steps=5)
    _, info = env.reset(seed=0)
    assert {"distance_to_goal", "success", "path_length"} <= set(info) and "spl" not in info
    for step in range(1, 6):
        _, reward, terminated, truncated, info = env.step(TURN_LEFT)
        assert not terminated
        assert truncated == (step == 5)
        assert ("spl" in info) == (step == 5)
        assert reward == pytest.approx(4 * -0.0001)
    assert info["steps"] == 5 and info["tics"] == 20
    assert info["success"] is False and info["spl"] == 0.0
    assert info["distance_to_goal"] > 0
    assert info["path_length"] < 1.0  # turning on the spot


@pytest.mark.engine
def test_default_truncation_is_2100_tics(make_env):
    assert make_env().max_episode_steps == 525
    assert make_env(frame_skip=2).max_episode_steps == 1050


@pytest.mark.engine
def test_make_with_max_episode_steps_truncates_once(in_tmp_cwd):
    env = gym.make("vin_doom/VIN-v0", max_episode_steps=5, observations=("pose",))
    try:
        limits = [w for w in wrappers_of(env) if isinstance(w, gym.wrappers.TimeLimit)]
        assert len(limits) == 1
        env.reset(seed=0)
        flags = [env.step(TURN_LEFT)[3] for _ in range(5)]
        assert flags == [False] * 4 + [True]
    finally:
        env.close()


@pytest.mark.engine
@pytest.mark.parametrize("scene", ["1bed", "4bed"])
def test_the_goal_s_colour_marks_the_pixels_the_labels_buffer_calls_goal(make_env, scene):
    # The goal target comes from the RGB frame (goal_pixels), not the labels buffer: on the
    # frames of a walk to the goal the two must agree, pixel by pixel and as 16 x 16 maps.
    env = make_env(scene, observations=("rgb", "labels", "pose"))
    obs, _ = env.reset(seed=3)
    oracle = GeodesicOracle(env.scene.info.grid, env.scene.info.placement.goal)
    both = missed = extra = 0
    worst = 0  # the largest difference of one cell of the two maps, of 255
    for _ in range(env.max_episode_steps):
        labelled, coloured = obs["labels"] == LABEL_GOAL, goal_pixels(obs["rgb"])
        both += int((labelled & coloured).sum())
        missed += int((labelled & ~coloured).sum())
        extra += int((coloured & ~labelled).sum())
        maps = [share_map(m).astype(int) for m in (labelled, coloured)]
        worst = max(worst, int(np.abs(maps[0] - maps[1]).max()))
        x, y, heading = obs["pose"]
        obs, _, terminated, truncated, _ = env.step(oracle.act(x, y, math.degrees(heading)))
        if terminated or truncated:
            break
    assert terminated and both > 1000  # the pillar filled many frames
    # Margins under what walks in both scenes give (docs/speed.md).
    assert both / (both + missed) > 0.97 and both / (both + extra) > 0.9
    assert worst <= 40


@pytest.mark.engine
def test_oracle_reaches_the_goal(make_env):
    env = make_env()
    obs, info = env.reset(seed=1)
    oracle = GeodesicOracle(env.scene.info.grid, env.scene.info.placement.goal)
    start = info["distance_to_goal"]
    saw_goal = False
    assert obs["depth"].dtype == np.uint8
    depths: set[int] = set()  # the depth buffer's values along the way
    for _ in range(env.max_episode_steps):
        x, y, heading = obs["pose"]
        saw_goal |= bool((obs["labels"] == 2).any())
        depths.update(np.unique(obs["depth"]).tolist())
        obs, reward, terminated, truncated, info = env.step(oracle.act(x, y, math.degrees(heading)))
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["success"] is True and info["distance_to_goal"] == 0.0
    assert reward > 9
    assert 0 < info["spl"] <= 1
    assert info["path_length"] >= start - 64 - 1
    assert saw_goal, "the labels observation never showed the goal (class 2)"
    assert len(depths) > 10, f"the depth buffer held {sorted(depths)} only"
    assert env.observation_space.contains(obs)  # the terminal observation too


# -- wrappers and vector envs -----------------------------------------------------------


class ImageEnv(gym.Env):
    """No engine: a random RGB image per step, for the wrappers' arithmetic."""

    observation_space = gym.spaces.Box(0, 255, (120, 160, 3), np.uint8)
    action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._image(), {}

    def step(self, action):
        return self._image(), 0.0, False, False, {}

    def _image(self):
        return self.np_random.integers(0, 256, self.observation_space.shape, np.uint8)


def test_grayscale_matches_gymnasium():
    ours, theirs = GrayscaleFrame(ImageEnv()), gym.wrappers.GrayscaleObservation(ImageEnv())
    assert ours.observation_space == theirs.observation_space
    a, _ = ours.reset(seed=0)
    b, _ = theirs.reset(seed=0)
    assert a.dtype == np.uint8 and a.shape == (120, 160)
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 1


def test_resize_frame():
    env = ResizeFrame(GrayscaleFrame(ImageEnv()), (84, 84))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (84, 84) and env.observation_space.contains(obs)
    flat = ResizeFrame(PixelObservation(FlatDictEnv(), "rgb"), (30, 40))
    obs, _ = flat.reset()
    assert obs.shape == (30, 40, 3) and (obs == 7).all()  # area averaging keeps a flat image
    with pytest.raises(ValueError, match="height, width"):
        ResizeFrame(ImageEnv(), (0, 84))


class RandomDictEnv(ImageEnv):
    observation_space = gym.spaces.Dict({"rgb": ImageEnv.observation_space})

    def _image(self):
        shape = ImageEnv.observation_space.shape
        return {"rgb": self.np_random.integers(0, 256, shape, np.uint8)}


def test_colour_frames_stack_each_frame_s_red_green_and_blue_in_turn():
    size = ImageEnv.observation_space.shape[:2]  # no resize: the frames are the images
    env = wrap_for_training(RandomDictEnv(), size=size, stack=3, colour=True)
    grey = wrap_for_training(RandomDictEnv(), size=size, stack=3)
    images = ImageEnv()
    images.reset(seed=2)
    seen = [images.step(0)[0] for _ in range(3)]  # what the env draws after its reset image
    env.reset(seed=2)
    grey.reset(seed=2)
    for _ in range(3):
        obs = env.step(0)[0]
        grey_obs = grey.step(0)[0]
    assert env.observation_space.shape == obs.shape == (9, *size)
    assert env.observation_space.contains(obs) and obs.flags.c_contiguous
    for i, image in enumerate(seen):
        for c in range(3):
            assert np.array_equal(obs[3 * i + c], image[..., c])
        assert np.array_equal(grey_obs[i], grayscale(image))  # the grey path is unchanged
    with pytest.raises(ValueError, match="stacked"):
        StackedColour(RandomDictEnv())


class FlatDictEnv(ImageEnv):
    observation_space = gym.spaces.Dict({"rgb": ImageEnv.observation_space})

    def _image(self):
        return {"rgb": np.full((120, 160, 3), 7, np.uint8)}


@pytest.mark.engine
def test_training_env(in_tmp_cwd):
    env = make_training_env("1bed", max_episode_steps=3)
    try:
        assert env.observation_space.shape == (4, 84, 84)
        obs, _ = env.reset(seed=0)
        assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
        assert env.observation_space.contains(obs)
        assert (obs[0] == obs[3]).all()  # the reset frame pads the stack
        for _ in range(3):
            obs, _, terminated, truncated, info = env.step(TURN_LEFT)
            assert env.observation_space.contains(obs) and not terminated
        assert truncated and info["episode"]["l"] == 3
        assert obs.std() > 0
    finally:
        env.close()

    grey = make_training_env("1bed")
    colour = make_training_env("1bed", colour=True, targets=("goal",))
    try:
        frames = grey.reset(seed=3)[0]
        observation = colour.reset(seed=3)[0]
        for _ in range(2):
            frames = grey.step(TURN_LEFT)[0]
            observation = colour.step(TURN_LEFT)[0]
        assert observation["frames"].shape == (12, 84, 84)
        assert colour.observation_space["frames"].shape == (12, 84, 84)
        # The same view: the latest RGB frame's grey (after the resize, not before) is the
        # grey env's latest frame within rounding.
        latest = np.moveaxis(observation["frames"][-3:], 0, -1)
        assert np.abs(grayscale(latest).astype(int) - frames[-1]).max() <= 3
    finally:
        grey.close()
        colour.close()

    env = make_training_env("2bed", size=(60, 80), stack=2)
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (2, 60, 80) and env.observation_space.contains(obs)
    finally:
        env.close()


@pytest.mark.engine
def test_wrappers_on_a_made_env(in_tmp_cwd):
    env = wrap_for_training(gym.make("vin_doom/VIN-1bed-v0", observations=("rgb", "pose")))
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (4, 84, 84)
    finally:
        env.close()
    with pytest.raises(ValueError, match="no 'rgb'"):
        PixelObservation(gym.make("vin_doom/VIN-v0", observations=("pose",)))
    with pytest.raises(TypeError, match="observes only"):
        make_training_env(observations=("depth",))


@pytest.mark.engine
def test_vector_env_closes_cleanly(in_tmp_cwd):
    envs = make_vector_env("1bed", num_envs=2, seed=0)
    try:
        obs, _ = envs.reset()
        assert obs.shape == (2, 4, 84, 84) and obs.dtype == np.uint8
        for _ in range(2):
            obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
            assert obs.shape == (2, 4, 84, 84) and rewards.shape == (2,)
            assert terminated.shape == truncated.shape == (2,)
        workers = {p.pid for p in envs.processes}
        engines = set().union(*(vizdoom_children(w) for w in workers))
        assert len(engines) == 2, "one engine per worker"
    finally:
        envs.close()
    assert not wait_gone(workers | engines), "workers or engines survived close()"
    assert not list(in_tmp_cwd.iterdir())


@pytest.mark.engine
def test_vector_env_raw_and_seeded(in_tmp_cwd):
    starts = []
    for _ in range(2):
        envs = make_vector_env("1bed", num_envs=2, seed=5, asynchronous=False, wrappers=False)
        try:
            obs, _ = envs.reset()
            assert set(obs) == {"rgb", "depth", "labels", "pose"}
            assert obs["rgb"].shape == (2, 120, 160, 3)
            starts.append(obs["pose"])
        finally:
            envs.close()
    np.testing.assert_array_equal(starts[0], starts[1])
    assert not np.array_equal(starts[0][0], starts[0][1]), "envs seeded alike"


# -- clean-up -----------------------------------------------------------------------------


@pytest.mark.engine
def test_no_files_and_close_frees_the_engine(in_tmp_cwd):
    from vin_doom.envs.env import VinEnv

    before = vizdoom_children()
    env = VinEnv("1bed")
    assert vizdoom_children() == before, "the engine starts in reset(), not before"
    env.reset(seed=0)
    for _ in range(10):
        env.step(TURN_LEFT)
    engines = vizdoom_children() - before
    assert len(engines) == 1
    env.close()
    assert not wait_gone(engines), "close() left the engine process running"
    env.close()  # twice is fine
    assert not list(in_tmp_cwd.iterdir()), "the env left files in the working directory"


def test_package_version():
    assert vin_doom.__version__

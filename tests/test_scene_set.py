"""Scene sets: patterns to scene names, `SceneSetEnv` (a scene per episode), training on a
set, and ``vin eval --scenes`` (a row per scene)."""

from __future__ import annotations

import json
import math
import warnings

import pytest
import torch
from conftest import REPO, gone

from vin_doom.agents.config import A2CConfig
from vin_doom.agents.evaluate import format_scene_table, to_json
from vin_doom.envs.scene import SceneNotFoundError, is_scene_set, load_scene, resolve_scenes
from vin_doom.envs.scene_set import SceneSetEnv

WADS = REPO / "wads"
PAIR = "1bed-01,1bed-02"


@pytest.fixture
def make_set(in_tmp_cwd):
    """``make_set(scenes, **kwargs)`` -> a `SceneSetEnv`, closed after the test."""
    made: list[SceneSetEnv] = []

    def factory(scenes=PAIR, **kwargs):
        made.append(SceneSetEnv(scenes, wads_dir=WADS, **kwargs))
        return made[-1]

    yield factory
    for env in made:
        env.close()


# -- patterns (no engine) -------------------------------------------------------------


def test_globs_lists_and_plain_names():
    assert resolve_scenes("4bed-0[1-3]", WADS) == ["4bed-01", "4bed-02", "4bed-03"]
    assert len(resolve_scenes("4bed-*", WADS)) == 20
    assert resolve_scenes("1bed-1?", WADS) == [f"1bed-{i}" for i in range(10, 20)]
    # Sorted and de-duplicated, whatever the order and overlap; spaces around names go.
    assert resolve_scenes("1bed-02, 1bed-01,1bed-0[12]", WADS) == ["1bed-01", "1bed-02"]
    assert resolve_scenes("2bed-07", WADS) == ["2bed-07"]
    assert resolve_scenes("1bed", WADS) == ["1bed"]  # an alias stays itself
    assert "1bed" not in resolve_scenes("1bed*", WADS)  # globs never match aliases
    assert is_scene_set("4bed-*") and is_scene_set("1bed,2bed") and is_scene_set("1bed-0[12]")
    assert not is_scene_set("4bed-07") and not is_scene_set(WADS / "1bed.cfg")


def test_a_glob_matching_nothing_is_one_clear_line(tmp_path):
    with pytest.raises(SceneNotFoundError, match=r"'5bed-\*' matches no scene in .*index\.json"):
        resolve_scenes("1bed-01,5bed-*", WADS)
    with pytest.raises(SceneNotFoundError, match=r"no index\.json") as raised:
        resolve_scenes("x*", tmp_path)
    assert "\n" not in str(raised.value)
    with pytest.raises(ValueError, match="names no scene"):
        resolve_scenes(" , ", WADS)


def test_training_config_accepts_a_set_that_resolves():
    A2CConfig(scene="4bed-0[1-5]").check()
    A2CConfig(scene=PAIR).check()
    with pytest.raises(ValueError, match=r"scene set '4bed-9\*'.*matches no scene"):
        A2CConfig(scene="4bed-9*").check()


def test_set_env_is_lazy_and_bounds_the_pose_by_the_largest_scene():
    env = SceneSetEnv("1bed-01,4bed-0[1-3]", wads_dir=WADS, observations=("rgb", "pose"))
    try:
        assert env.scene_names == ("1bed-01", "4bed-01", "4bed-02", "4bed-03")
        assert all(e.engine is None for e in env.open_envs.values())  # no engine until reset
        grids = [load_scene(n, wads_dir=WADS).info.grid for n in env.scene_names]
        extent = max(max(g.shape) * g.cell for g in grids)
        pose = env.observation_space["pose"]
        assert pose.high[0] == pose.high[1] == extent and pose.high[2] == pytest.approx(2 * math.pi)
        assert set(env.observation_space.spaces) == {"rgb", "pose"}
        assert env.current_scene is None
        with pytest.raises(RuntimeError, match="reset"):
            env.step(0)
    finally:
        env.close()
    with pytest.raises(ValueError, match="max_engines"):
        SceneSetEnv(PAIR, wads_dir=WADS, max_engines=0)
    with pytest.raises(SceneNotFoundError, match="nosuch"):
        SceneSetEnv("1bed-01,nosuch", wads_dir=WADS)


@pytest.mark.engine  # makes the scenes' envs
def test_a_start_share_reaches_every_scene_s_env_made_before_or_after(make_set):
    env = make_set(observations=("pose",))
    (first,) = env.open_envs.values()  # the template, made with the set
    env.set_start_share(0.25)
    assert first.start_share == 0.25
    for seed in range(6):  # the other scene's env is made at its first draw
        env.reset(seed=seed)
    assert len(env.open_envs) == 2
    assert all(e.start_share == 0.25 for e in env.open_envs.values())


def test_training_env_on_a_set():
    from vin_doom.envs.wrappers import make_training_env

    env = make_training_env(PAIR, wads_dir=WADS)
    try:
        assert isinstance(env.unwrapped, SceneSetEnv)
        assert env.observation_space.shape == (4, 84, 84)
    finally:
        env.close()


def test_scene_table_and_json():
    def estimate(mean, low=float("nan"), high=float("nan")):
        return {"mean": mean, "low": low, "high": high}

    scene = {"success_rate": estimate(0.5, 0.1, 0.9), "spl": estimate(0.25)}
    result = {
        "model": "ats",
        "pattern": "4bed-1*",
        "scenes": ["4bed-10", "4bed-11"],
        "episodes_per_scene": 2,
        "greedy": False,
        "per_scene": {"4bed-10": scene, "4bed-11": scene},
        "success_rate": estimate(0.5, 0.2, 0.8),
        "spl": estimate(0.25, 0.1, 0.4),
    }
    lines = format_scene_table(result)
    assert lines[0] == "ats on 4bed-1*: 2 scenes x 2 episodes, sampled actions"
    assert [line.split()[0] for line in lines[2:]] == ["4bed-10", "4bed-11", "all"]
    assert lines[-1].split() == ["all", "0.500", "[0.200,", "0.800]", "0.250"]
    assert json.loads(to_json(result))["spl"]["mean"] == 0.25
    assert json.loads(to_json(result))["per_scene"]["4bed-10"]["spl"]["low"] is None  # NaN


# -- engine ---------------------------------------------------------------------------


def scenes_of(env: SceneSetEnv, seed: int, resets: int = 10) -> list[tuple[str, tuple]]:
    drawn = []
    for i in range(resets):
        obs, info = env.reset(seed=seed if i == 0 else None)
        assert env.observation_space.contains(obs), info["scene"]
        drawn.append((info["scene"], tuple(obs["pose"])))
    return drawn


@pytest.mark.engine
def test_scenes_are_drawn_per_episode_reproducibly(make_set):
    env = make_set(observations=("rgb", "pose"), max_episode_steps=3)
    drawn = scenes_of(env, seed=7)
    assert {scene for scene, _ in drawn} == {"1bed-01", "1bed-02"}
    assert scenes_of(env, seed=7) == drawn  # scenes and starts alike
    assert scenes_of(make_set(observations=("rgb", "pose")), seed=7) == drawn
    assert scenes_of(env, seed=8) != drawn
    for _ in range(3):
        obs, _, terminated, truncated, info = env.step(0)
        assert env.observation_space.contains(obs) and info["scene"] == env.current_scene
    assert truncated or terminated


@pytest.mark.engine
def test_check_env_passes(make_set):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*render modes.*spec")
        check_env(make_set())


@pytest.mark.engine
def test_close_ends_every_engine_and_max_engines_closes_the_oldest(make_set):
    env = make_set(observations=("pose",))
    scenes_of(env, seed=0, resets=6)
    pids = [e.engine.pid for e in env.open_envs.values()]
    assert len(pids) == 2 and not any(gone(p, within=0.1) for p in pids)
    env.close()
    assert all(gone(p) for p in pids)
    assert env.current_env is None and not env.open_envs

    bounded = make_set(observations=("pose",), max_engines=1)
    first = bounded.reset(seed=0)[1]["scene"]
    first_pid = bounded.current_env.engine.pid
    while bounded.reset()[1]["scene"] == first:
        pass
    assert list(bounded.open_envs) == [bounded.current_scene] and gone(first_pid)
    bounded.close()


@pytest.mark.engine
def test_train_on_a_set_then_eval_each_scene(in_tmp_cwd, monkeypatch):
    """A tiny run on the set (in-process, one env), then `vin eval --scenes` with short
    episodes: a row per scene, the pooled row, and the JSON file. Without --scene or
    --scenes the checkpoint is evaluated where it trained: its set, or its one scene."""
    from typer.testing import CliRunner
    from vin_doom.cli import app

    from vin_doom.agents import evaluate as evaluate_module
    from vin_doom.agents.trainer import train
    from vin_doom.envs.vector import make_vector_env
    from vin_doom.envs.wrappers import make_training_env

    def envs(config):
        return make_vector_env(
            config.scene, 1, asynchronous=False, seed=config.seed, max_episode_steps=5
        )

    run = in_tmp_cwd / "run"
    config = A2CConfig(
        model="a2c", algo="a2c", scene=PAIR, frames=40, num_envs=1, num_steps=5, out=str(run)
    )
    result = train(config, make_envs=envs, progress=False)
    assert result.checkpoint.is_file() and result.game_frames == 40

    def short_env(config, scene):  # the checkpoint's preprocessing, 5-step episodes
        size = int(config["frame_size"])
        return make_training_env(
            scene,
            size=(size, size),
            stack=int(config["stack"]),
            frame_skip=int(config["frame_skip"]),
            max_episode_steps=5,
        )

    monkeypatch.setattr(evaluate_module, "_training_env", short_env)
    runner = CliRunner()
    checkpoint = str(result.checkpoint)
    args = ["eval", "--checkpoint", checkpoint, "--scenes", PAIR, "--episodes", "2"]
    out = runner.invoke(app, [*args, "--json", "eval.json"])
    assert out.exit_code == 0, out.output
    rows = [line.split()[0] for line in out.stdout.splitlines()[2:]]
    assert rows == ["1bed-01", "1bed-02", "all"]
    data = json.loads((in_tmp_cwd / "eval.json").read_text())
    assert data["scenes"] == ["1bed-01", "1bed-02"] and data["episodes"] == 4
    assert [len(r["per_episode"]) for r in data["per_scene"].values()] == [2, 2]

    default = runner.invoke(app, ["eval", "--checkpoint", checkpoint, "--episodes", "1"])
    assert default.exit_code == 0, default.output
    assert [line.split()[0] for line in default.stdout.splitlines()[2:]] == rows
    data = torch.load(checkpoint, weights_only=True)
    data["config"]["scene"] = "1bed-02"  # as if trained in one scene of the set
    torch.save(data, "one.pt")
    args_one = ["eval", "--checkpoint", "one.pt", "--episodes", "1", "--json", "one.json"]
    one = runner.invoke(app, args_one)
    assert one.exit_code == 0, one.output
    assert json.loads((in_tmp_cwd / "one.json").read_text())["scene"] == "1bed-02"
    for name in ("one.pt", "one.json"):
        (in_tmp_cwd / name).unlink()

    both = runner.invoke(app, [*args, "--scene", "1bed"])
    assert both.exit_code == 1
    assert both.stderr.strip().startswith("error:") and "exclude each other" in both.stderr
    assert len(both.stderr.strip().splitlines()) == 1
    nothing = runner.invoke(app, ["eval", "--checkpoint", checkpoint, "--scenes", "9bed-*"])
    assert nothing.exit_code == 1 and "matches no scene" in nothing.stderr
    leftovers = sorted(p.name for p in in_tmp_cwd.iterdir())
    assert leftovers == ["eval.json", "run"]

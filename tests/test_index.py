"""The scene index never lies and lookup never falls back: a name is looked up in one
folder (the one named, else $VIN_DOOM_WADS, else ./wads if it holds scenes, else the
shipped scenes); a missing index is rebuilt from the scene files, a corrupt one is a
one-line error naming it, a stale alias an error naming the alias, the index and the
missing file; never another folder's scene of the same name."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from conftest import error_lines, vin

from vin_doom.build.scenes import BuildOptions, build_folder, build_missing
from vin_doom.data import SHIPPED_WADS
from vin_doom.doom.folders import (
    INDEX_FILE,
    WADS_VARIABLE,
    SceneIndexError,
    StaleIndexError,
    find_scene_config,
    list_scenes,
    read_index,
    scenes_on_disk,
    wads_folder,
)
from vin_doom.envs.scene import SceneNotFoundError, load_scene, resolve_scenes

#: An ASCII plan, built in a tenth of a second; a second one differs from it.
ROOMS = "XXXXXXXXX\nX   X   X\nX       X\nX   X   X\nXXXXXXXXX\n"
HALL = "XXXXXXXXXXX\nX         X\nX         X\nXXXXXXXXXXX\n"
FAST = BuildOptions(first_person_preview=False)


def build(folder: Path, **plans: str) -> Path:
    """Build ASCII ``plans`` (scene name -> grid) into ``folder``, as `vin build-wads` does."""
    source = folder.parent / f"{folder.name}-plans"
    source.mkdir(parents=True, exist_ok=True)
    for name, grid in plans.items():
        (source / f"{name}.txt").write_text(grid)
    batch = build_folder([source / f"{n}.txt" for n in plans], folder, FAST, jobs=1)
    assert batch.failed == [], batch.failed
    return folder


@pytest.fixture
def user_wads(tmp_path, monkeypatch):
    """A user's ./wads with its own ``1bed-01`` (so alias ``1bed``) and ``mine``, in an
    empty working directory, $VIN_DOOM_WADS unset. The shipped scenes have a 1bed-01 too."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(WADS_VARIABLE, raising=False)
    wads = build(tmp_path / "wads", **{"1bed-01": ROOMS, "mine": HALL})
    assert (SHIPPED_WADS / "1bed-01.json").is_file()  # the scene it must never load instead
    return wads


def the_users(scene, wads: Path) -> bool:
    """True if ``scene`` is the user's (built from its ASCII plan), not the shipped one."""
    return scene.config.parent == wads.resolve() and scene.info.source.endswith(".txt")


def test_the_users_folder_is_the_only_one_searched(user_wads):
    assert wads_folder() == user_wads
    assert the_users(load_scene("1bed"), user_wads)  # alias -> the user's 1bed-01
    assert the_users(load_scene("1bed-01"), user_wads)
    with pytest.raises(SceneNotFoundError, match=r"'2bed-01' not found in .*wads") as raised:
        load_scene("2bed-01")  # shipped, but the user's folder is the one searched
    assert str(SHIPPED_WADS) not in str(raised.value)
    assert sorted(list_scenes()) == ["1bed", "1bed-01", "mine"]
    assert resolve_scenes("*") == ["1bed-01", "mine"]


def test_a_missing_index_is_rebuilt_from_the_scene_files(user_wads):
    (user_wads / INDEX_FILE).unlink()
    index = read_index(user_wads)
    assert index.path is None and index.scenes == ("1bed-01", "mine")
    assert index.aliases == {"1bed": "1bed-01"}
    assert the_users(load_scene("1bed"), user_wads)
    assert the_users(load_scene("mine"), user_wads)
    assert resolve_scenes("1bed-*") == ["1bed-01"]
    with pytest.raises(SceneNotFoundError, match=r"'2bed' not found in .*wads"):
        load_scene("2bed")
    assert not (user_wads / INDEX_FILE).exists(), "lookup writes nothing"


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b'{"scenes": ["1bed-01"', "not JSON"),
        (b"", "not JSON"),
        (b"\xff\xfe garbage", "not UTF-8"),
        (b'["1bed-01"]', "a JSON list, not an object"),
        (b'{"aliases": {}}', '"scenes" is not a list'),
        (b'{"scenes": "1bed-01"}', '"scenes" is not a list'),
        (b'{"scenes": [1, 2]}', '"scenes" is not a list'),
        (b'{"scenes": ["../elsewhere/1bed-01"]}', '"scenes" is not a list'),
        (b'{"scenes": ["1bed-01"], "aliases": ["1bed"]}', '"aliases" is not an object'),
        (b'{"scenes": ["1bed-01"], "aliases": {"1bed": 7}}', '"aliases" is not an object'),
    ],
)
def test_a_corrupt_index_is_one_line_naming_the_file_and_the_reason(user_wads, content, reason):
    (user_wads / INDEX_FILE).write_bytes(content)
    for lookup in (lambda: load_scene("1bed"), list_scenes, lambda: resolve_scenes("1bed-*")):
        with pytest.raises(SceneIndexError) as raised:
            lookup()
        message = str(raised.value)
        assert "\n" not in message and reason in message, message
        assert message.startswith(f"{user_wads / INDEX_FILE}: corrupt scene index")
    assert isinstance(raised.value, ValueError)  # one_line_errors turns it into `error:`


def test_a_corrupt_index_through_gym_make_and_the_command_line(user_wads):
    import gymnasium as gym

    (user_wads / INDEX_FILE).write_text("{not json")
    with pytest.raises(SceneIndexError, match=r"index\.json: corrupt scene index \(not JSON"):
        gym.make("vin_doom/VIN-v0", scene="1bed")
    result = vin("export", "1bed", "--ros", "ros", cwd=user_wads.parent)
    assert result.returncode == 1, result.stderr
    assert len(error_lines(result)) == 1 and "Traceback" not in result.stderr
    assert f"{user_wads / INDEX_FILE}: corrupt scene index (not JSON" in error_lines(result)[0]


def test_a_stale_alias_names_the_alias_the_index_and_the_missing_file(user_wads):
    (user_wads / "1bed-01.json").unlink()  # the alias's scene is gone, its index entry not
    with pytest.raises(StaleIndexError) as raised:
        load_scene("1bed")
    message = str(raised.value)
    assert "alias '1bed'" in message and str(user_wads / INDEX_FILE) in message
    assert str(user_wads / "1bed-01.json") in message and "\n" not in message
    with pytest.raises(StaleIndexError, match=r"lists scene '1bed-01', but .*1bed-01\.json"):
        load_scene("1bed-01")
    assert isinstance(raised.value, SceneNotFoundError)
    # An alias that points at a scene that was never there, and a .cfg left without .json.
    (user_wads / INDEX_FILE).write_text(json.dumps({"scenes": ["mine"], "aliases": {"x": "gone"}}))
    with pytest.raises(StaleIndexError, match=r"alias 'x' \(of scene 'gone'\).*gone\.json"):
        load_scene("x")
    assert the_users(load_scene("mine"), user_wads)


@pytest.mark.engine  # the rebuild writes a WAD, and the build reads ViZDoom's textures
def test_a_stale_scene_is_rebuilt_from_its_plan_where_there_is_one(user_wads):
    plans = user_wads.parent / "plans"
    plans.mkdir()
    (plans / "1bed-01.txt").write_text(ROOMS)
    for suffix in (".json", ".cfg"):
        (user_wads / f"1bed-01{suffix}").unlink()
    assert [r.scene for r in build_missing("1bed")] == ["1bed-01"]
    assert the_users(load_scene("1bed"), user_wads)
    (plans / "1bed-01.txt").unlink()
    (user_wads / "mine.json").unlink()
    with pytest.raises(StaleIndexError, match="mine"):
        build_missing("mine")  # no plan: the stale entry is the error, not another folder


def test_another_folders_scene_of_the_same_name_is_never_loaded(user_wads, tmp_path, monkeypatch):
    other = build(tmp_path / "other", mine=ROOMS)  # `mine` again, another grid
    assert load_scene("mine").info.grid.shape != load_scene("mine", wads_dir=other).info.grid.shape
    # $VIN_DOOM_WADS replaces ./wads: only it is searched.
    monkeypatch.setenv(WADS_VARIABLE, str(other))
    assert load_scene("mine").config.parent == other.resolve()
    with pytest.raises(SceneNotFoundError, match=rf"'1bed' not found in {other} \(\$VIN_DOOM_WADS"):
        load_scene("1bed")  # ./wads and the shipped scenes have one; neither is searched
    monkeypatch.setenv(WADS_VARIABLE, str(tmp_path / "nowhere"))
    with pytest.raises(SceneNotFoundError, match="no such folder"):
        load_scene("mine")
    monkeypatch.delenv(WADS_VARIABLE)
    # The folder named is the only one, whatever ./wads and the shipped scenes hold.
    with pytest.raises(SceneNotFoundError):
        load_scene("1bed", wads_dir=other)
    assert find_scene_config("1bed", other) is None
    # Paths still name their scene directly.
    for suffix in (".cfg", ".json", ".wad"):
        assert load_scene(other / f"mine{suffix}").config == (other / "mine.cfg").resolve()


def test_the_shipped_scenes_only_where_there_is_no_local_wads_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(WADS_VARIABLE, raising=False)
    assert wads_folder() == SHIPPED_WADS
    assert load_scene("1bed").config.parent == SHIPPED_WADS.resolve()
    (tmp_path / "wads").mkdir()
    (tmp_path / "wads" / "notes.txt").write_text("no scene here")
    assert wads_folder() == SHIPPED_WADS  # an empty ./wads holds no scenes
    (tmp_path / "wads" / "1bed.cfg").write_text("a lone alias config")
    assert wads_folder() == tmp_path / "wads"  # a scene file: ./wads is the folder now
    with pytest.raises(SceneNotFoundError, match=r"'1bed' not found in .*wads"):
        load_scene("1bed")


def test_scenes_a_build_left_unindexed_are_found_and_listed(user_wads):
    (user_wads / INDEX_FILE).write_text(json.dumps({"scenes": ["mine"], "aliases": {}}))
    assert sorted(list_scenes()) == ["1bed-01", "mine"]
    assert the_users(load_scene("1bed-01"), user_wads)


def test_build_wads_rebuilds_a_corrupt_index_and_keeps_every_scene(user_wads):
    (user_wads / INDEX_FILE).write_text('{"scenes": [')
    plans = user_wads.parent / "more"
    plans.mkdir()
    (plans / "extra.txt").write_text(ROOMS)
    result = vin("build-wads", "more", "--out", "wads", "--no-view", cwd=user_wads.parent)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert "warning: wads/index.json: was corrupt (not JSON" in result.stderr
    index = json.loads((user_wads / INDEX_FILE).read_text())
    assert index == {"scenes": ["1bed-01", "extra", "mine"], "aliases": {"1bed": "1bed-01"}}


def test_build_wads_writes_a_missing_index_with_every_scene(user_wads):
    (user_wads / INDEX_FILE).unlink()
    build(user_wads, extra=ROOMS)
    assert json.loads((user_wads / INDEX_FILE).read_text())["scenes"] == [
        "1bed-01",
        "extra",
        "mine",
    ]


@pytest.mark.engine  # builds a WAD from a plan, which reads ViZDoom's textures
def test_build_missing_indexes_what_it_builds(user_wads):
    (user_wads.parent / "plans").mkdir()
    (user_wads.parent / "plans" / "late.txt").write_text(HALL)
    assert [r.scene for r in build_missing("late")] == ["late"]
    assert "late" in json.loads((user_wads / INDEX_FILE).read_text())["scenes"]


def test_a_failed_batch_leaves_no_new_folder(tmp_path):
    (tmp_path / "plans").mkdir()
    (tmp_path / "plans" / "bad.txt").write_text("")
    (tmp_path / "plans" / "index.txt").write_text(ROOMS)  # would be the folder's index.json
    (tmp_path / "plans" / ".hidden.txt").write_text(ROOMS)  # an editor's file: not a plan
    result = vin("build-wads", "plans", "--out", "new", "--no-view", cwd=tmp_path)
    assert result.returncode == 1
    assert len(error_lines(result)) == 2 and "reserved" in result.stderr
    assert "built 0 of 2 scene(s)" in result.stderr
    assert not (tmp_path / "new").exists()
    (tmp_path / "old").mkdir()
    vin("build-wads", "plans", "--out", "old", "--no-view", cwd=tmp_path)
    assert os.listdir(tmp_path / "old") == [], "no empty index either"


def test_an_index_lists_exactly_the_scenes_on_disk(user_wads):
    shutil.copy(user_wads / "mine.cfg", user_wads / "lonely.cfg")  # no .json: not a scene
    assert scenes_on_disk(user_wads) == ["1bed-01", "mine"]
    assert read_index(user_wads).scenes == ("1bed-01", "mine")

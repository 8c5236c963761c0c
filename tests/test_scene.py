"""Finding scenes by name, alias and path (never building); building a missing one on request."""

from __future__ import annotations

import shutil

import pytest
from conftest import REPO

from vin_doom.build.scenes import build_missing
from vin_doom.envs.scene import SceneNotFoundError, list_scenes, load_scene

WADS = REPO / "wads"


def test_names_aliases_and_paths():
    assert load_scene("2bed-07", wads_dir=WADS).name == "2bed-07"
    assert load_scene("1bed", wads_dir=WADS).name == "1bed-01"  # alias -> canonical scene
    by_path = load_scene(WADS / "3bed-02.cfg")
    assert by_path.name == "3bed-02" and by_path.wad.is_file()
    scenes = list_scenes(WADS)
    assert scenes["4bed"] == "4bed-01" and len(scenes) == 84


def test_missing_scene_says_how_to_build_it(tmp_path):
    with pytest.raises(SceneNotFoundError, match=r"vin build-wads plans/ --out wads/"):
        load_scene("nowhere", wads_dir=tmp_path / "wads")


@pytest.mark.engine
def test_missing_scene_is_built_from_its_plan(tmp_path):
    (tmp_path / "plans").mkdir()
    shutil.copy(REPO / "plans" / "1bed-05.png", tmp_path / "plans")
    with pytest.raises(SceneNotFoundError, match="vin build-wads"):
        load_scene("1bed-05", wads_dir=tmp_path / "wads")  # lookup never builds
    assert [r.scene for r in build_missing("1bed-05", wads_dir=tmp_path / "wads")] == ["1bed-05"]
    assert build_missing("1bed-05", wads_dir=tmp_path / "wads") == []  # built once
    scene = load_scene("1bed-05", wads_dir=tmp_path / "wads")
    assert scene.config == (tmp_path / "wads" / "1bed-05.cfg").resolve()
    built = (tmp_path / "wads" / "1bed-05.wad").read_bytes()
    assert built == (WADS / "1bed-05.wad").read_bytes()


def test_a_plan_that_cannot_build_is_a_clear_error(tmp_path):
    (tmp_path / "plans").mkdir()
    (tmp_path / "plans" / "broken.png").write_text("not an image")
    with pytest.raises(SceneNotFoundError, match=r"building it failed.*not a readable image"):
        build_missing("broken", wads_dir=tmp_path / "wads")
    assert not list((tmp_path / "wads").glob("broken.*"))


def test_a_scene_with_no_plan_says_where_it_looked(tmp_path):
    with pytest.raises(SceneNotFoundError, match=r"scene 'nowhere' not found in .*vin build-wads"):
        build_missing("nowhere", wads_dir=tmp_path / "wads")

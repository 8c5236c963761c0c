"""The authors' 80 ASCII mazes build and play in the real engine."""

from __future__ import annotations

import pytest
from conftest import reference_path
from scene_checks import oracle_episodes_everywhere

from vin_doom.build.scenes import BuildOptions, build_folder

pytestmark = pytest.mark.engine


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    grids = sorted(reference_path("grids").glob("*/*.txt"))
    out = tmp_path_factory.mktemp("reference-wads")
    batch = build_folder(grids, out, BuildOptions(first_person_preview=False))
    return out, batch


def test_every_reference_grid_builds(built):
    _, batch = built
    assert len(batch.results) == 80
    assert [r.error for r in batch.failed] == []
    for result in batch.results:
        assert {p.suffix for p in result.outputs} == {".wad", ".cfg", ".json", ".png"}


def test_oracle_reaches_the_goal_in_every_reference_maze(built, in_tmp_cwd):
    out, batch = built
    scenes = [result.scene for result in batch.results]
    assert oracle_episodes_everywhere(out, scenes, episodes=3, seed=1) == []

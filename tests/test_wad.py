"""The WAD writer: read the written file back, and load random maps in ViZDoom."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import omg
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omg.mapedit import MapEditor

from vin_doom.doom.engine import Engine
from vin_doom.doom.scenario import config_text
from vin_doom.doom.wad import (
    FLAT_NAME,
    MAP_NAME,
    SPECIAL_W1_EXIT_LEVEL,
    THING_DEATHMATCH_START,
    THING_PLAYER1_START,
    THING_TALL_RED_COLUMN,
    WALL_TEXTURE,
    earth_flat,
    exit_ring,
    write_wad,
)
from vin_doom.world.geometry import wall_loops
from vin_doom.world.grid import NavGrid, remove_diagonal_contacts
from vin_doom.world.placement import GOAL_RADIUS, Placement, Start, place


def room_grid() -> NavGrid:
    free = np.zeros((40, 60), bool)
    free[2:38, 2:58] = True
    free[10:20, 20:30] = False  # a pillar: a hole loop
    return NavGrid(free=free, cell=8)


def read_map(path) -> MapEditor:
    return MapEditor(omg.WAD(str(path)).maps[MAP_NAME])


def test_written_wad_reads_back(tmp_path):
    grid = room_grid()
    loops = wall_loops(grid.free, grid.cell)
    placement = place(grid, start_count=16)
    write_wad(loops, placement, tmp_path / "room.wad")
    editor = read_map(tmp_path / "room.wad")
    assert len(editor.sectors) == 1
    walls = [line for line in editor.linedefs if line.action == 0]
    exits = [line for line in editor.linedefs if line.action == SPECIAL_W1_EXIT_LEVEL]
    assert len(walls) == sum(len(loop) for loop in loops) == 8
    assert len(exits) == 8 and all(line.two_sided for line in exits)
    assert all(line.back == 0xFFFF and line.impassable for line in walls)
    assert {editor.sidedefs[line.front].tx_mid for line in walls} == {WALL_TEXTURE}
    written = {(v.x, v.y) for v in editor.vertexes}
    assert {p for loop in loops for p in loop} <= written
    types = [t.type for t in editor.things]
    assert types.count(THING_TALL_RED_COLUMN) == 1
    assert types.count(THING_PLAYER1_START) == 1
    assert types.count(THING_DEATHMATCH_START) == len(placement.starts) == 16
    flat = omg.WAD(str(tmp_path / "room.wad")).flats[FLAT_NAME]
    assert flat.data == earth_flat() and len(flat.data) == 64 * 64
    assert editor.sectors[0].tx_floor == editor.sectors[0].tx_ceil == FLAT_NAME


def test_flat_mean_colour_is_earth_yellow():
    palette = np.array(omg.palette.default.colors, dtype=float)
    mean = palette[np.frombuffer(earth_flat(), np.uint8)].mean(axis=0)
    assert np.allclose(mean, (225, 169, 95), atol=3)


def test_exit_ring_surrounds_the_goal_within_its_radius():
    ring = np.array(exit_ring((100, 200)), float)
    distances = np.hypot(ring[:, 0] - 100, ring[:, 1] - 200)
    assert np.all(np.abs(distances - GOAL_RADIUS) <= 1)


def test_identical_inputs_give_identical_bytes(tmp_path):
    grid = room_grid()
    loops, placement = wall_loops(grid.free, grid.cell), place(grid)
    write_wad(loops, placement, tmp_path / "a.wad")
    write_wad(loops, placement, tmp_path / "b.wad")
    assert (tmp_path / "a.wad").read_bytes() == (tmp_path / "b.wad").read_bytes()


def test_failed_write_leaves_no_file(tmp_path, monkeypatch):
    grid = room_grid()
    loops, placement = wall_loops(grid.free, grid.cell), place(grid)

    def explode(self, name):
        Path(name).write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(omg.WAD, "to_file", explode)
    with pytest.raises(OSError, match="disk full"):
        write_wad(loops, placement, tmp_path / "x.wad")
    assert list(tmp_path.iterdir()) == []


@st.composite
def random_rooms(draw):
    """Random blobs of free cells in a small grid (holes, notches, islands)."""
    rows, cols = draw(st.integers(12, 28)), draw(st.integers(12, 28))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    free = np.zeros((rows, cols), bool)
    for _ in range(draw(st.integers(1, 6))):
        r0, c0 = rng.integers(1, rows - 4), rng.integers(1, cols - 4)
        free[r0 : r0 + rng.integers(3, rows), c0 : c0 + rng.integers(3, cols)] = True
    free[0], free[-1], free[:, 0], free[:, -1] = False, False, False, False
    for _ in range(draw(st.integers(0, 8))):
        free[rng.integers(0, rows), rng.integers(0, cols)] ^= True
    return remove_diagonal_contacts(free)


@pytest.mark.engine
@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(free=random_rooms())
def test_any_grid_gives_a_map_vizdoom_loads(free, tmp_path, in_tmp_cwd):
    """Random grids: every loop is written and the engine runs the map."""
    cell = 16
    grid = NavGrid(free=free, cell=cell)
    loops = wall_loops(free, cell)
    reachable = grid.reachable()
    if not reachable.any():
        return
    row, col = np.argwhere(reachable)[0]
    x, y = (round(v) for v in grid.cell_centre(row, col))
    start = Start(x, y, 0)
    placement = Placement(goal=(x + 10_000, y), starts=(start,), spawn=start)  # goal off-map
    folder = tmp_path / f"m{abs(hash(free.tobytes())) % 10**8}"
    folder.mkdir()
    write_wad(loops, placement, folder / "map.wad")
    (folder / "map.cfg").write_text(config_text("map", "map.wad"))
    with Engine(folder / "map.cfg", configure=lambda game: game.clear_game_args()) as engine:
        engine.game.new_episode()
        for _ in range(5):
            engine.game.make_action([1, 0, 0], 4)
        px, py = engine.game.get_state().game_variables[:2]
        # The player stays inside the free region: the walls hold.
        assert grid.free[grid.cell_at(px, py)]

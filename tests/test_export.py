"""`vin export --ros`: the map read back as map_server would read it."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from conftest import error_lines, vin
from PIL import Image

from vin_doom.build.export import export_ros, map_yaml, pgm_bytes
from vin_doom.build.scenes import BuildOptions, build_scene
from vin_doom.data import SHIPPED_PLANS, SHIPPED_WADS
from vin_doom.doom.scenario import read_scene_info
from vin_doom.plans.generator import generate_plan, plan_seed

ROOMS = "XXXXXXXXX\nX   X   X\nX       X\nX   X   X\nXXXXXXXXX\n"


def read_map(yaml_path):
    """The map as a plain reader sees it: the YAML, and occupancy per pixel (map_server's rule)."""
    meta = yaml.safe_load(yaml_path.read_text())
    with Image.open(yaml_path.parent / meta["image"]) as image:
        assert image.format == "PPM" and image.mode == "L"
        pixels = np.asarray(image)
    occupancy = (255 - pixels) / 255.0 if meta["negate"] == 0 else pixels / 255.0
    free = occupancy < meta["free_thresh"]
    occupied = occupancy > meta["occupied_thresh"]
    return meta, free, occupied


def test_ros_map_reads_back_as_the_navigable_grid(tmp_path):
    written = export_ros("1bed-01", tmp_path, wads_dir=SHIPPED_WADS)
    info = read_scene_info(SHIPPED_WADS / "1bed-01.json")
    meta, free, occupied = read_map(written.yaml)
    assert np.array_equal(free, info.grid.free)
    assert np.array_equal(occupied, ~info.grid.free)  # no unknown cells
    rows, cols = free.shape
    assert meta["resolution"] == info.grid.cell / info.units_per_m
    assert meta["origin"] == [0.0, 0.0, 0.0]
    assert cols * meta["resolution"] == pytest.approx(written.size_m[0])
    assert rows * meta["resolution"] == pytest.approx(written.size_m[1])


def test_ros_map_has_the_apartment_s_true_size(tmp_path):
    # The generator knows 1bed-01's true floor: its free extent in metres must match the map's.
    truth = generate_plan(1, plan_seed(0, 1, 1))
    t_rows, t_cols = np.nonzero(truth.free)
    true_w = (t_cols.max() - t_cols.min() + 1) / truth.px_per_m
    true_h = (t_rows.max() - t_rows.min() + 1) / truth.px_per_m
    written = export_ros("1bed-01", tmp_path, wads_dir=SHIPPED_WADS)
    meta, free, _ = read_map(written.yaml)
    rows, cols = np.nonzero(free)
    width = (cols.max() - cols.min() + 1) * meta["resolution"]
    height = (rows.max() - rows.min() + 1) * meta["resolution"]
    assert width == pytest.approx(true_w, rel=0.03)
    assert height == pytest.approx(true_h, rel=0.03)
    assert (SHIPPED_PLANS / "1bed-01.png").exists()


def test_wall_polylines_are_closed_loops_in_metres_around_the_free_cells(tmp_path):
    written = export_ros("1bed-01", tmp_path, wads_dir=SHIPPED_WADS)
    data = json.loads(written.walls.read_text())
    meta, free, _ = read_map(written.yaml)
    points = np.concatenate([np.asarray(p) for p in data["polylines"]])
    assert all(p[0] == p[-1] for p in data["polylines"])
    width, height = data["extent_m"]
    assert points[:, 0].min() >= 0 and points[:, 0].max() <= width
    assert points[:, 1].min() >= 0 and points[:, 1].max() <= height
    # The outer loop bounds the free cells exactly: its box is the free cells' box.
    rows, cols = np.nonzero(free)
    res = meta["resolution"]
    assert points[:, 0].min() == pytest.approx(cols.min() * res)
    assert points[:, 0].max() == pytest.approx((cols.max() + 1) * res)
    assert points[:, 1].max() == pytest.approx((free.shape[0] - rows.min()) * res)


def test_export_is_byte_identical_on_repeat(tmp_path):
    a = export_ros("2bed-03", tmp_path / "a", wads_dir=SHIPPED_WADS)
    b = export_ros("2bed-03", tmp_path / "b", wads_dir=SHIPPED_WADS)
    for x, y in ((a.pgm, b.pgm), (a.yaml, b.yaml), (a.walls, b.walls)):
        assert x.read_bytes() == y.read_bytes()


def test_pgm_and_yaml_helpers():
    free = np.array([[True, False], [False, False], [True, True]])
    data = pgm_bytes(free)
    assert data.startswith(b"P5\n2 3\n255\n")
    assert list(data[-6:]) == [254, 0, 0, 0, 254, 254]
    meta = yaml.safe_load(map_yaml("m.pgm", 0.125))
    assert meta == {
        "image": "m.pgm",
        "mode": "trinary",
        "resolution": 0.125,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }


def test_grid_scene_needs_units_per_m(tmp_path):
    plan = tmp_path / "rooms.txt"
    plan.write_text(ROOMS)
    wads = tmp_path / "wads"
    assert build_scene(plan, wads, BuildOptions(first_person_preview=False)).ok
    with pytest.raises(ValueError, match="no metric scale"):
        export_ros("rooms", tmp_path / "ros", wads_dir=wads)
    assert not (tmp_path / "ros").exists()
    written = export_ros("rooms", tmp_path / "ros", wads_dir=wads, units_per_m=96.0)
    meta, free, _ = read_map(written.yaml)
    assert meta["resolution"] == pytest.approx(8 / 96)
    assert free.any()


def test_cli_export_writes_three_files_and_fails_in_one_line(tmp_path):
    result = vin("export", "1bed", "--ros", str(tmp_path / "ros"), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in (tmp_path / "ros").iterdir())
    assert names == ["1bed-01.pgm", "1bed-01.walls.json", "1bed-01.yaml"]
    assert "m/px" in result.stderr
    missing = vin("export", "nosuch", "--ros", str(tmp_path / "r2"), cwd=tmp_path)
    assert missing.returncode == 1
    assert len(error_lines(missing)) == 1 and "nosuch" in missing.stderr
    assert not (tmp_path / "r2").exists()
    (tmp_path / "a-file").write_text("")
    blocked = vin("export", "1bed", "--ros", str(tmp_path / "a-file" / "ros"), cwd=tmp_path)
    assert blocked.returncode == 1
    (line,) = error_lines(blocked)
    assert "cannot write to" in line and "Traceback" not in blocked.stderr
    nothing = vin("export", "1bed", cwd=tmp_path)

    assert nothing.returncode == 1 and "--ros" in error_lines(nothing)[0]


def test_a_failed_export_leaves_no_file(tmp_path, monkeypatch):
    import vin_doom.build.export as export

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(export.os, "replace", broken)
    with pytest.raises(RuntimeError):
        export_ros("1bed-01", tmp_path, wads_dir=SHIPPED_WADS)
    assert list(tmp_path.iterdir()) == []

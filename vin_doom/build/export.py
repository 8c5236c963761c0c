"""`vin export --ros`: a built scene's map for robot software, in metres.

Three files per scene, staged and then renamed into place (a failure while writing
leaves none of them):

- ``<scene>.pgm``: the navigation grid as a binary PGM (P5), one pixel per cell,
  free cells 254 (white), everything else 0 (black, occupied). Row 0 is the
  top (north) of the map, as ``map_server`` reads images.
- ``<scene>.yaml``: ``map_server``/Nav2 metadata: ``resolution`` (m per pixel),
  ``origin`` (the pose of the image's lower-left pixel corner), ``negate: 0``,
  ``occupied_thresh: 0.65``, ``free_thresh: 0.196`` (the ROS defaults), ``mode: trinary``.
- ``<scene>.walls.json``: the WAD's wall loops as closed polylines in metres.

Frames. The Doom map frame (x east, y north, map units, heading 0 = east,
counter-clockwise) has its origin at the lower-left corner of the grid, so the
ROS ``map`` frame here is the Doom frame scaled by ``1 / units_per_m`` and
``origin`` is ``[0, 0, 0]``. A plan pixel (row, col) is at
``x = (col - origin_px[1]) / px_per_cell * cell`` map units and
``y = (rows - (row - origin_px[0]) / px_per_cell) * cell`` (image rows grow
southwards, y northwards); see `vin_doom.world.grid`.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vin_doom.doom.folders import find_scene_config, not_found
from vin_doom.doom.scenario import SceneInfo, read_scene_info
from vin_doom.world.geometry import wall_loops

#: Pixel values: map_server reads occupancy as (255 - p) / 255 when ``negate`` is 0.
FREE_PIXEL = 254
OCCUPIED_PIXEL = 0
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196
WALLS_FORMAT = "vin-doom-walls/1"


@dataclass(frozen=True)
class RosMap:
    """What `export_ros` wrote."""

    pgm: Path
    yaml: Path
    walls: Path
    resolution_m: float
    size_m: tuple[float, float]  # (width, height)


def find_scene_info(scene: str, wads_dir: Path | None = None) -> SceneInfo:
    """The built scene ``scene`` (name, alias or path), or `SceneNotFoundError`."""
    config = find_scene_config(scene, wads_dir)
    if config is None:
        raise not_found(scene, wads_dir)
    return read_scene_info(config.with_suffix(".json"))


def pgm_bytes(free: np.ndarray) -> bytes:
    """A binary PGM of ``free`` (True = free, 254; else 0), row 0 on top."""
    rows, cols = free.shape
    pixels = np.where(free, FREE_PIXEL, OCCUPIED_PIXEL).astype(np.uint8)
    return f"P5\n{cols} {rows}\n255\n".encode() + pixels.tobytes()


def map_yaml(image: str, resolution_m: float) -> str:
    """The ``map_server`` YAML for ``image`` (a path relative to the YAML's folder)."""
    # Written by hand (not yaml.dump) so the file is the same bytes on every machine.
    return (
        f"image: {image}\n"
        f"mode: trinary\n"
        f"resolution: {resolution_m!r}\n"
        f"origin: [0.0, 0.0, 0.0]\n"
        f"negate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH}\n"
        f"free_thresh: {FREE_THRESH}\n"
    )


def walls_json(info: SceneInfo, units_per_m: float) -> str:
    """The scene's wall loops (as the WAD has them) in metres, closed polylines."""
    loops = wall_loops(info.grid.free, info.grid.cell)
    polylines = [
        [[x / units_per_m, y / units_per_m] for x, y in (*loop, loop[0])] for loop in loops
    ]
    data = {
        "format": WALLS_FORMAT,
        "scene": info.name,
        "frame": "map: x east, y north, metres; origin at the grid's lower-left corner",
        "units_per_m": units_per_m,
        "extent_m": _extent_m(info, units_per_m),
        "polylines": polylines,
    }
    return json.dumps(data, indent=1) + "\n"


def export_ros(
    scene: str,
    out_dir: Path,
    *,
    wads_dir: Path | None = None,
    units_per_m: float | None = None,
) -> RosMap:
    """Write ``<scene>.pgm``, ``.yaml`` and ``.walls.json`` into ``out_dir``.

    ``units_per_m`` is needed only for scenes without a metric scale (the ASCII grids);
    raises ValueError when neither the scene nor the caller gives one.
    """
    info = find_scene_info(scene, wads_dir)
    scale = info.units_per_m if info.units_per_m is not None else units_per_m
    if scale is None:
        raise ValueError(
            f"scene {info.name!r} has no metric scale (built from an ASCII grid); "
            "pass --units-per-m"
        )
    if not scale > 0:
        raise ValueError(f"units per metre must be positive, got {scale}")
    out_dir = Path(out_dir)
    resolution = info.grid.cell / scale
    files = {
        f"{info.name}.pgm": pgm_bytes(info.grid.free),
        f"{info.name}.yaml": map_yaml(f"{info.name}.pgm", resolution).encode(),
        f"{info.name}.walls.json": walls_json(info, scale).encode(),
    }
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        # Staged in one folder and moved into place: the three files appear together.
        staging = Path(tempfile.mkdtemp(prefix=f".{info.name}-", dir=out_dir))
    except OSError as error:
        raise OSError(f"cannot write to {out_dir}: {error.strerror}") from None
    try:
        for name, data in files.items():
            (staging / name).write_bytes(data)
        for name in files:
            os.replace(staging / name, out_dir / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return RosMap(
        pgm=out_dir / f"{info.name}.pgm",
        yaml=out_dir / f"{info.name}.yaml",
        walls=out_dir / f"{info.name}.walls.json",
        resolution_m=resolution,
        size_m=tuple(_extent_m(info, scale)),
    )


def _extent_m(info: SceneInfo, units_per_m: float) -> list[float]:
    rows, cols = info.grid.free.shape
    return [cols * info.grid.cell / units_per_m, rows * info.grid.cell / units_per_m]

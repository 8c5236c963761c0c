"""Finding a built scene by name: ``wads/<name>.cfg`` + ``.wad`` + ``.json``.

Names are resolved in a wads folder (argument, ``$VIN_DOOM_WADS``, ``./wads``,
then the repository's own ``wads/``), through the aliases of its
``index.json`` (``1bed`` -> ``1bed-01``). A name that is not built but has a
plan in the matching ``plans/`` folder is built on the spot.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from vin_doom.build import INDEX_FILE, build_scene, find_plans
from vin_doom.scenario import SceneInfo, read_scene_info

REPO_ROOT = Path(__file__).resolve().parents[1]


class SceneNotFoundError(FileNotFoundError):
    """No built scene of that name, and no plan to build it from."""


@dataclass(frozen=True)
class Scene:
    """A built scenario: its stock ViZDoom config and the metadata the env needs."""

    name: str
    config: Path
    info: SceneInfo

    @property
    def wad(self) -> Path:
        return self.config.with_suffix(".wad")


def default_wads_dirs() -> list[Path]:
    candidates = []
    if os.environ.get("VIN_DOOM_WADS"):
        candidates.append(Path(os.environ["VIN_DOOM_WADS"]))
    candidates += [Path.cwd() / "wads", REPO_ROOT / "wads"]
    return candidates


def list_scenes(wads_dir: Path | None = None) -> dict[str, str]:
    """Every scene and alias in the first wads folder that has an index: name -> scene."""
    for folder in [wads_dir] if wads_dir else default_wads_dirs():
        index = Path(folder) / INDEX_FILE
        if index.is_file():
            data = json.loads(index.read_text())
            return {**{s: s for s in data["scenes"]}, **data.get("aliases", {})}
    return {}


def load_scene(name: str | Path, *, wads_dir: Path | None = None) -> Scene:
    """The scene called ``name`` (or at that ``.cfg``/``.json`` path), building it if needed."""
    path = Path(name)
    if path.suffix in (".cfg", ".json", ".wad") and path.exists():
        return _scene_at(path.with_suffix(".cfg"))
    folders = [Path(wads_dir)] if wads_dir else default_wads_dirs()
    for folder in folders:
        scene = list_scenes(folder).get(str(name), str(name))
        if (folder / f"{scene}.json").is_file() and (folder / f"{scene}.cfg").is_file():
            return _scene_at(folder / f"{scene}.cfg")
    for folder in folders:
        plans = folder.parent / "plans"
        matches = [p for p in find_plans(plans) if p.stem == str(name)] if plans.is_dir() else []
        if matches:
            result = build_scene(matches[0], folder)
            if not result.ok:
                raise SceneNotFoundError(f"scene {name!r}: building it failed: {result.error}")
            return _scene_at(folder / f"{name}.cfg")
    known = sorted(list_scenes(wads_dir))
    hint = f" (known: {', '.join(known[:8])}{' ...' if len(known) > 8 else ''})" if known else ""
    raise SceneNotFoundError(
        f"scene {str(name)!r} not found in {', '.join(str(f) for f in folders)}{hint}; "
        "build scenes with `vin build-wads plans/ --out wads/`"
    )


def _scene_at(config: Path) -> Scene:
    info = read_scene_info(config.with_suffix(".json"))
    # An alias config (1bed.cfg) carries the alias name but the scene's metadata.
    return Scene(name=config.stem, config=config.resolve(), info=info)

"""Finding a built scene by name: ``wads/<name>.cfg`` + ``.wad`` + ``.json``.

Names are resolved in a wads folder (argument, ``$VIN_DOOM_WADS``, ``./wads``,
then the repository's own ``wads/``), through the aliases of its
``index.json`` (``1bed`` -> ``1bed-01``). A name that is not built but has a
plan in the matching ``plans/`` folder is built on the spot.

A *scene set* (``4bed-*``, ``4bed-0[1-5]``, ``1bed-01,1bed-02``) names several
scenes at once, for training over many plans and evaluating on held-out ones:
`resolve_scenes` turns it into scene names.
"""

from __future__ import annotations

import fnmatch
import json
import os
from dataclasses import dataclass
from pathlib import Path

from vin_doom.build.scenes import INDEX_FILE, build_scene, find_plans
from vin_doom.data import SHIPPED_WADS
from vin_doom.doom.scenario import SceneInfo, read_scene_info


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
    candidates += [Path.cwd() / "wads", SHIPPED_WADS]
    return candidates


def _index_file(wads_dir: Path | None = None) -> Path | None:
    """The index of the first wads folder that has one."""
    for folder in [wads_dir] if wads_dir else default_wads_dirs():
        index = Path(folder) / INDEX_FILE
        if index.is_file():
            return index
    return None


def list_scenes(wads_dir: Path | None = None) -> dict[str, str]:
    """Every scene and alias in the first wads folder that has an index: name -> scene."""
    index = _index_file(wads_dir)
    if index is None:
        return {}
    data = json.loads(index.read_text())
    return {**{s: s for s in data["scenes"]}, **data.get("aliases", {})}


#: Characters that make a scene argument a set: a list separator or an fnmatch glob.
SET_CHARACTERS = ",*?["


def is_scene_set(name: str | Path) -> bool:
    """True if ``name`` is a scene set (a comma list or a glob), not one scene or path."""
    return isinstance(name, str) and any(c in name for c in SET_CHARACTERS)


def resolve_scenes(pattern: str, wads_dir: Path | None = None) -> list[str]:
    """The scene names of ``pattern``: comma-separated names and fnmatch globs.

    Globs match the scene names of the index (``4bed-*``, never the aliases, so a set
    holds each plan once); a plain name, alias or path stays as it is (`load_scene`
    resolves it later, and may build it). Sorted and de-duplicated, so the same set is
    the same list whatever order it was written in. A glob that matches nothing raises
    `SceneNotFoundError` (a typo would otherwise silently shrink the set).
    """
    parts = [part.strip() for part in str(pattern).split(",")]
    if not any(parts):
        raise ValueError(f"scene set {pattern!r} names no scene")
    index = list_scenes(wads_dir)
    scenes = sorted(name for name, scene in index.items() if name == scene)
    found: set[str] = set()
    for part in filter(None, parts):
        if not any(c in part for c in "*?["):
            found.add(part)
            continue
        matches = [name for name in scenes if fnmatch.fnmatchcase(name, part)]
        if not matches:
            index_file = _index_file(wads_dir)
            where = (
                f"{index_file} ({len(scenes)} scenes: {scenes[0]} ... {scenes[-1]})"
                if index_file and scenes
                else f"{wads_dir or 'the wads folders'} (no {INDEX_FILE} with scenes)"
            )
            raise SceneNotFoundError(f"scene pattern {part!r} matches no scene in {where}")
        found.update(matches)
    return sorted(found)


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

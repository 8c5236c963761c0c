"""Where built scenes live: the wads folders in lookup order, and each folder's index.

A scene name is looked up, in this order, in the folder the caller names (``--wads``,
``wads_dir=``), else in ``$VIN_DOOM_WADS``, ``./wads`` and the scenes shipped with
vin-doom. A folder's ``index.json`` lists its scenes and the aliases of the canonical
ones (``1bed`` -> ``1bed-01``). Finding never builds: `vin_doom.build.scenes.build_missing`
does that, where a command asks for it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from vin_doom.data import SHIPPED_WADS

INDEX_FILE = "index.json"
#: The environment variable naming a wads folder to look in before ``./wads``.
WADS_VARIABLE = "VIN_DOOM_WADS"


class SceneNotFoundError(FileNotFoundError):
    """No built scene of that name (and, where building was asked for, no plan for it)."""


def wads_dirs(wads_dir: Path | None = None) -> list[Path]:
    """The folders a scene name is looked up in, first match wins."""
    if wads_dir is not None:
        return [Path(wads_dir)]
    folders = [Path(os.environ[WADS_VARIABLE])] if os.environ.get(WADS_VARIABLE) else []
    return [*folders, Path.cwd() / "wads", SHIPPED_WADS]


def index_file(wads_dir: Path | None = None) -> Path | None:
    """The index of the first lookup folder that has one."""
    for folder in wads_dirs(wads_dir):
        index = folder / INDEX_FILE
        if index.is_file():
            return index
    return None


def list_scenes(wads_dir: Path | None = None) -> dict[str, str]:
    """Every scene and alias in the first lookup folder that has an index: name -> scene."""
    index = index_file(wads_dir)
    if index is None:
        return {}
    data = json.loads(index.read_text())
    return {**{s: s for s in data["scenes"]}, **data.get("aliases", {})}


def find_scene_config(name: str | Path, wads_dir: Path | None = None) -> Path | None:
    """The ``.cfg`` of scene ``name`` (a name, an alias, or a path to its ``.cfg``/``.json``/
    ``.wad``) in the first lookup folder that has it, or None."""
    path = Path(name)
    if path.suffix in (".cfg", ".json", ".wad") and path.exists():
        return path.with_suffix(".cfg")
    for folder in wads_dirs(wads_dir):
        scene = list_scenes(folder).get(str(name), str(name))
        if (folder / f"{scene}.json").is_file() and (folder / f"{scene}.cfg").is_file():
            return folder / f"{scene}.cfg"
    return None


def not_found(name: str | Path, wads_dir: Path | None = None) -> SceneNotFoundError:
    """The error for a scene that no lookup folder has: where it looked, and how to build."""
    known = sorted(list_scenes(wads_dir))
    hint = f" (known: {', '.join(known[:8])}{' ...' if len(known) > 8 else ''})" if known else ""
    folders = ", ".join(str(f) for f in wads_dirs(wads_dir))
    return SceneNotFoundError(
        f"scene {str(name)!r} not found in {folders}{hint}; "
        "build scenes with `vin build-wads plans/ --out wads/`"
    )

"""The package's shape: stages import only downward, no import cycles, short functions.

Read from the source with `ast`, so imports inside functions count as much as those at
the top of a module. pyproject's import-linter contract states the same layers for
`lint-imports`; this test also covers the command line, which lives outside vin_doom/.
"""

from __future__ import annotations

import ast
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import REPO

#: Top to bottom; a stage may import the stages below it, never one above or beside it.
LAYERS = (
    ("cli",),
    ("experiments",),
    ("agents",),
    ("envs", "build"),
    ("doom",),
    ("world",),
    ("plans",),
    ("data", "files", "signals"),
)
#: Entry points above every stage: the package's registration and ``python -m vin_doom``.
ENTRY_POINTS = {"vin_doom", "vin_doom.__main__"}
MAX_LINES = 80
#: The plan generator draws whole pictures in one function: allowed a little more.
MAX_LINES_DRAWING = 120
DRAWING_MODULES = {"vin_doom.plans.generator"}


def package_modules() -> dict[str, Path]:
    """Every module of the installed package: vin_doom/ and cli/ (as vin_doom.cli)."""
    modules = {}
    for root, prefix in ((REPO / "vin_doom", "vin_doom"), (REPO / "cli", "vin_doom.cli")):
        for path in sorted(root.rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join([prefix, *parts])] = path
    return modules


MODULES = package_modules()


def imports_of(name: str, path: Path) -> Iterator[tuple[str, int]]:
    """(imported vin_doom module, line) for every import in the module, at any depth."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [f"{base}.{alias.name}" for alias in node.names] + [base]
        else:
            continue
        for target in targets:
            module = _known_module(target)
            if module is not None and module != name:
                yield module, node.lineno


def _known_module(target: str) -> str | None:
    """The longest package module that ``target`` names (``a.b.c`` -> ``a.b`` if c is a name)."""
    while target:
        if target in MODULES:
            return target
        target = target.rpartition(".")[0]
    return None


def stage_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and module not in ENTRY_POINTS else None


def layer_index(stage: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if stage in layer)


GRAPH = {name: set(dict(imports_of(name, path))) for name, path in MODULES.items()}


def test_every_module_belongs_to_a_stage():
    stages = {stage for layer in LAYERS for stage in layer}
    unplaced = [m for m in MODULES if m not in ENTRY_POINTS and stage_of(m) not in stages]
    assert unplaced == [], "add these to a stage folder (and to LAYERS and pyproject)"


def test_stages_import_only_downward():
    upward = []
    for name, path in MODULES.items():
        stage = stage_of(name)
        if stage is None:
            continue
        for target, line in imports_of(name, path):
            other = stage_of(target)
            if other is None or other == stage:
                continue
            if layer_index(other) <= layer_index(stage):
                upward.append(f"{path.relative_to(REPO)}:{line}: {name} imports {target}")
    assert upward == []


def test_the_library_never_imports_the_command_line():
    library = [m for m in MODULES if stage_of(m) != "cli" and m != "vin_doom.__main__"]
    offenders = [m for m in library if any(stage_of(t) == "cli" for t in GRAPH[m])]
    assert offenders == []


def test_no_import_cycles():
    cycles = [c for c in _strongly_connected(GRAPH) if len(c) > 1]
    assert cycles == []


def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's components of ``graph``, iteratively (no recursion limit)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                components.append(sorted(component))
    return components


def test_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert [c for c in _strongly_connected(graph) if len(c) > 1] == [["a", "b", "c"]]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_functions_are_short(name):
    limit = MAX_LINES_DRAWING if name in DRAWING_MODULES else MAX_LINES
    tree = ast.parse(MODULES[name].read_text())
    long = [
        f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > limit
    ]
    assert long == [], f"split these functions (at most {limit} lines)"


def test_pyproject_lists_every_package():
    import tomllib

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = {m for m, p in MODULES.items() if p.name == "__init__.py"}
    assert packages == set(config["packages"])


def test_the_readme_layout_names_every_stage_folder():
    layout = (REPO / "README.md").read_text().split("## Layout", 1)[1].split("\n## ", 1)[0]
    modules = ("cli", "files", "signals")  # the stages that are a module, not a folder
    folders = ["cli/"] + [
        f"vin_doom/{stage}/" for layer in LAYERS for stage in layer if stage not in modules
    ]
    assert [f for f in folders if f"`{f}" not in layout] == []
    stages = {
        p.name for p in (REPO / "vin_doom").iterdir() if p.is_dir() and p.name != "__pycache__"
    }
    assert stages == {stage for layer in LAYERS for stage in layer} - set(modules)


def test_the_top_level_is_the_project_cards():
    tracked = subprocess.run(
        ["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=False
    )
    if tracked.returncode != 0:
        pytest.skip(f"not a git checkout: {tracked.stderr.strip()}")
    top = {line.split("/", 1)[0] for line in tracked.stdout.splitlines()}
    card = {"pyproject.toml", "vin_doom", "wads", "plans", "cli", "tests", "LICENSE"}
    assert top == card | {"benchmarks", "docs", "README.md", ".ci", ".gitignore"}

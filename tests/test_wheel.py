"""An installed vin-doom works, not only a checkout: build the sdist and the wheel with
``python -m build``, install each into a fresh venv, and use it from an empty folder."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest
from conftest import REPO

MAKE_AN_ENV = """
import gymnasium as gym, vin_doom
env = gym.make("vin_doom/VIN-4bed-v0")
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(0)
env.close()
print(vin_doom.__file__)
print(env.unwrapped.scene.config)
"""


def _run(*args: str | Path, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    # Without the checkout's variables: a VIN_DOOM_WADS or PYTHONPATH would hide what the
    # install itself carries.
    env = {k: v for k, v in os.environ.items() if k not in ("VIN_DOOM_WADS", "PYTHONPATH")}
    result = subprocess.run(
        [str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return result


def _fresh_venv(folder: Path) -> Path:
    """A venv whose only vin-doom is the one installed into it; its dependencies come from
    this interpreter's site-packages (a path line, so no editable-install hook runs)."""
    venv.create(folder, with_pip=False)
    python = folder / "bin" / "python"
    purelib = _run(
        python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=folder
    ).stdout.strip()
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (Path(purelib) / "vin-doom-test-deps.pth").write_text("\n".join(sorted(ours)) + "\n")
    return python


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """The sdist, and the wheel built from it, as a user's ``python -m build`` makes them."""
    out = tmp_path_factory.mktemp("dist")
    _run(sys.executable, "-m", "build", "--no-isolation", "--outdir", out, REPO, cwd=out)
    return out


@pytest.mark.engine
@pytest.mark.parametrize("kind", ["whl", "tar.gz"])
def test_an_installed_package_runs_from_any_folder(dist, tmp_path, kind):
    (archive,) = dist.glob(f"vin_doom-*.{kind}")
    python = _fresh_venv(tmp_path / "venv")
    _run(
        sys.executable,
        "-m",
        "pip",
        "--python",
        python,
        "install",
        "--quiet",
        "--no-deps",
        "--no-build-isolation",
        archive,
        cwd=tmp_path,
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    module, config = _run(python, "-c", MAKE_AN_ENV, cwd=elsewhere).stdout.split()
    site = tmp_path / "venv" / "lib"
    assert Path(module).is_relative_to(site), f"{module} is not the installed package"
    assert Path(config).is_relative_to(site) and Path(config).name == "4bed-01.cfg"
    commands = _run(tmp_path / "venv" / "bin" / "vin", "--help", cwd=elsewhere).stdout
    assert all(c in commands for c in ("build-wads", "train", "eval", "play", "inspect"))
    assert not any(elsewhere.iterdir()), "the env left files in the working directory"


def test_the_wheel_carries_the_shipped_plans_and_scenes(dist):
    import zipfile

    (wheel,) = dist.glob("vin_doom-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    plans = [n for n in names if n.startswith("vin_doom/data/plans/")]
    scenes = [n for n in names if n.startswith("vin_doom/data/wads/") and n.endswith(".cfg")]
    assert len(plans) == len(list((REPO / "plans").iterdir()))
    assert len(scenes) == len(list((REPO / "wads").glob("*.cfg")))
    assert "vin_doom/cli/__init__.py" in names and not any(n.startswith("cli/") for n in names)

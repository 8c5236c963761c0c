"""The engine process: found, freed on close, killed with its parent, crashes reported."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from conftest import REPO, gone

from vin_doom.doom.engine import Engine, EngineCrashedError

pytestmark = pytest.mark.engine
WADS = REPO / "wads"


def test_close_ends_the_engine_process_and_leaves_no_files(in_tmp_cwd):
    engine = Engine(WADS / "1bed.cfg")
    assert engine.pid is not None and engine.alive()
    engine.game.new_episode()
    engine.close()
    assert not engine.alive() and gone(engine.pid)
    assert list(in_tmp_cwd.iterdir()) == []


def test_engine_dies_with_its_python_parent(tmp_path):
    """A ViZDoom child ignores SIGTERM and outlives a killed parent unless told not to."""
    script = (
        "import sys, time\n"
        "from vin_doom.doom.engine import Engine\n"
        f"engine = Engine({str(WADS / '1bed.cfg')!r})\n"
        "print(engine.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", script], cwd=tmp_path, stdout=subprocess.PIPE, text=True
    )
    try:
        pid = int(parent.stdout.readline())
        assert not gone(pid, within=0.2)
    finally:
        parent.kill()
        parent.wait()
    assert gone(pid), f"engine {pid} outlived its killed parent"


def test_crash_mid_episode_is_a_clear_error_and_reset_restarts(in_tmp_cwd):
    from vin_doom.envs.env import VinEnv  # imports ViZDoom: only where the engine runs

    env = VinEnv("1bed", wads_dir=WADS)
    try:
        env.reset(seed=0)
        env.step(0)
        pid = env.engine.pid
        os.kill(pid, signal.SIGKILL)
        assert gone(pid)
        with pytest.raises(EngineCrashedError, match=f"pid {pid}"):
            env.step(0)
        with pytest.raises(RuntimeError, match="reset"):
            env.step(0)
        env.reset(seed=1)
        assert env.engine.pid != pid and env.engine.alive()
        env.step(1)
        # Killed between episodes: reset notices and starts a new engine.
        os.kill(env.engine.pid, signal.SIGKILL)
        assert gone(env.engine.pid)
        env.reset(seed=2)
        env.step(2)
    finally:
        env.close()

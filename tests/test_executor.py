"""Where an experiment's runs go (`vin_doom.experiments.executors`): the stages in order on
any executor, the settings that pick one, and a tiny ``--scratch`` on a local Ray instance
with the local pool's outputs.

Ray is an optional extra (``pip install 'vin-doom[ray]'``) that ``.[test]`` does not
install: without it the Ray tests skip, saying so.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import csv
import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest

from vin_doom.experiments import paper
from vin_doom.experiments.config import ExperimentConfig
from vin_doom.experiments.executors import ExecutorError, check_reachable, in_folder

#: progress.csv columns that measure this machine, not the training.
TIMING = ("wall_time", "sps", "fps")


class Threads:
    """An executor of threads that logs what it was given and when each call ended."""

    def __init__(self) -> None:
        self.pool = concurrent.futures.ThreadPoolExecutor(2)
        self.log: list[tuple[str, str, int]] = []

    def submit(self, fn, /, *args, cpus=1, gpus=0):
        name = args[0].out.name
        self.log.append(("submit", name, cpus))

        def call():
            result = fn(*args)
            self.log.append(("done", name, cpus))  # before the future says it is done
            return result

        return self.pool.submit(call)


def fake_run(spec: paper.RunSpec, config: ExperimentConfig, progress: bool = False) -> Path:
    spec.out.mkdir(parents=True, exist_ok=True)
    if spec.tutor is not None:
        assert spec.tutor.is_file(), "a run started before its tutor finished"
    (spec.out / "policy.pt").write_text("trained")
    return spec.out


def test_tutors_finish_before_any_run_that_needs_them_is_submitted(tmp_path, monkeypatch):
    threads = Threads()
    monkeypatch.setattr(paper, "run_one", fake_run)
    monkeypatch.setattr(paper, "_executor", lambda config: contextlib.nullcontext(threads))
    monkeypatch.setattr(paper, "_finish", lambda *args, **kwargs: None)
    train = dataclasses.replace(ExperimentConfig().train, num_envs=3)
    config = ExperimentConfig(train=train, seeds=2, runs_dir=tmp_path, models=("a2c", "ats"))
    paper.transfer(["2bed:1bed", "3bed:1bed"], config)
    tutors = {f"ats-{source}-f{config.tutor_budget}" for source in ("2bed", "3bed")}
    first_target = next(i for i, (_, name, _) in enumerate(threads.log) if name not in tutors)
    assert {name for _, name, _ in threads.log[:first_target]} == tutors
    assert len(threads.log[:first_target]) == 4  # both submitted, both done
    assert len(threads.log) == 2 * (2 + 2 * 2 * 2) and {c for *_, c in threads.log} == {3}


def test_a_run_whose_checkpoint_is_not_on_this_machine_stops_the_experiment(tmp_path, monkeypatch):
    monkeypatch.setattr(paper, "run_one", lambda spec, config: spec.out)  # wrote elsewhere
    config = ExperimentConfig(runs_dir=tmp_path)
    spec = paper.scratch_specs("1bed", config, tmp_path / "x")[0]
    executor = Threads()
    with pytest.raises(ExecutorError, match="filesystem that this machine shares"):
        paper.run_all([spec], config, executor=executor)  # type: ignore[arg-type]


def task_view() -> tuple[str, str | None, str | None]:
    return os.getcwd(), os.getenv("VIN_SET"), os.getenv("VIN_UNSET")


def test_a_task_runs_in_its_submitters_folder_and_variables_and_leaves_the_worker_as_it_was(
    tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # and back after
    monkeypatch.setenv("VIN_SET", "before")
    monkeypatch.setenv("VIN_UNSET", "before")
    assert in_folder("/", {"VIN_SET": "1", "VIN_UNSET": None}, task_view) == ("/", "1", None)
    assert task_view() == (str(tmp_path), "before", "before")


def test_a_node_without_the_working_folder_is_one_clear_error(tmp_path):
    with pytest.raises(ExecutorError, match="a filesystem every node shares"):
        in_folder(str(tmp_path / "elsewhere"), {}, os.getcwd)


def test_a_ray_address_where_nothing_listens_is_refused_at_once():
    with socket.socket() as closed:
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
    with pytest.raises(ConnectionError, match="refused"):
        check_reachable(f"127.0.0.1:{port}")
    for left_to_ray in (None, "auto", "ray://head:10001"):
        check_reachable(left_to_ray)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"executor": "slurm"}, "unknown executor 'slurm'"),
        ({"ray_address": "auto"}, "choose executor ray"),
        ({"executor": "ray", "jobs": 2}, "jobs bounds the local pool"),
    ],
)
def test_executor_settings_that_cannot_run_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        ExperimentConfig(**changes).check()


def test_the_summary_names_the_executor_where_it_is_not_the_local_pool():
    assert "executor" not in ExperimentConfig().settings()
    ray = ExperimentConfig(executor="ray", ray_address="auto").settings()
    assert ray["executor"] == "ray" and "ray_address" not in ray


def test_cli_executor_options_land_in_the_config(tmp_path, monkeypatch):
    from typer.testing import CliRunner
    from vin_doom.cli import app

    seen = {}

    def fake_scratch(sets, config, out=None, *, say):
        seen.update(sets=sets, config=config)
        (tmp_path / "summary.md").write_text("## summary\n")
        return tmp_path

    monkeypatch.setattr(paper, "scratch", fake_scratch)
    args = ["eval", "--scratch", "1bed", "--executor", "ray", "--ray-address", "ray://head:10001"]
    result = CliRunner().invoke(app, [*args, "--runs", str(tmp_path / "runs")])
    assert result.exit_code == 0, result.output
    assert seen["config"].executor == "ray" and seen["config"].ray_address == "ray://head:10001"


def test_cli_ray_executor_without_ray_is_one_line_naming_the_extra(tmp_path):
    from conftest import error_lines, vin

    hidden = tmp_path / "no-ray" / "ray"  # first on the path: `import ray` fails as if absent
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'ray'\")\n")
    result = vin(
        "eval", "--scratch", "1bed", "--executor", "ray", "--runs", str(tmp_path / "runs"),
        cwd=tmp_path, env={"PYTHONPATH": str(hidden.parent)},
    )  # fmt: skip
    assert result.returncode == 1
    assert error_lines(result) == [result.stderr.strip()]
    assert "pip install 'vin-doom[ray]'" in result.stderr
    assert not list(tmp_path.rglob("checkpoint.pt"))


# -- the local pool stopped -------------------------------------------------------------

#: Calls for a pool's workers (a module of their own, so that the fork server's workers can
#: import them): ``hold`` runs until stopped and notes the stop.
POOL_CALLS = """
import time
from pathlib import Path

def quick(folder):
    time.sleep(1)  # long enough that the next call starts a second worker

def hold(folder, name):
    Path(folder, name + ".started").touch()
    try:
        time.sleep(120)
    except KeyboardInterrupt as stop:
        Path(folder, name + ".stopped").write_text(type(stop).__name__)
        raise
"""
#: An experiment's shape: SIGTERM as `Terminated`, the pool's stop, exit 143.
POOL_MAIN = """
import sys, time
from pathlib import Path
import calls
from vin_doom.experiments.executors import open_executor
from vin_doom.signals import terminate_as_interrupt

folder, case = Path(sys.argv[1]), sys.argv[2]
try:
    with terminate_as_interrupt(), open_executor("local", 2) as pool:
        if case == "idle":  # one worker idle when the stop comes
            quick, held = pool.submit(calls.quick, folder), pool.submit(calls.hold, folder, "a")
            quick.result()
            (folder / "idle").touch()
            held.result()
        else:  # two calls held and one queued behind them
            futures = [pool.submit(calls.hold, folder, name) for name in "abc"]
            futures[0].result()
except KeyboardInterrupt:
    sys.exit(143)
"""


@pytest.mark.parametrize(("case", "ready", "stopped"), [
    ("idle", ["idle", "a.started"], ["a"]),
    ("queued", ["a.started", "b.started"], ["a", "b"]),
], ids=["an-idle-worker", "a-queued-call"])  # fmt: skip
def test_sigterm_stops_the_pools_calls_and_starts_no_other(tmp_path, case, ready, stopped):
    """Each call under way meets Ctrl-C (a run checkpoints there) and ends; a call queued
    behind never starts; an idle worker waits for the pool's end instead of leaving at
    once, which would break the pool and have it kill the others mid-checkpoint."""
    (tmp_path / "calls.py").write_text(POOL_CALLS)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    process = subprocess.Popen(
        [sys.executable, "-c", POOL_MAIN, str(tmp_path), case],
        cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not all((tmp_path / name).exists() for name in ready):
        assert process.poll() is None and time.monotonic() < deadline, process.stderr.read()
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143 and "Traceback" not in stderr, stderr
    notes = {p.stem: p.read_text() for p in tmp_path.glob("*.stopped")}
    assert notes == dict.fromkeys(stopped, "Terminated")
    assert not (tmp_path / "c.started").exists()


# -- on a local Ray instance ------------------------------------------------------------


def test_without_an_address_the_executor_starts_its_own_instance():
    # Not the last `ray start` cluster Ray would look up by itself (its address stays in
    # Ray's temp folder after that cluster is gone; here a stale one is written there).
    pytest.importorskip("ray", reason="Ray is the optional extra vin-doom[ray]")
    with tempfile.TemporaryDirectory(prefix="ray", dir="/tmp") as folder:  # sockets: short
        _start_without_an_address(Path(folder))


def _start_without_an_address(temp: Path) -> None:
    (temp / "ray").mkdir()
    (temp / "ray" / "ray_current_cluster").write_text("192.0.2.2:6399")  # TEST-NET: nobody
    script = (
        "from vin_doom.experiments.executors import RayExecutor\n"
        "with RayExecutor() as executor:\n"
        "    print(executor.submit(sum, [1, 2]).result(), executor.largest_node())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"} | {"RAY_TMPDIR": str(temp)}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=180
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[0] == "3" and int(done.stdout.split()[1]) >= 1


@pytest.fixture(scope="module")
def ray_instance():
    """A local Ray instance of 2 CPUs for this module's tests, or skip saying why."""
    ray = pytest.importorskip("ray", reason="Ray is the optional extra vin-doom[ray]")
    try:
        ray.init(
            address="local", num_cpus=2, include_dashboard=False, object_store_memory=100 * 2**20
        )
    except Exception as error:  # no /dev/shm, too little memory, ...
        pytest.skip(f"a local Ray instance cannot start here: {error}")
    yield ray
    ray.shutdown()


def test_ray_tasks_run_in_the_submitters_folder_and_raise_their_own_errors(
    ray_instance, tmp_path, monkeypatch
):
    from vin_doom.experiments.executors import RayExecutor

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("VIN_DOOM_WADS", "wads-here")
    with RayExecutor() as executor:
        assert executor.submit(os.getcwd).result() == str(tmp_path)
        assert executor.submit(os.environ.get, "VIN_DOOM_WADS").result() == "wads-here"
        assert executor.submit(sum, [1, 2], cpus=64).result() == 3  # asks for 2, not 64
        with pytest.raises(ValueError, match="invalid literal"):  # not Ray's wrapper
            executor.submit(int, "x").result()
    assert ray_instance.is_initialized()  # the caller's instance is the caller's to stop


def comparable(out: Path) -> dict[str, Any]:
    """An experiment's outputs as equal runs give them: folders relative, timings out."""
    summary = json.loads((out / "summary.json").read_text().replace(str(out), "OUT"))
    for name in ("jobs", "executor", "runs_dir"):
        summary["settings"].pop(name, None)
    outputs: dict[str, Any] = {"summary": json.dumps(summary)}  # NaN as text: equal to NaN
    for progress in sorted(out.glob("*/*/progress.csv")):
        with progress.open() as rows:
            table = [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(rows)]
        evaluation = json.loads((progress.parent / "eval.json").read_text())
        evaluation.pop("checkpoint")
        run = str(progress.parent.relative_to(out))
        outputs[run] = {"progress": table, "eval": json.dumps(evaluation, sort_keys=True)}
    return outputs


@pytest.mark.engine
def test_ray_scratch_has_the_local_pools_outputs(ray_instance, tmp_path):
    import torch
    from test_experiments import tiny

    from vin_doom.agents.checkpoint import load_checkpoint

    def config(folder: str, **changes: Any) -> ExperimentConfig:
        return dataclasses.replace(tiny(tmp_path / folder, **changes), seeds=2, models=("a2c",))

    local = paper.scratch(["1bed"], config("local", jobs=2))
    ray = paper.scratch(["1bed"], config("ray", executor="ray"))
    assert sorted(p.name for p in (ray / "1bed").iterdir()) == ["a2c-s0", "a2c-s1"]
    for name in ("curves.png", "success.png", "summary.md"):
        assert (ray / name).stat().st_size > 0
    expected = comparable(local)
    assert list(expected) == ["summary", "1bed/a2c-s0", "1bed/a2c-s1"]
    assert comparable(ray) == expected
    weights = {
        (where, run): load_checkpoint(where / "1bed" / run / "checkpoint.pt")["model_state"]
        for where in (local, ray)
        for run in ("a2c-s0", "a2c-s1")
    }
    for run in ("a2c-s0", "a2c-s1"):  # the same training, bit for bit
        mine, theirs = weights[local, run], weights[ray, run]
        assert mine.keys() == theirs.keys() and all(torch.equal(mine[k], theirs[k]) for k in mine)
    first, second = weights[ray, "a2c-s0"], weights[ray, "a2c-s1"]
    assert not all(torch.equal(first[k], second[k]) for k in first)  # seeds differ

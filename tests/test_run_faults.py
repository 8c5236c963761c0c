"""Where runs write, under faults: the run folder's lock, output locations that cannot be
written (a file, a read-only folder, a full disk), implausible checkpoints, leftovers of a
killed save, error lines that never wrap, and Ctrl-C while `vin train` starts (issue 14,
items 5-7). The command line's behaviour is tested on real `vin` subprocesses."""

from __future__ import annotations

import csv
import errno
import importlib
import logging
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import error_lines, gone, vin
from test_train_cli import SMALL_RUN, descendants, training_started
from typer.testing import CliRunner

from vin_doom.agents.checkpoint import (
    CONFIG_LIMITS,
    CheckpointError,
    build_model,
    load_checkpoint,
    model_from_checkpoint,
    save_checkpoint,
)
from vin_doom.agents.config import A2CConfig
from vin_doom.agents.progress import (
    LOCK_NAME,
    PROGRESS_NAME,
    ConsoleHandler,
    ProgressLog,
    append_row,
    run_folder,
)
from vin_doom.files import LockedError

VIN = shutil.which("vin") or str(Path(sys.executable).with_name("vin"))
#: A `vin` subprocess that must not hang a test.
TIMEOUT = 60


def _one_error(result: subprocess.CompletedProcess) -> str:
    """The single line of a failed command's stderr, an ``error:`` line (else the test fails)."""
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    assert error_lines(result) == [result.stderr.strip()], result.stderr
    return result.stderr.strip()


def _rows(run: Path) -> list[dict[str, str]]:
    with (run / PROGRESS_NAME).open(newline="") as file:
        return list(csv.DictReader(file))


# -- the run folder's lock ----------------------------------------------------------------


def _holder(folder: Path) -> subprocess.Popen:
    """Another process holding ``folder`` with `run_folder`, returned once it holds it."""
    code = (
        "import sys, time; from vin_doom.agents.progress import run_folder\n"
        "with run_folder(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)\n"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code, str(folder)], stdout=subprocess.PIPE, text=True
    )
    assert holder.stdout is not None and holder.stdout.readline() == "held\n"
    return holder


def test_run_folder_refuses_another_process_and_not_this_one(tmp_path):
    run = tmp_path / "run"
    holder = _holder(run)
    try:
        refused = rf"{LOCK_NAME}: in use by PID {holder.pid} on "
        with pytest.raises(LockedError, match=refused), run_folder(run):
            pass
    finally:
        holder.kill()
        holder.wait(timeout=10)
    with run_folder(run), run_folder(run):  # the holder died: the kernel let its lock go
        (run / "file").write_text("x")
    assert sorted(p.name for p in run.iterdir()) == [LOCK_NAME, "file"]


def test_run_folder_leaves_no_trace_of_a_run_that_wrote_nothing(tmp_path):
    made, existing = tmp_path / "made", tmp_path / "existing"
    existing.mkdir()
    for folder in (made, existing):
        with run_folder(folder):
            assert (folder / LOCK_NAME).is_file()
    assert not made.exists() and list(existing.iterdir()) == []


def test_a_held_run_folder_stops_the_log_before_it_writes(tmp_path):
    """The library's own hold (`ProgressLog`, as the experiments' runs open it)."""
    run = tmp_path / "run"
    run.mkdir()
    (run / PROGRESS_NAME).write_text("update\n1\n")
    holder = _holder(run)
    try:
        config = A2CConfig(out=str(run))
        with pytest.raises(LockedError, match=f"PID {holder.pid}"):
            ProgressLog(config, 0, keep_until=None, bar=False)
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert (run / PROGRESS_NAME).read_text() == "update\n1\n"
    assert sorted(p.name for p in run.iterdir()) == [LOCK_NAME, PROGRESS_NAME]


@pytest.mark.engine
def test_a_second_train_on_one_out_is_refused_and_resume_works_once_the_first_dies(tmp_path):
    run = tmp_path / "run"
    args = [*SMALL_RUN, "--checkpoint-every", "2", "--out", str(run)]
    first = training_started([*args, "--frames", "10000000"], run, tmp_path)
    try:
        assert first.poll() is None, first.stderr.read() if first.stderr else ""
        second = vin(*args, "--frames", "400", "--resume", cwd=tmp_path, timeout=TIMEOUT)
        line = _one_error(second)
        assert line.startswith(f"error: --out {run}: another run writes here")
        assert f"in use by PID {first.pid} on " in line
        assert first.poll() is None, "the refused run stopped the first one"
    finally:
        first.kill()
        first.communicate(timeout=TIMEOUT)
    rows = _rows(run)  # the first run's rows alone: one header, updates in order
    assert [int(r["update"]) for r in rows] == list(range(1, len(rows) + 1))
    saved = int(torch.load(run / "checkpoint.pt", weights_only=True)["update"])
    frames = (saved + 2) * 2 * 5 * 4  # two more updates
    resumed = vin(*args, "--frames", str(frames), "--resume", cwd=tmp_path, timeout=TIMEOUT)
    assert resumed.returncode == 0, resumed.stderr
    assert torch.load(run / "checkpoint.pt", weights_only=True)["update"] == saved + 2
    assert [int(r["update"]) for r in _rows(run)] == list(range(1, saved + 3))


# -- output locations ---------------------------------------------------------------------


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_train_out_on_a_file_is_one_line(tmp_path, where):
    (tmp_path / "afile").write_text("keep")
    out = tmp_path / "afile" if where == "a file" else tmp_path / "afile" / "run"
    line = _one_error(vin("train", "--out", str(out), cwd=tmp_path, timeout=TIMEOUT))
    reason = "is a file, not a folder"
    expected = f"{reason}" if where == "a file" else f"{tmp_path / 'afile'} {reason}"
    assert line == f"error: --out {out}: {expected}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
    assert (tmp_path / "afile").read_text() == "keep"


def _read_only(folder: Path) -> list[str]:
    """A command prefix under which ``folder`` is read-only, even for root (a read-only
    bind mount in a private mount namespace); skips the test where neither works."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return []
    script = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && exec "$@"'
    probe = ["unshare", "-m", "sh", "-c", script, str(folder), "touch", str(folder / "x")]
    try:
        result = subprocess.run(probe, capture_output=True, text=True, timeout=10)
    except FileNotFoundError:
        pytest.skip("root without unshare(1): no read-only folder to test with")
    if "Read-only file system" not in result.stderr:
        pytest.skip(f"root, and no read-only bind mount here: {result.stderr.strip()}")
    return probe[:6]


@pytest.mark.parametrize("command", ["train", "eval --json", "inspect --mask-out"])
def test_a_read_only_output_is_one_line(tmp_path, command):
    folder = tmp_path / "ro"
    folder.mkdir()
    (tmp_path / "rooms.txt").write_text("XXXXX\nX  GX\nXXXXX\n")
    prefix = _read_only(folder)
    out = folder / "out"
    args = {
        "train": ["train", "--out", str(out)],
        "eval --json": ["eval", "--checkpoint", "none.pt", "--json", str(out)],
        "inspect --mask-out": ["inspect", "rooms.txt", "--mask-out", str(out)],
    }[command]
    result = subprocess.run(
        [*prefix, VIN, *args], cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT
    )
    option = args[-2]
    assert _one_error(result).startswith(f"error: {option} {out}: {folder} is not writable")
    assert list(folder.iterdir()) == []


def _full_disk(limit: int):
    """``preexec_fn``: files of at most ``limit`` bytes, as a disk that fills up (EFBIG)."""

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a dead process

    return limited


@pytest.mark.engine
def test_train_on_a_full_disk_is_one_line_naming_the_checkpoint(tmp_path):
    run = tmp_path / "run"
    result = subprocess.run(
        [VIN, *SMALL_RUN, "--frames", "400", "--out", str(run)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        preexec_fn=_full_disk(1_000_000),  # a checkpoint is 10 MB, the rest far less
    )
    line = error_lines(result)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert line == [f"error: {run / 'checkpoint.pt'}: File too large"], result.stderr
    assert not list(run.glob(".*.part")) and not (run / "checkpoint.pt").exists()


def test_a_save_on_a_full_disk_names_the_checkpoint_and_keeps_the_last_one(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    model, config = _model()
    save = {"model": model, "optimizer": torch.optim.Adam(model.parameters()), "config": config}
    save_checkpoint(path, **save, update=1, agent_steps=1, game_frames=4, wall_time=0.0)

    def full(self, data):  # what a write to a full disk raises: no file name
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(OSError) as raised:
        save_checkpoint(path, **save, update=2, agent_steps=2, game_frames=8, wall_time=0.0)
    assert (raised.value.errno, raised.value.filename) == (errno.ENOSPC, str(path))
    monkeypatch.undo()
    assert load_checkpoint(path)["update"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]
    with pytest.raises(OSError) as raised:
        append_row(tmp_path / "no-folder" / PROGRESS_NAME, {"update": 1})
    assert raised.value.filename == str(tmp_path / "no-folder" / PROGRESS_NAME)


def test_eval_json_on_a_full_disk_is_one_line_naming_it(tmp_path, monkeypatch):
    """In-process, the evaluation replaced: the result's write fails as on a full disk."""
    from vin_doom.cli import app
    from vin_doom.cli import eval as eval_cli

    from vin_doom.agents import evaluate
    from vin_doom.build import scenes

    monkeypatch.setattr(evaluate, "evaluate", lambda *args, **kwargs: {"episodes": 1})
    monkeypatch.setattr(evaluate, "format_table", lambda result: ["1 episodes"])
    monkeypatch.setattr(scenes, "build_missing", lambda scene: None)
    monkeypatch.setattr(eval_cli, "start_env_server", lambda: None)

    def full(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "write_bytes", full)
    out = tmp_path / "result.json"
    args = ["eval", "--checkpoint", "x.pt", "--scene", "1bed", "--json", str(out)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1, result.output
    assert result.output.splitlines()[-1] == f"error: --json {out}: No space left on device"
    assert list(tmp_path.iterdir()) == []


def test_mask_out_names_the_mask_not_a_temporary_file(tmp_path, monkeypatch):
    """In-process: the mask's folder vanishes after the check (a failure while writing)."""
    from vin_doom.cli import app

    inspect_cli = importlib.import_module("vin_doom.cli.inspect")  # not the command `inspect`
    (tmp_path / "rooms.txt").write_text("XXXXX\nX  GX\nXXXXX\n")
    mask = tmp_path / "gone" / "mask.png"
    monkeypatch.setattr(inspect_cli, "check_output", lambda option, path: None)
    args = ["inspect", str(tmp_path / "rooms.txt"), "--mask-out", str(mask)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1, result.output
    assert result.output.splitlines()[-1] == f"error: --mask-out {mask}: No such file or directory"


# -- implausible checkpoints --------------------------------------------------------------


def _model(**changes) -> tuple[torch.nn.Module, dict]:
    config = A2CConfig(model="a2c", algo="a2c").as_dict()
    return build_model(config), {**config, **changes}


def _checkpoint_with(tmp_path: Path, **fields) -> Path:
    """A checkpoint whose config has ``fields`` (past their limits)."""
    model, config = _model(**fields)
    return save_checkpoint(
        tmp_path / "checkpoint.pt",
        model=model,
        optimizer=torch.optim.Adam(model.parameters()),
        config=config,
        update=1,
        agent_steps=1,
        game_frames=4,
        wall_time=0.0,
    )


@pytest.mark.parametrize(
    "field, value", [("frame_size", 100_000), ("stack", 10**6), ("frame_skip", 0), ("stack", "4")]
)
def test_a_config_field_past_its_limit_is_refused_before_any_allocation(tmp_path, field, value):
    path = _checkpoint_with(tmp_path, **{field: value})
    implausible = re.escape(f"{field}={value!r} is implausible")
    with pytest.raises(CheckpointError, match=rf"^{re.escape(str(path))}: .*{implausible}"):
        model_from_checkpoint(load_checkpoint(path))
    assert set(CONFIG_LIMITS) == {"frame_size", "stack", "frame_skip"}


def _no_terabytes() -> None:
    """``preexec_fn``: a regression allocating the 20 TB model fails fast, not by the OOM
    killer on a shared machine."""
    resource.setrlimit(resource.RLIMIT_AS, (32 << 30, 32 << 30))


def test_eval_of_an_implausible_checkpoint_is_one_line_naming_it_and_the_field(tmp_path):
    path = _checkpoint_with(tmp_path, frame_size=100_000)
    result = subprocess.run(
        [VIN, "eval", "--checkpoint", str(path), "--episodes", "1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        preexec_fn=_no_terabytes,
    )
    line = _one_error(result)
    assert line.startswith(f"error: {path}: ") and "frame_size=100000 is implausible" in line


# -- leftovers of a killed save -----------------------------------------------------------


def test_a_killed_save_s_temporary_file_goes_with_the_next_save(tmp_path):
    path = tmp_path / "checkpoint.pt"
    code = (
        "import os, signal, sys\nfrom pathlib import Path\nfrom vin_doom.files import atomic_path\n"
        "with atomic_path(Path(sys.argv[1])) as part:\n"
        "    part.write_bytes(b'x' * 100_000); os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    killed = subprocess.run([sys.executable, "-c", code, str(path)], timeout=TIMEOUT)
    assert killed.returncode == -signal.SIGKILL
    (stale,) = tmp_path.glob(".checkpoint.pt.*.part")
    others = [".checkpoint.pt.bak.abcd1234.part", ".progress.csv.abcd1234.part", "notes.part"]
    for name in others:
        (tmp_path / name).write_text("not the checkpoint's")
    model, config = _model()
    save_checkpoint(
        path,
        model=model,
        optimizer=torch.optim.Adam(model.parameters()),
        config=config,
        update=1,
        agent_steps=1,
        game_frames=4,
        wall_time=0.0,
    )
    assert not stale.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["checkpoint.pt", *others])


# -- error lines never wrap ---------------------------------------------------------------


def test_error_lines_never_wrap_whatever_the_width(tmp_path):
    (tmp_path / "afile").write_text("")
    long = tmp_path / "afile" / ("a-long-folder-name-" * 12) / "run"
    narrow = {"COLUMNS": "40"}
    line = _one_error(vin("train", "--out", str(long), cwd=tmp_path, env=narrow, timeout=60))
    assert line == f"error: --out {long}: {tmp_path / 'afile'} is a file, not a folder"
    plan = tmp_path / "two\nlines.png"  # a line break in a name is no second line either
    line = _one_error(vin("inspect", str(plan), cwd=tmp_path, env=narrow, timeout=60))
    assert line.startswith("error: ") and "two lines.png" in line


def test_log_messages_are_one_line_each(capsys):
    # Outside the package logger: an earlier in-process CLI test may have put the
    # package's own console handler there, which would print each line twice.
    logger = logging.getLogger("test_run_faults.console")
    logger.propagate = False
    handler = ConsoleHandler()
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        logger.warning("env 0: %s; it goes on", "x" * 200)
        logger.info("saved %s\ncontinue with --resume", "y" * 200)
    finally:
        logger.removeHandler(handler)
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        f"warning: env 0: {'x' * 200}; it goes on",
        f"saved {'y' * 200} continue with --resume",
    ]


# -- Ctrl-C while vin train starts -----------------------------------------------------------


def _children(pid: int) -> list[int]:
    listing = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in listing.split()]


def _fork_server(pid: int) -> int | None:
    for child in _children(pid):
        with open(f"/proc/{child}/cmdline", "rb") as file:
            if b"forkserver" in file.read():
                return child
    return None


def _started(process: subprocess.Popen, run: Path, stage: str) -> None:
    """Return once ``process`` (a `vin train`) reached ``stage``: its fork server started
    (``server``), importing what the workers need; the run folder locked (``lock``), the
    trainer importing torch; the first env worker started (``workers``)."""
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and process.poll() is None:
        server = _fork_server(process.pid)
        if stage == "server" and server:
            time.sleep(0.3)  # into its imports
            return
        if stage == "lock" and (run / LOCK_NAME).exists():
            return
        if stage == "workers" and server and _children(server):
            return
        time.sleep(0.02)
    pytest.fail(f"vin train did not reach {stage}")


@pytest.mark.engine
@pytest.mark.parametrize(
    "stage, signum, group",
    [
        ("server", signal.SIGINT, True),  # Ctrl-C: the whole process group
        ("server", signal.SIGINT, True),
        ("server", signal.SIGINT, False),  # SIGINT to vin alone
        ("lock", signal.SIGINT, True),
        ("workers", signal.SIGINT, True),
        ("workers", signal.SIGTERM, False),
    ],
)
def test_ctrl_c_while_train_starts_is_one_line_and_no_traceback(tmp_path, stage, signum, group):
    run = tmp_path / "run"
    process = subprocess.Popen(
        [VIN, *SMALL_RUN, "--frames", "10000000", "--out", str(run)],
        cwd=tmp_path,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own group, as a shell's foreground job
    )
    below: set[int] = set()
    try:
        _started(process, run, stage)
        below = descendants(process.pid)
        (os.killpg if group else os.kill)(process.pid, signum)
        _, stderr = process.communicate(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == (130 if signum == signal.SIGINT else 143), stderr
    assert "Traceback" not in stderr and "Error" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    what = "interrupted" if signum == signal.SIGINT else "terminated"
    if (run / "checkpoint.pt").exists():  # the trainer had started: it saved and says so
        # under load the first update may finish before the signal lands
        assert any(re.match(rf"{what} at update \d+: saved ", line) for line in lines), stderr
    else:
        assert lines == [f"{what}: before the first update; nothing written to {run}"]
        assert not run.exists()
    left = [p for p in below if not gone(p, within=30)]
    assert not left, "processes of the interrupted run outlived it"

"""One training run over two processes (`vin_doom.agents.distributed`: torch.distributed over
gloo, DD-PPO style) on test_a2c.py's toy corridor, no ViZDoom. The ranks are spawned
processes of this machine that form one world, as torchrun's ranks do (its variables set).

Each launch costs a few seconds of process start, so one launch trains several runs.
"""

from __future__ import annotations

import csv
import multiprocessing
import os
import signal
import socket
import time
from pathlib import Path

import pytest
import torch
from gymnasium.vector import SyncVectorEnv
from gymnasium.wrappers import RecordEpisodeStatistics
from test_a2c import (  # the corridor and its helpers; _single_thread is an autouse fixture
    Corridor,
    _single_thread,  # noqa: F401
    config,
    run,
)

from vin_doom.agents import distributed
from vin_doom.agents.checkpoint import CHECKPOINT_NAME, load_checkpoint
from vin_doom.agents.config import A2CConfig
from vin_doom.agents.distributed import World, launched
from vin_doom.agents.trainer import train

RANKS = 2
ENVS = 2  # per rank; the run has RANKS * ENVS
STEPS = 5  # config()'s: agent steps per env and update
#: Frames (frame skip 1) of ``updates`` updates of the whole run.
FRAMES = RANKS * ENVS * STEPS
#: The runs compared with one process holding both ranks' envs (their config overrides).
#: Their gradients agree up to rounding (the sums run in another order), but Adam's first
#: steps are about +-lr for any gradient much larger than its epsilon, so a component whose
#: gradient is near zero takes a step of either sign from rounding alone. An epsilon of 1
#: makes its steps proportional to the gradients, and the comparison one of gradients.
AS_ONE = {
    "a2c": {"algo": "a2c", "adam_eps": 1.0},  # overlapped (config()'s default)
    "a2c-sync-normalized": {
        "algo": "a2c",
        "overlap": False,
        "normalize_advantages": True,
        "adam_eps": 1.0,
    },
    # The return statistics summed over the ranks: one process's, and its rewards.
    "a2c-reward-norm": {"algo": "a2c", "reward_norm": True, "adam_eps": 1.0},
    # The advantage statistics summed over the ranks: one process's.
    "a2c-advantage-ema": {"algo": "a2c", "advantage_ema": 0.2, "adam_eps": 1.0},
    # The curriculum's episodes counted from every rank: one process's share and starts.
    "a2c-curriculum": {"algo": "a2c", "curriculum": True, "curriculum_start": 0.2, "adam_eps": 1.0},
    # One minibatch, one epoch: the update one process makes, whatever the permutation.
    "ppo-one-minibatch": {"algo": "ppo", "num_minibatches": 1, "update_epochs": 1, "adam_eps": 1.0},
}
#: What the ranks' envs did: the progress.csv columns that one process's must equal.
EPISODES = ("game_frames", "episodes", "episodic_return", "episodic_length", "success_rate")
#: PPO as it trains, minibatches and KL stop: two ranks' minibatches are other samples than
#: one process's, so it is compared across the ranks alone.
PPO_MINIBATCHES = {"algo": "ppo", "num_minibatches": 4, "update_epochs": 2, "target_kl": 0.005}
UPDATES = 8


def rank_config(tmp_path: Path, name: str, updates: int, **overrides) -> A2CConfig:
    settings = {"frames": updates * FRAMES, "num_envs": ENVS, "checkpoint_every": 5}
    return config(tmp_path, name, **{**settings, **overrides})


def rank_train(cfg: A2CConfig, make_envs=None, **kwargs):
    return train(cfg, make_envs=make_envs or corridor_envs, progress=False, **kwargs)


def corridor_envs(cfg: A2CConfig) -> SyncVectorEnv:
    return SyncVectorEnv([lambda: RecordEpisodeStatistics(Corridor())] * cfg.num_envs)


class FailingEnvs(SyncVectorEnv):
    """The corridor's envs, on rank 1: at vector step ``at`` this process gets SIGINT
    (``interrupt``), is killed (``die``) or hangs (``hang``); its time then goes to a file."""

    def __init__(self, cfg: A2CConfig, how: str, at: int, note: Path) -> None:
        super().__init__([lambda: RecordEpisodeStatistics(Corridor())] * cfg.num_envs)
        self.how, self.at, self.note, self.calls = how, at, note, 0

    def step(self, actions):
        self.calls += 1
        if self.calls == self.at and distributed.launched().rank == 1:
            self.note.write_text(str(time.time()))
            if self.how == "interrupt":
                os.kill(os.getpid(), signal.SIGINT)
            elif self.how == "die":
                os.kill(os.getpid(), signal.SIGKILL)
            else:
                time.sleep(600)
        return super().step(actions)


# -- the ranks' jobs (run in the spawned processes) ----------------------------------------


def save_model(result, tmp_path: Path, name: str, rank: int) -> None:
    torch.save(result.model.state_dict(), tmp_path / f"{name}-rank{rank}.pt")


def job_train(tmp_path: Path, rank: int) -> str:
    """The runs compared with one process (`AS_ONE`), PPO's minibatches, a run resumed and
    one stopped: one launch, as each costs seconds."""
    for name, overrides in {**AS_ONE, "ppo-minibatches": PPO_MINIBATCHES}.items():
        result = rank_train(rank_config(tmp_path, name, UPDATES, **overrides))
        save_model(result, tmp_path, name, rank)
    whole = rank_train(rank_config(tmp_path, "whole", 10))
    save_model(whole, tmp_path, "whole", rank)
    rank_train(rank_config(tmp_path, "parts", 5))
    resumed = rank_train(rank_config(tmp_path, "parts", 10), resume=True)
    save_model(resumed, tmp_path, "parts", rank)
    # Rank 1 gets a Ctrl-C in update 5 (its 23rd step): both ranks stop after update 4.
    cfg = rank_config(tmp_path, "stopped", 8, checkpoint_every=100)
    note = tmp_path / "interrupted"
    try:
        rank_train(cfg, make_envs=lambda c: FailingEnvs(c, "interrupt", 23, note))
    except KeyboardInterrupt as stop:
        stopped = f"{type(stop).__name__}: {stop}"
        if rank == 0:
            stopped += f"; saved {load_checkpoint(cfg.run_dir / CHECKPOINT_NAME)['update']}"
    else:
        return "not stopped"
    finished = rank_train(cfg, resume=True)
    save_model(finished, tmp_path, "stopped", rank)
    return f"{stopped}; then {finished.update} updates"


def job_lose_rank_1(tmp_path: Path, rank: int, how: str) -> str:
    cfg = rank_config(tmp_path, how, 40, checkpoint_every=2)
    note = tmp_path / "lost"
    rank_train(cfg, make_envs=lambda c: FailingEnvs(c, how, 23, note))
    return "trained"


JOBS = {"train": job_train, "lose_rank_1": job_lose_rank_1}


def rank_main(rank: int, port: int, tmp_path: Path, job: str, args: tuple, timeout: float):
    """A rank: torchrun's variables, the world joined, the job; its outcome to a file."""
    os.environ.update(
        RANK=str(rank),
        WORLD_SIZE=str(RANKS),
        LOCAL_RANK=str(rank),
        LOCAL_WORLD_SIZE=str(RANKS),
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
        VIN_DIST_TIMEOUT=str(timeout),
    )
    torch.set_num_threads(1)  # bitwise-reproducible CPU kernels
    try:
        with distributed.joined("cpu"):
            outcome = JOBS[job](tmp_path, rank, *args)
    except BaseException as error:
        outcome = f"{type(error).__name__}: {error}"
    (tmp_path / f"rank{rank}.txt").write_text(f"{time.time()}\n{outcome}")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def start(tmp_path: Path, job: str, *args, timeout: float = 60.0) -> list:
    """``job`` started on two spawned ranks (``timeout``: their collectives')."""
    context = multiprocessing.get_context("spawn")
    port = free_port()
    ranks = [
        context.Process(target=rank_main, args=(rank, port, tmp_path, job, args, timeout))
        for rank in range(RANKS)
    ]
    for process in ranks:
        process.start()
    return ranks


def outcomes(tmp_path: Path, ranks: list, wait: float = 120.0, grace: float = 30.0) -> list:
    """Each rank's ``(exit code, end time, outcome)``. A rank still running ``wait``
    seconds from now, or ``grace`` seconds after rank 0 ended, is killed (exit code None)."""
    deadline = time.monotonic() + wait
    results = []
    for rank, process in enumerate(ranks):
        process.join(max(0.0, deadline - time.monotonic()))
        deadline = min(deadline, time.monotonic() + grace)
        code = process.exitcode
        if code is None:
            process.kill()
            process.join()
        text = (tmp_path / f"rank{rank}.txt").read_text() if code == 0 else "0\n"
        end, outcome = text.split("\n", 1)
        results.append((code, float(end), outcome))
    return results


def model_of(tmp_path: Path, name: str, rank: int) -> dict[str, torch.Tensor]:
    return torch.load(tmp_path / f"{name}-rank{rank}.pt", weights_only=True)


def last_row(run_dir: Path) -> dict[str, float]:
    with (run_dir / "progress.csv").open() as file:
        return {k: float(v) for k, v in list(csv.DictReader(file))[-1].items() if v}


def equal_states(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def close_states(a: dict, b: dict, atol: float = 1e-5) -> bool:
    return a.keys() == b.keys() and all(torch.allclose(a[k], b[k], atol=atol) for k in a)


# -- the tests -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, list[tuple[int | None, float, str]]]:
    """`job_train` on two ranks: its folder and each rank's outcome."""
    tmp_path = tmp_path_factory.mktemp("ranks")
    return tmp_path, outcomes(tmp_path, start(tmp_path, "train"))


def test_two_ranks_train_as_one_process_with_both_ranks_envs(trained):
    tmp_path, results = trained
    assert [code for code, *_ in results] == [0] * RANKS, results
    for name, overrides in AS_ONE.items():
        ranks = [model_of(tmp_path, name, rank) for rank in range(RANKS)]
        assert equal_states(*ranks), f"{name}: the ranks' parameters differ"
        one = run(rank_config(tmp_path, f"{name}-one", UPDATES, **{**overrides, "num_envs": 4}))
        assert close_states(ranks[0], one.model.state_dict()), f"{name}: not one process's"
        rows = [last_row(tmp_path / run_name) for run_name in (name, f"{name}-one")]
        assert [rows[0][k] for k in EPISODES] == pytest.approx([rows[1][k] for k in EPISODES])
        assert rows[0]["episodes"] > 10  # the same episodes, all envs' (gathered from the ranks)
        assert rows[0]["allreduce_s"] > 0 and "allreduce_s" not in rows[1]  # ranks' cost only
        data = load_checkpoint(tmp_path / name / CHECKPOINT_NAME)
        assert data["update"] == UPDATES and data["agent_steps"] == UPDATES * FRAMES
        assert data["config"]["num_envs"] == RANKS * ENVS  # the run's envs, all ranks'
    minibatched = [model_of(tmp_path, "ppo-minibatches", rank) for rank in range(RANKS)]
    assert equal_states(*minibatched), "ppo with minibatches: the ranks' parameters differ"
    assert len((tmp_path / "a2c" / "progress.csv").read_text().splitlines()) == 1 + 1


def test_a_distributed_run_resumes_exactly_and_stops_together(trained):
    tmp_path, [(code0, _, outcome0), (code1, _, outcome1)] = trained
    assert (code0, code1) == (0, 0), (outcome0, outcome1)
    # A Ctrl-C on rank 1 stops both after the same update; rank 0 saved it, and both resumed.
    assert outcome0 == "StopRequested: rank 1 asked to stop; saved 4; then 8 updates", outcome0
    assert outcome1 == "KeyboardInterrupt: ; then 8 updates", outcome1
    for name in ("whole", "parts", "stopped"):
        assert equal_states(model_of(tmp_path, name, 0), model_of(tmp_path, name, 1)), name
    for rank in range(RANKS):  # resumed at a segment end: bit for bit the uninterrupted run
        assert equal_states(model_of(tmp_path, "whole", rank), model_of(tmp_path, "parts", rank))
    rows = (tmp_path / "parts" / "progress.csv").read_text().splitlines()
    updates = [int(r.split(",")[0]) for r in rows[1:]]
    assert updates == sorted(set(updates)) and updates[-1] == 10
    # The checkpoint holds the run's envs: one process with all of them goes on with it.
    assert run(rank_config(tmp_path, "parts", 12, num_envs=RANKS * ENVS), resume=True).update == 12


def test_a_lost_rank_is_an_error_on_the_other_within_the_timeout(tmp_path):
    timeouts = {"die": 20.0, "hang": 4.0}  # a dead rank's sockets close: no waiting
    for how in timeouts:  # the two worlds at once
        (tmp_path / how).mkdir()
    ranks = {
        how: start(tmp_path / how, "lose_rank_1", how, timeout=t) for how, t in timeouts.items()
    }
    for how, timeout in timeouts.items():
        folder = tmp_path / how
        (code0, end0, outcome0), (code1, _, _) = outcomes(folder, ranks[how], 90.0, grace=1.0)
        lost = float((folder / "lost").read_text())
        assert code0 == 0 and code1 != 0, how
        assert outcome0.startswith("DistributedError: rank 0 of 2: ") and "\n" not in outcome0
        why = "another rank died or stopped" if how == "die" else "another rank hangs, or 4 s"
        assert why in outcome0, outcome0
        waited = end0 - lost
        assert waited < (5.0 if how == "die" else timeout + 5.0), (how, waited, outcome0)
        assert how == "die" or waited >= timeout - 0.5, (how, waited)
        # The last checkpoint is a segment end's, whole; one process with all the envs
        # resumes it.
        data = load_checkpoint(folder / how / CHECKPOINT_NAME)
        assert data["update"] == 4, how
        cfg = rank_config(folder, how, 8, checkpoint_every=2, num_envs=RANKS * ENVS)
        assert run(cfg, resume=True).update == 8


def test_the_world_comes_from_torchruns_variables():
    assert launched({}) == World()
    assert launched({"WORLD_SIZE": "1", "RANK": "0"}) == World()
    world = launched(
        {
            "RANK": "3",
            "WORLD_SIZE": "4",
            "LOCAL_RANK": "1",
            "LOCAL_WORLD_SIZE": "2",
            "MASTER_ADDR": "node0",
            "MASTER_PORT": "29500",
        }
    )
    assert (world.rank, world.size, world.local_rank, world.local_size) == (3, 4, 1, 2)
    assert world.distributed and not world.is_main
    assert world.mine(8) == slice(24, 32)
    cfg = A2CConfig(num_envs=8, seed=5).resolved()
    run_cfg = world.scaled(cfg)
    assert run_cfg.num_envs == 32 and run_cfg.steps_per_update == 4 * cfg.steps_per_update
    share = world.share_of(run_cfg)
    assert (share.num_envs, share.seed) == (8, 5 + 3 * 8)
    with pytest.raises(ValueError, match="RANK"):
        launched({"WORLD_SIZE": "2", "MASTER_ADDR": "x", "MASTER_PORT": "1"})
    with pytest.raises(ValueError, match="MASTER_ADDR is not set"):
        launched({"WORLD_SIZE": "2", "RANK": "1"})
    with pytest.raises(ValueError, match="not a rank"):
        launched({"WORLD_SIZE": "2", "RANK": "2", "MASTER_ADDR": "x", "MASTER_PORT": "1"})


def test_the_timeout_comes_from_its_variable(monkeypatch):
    monkeypatch.delenv(distributed.TIMEOUT_VARIABLE, raising=False)
    assert distributed.timeout_s() == distributed.DEFAULT_TIMEOUT_S
    monkeypatch.setenv(distributed.TIMEOUT_VARIABLE, "12.5")
    assert distributed.timeout_s() == 12.5
    for bad in ("soon", "0"):
        monkeypatch.setenv(distributed.TIMEOUT_VARIABLE, bad)
        with pytest.raises(ValueError, match="expected seconds"):
            distributed.timeout_s()

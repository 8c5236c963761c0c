"""`VinVectorEnv`: the same trajectories as `SyncVectorEnv`, gymnasium's NEXT_STEP
autoreset and vector info format, errors raised in the parent, and no process left behind.

Engine tests compare against `SyncVectorEnv` on real ViZDoom; the others use `Counter`, a
tiny env without an engine, for what needs many episodes or a misbehaving env."""

from __future__ import annotations

import functools
import gc
import multiprocessing
import os
import signal
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from test_env_api import vizdoom_children, wait_gone

from vin_doom.envs.vector import RemoteTraceback, VinVectorEnv, WorkerError, make_vector_env

STEPS = 50
EPISODE = 10  # max_episode_steps of the engine tests: every env truncates at steps 10, 21, ...
#: `Counter` workers fork: they test the protocol, not the start method, and a forkserver
#: worker re-imports this module, gymnasium and vin_doom, slow under load. The engine tests
#: use the default, forkserver.
FORK = "fork"


class Counter(gym.Env):
    """No engine. Env ``index`` runs episodes of 2 to 4 steps (terminated when the length is
    even, else truncated); a Dict observation; an info dict every step. Action 2 raises in a
    ``fragile`` env and sleeps ``slow`` seconds in a slow one."""

    observation_space = spaces.Dict(
        {
            "count": spaces.Box(0, 10_000, (2,), np.int64),
            "image": spaces.Box(0, 255, (3, 4), np.uint8),
        }
    )
    action_space = spaces.Discrete(3)

    def __init__(self, index: int = 0, fragile: bool = False, slow: float = 0.0) -> None:
        self.index, self.fragile, self.slow = index, fragile, slow
        self.episodes = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.episodes = 0, self.episodes + 1
        self.length = 2 + (self.index + self.episodes) % 3
        self.start = int(self.np_random.integers(1000))
        return self._obs(), {"start": self.start, "options": options}

    def step(self, action):
        if action == 2 and self.fragile:
            raise ValueError(f"env {self.index} refuses action 2")
        if action == 2 and self.slow:
            time.sleep(self.slow)
        self.t += 1
        done = self.t >= self.length
        terminated, truncated = done and self.length % 2 == 0, done and self.length % 2 == 1
        info = {"t": self.t, "action": int(action)}
        if done:
            info["episode"] = {"r": float(self.t), "l": self.t}
        return self._obs(), float(action) + 0.5 * self.t, terminated, truncated, info

    def _obs(self):
        image = np.full((3, 4), (self.start + self.t) % 256, np.uint8)
        return {"count": np.array([self.start, self.t]), "image": image}


def counters(n: int, **kwargs) -> list:
    return [functools.partial(Counter, i, **kwargs) for i in range(n)]


def assert_same(a, b) -> None:
    """Nested dicts of arrays (vector infos, Dict observations) are equal."""
    if isinstance(a, dict):
        assert set(a) == set(b)
        for key in a:
            assert_same(a[key], b[key])
    else:
        np.testing.assert_array_equal(a, b)


def boundary_part(infos: dict, boundary: np.ndarray) -> dict:
    """``infos`` of `SyncVectorEnv` as `VinVectorEnv` gives them by default: only the
    envs at an episode boundary (masks cut to them, keys no env keeps dropped)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos[f"_{key}"] & boundary
        if not mask.any():
            continue
        if isinstance(value, dict):
            out[key] = boundary_part(value, mask)
        else:
            filler = np.full_like(value, None) if value.dtype == object else np.zeros_like(value)
            out[key] = np.where(mask, value, filler)
        out[f"_{key}"] = mask
    return out


def test_all_infos_equal_sync_vector_env_and_default_keeps_the_boundaries():
    actions = np.random.default_rng(0).integers(0, 2, (40, 5))
    sync = SyncVectorEnv(counters(5))
    full = VinVectorEnv(counters(5), context=FORK, workers=2, all_infos=True)
    lean = VinVectorEnv(counters(5), context=FORK, workers=3)
    try:
        assert [len(b) for b in lean.worker_envs] == [2, 2, 1]
        assert lean.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert lean.single_observation_space == sync.single_observation_space
        assert lean.action_space == sync.action_space
        results = [envs.reset(seed=7) for envs in (sync, full, lean)]
        for obs, infos in results[1:]:  # reset infos: every env's
            assert_same(obs, results[0][0])
            assert_same(infos, results[0][1])
        autoreset = np.zeros(5, bool)
        episodes = 0
        for step_actions in actions:
            expected = sync.step(step_actions)
            got_full = full.step(step_actions)
            got_lean = lean.step(step_actions)
            for a, b, c in zip(expected[:4], got_full[:4], got_lean[:4]):
                assert_same(a, b)
                assert_same(a, c)
            assert_same(got_full[4], expected[4])
            done = expected[2] | expected[3]
            assert_same(got_lean[4], boundary_part(expected[4], done | autoreset))
            # NEXT_STEP: the step after a done is the reset: reward 0, no done, action ignored.
            assert (expected[1][autoreset] == 0).all() and not done[autoreset].any()
            assert (expected[0]["count"][autoreset, 1] == 0).all()
            autoreset = done
            episodes += done.sum()
        assert episodes > 40  # 2-4 steps each, and a reset step between
    finally:
        for envs in (sync, full, lean):
            envs.close()


def test_reset_seeds_options_and_mask():
    with VinVectorEnv(counters(3), context=FORK, workers=2) as envs:
        first, infos = envs.reset(seed=[4, 5, 6], options={"x": 1})
        assert list(infos["options"]["x"]) == [1, 1, 1] and infos["_start"].all()
        again, _ = envs.reset(seed=4)  # an int: env i gets seed + i
        assert_same(first, again)
        envs.step(np.array([0, 0, 0]))
        options = {"reset_mask": np.array([False, True, False])}
        obs, infos = envs.reset(seed=[None, 5, None], options=options)
        assert "reset_mask" in options, "the caller's options are not changed"
        assert list(infos["_start"]) == [False, True, False]
        assert list(obs["count"][:, 1]) == [1, 0, 1]  # only env 1 restarted
        assert obs["count"][1, 0] == first["count"][1, 0]
        with pytest.raises(ValueError, match="3 envs"):
            envs.reset(seed=[1, 2])
        with pytest.raises(ValueError, match="reset_mask"):
            envs.reset(options={"reset_mask": np.zeros(3, bool)})
        with pytest.raises(ValueError, match="shape"):
            envs.step(np.array([0, 0]))
        assert envs.get_attr("index") == (0, 1, 2)
        assert envs.call("reset", seed=5)[1][1]["start"] == infos["start"][1]
    assert envs.closed
    with pytest.raises(RuntimeError, match="closed"):
        envs.step(np.array([0, 0, 0]))


def test_copy_false_returns_views_of_shared_memory():
    with VinVectorEnv(counters(2), context=FORK, copy=False) as envs:
        obs, _ = envs.reset(seed=0)
        later, *_ = envs.step(np.array([0, 0]))
        assert later["count"] is obs["count"] and (obs["count"][:, 1] == 1).all()


def test_env_exception_is_raised_here_and_the_worker_lives_on():
    with VinVectorEnv(counters(4, fragile=True), context=FORK, workers=2) as envs:
        envs.reset(seed=0)
        with pytest.raises(ValueError, match="env 3 refuses") as caught:
            envs.step(np.array([0, 0, 0, 2]))
        assert isinstance(caught.value.__cause__, RemoteTraceback)
        assert "refuses" in str(caught.value.__cause__)
        envs.reset(seed=0)  # every pipe is still in step
        _, rewards, *_ = envs.step(np.array([1, 1, 1, 1]))
        assert list(rewards) == [1.5] * 4


def failing_in_workers() -> gym.Env:
    if multiprocessing.parent_process() is not None:
        raise OSError("no engine here")
    return Counter()


def test_an_env_that_fails_to_build_in_a_worker_is_raised_here():
    before = set(multiprocessing.active_children())
    with pytest.raises(OSError, match="no engine here"):
        VinVectorEnv([failing_in_workers] * 2, context=FORK)
    assert not set(multiprocessing.active_children()) - before


class BiggerImage(Counter):
    observation_space = spaces.Dict(
        {
            "count": spaces.Box(0, 10_000, (2,), np.int64),
            "image": spaces.Box(0, 255, (3, 5), np.uint8),
        }
    )


def test_an_env_whose_space_differs_from_env_0s_is_an_error_here():
    before = set(multiprocessing.active_children())
    with pytest.raises(ValueError, match=r"env 1's observation space .* does not match env 0's"):
        VinVectorEnv([Counter, BiggerImage], context=FORK)
    assert not set(multiprocessing.active_children()) - before


def test_killed_worker_is_an_error_not_a_hang():
    envs = VinVectorEnv(counters(4), context=FORK, workers=2)
    envs.reset(seed=0)
    pids = {p.pid for p in envs.processes}
    os.kill(envs.processes[1].pid, signal.SIGKILL)
    started = time.monotonic()
    with pytest.raises(WorkerError, match=r"worker 1 .*envs 2-3.* died \(exit code -9\)"):
        envs.step(np.array([0, 0, 0, 0]))
    assert time.monotonic() - started < 5
    assert envs.closed and not wait_gone(pids)
    envs.close()  # closing again is fine


def test_killed_worker_is_restarted_and_its_envs_autoreset():
    envs = VinVectorEnv(counters(4), context=FORK, workers=2, restart_workers=True)
    try:
        envs.reset(seed=0)
        before = envs.step(np.array([0, 0, 0, 0]))[0]["count"].copy()
        dead = envs.processes[1].pid
        os.kill(dead, signal.SIGKILL)
        obs, rewards, terminated, truncated, infos = envs.step(np.array([1, 1, 1, 1]))
        assert list(truncated[2:]) == [True, True] and not terminated[2:].any()
        assert list(rewards[2:]) == [0.0, 0.0] and rewards[0] == 2.0
        assert np.array_equal(obs["count"][2:], before[2:])  # the last observation
        assert list(infos["_worker_crashed"]) == [False, False, True, True]
        assert f"worker 1 (pid {dead}, envs 2-3) died (exit code -9)" in infos["worker_crashed"][2]
        assert envs.worker_restarts == 1 and envs.processes[1].pid != dead
        obs, rewards, terminated, truncated, infos = envs.step(np.array([1, 1, 1, 1]))
        assert list(obs["count"][2:, 1]) == [0, 0] and list(rewards[2:]) == [0.0, 0.0]
        assert "start" in infos and list(infos["_start"]) == [False, False, True, True]
        obs, rewards, *_ = envs.step(np.array([1, 1, 1, 1]))
        assert list(obs["count"][2:, 1]) == [1, 1] and list(rewards[2:]) == [1.5, 1.5]
    finally:
        envs.close()


def test_worker_killed_before_a_reset_is_restarted_and_reset_as_asked():
    envs = VinVectorEnv(counters(4), context=FORK, workers=2, restart_workers=True)
    try:
        envs.reset(seed=0)
        os.kill(envs.processes[0].pid, signal.SIGKILL)
        envs.processes[0].join(5)
        obs, infos = envs.reset(seed=[1, 2, 3, 4])
        with VinVectorEnv(counters(4), context=FORK, workers=2) as fresh:
            expected, _ = fresh.reset(seed=[1, 2, 3, 4])
        assert np.array_equal(obs["count"], expected["count"])
        assert list(infos["_start"]) == [True] * 4 and envs.worker_restarts == 1
    finally:
        envs.close()


def test_hung_worker_is_restarted():
    envs = VinVectorEnv(counters(2, slow=60), context=FORK, workers=2, restart_workers=True)
    try:
        envs.reset(seed=0)
        envs.timeout = 1.0
        hung = envs.processes[1].pid
        _, _, _, truncated, infos = envs.step(np.array([0, 2]))
        assert (
            list(truncated) == [False, True]
            and "did not answer within 1 s" in (infos["worker_crashed"][1])
        )
        assert not wait_gone({hung}) and envs.worker_restarts == 1
        envs.step(np.array([0, 0]))
    finally:
        envs.close()


def test_hung_worker_times_out():
    envs = VinVectorEnv(counters(2, slow=60), context=FORK)
    envs.reset(seed=0)
    envs.timeout = 1.0  # not before: starting a worker under load may take longer
    pids = {p.pid for p in envs.processes}
    with pytest.raises(WorkerError, match="did not answer within 1 s"):
        envs.step(np.array([0, 2]))
    assert envs.closed and not wait_gone(pids)


def test_a_step_interrupted_here_leaves_the_pipes_in_step():
    """Ctrl-C while the parent waits: the next command first takes the late reply."""

    def interrupt(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        with VinVectorEnv(counters(2, slow=0.5), context=FORK) as envs:
            envs.reset(seed=0)
            signal.setitimer(signal.ITIMER_REAL, 0.1)
            with pytest.raises(KeyboardInterrupt):
                envs.step(np.array([2, 2]))
            obs, rewards, *_ = envs.step(np.array([0, 0]))
            assert list(obs["count"][:, 1]) == [2, 2] and list(rewards) == [1.0, 1.0]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_a_reply_cut_mid_message_is_not_waited_for_at_close(monkeypatch):
    """A Ctrl-C or SIGTERM inside the read of a reply leaves that pipe out of step (part of
    the message read): close kills the worker instead of reading on, which would wait for
    bytes that never come, up to the command timeout or for ever."""
    import threading
    from multiprocessing.connection import Connection

    envs = VinVectorEnv(counters(2), context=FORK, timeout=3600)
    envs.reset(seed=0)
    pids = {p.pid for p in envs.processes}
    read = Connection.recv_bytes

    def cut(self, *args):
        os.read(self.fileno(), 2)  # half the length header, then the signal
        raise KeyboardInterrupt

    monkeypatch.setattr(Connection, "recv_bytes", cut)
    with pytest.raises(KeyboardInterrupt):
        envs.step(np.array([0, 0]))
    monkeypatch.setattr(Connection, "recv_bytes", read)
    closing = threading.Thread(target=envs.close, daemon=True)
    closing.start()
    closing.join(timeout=60)
    assert not closing.is_alive(), "close waited for a reply the cut pipe cannot deliver"
    assert envs.closed and not wait_gone(pids)


def test_workers_are_pinned_one_per_core_when_they_cover_all_cores():
    cores = sorted(os.sched_getaffinity(0))
    with VinVectorEnv(counters(len(cores)), context=FORK) as envs:
        if len(cores) > 1:
            assert envs.worker_cores == cores
            assert [os.sched_getaffinity(p.pid) for p in envs.processes] == [{c} for c in cores]
        else:
            assert envs.worker_cores == [None]
    with VinVectorEnv(counters(len(cores)), context=FORK, pin=False) as envs:
        assert envs.worker_cores == [None] * len(cores)
        assert all(os.sched_getaffinity(p.pid) == set(cores) for p in envs.processes)
    if len(cores) > 1:  # fewer workers than cores: left to the scheduler
        with VinVectorEnv(counters(2), workers=1, context=FORK) as envs:
            assert envs.worker_cores == [None]


def test_garbage_collection_ends_the_workers():
    envs = VinVectorEnv(counters(2), context=FORK)
    pids = {p.pid for p in envs.processes}
    del envs
    gc.collect()
    assert not wait_gone(pids)


# -- real engines -------------------------------------------------------------------------


@pytest.mark.engine
def test_same_as_sync_vector_env_with_two_workers_of_two_envs(in_tmp_cwd):
    """Trajectories as `SyncVectorEnv`'s (same seeds and actions) through two episode
    ends; infos at the ends as `a2c` reads them; close() ends workers and engines."""
    from vin_doom.agents.progress import finished_episodes

    actions = np.random.default_rng(1).integers(0, 3, (STEPS, 4))
    sync = make_vector_env("1bed", 4, seed=3, asynchronous=False, max_episode_steps=EPISODE)
    envs = make_vector_env("1bed", 4, seed=3, workers=2, max_episode_steps=EPISODE)
    try:
        assert isinstance(envs, VinVectorEnv) and [len(b) for b in envs.worker_envs] == [2, 2]
        workers = {p.pid for p in envs.processes}
        engines = [vizdoom_children(pid) for pid in workers]
        assert [len(e) for e in engines] == [0, 0], "engines start in reset()"
        expected, got = sync.reset(), envs.reset()
        assert_same(got[0], expected[0])
        assert_same(got[1], expected[1])
        engines = set().union(*(vizdoom_children(pid) for pid in workers))
        assert len(engines) == 4
        for process in envs.processes:  # an engine runs where its worker is pinned
            cpus = os.sched_getaffinity(process.pid)
            assert all(os.sched_getaffinity(e) == cpus for e in vizdoom_children(process.pid))
        autoreset = np.zeros(4, bool)
        episodes = 0
        for step_actions in actions:
            expected, got = sync.step(step_actions), envs.step(step_actions)
            for a, b in zip(expected[:4], got[:4]):
                assert_same(a, b)
            _, rewards, terminated, truncated, infos = got
            done = terminated | truncated
            boundary = done | autoreset
            assert list(infos.get("_steps", np.zeros(4, bool))) == list(boundary)
            for key in ("episode", "success", "spl"):  # what the trainer reads, as Sync has it
                if done.any():
                    mask = infos[f"_{key}"]
                    assert (mask == expected[4][f"_{key}"] & boundary).all()
            if done.any():
                np.testing.assert_array_equal(
                    infos["episode"]["l"][done], expected[4]["episode"]["l"][done]
                )
                np.testing.assert_array_equal(
                    infos["episode"]["r"][done], expected[4]["episode"]["r"][done]
                )
            finished = list(finished_episodes(infos, done))
            assert finished == list(finished_episodes(expected[4], done))
            assert len(finished) == done.sum()
            episodes += len(finished)
            assert (rewards[autoreset] == 0).all() and not done[autoreset].any()
            autoreset = done
        # Random actions may reach the goal: at least the 4 x 4 truncations at 10, 21, 32, 43.
        assert episodes >= 4 * (STEPS // (EPISODE + 1))
    finally:
        sync.close()
        envs.close()
    assert not wait_gone(workers | engines), "workers or engines survived close()"


@pytest.mark.engine
def test_killed_worker_takes_its_engine_and_raises(in_tmp_cwd):
    envs = make_vector_env("1bed", 1, seed=0)
    envs.reset()
    envs.step(np.array([1]))
    worker = envs.processes[0].pid
    engines = vizdoom_children(worker)
    assert len(engines) == 1
    os.kill(worker, signal.SIGKILL)
    with pytest.raises(WorkerError, match="died"):
        envs.step(np.array([1]))
    assert not wait_gone(engines | {worker}), "the engine outlived its killed worker"


@pytest.mark.engine
def test_a_killed_engine_ends_its_episode_and_the_next_has_a_new_engine(in_tmp_cwd):
    envs = make_vector_env("1bed", 2, seed=0, workers=2)
    try:
        envs.reset(seed=[1, 2])
        envs.step(np.array([1, 1]))
        worker = envs.processes[0].pid
        (engine,) = vizdoom_children(worker)
        before = envs.step(np.array([0, 0]))[0].copy()
        os.kill(engine, signal.SIGKILL)
        assert not wait_gone({engine})
        obs, reward, terminated, truncated, infos = envs.step(np.array([0, 0]))
        assert truncated[0] and not terminated[0] and reward[0] == 0.0
        assert np.array_equal(obs[0], before[0])  # the last observation, to bootstrap from
        assert infos["_engine_crashed"].tolist() == [True, False]
        assert f"pid {engine}" in infos["engine_crashed"][0]
        obs, _, terminated, truncated, infos = envs.step(np.array([0, 0]))  # env 0 resets
        assert not (terminated[0] or truncated[0]) and "_engine_crashed" not in infos
        (new,) = vizdoom_children(worker)
        assert new != engine
        for _ in range(3):
            envs.step(np.array([0, 2]))
    finally:
        envs.close()

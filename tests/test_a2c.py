"""The A2C loop, checkpoints and evaluation on a tiny fast fake env (no ViZDoom)."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import signal
import time

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.vector import SyncVectorEnv
from gymnasium.wrappers import RecordEpisodeStatistics

from vin_doom.agents.a2c import _normalized, n_step_returns
from vin_doom.agents.checkpoint import (
    CHECKPOINT_NAME,
    CheckpointError,
    load_checkpoint,
    model_from_checkpoint,
)
from vin_doom.agents.config import A2CConfig
from vin_doom.agents.evaluate import evaluate, wilson_interval
from vin_doom.agents.learner import make_learner, signals_deferred
from vin_doom.agents.trainer import train

LENGTH = 6  # corridor cells; the goal is the last one
MAX_STEPS = 12


class Corridor(gym.Env):
    """A 1-D corridor drawn as a (4, 84, 84) image: action 0 steps toward the goal,
    1 steps back, 2 stays. +1 at the goal (terminated), -0.01 per step, truncated after
    MAX_STEPS. A uniformly random policy rarely arrives; walking forward always does."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(0, 255, (4, 84, 84), np.uint8)
        self.action_space = spaces.Discrete(3)
        self.start_share = 1.0

    def set_start_share(self, share: float) -> None:  # VinEnv's curriculum knob
        self.start_share = share

    def _obs(self) -> np.ndarray:
        image = np.zeros((4, 84, 84), np.uint8)
        column = self.position * (84 // LENGTH)
        image[:, :, column : column + 84 // LENGTH] = 255
        return image

    def _info(self, done: bool) -> dict:
        info = {"success": self.position == LENGTH - 1, "steps": self.steps, "tics": self.steps}
        if done:  # a float even at 0: a vector env's info array takes its first value's dtype
            info["spl"] = self.shortest / max(self.steps, self.shortest) if info["success"] else 0.0
        return info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.start_share < 1:  # among the share of the cells nearest the goal
            near = max(1, math.ceil(self.start_share * (LENGTH - 1)))
            self.position = LENGTH - 1 - int(self.np_random.integers(1, near + 1))
        else:
            self.position = int(self.np_random.integers(0, 2))
        self.shortest = LENGTH - 1 - self.position
        self.steps = 0
        return self._obs(), self._info(False)

    def step(self, action):
        move = {0: 1, 1: -1, 2: 0}[int(action)]
        self.position = min(max(self.position + move, 0), LENGTH - 1)
        self.steps += 1
        terminated = self.position == LENGTH - 1
        truncated = not terminated and self.steps >= MAX_STEPS
        reward = (1.0 if terminated else 0.0) - 0.01
        return self._obs(), reward, terminated, truncated, self._info(terminated or truncated)


def corridor_envs(config: A2CConfig) -> SyncVectorEnv:
    return SyncVectorEnv([lambda: RecordEpisodeStatistics(Corridor())] * config.num_envs)


def corridor_env(config: dict, scene: str) -> gym.Env:
    return RecordEpisodeStatistics(Corridor())


def config(tmp_path, name="run", **overrides) -> A2CConfig:
    settings = dict(
        model="a2c",
        algo="a2c",
        aux_depth=0.0,  # the corridor has no auxiliary targets (test_auxiliary.py adds one)
        aux_goal=0.0,
        device="cpu",  # bit-exact resumes are a CPU promise; test_device.py covers CUDA
        scene="corridor",
        frames=120 * 2 * 5,  # 120 updates of 2 envs x 5 steps, frame skip 1
        num_envs=2,
        num_steps=5,
        frame_skip=1,
        lr=1e-3,
        seed=3,
        out=str(tmp_path / name),
        checkpoint_every=50,
        log_every=20,
    )
    settings.update(overrides)
    return A2CConfig(**settings)


def run(cfg: A2CConfig, **kwargs):
    return train(cfg, make_envs=corridor_envs, progress=False, **kwargs)


def same_parameters(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.fixture(autouse=True)
def _single_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # bitwise-reproducible CPU kernels
    yield
    torch.set_num_threads(threads)


def hand_rollout() -> tuple[torch.Tensor, ...]:
    """Two envs, four steps: rewards, values, terminated, truncated, valid, next_value.

    env 0: step 1 reaches the goal, step 2 is the autoreset step, step 3 a new episode.
    env 1: step 1 times out; step 2 (autoreset) saw the final observation, value 4.
    """
    return (
        torch.tensor([[1.0, 1.0], [2.0, 2.0], [0.0, 0.0], [3.0, 3.0]]),
        torch.tensor([[9.0, 9.0], [9.0, 9.0], [7.0, 4.0], [9.0, 9.0]]),
        torch.tensor([[0, 0], [1, 0], [0, 0], [0, 0]], dtype=torch.bool),
        torch.tensor([[0, 0], [0, 1], [0, 0], [0, 0]], dtype=torch.bool),
        torch.tensor([[1, 1], [1, 1], [0, 0], [1, 1]], dtype=torch.bool),
        torch.tensor([10.0, 6.0]),
    )


def test_n_step_returns_by_hand():
    gamma = 0.5
    rewards, values, terminated, truncated, valid, next_value = hand_rollout()
    returns = n_step_returns(rewards, values, terminated, truncated, valid, next_value, gamma)
    expected = torch.tensor(
        [
            [1 + 0.5 * 2, 1 + 0.5 * (2 + 0.5 * 4)],
            [2.0, 2 + 0.5 * 4],
            [7.0, 4.0],  # autoreset step: its own value, zero advantage
            [3 + 0.5 * 10, 3 + 0.5 * 6],
        ]
    )
    torch.testing.assert_close(returns, expected)


def test_normalized_advantages_ignore_the_masked_steps():
    values = torch.tensor([1.0, 2.0, 3.0, 100.0])
    mask = torch.tensor([1.0, 1.0, 1.0, 0.0])  # the last is an autoreset step
    out = _normalized(values, mask, mask.sum())
    assert torch.allclose(out[:3], torch.tensor([-1.0, 0.0, 1.0]) * math.sqrt(1.5), atol=1e-6)
    assert torch.allclose((out[:3]).mean(), torch.tensor(0.0), atol=1e-6)


def test_n_step_returns_truncated_at_rollout_end_bootstraps_next_value():
    returns = n_step_returns(
        torch.tensor([[1.0]]),
        torch.tensor([[0.0]]),
        torch.tensor([[False]]),
        torch.tensor([[True]]),
        torch.tensor([[True]]),
        torch.tensor([5.0]),
        0.9,
    )
    assert returns.item() == pytest.approx(1 + 0.9 * 5)


#: The A2C loops the corridor test runs: their config overrides.
CORRIDOR_LOOPS = {
    "overlap": {"overlap": True},
    "synchronous": {"overlap": False},
    "normalized-advantages": {"overlap": True, "normalize_advantages": True},
    "running-advantage-statistics": {"overlap": True, "advantage_ema": 0.1},
}


@pytest.mark.parametrize("loop", CORRIDOR_LOOPS.values(), ids=CORRIDOR_LOOPS.keys())
def test_learns_the_corridor(tmp_path, loop):
    result = run(config(tmp_path, "a", **loop))
    cfg = A2CConfig(**load_checkpoint(result.checkpoint)["config"])
    assert result.update == cfg.num_updates == 120
    assert result.game_frames == result.agent_steps == 120 * 10  # frame skip 1
    random_success = evaluate_success(tmp_path, result.checkpoint, untrained=True)
    trained_success = evaluate_success(tmp_path, result.checkpoint)
    assert trained_success >= 0.9 > 0.4 > random_success, (trained_success, random_success)
    rows = (tmp_path / "a" / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("update,agent_steps,game_frames,wall_time,sps,fps")
    assert len(rows) == 1 + 120 // 20
    greedy = evaluate(result.checkpoint, "corridor", 5, greedy=True, make_env=corridor_env)
    assert greedy["greedy"] and greedy["success_rate"]["mean"] == 1.0
    assert greedy["length_steps"]["mean"] == greedy["length_frames"]["mean"] <= MAX_STEPS
    last = dict(zip(rows[0].split(","), rows[-1].split(",")))
    assert int(last["episodes"]) > 50 and float(last["success_rate"]) > 0.5, last


@pytest.mark.parametrize("overlap", [True, False], ids=["overlap", "synchronous"])
def test_same_seed_same_result(tmp_path, overlap):
    a = run(config(tmp_path, "a", frames=20 * 10, overlap=overlap))
    b = run(config(tmp_path, "b", frames=20 * 10, overlap=overlap))
    assert same_parameters(a.model, b.model)
    c = run(config(tmp_path, "c", frames=20 * 10, seed=4, overlap=overlap))
    assert not same_parameters(a.model, c.model)


def test_overlap_lags_the_acting_policy_by_one_update_within_a_segment(tmp_path):
    def trained(name, **overrides):
        return run(config(tmp_path, name, frames=6 * 10, **overrides)).model

    def close(a: torch.nn.Module, b: torch.nn.Module, atol: float) -> bool:
        return all(
            torch.allclose(x, y, rtol=0, atol=atol) for x, y in zip(a.parameters(), b.parameters())
        )

    # Every segment starts with the learner caught up: with one-update segments the
    # overlapped run acts with the current weights throughout, as the synchronous one does
    # (its importance ratios are then 1 up to rounding: the same weights, another batch).
    fp32 = {"precision": "fp32", "checkpoint_every": 1}
    assert close(
        trained("sync", overlap=False, **fp32), trained("lag0", overlap=True, **fp32), 1e-5
    )
    # Within a longer segment, rollout k+1 is collected while update k runs: other data.
    assert not close(
        trained("sync-long", overlap=False), trained("overlap-long", overlap=True), 1e-3
    )


def evaluate_success(tmp_path, checkpoint, untrained=False) -> float:
    if untrained:  # the same architecture at init: a near-uniform policy
        data = torch.load(checkpoint, weights_only=True)
        torch.manual_seed(0)
        fresh = model_from_checkpoint({**data, "path": str(checkpoint)})
        for p in fresh.parameters():
            torch.nn.init.zeros_(p)
        data["model_state"] = fresh.state_dict()
        checkpoint = tmp_path / "untrained.pt"
        torch.save(data, checkpoint)
    result = evaluate(checkpoint, "corridor", 30, seed=0, make_env=corridor_env)
    assert result["episodes"] == 30
    low, high = result["success_rate"]["low"], result["success_rate"]["high"]
    assert low <= result["success_rate"]["mean"] <= high
    return result["success_rate"]["mean"]


@pytest.mark.parametrize("overlap", [True, False], ids=["overlap", "synchronous"])
def test_resume_equals_uninterrupted(tmp_path, overlap):
    def part(name, updates):
        return config(tmp_path, name, frames=updates * 10, checkpoint_every=10, overlap=overlap)

    whole = run(part("whole", 40))
    first = run(part("parts", 20))
    assert first.update == 20
    resumed = run(part("parts", 40), resume=True)
    assert resumed.update == 40
    assert same_parameters(whole.model, resumed.model)
    a = load_checkpoint(whole.checkpoint)
    b = load_checkpoint(resumed.checkpoint)
    assert a["agent_steps"] == b["agent_steps"] == 40 * 10
    assert torch.equal(a["rng"]["torch"], b["rng"]["torch"])
    rows = (tmp_path / "parts" / "progress.csv").read_text().splitlines()
    updates = [int(r.split(",")[0]) for r in rows[1:]]
    assert updates == sorted(set(updates)) and updates[-1] == 40


class InterruptedEnvs(SyncVectorEnv):
    """Ctrl-C arrives during the 23rd vector step (in update 5 of 5-step rollouts)."""

    def __init__(self, config: A2CConfig) -> None:
        super().__init__([lambda: RecordEpisodeStatistics(Corridor())] * config.num_envs)
        self.calls = 0
        self.was_closed = False

    def step(self, actions):
        self.calls += 1
        if self.calls == 23:
            raise KeyboardInterrupt
        return super().step(actions)

    def close(self, **kwargs):
        self.was_closed = True
        super().close(**kwargs)


def test_ctrl_c_saves_a_checkpoint_closes_envs_and_resumes(tmp_path):
    made = []

    def make(config):
        made.append(InterruptedEnvs(config))
        return made[-1]

    cfg = config(tmp_path, frames=10 * 10, checkpoint_every=100)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, make_envs=make, progress=False)
    assert made[0].was_closed
    data = load_checkpoint(tmp_path / "run" / CHECKPOINT_NAME)
    assert data["update"] == 4 and data["agent_steps"] == 40  # the 4 completed updates
    assert run(cfg, resume=True).update == 10


class CrashingEnvs(SyncVectorEnv):
    """From the 13th vector step on, env 0's engine "crashes" every ``every`` steps: the
    step comes back truncated with ``engine_crashed`` in its info, as `VinVectorEnv`'s."""

    def __init__(self, config: A2CConfig, every: int) -> None:
        super().__init__([lambda: RecordEpisodeStatistics(Corridor())] * config.num_envs)
        self.calls, self.every = 0, every

    def step(self, actions):
        obs, reward, term, trunc, infos = super().step(actions)
        self.calls += 1
        if self.calls > 12 and self.calls % self.every == 0:
            trunc[0], reward[0] = True, 0.0
            infos = self._add_info(infos, {"engine_crashed": "engine (pid 1) died"}, 0)
        return obs, reward, term, trunc, infos


def test_a_few_crashes_are_counted_and_too_many_stop_the_run_with_a_checkpoint(tmp_path):
    from vin_doom.agents.trainer import FAULT_LIMIT, TrainingFault

    cfg = config(tmp_path, "few", frames=10 * 10, log_every=1)
    run_few = train(cfg, make_envs=lambda c: CrashingEnvs(c, every=30), progress=False)
    assert run_few.update == 10 and run_few.last_row["restarts"] == 1  # step 30 of 50
    cfg = config(tmp_path, "many", frames=100 * 10, checkpoint_every=1000)
    with pytest.raises(TrainingFault, match=rf"{FAULT_LIMIT + 1} engine or worker restarts"):
        train(cfg, make_envs=lambda c: CrashingEnvs(c, every=2), progress=False)
    data = load_checkpoint(tmp_path / "many" / CHECKPOINT_NAME)
    assert data["update"] == (12 + 2 * (FAULT_LIMIT + 1)) // 5  # the updates done by then


def test_resume_refuses_another_config(tmp_path):
    run(config(tmp_path, frames=20, checkpoint_every=1))
    with pytest.raises(CheckpointError, match="trained with model='a2c', not 'ts'"):
        run(config(tmp_path, model="ts", frames=40), resume=True)
    with pytest.raises(ValueError, match="pass --resume"):
        run(config(tmp_path, frames=40))


def test_checkpoint_loads_with_weights_only(tmp_path):
    result = run(config(tmp_path, model="ts", frames=20))
    data = torch.load(result.checkpoint, weights_only=True)
    assert data["model"] == "ts" and data["update"] == 2 and data["agent_steps"] == 20
    assert set(data["rng"]) == {"torch", "numpy", "python"}
    assert data["optimizer_state"]["state"], "Adam moments are saved"
    assert same_parameters(model_from_checkpoint(load_checkpoint(result.checkpoint)), result.model)


def test_a_policy_file_evaluates_as_its_checkpoint_and_cannot_resume(tmp_path):
    from vin_doom.agents.checkpoint import save_policy

    result = run(config(tmp_path, model="ts", frames=20))
    policy = save_policy(result.checkpoint, tmp_path / "policy.pt")
    data = torch.load(policy, weights_only=True)
    assert "optimizer_state" not in data and "rng" not in data
    assert policy.stat().st_size < result.checkpoint.stat().st_size / 2
    assert same_parameters(model_from_checkpoint(load_checkpoint(policy)), result.model)
    run_dir = tmp_path / "from-policy"
    run_dir.mkdir()
    policy.rename(run_dir / "checkpoint.pt")
    with pytest.raises(CheckpointError, match=r"policy file .* cannot be resumed"):
        run(config(tmp_path, name="from-policy", model="ts", frames=40), resume=True)


def test_corrupt_and_mismatched_checkpoints_raise_checkpoint_error(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="not a readable checkpoint") as error:
        load_checkpoint(bad)
    assert "\n" not in str(error.value)
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    torch.save({"weights": torch.zeros(2)}, bad)
    with pytest.raises(CheckpointError, match="not a vin-doom training checkpoint"):
        load_checkpoint(bad)
    result = run(config(tmp_path, frames=10))
    data = torch.load(result.checkpoint, weights_only=True)
    data["config"]["frame_size"] = 64  # weights for 84x84 frames, a config for 64x64
    torch.save(data, bad)
    with pytest.raises(CheckpointError, match="weights do not fit the model") as error:
        model_from_checkpoint(load_checkpoint(bad))
    assert "\n" not in str(error.value)
    with pytest.raises(CheckpointError, match="has no tutor"):  # an a2c checkpoint as tutor
        run(config(tmp_path, "t", model="ts", tutor=str(result.checkpoint)))


def test_frozen_tutor_is_unchanged_and_loaded(tmp_path):
    tutor_run = run(config(tmp_path, "tutor", model="ats", frames=20))
    student = run(
        config(
            tmp_path,
            "student",
            model="ats",
            frames=40,
            tutor=str(tutor_run.checkpoint),
            freeze_tutor=True,
        )
    )
    expected = tutor_run.model.tutor.state_dict()
    for key, value in student.model.tutor.state_dict().items():
        assert torch.equal(value, expected[key]), key
    assert not torch.equal(  # the student did train
        student.model.student.net[0].weight, tutor_run.model.student.net[0].weight
    )
    with pytest.raises(CheckpointError, match="tutor does not fit this TS"):
        run(config(tmp_path, "ts", model="ts", frames=10, tutor=str(tutor_run.checkpoint)))


def test_config_derives_counts_and_refuses_bad_settings(tmp_path):
    cfg = A2CConfig(frames=1000, num_envs=2, num_steps=5, frame_skip=4)
    assert cfg.frames_per_update == 40 and cfg.num_updates == 25
    a2c = {"algo": "a2c"}  # a2c runs keep their folder names; ppo's (the default) add -ppo
    assert str(A2CConfig(model="ts", scene="2bed", seed=1, **a2c).run_dir) == "runs/ts-2bed-s1"
    assert str(A2CConfig(model="ats", scene="4bed-*").run_dir) == "runs/ats-ppo-4bed-all-s0"
    scene = "1bed-01,1bed-0[2-3]"
    assert str(A2CConfig(scene=scene, **a2c).run_dir) == "runs/ats-1bed-01+1bed-0_2-3_-s0"
    assert "game frames" in A2CConfig.help("frames")
    with pytest.raises(ValueError, match="need a ts or ats model"):
        run(config(tmp_path, model="a2c", freeze_tutor=True))
    with pytest.raises(ValueError, match=r"scene set '5bed-\*'.*matches no scene"):
        run(config(tmp_path, scene="5bed-*"))
    with pytest.raises(ValueError, match="unknown model"):
        run(config(tmp_path, model="ppo"))
    with pytest.raises(ValueError, match="unknown precision 'fp16'"):
        run(config(tmp_path, precision="fp16"))
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_checkpoint_keeps_the_precision(tmp_path, precision):
    result = run(config(tmp_path, frames=20, precision=precision))
    assert result.model.precision == precision
    data = load_checkpoint(result.checkpoint)
    assert model_from_checkpoint(data).precision == precision
    del data["config"]["precision"]  # a checkpoint from before the option: float32
    assert model_from_checkpoint(data).precision == "fp32"


def test_checkpoints_from_before_overlap_resume_as_synchronous_fp32(tmp_path):
    cfg = config(tmp_path, frames=20, overlap=False, precision="fp32")
    run(cfg)
    path = tmp_path / "run" / CHECKPOINT_NAME
    data = torch.load(path, weights_only=True)
    del data["config"]["overlap"], data["config"]["precision"]
    torch.save(data, path)
    assert run(dataclasses.replace(cfg, frames=40), resume=True).update == 4
    with pytest.raises(CheckpointError, match="trained with overlap=False, not True"):
        run(dataclasses.replace(cfg, frames=60, overlap=True), resume=True)


def test_wilson_interval():
    low, high = wilson_interval(0, 10)
    assert low == 0 and 0.27 < high < 0.29
    low, high = wilson_interval(5, 10)
    assert low == pytest.approx(0.2366, abs=1e-3) and high == pytest.approx(0.7634, abs=1e-3)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


class Stopped(Exception):
    pass


@pytest.mark.parametrize("number", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_an_update_waits_for_its_end(number):
    """`SyncLearner`'s update is never cut in half: a Ctrl-C or a handled SIGTERM reaches
    its handler once the block is done."""

    def stop(signum, frame):
        raise Stopped

    previous = signal.signal(number, stop)
    try:
        finished = False
        with pytest.raises(Stopped), signals_deferred():
            os.kill(os.getpid(), number)
            time.sleep(0.05)  # the handler would have run by now
            finished = True
        assert finished and signal.getsignal(number) is stop
    finally:
        signal.signal(number, previous)


def test_a_synchronous_update_runs_on_its_own_thread_count():
    """``update_threads``: the synchronous update runs on that many torch threads (the env
    workers wait meanwhile), and the loop gets its own count back; the overlapped
    learner, whose update runs beside the workers, keeps the loop's count."""
    model = torch.nn.Linear(2, 2)
    seen = []
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with make_learner(model, lambda _: seen.append(torch.get_num_threads()) or {}, False,
                          update_threads=2) as sync:  # fmt: skip
            sync.submit(None)
        assert seen == [2] and torch.get_num_threads() == 1
        with make_learner(model, lambda _: seen.append(torch.get_num_threads()) or {}, True,
                          update_threads=2) as overlapped:  # fmt: skip
            overlapped.submit(None)
            overlapped.wait()
        assert seen == [2, 1]
    finally:
        torch.set_num_threads(before)
    with pytest.raises(ValueError, match="update_threads must be >= 1"):
        A2CConfig(update_threads=0).check()


def test_a_run_resumes_on_another_update_thread_count(tmp_path):
    cfg = config(tmp_path, frames=20, overlap=False, update_threads=2)
    assert load_checkpoint(run(cfg).checkpoint)["config"]["update_threads"] == 2
    resumed = run(dataclasses.replace(cfg, frames=40, update_threads=None), resume=True)
    assert resumed.update == 4


@pytest.mark.parametrize("overlap", [False, True], ids=["synchronous", "overlap"])
def test_a_run_stops_once_its_training_success_reaches_stop_success(tmp_path, overlap):
    cfg = config(tmp_path, frames=400 * 10, stop_success=0.9, log_every=1, overlap=overlap)
    result = run(cfg)
    assert 0 < result.update < 400  # the corridor is learned in about 120 updates
    rows = list(csv.DictReader((tmp_path / "run" / "progress.csv").open()))
    assert int(rows[-1]["update"]) == result.update
    assert int(rows[-1]["episodes"]) >= 100 and float(rows[-1]["success_rate"]) >= 0.9
    # It stopped at the first update whose window of 100 episodes had reached 0.9; with the
    # overlap a row is logged one rollout late, so the row before may show it already.
    before = rows[:-2] if overlap else rows[:-1]
    assert all(float(r["success_rate"]) < 0.9 or int(r["episodes"]) < 100 for r in before)
    assert load_checkpoint(result.checkpoint)["update"] == result.update
    # Resumed, the run is still solved: nothing more to do.
    assert run(dataclasses.replace(cfg, frames=800 * 10), resume=True).update == result.update
    # Without the target the same seed runs its whole budget.
    assert (
        run(
            dataclasses.replace(cfg, frames=200 * 10, stop_success=None, out=str(tmp_path / "b"))
        ).update
        == 200
    )


def test_a_curriculum_run_stops_only_on_episodes_from_every_start(tmp_path):
    cfg = config(tmp_path, frames=400 * 10, stop_success=0.9, curriculum=True, curriculum_start=0.2)
    result = run(cfg)
    rows = list(csv.DictReader((tmp_path / "run" / "progress.csv").open()))
    assert result.update < 400 and float(rows[-1]["start_share"]) == 1.0
    # It had reached the target earlier, on near starts, and went on.
    early = [r for r in rows if float(r["start_share"]) < 1.0 and int(r["episodes"]) >= 100]
    assert any(float(r["success_rate"]) >= 0.9 for r in early)


def test_stop_success_must_be_a_rate(tmp_path):
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match="stop_success"):
            config(tmp_path, stop_success=bad).check()

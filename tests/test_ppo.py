"""PPO in the training loop: GAE, minibatches, learning, exact resume, per-algorithm defaults,
on test_a2c.py's toy corridor (no ViZDoom)."""

from __future__ import annotations

import csv
import dataclasses
import math

import pytest
import torch
from gymnasium.vector import SyncVectorEnv
from gymnasium.wrappers import RecordEpisodeStatistics, TransformReward
from test_a2c import (  # the corridor and its helpers; _single_thread is an autouse fixture
    Corridor,
    _single_thread,  # noqa: F401
    config,
    evaluate_success,
    hand_rollout,
    run,
    same_parameters,
)

from vin_doom.agents.a2c import n_step_returns
from vin_doom.agents.checkpoint import CHECKPOINT_NAME, CheckpointError, load_checkpoint
from vin_doom.agents.config import ALGO_DEFAULTS, PPO_FIELDS, A2CConfig
from vin_doom.agents.learner import value_error
from vin_doom.agents.ppo import _step, epoch_orders, estimate, gae, minibatches
from vin_doom.agents.progress import CSV_FIELDS, PPO_COLUMNS, prepare_progress_csv
from vin_doom.agents.rollout import Rollout
from vin_doom.agents.trainer import train
from vin_doom.experiments.results import read_curve


def ppo(tmp_path, name="run", **overrides) -> A2CConfig:
    """test_a2c's corridor config (no auxiliary targets) trained with PPO: 2 envs x 5 steps,
    2 minibatches."""
    return config(tmp_path, name, **{"algo": "ppo", "num_minibatches": 2, **overrides})


# -- the advantage estimate ---------------------------------------------------------------


def test_gae_by_hand():
    gamma, lam = 0.5, 0.5
    rewards, values, terminated, truncated, valid, next_value = hand_rollout()
    advantages = gae(rewards, values, terminated, truncated, valid, next_value, gamma, lam)
    ended, timed_out = 2 - 9, 2 + 0.5 * 4 - 9  # terminated: 0 after; truncated: V(final) = 4
    expected = torch.tensor(
        [
            [1 + 0.5 * 9 - 9 + 0.25 * ended, 1 + 0.5 * 9 - 9 + 0.25 * timed_out],
            [ended, timed_out],  # the episode ended: nothing flows back from the next one
            [0.0, 0.0],  # autoreset step: zero advantage
            [3 + 0.5 * 10 - 9, 3 + 0.5 * 6 - 9],
        ]
    )
    torch.testing.assert_close(advantages, expected)

    rollout = Rollout.empty(4, 2, (1,))
    rollout.rewards, rollout.values, rollout.valid = rewards, values, valid
    rollout.terminated, rollout.truncated = terminated, truncated
    cfg = A2CConfig(algo="ppo", gamma=gamma, gae_lambda=lam, update_epochs=3)
    estimate(rollout, next_value, cfg)
    torch.testing.assert_close(rollout.advantages, expected)
    torch.testing.assert_close(rollout.returns, expected + values)  # autoreset: its value
    assert rollout.returns[2].tolist() == [7.0, 4.0] and rollout.order.shape == (3, 6)


def random_rollout(steps: int, envs: int, ends: bool, seed: int = 0):
    """Rewards, values, terminated, truncated, valid, next value of a rollout that follows the
    autoreset rule (the step after an episode's end is invalid)."""
    generator = torch.Generator().manual_seed(seed)
    rewards = torch.randn(steps, envs, generator=generator)
    values = torch.randn(steps, envs, generator=generator)
    terminated = torch.zeros(steps, envs, dtype=torch.bool)
    truncated = torch.zeros(steps, envs, dtype=torch.bool)
    valid = torch.ones(steps, envs, dtype=torch.bool)
    if ends:
        for t in range(steps):
            if t:
                valid[t] = ~(terminated[t - 1] | truncated[t - 1])
            end = (torch.rand(envs, generator=generator) < 0.3) & valid[t]
            kind = torch.rand(envs, generator=generator) < 0.5
            terminated[t], truncated[t] = end & kind, end & ~kind
        rewards = rewards * valid
    return rewards, values, terminated, truncated, valid, torch.randn(envs, generator=generator)


@pytest.mark.parametrize("ends", [False, True], ids=["no-episode-ends", "episode-ends"])
def test_gae_lambda_one_is_the_n_step_return_minus_the_value(ends):
    rewards, values, terminated, truncated, valid, next_value = random_rollout(7, 3, ends)
    assert not ends or (terminated.any() and truncated.any() and not valid.all())
    advantages = gae(rewards, values, terminated, truncated, valid, next_value, 0.9, 1.0)
    returns = n_step_returns(rewards, values, terminated, truncated, valid, next_value, 0.9)
    torch.testing.assert_close(advantages, returns - values)


def test_gae_lambda_zero_is_the_one_step_td_error():
    rewards, values, terminated, truncated, valid, next_value = random_rollout(7, 3, True, 1)
    advantages = gae(rewards, values, terminated, truncated, valid, next_value, 0.9, 0.0)
    value_after = torch.cat([values[1:], next_value[None]])
    td_error = rewards + 0.9 * value_after * (~terminated) - values
    torch.testing.assert_close(advantages, td_error * valid)


# -- minibatches --------------------------------------------------------------------------


@pytest.mark.parametrize("num_minibatches", [1, 3, 4, 50])
def test_each_epoch_s_minibatches_cover_every_valid_sample_once(num_minibatches):
    valid = torch.rand(16, 4, generator=torch.Generator().manual_seed(2)) < 0.8
    wanted = valid.flatten().nonzero().flatten().tolist()
    orders = epoch_orders(valid, epochs=4)
    assert orders.shape == (4, len(wanted))
    for order in orders:
        batches = minibatches(order, num_minibatches)
        assert len(batches) == min(num_minibatches, len(wanted)) and all(len(b) for b in batches)
        assert max(map(len, batches)) - min(map(len, batches)) <= 1
        assert sorted(torch.cat(batches).tolist()) == wanted  # every valid sample, once
    assert len({tuple(order.tolist()) for order in orders}) == 4  # a fresh order each epoch


# -- training -----------------------------------------------------------------------------


#: The loops each training test runs: overlapped, synchronous, and with normalized rewards.
LOOPS = {
    "overlap": {"overlap": True},
    "synchronous": {"overlap": False},
    "reward-norm": {"overlap": True, "reward_norm": True},
    "advantage-ema": {"overlap": False, "advantage_ema": 0.1},
    "curriculum": {"overlap": True, "curriculum": True, "curriculum_start": 0.2},
    "decoupled": {"overlap": True, "decoupled": True},
}


@pytest.mark.parametrize("loop", LOOPS.values(), ids=LOOPS.keys())
def test_learns_the_corridor(tmp_path, loop):
    updates = 40
    cfg = ppo(
        tmp_path, "a", frames=updates * 64, num_envs=4, num_steps=16, num_minibatches=4,
        log_every=10, anneal_lr=True, **loop,
    )  # fmt: skip
    result = run(cfg)
    assert result.update == updates and result.agent_steps == updates * 64
    trained_success = evaluate_success(tmp_path, result.checkpoint)
    random_success = evaluate_success(tmp_path, result.checkpoint, untrained=True)
    assert trained_success >= 0.9 > 0.4 > random_success, (trained_success, random_success)
    with (tmp_path / "a" / "progress.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert len(rows) == updates // 10 and list(rows[0]) == list(CSV_FIELDS)
    assert math.isfinite(float(rows[-1]["approx_kl"])) and 0 <= float(rows[-1]["clipfrac"]) <= 1
    saved = load_checkpoint(result.checkpoint)
    assert saved["config"]["algo"] == "ppo" and saved["config"]["anneal_lr"] is True
    # Annealed: the last update's learning rate, a function of its index.
    last_lr = saved["optimizer_state"]["param_groups"][0]["lr"]
    assert last_lr == cfg.learning_rate(updates - 1) == pytest.approx(1e-3 / updates)
    # Normalized: the statistics of the valid steps' returns (an autoreset step is none).
    stats = saved.get("reward_stats")
    assert (stats is not None) == cfg.reward_norm
    assert stats is None or (stats["count"] > updates * 64 / 2 and 0 < stats["var"] < 1)
    # Running advantage statistics: in the checkpoint, of the corridor's advantages.
    assert ("advantage_stats" in saved) == (cfg.advantage_ema is not None)
    assert cfg.advantage_ema is None or saved["advantage_stats"]["var"] > 0
    # The curriculum widens from the start share to every start as the corridor is learnt.
    curriculum = cfg.resolved().curriculum  # None: on with the sparse reward alone
    assert ("curriculum" in saved) == curriculum
    if curriculum:
        shares = [float(row["start_share"]) for row in rows]
        assert shares == sorted(shares) and shares[-1] == saved["curriculum"]["share"] == 1.0
        assert shares[0] < 1


class InterruptedAtReset(SyncVectorEnv):
    """Ctrl-C in the ``at``-th reset: a segment start, right after a segment-end checkpoint."""

    def __init__(self, config: A2CConfig, at: int) -> None:
        super().__init__([lambda: RecordEpisodeStatistics(Corridor())] * config.num_envs)
        self.resets, self.at = 0, at

    def reset(self, **kwargs):
        self.resets += 1
        if self.resets == self.at:
            raise KeyboardInterrupt
        return super().reset(**kwargs)


@pytest.mark.parametrize("loop", LOOPS.values(), ids=LOOPS.keys())
def test_resume_equals_uninterrupted(tmp_path, loop):
    # The interrupted run has the whole run's budget, so its annealed learning rates are the
    # whole run's: it stops at update 10 (a segment end), and the resumed run does the rest.
    def whole_budget(name):
        return ppo(
            tmp_path, name, frames=20 * 10, checkpoint_every=5, log_every=5, anneal_lr=True,
            **loop,
        )  # fmt: skip

    whole = run(whole_budget("whole"))
    with pytest.raises(KeyboardInterrupt):
        train(
            whole_budget("parts"),
            make_envs=lambda cfg: InterruptedAtReset(cfg, at=3),
            progress=False,
        )
    assert load_checkpoint(tmp_path / "parts" / CHECKPOINT_NAME)["update"] == 10
    resumed = run(whole_budget("parts"), resume=True)
    assert resumed.update == 20
    assert same_parameters(whole.model, resumed.model)
    a = load_checkpoint(whole.checkpoint)
    b = load_checkpoint(resumed.checkpoint)
    assert torch.equal(a["rng"]["torch"], b["rng"]["torch"])
    assert a["optimizer_state"]["param_groups"] == b["optimizer_state"]["param_groups"]
    state_a, state_b = a["optimizer_state"]["state"], b["optimizer_state"]["state"]
    assert all(torch.equal(state_a[k]["exp_avg"], state_b[k]["exp_avg"]) for k in state_a)
    assert a.get("reward_stats") == b.get("reward_stats")
    assert a.get("curriculum") == b.get("curriculum")
    rows = (tmp_path / "parts" / "progress.csv").read_text().splitlines()
    updates = [int(r.split(",")[0]) for r in rows[1:]]
    assert updates == [5, 10, 15, 20]


@pytest.mark.parametrize("overlap", [True, False], ids=["overlap", "synchronous"])
def test_resume_with_more_frames_at_a_constant_lr_equals_uninterrupted(tmp_path, overlap):
    # test_a2c.py's check: the budget grows on resume, which an unannealed lr does not see.
    def part(name, updates):
        return ppo(
            tmp_path, name, frames=updates * 10, checkpoint_every=5, anneal_lr=False,
            overlap=overlap,
        )  # fmt: skip

    whole = run(part("whole", 20))
    assert run(part("parts", 10)).update == 10
    resumed = run(part("parts", 20), resume=True)
    assert resumed.update == 20 and same_parameters(whole.model, resumed.model)


def test_reward_scale_is_the_learner_s_units_not_the_log_s(tmp_path):
    # Rewards 4x as large, seen at 1/4: the same updates, bit for bit (powers of two are
    # exact); the logged returns are the env's own, 4x as large.
    def envs_times(factor):
        def corridor():
            return RecordEpisodeStatistics(TransformReward(Corridor(), lambda r: r * factor))

        return lambda cfg: SyncVectorEnv([corridor] * cfg.num_envs)

    def run_scaled(name, factor, scale):
        cfg = ppo(tmp_path, name, frames=6 * 10, reward_scale=scale, log_every=6)
        return train(cfg, make_envs=envs_times(factor), progress=False)

    plain, scaled = run_scaled("plain", 1.0, 1.0), run_scaled("scaled", 4.0, 0.25)
    assert same_parameters(plain.model, scaled.model)
    assert scaled.last_row["episodic_return"] == pytest.approx(
        4 * plain.last_row["episodic_return"]
    )
    assert not same_parameters(plain.model, run_scaled("quarter", 1.0, 0.25).model)
    with pytest.raises(ValueError, match="reward_scale"):
        A2CConfig(reward_scale=0.0).check()


def test_value_error_is_squared_up_to_the_huber_threshold_and_its_tangent_past_it():
    error = torch.tensor([-3.0, -1.0, -0.5, 0.0, 0.5, 1.0, 3.0], requires_grad=True)
    assert torch.equal(value_error(error, None), error**2)
    loss = value_error(error, 1.0)
    assert loss.tolist() == [5.0, 1.0, 0.25, 0.0, 0.25, 1.0, 5.0]
    loss.sum().backward()
    assert error.grad.tolist() == [-2.0, -2.0, -1.0, 0.0, 1.0, 2.0, 2.0]  # slope bounded at 2


@pytest.mark.parametrize("algo", ["a2c", "ppo"])
def test_value_huber_changes_only_the_updates_it_reaches(tmp_path, algo):
    # A threshold past every error trains as the squared error does, bit for bit; a small
    # one trains differently. The corridor's returns reach 1, so errors pass 0.01.
    def trained(name, huber):
        return run(ppo(tmp_path, name, algo=algo, frames=3 * 10, value_huber=huber)).model

    squared = trained("squared", None)
    assert same_parameters(squared, trained("far", 1e6))
    assert not same_parameters(squared, trained("near", 0.01))
    with pytest.raises(ValueError, match="value_huber"):
        A2CConfig(value_huber=0.0).check()


def test_decoupled_changes_only_the_updates_of_a_lagging_policy(tmp_path):
    # Synchronous, the proximal policy is the acting one: decoupled is a no-op, bit for bit.
    # Overlapped, from the second update on it is not, and the updates differ.
    def trained(name, **overrides):
        return run(ppo(tmp_path, name, frames=3 * 10, anneal_lr=False, **overrides)).model

    assert same_parameters(
        trained("sync", overlap=False), trained("sync-decoupled", overlap=False, decoupled=True)
    )
    assert not same_parameters(
        trained("lag", overlap=True), trained("lag-decoupled", overlap=True, decoupled=True)
    )


def test_decoupled_surrogate_by_hand(tmp_path):
    # The ratio is taken against the proximal policy and the clipped surrogate weighted by
    # proximal / acting probability: with the acting log-probabilities 1 below the model's
    # own and the proximal ones equal to them, every ratio is 1 and every weight e.
    model = run(ppo(tmp_path, "m", frames=10)).model
    rollout = hand_rollout_of(model)
    log_prob = model.evaluate_actions(rollout["obs"], rollout["actions"])[1].detach()
    cfg = ppo(tmp_path, "x", normalize_advantages=False, ent_coef=0.0, vf_coef=0.0)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.0)
    params = list(model.parameters())
    lagged = {**rollout, "log_probs": log_prob - 1.0, "proximal": log_prob}
    stats = _step(model, optimizer, params, lagged, {}, cfg)
    expected = -(math.e * rollout["advantages"]).mean()
    assert stats["policy_loss"] == pytest.approx(expected.item(), rel=1e-5)
    assert stats["approx_kl"] == pytest.approx(0.0, abs=1e-6) and stats["clipfrac"] == 0.0
    plain = _step(model, optimizer, params, {**rollout, "log_probs": log_prob}, {}, cfg)
    assert plain["policy_loss"] == pytest.approx(-rollout["advantages"].mean().item(), rel=1e-5)


def hand_rollout_of(model) -> dict[str, torch.Tensor]:
    """Six random corridor observations, actions, advantages and returns for ``model``."""
    generator = torch.Generator().manual_seed(0)
    obs = torch.randint(0, 256, (6, *model.obs_shape), generator=generator, dtype=torch.uint8)
    return {
        "obs": obs,
        "actions": torch.randint(0, model.num_actions, (6,), generator=generator),
        "advantages": torch.randn(6, generator=generator),
        "returns": torch.randn(6, generator=generator),
        "values": torch.zeros(6),
    }


def test_target_kl_stops_an_update_s_epochs(tmp_path):
    def adam_steps(name, **overrides):
        result = run(ppo(tmp_path, name, frames=3 * 10, **overrides))
        state = load_checkpoint(result.checkpoint)["optimizer_state"]["state"]
        return int(state[0]["step"])

    assert adam_steps("all") == 3 * 4 * 2  # updates x epochs x minibatches
    assert adam_steps("early", target_kl=1e-6) == 3 * 1 * 2  # one epoch each
    assert adam_steps("never", target_kl=10.0) == 3 * 4 * 2


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_trains_in_either_precision(tmp_path, precision):
    result = run(ppo(tmp_path, frames=3 * 10, precision=precision, overlap=False))
    assert result.model.precision == precision
    assert all(torch.isfinite(p).all() for p in result.model.parameters())
    assert all(math.isfinite(result.last_row[name]) for name in ("loss", *PPO_COLUMNS))


# -- per-algorithm defaults and older files ----------------------------------------------


def test_algo_picks_its_defaults_and_an_explicit_value_wins(tmp_path):
    for algo in ("a2c", "ppo"):
        resolved = A2CConfig(algo=algo).resolved()
        assert {name: getattr(resolved, name) for name in ALGO_DEFAULTS[algo]} == (
            ALGO_DEFAULTS[algo]
        )
    assert (A2CConfig().lr, A2CConfig().num_envs, A2CConfig().num_steps) == (None, None, None)
    assert A2CConfig().algo == "ppo"  # the default, since it learns where A2C did not
    ppo_config = A2CConfig(algo="ppo", frames=8 * 128 * 4 * 10)
    assert ppo_config.resolved().lr == 5e-4 and ppo_config.as_dict()["num_steps"] == 128
    assert ppo_config.steps_per_update == 8 * 128 and ppo_config.num_updates == 10
    assert A2CConfig(algo="a2c", frames=2 * 20 * 4 * 10).num_updates == 10  # 2 envs x 20 steps
    explicit = A2CConfig(algo="ppo", lr=1e-3, num_envs=3, anneal_lr=False).resolved()
    assert (explicit.lr, explicit.num_envs, explicit.num_steps) == (1e-3, 3, 128)
    assert explicit.learning_rate(5) == 1e-3 and not explicit.anneal_lr
    assert str(A2CConfig(algo="ppo", model="ts").run_dir) == "runs/ts-ppo-1bed-s0"
    with pytest.raises(ValueError, match="num_steps must be >= 1"):
        A2CConfig(algo="ppo", num_steps=0).check()
    with pytest.raises(ValueError, match="unknown algo 'dqn'"):
        A2CConfig(algo="dqn").check()
    assert "Default: a2c 7e-4, ppo 5e-4." in A2CConfig.help("lr")
    saved = load_checkpoint(run(ppo(tmp_path, frames=20, lr=None)).checkpoint)["config"]
    assert saved["lr"] == 5e-4 and saved["normalize_advantages"] is True  # resolved
    assert A2CConfig().aux_weights == A2CConfig(algo="a2c").aux_weights == {}  # off by default
    assert A2CConfig(aux_depth=0.5, aux_goal=0.0).aux_weights == {"depth": 0.5}


def test_checkpoints_from_before_algo_resume_as_a2c(tmp_path):
    cfg = config(tmp_path, frames=20, overlap=False)
    run(cfg)
    path = tmp_path / "run" / CHECKPOINT_NAME
    data = torch.load(path, weights_only=True)
    for name in ("algo", "anneal_lr", *PPO_FIELDS):
        del data["config"][name]
    torch.save(data, path)
    assert run(dataclasses.replace(cfg, frames=40), resume=True).update == 4
    with pytest.raises(CheckpointError, match="trained with algo='a2c', not 'ppo'"):
        run(dataclasses.replace(cfg, algo="ppo", frames=60), resume=True)


def test_progress_files_without_the_ppo_columns_still_resume_and_read(tmp_path):
    old_fields = [name for name in CSV_FIELDS if name not in PPO_COLUMNS]
    path = tmp_path / "progress.csv"
    with path.open("w", newline="") as file:
        writer = csv.DictWriter(file, old_fields)
        writer.writeheader()
        for update in (1, 2, 3):
            writer.writerow({**dict.fromkeys(old_fields, 0.5), "update": update})
    prepare_progress_csv(path, keep_until=2)  # what a resumed run does
    with path.open() as file:
        rows = list(csv.DictReader(file))
    assert [r["update"] for r in rows] == ["1", "2"] and list(rows[0]) == list(CSV_FIELDS)
    assert {r[name] for r in rows for name in PPO_COLUMNS} == {""}
    assert list(read_curve(path).success) == [0.5, 0.5]

"""Running advantage statistics (`vin_doom.agents.advantage_norm`): a rollout standardised
with the moving average of every rollout's mean and variance, so a quiet rollout stays quiet."""

import pytest
import torch

from vin_doom.agents.advantage_norm import EPSILON, AdvantageNormalizer
from vin_doom.agents.config import A2CConfig
from vin_doom.agents.rollout import Rollout

STEPS, ENVS = 8, 2


def rollout_of(advantages: torch.Tensor, valid: torch.Tensor | None = None) -> Rollout:
    rollout = Rollout.empty(STEPS, ENVS, (1, 2, 2))
    rollout.advantages = advantages.clone()
    rollout.valid[:] = True if valid is None else valid
    return rollout


def test_the_first_rollout_is_standardised_over_its_valid_steps_alone():
    advantages = torch.arange(STEPS * ENVS, dtype=torch.float32).reshape(STEPS, ENVS)
    valid = torch.ones(STEPS, ENVS, dtype=torch.bool)
    valid[3, 1] = False
    advantages[3, 1] = 1e6  # an autoreset step: no transition, not in the statistics
    rollout = rollout_of(advantages, valid)
    AdvantageNormalizer(0.1).normalize(rollout)
    kept = rollout.advantages[valid].double()
    assert kept.mean() == pytest.approx(0.0, abs=1e-6)
    assert kept.std(correction=0) == pytest.approx(1.0, rel=1e-6)


def test_a_quiet_rollout_after_a_rare_event_keeps_its_small_scale():
    """What per-batch standardisation loses: noise of std 0.01 comes out near 0.01 / the
    event's spread, not at std 1."""
    event = torch.zeros(STEPS, ENVS)
    event[-1, 0] = 10.0  # an arrival
    noise = torch.randn(STEPS, ENVS, generator=torch.Generator().manual_seed(0)) * 0.01
    normalizer = AdvantageNormalizer(0.1)
    normalizer.normalize(rollout_of(event))
    quiet = rollout_of(noise)
    normalizer.normalize(quiet)
    event_var = float(event.double().var(correction=0))
    noise_mean = float(noise.double().mean())
    noise_var = float(noise.double().var(correction=0))
    assert normalizer.mean == pytest.approx(0.9 * float(event.mean()) + 0.1 * noise_mean)
    assert normalizer.var == pytest.approx(0.9 * event_var + 0.1 * noise_var)
    assert float(quiet.advantages.std()) < 0.01  # per batch, it would be 1
    expected = (noise - normalizer.mean) / (normalizer.var + EPSILON) ** 0.5
    torch.testing.assert_close(quiet.advantages, expected)


def test_state_round_trips():
    normalizer = AdvantageNormalizer(0.05)
    normalizer.normalize(rollout_of(torch.randn(STEPS, ENVS)))
    again = AdvantageNormalizer(0.05)
    again.load(normalizer.state())
    assert again == normalizer


@pytest.mark.parametrize("weight", [0.0, -0.1, 1.5])
def test_weights_outside_0_1_are_refused(weight):
    with pytest.raises(ValueError, match="advantage_ema"):
        A2CConfig(advantage_ema=weight).check()


def test_it_replaces_the_batch_statistics_and_contradicts_no_normalization():
    assert A2CConfig(algo="ppo").batch_normalized_advantages
    assert not A2CConfig(algo="ppo", advantage_ema=0.01).batch_normalized_advantages
    assert not A2CConfig(algo="a2c", advantage_ema=0.01).batch_normalized_advantages
    A2CConfig(algo="a2c", advantage_ema=0.01).check()  # a2c's default is off: no clash
    with pytest.raises(ValueError, match="no-normalize-advantages"):
        A2CConfig(advantage_ema=0.01, normalize_advantages=False).check()

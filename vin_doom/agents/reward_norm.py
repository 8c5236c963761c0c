"""Rewards in units of the return's spread (`RewardNormalizer`, ``--reward-norm``).

What Gymnasium's ``NormalizeReward`` and SB3's ``VecNormalize(norm_reward=True)`` do, and
CleanRL's continuous PPO with them: each reward is divided by the running standard
deviation of the discounted return (not centred, so the sign of a reward stays). A fixed
``--reward-scale`` suits one scene (0.1 helped in 1bed and hurt in 4bed, docs/results.md);
the running deviation follows each scene's returns, and the learner's alone: the logged
returns stay the env's.

Two differences from those wrappers keep runs exact and distributed runs one run:

- The statistics are updated once per rollout, from every valid step of it (the returns of
  all ranks' envs, summed over the ranks: one all-reduce per update), and that rollout's
  rewards are divided by the deviation that includes them. The wrappers update per step.
- Each env's running return starts from 0 at a segment start, where the loop resets every
  env (`vin_doom.agents.trainer`), so a checkpoint holds the statistics alone (`state`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

from vin_doom.agents.rollout import Rollout

#: Added to the variance before the square root (Gymnasium's and SB3's epsilon).
EPSILON = 1e-8
#: The statistics before any return: variance 1 with the weight of this many samples, as
#: Gymnasium's ``RunningMeanStd`` starts (no division by 0 on the first rollout).
PRIOR_COUNT = 1e-4


def moments(
    sample: torch.Tensor, total: Callable[[torch.Tensor], torch.Tensor] = lambda t: t
) -> torch.Tensor:
    """``[count, sum, sum of squares]`` of ``sample``, summed over the ranks by ``total``:
    one all-reduce gives the statistics of every rank's batch."""
    return total(torch.stack([sample.new_tensor(len(sample)), sample.sum(), sample.square().sum()]))


@dataclass
class RewardNormalizer:
    """The running mean and variance of the discounted return (``gamma``) over every valid
    step so far, and each env's return of its current episode."""

    gamma: float
    count: float = PRIOR_COUNT
    mean: float = 0.0
    var: float = 1.0
    running: torch.Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.float64))

    def restart(self, num_envs: int) -> None:
        """Every env starts a new episode (a segment start): their returns from 0."""
        self.running = torch.zeros(num_envs, dtype=torch.float64)

    def normalize(
        self, rollout: Rollout, total: Callable[[torch.Tensor], torch.Tensor] = lambda t: t
    ) -> None:
        """Divide ``rollout.rewards`` in place by the deviation of the returns seen so far,
        this rollout's included. ``total`` sums a tensor over the ranks (distributed)."""
        rewards = rollout.rewards.double()
        ended = rollout.terminated | rollout.truncated
        returns = torch.zeros_like(rewards)
        running = self.running
        for step in range(rewards.shape[0]):
            running = running * self.gamma + rewards[step]
            returns[step] = running
            running = torch.where(ended[step], 0.0, running)
        self.running = running
        sample = returns[rollout.valid]  # an autoreset step is no transition
        self.add(moments(sample, total))
        rollout.rewards /= math.sqrt(self.var + EPSILON)

    def add(self, batch: torch.Tensor) -> None:
        """Merge a batch given as its `moments`, ``[count, sum, sum of squares]`` (Chan et
        al.'s update)."""
        count, total, squares = (float(m) for m in batch)
        if count == 0:
            return
        batch_mean = total / count
        batch_var = max(squares / count - batch_mean**2, 0.0)
        delta, merged = batch_mean - self.mean, self.count + count
        spread = self.var * self.count + batch_var * count + delta**2 * self.count * count / merged
        self.mean += delta * count / merged
        self.var, self.count = spread / merged, merged

    def state(self) -> dict[str, float]:
        """What a checkpoint keeps (`load`)."""
        return {"count": self.count, "mean": self.mean, "var": self.var}

    def load(self, state: dict[str, float]) -> None:
        self.count, self.mean, self.var = state["count"], state["mean"], state["var"]

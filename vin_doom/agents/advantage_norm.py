"""Advantages standardised with running statistics (``--advantage-ema``), not each batch's.

Per-batch standardisation (``--normalize-advantages``) gives every minibatch advantages of
std 1. Under the sparse reward most rollouts hold no arrival: their advantages are the
critic's noise, and standardising them makes that noise as large as an arrival's signal, so
the policy walks away from what it learnt. An exponential moving average of every rollout's
mean and variance keeps a rollout without an arrival at the small scale it has next to one
with an arrival (ALF's PPO and actor-critic do the same, for rare events a batch may miss).

The statistics are updated once per rollout from its valid steps (summed over the ranks of
a distributed run), and that rollout is standardised with the statistics that include it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from vin_doom.agents.reward_norm import moments
from vin_doom.agents.rollout import Rollout

#: Added to the variance before the square root.
EPSILON = 1e-8


@dataclass
class AdvantageNormalizer:
    """The moving mean and variance of the advantages, ``weight`` on each new rollout's
    (the first rollout's are taken whole)."""

    weight: float
    mean: float = 0.0
    var: float = 1.0
    seen: bool = False

    def normalize(
        self, rollout: Rollout, total: Callable[[torch.Tensor], torch.Tensor] = lambda t: t
    ) -> None:
        """Standardise ``rollout.advantages`` in place with the statistics that include its
        valid steps; ``total`` sums a tensor over the ranks (distributed)."""
        sample = rollout.advantages[rollout.valid].double()
        count, sums, squares = (float(m) for m in moments(sample, total))
        if count > 0:
            mean = sums / count
            var = max(squares / count - mean**2, 0.0)
            keep = 1.0 - self.weight if self.seen else 0.0
            self.mean = keep * self.mean + (1.0 - keep) * mean
            self.var = keep * self.var + (1.0 - keep) * var
            self.seen = True
        rollout.advantages = (rollout.advantages - self.mean) / math.sqrt(self.var + EPSILON)

    def state(self) -> dict[str, float]:
        """What a checkpoint keeps (`load`)."""
        return {"mean": self.mean, "var": self.var, "seen": float(self.seen)}

    def load(self, state: dict[str, float]) -> None:
        self.mean, self.var, self.seen = state["mean"], state["var"], bool(state["seen"])

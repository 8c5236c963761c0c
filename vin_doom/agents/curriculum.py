"""A start-distance curriculum (`Curriculum`, ``vin train --curriculum``).

Every 4bed run with the defaults spends its first 400-600k frames near a random policy's
success before it finds the goal at all (docs/results.md). The curriculum starts episodes
near the goal and moves them out as the agent succeeds: starts are drawn from the share of
the start cells nearest the goal (`vin_doom.envs.env.VinEnv.set_start_share`), doubled
each time the training success of the last 100 episodes at that share reaches the target,
up to every start cell. The policy and the evaluation never see the share.

It is the run's state: decided between updates from the episodes every rank counted (the
same on every rank), set on the envs before each rollout (so an env whose worker was
started again gets it too) and kept in the checkpoint, so a resumed run widens as the
uninterrupted one does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: The window of episodes at a share whose success rate can widen it (the training success's
#: window, `vin_doom.agents.progress.RECENT_EPISODES`): fewer give a rate too noisy to act on;
#: the rate of every episode at the share would lag far behind once the agent has learnt.
WINDOW = 100
#: Each widening multiplies the share by this, up to 1.
GROWTH = 2.0


@dataclass
class Curriculum:
    """The share of the start cells starts come from, and the last `WINDOW` episodes
    finished at it (1: a success)."""

    share: float
    target: float
    recent: list[float] = field(default_factory=list)

    def count(self, success: float) -> None:
        """An episode that finished (``success`` 1 or 0)."""
        self.recent = [*self.recent[-(WINDOW - 1) :], success]

    def widen(self) -> bool:
        """Move the starts out if the last `WINDOW` episodes at this share succeeded often
        enough; whether it did."""
        if self.share >= 1 or len(self.recent) < WINDOW:
            return False
        if sum(self.recent) / len(self.recent) < self.target:
            return False
        self.share = min(1.0, self.share * GROWTH)
        self.recent = []
        return True

    def done(self) -> bool:
        """At the whole start distribution, with a full window of episodes finished there."""
        return self.share >= 1 and len(self.recent) >= WINDOW

    def state(self) -> dict[str, Any]:
        """What a checkpoint keeps (`load`)."""
        return {"share": self.share, "recent": list(self.recent)}

    def load(self, state: dict[str, Any]) -> None:
        self.share = float(state["share"])
        self.recent = [float(s) for s in state["recent"]]

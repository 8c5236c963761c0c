"""One rollout's storage (`Rollout`): what the training loop collects and an update reads.

Its own module so that the loop (`vin_doom.agents.trainer`) and the algorithms it drives
(`vin_doom.agents.a2c`, `vin_doom.agents.ppo`) share it without importing each other.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch


@dataclass
class Rollout:
    """One rollout's storage, ``(num_steps, num_envs, ...)`` tensors, preallocated.

    The loop fills the steps; the algorithm's ``estimate`` fills ``advantages`` and
    ``returns`` (and PPO's ``order``); its ``learn`` trains on them.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor  # of the actions, under the policy that acted
    rewards: torch.Tensor
    values: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    valid: torch.Tensor  # False: an autoreset step, no transition (see the trainer)
    advantages: torch.Tensor
    returns: torch.Tensor  # the value targets
    #: PPO: each epoch's order of the valid samples, ``(update_epochs, valid steps)`` indices
    #: into the flattened ``(num_steps * num_envs)`` steps; empty for A2C.
    order: torch.Tensor
    #: The index (from 0) of the update that trains on this rollout: the lr schedule's clock.
    update: int = 0
    #: Auxiliary targets of each step's observation, ``name -> (num_steps, num_envs, h, w)``
    #: uint8 (`vin_doom.agents.auxiliary`); empty when no auxiliary loss is trained.
    targets: dict[str, torch.Tensor] = field(default_factory=dict)

    @classmethod
    def empty(
        cls,
        num_steps: int,
        num_envs: int,
        obs_shape: tuple[int, ...],
        target_shapes: dict[str, tuple[int, ...]] | None = None,
    ) -> Rollout:
        shape = (num_steps, num_envs)
        targets = {
            name: torch.zeros((*shape, *target), dtype=torch.uint8)
            for name, target in (target_shapes or {}).items()
        }
        return cls(
            obs=torch.zeros((*shape, *obs_shape), dtype=torch.uint8),
            actions=torch.zeros(shape, dtype=torch.long),
            log_probs=torch.zeros(shape),
            rewards=torch.zeros(shape),
            values=torch.zeros(shape),
            terminated=torch.zeros(shape, dtype=torch.bool),
            truncated=torch.zeros(shape, dtype=torch.bool),
            valid=torch.zeros(shape, dtype=torch.bool),
            advantages=torch.zeros(shape),
            returns=torch.zeros(shape),
            order=torch.zeros((0, 0), dtype=torch.long),
            targets=targets,
        )

    def observe(self, step: int, obs: torch.Tensor, targets: dict[str, torch.Tensor]) -> None:
        """Store step ``step``'s observation and its auxiliary targets."""
        self.obs[step] = obs
        for name, target in targets.items():
            self.targets[name][step] = target

    def to(self, device: torch.device) -> Rollout:
        """This rollout with its tensors on ``device`` (itself when they are there)."""
        if self.obs.device == device:
            return self
        moved = {
            f.name: getattr(self, f.name).to(device)
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), torch.Tensor)
        }
        targets = {name: target.to(device) for name, target in self.targets.items()}
        return dataclasses.replace(self, **moved, targets=targets)

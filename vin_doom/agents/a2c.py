"""Synchronous advantage actor-critic (A2C): its advantage estimate and its update.

"Fast Transfer Navigation for Autonomous Robots", Section 3.1 (A2C, Eq. 1-2) and 5.1 (Adam).
The two functions the training loop (`vin_doom.agents.trainer`) asks of an algorithm:
`estimate` (n-step returns, `n_step_returns`) and `learn` (one gradient step on the rollout).
The autoreset semantics they follow are the trainer's (its module docstring).
"""

from __future__ import annotations

import torch
from torch import nn

from vin_doom.agents import distributed
from vin_doom.agents.auxiliary import auxiliary_loss
from vin_doom.agents.config import A2CConfig
from vin_doom.agents.learner import gradient_step, value_error
from vin_doom.agents.models import ActorCritic
from vin_doom.agents.rollout import Rollout


def n_step_returns(
    rewards: torch.Tensor,
    values: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    valid: torch.Tensor,
    next_value: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """n-step returns of a ``(num_steps, num_envs)`` rollout, bootstrapped from ``next_value``
    (the value of the observation after the last step).

    Step ``t``'s return is ``r_t + gamma * R_{t+1}``, where ``R_{t+1}`` is 0 if step ``t``
    terminated, the value of the observation after it (``values[t + 1]``, or ``next_value``
    at the rollout's end) if it was truncated, and the next step's return otherwise. An
    invalid (autoreset) step gets its own value as return: zero advantage (it is also masked
    out of the loss) and nothing flows across it, as the step before it always ended.
    """
    returns = torch.zeros_like(rewards)
    future = next_value
    for t in reversed(range(rewards.shape[0])):
        value_after = next_value if t == rewards.shape[0] - 1 else values[t + 1]
        future = torch.where(truncated[t], value_after, future)
        future = torch.where(terminated[t], torch.zeros_like(future), future)
        future = rewards[t] + gamma * future
        future = torch.where(valid[t], future, values[t])
        returns[t] = future
    return returns


def estimate(rollout: Rollout, next_value: torch.Tensor, config: A2CConfig) -> None:
    """Fill ``rollout.returns`` (`n_step_returns`, bootstrapped from ``next_value``) and
    ``rollout.advantages`` (returns minus values)."""
    rollout.returns = n_step_returns(
        rollout.rewards,
        rollout.values,
        rollout.terminated,
        rollout.truncated,
        rollout.valid,
        next_value,
        config.gamma,
    )
    rollout.advantages = rollout.returns - rollout.values


def learn(
    model: ActorCritic,
    optimizer: torch.optim.Optimizer,
    params: list[nn.Parameter],
    rollout: Rollout,
    config: A2CConfig,
) -> dict[str, float]:
    """One A2C update on ``rollout`` (its advantages estimated): loss over the valid steps,
    gradient clip, Adam step. Returns the logged losses."""
    mask = rollout.valid.flatten().float()
    count = mask.sum().clamp(min=1.0)
    _, log_prob, entropy, new_value, predictions = model.evaluate_actions(
        rollout.obs.flatten(0, 1), rollout.actions.flatten()
    )
    advantages = rollout.advantages.flatten()
    if config.batch_normalized_advantages:
        advantages = _normalized(advantages, mask, count)
    if config.overlap:
        # The rollout came from the actor, one update behind: weight each step by
        # min(1, pi/mu), the truncated importance ratio of IMPALA's V-trace policy
        # gradient, so that a step the last update already made less likely is not
        # pushed again at full weight.
        ratio = (log_prob.detach() - rollout.log_probs.flatten()).exp().clamp(max=1.0)
        advantages = advantages * ratio
    policy_loss = -(advantages * log_prob * mask).sum() / count
    error = new_value.flatten() - rollout.returns.flatten()
    value_loss = (value_error(error, config.value_huber) * mask).sum() / count
    entropy_mean = (entropy * mask).sum() / count
    targets = {name: target.flatten(0, 1) for name, target in rollout.targets.items()}
    aux_loss, aux_logged = auxiliary_loss(predictions, targets, config.aux_weights, mask)
    loss = policy_loss + config.vf_coef * value_loss - config.ent_coef * entropy_mean + aux_loss
    # weight: a distributed run's gradient is the one of the loss over every rank's steps.
    grad_norm = gradient_step(loss, optimizer, params, config.max_grad_norm, float(mask.sum()))
    return {
        "loss": loss.item(),
        "policy_loss": policy_loss.item(),
        "value_loss": value_loss.item(),
        "entropy": entropy_mean.item(),
        "grad_norm": float(grad_norm),
        **aux_logged,
    }


def _normalized(values: torch.Tensor, mask: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """``values`` standardised to mean 0 and std 1 over the entries where ``mask`` is 1 (of
    every rank, in a distributed run: `vin_doom.agents.distributed.mean_std`)."""
    if distributed.active():
        mean, std = distributed.mean_std(values, mask)
        return (values - mean) / (std + 1e-8)
    mean = (values * mask).sum() / count
    std = (((values - mean) ** 2 * mask).sum() / count).sqrt()
    return (values - mean) / (std + 1e-8)

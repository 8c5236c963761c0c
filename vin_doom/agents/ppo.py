"""Proximal policy optimisation (PPO): the generalised advantage estimate and the update.

Schulman et al. 2017 (PPO, the clipped surrogate) and 2016 (GAE), as CleanRL's ``ppo_atari``
does them. The two functions the training loop (`vin_doom.agents.trainer`) asks of an
algorithm: `estimate` (GAE advantages, their returns, and each epoch's minibatch order) and
`learn` (``update_epochs`` passes of ``num_minibatches`` Adam steps over the rollout).

Autoreset (the trainer's module docstring): an invalid step is no sample of any minibatch and
gets advantage 0; no advantage flows across an episode's end; a truncated step bootstraps
from the value of the final observation, a terminated one from zero.

Overlap (`vin_doom.agents.learner.ThreadedLearner`): the rollout comes from a policy one
update behind the learner's. By default the probability ratio is taken against the
log-probabilities of the policy that acted, so the clip bounds the step away from that policy;
the first minibatch's ratio is then not 1, and a share of the samples starts clipped.
``decoupled`` (Hilton et al. 2021, "Batch size-invariance for policy optimization") takes the
ratio against the *proximal* policy, the learner's weights as the update starts, and weights
each sample by the proximal over the acting policy's probability of its action: the clip
bounds this update's step, and the weight corrects for the lag.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from vin_doom.agents import distributed
from vin_doom.agents.auxiliary import auxiliary_loss
from vin_doom.agents.config import A2CConfig
from vin_doom.agents.learner import gradient_step, value_error
from vin_doom.agents.models import ActorCritic
from vin_doom.agents.rollout import Rollout


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    terminated: torch.Tensor,
    truncated: torch.Tensor,
    valid: torch.Tensor,
    next_value: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> torch.Tensor:
    """GAE advantages of a ``(num_steps, num_envs)`` rollout, bootstrapped from ``next_value``
    (the value of the observation after the last step).

    ``delta_t = r_t + gamma * V_next * (1 - terminated_t) - V_t`` with ``V_next`` the value of
    the observation after step ``t`` (``values[t + 1]``, or ``next_value`` at the rollout's
    end; after a truncated step that is the final observation's), and
    ``A_t = delta_t + gamma * lambda * (1 - done_t) * A_{t+1}``. An invalid (autoreset) step
    gets 0; the step before it always ended, so nothing crosses it.
    """
    advantages = torch.zeros_like(rewards)
    future = torch.zeros_like(next_value)  # A_{t+1}
    for t in reversed(range(rewards.shape[0])):
        value_after = next_value if t == rewards.shape[0] - 1 else values[t + 1]
        going_on = (~terminated[t]).float()
        delta = rewards[t] + gamma * value_after * going_on - values[t]
        not_done = (~(terminated[t] | truncated[t])).float()
        future = delta + gamma * gae_lambda * not_done * future
        future = torch.where(valid[t], future, torch.zeros_like(future))
        advantages[t] = future
    return advantages


def epoch_orders(valid: torch.Tensor, epochs: int) -> torch.Tensor:
    """``(epochs, valid steps)`` indices into ``valid.flatten()``: each row a fresh random
    permutation of the valid steps, drawn from torch's global generator. A rank of a
    distributed run draws the permutations of all the ranks' steps and keeps its own
    (`vin_doom.agents.distributed.World.own_order`), as its generator must draw what one
    process with all the envs draws."""
    flat, world = valid.flatten(), distributed.world()
    rows = []
    for _ in range(epochs):
        permutation = world.own_order(torch.randperm(flat.numel() * world.size), valid.shape[-1])
        rows.append(permutation[flat[permutation]])
    return torch.stack(rows)


def minibatches(
    order: torch.Tensor, num_minibatches: int, keep_empty: bool = False
) -> list[torch.Tensor]:
    """One epoch's ``order`` cut into ``num_minibatches`` nearly equal minibatches (fewer,
    none empty, when there are fewer valid steps; ``keep_empty``: always that many, as every
    rank of a distributed run must step together)."""
    return [idx for idx in order.tensor_split(num_minibatches) if keep_empty or len(idx)]


def estimate(rollout: Rollout, next_value: torch.Tensor, config: A2CConfig) -> None:
    """Fill ``rollout.advantages`` (`gae`), ``rollout.returns`` (advantages + values: the
    value targets) and ``rollout.order`` (`epoch_orders`).

    Runs in the loop's thread: the permutations then come from torch's global generator at
    the same point of its stream, which the checkpoint saves, in every run of a seed, resumed
    or not; drawn in the learner's thread they would interleave with the action sampling.
    """
    rollout.advantages = gae(
        rollout.rewards,
        rollout.values,
        rollout.terminated,
        rollout.truncated,
        rollout.valid,
        next_value,
        config.gamma,
        config.gae_lambda,
    )
    rollout.returns = rollout.advantages + rollout.values
    rollout.order = epoch_orders(rollout.valid, config.update_epochs)


def learn(
    model: ActorCritic,
    optimizer: torch.optim.Optimizer,
    params: list[nn.Parameter],
    rollout: Rollout,
    config: A2CConfig,
) -> dict[str, float]:
    """One PPO update on ``rollout`` (its advantages estimated): for each epoch's order, an
    Adam step per minibatch; the epochs end early once the last minibatch's approximate KL
    exceeds ``target_kl``. Returns the losses averaged over the minibatches."""
    batch = {
        name: getattr(rollout, name).flatten(0, 1)
        for name in ("obs", "actions", "log_probs", "values", "advantages", "returns")
    }
    if config.decoupled and config.overlap:
        batch["proximal"] = proximal_log_probs(model, batch, config.num_minibatches)
    targets = {name: target.flatten(0, 1) for name, target in rollout.targets.items()}
    stats: list[dict[str, float]] = []
    together = distributed.active()  # every rank takes each step: the same number of them
    for order in rollout.order:
        last_kl, last_size = 0.0, 0  # of the epoch's last minibatch
        for indices in minibatches(order, config.num_minibatches, keep_empty=together):
            last_kl, last_size = 0.0, len(indices)
            if not len(indices):  # this rank's share of a distributed minibatch is empty
                gradient_step(None, optimizer, params, config.max_grad_norm, weight=0.0)
                continue
            minibatch = {name: tensor[indices] for name, tensor in batch.items()}
            minibatch_targets = {name: target[indices] for name, target in targets.items()}
            stats.append(_step(model, optimizer, params, minibatch, minibatch_targets, config))
            last_kl = stats[-1]["approx_kl"]
        if config.target_kl is None:
            continue
        # Distributed: the KL over every rank's share, so that every rank stops alike.
        if distributed.weighted_mean(last_kl, float(last_size)) > config.target_kl:
            break
    return {name: float(np.mean([s[name] for s in stats])) for name in stats[0]}


def proximal_log_probs(
    model: ActorCritic, batch: dict[str, torch.Tensor], chunks: int
) -> torch.Tensor:
    """The log-probability of each step's action under ``model`` as it is now (no grad), in
    ``chunks`` pieces, as the minibatches bound the memory of a forward pass."""
    with torch.no_grad():
        pieces = [
            model.evaluate_actions(obs, actions)[1]
            for obs, actions in zip(
                batch["obs"].tensor_split(chunks), batch["actions"].tensor_split(chunks)
            )
        ]
    return torch.cat(pieces)


def _step(
    model: ActorCritic,
    optimizer: torch.optim.Optimizer,
    params: list[nn.Parameter],
    minibatch: dict[str, torch.Tensor],
    targets: dict[str, torch.Tensor],
    config: A2CConfig,
) -> dict[str, float]:
    """One Adam step on one minibatch: clipped surrogate, (clipped) value loss, entropy
    bonus, auxiliary losses (`vin_doom.agents.auxiliary`)."""
    _, log_prob, entropy, new_value, predictions = model.evaluate_actions(
        minibatch["obs"], minibatch["actions"]
    )
    proximal = minibatch.get("proximal")
    log_ratio = log_prob - (minibatch["log_probs"] if proximal is None else proximal)
    ratio = log_ratio.exp()
    advantages = minibatch["advantages"]
    normalize = config.batch_normalized_advantages
    if normalize and distributed.active():  # over every rank's share
        mean, std = distributed.mean_std(advantages)
        advantages = (advantages - mean) / (std + 1e-8)
    elif normalize:
        # Population std: defined for a minibatch of one (rollouts in tests are tiny).
        advantages = (advantages - advantages.mean()) / (advantages.std(correction=0) + 1e-8)
    clip = config.clip_coef
    surrogate = torch.max(-advantages * ratio, -advantages * ratio.clamp(1 - clip, 1 + clip))
    if proximal is not None:  # the lag's correction: proximal over acting probability
        surrogate = surrogate * (proximal - minibatch["log_probs"]).exp()
    policy_loss = surrogate.mean()
    new_value, returns, old_value = new_value.flatten(), minibatch["returns"], minibatch["values"]
    value_loss = value_error(new_value - returns, config.value_huber)
    if config.clip_vloss:
        clipped = old_value + (new_value - old_value).clamp(-clip, clip)
        value_loss = torch.max(value_loss, value_error(clipped - returns, config.value_huber))
    value_loss = 0.5 * value_loss.mean()
    entropy_mean = entropy.mean()
    aux_loss, aux_logged = auxiliary_loss(predictions, targets, config.aux_weights)
    loss = policy_loss - config.ent_coef * entropy_mean + config.vf_coef * value_loss + aux_loss
    # weight: a distributed run's gradient is the one of the loss over every rank's share.
    size = float(len(returns))
    grad_norm = gradient_step(loss, optimizer, params, config.max_grad_norm, size)
    with torch.no_grad():  # CleanRL's estimators of KL(old || new) and of the clipped share
        approx_kl = ((ratio - 1) - log_ratio).mean()
        clipfrac = ((ratio - 1).abs() > clip).float().mean()
    return {
        "loss": loss.item(),
        "policy_loss": policy_loss.item(),
        "value_loss": value_loss.item(),
        "entropy": entropy_mean.item(),
        "grad_norm": float(grad_norm),
        "approx_kl": approx_kl.item(),
        "clipfrac": clipfrac.item(),
        **aux_logged,
    }

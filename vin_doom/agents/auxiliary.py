"""Auxiliary losses: heads that predict what the env's other buffers show (depth, where the
goal is) from the frames, as Mirowski et al. 2017 ("Learning to Navigate in Complex
Environments") predict depth. The loss shapes the shared features; the policy still acts on
pixels alone, and the heads play no part in acting or evaluation.

Targets are uint8 arrays (`vin_doom.envs.wrappers.AUX_TARGETS`, `AUX_SHAPES`); a head regresses
the map divided by its `TARGET_SCALES` and clipped to [0, 1], with a squared error.
"""

from __future__ import annotations

import torch

#: What a target's uint8 value is divided by, so that the regressed map spans about [0, 1].
#: ViZDoom's depth buffer is coarse: in the shipped apartments 99% of its values are under
#: 30 (median 1-2: floor and ceiling are near), so depth is in units of 32. The goal map is
#: a share of pixels times 255; the pointgoal's three numbers span 0-255.
TARGET_SCALES = {"depth": 32.0, "goal": 255.0, "pointgoal": 255.0}


def auxiliary_loss(
    predictions: dict[str, torch.Tensor],
    targets: dict[str, torch.Tensor],
    weights: dict[str, float],
    mask: torch.Tensor | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """``sum_k weights[k] * MSE_k`` and each ``"<k>_loss"`` (unweighted) for logging.

    ``MSE_k`` is the mean over the samples (those where ``mask`` is 1, if given) of the
    squared error averaged over the map. Zero with no weights.
    """
    total = torch.zeros(())
    logged: dict[str, float] = {}
    for name, weight in weights.items():
        target = (targets[name].float() / TARGET_SCALES[name]).clamp(max=1.0)
        error = ((predictions[name] - target) ** 2).flatten(1).mean(1)
        counted = torch.ones_like(error) if mask is None else mask
        loss = (error * counted).sum() / counted.sum().clamp(min=1.0)
        total = total + weight * loss
        logged[f"{name}_loss"] = loss.item()
    return total, logged

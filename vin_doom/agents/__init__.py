"""Agents of "Fast Transfer Navigation for Autonomous Robots": A2C, tutor-student (TS) and
attention-based tutor-student (ATS) actor-critic networks, and their trainer (A2C or PPO).

The networks load on first use (PEP 562), so that importing `vin_doom.agents.config` (the
command line's option source) does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

from vin_doom.agents.config import ALGOS, MODELS, PRECISIONS, A2CConfig

_FROM_MODELS = (
    "MODEL_CLASSES",
    "A2CNet",
    "ATSNet",
    "ActorCritic",
    "FeatureExtractor",
    "SelfAttention2d",
    "TutorModule",
    "TutorStudentNet",
    "count_parameters",
    "make_model",
)

__all__ = ["ALGOS", "MODELS", "PRECISIONS", "A2CConfig", *_FROM_MODELS]


def __getattr__(name: str) -> Any:
    if name in _FROM_MODELS:
        return getattr(importlib.import_module("vin_doom.agents.models"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

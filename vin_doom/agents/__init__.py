"""Agents of "Fast Transfer Navigation for Autonomous Robots": A2C, tutor-student (TS) and
attention-based tutor-student (ATS) actor-critic networks (torch only)."""

from vin_doom.agents.models import (
    MODELS,
    A2CNet,
    ActorCritic,
    ATSNet,
    FeatureExtractor,
    SelfAttention2d,
    TutorModule,
    TutorStudentNet,
    count_parameters,
    make_model,
)

__all__ = [
    "MODELS",
    "A2CNet",
    "ATSNet",
    "ActorCritic",
    "FeatureExtractor",
    "SelfAttention2d",
    "TutorModule",
    "TutorStudentNet",
    "count_parameters",
    "make_model",
]

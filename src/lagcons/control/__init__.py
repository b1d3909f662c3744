"""Consensus controllers: the protocols (per robot, and for the whole fleet), the paper's
dynamic feedback and the baselines."""

from .batched import FleetController
from .dynamic_feedback import DynamicFeedbackConsensus
from .pd import PDConsensus
from .protocol import Controller
from .static_feedback import StaticFeedbackConsensus

__all__ = [
    "Controller",
    "FleetController",
    "DynamicFeedbackConsensus",
    "StaticFeedbackConsensus",
    "PDConsensus",
]

"""Consensus controllers: the protocol, the paper's dynamic feedback and the baselines."""

from .dynamic_feedback import DynamicFeedbackConsensus
from .pd import PDConsensus
from .protocol import Controller
from .static_feedback import StaticFeedbackConsensus

__all__ = ["Controller", "DynamicFeedbackConsensus", "StaticFeedbackConsensus", "PDConsensus"]

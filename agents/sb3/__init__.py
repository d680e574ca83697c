"""Stable-Baselines3 integration: the value-network policy and V-learning (Algorithm 1)."""

from agents.sb3.policies import ValueNetPolicy
from agents.sb3.vlearning import IncompleteCheckpointWarning, TrainingDivergedError, VLearning

__all__ = ["IncompleteCheckpointWarning", "TrainingDivergedError", "VLearning", "ValueNetPolicy"]

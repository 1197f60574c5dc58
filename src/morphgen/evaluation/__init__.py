"""Evaluation: batched episodes (rollout) and where they run (backends)."""

from morphgen.evaluation.rollout import EnvPool, EpisodeBatch, EpisodeResults, run_batch

__all__ = ["EnvPool", "EpisodeBatch", "EpisodeResults", "run_batch"]

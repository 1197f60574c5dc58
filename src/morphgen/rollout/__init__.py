"""Rollouts: batched episodes of a controller on morphologies (episodes.py) and where they run (backends)."""

from morphgen.rollout.episodes import EnvPool, EpisodeBatch, EpisodeResults, run_batch

__all__ = ["EnvPool", "EpisodeBatch", "EpisodeResults", "run_batch"]

"""Settings and helpers shared by the tests."""

from pathlib import Path

import pandas as pd


def tiny_run(**extra) -> dict:
    """A short real bipedal run: 4 generations of 4 candidates, 30-step episodes, checkpoints every 2."""
    data = {
        "task": "bipedal",
        "seed": 3,
        "generations": 4,
        "checkpoint_every": 2,
        "optimizer": {"popsize": 4},
        "rollout": {"backend": "serial", "max_steps": 30},
    }
    data.update(extra)
    return data


def tiny_spec(**extra) -> dict:
    """A small real experiment: bipedal, seeds 0 and 1, random and a fast-forgetting bandit, runs of
    3 generations of 4 candidates and 25-step episodes, one scoring episode per morphology."""
    data = {
        "name": "tiny",
        "tasks": ["bipedal"],
        "seeds": [0, 1],
        "run": {"generations": 3, "checkpoint_every": 1, "optimizer": {"popsize": 4}, "rollout": {"max_steps": 25}},
        "variants": {"random": {"schedule": "random"}, "bandit-fast": {"schedule": {"name": "bandit", "gamma": 0.2}}},
        "scoring": {"episodes": 1},
    }
    data.update(extra)
    return data


def table(run) -> pd.DataFrame:
    """A run's generations.csv without its wall times: what must be the same bytes on any machine."""
    return pd.read_csv(Path(run) / "generations.csv").drop(columns="wall_s")


def straight_and_resumed(tmp_path, data: dict, stop: int):
    """The tables (without wall time) of ``data`` trained straight, and trained to ``stop`` then resumed."""
    import morphgen

    morphgen.train(data, out=tmp_path / "straight", progress=False)
    morphgen.train({**data, "generations": stop}, out=tmp_path / "resumed", progress=False)
    morphgen.train(resume=tmp_path / "resumed", generations=data["generations"], progress=False)
    return table(tmp_path / "straight"), table(tmp_path / "resumed")

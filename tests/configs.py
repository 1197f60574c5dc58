"""Settings shared by the tests."""


def tiny_run(**extra) -> dict:
    """A short real bipedal run: 4 generations of 4 candidates, 30-step episodes, checkpoints every 2."""
    data = {
        "task": "bipedal",
        "seed": 3,
        "generations": 4,
        "checkpoint_every": 2,
        "optimizer": {"popsize": 4},
        "evaluation": {"backend": "serial", "max_steps": 30},
    }
    data.update(extra)
    return data

"""The optimiser at work: an EvoTorch searcher behind ``step(rollouts)`` and array state.

The state is captured as plain arrays (no pickle) so a checkpoint restores the search exactly,
and torch runs the kernels ``kernels`` pins, so the search is the same on every CPU. What can be
chosen (names, options, population size) is ``optimizer``, which loads no torch.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from evotorch import Problem, SolutionBatch
from evotorch.distributions import Distribution

from morphgen.core import kernels
from morphgen.core.renames import renamed_attribute
from morphgen.optimizer import ALGORITHMS, searcher_class

logging.getLogger("evotorch").setLevel(logging.WARNING)

Rollouts = Callable[[np.ndarray], np.ndarray]


class Searcher:
    """An EvoTorch searcher minimising scores that the caller computes, one generation per step."""

    def __init__(
        self,
        name: str,
        n_weights: int,
        *,
        popsize: int,
        stdev_init: float,
        center_init: float,
        seed: int,
        options: dict[str, Any] | None = None,
    ):
        kernels.pinned_torch()
        cls, defaults = searcher_class(name), ALGORITHMS[name][1]
        self._rollouts: Rollouts | None = None
        self.problem = Problem(
            "min",
            self._objective,
            solution_length=n_weights,
            initial_bounds=(-center_init, center_init),
            vectorized=True,
            seed=seed,
        )
        self.searcher = cls(self.problem, popsize=popsize, stdev_init=stdev_init, **{**defaults, **(options or {})})

    def _objective(self, values: torch.Tensor) -> torch.Tensor:
        assert self._rollouts is not None
        scores = self._rollouts(values.detach().cpu().numpy().astype(np.float64))
        return torch.as_tensor(np.asarray(scores), dtype=values.dtype)

    def step(self, rollouts: Rollouts) -> tuple[np.ndarray, np.ndarray]:
        """Sample a population, score it with ``rollouts`` (weights (P, n) -> scores (P,)), update.

        Returns the population's weights and scores.
        """
        self._rollouts = rollouts
        try:
            self.searcher.step()
        finally:
            self._rollouts = None
        pop = self.searcher.population
        return pop.values.detach().numpy().astype(np.float64), pop.evals[:, 0].detach().numpy().astype(np.float64)

    def state(self) -> dict[str, np.ndarray]:
        """Every tensor, number and distribution of the searcher plus the sampling RNG, as arrays."""
        out = _capture(vars(self.searcher), "")
        out["generator"] = self.problem.generator.get_state().numpy()
        return out

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore what ``state()`` captured."""
        _restore(self.searcher, self.problem, state)
        self.problem.generator.set_state(torch.from_numpy(np.array(state["generator"], dtype=np.uint8)))


def _capture(attrs: dict[str, Any], prefix: str) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for key, value in attrs.items():
        name = prefix + key
        if isinstance(value, bool):
            out[f"b:{name}"] = np.array(value)
        elif isinstance(value, int | float | np.floating | np.integer):
            out[f"{'i' if isinstance(value, int | np.integer) else 'f'}:{name}"] = np.array(value)
        elif isinstance(value, torch.Tensor):
            out[f"t:{name}"] = value.detach().cpu().numpy()
        elif isinstance(value, SolutionBatch):
            out[f"sv:{name}"] = value.values.detach().cpu().numpy()
            out[f"se:{name}"] = value.evals.detach().cpu().numpy()
        elif isinstance(value, Distribution):
            for param, tensor in value.parameters.items():
                if isinstance(tensor, torch.Tensor):
                    out[f"d:{name}:{param}"] = tensor.detach().cpu().numpy()
        elif type(value).__module__.startswith("evotorch.optimizers"):
            out.update(_capture(vars(value), f"{name}."))
    return out


def _restore(searcher: Any, problem: Problem, state: dict[str, np.ndarray]) -> None:
    dists: dict[str, dict[str, torch.Tensor]] = {}
    for key, value in state.items():
        if key == "generator":
            continue
        kind, name = key.split(":", 1)
        if kind == "d":
            attr, param = name.split(":")
            dists.setdefault(attr, {})[param] = torch.from_numpy(np.array(value))
            continue
        owner, attr = _owner(searcher, name)
        if kind == "b":
            setattr(owner, attr, bool(value))
        elif kind == "i":
            setattr(owner, attr, int(value))
        elif kind == "f":
            setattr(owner, attr, float(value))
        elif kind == "t":
            setattr(owner, attr, torch.from_numpy(np.array(value)))
        elif kind == "sv":
            batch = SolutionBatch(problem, popsize=len(value), empty=True)
            batch.access_values()[:] = torch.from_numpy(np.array(value))
            batch.set_evals(torch.from_numpy(np.array(state[f"se:{name}"])))
            setattr(owner, attr, batch)
    for attr, params in dists.items():
        current = getattr(searcher, attr)
        merged = {**current.parameters, **params}
        setattr(searcher, attr, type(current)(merged, dtype=current.dtype, device=current.device))


def _owner(obj: Any, dotted: str) -> tuple[Any, str]:
    *path, attr = dotted.split(".")
    for part in path:
        obj = getattr(obj, part)
    return obj, attr


def __getattr__(name: str) -> Any:
    return globals()[renamed_attribute(__name__, name)]

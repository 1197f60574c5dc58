"""A schedule as Algorithm 1 holds it: every proposal and record checked against the contract when
it is made, naming the schedule (a plugin's fault is found at the generation it happens)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from morphgen.errors import PluginError


@dataclasses.dataclass
class Checked:
    """Schedule ``schedule`` (registered as ``name``) proposing morphologies of ``task``'s training box."""

    name: str
    schedule: Any
    task: Any

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        return checked_proposal(self.name, self.task, self.schedule.propose(generation, rng), generation)

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float, scores: np.ndarray) -> None:
        """What the schedule learns from the generation: every validation score first, if it asks for them."""
        observe_validation = getattr(self.schedule, "observe_validation", None)
        if observe_validation is not None:
            observe_validation(generation, scores)
        self.schedule.observe(generation, morphology, f, pop_best)

    def columns(self, own: set[str], generation: int) -> dict[str, Any]:
        """The schedule's ``record()`` as columns beside morphgen's ``own``."""
        return checked_record(self.name, self.schedule.record(), own, generation)

    def state(self) -> dict[str, Any]:
        return self.schedule.state()

    def load_state(self, state: dict[str, Any]) -> None:
        self.schedule.load_state(state)


def checked_proposal(name: str, task: Any, proposal: Any, generation: int) -> np.ndarray:
    """Schedule ``name``'s proposal as a morphology of ``task``; PluginError naming the schedule if it
    is not one value per parameter, all finite and inside the training box (beyond it lie test
    morphologies)."""
    try:
        morphology = np.asarray(proposal, dtype=float)
    except (TypeError, ValueError):
        morphology = None
    if morphology is None or morphology.shape != (len(task.varied),) or not np.isfinite(morphology).all():
        raise PluginError(
            f"schedule {name!r} proposed {proposal!r} at generation {generation}: "
            f"a morphology is {len(task.varied)} finite numbers ({', '.join(task.param_names)})"
        )
    slack = 1e-9 * np.maximum(1.0, np.abs(task.train_high))
    if np.any(morphology < task.train_low - slack) or np.any(morphology > task.train_high + slack):
        box = ", ".join(f"{p.name} {list(p.train)}" for p in task.varied)
        raise PluginError(
            f"schedule {name!r} proposed {morphology.tolist()} at generation {generation}, outside the "
            f"training box ({box}): the run would train on test-set morphologies"
        )
    return morphology


def checked_record(name: str, record: Any, own: set[str], generation: int) -> dict[str, Any]:
    """Schedule ``name``'s ``record()`` as columns of ``generations.csv``; PluginError naming the
    schedule if it is not a table of named numbers and one-line texts (a newline or an empty value
    would break the table's whole-line rows), or names one of morphgen's own columns."""
    if not isinstance(record, dict):
        raise PluginError(
            f"schedule {name!r}: record() returned {record!r} at generation {generation}; it returns a dict "
            "of column name: number or text (an empty dict for none)"
        )
    for key, value in record.items():
        text = isinstance(value, str) and value and "\n" not in value and "\r" not in value
        number = isinstance(value, bool | int | float | np.integer | np.floating)
        if not isinstance(key, str) or not key.isprintable() or not key or not (text or number):
            raise PluginError(
                f"schedule {name!r}: record() returned {key!r}: {value!r} at generation {generation}; a column "
                "is a printable name with a number or a non-empty one-line text"
            )
    clash = sorted(set(record) & own)
    if clash:
        raise PluginError(
            f"schedule {name!r}: record() returns {', '.join(clash)}, morphgen's own columns of "
            "generations.csv; the schedule must name its columns otherwise"
        )
    return record

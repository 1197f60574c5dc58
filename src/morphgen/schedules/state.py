"""A schedule's state, for its checkpoints: the dataclass fields it does not take as settings, as JSON.

``FieldState`` gives a schedule ``state()`` / ``load_state()`` from those fields, so they cannot
drift from what it keeps; ``Stateless`` adds the nothing-to-learn ``observe`` and ``record``; a
field declared with ``later()`` joins the state only once it is set.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

_LATER = "morphgen.state.later"


def later() -> Any:
    """A state field a schedule gained after runs were checkpointed without it: None until set, and
    left out of the state while None, so those runs checkpoint what they did before it existed."""
    return dataclasses.field(init=False, default=None, metadata={_LATER: True})


def state_of(schedule: Any) -> dict[str, Any]:
    """A schedule's state: its dataclass fields that are not settings (``init=False``), as JSON values
    (a ``later()`` field only once set)."""
    out = {}
    for f in dataclasses.fields(schedule):
        if f.init or (f.metadata.get(_LATER) and getattr(schedule, f.name) is None):
            continue
        out[f.name] = _jsonable(getattr(schedule, f.name))
    return out


def load_state_into(schedule: Any, state: dict[str, Any]) -> None:
    """Restore what ``state_of`` captured, each value cast back to the type the field holds now."""
    for f in dataclasses.fields(schedule):
        if f.init or f.name not in state:
            continue
        current, value = getattr(schedule, f.name), state[f.name]
        if isinstance(current, np.ndarray):
            value = np.array(value, dtype=current.dtype)
        elif isinstance(current, bool | int | float):
            value = type(current)(value)
        setattr(schedule, f.name, value)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


class FieldState:
    """Mixin: ``state()`` / ``load_state()`` are the dataclass's ``init=False`` fields, as JSON."""

    def state(self) -> dict[str, Any]:
        return state_of(self)

    def load_state(self, state: dict[str, Any]) -> None:
        load_state_into(self, state)


class Stateless(FieldState):
    """Mixin: nothing to observe or record (and no fields to checkpoint)."""

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        return None

    def record(self) -> dict[str, float]:
        return {}

"""Setting checks shared by every layer: each names the field and what it allows."""

from __future__ import annotations

import difflib
import math
from collections.abc import Collection, Iterable
from typing import Any

import numpy as np

from morphgen.errors import ConfigError


def int_at_least(name: str, value: Any, low: int) -> int:
    """``value`` if it is an integer >= ``low``; ConfigError naming ``name`` otherwise."""
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return value


def positive(name: str, value: Any) -> float:
    """``value`` as a float if it is a finite number > 0; ConfigError naming ``name`` otherwise."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def unit_interval(name: str, value: Any) -> float:
    """``value`` as a float if it is a number in [0, 1]; ConfigError naming ``name`` otherwise."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not 0 <= value <= 1:
        raise ConfigError(f"{name} must be in [0, 1], got {value!r}")
    return float(value)


def one_of(name: str, value: Any, allowed: Collection[str]) -> Any:
    """``value`` if it is in ``allowed``; ConfigError listing them otherwise."""
    if value not in allowed:
        raise ConfigError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
    return value


def did_you_mean(name: Any, names: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` naming the closest of ``names`` to ``name``, or "" where none is close."""
    close = difflib.get_close_matches(str(name), list(names), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


RESCORE = "drop or rescore those runs (`morphgen score` rescores damaged rows)"


def finite_scores(values: Any, where: str, fix: str = RESCORE) -> np.ndarray:
    """``values`` as floats; ConfigError naming ``where``, the first bad entry and ``fix`` if any is
    NaN or infinite (a NaN would make p NaN, read as "not significant", A12 lopsided and a fit perfect)."""
    out = np.asarray(values, dtype=float)
    bad = np.flatnonzero(~np.isfinite(out))
    if len(bad):
        raise ConfigError(
            f"{where}: score {float(out.flat[bad[0]])!r} at position {int(bad[0])} is not a finite number "
            f"({len(bad)} such); {fix}"
        )
    return out

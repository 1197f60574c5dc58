"""Settings under the names they had before a rename, read as today's, so that every run directory
and experiment written before it still loads, resumes and reports."""

from __future__ import annotations

import warnings
from typing import Any

from morphgen.errors import ConfigError

RUN_SETTINGS = {"evaluation": "rollout"}
"""A run's settings tables, old name: new name (``config.json``, ``--config`` files, specs' [run])."""

SPEC_TABLES = {"evaluation": "scoring"}
"""An experiment spec's tables (``experiment.json``, spec files)."""

SCORING_SETTINGS = {"scoring": "modes"}
"""The settings of a spec's [scoring] table."""


def current_names(
    data: dict[str, Any], renamed: dict[str, str] = RUN_SETTINGS, where: str = "", found: list[str] | None = None
) -> dict[str, Any]:
    """A copy of ``data`` with each key under an old name put under its new one, keeping the keys'
    order; ConfigError if both names are given. ``found`` (a user's settings, not a stored directory's)
    collects each old name read, as "evaluation is now rollout", for ``warn_old``."""
    for old, new in renamed.items():
        if old in data and new in data:
            raise ConfigError(
                f"{where}{old} and {where}{new} name the same settings: give {where}{new} only ({old} is its old name)"
            )
        if old in data and found is not None:
            found.append(f"{where}{old} is now {where}{new}")
    return {renamed.get(key, key): value for key, value in data.items()}


def warn_old(source: str, found: list[str]) -> None:
    """One FutureWarning for the old names a ``source`` of settings (a file, ``--set``, a call) used."""
    if found:
        warnings.warn(f"{source}: {'; '.join(found)} (the old names still work)", FutureWarning, stacklevel=3)


def current_keys(
    dotted: list[str], renamed: dict[str, str] = RUN_SETTINGS, where: str = "", found: list[str] | None = None
) -> list[str]:
    """Dotted keys (``evaluation.max_steps``) with an old first part under its new name; ConfigError if
    the list gives both names (one source of settings, such as one command's ``--set`` values)."""
    current_names(dict.fromkeys(key.partition(".")[0] for key in dotted), renamed, where, found)
    out = []
    for key in dotted:
        head, dot, rest = key.partition(".")
        out.append(f"{renamed.get(head, head)}{dot}{rest}")
    return out


API_RENAMES = {
    "morphgen.store": {"settings_of": "run_settings", "MANIFEST": "CHECKPOINT"},
    "morphgen.schedules": {"settings_of": "default_settings"},
    "morphgen.searcher": {"Optimizer": "Searcher"},
    "morphgen.experiment": {"estimate": "measure_cost"},
    "morphgen.scoring": {"SCORINGS": "MODES"},
}
"""Public names renamed since 0.1.0, module: {old: new}; the old ones still work, with a
DeprecationWarning, for one release (CHANGELOG.md)."""


def renamed_attribute(module: str, name: str) -> str:
    """Today's name of ``module``'s old attribute ``name``, warning that it is deprecated;
    AttributeError if ``name`` was never one of its names."""
    new = API_RENAMES.get(module, {}).get(name)
    if new is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    warnings.warn(f"{module}.{name} is now {module}.{new}", DeprecationWarning, stacklevel=3)
    return new

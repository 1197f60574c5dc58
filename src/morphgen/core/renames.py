"""The one edge for the past: settings, public names and modules under the names they had before a
rename, read as today's, so that every run directory, experiment, script and plugin written before
it still loads, resumes and reports. Each old name is removed in the release the CHANGELOG names."""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType
from typing import Any

from morphgen.errors import ConfigError

RUN_SETTINGS = {"evaluation": "rollout"}
"""A run's settings tables, old name: new name (``config.json``, ``--config`` files, specs' [run])."""

SPEC_TABLES = {"evaluation": "scoring"}
"""An experiment spec's tables (``experiment.json``, spec files)."""

SCORING_SETTINGS = {"scoring": "modes"}
"""The settings of a spec's [scoring] table."""

SCORE_COLUMNS = {"scoring": "mode"}
"""The columns of ``scores.csv``: the scoring mode's column was ``scoring``; a file written so is
read as today's, and written anew under today's names."""

FINGERPRINT_TABLES = {"rollout": "evaluation"}
"""Today's table name: the name a checkpoint's config fingerprint hashes it under. The fingerprint is
a stored format, its keys frozen as a file's are, so every checkpoint ever written still matches."""


def fingerprinted(data: dict[str, Any]) -> dict[str, Any]:
    """A run's settings under the names its checkpoint fingerprint hashes (``FINGERPRINT_TABLES``)."""
    return {FINGERPRINT_TABLES.get(key, key): value for key, value in data.items()}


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
    "morphgen.config": {"from_dict": "plan", "resolve": "plan"},
    "morphgen.schedules": {"settings_of": "default_settings"},
    "morphgen.evolution.searcher": {"Optimizer": "Searcher"},
    "morphgen.experiment": {"estimate": "measure_cost"},
    "morphgen.scoring": {"SCORINGS": "MODES"},
    "morphgen.rollout.backends": {"make": "start"},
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


def renamed_method(owner: str, old: str, new: str) -> Any:
    """A method under its old name ``old``, which warns and calls ``new`` (removed in 0.3.0, CHANGELOG):
    ``drop_replaced = renamed_method("RunStore", "drop_replaced", "confirm_start")`` in the class."""

    def method(self: Any, *args: Any, **kwargs: Any) -> Any:
        warnings.warn(f"{owner}.{old} is now {owner}.{new}", DeprecationWarning, stacklevel=2)
        return getattr(self, new)(*args, **kwargs)

    method.__name__ = old
    method.__doc__ = f"``{new}``'s old name (it goes in 0.3.0)."
    return method


MODULE_RENAMES = {
    "morphgen.checks": "morphgen.core.checks",
    "morphgen.fixedmath": "morphgen.core.fixedmath",
    "morphgen.kernels": "morphgen.core.kernels",
    "morphgen.lazy": "morphgen.core.lazy",
    "morphgen.registry": "morphgen.core.registry",
    "morphgen.seeds": "morphgen.core.seeds",
    "morphgen.stopping": "morphgen.core.stopping",
    "morphgen.store.renames": "morphgen.core.renames",
    "morphgen.generalists": "morphgen.store.generalists",
    "morphgen.optimizer": "morphgen.optimizer",
    "morphgen.searcher": "morphgen.evolution.searcher",
    "morphgen.training": "morphgen.evolution.training",
    "morphgen.decomposition": "morphgen.space.decomposition",
    "morphgen.tasks.designs": "morphgen.space.designs",
    "morphgen.render": "morphgen.videos",
}
"""Modules moved into the layer folders since 0.1.0, old: new; ``import`` of an old one gives the new
module itself, with a DeprecationWarning, for one release (CHANGELOG.md). ``morphgen.evolution``, a
module before, is the evolution package: its ``Trainer`` and ``fingerprint`` load from it still."""

CALLED_MODULES = {"morphgen.render": "render"}
"""Old module names that were also, called, a function of their module: ``morphgen.render(...)``
was the module ``morphgen.render`` called as its ``render``. The package's attribute, and the old
module name imported, is one object that is both (``called_module``), so each old use still works."""


class _CalledModule(ModuleType):
    """A moved module under its old name that is also, called, one of its functions: the call is
    today's API; its other names are the old module's, each read with a DeprecationWarning."""

    def __init__(self, old: str, module: ModuleType, function: str) -> None:
        super().__init__(old, module.__doc__)
        self._module, self._function = module, function

    def __getattr__(self, name: str) -> Any:
        if not name.startswith("__"):
            new = self._module.__name__
            warnings.warn(f"{self.__name__}.{name} is now {new}.{name}", DeprecationWarning, stacklevel=2)
        return getattr(self._module, name)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return getattr(self._module, self._function)(*args, **kwargs)


_CALLED: dict[str, _CalledModule] = {}


def called_module(old: str) -> ModuleType:
    """The one object that is the old module ``old`` of ``CALLED_MODULES``, callable as its function."""
    if old not in _CALLED:
        _CALLED[old] = _CalledModule(old, importlib.import_module(MODULE_RENAMES[old]), CALLED_MODULES[old])
    return _CALLED[old]


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds each old module name of ``MODULE_RENAMES`` and loads it as its new module, the same object
    (so one module's state is never loaded twice), warning once per name."""

    def __init__(self) -> None:
        self._own_specs: dict[str, importlib.machinery.ModuleSpec] = {}

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if name not in MODULE_RENAMES:
            return None
        return importlib.machinery.ModuleSpec(name, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = MODULE_RENAMES[spec.name]
        warnings.warn(f"module {spec.name} is now {new}", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(new)
        if spec.name in CALLED_MODULES:
            return called_module(spec.name)
        self._own_specs[spec.name] = module.__spec__  # the import system sets the old name's on it next
        return module

    def exec_module(self, module: ModuleType) -> None:
        if not isinstance(module, _CalledModule):
            module.__spec__ = self._own_specs.pop(module.__spec__.name)  # keyed by name: imports may nest


def install_module_renames() -> None:
    """Let ``import`` find the old module names (``MODULE_RENAMES``); done once, by ``import morphgen``."""
    if not any(isinstance(finder, _MovedModules) for finder in sys.meta_path):
        sys.meta_path.append(_MovedModules())

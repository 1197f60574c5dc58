"""A package's names loaded from its modules on first use, so that importing the package stays cheap
(reading a spec never loads the launcher; the report, which needs only ``scoring.blocks``, never loads
the simulators); an old name warns and gives today's (``store.renames.API_RENAMES``)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from morphgen.store.renames import renamed_attribute


def attributes(package: str, homes: dict[str, str]) -> Callable[[str], Any]:
    """The package's ``__getattr__``: ``homes`` maps each name to the module of ``package`` defining it."""

    def getattr_(name: str) -> Any:
        if name not in homes:
            name = renamed_attribute(package, name)
        return getattr(importlib.import_module(f"{package}.{homes[name]}"), name)

    return getattr_

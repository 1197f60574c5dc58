"""The one way morphgen loads a package's names lazily: from their modules on first use, so that
importing the package stays cheap (``import morphgen`` loads no torch, reading a spec never loads the
launcher, the report's tables need only ``scoring.blocks``); an old name warns and gives today's
(``core.renames.API_RENAMES``)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from morphgen.core.renames import renamed_attribute


def attributes(package: str, homes: dict[str, str]) -> Callable[[str], Any]:
    """The package's ``__getattr__``: ``homes`` maps each name to the module of ``package`` defining it
    (a name mapped to itself is that module)."""

    def getattr_(name: str) -> Any:
        if name not in homes:
            name = renamed_attribute(package, name)
        module = importlib.import_module(f"{package}.{homes[name]}")
        return module if homes[name] == name else getattr(module, name)

    return getattr_

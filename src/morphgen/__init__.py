"""morphgen: evolve generalist controllers across robot morphologies with training schedules.

``import morphgen`` registers the gymnasium ids ``morphgen/BipedalWalker-v0``,
``morphgen/Walker2d-v0`` and ``morphgen/Ant-v0``. Training and run loading load lazily so that
importing the package stays cheap. It also pins the math kernels torch and MKL will choose
(``morphgen.core.kernels``), so a run's numbers do not depend on the CPU.
"""

from __future__ import annotations

from typing import Any

from morphgen.core import kernels, lazy, renames

kernels.pin()
renames.install_module_renames()

from morphgen import tasks  # noqa: E402  (after the pin, as every module below may load torch)

__version__ = "0.1.0"


# name: the module of this package that defines it (loaded on first use, so that importing the package stays cheap)
_HOMES = {
    "train": "evolution.training",
    "load_run": "store",
    "load_experiment": "experiment",
}
_attribute = lazy.attributes(__name__, _HOMES)


def __getattr__(name: str) -> Any:
    if name == "render":  # morphgen.videos.render, called; until 0.3.0 also the old module's names
        return renames.called_module("morphgen.render")
    return _attribute(name)


__all__ = ["__version__", "load_experiment", "load_run", "render", "tasks", "train"]

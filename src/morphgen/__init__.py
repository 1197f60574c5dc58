"""morphgen: evolve generalist controllers across robot morphologies with training schedules.

``import morphgen`` registers the gymnasium ids ``morphgen/BipedalWalker-v0``,
``morphgen/Walker2d-v0`` and ``morphgen/Ant-v0``. Training and run loading load lazily so that
importing the package stays cheap. It also pins the math kernels torch and MKL will choose
(``morphgen.kernels``), so a run's numbers do not depend on the CPU.
"""

from __future__ import annotations

from morphgen import kernels

kernels.pin()

from morphgen import tasks  # noqa: E402  (after the pin, as every module below may load torch)

__version__ = "0.1.0"


def __getattr__(name: str):
    if name == "train":
        from morphgen.training import train

        return train
    if name == "load_run":
        from morphgen.store import load_run

        return load_run
    if name == "render":
        import importlib

        return importlib.import_module("morphgen.render")  # the module, callable as its render()
    if name == "load_experiment":
        from morphgen.experiment import load_experiment

        return load_experiment
    raise AttributeError(f"module 'morphgen' has no attribute {name!r}")


__all__ = ["__version__", "load_experiment", "load_run", "render", "tasks", "train"]

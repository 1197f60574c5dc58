"""Every error morphgen raises on purpose, in one place (as gymnasium's ``error.py``).

The CLI prints a ``MorphgenError``'s message as one line; each message names the setting, file or
plugin at fault and what is allowed or what to do.
"""

from __future__ import annotations


class MorphgenError(Exception):
    """Base of every error morphgen raises on purpose."""


class ConfigError(MorphgenError, ValueError):
    """A setting that is unknown or out of range; the message names it."""


class PluginError(ConfigError):
    """A registered schedule, task or backend that cannot be loaded or does not keep its contract;
    the message names the plugin and its entry point."""


class RunDirError(MorphgenError, RuntimeError):
    """A run or experiment directory that cannot be used as asked (exists, missing, locked, or damaged)."""


class ReproducibilityError(RunDirError):
    """This machine or process cannot compute the same numbers as the run it would continue."""


class SimulationError(MorphgenError):
    """Episodes whose returns are not numbers (the simulation diverged); the message names the bodies."""


class WorkerError(MorphgenError):
    """Episode workers cannot be kept alive."""


class RenderUnavailable(MorphgenError):
    """This machine cannot render (no offscreen OpenGL, or one that fails); the message says what to install."""


class Stopped(MorphgenError):
    """Work stopped by SIGINT or SIGTERM between checkpoints; ``signal`` is the signal's number."""

    def __init__(self, message: str, signal: int):
        super().__init__(message)
        self.signal = signal

    def __reduce__(self):  # from a run process back to the experiment's
        return type(self), (str(self), self.signal)

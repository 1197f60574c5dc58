"""What a task is: an environment whose body and world take parameters, and how a batch of it is stepped.

A task offers parameters (``Task.params``); its *space* (``Task.space``, the paper's two by default)
names those that vary. The morphologies of that space and the sets made of them are a ``Space``
(``morphgen.space.space``: no simulator), ``Task.morphologies``; a task answers for its space's
names too (``task.validation_set()`` is ``task.morphologies.validation_set()``).
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from morphgen.core.renames import renamed_method
from morphgen.errors import ConfigError
from morphgen.space.space import SPLITS, Morphology, Param, Space, _is_number
from morphgen.tasks.stepping import Stepper

__all__ = ["PROFILES", "RENDERERS", "SPLITS", "Morphology", "Param", "Task"]

PROFILES = ("gymnasium", "authors")
"""gymnasium: gymnasium's bodies and episodes; authors: what the paper's numbers were produced with."""


@dataclass(frozen=True)
class Task:
    """An environment whose body and world take parameters (``params``), the space of them a run
    varies by default (``space``, its sets drawn as ``design`` says), and how a batch of it is stepped."""

    name: str
    env_id: str
    params: tuple[Param, ...]
    obs_dim: int
    act_dim: int
    env_factory: Callable[..., object] = field(repr=False)
    """Builds the unwrapped environment: ``env_factory(morphology=..., **env_kwargs)``."""
    stdev_init: float = 0.1
    """The optimiser's initial step size for this task (paper: 0.1, ant 0.01)."""
    generations: int = 5000
    """The paper's number of generations for this task."""
    validation_points: int = 6
    """Validation values per parameter where the grid fits the budget (the paper's 6 x 6)."""
    profiles: Mapping[str, Mapping[str, object]] = field(default_factory=dict, compare=False)
    """Environment settings each profile other than "gymnasium" sets, e.g. {"authors": {"foot_friction": 0.9}}."""
    profile_settings: Mapping[str, Mapping[str, object]] = field(default_factory=dict, compare=False)
    """Run settings (dotted) each profile sets for this task alone, e.g. {"authors": {"controller.hidden": 10}}."""
    own_settings: tuple[str, ...] = ()
    """Environment settings the env class reads from its keyword arguments (checked by the env itself)."""
    camera: str | None = None
    """The model's camera videos film through, placed by the task for each body (None: the env's own view)."""
    renderer: str = "opengl"
    """How its environment draws ``rgb_array`` pictures: ``"opengl"`` (MuJoCo's renderer: needs OpenGL,
    takes ``width`` and ``height``) or ``"pygame"`` (gymnasium's Box2D drawing, no display needed)."""
    lockstep: str | Callable[[list[Any]], Stepper] | None = field(default=None, repr=False, compare=False)
    """Builds what steps a batch of this task's environments together (``tasks.lockstep``), or its
    ``"module:attr"``; None: they are stepped one by one."""
    space: tuple[str, ...] = ()
    """The parameters a run varies, by default (the paper's); empty: all of ``params``."""
    design: str = "lhs"
    """How a set too large for its budget is drawn: ``designs.DESIGNS``."""
    design_seed: int = 0
    """Seeds the designs: the same for every run of an experiment, whatever the run's seed."""
    set_size: int = 256
    """The most morphologies scored as ``train`` and as ``test`` (a grid larger than this is a design)."""

    @functools.cached_property
    def morphologies(self) -> Space:
        """This task's space: its parameters, the ones that vary, and the sets made of them."""
        return Space(
            self.name, self.params, self.space, self.design, self.design_seed, self.set_size, self.validation_points
        )

    def __getattr__(self, name: str) -> Any:
        if name in _SPACE_NAMES:  # the space's own answers (task.varied, task.validation_set(), ...)
            return getattr(self.morphologies, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def with_space(self, space: str | Mapping[str, Any]) -> Task:
        """This task varying ``space`` (``Space.with_space``: "paper", or a table of parameter tables)."""
        return self._varying(self.morphologies.with_space(space))

    def with_train_box(self, box: Mapping[str, Sequence[float]]) -> Task:
        """This task with some training ranges replaced, e.g. ``{"leg_width": (8, 16)}``."""
        return self._varying(self.morphologies.with_train_box(box))

    def _varying(self, space: Space) -> Task:
        if space == self.morphologies:
            return self
        settings = {"design": space.design, "design_seed": space.design_seed, "set_size": space.set_size}
        return dataclasses.replace(self, params=space.params, space=space.names, **settings)

    train_grid = renamed_method("Task", "train_grid", "train_set")
    validation_grid = renamed_method("Task", "validation_grid", "validation_set")

    def profile_env(self, profile: str) -> dict[str, object]:
        """The environment settings ``profile`` sets for this task; ValueError naming the allowed profiles."""
        if profile not in PROFILES:
            raise ConfigError(f"profile must be one of {', '.join(PROFILES)}, got {profile!r}")
        return dict(self.profiles.get(profile, {}))

    def env_defaults(self) -> dict[str, Any]:
        """Every keyword setting the environment takes, with its default (None: checked by the env)."""
        out: dict[str, Any] = dict.fromkeys(self.own_settings)
        for cls in reversed(getattr(self.env_factory, "__mro__", (self.env_factory,))):
            init = cls.__dict__.get("__init__")
            if init is None:
                continue
            for name, param in inspect.signature(init).parameters.items():
                if param.kind is param.KEYWORD_ONLY or param.kind is param.POSITIONAL_OR_KEYWORD:
                    out[name] = None if param.default is param.empty else param.default
        for name in ("self", "morphology", "profile"):
            out.pop(name, None)
        return out

    def check_env_settings(self, settings: Mapping[str, Any]) -> None:
        """ConfigError naming ``env.<key>`` for an unknown setting or a value unlike the default's type;
        a ``*_range`` must be [low, high] with low < high."""
        defaults = self.env_defaults()
        for key, value in settings.items():
            if key not in defaults:
                raise ConfigError(
                    f"env.{key}: unknown setting for task {self.name!r}; allowed: {', '.join(sorted(defaults))}"
                )
            _check_like(f"env.{key}", value, defaults[key])
            if key in ENV_RULES:
                ENV_RULES[key](f"env.{key}", value, self.name)

    def make_env(self, morphology: Morphology = None, **env_kwargs: object) -> object:
        """The unwrapped environment at this morphology (no time limit, no checker wrappers)."""
        return self.env_factory(morphology=morphology, **env_kwargs)


_SPACE_NAMES = frozenset(
    name for name in dir(Space) if not name.startswith("_") and name not in ("with_space", "with_train_box")
) - {f.name for f in dataclasses.fields(Space)}
"""What a task answers for its space: the space's methods and properties, not its fields (the task's own)."""


MAX_ENV_NUMBER = 1e6
"""The largest size of a numeric environment setting (a weight, a scale, a count): beyond it the
rewards overflow or the episode never ends."""


MAX_FRAME_SKIP = 100
"""The most physics steps per control step (gymnasium's MuJoCo tasks take 4 or 5): far more makes a
5-step episode take hours."""


def _frame_skip(name: str, value: Any, task: str) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_FRAME_SKIP:
        raise ConfigError(
            f"{name} must be an integer in [1, {MAX_FRAME_SKIP}] (physics steps per control step; gymnasium's "
            f"are 4 or 5), got {value!r}"
        )


def _xml_file(name: str, value: Any, task: str) -> None:
    raise ConfigError(
        f"{name}: task {task!r} edits its own model, so another model file cannot stand in for it; for your "
        "own MJCF write a body file that names it (xml = ..., docs/bodies.md)"
    )


ENV_RULES: dict[str, Callable[[str, Any, str], None]] = {"frame_skip": _frame_skip, "xml_file": _xml_file}
"""Environment settings whose allowed values the type of their default does not say, by key."""


RENDERERS = ("opengl", "pygame")


def _check_like(name: str, value: Any, default: Any) -> None:
    """ConfigError naming ``name`` if ``value`` is not of the kind ``default`` is (None: any kind)."""
    if default is None or isinstance(default, dict):
        return
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif _is_number(default):
        ok = _is_number(value) and abs(value) <= MAX_ENV_NUMBER and (value >= 0 or default < 0)
        kind = f"a finite number of at most {MAX_ENV_NUMBER:g} in size" + (", not negative" if default >= 0 else "")
    elif isinstance(default, str):
        ok, kind = isinstance(value, str), "a string"
    elif isinstance(default, tuple | list):
        ok = isinstance(value, tuple | list) and len(value) == len(default) and all(_is_number(v) for v in value)
        kind = f"a list of {len(default)} numbers"
        if ok and name.endswith("_range") and len(value) == 2 and not value[0] < value[1]:
            raise ConfigError(f"{name} must be [low, high] with low < high, got {list(value)!r}")
    else:
        return
    if not ok:
        raise ConfigError(f"{name} must be {kind} (like the default {default!r}), got {value!r}")

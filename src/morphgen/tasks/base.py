"""What a task is: two morphology parameters, their ranges, and the grids built from them.

Grid rows are morphologies, columns are parameters in the task's order. Every grid lists
parameter 1 varying fastest, then parameter 2 (the order of the discrete incremental schedule).
"""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from morphgen.checks import one_of
from morphgen.errors import ConfigError
from morphgen.tasks.stepping import Stepper

Morphology = Mapping[str, float] | Sequence[float] | np.ndarray | None

PROFILES = ("gymnasium", "authors")
SPLITS = ("box", "authors")
"""How the outer grid divides into the scored training and test sets (``Task.split``)."""
"""gymnasium: gymnasium's bodies and episodes; authors: what the paper's numbers were produced with."""

_DECIMALS = 10


@dataclass(frozen=True)
class Param:
    """One morphology parameter, in the simulator's own units."""

    name: str
    default: float
    unit: str
    train: tuple[float, float]
    outer: tuple[float, float]
    step: float
    limits: tuple[float, float]
    """Physically possible values; anything outside is rejected."""


@dataclass(frozen=True)
class Task:
    """A morphology-parameterised control task and its morphology grids."""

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

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @property
    def defaults(self) -> np.ndarray:
        return np.array([p.default for p in self.params], dtype=np.float64)

    @property
    def train_low(self) -> np.ndarray:
        return np.array([p.train[0] for p in self.params], dtype=np.float64)

    @property
    def train_high(self) -> np.ndarray:
        return np.array([p.train[1] for p in self.params], dtype=np.float64)

    def morphology(self, morphology: Morphology = None) -> np.ndarray:
        """Validate a morphology (mapping, sequence or None) and return it as a vector.

        Omitted parameters take their default. Raises ValueError naming the parameter and the
        allowed range for unknown names, non-finite, non-positive or impossible values.
        """
        values = self.defaults.copy()
        if morphology is None:
            return values
        if isinstance(morphology, Mapping):
            for key, value in morphology.items():
                if key not in self.param_names:
                    raise ConfigError(
                        f"unknown morphology parameter {key!r} for task {self.name!r}; "
                        f"allowed: {', '.join(self.param_names)}"
                    )
                values[self.param_names.index(key)] = self._check(self.param_names.index(key), value)
            return values
        seq = list(np.asarray(morphology, dtype=object).ravel())
        if len(seq) > len(self.params):
            raise ConfigError(
                f"task {self.name!r} takes at most {len(self.params)} morphology values "
                f"({', '.join(self.param_names)}), got {len(seq)}"
            )
        for i, value in enumerate(seq):
            values[i] = self._check(i, value)
        return values

    def _check(self, index: int, value: object) -> float:
        p = self.params[index]
        lo, hi = p.limits
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ConfigError(
                f"morphology parameter {p.name!r} must be a number in [{lo}, {hi}] {p.unit}, got {value!r}"
            ) from None
        if not math.isfinite(v) or v <= 0 or not lo <= v <= hi:
            raise ConfigError(
                f"morphology parameter {p.name!r} must be finite, positive and in [{lo}, {hi}] {p.unit}, got {value!r}"
            )
        return v

    def with_train_box(self, box: Mapping[str, Sequence[float]]) -> Task:
        """This task with some training ranges replaced, e.g. ``{"leg_width": (8, 16)}``."""
        params = list(self.params)
        for key, bounds in box.items():
            if key not in self.param_names:
                raise ConfigError(
                    f"train_box: unknown parameter {key!r} for task {self.name!r}; "
                    f"allowed: {', '.join(self.param_names)}"
                )
            i = self.param_names.index(key)
            if len(bounds) != 2:
                raise ConfigError(f"train_box.{key} must be [low, high], got {list(bounds)!r}")
            try:
                lo, hi = self._check(i, bounds[0]), self._check(i, bounds[1])
            except ConfigError as exc:
                raise ConfigError(f"train_box.{key}: {exc}") from None
            if lo >= hi:
                raise ConfigError(f"train_box.{key}: low ({lo}) must be below high ({hi})")
            params[i] = dataclasses.replace(params[i], train=(lo, hi))
        return dataclasses.replace(self, params=tuple(params))

    def train_grid(self) -> np.ndarray:
        """Every step-spaced point of the training box (robustness, in-distribution)."""
        return _grid([_stepped(p.train, p.step) for p in self.params])

    def outer_grid(self) -> np.ndarray:
        """Every step-spaced point of the outer ranges."""
        return _grid([_stepped(p.outer, p.step) for p in self.params])

    def test_set(self) -> np.ndarray:
        """The outer grid minus every point inside the training box (generalization)."""
        grid = self.outer_grid()
        eps = 1e-9
        inside = np.all((grid >= self.train_low - eps) & (grid <= self.train_high + eps), axis=1)
        return grid[~inside]

    def split(self, name: str = "box") -> dict[str, np.ndarray]:
        """The morphologies scored as ``train`` and as ``test`` under the named split (``SPLITS``).

        "box": the training grid, and the outer grid minus every point inside the training box.
        "authors": the outer grid, a morphology counting as train when, rounded to one decimal, every
        parameter equals that of a training-grid morphology: the authors' generate_boxplots.py
        (2024-05-08), the only version of it whose split of walker2d is not empty (before, exact float
        equality put 1 morphology in train). On bipedal's integer grid and the ant's 0.1 steps it is the
        box split; on walker2d it moves 20 outer morphologies into train: 56 train, 88 test.
        """
        one_of("split", name, SPLITS)
        if name == "box":
            return {"train": self.train_grid(), "test": self.test_set()}
        outer = self.outer_grid()
        inside = self._authors_inside(outer)
        return {"train": outer[inside], "test": outer[~inside]}

    def _authors_inside(self, outer: np.ndarray) -> np.ndarray:
        """The authors' train membership of each ``outer`` point, decided on their own grids.

        Their grids are ``np.arange(low, high + 0.001, step)`` per parameter (utils.py), whose float
        error and numpy's rounding (scale, round half to even, unscale) decide how a value rounds, so
        the rule runs on those values and each of our outer points takes the verdict of its own.
        """

        def grid(bounds: str) -> np.ndarray:
            axes = [np.arange(getattr(p, bounds)[0], getattr(p, bounds)[1] + 0.001, p.step) for p in self.params]
            return np.array(list(itertools.product(*axes)))

        train = {tuple(np.round(point, 1)) for point in grid("train")}  # numpy's round, as on their arrays
        theirs = grid("outer")
        verdict = np.array([tuple(np.round(point, 1)) in train for point in theirs], dtype=bool)
        return np.array([verdict[np.all(np.isclose(theirs, point), axis=1)].any() for point in outer], dtype=bool)

    def validation_grid(self) -> np.ndarray:
        """``validation_points`` evenly spaced values per parameter across the training box."""
        n = self.validation_points
        return _grid([np.round(np.linspace(p.train[0], p.train[1], n), _DECIMALS) for p in self.params])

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

    def make_env(self, morphology: Morphology = None, **env_kwargs: object) -> object:
        """The unwrapped environment at this morphology (no time limit, no checker wrappers)."""
        return self.env_factory(morphology=morphology, **env_kwargs)


MAX_ENV_NUMBER = 1e6
"""The largest size of a numeric environment setting (a weight, a scale, a count): beyond it the
rewards overflow or the episode never ends."""


RENDERERS = ("opengl", "pygame")


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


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


def _stepped(bounds: tuple[float, float], step: float) -> np.ndarray:
    lo, hi = bounds
    n = round((hi - lo) / step) + 1
    return np.round(lo + step * np.arange(n), _DECIMALS)


def _grid(axes: list[np.ndarray]) -> np.ndarray:
    mesh = np.meshgrid(*reversed(axes), indexing="ij")
    return np.stack([m.ravel() for m in reversed(mesh)], axis=1)

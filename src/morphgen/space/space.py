"""A space of morphologies, without a simulator: parameters, their boxes and steps, and the sets made of them.

A task offers parameters (``Param``); a *space* (``Space``) names those that vary (its ``names``,
empty: all). Set rows are morphologies, columns the space's parameters in the task's order; an
environment takes the *full* vector (``Space.full``), the others at their defaults. Every grid lists
parameter 1 varying fastest, then parameter 2, ... (the incremental schedule's order). A set whose
grid would exceed its budget (36 validation morphologies, ``set_size`` scored ones) is a seeded
low-discrepancy design instead (``designs``). A task's space is ``Task.morphologies``.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from morphgen.core.checks import int_at_least, one_of
from morphgen.errors import ConfigError
from morphgen.space import designs

Morphology = Mapping[str, float] | Sequence[float] | np.ndarray | None

SPLITS = ("box", "authors")
"""How the outer grid divides into the scored training and test sets (``Space.split``)."""

VALIDATION_BUDGET = 36
"""Validation morphologies per generation, whatever the space's dimension (the paper's 6 x 6)."""

SPACE_SETTINGS = ("design", "design_seed", "set_size")
"""The keys of a ``[space]`` table that are not parameters."""

MAX_SET_SIZE = 100_000
"""The most morphologies a scored set may hold (each is an episode per run and per scoring episode)."""

DECIMALS = 10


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
    """Physically possible values; anything outside is rejected (0 only where the low limit is 0)."""
    follows: str | None = None
    """The parameter whose value this one takes unless the space varies it (``thigh_left`` follows
    ``thigh``, the paper's both-legs parameter)."""
    role: str = "body"
    """``body`` (the robot's geometry and mass) or ``world`` (terrain, friction, gravity)."""


@dataclass(frozen=True)
class Space:
    """The morphologies of ``owner``'s parameters a run varies, and its validation, training and test sets."""

    owner: str
    """Whose parameters these are (a task's name), for the messages."""
    params: tuple[Param, ...]
    names: tuple[str, ...] = ()
    """The parameters that vary; empty: all of ``params``."""
    design: str = "lhs"
    """How a set too large for its budget is drawn: ``designs.DESIGNS``."""
    design_seed: int = 0
    """Seeds the designs: the same for every run of an experiment, whatever the run's seed."""
    set_size: int = 256
    """The most morphologies scored as ``train`` and as ``test`` (a grid larger than this is a design)."""
    validation_points: int = 6
    """Validation values per parameter where the grid fits the budget (the paper's 6 x 6)."""

    @property
    def varied(self) -> tuple[Param, ...]:
        """The space's parameters, in the task's order."""
        return tuple(p for p in self.params if not self.names or p.name in self.names)

    @property
    def param_names(self) -> tuple[str, ...]:
        """The space's parameter names: the columns of every set."""
        return tuple(p.name for p in self.varied)

    @property
    def all_names(self) -> tuple[str, ...]:
        """Every parameter the task offers: the entries of a full morphology vector."""
        return tuple(p.name for p in self.params)

    @property
    def defaults(self) -> np.ndarray:
        """The full morphology vector at every parameter's default."""
        return np.array([p.default for p in self.params], dtype=np.float64)

    @property
    def train_low(self) -> np.ndarray:
        return np.array([p.train[0] for p in self.varied], dtype=np.float64)

    @property
    def train_high(self) -> np.ndarray:
        return np.array([p.train[1] for p in self.varied], dtype=np.float64)

    def morphology(self, morphology: Morphology = None) -> np.ndarray:
        """Validate a morphology (mapping, sequence or None) and return it as a full vector.

        Omitted parameters take their default, or the value of the parameter they follow. A
        sequence gives the first parameters in the task's order. Raises ConfigError naming the
        parameter and the allowed range for unknown names, non-finite, non-positive or impossible values.
        """
        values = self.defaults.copy()
        given: set[int] = set()
        names = self.all_names
        if isinstance(morphology, Mapping):
            for key, value in morphology.items():
                if key not in names:
                    raise ConfigError(
                        f"unknown morphology parameter {key!r} for task {self.owner!r}; allowed: {', '.join(names)}"
                    )
                values[names.index(key)] = self._check(names.index(key), value)
                given.add(names.index(key))
            self._refuse_unused(given, values)  # a full vector (a sequence) holds every parameter by design
        elif morphology is not None:
            seq = list(np.asarray(morphology, dtype=object).ravel())
            if len(seq) > len(self.params):
                raise ConfigError(
                    f"task {self.owner!r} takes at most {len(self.params)} morphology values "
                    f"({', '.join(names)}), got {len(seq)}"
                )
            for i, value in enumerate(seq):
                values[i] = self._check(i, value)
            given.update(range(len(seq)))
        for i, p in enumerate(self.params):
            if p.follows is not None and i not in given:
                values[i] = values[names.index(p.follows)]
        return values

    def _refuse_unused(self, given: set[int], values: np.ndarray) -> None:
        """ConfigError where a parameter is given with every parameter that follows it, at a value one
        of them differs from: its value would be silently ignored (a space refuses ``thigh`` beside
        ``thigh_left`` and ``thigh_right`` outright, since there it would vary nothing). Naming all
        three at one value, as a complete description of a body does, is consistent."""
        names = self.all_names
        for p in self.params:
            followers = [q.name for q in self.params if q.follows == p.name]
            own = names.index(p.name)
            if not followers or own not in given or not all(names.index(f) in given for f in followers):
                continue
            if any(values[names.index(f)] != values[own] for f in followers):
                shown = ", ".join(f"{f} {values[names.index(f)]:g}" for f in followers)
                raise ConfigError(
                    f"morphology gives {p.name} {values[own]:g} and {shown}: {p.name} only sets the "
                    f"{'/'.join(followers)} left out, so here its value would be ignored; drop one"
                )

    def describe(self, morphology: Morphology) -> str:
        """A full morphology in words: the space's parameters, then every other one not at the value
        it takes by default (``"upper_leg 1.4, lower_leg 0.7, torso 0.3"``)."""
        values = self.morphology(morphology)
        plain = self.morphology({name: values[self.all_names.index(name)] for name in self.param_names})
        return ", ".join(
            f"{p.name} {v:g}"
            for p, v, d in zip(self.params, values, plain, strict=True)
            if p.name in self.param_names or v != d
        )

    def full(self, points: np.ndarray) -> np.ndarray:
        """Points of the space (rows, or one vector) as full morphology vectors for the environment."""
        points = np.asarray(points, dtype=np.float64)
        rows = np.atleast_2d(points)
        out = np.empty((len(rows), len(self.params)))
        for k, row in enumerate(rows):
            out[k] = self.morphology(dict(zip(self.param_names, row.tolist(), strict=True)))
        return out if points.ndim == 2 else out[0]

    def with_space(self, space: str | Mapping[str, Any]) -> Space:
        """This task varying ``space``: ``"paper"`` (its own), or a table of parameter name to
        ``{train, outer, step}`` (each omitted one takes the parameter's default) plus, optionally,
        ``design``, ``design_seed`` and ``set_size``. ConfigError naming ``space.<key>`` otherwise."""
        if isinstance(space, str):
            one_of("space", space, ("paper",))
            return self
        if not isinstance(space, Mapping):
            raise ConfigError(f'space must be "paper" or a table of parameter tables, got {space!r}')
        names = self.all_names
        settings = {k: space[k] for k in SPACE_SETTINGS if k in space}
        varied = [k for k in space if k not in SPACE_SETTINGS]
        if not varied:
            raise ConfigError(f"space names no parameter; allowed: {', '.join(names)}")
        params = list(self.params)
        for key in varied:
            if key not in names:
                raise ConfigError(
                    f"space.{key}: unknown parameter for task {self.owner!r}; allowed: {', '.join(names)}"
                    + _did_you_mean(key, names)
                )
            params[names.index(key)] = self._space_param(key, space[key])
        for p in self.params:
            followers = [q.name for q in self.params if q.follows == p.name]
            if p.name in varied and followers and all(f in varied for f in followers):
                raise ConfigError(
                    f"space.{p.name} varies nothing while {', '.join(followers)} vary too: "
                    f"{p.name} only sets the {'/'.join(followers)} left out; drop one"
                )
        if "design" in settings:
            one_of("space.design", settings["design"], designs.DESIGNS)
        if "design_seed" in settings:
            int_at_least("space.design_seed", settings["design_seed"], 0)
        if "set_size" in settings and int_at_least("space.set_size", settings["set_size"], 1) > MAX_SET_SIZE:
            raise ConfigError(
                f"space.set_size must be at most {MAX_SET_SIZE:,} morphologies, got {settings['set_size']:,}"
            )
        ordered = tuple(n for n in names if n in varied)
        return dataclasses.replace(self, params=tuple(params), names=ordered, **settings)._with_test_room("space")

    def _with_test_room(self, where: str) -> Space:
        """This space, if its training box leaves some of the outer box to test on; ConfigError
        naming ``where`` otherwise (a test set of no morphology would score generalization on nothing)."""
        if all(p.train == p.outer for p in self.varied):
            shown = ", ".join(f"{p.name} {list(p.outer)}" for p in self.varied)
            raise ConfigError(
                f"{where}: the training box is the whole outer box ({shown}), so no morphology is left to "
                "test generalization on; narrow a training range or widen an outer one"
            )
        return self

    def _space_param(self, key: str, table: Any) -> Param:
        if not isinstance(table, Mapping):
            raise ConfigError(f"[space.{key}] must be a table of train, outer and step, got {table!r}")
        for field_name in table:
            if field_name not in ("train", "outer", "step"):
                raise ConfigError(f"space.{key}.{field_name}: unknown key; allowed: train, outer, step")
        i = self.all_names.index(key)
        p = self.params[i]
        bounds = {
            which: self._range(i, f"space.{key}.{which}", table.get(which, getattr(p, which)))
            for which in ("train", "outer")
        }
        (tlo, thi), (olo, ohi) = bounds["train"], bounds["outer"]
        if tlo < olo or thi > ohi:
            raise ConfigError(
                f"space.{key}: the training range {list(bounds['train'])} must lie inside the outer range "
                f"{list(bounds['outer'])} (the test set is the outer range minus the training box)"
            )
        step = table.get("step", p.step)
        if not _is_number(step) or not 0 < step <= ohi - olo:
            raise ConfigError(
                f"space.{key}.step must be a number in (0, {ohi - olo:g}] (the outer range), got {step!r}"
            )
        for which in ("outer", "train"):
            check_steps(f"space.{key}.{which}", bounds[which], float(step), f"space.{key}.step", p.limits)
        return dataclasses.replace(p, train=bounds["train"], outer=bounds["outer"], step=float(step))

    def space_table(self) -> dict[str, Any]:
        """This task's space resolved as a ``[space]`` table (every range and design setting written out)."""
        out: dict[str, Any] = {"design": self.design, "design_seed": self.design_seed, "set_size": self.set_size}
        for p in self.varied:
            out[p.name] = {"train": list(p.train), "outer": list(p.outer), "step": p.step}
        return out

    def _check(self, index: int, value: object) -> float:
        p = self.params[index]
        lo, hi = p.limits
        if isinstance(value, bool):
            raise ConfigError(
                f"morphology parameter {p.name!r} must be a number in [{lo}, {hi}] {p.unit}, got {value!r}"
            )
        try:
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ConfigError(
                f"morphology parameter {p.name!r} must be a number in [{lo}, {hi}] {p.unit}, got {value!r}"
            ) from None
        if not math.isfinite(v) or (v <= 0 and lo > 0) or not lo <= v <= hi:
            sign = "positive" if lo > 0 else "not negative"
            raise ConfigError(
                f"morphology parameter {p.name!r} must be finite, {sign} and in [{lo}, {hi}] {p.unit}, got {value!r}"
            )
        return v

    def with_train_box(self, box: Mapping[str, Sequence[float]]) -> Space:
        """This task with some training ranges replaced, e.g. ``{"leg_width": (8, 16)}``."""
        params = list(self.params)
        for key, bounds in box.items():
            if key not in self.param_names:
                raise ConfigError(
                    f"train_box: unknown parameter {key!r} for task {self.owner!r}; "
                    f"allowed (the space's): {', '.join(self.param_names)}"
                )
            i = self.all_names.index(key)
            train = self._range(i, f"train_box.{key}", list(bounds))
            outer = params[i].outer
            if train[0] < outer[0] or train[1] > outer[1]:
                raise ConfigError(
                    f"train_box.{key} {list(train)} must lie inside the outer range {list(outer)} of {key} (the "
                    f"test set is the outer range minus the training box); narrow it or widen space.{key}.outer"
                )
            check_steps(f"train_box.{key}", train, params[i].step, f"space.{key}.step", params[i].limits)
            params[i] = dataclasses.replace(params[i], train=train)
        return dataclasses.replace(self, params=tuple(params))._with_test_room("train_box")

    def _range(self, index: int, where: str, pair: Any) -> tuple[float, float]:
        """``pair`` as a range (low, high) of parameter ``index``; ConfigError naming ``where`` otherwise."""
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise ConfigError(f"{where} must be [low, high], got {pair!r}")
        try:
            lo, hi = self._check(index, pair[0]), self._check(index, pair[1])
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if lo >= hi:
            raise ConfigError(f"{where}: low ({lo}) must be below high ({hi})")
        return lo, hi

    def is_full_grid(self, which: str) -> bool:
        """Whether set ``which`` (``validation``, ``train`` or ``test``) is a full grid, not a design."""
        if which == "validation":
            return self.validation_points ** len(self.varied) <= VALIDATION_BUDGET
        if which == "train":
            return _grid_size([_stepped(p.train, p.step) for p in self.varied]) <= self.set_size
        axes = [_stepped(p.outer, p.step) for p in self.varied]
        inside = math.prod(  # the outer grid's points in the box are those inside it on every axis
            int(designs.inside(a[:, None], [p.train[0]], [p.train[1]]).sum())
            for a, p in zip(axes, self.varied, strict=True)
        )
        return _grid_size(axes) - inside <= self.set_size

    def train_set(self) -> np.ndarray:
        """The scored training set (robustness, in-distribution): every step-spaced point of the
        training box, or a design of ``set_size`` points over it where that grid is larger."""
        if not self.is_full_grid("train"):
            return self._design("train", self.set_size, self.train_low, self.train_high)
        return _grid([_stepped(p.train, p.step) for p in self.varied])

    def outer_grid(self) -> np.ndarray:
        """Every step-spaced point of the outer ranges."""
        return _grid([_stepped(p.outer, p.step) for p in self.varied])

    def test_set(self) -> np.ndarray:
        """The scored test set (generalization): the outer grid minus every point inside the training
        box, or a design of ``set_size`` points over that region where it holds more."""
        if not self.is_full_grid("test"):
            outer = (np.array([p.outer[k] for p in self.varied]) for k in (0, 1))
            return self._design("test", self.set_size, *outer, hole=(self.train_low, self.train_high))
        grid = self.outer_grid()
        return grid[~self._inside(grid)]

    def _inside(self, points: np.ndarray) -> np.ndarray:
        return designs.inside(points, self.train_low, self.train_high)

    def _design(self, which: str, n: int, low: np.ndarray, high: np.ndarray, hole: Any = None) -> np.ndarray:
        points = designs.draw(self.design, n, low, high, (self.design_seed, designs.STREAMS.index(which)), hole)
        return np.round(points, DECIMALS)

    def set_quality(self) -> list[dict[str, Any]]:
        """Per set (validation, train, test): how it is made (``grid`` or the design), its size, and
        its centred L2 discrepancy over its own box (the outer box for ``test``): lower is more even."""
        boxes = {"validation": "train", "train": "train", "test": "outer"}
        out = []
        for name, points in self.sets().items():
            low, high = (np.array([getattr(p, boxes[name])[k] for p in self.varied]) for k in (0, 1))
            out.append(
                {
                    "set": name,
                    "made_by": "grid" if self.is_full_grid(name) else self.design,
                    "points": len(points),
                    "discrepancy": designs.discrepancy(points, low, high),
                }
            )
        return out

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
        if name == "authors" and not (self.is_full_grid("train") and self.is_full_grid("test")):
            raise ConfigError("scoring.split 'authors' rounds onto the authors' grids; this space's sets are designs")
        if name == "box":
            return {"train": self.train_set(), "test": self.test_set()}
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
            axes = [np.arange(getattr(p, bounds)[0], getattr(p, bounds)[1] + 0.001, p.step) for p in self.varied]
            return np.array(list(itertools.product(*axes)))

        train = {tuple(np.round(point, 1)) for point in grid("train")}  # numpy's round, as on their arrays
        theirs = grid("outer")
        verdict = np.array([tuple(np.round(point, 1)) in train for point in theirs], dtype=bool)
        return np.array([verdict[np.all(np.isclose(theirs, point), axis=1)].any() for point in outer], dtype=bool)

    def sets(self, split: str = "box") -> dict[str, np.ndarray]:
        """Every set of this space by name: ``validation``, then the scored ``train`` and ``test``."""
        return {"validation": self.validation_set(), **self.split(split)}

    def sets_csv(self) -> bytes:
        """``sets.csv``: one row per morphology of every set (``set``, ``index``, the space's parameters),
        each value written so that it reads back to the same float."""
        lines = [",".join(("set", "index", *self.param_names))]
        for name, points in self.sets().items():
            lines += [",".join((name, str(k), *map(repr, row.tolist()))) for k, row in enumerate(points)]
        return ("\n".join(lines) + "\n").encode()

    def designs_csv(self) -> bytes | None:
        """``designs.csv``: ``set_quality`` as CSV, or None where every set is a grid (the paper's),
        decided before any discrepancy is computed (that loads scipy.stats: seconds at every start)."""
        if all(self.is_full_grid(name) for name in designs.STREAMS):
            return None
        rows = self.set_quality()
        lines = ["set,made_by,points,discrepancy"]
        lines += [f"{r['set']},{r['made_by']},{r['points']},{r['discrepancy']!r}" for r in rows]
        return ("\n".join(lines) + "\n").encode()

    def validation_set(self) -> np.ndarray:
        """The validation set: ``validation_points`` evenly spaced values per parameter across the
        training box, or, where that grid would exceed 36 points, a design of 36 over the box (32 for
        ``sobol``, whose balance needs a power of two)."""
        if not self.is_full_grid("validation"):
            return self._design("validation", VALIDATION_BUDGET, self.train_low, self.train_high)
        n = self.validation_points
        return _grid([np.round(np.linspace(p.train[0], p.train[1], n), DECIMALS) for p in self.varied])


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _did_you_mean(key: str, names: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, names, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_steps(
    where: str, bounds: tuple[float, float], step: float, step_key: str, limits: tuple[float, float]
) -> None:
    """ConfigError unless ``step`` divides the range ``bounds``: a grid stepped from its low end
    then ends on its high end, so no point leaves the box and none passes a parameter's limit."""
    lo, hi = bounds
    steps = (hi - lo) / step
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        ends = [round(lo + k * step, DECIMALS) for k in (math.floor(steps), math.ceil(steps))]
        fits = [f"[{lo:g}, {end:g}]" for end in ends if lo < end <= limits[1]]
        example = f" (e.g. {' or '.join(fits)})" if fits else ""
        raise ConfigError(
            f"{where} [{lo:g}, {hi:g}] is not a whole number of steps of {step:g} ({steps:.3g} steps), so its "
            f"grid would leave it: end it on a step{example} or set {step_key} to a divisor of {hi - lo:g}"
        )


def _stepped(bounds: tuple[float, float], step: float) -> np.ndarray:
    lo, hi = bounds
    n = round((hi - lo) / step) + 1
    return np.round(lo + step * np.arange(n), DECIMALS)


def _grid_size(axes: list[np.ndarray]) -> int:
    return math.prod(len(a) for a in axes)


def _grid(axes: list[np.ndarray]) -> np.ndarray:
    mesh = np.meshgrid(*reversed(axes), indexing="ij")
    return np.stack([m.ravel() for m in reversed(mesh)], axis=1)

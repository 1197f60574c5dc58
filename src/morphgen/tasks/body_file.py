"""Your own body: a TOML body file names a MuJoCo model and declares its parameters as edits of it.

```toml
name = "my-walker"
gymnasium = "Walker2d-v5"      # the environment: its observation, reward and episode
xml = "my_walker.xml"          # optional: this model (beside the body file) instead of the env's own
[params.torso_size]
geom = "torso_geom"            # or body = / joint = / actuator = (by its name or its joint's)
change = "length"              # see CHANGES
default = 1.0                  # a factor of the model's own value
range = [0.6, 1.4]             # the training range; outer = [lo, hi] and step = s are optional
```

A body file becomes a task like a built-in one (``register``): the task registry holds it by name,
its entry point the file's path and digest, so a worker process reads the very same file and
refuses one that changed. Every value is a factor of the model's own, so the default body (all
factors 1) is the model unchanged; the task adds the ``friction`` and ``gravity`` world parameters
of the built-ins. A length change lengthens a limb from its joint and moves what hangs from its end
(``stretch_limb``), and the body starts so much higher that its lowest point is where the model's is.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import inspect
import itertools
import math
import re
import tomllib
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from multiprocessing import parent_process
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv, expand_model_path
from gymnasium.envs.registration import load_env_creator

from morphgen import tasks
from morphgen.core.checks import did_you_mean
from morphgen.errors import ConfigError, PluginError
from morphgen.space.space import DECIMALS, check_steps
from morphgen.store.layout import holding_dir
from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import (
    MorphologyModelMixin,
    apply_world,
    compile_quietly,
    reference,
    stretch_limb,
    world_params,
)

CHANGES: dict[str, tuple[str, ...]] = {
    "geom": ("length", "radius", "mass", "density", "friction"),
    "body": ("mass",),
    "joint": ("range", "damping"),
    "actuator": ("gear",),
}
"""What each kind of model element may have changed: a geom's length along its axis (capsules and
cylinders), its radius (spheres, capsules, cylinders), its mass (its density where the model gives
none), its sliding friction; a body's mass (every geom's of it); a joint's range (both ends) or
damping; an actuator's gear."""
KINDS = {
    kind: (f"{'an' if kind[0] in 'aeiou' else 'a'} {kind}", "bodies" if kind == "body" else f"{kind}s")
    for kind in CHANGES
}
"""Each kind of element in words: one of it, and several."""
LENGTHS = (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER)
RADII = (mujoco.mjtGeom.mjGEOM_SPHERE, *LENGTHS)
TOP_KEYS = ("name", "gymnasium", "xml", "space", "params")
PARAM_KEYS = (*CHANGES, "change", "default", "range", "outer", "step")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
WORLD = world_params(unit="x the model's")
FACTORS = (0.01, 100.0)
"""The factors a body file's parameter may take (its default, range, outer range and every body
scored): beyond, a model's numbers are too far from those its simulation was written for."""


@dataclass(frozen=True)
class Edit:
    """One parameter's edit: ``change`` of the ``kind`` element called ``element``."""

    param: str
    kind: str
    element: str
    change: str


def digest(path: str | Path) -> str:
    """SHA-256 of a body file and the MJCF it names: what a run records of its body."""
    path = Path(path)
    h = hashlib.sha256(path.read_bytes())
    xml = _read(path).get("xml")
    if isinstance(xml, str) and (path.parent / xml).is_file():
        h.update(b"\0" + (path.parent / xml).read_bytes())
    return h.hexdigest()


def files_of(path: str | Path) -> list[Path]:
    """The body file and the MJCF it names (relative to its folder): what a run copies of its body."""
    path = Path(path)
    xml = _read(path).get("xml")
    return [path, *([path.parent / xml] if isinstance(xml, str) else [])]


def register(path: str | Path) -> tuple[str, str]:
    """Register the body file ``path`` as a task; its (name, digest). A name another body file or a
    task holds already is refused, unless it is the same body (the same digest)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise ConfigError(f"task: body file {path} not found")
    sha = digest(path)
    task = from_entry(f"{path}#{sha}")
    registered = tasks.REGISTRY.names()
    if task.name in registered:
        entry = tasks.REGISTRY.entry(task.name)
        if entry.partition("#")[2] == sha:
            return task.name, sha
        other, _, theirs = entry.partition("#")
        if not theirs:
            raise ConfigError(
                f"{path}: name = {task.name!r} is taken (by task {task.name!r}, {other}); give the body another name"
            )
        if Path(other).resolve() == path:
            raise PluginError(
                f"{path} changed since the body {task.name!r} was read from it (its digest was {theirs[:12]}, now "
                f"{sha[:12]}): a changed body is another body; restore it, or give it another name"
            )
        if holding_dir(other) is None:  # not a run's or an experiment's own copy (under their body/)
            raise PluginError(
                f"two body files are named {task.name!r}: {other} and {path}, with other contents; give one of "
                "them another name"
            )
        changed = ", ".join(str(f) for f in _changed(path, Path(other)))
        raise PluginError(
            f"{path}: {changed or 'it'} changed since the body {task.name!r} was kept in {Path(other).parent} "
            "(the copy its runs were made with): a changed body is another body; restore it, or give it another name"
        )
    tasks.register(task.name, f"{path}#{sha}")
    if task.env_id not in gym.registry:  # gym.make(task.env_id) as for the built-ins
        gym.register(id=task.env_id, entry_point=task.env_factory, max_episode_steps=tasks.MAX_EPISODE_STEPS)
    return task.name, sha


def _changed(path: Path, kept: Path) -> list[Path]:
    """The files of body file ``path`` (the TOML, then the MJCF it names) that differ from those of
    its kept copy ``kept``."""
    pairs = itertools.zip_longest(files_of(path), files_of(kept))
    return [
        mine
        for mine, theirs in pairs
        if mine is not None and (theirs is None or _read_bytes(mine) != _read_bytes(theirs))
    ]


def _read_bytes(path: Path) -> bytes | None:
    return path.read_bytes() if path.is_file() else None


def from_entry(entry: str) -> Task:
    """The task of body file entry ``"path#digest"`` (or a bare path); PluginError if the file is
    no longer the one registered (its digest changed)."""
    file, _, sha = entry.partition("#")
    now = digest(file)
    if sha and now != sha:
        raise PluginError(f"body file {file} changed since it was registered (its digest is no longer {sha[:12]})")
    return _built(file, now)


@functools.lru_cache(maxsize=64)
def _built(file: str, sha: str) -> Task:
    """The task of body file ``file`` with digest ``sha``: built (its model compiled, its env made)
    once per process, however often ``register`` and the registry ask."""
    path = Path(file)
    return _task(path, _read(path))


def resolved(data: dict[str, Any]) -> dict[str, Any]:
    """Settings whose ``task`` is a body file (or that carry a run's ``body``) with the body's task
    registered: ``task`` its name, ``body`` its file and digest. ConfigError if a run's body file
    is not the body it was made with."""
    body = data.get("body")
    if tasks.is_body_file(data.get("task")):
        path = Path(data["task"]).resolve()
        name, sha = register(path)
        return {**data, "task": name, "body": {"file": str(path), "sha256": sha}}
    if body:
        if not isinstance(body, dict) or not isinstance(body.get("file"), str) or "sha256" not in body:
            raise ConfigError(
                "body is what a run records of its body file, not a setting: give the body file as the task "
                '(--task bodies/NAME.toml, task = "bodies/NAME.toml")'
            )
        path = Path(body["file"])
        if not path.is_file():
            raise ConfigError(f"body.file {path} not found (the body file this run was made with)")
        if digest(path) != body["sha256"]:
            files = files_of(path)
            them = "it" if len(files) == 1 else "them"
            raise PluginError(
                f"{' or '.join(str(f) for f in files)} changed since the run or experiment keeping {them} was made "
                f"(the digest is no longer body.sha256 {body['sha256'][:12]}...): a run keeps the body it started "
                f"with; restore {them}"
            )
        name, _ = register(path)
        if data.get("task", name) != name:
            raise ConfigError(f"task {data['task']!r} is not the body file's name {name!r}")
        return {**data, "task": name}
    return data


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: not a readable TOML body file ({exc})") from None


def _task(path: Path, raw: dict[str, Any]) -> Task:
    where = str(path)
    _refuse_unknown(where, raw, TOP_KEYS, "")
    name = raw.get("name")
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ConfigError(f"{where}: name must be a word of ASCII letters, digits, '_', '-' or '.', got {name!r}")
    env_cls, env_kwargs = _environment(where, raw.get("gymnasium"))
    xml = _model_file(where, path, raw.get("xml"), env_cls, env_kwargs)
    try:
        spec = mujoco.MjSpec.from_file(xml)
        compile_quietly(spec)
    except ValueError as exc:
        raise ConfigError(f"{where}: xml {xml} does not compile: {' '.join(str(exc).split())}") from None
    params_raw = raw.get("params", {})
    if not isinstance(params_raw, dict) or not params_raw:
        raise ConfigError(f"{where}: params must be a table of parameter tables ([params.NAME]), got {params_raw!r}")
    params, edits = [], []
    for pname, table in params_raw.items():
        param, edit = _param(where, pname, table, spec)
        twin = next((e for e in edits if (e.kind, e.element, e.change) == (edit.kind, edit.element, edit.change)), None)
        if twin is not None:
            raise ConfigError(
                f"{where}: params.{pname} changes the {edit.change} of {edit.kind} {edit.element!r}, as params."
                f"{twin.param} does: their factors would compound; one parameter per change of an element"
            )
        params.append(param)
        edits.append(edit)
    params += WORLD
    space = raw.get("space", [p.name for p in params if p.role == "body"])
    if not isinstance(space, list) or not space or any(s not in {p.name for p in params} for s in space):
        raise ConfigError(f"{where}: space must list parameters of [params], got {space!r}")
    editor = _editor(tuple(p.name for p in params), tuple(edits))
    cls = _env_class(name, env_cls, {**env_kwargs, "xml_file": xml}, editor)
    camera = "track" if any(c.name == "track" for c in spec.cameras) else None
    task = Task(
        name=name,
        env_id=f"morphgen/{name}-v0",
        params=tuple(params),
        obs_dim=0,
        act_dim=0,
        env_factory=cls,
        lockstep="morphgen.tasks.mujoco_lockstep:MujocoLockstep",
        camera=camera,
        space=tuple(space),
    )
    cls.task = task
    env = cls()
    try:
        task = dataclasses.replace(task, obs_dim=env.observation_space.shape[0], act_dim=env.action_space.shape[0])
        _say_how_it_steps(name, env, env_cls)
    finally:
        env.close()
    cls.task = task
    return task


def _environment(where: str, env_id: Any) -> tuple[type, dict[str, Any]]:
    """The gymnasium MuJoCo environment class ``env_id`` names, and the keywords its id registers."""
    if not isinstance(env_id, str):
        raise ConfigError(f"{where}: gymnasium must name a gymnasium MuJoCo environment id, got {env_id!r}")
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        hint = did_you_mean(env_id, gym.registry)
        raise ConfigError(f"{where}: gymnasium = {env_id!r} is not a gymnasium environment id{hint}") from None
    creator = load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
    if not (isinstance(creator, type) and issubclass(creator, MujocoEnv)):
        raise ConfigError(
            f"{where}: gymnasium = {env_id!r} is not a MuJoCo environment (its entry point is {spec.entry_point})"
        )
    return creator, dict(spec.kwargs)


def _model_file(where: str, path: Path, xml: Any, env_cls: type, env_kwargs: dict[str, Any]) -> str:
    if xml is None:
        default = inspect.signature(env_cls.__init__).parameters["xml_file"].default
        return expand_model_path(env_kwargs.get("xml_file", default))
    if not isinstance(xml, str):
        raise ConfigError(f"{where}: xml must be a file name relative to the body file, got {xml!r}")
    file = (path.parent / xml).resolve()
    if path.parent.resolve() not in file.parents:
        raise ConfigError(f"{where}: xml {xml!r} must lie in the body file's folder or below it (a run copies it)")
    if not file.is_file():
        raise ConfigError(f"{where}: xml {xml!r} not found beside the body file ({file})")
    return str(file)


def _param(where: str, pname: str, table: Any, spec: mujoco.MjSpec) -> tuple[Param, Edit]:
    at = f"{where}: params.{pname}"
    if not isinstance(table, dict):
        raise ConfigError(f"{at} must be a table, got {table!r}")
    if not NAME.fullmatch(pname):
        raise ConfigError(f"{at}: a parameter name is a word of ASCII letters, digits, '_', '-' or '.'")
    if pname in {p.name for p in WORLD}:
        raise ConfigError(
            f"{at}: {pname} is the world parameter every body has (a factor of every geom's); pick another name"
        )
    _refuse_unknown(where, table, PARAM_KEYS, f"params.{pname}.")
    kinds = [kind for kind in CHANGES if kind in table]
    if len(kinds) != 1:
        raise ConfigError(f"{at} must name one element: one of {', '.join(CHANGES)}, got {kinds or 'none'}")
    kind = kinds[0]
    element = _element(at, kind, table[kind], spec)
    change = table.get("change")
    if change not in CHANGES[kind]:
        raise ConfigError(f"{at}.change must be one of {', '.join(CHANGES[kind])} for {KINDS[kind][0]}, got {change!r}")
    if kind == "geom":
        geom_type = spec.geom(element).type
        allowed = {"length": LENGTHS, "radius": RADII}.get(change)
        if allowed is not None and geom_type not in allowed:
            kinds_ok = " or ".join(t.name.removeprefix("mjGEOM_").lower() for t in allowed)
            raise ConfigError(
                f"{at}: geom {element!r} is a {geom_type.name.removeprefix('mjGEOM_').lower()}; "
                f"a {change} change takes a {kinds_ok}"
            )
    default = _factor(f"{at}.default", table.get("default", 1.0), change)
    train = _bounds(f"{at}.range", table.get("range"), change)
    width = train[1] - train[0]
    step = table.get("step", round(width / 5, DECIMALS))
    if not isinstance(step, int | float) or isinstance(step, bool) or not 0 < step <= width:
        raise ConfigError(f"{at}.step must be a number in (0, {width:g}] (the range's width), got {step!r}")
    step = float(step)
    check_steps(f"{at}.range", train, step, f"params.{pname}.step", FACTORS)
    outer = _bounds(f"{at}.outer", table["outer"], change) if "outer" in table else _default_outer(train, step)
    if not outer[0] <= train[0] < train[1] <= outer[1]:
        raise ConfigError(f"{at}.outer {list(outer)} must contain range {list(train)}")
    check_steps(f"{at}.outer", outer, step, f"params.{pname}.step", FACTORS)
    param = Param(pname, default, "x the model's", train, outer, step, FACTORS)
    return param, Edit(pname, kind, element, change)


def _default_outer(train: tuple[float, float], step: float) -> tuple[float, float]:
    """The outer range a body file leaves out: half the range wider on each side, rounded up to
    whole steps (so its grid ends on its edges), the low side stopping at the last step above
    ``FACTORS``' low end."""
    (lo, hi), k = train, math.ceil(round((train[1] - train[0]) / step, 6) / 2)
    below = next(j for j in range(k, -1, -1) if lo - j * step >= FACTORS[0])
    above = next(j for j in range(k, -1, -1) if hi + j * step <= FACTORS[1])
    return round(lo - below * step, DECIMALS), round(hi + above * step, DECIMALS)


def _element(at: str, kind: str, name: Any, spec: mujoco.MjSpec) -> str:
    """The name of the ``kind`` element ``name`` (an actuator also by its joint's name); ConfigError
    with the closest names otherwise."""
    elements = {"geom": spec.geoms, "body": spec.bodies[1:], "joint": spec.joints, "actuator": spec.actuators}[kind]
    names = [e.name for e in elements if e.name]
    if kind == "actuator":
        names += [a.target for a in spec.actuators if not a.name]
    if isinstance(name, str) and name in names:
        return name
    hint = did_you_mean(name, names)
    raise ConfigError(f"{at}.{kind}: the model has no {kind} {name!r}{hint} (its {KINDS[kind][1]}: {', '.join(names)})")


def _factor(at: str, value: Any, change: str) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool) or not np.isfinite(value):
        raise ConfigError(f"{at} must be a number (a factor of the model's own value), got {value!r}")
    if value <= 0:
        sized = change in ("length", "radius", "mass", "density")
        what = f"makes the {change} zero or negative" if sized else "is not positive"
        raise ConfigError(f"{at} {value!r} {what}: every factor must be > 0")
    if not FACTORS[0] <= value <= FACTORS[1]:
        raise ConfigError(
            f"{at} {value!r} is outside [{FACTORS[0]:g}, {FACTORS[1]:g}]: a body file's factors keep a body "
            "within a hundredth and a hundred times the model's own value, which its simulation can still step"
        )
    return float(value)


def _bounds(at: str, value: Any, change: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(f"{at} must be [low, high] (factors of the model's own value), got {value!r}")
    low, high = (_factor(at, v, change) for v in value)
    if not low < high:
        raise ConfigError(f"{at} must be [low, high] with low < high, got {value!r}")
    return low, high


def _refuse_unknown(where: str, table: Mapping[str, Any], allowed: tuple[str, ...], prefix: str) -> None:
    for key in table:
        if key not in allowed:
            hint = did_you_mean(key, allowed)
            raise ConfigError(f"{where}: unknown key {prefix}{key}{hint} (allowed: {', '.join(allowed)})")


def _editor(names: tuple[str, ...], edits: tuple[Edit, ...]) -> Callable[..., None]:
    """The spec editor of a body file: each edit at its parameter's factor, then the world, then the
    body raised so that its lowest point is no lower than the model's own."""

    def edit(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        m = dict(zip(names, morphology, strict=True))
        unedited = reference(spec)
        for e in edits:
            _apply(spec, unedited, e, m[e.param])
        apply_world(spec, m)
        _lift(spec, unedited)

    return edit


def _apply(spec: mujoco.MjSpec, unedited: mujoco.MjModel, e: Edit, factor: float) -> None:
    if factor == 1.0:
        return
    if e.kind == "geom" and e.change == "length":
        stretch_limb(spec, unedited, e.element, factor)
    elif e.kind == "geom" and e.change == "radius":
        spec.geom(e.element).size[0] *= factor
    elif e.kind == "geom" and e.change == "friction":
        spec.geom(e.element).friction[0] *= factor
    elif e.kind in ("geom", "body"):
        geoms = [spec.geom(e.element)] if e.kind == "geom" else list(spec.body(e.element).geoms)
        for geom in geoms:
            if np.isnan(geom.mass) or e.change == "density":
                geom.density *= factor
            else:
                geom.mass *= factor
    elif e.kind == "joint":
        joint = spec.joint(e.element)
        if e.change == "range":
            joint.range = joint.range * factor
        else:
            joint.damping = joint.damping * factor
    else:
        actuator = next((a for a in spec.actuators if a.name == e.element), None)
        actuator = actuator or next(a for a in spec.actuators if a.target == e.element)
        actuator.gear[0] *= factor


def _lowest(model: mujoco.MjModel) -> float:
    """The lowest reach of the robot's geoms (not the world's) in the built pose: centre minus bound."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    robot = model.geom_bodyid > 0
    return float(np.min(data.geom_xpos[robot, 2] - model.geom_rbound[robot]))


def _lift(spec: mujoco.MjSpec, unedited: mujoco.MjModel) -> None:
    """Raise the bodies hanging from the world so the edited robot reaches no lower than ``unedited``."""
    rise = _lowest(unedited) - _lowest(compile_quietly(spec.copy()))
    if rise > 0:
        for root in spec.worldbody.bodies:
            root.pos[2] += rise


def _env_class(name: str, env_cls: type, env_kwargs: dict[str, Any], editor: Callable) -> type:
    """``env_cls`` simulating the body file's edited model (MorphologyModelMixin)."""

    def __init__(self: Any, morphology: Morphology = None, profile: str = "gymnasium", **kwargs: Any) -> None:
        self.morphology = type(self).task.morphology(morphology)
        type(self).task.profile_env(profile)
        env_cls.__init__(self, **{**env_kwargs, **kwargs})

    attributes = {"__init__": __init__, "_spec_editor": staticmethod(editor), "__module__": __name__}
    return type("Body_" + re.sub(r"\W", "_", name), (MorphologyModelMixin, env_cls), attributes)


_SAID: set[str] = set()


def _say_how_it_steps(name: str, env: Any, env_cls: type) -> None:
    """Once per body, in the main process: a class the lock-step does not read runs one env at a time."""
    from morphgen.tasks import mujoco_lockstep

    if name in _SAID or parent_process() is not None or mujoco_lockstep.reading_of(env) is not None:
        return
    _SAID.add(name)
    known = ", ".join(cls.__name__ for cls in mujoco_lockstep.READINGS)
    warnings.warn(
        f"body {name!r} ({env_cls.__name__}) runs one env at a time: the lock-step batch "
        f"computes the steps of {known} only",
        UserWarning,
        stacklevel=2,
    )

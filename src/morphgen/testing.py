"""Contract checks for plugin authors, as gymnasium's ``check_env``: what morphgen's own tests run over
every registered schedule, task and backend. Each raises ``PluginError`` naming the plugin and the
broken promise; ``check_task`` also runs gymnasium's ``check_env``, its warnings as errors (but the
one gymnasium's own MuJoCo environments give, for their unbounded observation spaces).

    from morphgen.testing import check_schedule
    check_schedule("corners")        # after morphgen.schedules.register("corners", "pkg.mod:Corners")
"""

from __future__ import annotations

import itertools
import json
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from morphgen import schedules, tasks
from morphgen.controller import Controller
from morphgen.errors import PluginError
from morphgen.rollout import EnvPool, EpisodeBatch, backends, run_batch
from morphgen.tasks.stepping import OneByOne, Stepper, stepper_for


def _drive(schedule: Any, name: str, task: tasks.Task, start: int, generations: int) -> list[tuple[list[float], str]]:
    """Propose and observe ``generations`` generations with made-up scores, the schedule held as a run
    holds it (``schedules.Checked``: each proposal and record checked as a run checks it); what it
    proposed and recorded."""
    checked, spread = schedules.Checked(name, schedule, task), 0.01 * np.arange(len(task.validation_set()))
    rows = []
    for g in range(start, start + generations):
        m = checked.propose(g, np.random.default_rng([0, g]))
        f = float(np.sin(g) * 10 + m.sum())
        checked.observe(g, m, f, f - 1.0, f + spread)
        record = checked.columns(set(), g)
        rows.append((m.tolist(), json.dumps(record, sort_keys=True, default=float)))
    return rows


def check_schedule(
    name: str, task: str = "bipedal", generations: int = 25, space: Any = "paper", **settings: Any
) -> None:
    """Schedule ``name`` keeps the ``Schedule`` protocol on ``task``'s training box in ``space`` (a
    run's ``[space]``): its methods take the calls morphgen makes, its proposals are morphologies
    inside the box, and its state survives JSON so that a restored copy continues exactly as the
    original (what resuming a run needs)."""
    the_task = tasks.spaced(task, space)
    named = f"{schedules.canonical(name)!r} ({schedules.REGISTRY.entry(name)})"

    def make() -> Any:
        return schedules.make(name, the_task.train_low, the_task.train_high, the_task.validation_set(), **settings)

    straight = make()
    canonical = schedules.canonical(name)
    _drive(straight, canonical, the_task, 0, generations)
    try:
        state = json.loads(json.dumps(straight.state()))
    except TypeError as exc:
        raise PluginError(f"schedule {named}: its state is not JSON ({exc})") from None
    restored = make()
    restored.load_state(state)
    if _drive(restored, canonical, the_task, generations, generations) != _drive(
        straight, canonical, the_task, generations, generations
    ):
        raise PluginError(f"schedule {named}: restored from its state(), it does not continue as the original")


Actions = Callable[[list[int], np.ndarray], np.ndarray]
"""``actions_for(episodes, obs)``: the running episodes' actions from their observations."""


def side_by_side(
    reference: Stepper, ours: Stepper, seeds: Sequence[int], obs_dim: int, actions_for: Actions, cap: int = 1000
) -> dict[int, int]:
    """Reset and step two Steppers together from the same seeds and actions, finished episodes
    leaving both; PluginError at the first step where their observations, rewards or endings differ
    in a single bit. Returns the step at which each episode ended (``cap`` for those still running)."""
    k = len(seeds)
    obs_ref, obs_ours = np.zeros((k, obs_dim)), np.zeros((k, obs_dim))
    reference.reset(seeds, obs_ref)
    ours.reset(seeds, obs_ours)
    if obs_ref.tobytes() != obs_ours.tobytes():
        raise PluginError("observations differ from one env at a time at reset")
    episodes, ends = list(range(k)), {}
    for t in range(1, cap + 1):
        actions = actions_for(episodes, obs_ours[: len(episodes)])
        r_ref, d_ref = reference.step(actions.copy(), obs_ref)
        r_ours, d_ours = ours.step(actions, obs_ours)
        if obs_ref[: len(episodes)].tobytes() != obs_ours[: len(episodes)].tobytes():
            raise PluginError(f"observations differ from one env at a time at step {t}")
        if r_ref.tobytes() != r_ours.tobytes() or d_ref.tobytes() != d_ours.tobytes():
            raise PluginError(f"rewards or endings differ from one env at a time at step {t}")
        for slot in np.flatnonzero(d_ours | (t == cap))[::-1].tolist():
            last = len(episodes) - 1
            ends[episodes[slot]] = t
            reference.swap(slot, last)
            ours.swap(slot, last)
            obs_ref[[slot, last]], obs_ours[[slot, last]] = obs_ref[[last, slot]], obs_ours[[last, slot]]
            episodes[slot] = episodes[last]
            episodes.pop()
        if not episodes:
            break
    return ends


def random_actions(act_dim: int, seed: int = 1) -> Actions:
    """Uniform actions in [-1, 1] from their own generator, whatever the observations."""
    rng = np.random.default_rng(seed)
    return lambda episodes, _obs: rng.uniform(-1, 1, (len(episodes), act_dim))


def check_task(name: str, steps: int = 60) -> None:
    """Task ``name`` keeps the ``Task`` contract: at its default, its training box's corners and the
    outer grid's corners, gymnasium's ``check_env`` passes with no warning and the spaces are
    ``obs_dim`` and ``act_dim``; a task's own lock-step stepper returns, bit for bit, what its
    environments return one at a time."""
    task = tasks.get(name)
    entry = f"task {name!r} ({tasks.REGISTRY.entry(name)})"
    corners = [np.array(c, dtype=float) for c in itertools.product(*(p.outer for p in task.varied))]
    bodies = [task.defaults, *task.full(np.array([task.train_low, task.train_high, *corners]))]
    for p in task.params:  # every other parameter at the ends of its outer range, one at a time
        if p.name not in task.param_names:
            bodies += [task.morphology({p.name: end}) for end in p.outer]
    from gymnasium.utils.env_checker import check_env

    for body in bodies:
        env = task.make_env(morphology=body)
        try:
            tasks.check_spaces(name, env)
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                # gymnasium's own MuJoCo envs declare unbounded observations, and check_env says so
                warnings.filterwarnings("ignore", message=r".*Box observation space (minimum|maximum) value is")
                check_env(env, skip_render_check=True)
        except (AssertionError, UserWarning) as exc:
            raise PluginError(f"{entry} at {body.tolist()}: gymnasium's check_env: {exc}") from None
        finally:
            env.close()
    if task.lockstep is not None:
        reference = OneByOne([task.make_env(m) for m in bodies[:3]])
        ours = stepper_for(task.lockstep, [task.make_env(m) for m in bodies[:3]])
        try:
            side_by_side(reference, ours, [5, 6, 7], task.obs_dim, random_actions(task.act_dim), steps)
        except PluginError as exc:
            raise PluginError(f"{entry}: its lockstep: {exc}") from None


def check_joints(name: str, values: int = 5) -> None:
    """Every hinge of task ``name`` sits on the two limbs it joins (``tasks.limbs``) at ``values``
    evenly spaced values of each parameter across its whole range (its limits), one at a time; a
    hinge the default body's own model leaves off its limbs (gymnasium's humanoid's abdomen and
    shoulders) may sit no farther off than it does there."""

    task = tasks.get(name)
    own, tolerance = _joint_gaps(task, {})
    allowed = {joint: max(tolerance, max(gap) + tolerance) for joint, gap in own.items()}
    for p in task.params:
        for value in np.linspace(*p.limits, values).tolist():
            found, _ = _joint_gaps(task, {p.name: value})
            off = {j: g for j, g in found.items() if max(g) > allowed.get(j, tolerance)}
            if off:
                joint, (child, parent) = next(iter(off.items()))
                raise PluginError(
                    f"task {name!r} at {p.name} = {value:g}: joint {joint} lies {max(child, parent):.3g} off "
                    f"the limbs it joins (child {child:.3g}, parent {parent:.3g}); off: {', '.join(off)}"
                )


def _joint_gaps(task: Any, morphology: dict[str, float]) -> tuple[dict[str, tuple[float, float]], float]:
    """``limbs.gaps`` of ``task``'s body at ``morphology``, reset with seed 0."""
    from morphgen.tasks import limbs

    env = task.make_env(morphology=morphology)
    try:
        env.reset(seed=0)
        return limbs.gaps(env)
    finally:
        env.close()


def check_backend(name: str, task: str = "walker2d", workers: int = 2) -> None:
    """Backend ``name`` returns, bit for bit, what running the episodes here one batch at a time returns."""
    the_task = tasks.get(task)
    controller = Controller(the_task.obs_dim, the_task.act_dim)
    rng = np.random.default_rng(4)
    grid = the_task.validation_set()
    batch = EpisodeBatch(
        task,
        controller,
        the_task.full(grid[rng.integers(len(grid), size=7)]),
        rng.normal(0, 0.8, (7, controller.n_weights)),
        rng.integers(0, 2**31, size=7),
        60,
    )
    expected = run_batch(batch, EnvPool())
    backend = backends.start(name, workers)
    try:
        got = backend.run(batch)
    finally:
        backend.close()
    if not (np.array_equal(got.returns, expected.returns) and np.array_equal(got.lengths, expected.lengths)):
        raise PluginError(f"backend {name!r} ({backends.REGISTRY.entry(name)}) returns other episodes than serial")

"""Where a batched MuJoCo step's time goes, and how close it comes to the bare physics of its own episodes.

``anatomy(task, batches)`` runs morphgen's batched rollout (``run_batch``, the (b) of throughput.py) on
``batches`` with timers around its parts, recording every episode as it goes: its body, its start
state, and at each control step the simulations stepped and their actions. Then it replays exactly
those episodes as a bare Python loop over one ``MjData`` per episode (``ctrl[:] = action``,
``mj_step(nstep=frame_skip)``, and ``mj_rnePostConstraint`` where the task's contact cost needs it,
as the environment runs it), in the batch's order and episode by episode; the faster of the two is
the floor. The replay ends where each episode ended and checks that it reaches the same bits. The
same episodes through a bare ``mujoco.batch.Batch`` (without contact forces, as the loop beside it)
give ``batch_step_over_loop_step``: the batch module's own step against ``mj_step``'s loop.

    python benchmarks/batch_anatomy.py [--task walker2d] [--reps 5] [--cap 1000]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from collections.abc import Iterator
from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

import morphgen  # noqa: F401  (registers the environments)
from morphgen import tasks
from morphgen.controller import BatchPolicy, Controller
from morphgen.optimizer import default_popsize
from morphgen.rollout import EnvPool, EpisodeBatch, run_batch
from morphgen.tasks import mujoco_lockstep
from morphgen.tasks.mujoco_lockstep import MujocoLockstep

PARTS = ("physics", "contact_forces", "state_obs_rewards", "network", "resets", "episode_loop")
"""physics: the physics path's ``advance`` (``mujoco.batch``'s step, or the loop of ``mj_step`` over
each env's ``MjData``: controls in, mj_step on every running simulation, state out); contact_forces:
the ant's cfrc_ext for its contact cost (the batch path copies each simulation's MjData out for
it); state_obs_rewards: the rest of ``MujocoLockstep.step`` (observations, rewards, termination);
network: ``BatchPolicy.act``; resets: the stepper's reset (each env's own reset, the physics taking
the states over); episode_loop: the rest of ``run_batch`` (returns, ends, swaps, taking
environments from the pool)."""


class _Recorder:
    """Timers around the parts of a batched rollout, and the episodes it ran."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PARTS, 0.0)
        self.episodes: list[dict[str, Any]] = []

    def close_batch(self) -> None:
        """Keep the last batch's final positions (its stepper may be reused for the next)."""
        if self.episodes and self.episodes[-1]["final"] is None:
            last = self.episodes[-1]
            last["final"] = last.pop("stepper")._physics.qpos.copy()

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        record = self
        physics = (mujoco_lockstep._BatchPhysics, mujoco_lockstep._LoopPhysics)
        places = [
            (MujocoLockstep, "reset", self._reset),
            (MujocoLockstep, "step", self._step),
            *((kind, "advance", self._timed("physics", inside="state_obs_rewards")) for kind in physics),
            *((kind, "contact_forces", self._timed("contact_forces", inside="state_obs_rewards")) for kind in physics),
            (BatchPolicy, "act", self._timed("network")),
        ]
        originals = [(cls, name, getattr(cls, name)) for cls, name, _ in places]
        for (cls, name, wrap), (_, _, original) in zip(places, originals, strict=True):
            setattr(cls, name, wrap(original))
        try:
            yield
            record.close_batch()
        finally:
            for cls, name, original in originals:
                setattr(cls, name, original)

    def _timed(self, part: str, inside: str | None = None) -> Any:
        """A wrapper adding a call's time to ``part`` (and taking it from ``inside``, which holds it)."""

        def wrap(original: Any) -> Any:
            def timed(*args: Any, **kwargs: Any) -> Any:
                start = time.perf_counter()
                out = original(*args, **kwargs)
                spent = time.perf_counter() - start
                self.seconds[part] += spent
                if inside is not None:
                    self.seconds[inside] -= spent
                return out

            return timed

        return wrap

    def _reset(self, original: Any) -> Any:
        def reset(stepper: MujocoLockstep, seeds: Any, obs: np.ndarray) -> None:
            self.close_batch()
            self._timed("resets")(original)(stepper, seeds, obs)
            physics = stepper._physics
            self.episodes.append(
                {
                    "models": list(physics._models),
                    "qpos": physics.qpos.copy(),
                    "qvel": physics.qvel.copy(),
                    "skip": stepper._settings.frame_skip,
                    "contact": stepper._contact,
                    "calls": [],
                    "stepper": stepper,
                    "final": None,
                }
            )

        return reset

    def _step(self, original: Any) -> Any:
        timed = self._timed("state_obs_rewards")(original)

        def step(stepper: MujocoLockstep, actions: np.ndarray, obs: np.ndarray) -> Any:
            self.episodes[-1]["calls"].append((stepper._sim[: len(actions)].copy(), np.array(actions)))
            return timed(stepper, actions, obs)

        return step


def replay(episodes: list[dict[str, Any]], order: str, contact_forces: bool = True) -> tuple[float, bool]:
    """Seconds to step the recorded episodes as a bare loop (``order``: "lockstep", as the batch
    did, or "episode", each start to end; ``contact_forces``: with ``mj_rnePostConstraint`` where
    the task needs it), and whether every simulation ends on the batch's bits."""
    total, same = 0.0, True
    for rec in episodes:
        models, skip, contact = rec["models"], rec["skip"], rec["contact"] and contact_forces
        datas = [mujoco.MjData(m) for m in models]
        for i, data in enumerate(datas):
            data.qpos[:], data.qvel[:] = rec["qpos"][i], rec["qvel"][i]
        if order == "lockstep":
            calls = rec["calls"]
            work = [(int(sim), action) for sims, actions in calls for sim, action in zip(sims, actions, strict=True)]
        else:
            per_sim: dict[int, list[np.ndarray]] = {}
            for sims, actions in rec["calls"]:
                for sim, action in zip(sims.tolist(), actions, strict=True):
                    per_sim.setdefault(sim, []).append(action)
            work = [(sim, action) for sim, actions in per_sim.items() for action in actions]
        start = time.perf_counter()
        for sim, action in work:
            data, model = datas[sim], models[sim]
            data.ctrl[:] = action
            mujoco.mj_step(model, data, nstep=skip)
            if contact:
                mujoco.mj_rnePostConstraint(model, data)
        total += time.perf_counter() - start
        same &= all(np.array_equal(d.qpos, rec["final"][i]) for i, d in enumerate(datas))
    return total, same


def replay_batch(episodes: list[dict[str, Any]]) -> tuple[float, bool]:
    """Seconds to step the recorded episodes through a ``mujoco.batch.Batch`` alone (one call per
    control step on the running simulations, no contact forces), and whether it ends on the same bits."""
    total, same = 0.0, True
    for rec in episodes:
        models, skip = rec["models"], rec["skip"]
        batch = mjbatch.Batch(models[0], nsim=len(models), nthread=mujoco_lockstep.THREADS)
        batch.set_models(models)
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        qpos, qvel, ctrl = batch.bind("qpos"), batch.bind("qvel"), batch.bind("ctrl")
        qpos[:], qvel[:] = rec["qpos"], rec["qvel"]
        start = time.perf_counter()
        for sims, actions in rec["calls"]:
            ctrl[sims] = actions
            batch.step(np.sort(sims), nstep=skip)
        total += time.perf_counter() - start
        same &= bool(np.array_equal(qpos, rec["final"]))
    return total, same


def anatomy(batches: list[EpisodeBatch], pool: EnvPool) -> dict[str, float]:
    """(b) on ``batches`` with its parts timed, and the floor of the very same episodes:
    ``batched_over_floor`` (floor seconds over (b)'s), each part's share of (b), and whether the
    replay reached the batch's bits (``floor_same_bits``). ``pool``: the environments, kept from
    one call to the next as a worker keeps them."""
    recorder = _Recorder()
    with recorder.installed():
        start = time.perf_counter()
        steps = sum(int(run_batch(b, pool).lengths.sum()) for b in batches)
        total = time.perf_counter() - start
    recorder.seconds["episode_loop"] = total - sum(recorder.seconds.values())
    lock, same_lock = replay(recorder.episodes, "lockstep")
    episode, same_episode = replay(recorder.episodes, "episode")
    out = {"batched_over_floor": min(lock, episode) / total, "floor_same_bits": float(same_lock and same_episode)}
    out.update({f"{part}_share": seconds / total for part, seconds in recorder.seconds.items()})
    out["batched_us_per_step"] = 1e6 * total / steps
    out["floor_us_per_step"] = 1e6 * min(lock, episode) / steps
    out["floor_lockstep_us_per_step"] = 1e6 * lock / steps
    out["floor_episode_us_per_step"] = 1e6 * episode / steps
    bare, _ = replay(recorder.episodes, "lockstep", contact_forces=False)
    batched_alone, same_batch = replay_batch(recorder.episodes)
    out["batch_step_over_loop_step"] = bare / batched_alone  # the batch module's step alone against mj_step's loop
    out["floor_same_bits"] = float(out["floor_same_bits"] and same_batch)
    out["physics_us_per_step"] = 1e6 * (recorder.seconds["physics"] + recorder.seconds["contact_forces"]) / steps
    return out


def population_batches(name: str, k: int, cap: int, seed: int, count: int = 2) -> list[EpisodeBatch]:
    """``count`` batches of ``k`` candidates on the default body, as xNES samples them early in a run."""
    task = tasks.get(name)
    controller = Controller(task.obs_dim, task.act_dim)
    rng = np.random.default_rng(seed)
    return [
        EpisodeBatch(
            name,
            controller,
            np.repeat(task.defaults[None, :], k, axis=0),
            rng.normal(0.0, 0.1, size=(k, controller.n_weights)),
            rng.integers(0, 2**31, size=k),
            cap,
        )
        for _ in range(count)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="walker2d", choices=("walker2d", "ant"))
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--cap", type=int, default=1000)
    args = parser.parse_args()
    task = tasks.get(args.task)
    k = 2 * default_popsize(Controller(task.obs_dim, task.act_dim).n_weights)
    pool = EnvPool()
    runs = [anatomy(population_batches(args.task, k, args.cap, seed), pool) for seed in range(args.reps + 1)][1:]
    print(f"{args.task}: {k} episodes a batch, median of {args.reps} repetitions (each after the first)")
    for key in runs[0]:
        print(f"  {key:24} {statistics.median(r[key] for r in runs):10.3f}   all: {[round(r[key], 3) for r in runs]}")


if __name__ == "__main__":
    main()

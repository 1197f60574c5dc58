"""MuJoCo Warp engine throughput on the device present: env-steps/s for the physics alone and for whole
generations (controller, rewards, resets), at 64 ... 16,384 worlds, bodies drawn from the validation set.

``physics_steps_per_s``: control steps of every world per second (each ``frame_skip`` physics
steps, a CUDA graph on a GPU), nothing else. ``generation_steps_per_s``:
the env-steps of one batch of episodes through ``run_batch`` (what a lock-step generation hands the
engine), per second, after a first batch that compiles or loads warp's kernels. One JSON row per
(task, worlds); a task the engine cannot serve is a row with its reason.

    python benchmarks/warp_throughput.py [--json] [--quick] [--device cuda|cpu] [--tasks walker2d,ant,humanoid]

On warp's CPU device (no GPU) ``--quick`` is the size to run (64 worlds, a few steps): the CPU
device is for tests, not for speed.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from morphgen import config as cfgmod
from morphgen.errors import ConfigError
from morphgen.rollout import EnvPool, EpisodeBatch, run_batch, warp_engine

WORLDS = (64, 256, 1024, 4096, 8192, 16384)


def bodies(plan: cfgmod.RunConfig, worlds: int) -> np.ndarray:
    """``worlds`` bodies, the validation set's over and over."""
    task = plan.spaced
    validation = task.full(task.validation_set())
    return validation[np.arange(worlds) % len(validation)]


def physics_rate(plan: cfgmod.RunConfig, worlds: int, steps: int, pool: EnvPool) -> float:
    """Control steps of every world per second, the physics alone (no controller, no rewards)."""
    envs = pool.take(plan.task, plan.env, bodies(plan, worlds))
    episodes = warp_engine.DeviceEpisodes(envs, plan.rollout.device)
    episodes.reset(range(worlds), np.zeros((worlds, plan.network.obs_dim)))
    episodes.physics()  # compiles (or loads) the kernels; the next captures the graph on a GPU
    episodes.physics()
    start = time.perf_counter()
    for _ in range(steps):
        episodes.physics()
    episodes.qpos.sum().item()  # waits for the device
    return worlds * steps / (time.perf_counter() - start)


def generation_rate(plan: cfgmod.RunConfig, worlds: int, steps: int, pool: EnvPool) -> float:
    """Env-steps per second of one batch of ``worlds`` episodes of at most ``steps`` steps."""
    controller = plan.network
    rng = np.random.default_rng(0)
    batch = EpisodeBatch(
        plan.task,
        controller,
        bodies(plan, worlds),
        rng.normal(0, 0.1, (worlds, controller.n_weights)),
        np.arange(worlds),
        steps,
        plan.env,
        engine="warp",
        device=plan.rollout.device,
    )
    run_batch(batch, pool)
    start = time.perf_counter()
    res = run_batch(batch, pool)
    return float(res.lengths.sum()) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quick", action="store_true", help="64 worlds, short episodes (the CPU device's size)")
    parser.add_argument("--device", choices=warp_engine.DEVICES, help="default: the GPU if warp sees one")
    parser.add_argument("--tasks", default="walker2d,ant,humanoid")
    args = parser.parse_args()
    device = args.device or warp_engine.default_device()
    worlds, steps = ((64,), 10) if args.quick else (WORLDS, 200)
    rows = []
    for task in args.tasks.split(","):
        try:
            plan = cfgmod.plan({"task": task, "rollout": {"engine": "warp", "device": device}})
        except ConfigError as exc:
            rows.append({"device": device, "task": task, "refused": str(exc)})
            continue
        pool = EnvPool(max_morphologies=10_000)
        for n in worlds:
            row = {"device": device, "task": task, "worlds": n}
            row["physics_steps_per_s"] = physics_rate(plan, n, steps, pool)
            row["generation_steps_per_s"] = generation_rate(plan, n, steps, pool)
            rows.append(row)
            if not args.json:
                print(
                    f"{device} {task:>9} {n:>6} worlds: physics {row['physics_steps_per_s']:>12,.0f} env-steps/s, "
                    f"generations {row['generation_steps_per_s']:>12,.0f} env-steps/s",
                    flush=True,
                )
        pool.close()
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for row in rows:
            if "refused" in row:
                print(f"{device} {row['task']:>9}: {row['refused']}")


if __name__ == "__main__":
    main()

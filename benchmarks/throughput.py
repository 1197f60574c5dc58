"""Throughput of morphgen's rollout engine against plain gymnasium and a naive reference loop.

Per task, at the default morphology (the population phase of (d) at the training box's centre):
  (a) raw_steps_per_s           a bare loop over the task's own gymnasium environment (BipedalWalker-v3,
                                Walker2d-v5, Ant-v5, Hopper-v5, ..., as at morphgen's default morphology) with random
                                actions, one core
  (b) batched_steps_per_s       morphgen's batched rollout on one worker (a population per core, lock-step);
                                batched_over_raw = b / a; for the MuJoCo tasks also floor_over_raw, a bare
                                Python loop of mj_step(nstep=frame_skip) with the same random actions as (a),
                                no gymnasium, over (a); and batched_over_floor, (b) over the bare physics of
                                its very own episodes (batch_anatomy.py: same bodies, same actions replayed,
                                same ends), with the share of (b)'s time each part of a batched step takes
                                (physics, contact_forces, state_obs_rewards, network, resets, episode_loop)
  (c) parallel_over_batched     the processes backend on every core running the same batches, relative to (b);
                                threads_over_batched: the threads backend (one process, a thread per core)
  (d) generation_speedup_vs_naive  env-steps per second over a full generation (population + 36
      validations) of morphgen (processes backend) over a naive reference written here in the style of the
      paper's authors' code (a fresh env per episode, an unbatched network call per step, a serial
      population, validation spread over every core). The two networks lay their weights out differently,
      so the same weights make different episodes: seconds per generation (also printed) compare unequal
      work, steps per second do not. The optimiser's update is left out of both: it is the same code.
  (e) worker_rss_mb / worker_start_s  resident memory of a processes-backend worker after a population of
      the task (the largest over the workers), and the time from starting the workers to all of them answering.
  (f) optimizer_s / optimizer_share  one xNES update at the task's size (full covariance, as a run makes it:
      torch's and MKL's kernels pinned, one thread) and its share of a generation, optimizer_s /
      (optimizer_s + ours s of (d)); optimizer_pinned_over_free = that update's time over the same update
      with the kernels torch and MKL pick for this CPU (each timed in a fresh process).
Every figure is the median of several repetitions, measured in this one run; (d) is the median of the
per-repetition ratios, both loops given the same weights and seeds in each repetition.

    python benchmarks/throughput.py [--quick] [--json] [--tasks bipedal,walker2d]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from batch_anatomy import anatomy

import morphgen  # noqa: F401  (registers the environments)
from morphgen import tasks
from morphgen.controller import Controller
from morphgen.core import kernels
from morphgen.optimizer import default_popsize
from morphgen.rollout import EnvPool, EpisodeBatch, run_batch
from morphgen.rollout.backends import default_workers
from morphgen.rollout.backends.processes import ProcessBackend
from morphgen.rollout.backends.threads import ThreadBackend
from morphgen.tasks import mujoco_lockstep

MUJOCO_LOCKSTEP = "morphgen.tasks.mujoco_lockstep:MujocoLockstep"

GYMNASIUM = {
    "bipedal": ("BipedalWalker-v3", {}),
    "walker2d": ("Walker2d-v5", {"healthy_reward": 0.0, "healthy_z_range": (0.8, 6.0)}),
    "ant": ("Ant-v5", {"healthy_reward": 0.0, "healthy_z_range": (0.2, 5.0), "include_cfrc_ext_in_observation": False}),
    "hopper": ("Hopper-v5", {}),
    "halfcheetah": ("HalfCheetah-v5", {}),
    "swimmer": ("Swimmer-v5", {}),
    "humanoid": ("Humanoid-v5", {f"include_{part}_in_observation": False for part in ("cinert", "cvel", "cfrc_ext")}),
}
"""Each task's gymnasium environment with the settings that make it equal morphgen's at the default
morphology (tests/test_tasks.py): the bare baseline of (a)."""


def raw_steps_per_s(task: tasks.Task, steps: int, cap: int, seed: int) -> float:
    env_id, kwargs = GYMNASIUM.get(task.name, (task.env_id, {}))
    env = gym.make(env_id, max_episode_steps=cap, **kwargs)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset(seed=seed + i)
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def mj_step_floor_per_s(task: tasks.Task, steps: int, cap: int, seed: int) -> float:
    """The bare physics of (a): ``data.ctrl[:] = action`` and ``mj_step(nstep=frame_skip)``, episodes
    of ``cap`` steps at the default body; NaN for a task that is not MuJoCo."""
    import mujoco

    env_id, kwargs = GYMNASIUM.get(task.name, (task.env_id, {}))
    env = gym.make(env_id, **kwargs).unwrapped
    if not hasattr(env, "frame_skip"):
        return float("nan")
    model, data, skip = env.model, env.data, env.frame_skip
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, model.nu))
    env.reset(seed=seed)
    start = time.perf_counter()
    for i in range(steps):
        data.ctrl[:] = actions[i]
        mujoco.mj_step(model, data, nstep=skip)
        if (i + 1) % cap == 0:
            env.reset(seed=seed + i)
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def population(controller: Controller, k: int, seed: int) -> np.ndarray:
    """Candidates as xNES samples them early in a run: centre ~ 0, step size 0.1."""
    return np.random.default_rng(seed).normal(0.0, 0.1, size=(k, controller.n_weights))


def batch_for(task, controller, morphs, weights, seeds, cap) -> EpisodeBatch:
    return EpisodeBatch(task.name, controller, morphs, weights, seeds, cap)


def timed(fn) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


# --- the naive reference, in the style of the authors' code -------------------------------------------


def naive_feedforward(w1: np.ndarray, w2: np.ndarray, obs: np.ndarray) -> np.ndarray:
    inputs = np.ones((len(obs) + 1, 1))
    inputs[1:, 0] = obs
    hidden = np.ones((w1.shape[0] + 1, 1))
    hidden[1:, 0] = np.tanh(w1 @ inputs)[:, 0]
    return np.tanh(w2 @ hidden).flatten()


def naive_episode(args: tuple) -> tuple[float, int]:
    env_id, morph, weights, obs_dim, hidden, seed, cap = args
    n1 = hidden * (obs_dim + 1)
    w1 = weights[:n1].reshape(hidden, obs_dim + 1)
    w2 = weights[n1:].reshape(-1, hidden + 1)
    env = gym.make(env_id, morphology=morph, max_episode_steps=cap)
    obs, _ = env.reset(seed=int(seed))
    total, steps, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(naive_feedforward(w1, w2, obs))
        total += reward
        steps += 1
        done = terminated or truncated
    env.close()
    return total, steps


def naive_generation(task, controller, centre, weights, seeds, val_seeds, cap, pool) -> int:
    jobs = [
        (task.env_id, centre, w, task.obs_dim, controller.hidden, s, cap) for w, s in zip(weights, seeds, strict=True)
    ]
    results = [naive_episode(job) for job in jobs]
    best = weights[int(np.argmax([r for r, _ in results]))]
    val = [
        (task.env_id, m, best, task.obs_dim, controller.hidden, s, cap)
        for m, s in zip(task.validation_set(), val_seeds, strict=True)
    ]
    results += pool.map(naive_episode, val)
    return sum(n for _, n in results)


# --- morphgen's generation ------------------------------------------------------------------------------


def morphgen_generation(task, controller, centre, weights, seeds, val_seeds, cap, backend) -> int:
    pop = backend.run(batch_for(task, controller, np.tile(centre, (len(weights), 1)), weights, seeds, cap))
    best = weights[int(np.argmax(pop.returns))]
    grid = task.validation_set()
    val = backend.run(batch_for(task, controller, grid, np.tile(best, (len(grid), 1)), val_seeds, cap))
    return int(pop.lengths.sum() + val.lengths.sum())


def bench_task(
    name: str, reps: int, cap: int, raw_steps: int, batches: int, backend, threads, pool
) -> dict[str, float]:
    task = tasks.get(name)
    controller = Controller(task.obs_dim, task.act_dim)
    k = default_popsize(controller.n_weights)
    default = task.defaults[None, :]
    # the lock-step computes this task's step on its arrays (else each env's own step: nothing to dissect)
    arrays = task.lockstep == MUJOCO_LOCKSTEP and mujoco_lockstep.reading_of(task.make_env()) is not None

    raw = [raw_steps_per_s(task, raw_steps, cap, seed=r) for r in range(reps)]
    floor = [mj_step_floor_per_s(task, raw_steps, cap, seed=r) for r in range(reps)]

    # (b) and (c) run the very same batches: a population per core, as xNES samples them early in a run;
    # each repetition runs several batches so that it is long enough to time.
    pool_envs = EnvPool()
    wide = backend.workers * k
    batched, parallel, threaded, anatomies = [], [], [], []
    for r in range(reps + 1):
        group = [
            batch_for(
                task,
                controller,
                np.repeat(default, wide, axis=0),
                population(controller, wide, 10 * r + j),
                np.arange(wide) + 50 * (10 * r + j),
                cap,
            )
            for j in range(batches)
        ]
        dt_b, res_b = timed(lambda group=group: [run_batch(b, pool_envs) for b in group])
        dt_c, res_c = timed(lambda group=group: [backend.run(b) for b in group])
        dt_t, res_t = timed(lambda group=group: [threads.run(b) for b in group])
        if r:  # the first repetition builds the environments, as a run's first generation does
            batched.append(sum(res.lengths.sum() for res in res_b) / dt_b)
            parallel.append(sum(res.lengths.sum() for res in res_c) / dt_c)
            threaded.append(sum(res.lengths.sum() for res in res_t) / dt_t)
            if arrays:
                anatomies.append(anatomy(group, pool_envs))

    centre = (task.train_low + task.train_high) / 2
    ours, naive = [], []
    for r in range(reps + 1):
        w = population(controller, k, 100 + r)
        seeds, val_seeds = np.arange(k) + 7 * r, np.arange(36) + 9 * r
        args = (task, controller, centre, w, seeds, val_seeds, cap)
        t_ours, n_ours = timed(lambda args=args: morphgen_generation(*args, backend))
        t_naive, n_naive = timed(lambda args=args: naive_generation(*args, pool))
        if r:
            ours.append((t_ours, n_ours))
            naive.append((t_naive, n_naive))

    med = statistics.median
    parts = {key: med(a[key] for a in anatomies) for key in anatomies[0]} if anatomies else {}
    return {
        **parts,
        "raw_steps_per_s": med(raw),
        "batched_steps_per_s": med(batched),
        "batched_over_raw": med(batched) / med(raw),
        "floor_over_raw": med(floor) / med(raw),
        "parallel_steps_per_s": med(parallel),
        "parallel_over_batched": med(parallel) / med(batched),
        "threads_over_batched": med(threaded) / med(batched),
        "generation_s_morphgen": med([t for t, _ in ours]),
        "generation_s_naive": med([t for t, _ in naive]),
        "generation_speedup_vs_naive": med(
            [(no / to) / (nn / tn) for (tn, nn), (to, no) in zip(naive, ours, strict=True)]
        ),
    }


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def worker_footprint(name: str, cap: int, cores: int) -> dict[str, float]:
    """(e): fresh workers' start-up time, then their resident memory once they have run the task."""
    task = tasks.get(name)
    controller = Controller(task.obs_dim, task.act_dim)
    start = time.perf_counter()
    backend = ProcessBackend(cores)
    backend.worker_modules()
    started = time.perf_counter() - start
    k = default_popsize(controller.n_weights)
    batch = batch_for(
        task, controller, np.repeat(task.defaults[None, :], k, axis=0), population(controller, k, 1), np.arange(k), cap
    )
    backend.run(batch)
    rss = max(rss_mb(pid) for pid in backend.worker_pids())
    backend.close()
    return {"worker_rss_mb": rss, "worker_start_s": started}


XNES_STEP = """
import statistics, sys, time
import torch
from evotorch import Problem
from evotorch.algorithms import XNES
torch.set_num_threads(1)
n, popsize, reps = map(int, sys.argv[1:])
problem = Problem("min", lambda x: (x**2).sum(-1), solution_length=n, initial_bounds=(-0.1, 0.1), vectorized=True)
searcher = XNES(problem, popsize=popsize, stdev_init=0.1)
searcher.step()
times = []
for _ in range(reps):
    start = time.perf_counter()
    searcher.step()
    times.append(time.perf_counter() - start)
print(statistics.median(times))
"""


def optimizer_step_s(name: str, reps: int, pinned: bool) -> float:
    """(f): the median time of one xNES update at the task's size, in a fresh process."""
    task = tasks.get(name)
    n = Controller(task.obs_dim, task.act_dim).n_weights
    env = {k: v for k, v in os.environ.items() if k not in kernels.PINNED}
    if pinned:
        env.update(kernels.PINNED)
    args = [sys.executable, "-c", XNES_STEP, str(n), str(default_popsize(n)), str(reps)]
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=True).stdout
    return float(out.split()[-1])  # EvoTorch logs to stdout before it


def warm_up(names: list[str], backend, pool) -> None:
    """Let every worker finish starting (imports, first environments) before anything is timed."""
    for name in names:
        task = tasks.get(name)
        controller = Controller(task.obs_dim, task.act_dim)
        n = 4 * backend.workers
        weights = population(controller, n, 0)
        backend.run(batch_for(task, controller, np.repeat(task.defaults[None, :], n, axis=0), weights, np.arange(n), 5))
        jobs = [(task.env_id, task.defaults, w, task.obs_dim, controller.hidden, 0, 5) for w in weights]
        pool.map(naive_episode, jobs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="short episodes and few repetitions (< 2 minutes)")
    parser.add_argument("--json", action="store_true", help="print one JSON object keyed by task and figure")
    parser.add_argument("--tasks", default=",".join(tasks.names()))
    args = parser.parse_args()
    reps, cap, raw_steps, batches = (3, 200, 3000, 2) if args.quick else (5, 1000, 20000, 2)
    cores = default_workers()
    backend, threads = ProcessBackend(cores), ThreadBackend(cores)
    results: dict[str, object] = {"cores": cores, "episode_cap": cap, "repetitions": reps}
    with mp.get_context("spawn").Pool(cores) as pool:
        warm_up(args.tasks.split(","), backend, pool)
        for name in args.tasks.split(","):
            results[name] = bench_task(name, reps, cap, raw_steps, batches, backend, threads, pool)
    backend.close()
    threads.close()
    for name in args.tasks.split(","):
        r = results[name]
        r.update(worker_footprint(name, cap, cores))
        pinned, free = optimizer_step_s(name, 2 * reps, True), optimizer_step_s(name, 2 * reps, False)
        r.update(
            optimizer_s=pinned,
            optimizer_share=pinned / (pinned + r["generation_s_morphgen"]),
            optimizer_pinned_over_free=pinned / free,
        )
    if args.json:
        print(json.dumps(results, indent=2))
        return
    print(f"cores: {cores}   episode cap: {cap} steps   median of {reps} repetitions")
    header = (
        f"{'task':9} {'(a) raw/s':>10} {'(b) batched/s':>14} {'b/a':>6} {'floor/a':>8} {'b/floor':>8} "
        f"{'(c) procs/s':>12} {'c/b':>6} {'thr/b':>6} "
        f"{'(d) naive s':>12} {'ours s':>8} {'speedup':>8} {'(e) MB':>7} {'start s':>8} "
        f"{'(f) opt s':>9} {'share':>6} {'pinned/free':>11}"
    )
    print(header)
    nan = float("nan")
    for name in args.tasks.split(","):
        r = results[name]
        print(
            f"{name:9} {r['raw_steps_per_s']:>10,.0f} {r['batched_steps_per_s']:>14,.0f} "
            f"{r['batched_over_raw']:>6.2f} {r['floor_over_raw']:>8.2f} {r.get('batched_over_floor', nan):>8.2f} "
            f"{r['parallel_steps_per_s']:>12,.0f} "
            f"{r['parallel_over_batched']:>6.2f} {r['threads_over_batched']:>6.2f} "
            f"{r['generation_s_naive']:>12.2f} {r['generation_s_morphgen']:>8.2f} "
            f"{r['generation_speedup_vs_naive']:>7.2f}x {r['worker_rss_mb']:>7.0f} {r['worker_start_s']:>8.2f} "
            f"{r['optimizer_s']:>9.3f} {r['optimizer_share']:>6.1%} {r['optimizer_pinned_over_free']:>11.2f}"
        )
    for name in args.tasks.split(","):
        r = results[name]
        if "physics_share" in r:
            shares = ", ".join(
                f"{key.removesuffix('_share')} {r[key]:.1%}"
                for key in r
                if key.endswith("_share") and key != "optimizer_share"
            )
            print(
                f"{name}: a batched step's time: {shares}; the floor replayed to the same bits: "
                f"{bool(r['floor_same_bits'])}"
            )


if __name__ == "__main__":
    main()

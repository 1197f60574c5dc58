"""Run-level parallelism: a small grid on every core against the same runs one at a time on one core,
and against the same runs in lock-step (``experiment run --lockstep``: one process, every run's
episodes of a generation in one batch over every core).

All three do exactly the same runs (same seeds, same episodes, the same files), so the ratios of
env-steps/s are the speed-ups. Target: >= 1.9 on 2 cores for runs side by side. The three are
interleaved ``--repeats`` times and every measurement is printed (the machines are noisy).

    python benchmarks/experiment_throughput.py [--quick] [--json] [--task walker2d] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from morphgen import experiment
from morphgen.rollout.backends import default_workers


def grid(task: str, generations: int, max_steps: int, seeds: int) -> experiment.Spec:
    return experiment.spec_from_dict(
        {
            "name": "throughput",
            "tasks": [task],
            "seeds": seeds,
            "run": {"generations": generations, "rollout": {"max_steps": max_steps}},
            "variants": {"random": {"schedule": "random"}, "beta": {"schedule": "beta"}},
        }
    )


def steps_per_s(spec: experiment.Spec, jobs: int, lockstep: bool = False) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        experiment.run_experiment(spec, Path(tmp) / "exp", jobs=jobs, progress=False, lockstep=lockstep)
        elapsed = time.perf_counter() - start
        steps = sum(
            pd.read_csv(Path(tmp) / "exp" / run.rel / "generations.csv")["env_steps"].sum() for run in spec.runs()
        )
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a smaller grid (about a minute)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--task", default="bipedal")
    parser.add_argument("--repeats", type=int, default=1, help="interleaved measurements of each placement")
    args = parser.parse_args()
    generations, max_steps, seeds = (6, 100, 2) if args.quick else (20, 200, 3)
    spec = grid(args.task, generations, max_steps, seeds)
    cores = default_workers()
    placements = {
        "one_at_a_time": {"jobs": 1},
        "all_cores": {"jobs": cores},
        "lockstep": {"jobs": cores, "lockstep": True},
    }
    measured: dict[str, list[float]] = {name: [] for name in placements}
    for _ in range(args.repeats):
        for name, kwargs in placements.items():
            measured[name].append(steps_per_s(spec, **kwargs))
    median = {name: float(np.median(values)) for name, values in measured.items()}
    result = {
        "task": args.task,
        "cores": cores,
        "runs": len(spec.runs()),
        **{f"{name}_steps_per_s": values for name, values in measured.items()},
        "ratio": median["all_cores"] / median["one_at_a_time"],
        "lockstep_over_all_cores": median["lockstep"] / median["all_cores"],
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{len(spec.runs())} {args.task} runs x {generations} generations, episodes of at most {max_steps} steps")
    for name, values in measured.items():
        print(f"{name:>14}: " + ", ".join(f"{v:,.0f}" for v in values) + " env-steps/s")
    print(
        f"all cores / one at a time {result['ratio']:.2f}; "
        f"lock-step / all cores {result['lockstep_over_all_cores']:.2f}"
    )


if __name__ == "__main__":
    main()

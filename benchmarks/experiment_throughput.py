"""Run-level parallelism: a small grid on every core against the same runs one at a time on one core.

Both do exactly the same runs (same seeds, same episodes), so the ratio of env-steps/s is the
speed-up an experiment gets from running runs side by side. Target: >= 1.9 on 2 cores.

    python benchmarks/experiment_throughput.py [--quick] [--json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import pandas as pd

from morphgen import experiment
from morphgen.rollout.backends import default_workers


def grid(generations: int, max_steps: int, seeds: int) -> experiment.Spec:
    return experiment.spec_from_dict(
        {
            "name": "throughput",
            "tasks": ["bipedal"],
            "seeds": seeds,
            "run": {"generations": generations, "rollout": {"max_steps": max_steps}},
            "variants": {"random": {"schedule": "random"}, "beta": {"schedule": "beta"}},
        }
    )


def steps_per_s(spec: experiment.Spec, jobs: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        experiment.run_experiment(spec, Path(tmp) / "exp", jobs=jobs, progress=False)
        elapsed = time.perf_counter() - start
        steps = sum(
            pd.read_csv(Path(tmp) / "exp" / run.rel / "generations.csv")["env_steps"].sum() for run in spec.runs()
        )
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="a smaller grid (about a minute)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    generations, max_steps, seeds = (6, 100, 2) if args.quick else (20, 200, 3)
    spec = grid(generations, max_steps, seeds)
    cores = default_workers()
    one = steps_per_s(spec, jobs=1)
    every = steps_per_s(spec, jobs=cores)
    result = {
        "cores": cores,
        "runs": len(spec.runs()),
        "one_at_a_time_steps_per_s": one,
        "all_cores_steps_per_s": every,
        "ratio": every / one,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{len(spec.runs())} bipedal runs x {generations} generations, episodes of at most {max_steps} steps")
    print(f"one at a time, one core: {one:,.0f} env-steps/s")
    print(f"{cores} at a time, {cores} cores: {every:,.0f} env-steps/s   ratio {every / one:.2f}")


if __name__ == "__main__":
    main()

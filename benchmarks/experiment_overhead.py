"""What watching and starting a paper-sized grid costs the experiment's own process.

Builds a synthetic grid the size of a paper study in a temporary directory: 180 finished runs of
bandit-width rows (60 bipedal of 3,000 generations, 60 walker2d and 60 ant of 5,000; each run
directory is a real one-generation run with its table grown to full length) and one run left to
train, then times:

- ``runs``, ``table_bytes``: the grid's runs and the size of their tables;
- ``refresh_s``: one progress refresh of ``experiment run`` (median of 20), as it runs every second;
- ``first_refresh_s``: a refresh that still has every run to read (their tables' ends);
- ``status_s``: ``experiment status``;
- ``start_s``: from ``experiment run`` to its first run started (the checks of every run directory).

Targets: refresh <= 20 ms, status <= 2 s.

    python benchmarks/experiment_overhead.py [--json]
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from unittest import mock

from tqdm import tqdm

import morphgen
from morphgen import experiment
from morphgen.experiment import launch
from morphgen.experiment.runs import lengths_of, run_state

SPEC = {
    "name": "overhead",
    "tasks": ["bipedal", "walker2d", "ant"],
    "seeds": 30,
    "run": {"optimizer": {"popsize": 4}, "rollout": {"max_steps": 10}},
    "variants": {
        "bandit": {"schedule": "bandit"},
        "bandit-authors": {"schedule": {"name": "bandit", "reward_rule": "authors"}},
    },
}


def _rows(template: Path, generations: int, rng: random.Random) -> str:
    """``generations`` rows shaped like the template run's first row, with full-precision numbers."""
    lines = (template / "generations.csv").read_text().splitlines()
    header, first = lines[0], lines[1].split(",")
    suffixes = []
    for _ in range(64):
        fields = []
        for value in first[1:]:
            try:
                float(value)
                fields.append(value if value.isdigit() else repr(rng.uniform(-300.0, 300.0)))
            except ValueError:
                fields.append(value)
        suffixes.append(",".join(fields))
    return header + "\n" + "".join(f"{g},{suffixes[g % 64]}\n" for g in range(generations))


def build(root: Path) -> tuple[Path, experiment.Spec]:
    """The synthetic grid in ``root / "exp"``: every run finished but the last one, not started."""
    spec = experiment.spec_from_dict(SPEC)
    exp = root / "exp"
    lengths = lengths_of(spec)
    rng = random.Random(0)
    pending = spec.runs()[-1]
    for task in spec.tasks:
        for label in spec.variants:
            first = spec.run_of(task, label, spec.seeds[0])
            template = root / "templates" / task / label
            data = {**first.config, "generations": 1, "rollout": {**first.config["rollout"], "backend": "serial"}}
            morphgen.train(data, out=template, progress=False)
            length = lengths[first.rel]
            table = _rows(template, length, rng)
            for seed in spec.seeds:
                run = spec.run_of(task, label, seed)
                if run == pending:
                    continue
                path = exp / run.rel
                shutil.copytree(template, path)
                config = json.loads((path / "config.json").read_text())
                config.update(seed=seed, generations=length)
                (path / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")
                (path / "generations.csv").write_text(table)
                manifest = json.loads((path / "checkpoint.json").read_text())
                (path / "checkpoint.json").write_text(json.dumps({**manifest, "generation": length}))
    launch._open(exp, spec)
    return exp, spec


def _refresh_s(exp: Path, spec: experiment.Spec) -> tuple[float, float]:
    lengths = lengths_of(spec)
    bar = tqdm(total=sum(lengths.values()), disable=True)
    start = time.perf_counter()
    cold = launch.Watch(exp, lengths, set())
    cold.show(bar, announce=False)
    first = time.perf_counter() - start
    finished = {rel for rel, length in lengths.items() if run_state(exp / rel, length)[0] == "done"}
    watch = launch.Watch(exp, lengths, finished)
    times = []
    for _ in range(20):
        start = time.perf_counter()
        watch.show(bar, announce=False)
        times.append(time.perf_counter() - start)
    return statistics.median(times), first


class _Started(Exception):
    pass


def _start_s(exp: Path, spec: experiment.Spec) -> float:
    def first_run(*_args, **_kwargs):
        raise _Started

    start = time.perf_counter()
    with mock.patch.object(launch, "_train_locally", first_run):
        try:
            experiment.run_experiment(spec, exp, jobs=1, progress=False)
        except _Started:
            return time.perf_counter() - start
    raise RuntimeError("the grid had no run left to train")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        exp, spec = build(Path(tmp))
        tables = list(exp.glob("runs/*/*/seed-*/generations.csv"))
        refresh, first = _refresh_s(exp, spec)
        start = time.perf_counter()
        experiment.status(exp)
        status = time.perf_counter() - start
        result = {
            "runs": len(spec.runs()),
            "table_bytes": sum(t.stat().st_size for t in tables),
            "refresh_s": refresh,
            "first_refresh_s": first,
            "status_s": status,
            "start_s": _start_s(exp, spec),
        }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for key, value in result.items():
            print(f"{key:16} {value:.3g}" if isinstance(value, float) else f"{key:16} {value:,}")


if __name__ == "__main__":
    main()

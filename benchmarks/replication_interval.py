"""How often the report's replication interval holds an independent replication's median.

For each number of runs n, draws n runs ("ours") and an independent replication of 30 runs from
the same distribution, builds ``stats.median_interval(ours, 30)`` (95%) and counts how often it
holds the replication's median, in seeded simulations of three shapes of scores: normal, lognormal
and bimodal (half the runs learned, half failed: two normal modes five standard deviations apart,
the common case in this field). The figures printed are ``analysis.paper.REPLICATION_COVERAGE``,
which the report quotes beside each interval below 30 runs, per shape (the bimodal one where the
observed scores look bimodal: the interval is liberal there, 0.7-0.9).

Then, per shape, how often the report's shape check (``paper.shape_of``) calls the runs bimodal:
on bimodal scores its hit rate (``analysis.paper.BIMODAL_FOUND``), on the others its false alarms
(``paper.SHAPE_FALSE_ALARM`` by design); and how often the interval held the replication's median in
the bimodal cells the check let through as normal (the coverage a reader of a "normal" row at that
size risks, if the runs were in fact a mix of learned and failed ones).

    python benchmarks/replication_interval.py [--trials 2000] [--resamples 2000] [--shape-check]
"""

from __future__ import annotations

import argparse

import numpy as np

from morphgen.analysis import paper
from morphgen.analysis import stats as st

DISTRIBUTIONS = {
    "normal": lambda rng, k: rng.normal(0.0, 1.0, k),
    "lognormal": lambda rng, k: rng.lognormal(0.0, 1.0, k),
    "bimodal": lambda rng, k: rng.normal(0.0, 1.0, k) + 5.0 * rng.integers(0, 2, k),
}


def coverage(n: int, draw, trials: int, resamples: int, seed: int, replication: int = 30) -> float:
    """The share of ``trials`` seeded simulations in which the interval from ``n`` runs held the median
    of an independent ``replication``-run sample."""
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(trials):
        ours, theirs = draw(rng, n), draw(rng, replication)
        lo, hi = st.median_interval(ours, replication, seed=int(rng.integers(1 << 31)), resamples=resamples)
        hits += lo <= np.median(theirs) <= hi
    return hits / trials


def shape_check(n: int, draw, trials: int, resamples: int, seed: int, replication: int = 30) -> tuple[float, float]:
    """Over ``trials`` seeded cells of ``n`` runs: the share ``shape_of`` calls bimodal, and the
    interval's coverage of an independent replication's median in the cells it calls normal."""
    rng = np.random.default_rng([seed, 1])
    found, held, normal = 0, 0, 0
    for _ in range(trials):
        ours, theirs = draw(rng, n), draw(rng, replication)
        if paper.shape_of(ours) == "bimodal":
            found += 1
            continue
        lo, hi = st.median_interval(ours, replication, seed=int(rng.integers(1 << 31)), resamples=resamples)
        normal += 1
        held += lo <= np.median(theirs) <= hi
    return found / trials, held / normal if normal else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=2000)
    parser.add_argument("--resamples", type=int, default=2000)
    parser.add_argument("--runs", type=int, nargs="*", default=list(range(st.MIN_RUNS_FOR_INTERVAL, 31)))
    parser.add_argument("--shapes", nargs="*", default=list(DISTRIBUTIONS), choices=list(DISTRIBUTIONS))
    parser.add_argument("--shape-check", action="store_true", help="the shape check's rates instead of coverage")
    args = parser.parse_args()
    if args.shape_check:
        print("runs  " + "  ".join(f"{name + ' found':>15}  {'held if normal':>14}" for name in args.shapes))
        for n in args.runs:
            cells = [shape_check(n, DISTRIBUTIONS[name], args.trials, args.resamples, seed=n) for name in args.shapes]
            print(f"{n:>4}  " + "  ".join(f"{f:>15.3f}  {c:>14.3f}" for f, c in cells), flush=True)
        return
    print("runs  " + "  ".join(f"{name:>9}" for name in args.shapes))
    for n in args.runs:
        covered = [coverage(n, DISTRIBUTIONS[name], args.trials, args.resamples, seed=n) for name in args.shapes]
        print(f"{n:>4}  " + "  ".join(f"{c:>9.3f}" for c in covered), flush=True)


if __name__ == "__main__":
    main()

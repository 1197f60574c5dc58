"""How long an experiment's run processes take to be ready to train: spawned, against forked from
the fork server that ``experiment run`` uses (``experiment/launch.py``, ``_run_processes``).

Each round starts a pool of ``--jobs`` run processes as the launcher does and waits until every one
of them has the training stack imported; spawned and forked rounds alternate (the machines are
noisy). A fork server starts once per process, so its first round (``cold``: the server's own
imports) is told apart from the later ones (``warm``: a second grid in the same process, or a
pool refilled after a run process ended). Prints seconds per round and the ratios.

    python benchmarks/run_process_start.py [--jobs 2] [--rounds 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from morphgen.experiment import launch


def _ready() -> int:
    """What a run process needs before its first generation (already there when forked from the server)."""
    import morphgen.evolution.training  # noqa: F401

    return 0


def _round(ctx: mp.context.BaseContext, jobs: int) -> float:
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=launch._run_process) as pool:
        for future in [pool.submit(_ready) for _ in range(jobs)]:
            future.result()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    spawn, forked = mp.get_context("spawn"), launch._run_processes()
    spawned, from_server = [], []
    for _ in range(args.rounds):
        spawned.append(_round(spawn, args.jobs))
        from_server.append(_round(forked, args.jobs))
    cold, warm = from_server[0], statistics.median(from_server[1:]) if args.rounds > 1 else float("nan")
    out = {
        "jobs": args.jobs,
        "start_method": forked.get_start_method(),
        "spawned_s": spawned,
        "from_server_s": from_server,
        "spawned_over_cold": statistics.median(spawned) / cold,
        "spawned_over_warm": statistics.median(spawned) / warm,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"{args.jobs} run processes, {args.rounds} rounds each, alternating")
    print("spawned (s):         " + "  ".join(f"{s:.2f}" for s in spawned))
    print(f"{out['start_method']} (s):      " + "  ".join(f"{s:.2f}" for s in from_server))
    print(f"spawned_over_cold  {out['spawned_over_cold']:.2f}   (the first grid of a process)")
    print(f"spawned_over_warm  {out['spawned_over_warm']:.2f}   (every later pool of the same process)")


if __name__ == "__main__":
    main()

"""Launching a grid: check it all first, then train every unfinished run on local cores or a Ray cluster."""

from __future__ import annotations

import contextlib
import copy
import ctypes
import multiprocessing as mp
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from types import FrameType
from typing import Any

import pandas as pd
from tqdm import tqdm

from morphgen import config as cfgmod
from morphgen import tracking
from morphgen.core import registry
from morphgen.core.stopping import raise_outside_finalisers, stop_on_signals
from morphgen.errors import ConfigError, RunDirError, Stopped
from morphgen.experiment import tracked
from morphgen.experiment.runs import check_run_matches, lengths_of, run_state
from morphgen.experiment.score import score_experiment
from morphgen.experiment.spec import Spec, stored_spec
from morphgen.rollout import backends
from morphgen.store import (
    BODIES,
    BODY,
    CHECKPOINT,
    CONFIG,
    REPORT,
    RUNS,
    SCORES,
    SCORES_LOCK,
    SPEC,
    body_home,
    is_temporary,
    keep_files,
    kept_body,
    read_scores,
    scores_lock,
    write_scores,
    write_spec,
)
from morphgen.store.lock import alive
from morphgen.store.scores_file import is_unchecked

Todo = dict[str, tuple[cfgmod.RunConfig, tracking.Tracked | None]]
"""The runs to train: their resolved configs and how each is tracked, by relative path."""

# What an experiment directory holds beside its spec: a directory holding only these lost its spec.
_EXPERIMENT_ENTRIES = (RUNS, SCORES, SCORES_LOCK, REPORT, BODY)


def plan(spec: Spec, out: str | Path) -> Spec:
    """The spec running ``spec`` in ``out`` would store: ``spec`` itself, or the one stored there grown
    by it. Checks what the run would check (a spec that only extends the stored one, run directories
    holding the runs the spec asks for) and writes nothing."""
    exp = Path(out)
    if exp.exists() and not exp.is_dir():
        raise RunDirError(f"--out {exp} is a file, not an experiment directory")
    spec = copy.deepcopy(spec)
    if (exp / SPEC).exists():
        old = stored_spec(exp)
        if old.name != spec.name:
            raise ConfigError(f"{exp} holds the experiment {old.name!r}, not {spec.name!r}; use another --out")
        changed = [
            *_changes("run", old.run, spec.run),
            *_changes("scoring", old.scoring, spec.scoring),
            *_changes("engines", old.engines, spec.engines),
            *(
                c
                for k, v in old.variants.items()
                if k in spec.variants
                for c in _changes(f"variants.{k}", v, spec.variants[k])
            ),
        ]
        if changed:
            raise ConfigError(
                f"{exp} holds an experiment whose {changed[0]}; a spec may grow (tasks, seeds, variants) but not "
                "change: use another --out"
            )
        # a task whose body file changed since is refused before this: the registry holds the stored body
        spec.bodies = {**spec.bodies, **old.bodies}
        spec.tasks = [*old.tasks, *[t for t in spec.tasks if t not in old.tasks]]
        spec.seeds = [*old.seeds, *[s for s in spec.seeds if s not in old.seeds]]
        spec.variants = {**old.variants, **{k: v for k, v in spec.variants.items() if k not in old.variants}}
    elif exp.exists() and any(p.name not in _EXPERIMENT_ENTRIES and not is_temporary(p) for p in exp.iterdir()):
        raise RunDirError(f"{exp} exists and is not an experiment directory (no {SPEC})")
    for r in spec.runs():
        check_run_matches(exp / r.rel, r, r.plan)
    return spec


def _changes(where: str, stored: dict[str, Any], asked: dict[str, Any]) -> list[str]:
    """Each setting under ``where`` whose value the spec asks to change, as "``key`` is ... (the spec
    asks for ...)"."""
    a, b = cfgmod.flatten(stored), cfgmod.flatten(asked)
    differ = sorted(key for key in a.keys() | b.keys() if a.get(key) != b.get(key))
    # an empty table on one side ("space.foot" = {}) is no change beside the keys set under it on the other
    differ = [key for key in differ if not any(other.startswith(f"{key}.") for other in differ)]
    out = []
    for key in differ:
        if key not in a:
            out.append(f"{where}.{key} is not set in the stored experiment (the spec sets {b[key]!r})")
        elif key not in b:
            out.append(f"{where}.{key} is {a[key]!r} in the stored experiment (the spec leaves it out)")
        else:
            out.append(f"{where}.{key} is {a[key]!r} (the spec asks for {b[key]!r})")
    return out


def _open(exp: Path, spec: Spec) -> Spec:
    """``plan``, then store the planned spec in ``exp`` (created if need be)."""
    spec = plan(spec, exp)
    exp.mkdir(parents=True, exist_ok=True)
    if (exp / SCORES).exists() and is_unchecked(exp / SCORES):
        with scores_lock(exp):  # a checked spec means checked rows: give an old file its checks first
            write_scores(exp / SCORES, read_scores(exp / SCORES))
    data = spec.to_dict()
    if spec.bodies:
        from morphgen.tasks import body_file

        for task, body in spec.bodies.items():
            keep_files(exp / body_home(task), body_file.files_of(body["file"]))
            data[BODIES][task] = kept_body(body, body_home(task))
    write_spec(exp, data)
    return spec


PRELOADED = ("morphgen.evolution.training",)
"""What a run process needs, imported once by the fork server that the run processes are forked from."""


def _run_processes() -> mp.context.BaseContext:
    """Where run processes come from: forked from one server that imported ``PRELOADED`` once (a run
    process then starts at once instead of spending seconds in evotorch's imports, and shares their
    memory), or spawned where there is no fork server. Each run still takes the experiment process's
    environment as it is when the run is handed out (``_train_one``)."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(PRELOADED))
    return ctx


ORPHAN_GRACE_S = 60.0
"""How long a run process whose experiment process died waits for its run to stop at a safe point
before it ends outright."""
_TRAINING = threading.Event()
"""Set in a run process while it trains a run (``_train_one``)."""


def _run_process(experiment: int) -> None:
    """In a run process: stop when the experiment's process ``experiment`` ends, however it ends
    (``_end_with``), leave Ctrl-C to the experiment's process (its own process group), which stops
    each run once, and end on SIGTERM between runs too as Python ends, releasing what it holds."""
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: a spawned one's parent
    os.setpgrp()
    signal.signal(signal.SIGTERM, _exit)
    threading.Thread(target=_end_with, args=(experiment,), name="morphgen-experiment-watch", daemon=True).start()


def _end_with(pid: int) -> None:
    """Wait for the process ``pid`` to end, then stop this run process as SIGTERM does (the run
    checkpoints nothing more and leaves its directory resumable), ending it outright after
    ``ORPHAN_GRACE_S``. A process forked from the fork server needs this: the server lives while any
    of its processes holds its pipe, so an experiment killed outright left them training on."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        fd = None
    except (AttributeError, OSError):  # no pidfd here: ask every second
        while alive(pid):
            time.sleep(1.0)
        fd = None
    if fd is not None:
        select.select([fd], [], [])
    os.kill(os.getpid(), signal.SIGTERM)
    waited = 0.0
    while _TRAINING.is_set() and waited < ORPHAN_GRACE_S:  # the run stopping: released its lock, closed its workers
        time.sleep(0.1)
        waited += 0.1
    os._exit(128 + signal.SIGTERM)


def _exit(signum: int, frame: FrameType | None) -> None:
    # Killed outright, a process leaves its named semaphores (tqdm's lock, a queue's) to the
    # resource tracker, which then warns on the experiment's stderr.
    raise_outside_finalisers(SystemExit(128 + signum), signum, frame)


def _train_one(
    exp: str,
    rel: str,
    config: cfgmod.RunConfig,
    placement: dict[str, Any],
    plugins: dict[str, dict[str, str]],
    accept_kernel_change: bool,
    track: tracking.Tracked | None = None,
    environment: dict[str, str] | None = None,
) -> str:
    """Train (or resume) the run ``rel`` of the grid to the full length of its resolved ``config``
    (checked by the launcher: a new run starts from it as it is); returns ``rel``.

    ``plugins``: the schedules, tasks, backends and trackers the experiment's process registered, by
    entry point; ``track``: how the run is tracked live, if it is; ``environment``: the experiment
    process's environment as the run was handed out, which a process forked from the fork server
    takes (it was forked with the server's, as it was when the server started; multiprocessing
    hands over ``sys.path`` and the working directory itself).
    """
    from morphgen.evolution.training import resume_run, start_run

    if environment is not None:
        os.environ.clear()
        os.environ.update(environment)
    registry.adopt(plugins)
    path = Path(exp) / rel
    _TRAINING.set()
    try:
        if (path / CHECKPOINT).exists():
            resume_run(
                path,
                placement=placement,
                generations=config.generations,
                accept_kernel_change=accept_kernel_change,
                progress=False,
                track=track,
            )
        else:
            start_run(
                cfgmod.derived(config, placement=placement),
                path,
                force=(path / CONFIG).exists(),
                progress=False,
                track=track,
            )
    finally:
        _TRAINING.clear()
    return rel


def run_experiment(
    spec: Spec,
    out: str | Path,
    *,
    jobs: int | None = None,
    backend: str = "processes",
    ray_address: str | None = None,
    progress: bool = True,
    accept_kernel_change: bool = False,
    track: Any = None,
    lockstep: bool = False,
) -> pd.DataFrame:
    """Train every unfinished run of ``spec`` in ``out``, then score every unscored one; returns the scores.

    ``lockstep``: train the runs together in this process, every run's episodes of a generation in
    one batch on ``backend`` over ``jobs`` workers (``evolution.lockstep``): the same files as
    runs trained one per core, in larger batches.
    ``accept_kernel_change``: runs computed under other kernels than this machine's continue and
    are scored here, recording it (``train``, ``score_experiment``). ``track``: "mlflow",
    "tensorboard" or a ``[tracking]`` table (else the spec's own), to watch every run live and log
    its final scores there (``morphgen.tracking``)."""
    exp = Path(out)
    track_with = tracking.settings(track, "track") or spec.tracking
    backends.check(backend, None, ray_address)  # what scoring will need, before the first run
    if backend == "ray" and ray_address not in (None, "auto"):
        from morphgen.rollout.backends.ray_cluster import check_reachable

        check_reachable(ray_address)
    spec = _open(exp, spec)
    lengths = lengths_of(spec)
    states = {rel: run_state(exp / rel, length)[0] for rel, length in lengths.items()}
    todo = {
        r.rel: (r.plan, tracked.of_run(track_with, spec, r) if track_with else None)
        for r in spec.runs()
        if states[r.rel] != "done"
    }
    terminal = progress and sys.stderr.isatty()
    bar = tqdm(
        total=sum(lengths.values()), disable=not terminal, unit="gen", dynamic_ncols=True, desc=f"{spec.name}: runs"
    )
    watch = Watch(exp, lengths, {rel for rel, state in states.items() if state == "done"})
    announce = progress and not terminal
    tick = lambda: watch.show(bar, announce)  # noqa: E731
    try:
        with stop_on_signals():
            with bar:
                if lockstep:
                    _train_lockstep(exp, todo, backend, jobs, ray_address, tick, accept_kernel_change)
                elif backend == "ray":
                    _train_on_ray(exp, todo, ray_address, tick, accept_kernel_change)
                else:
                    cores = jobs or backends.default_workers()
                    _train_locally(exp, todo, cores, tick, accept_kernel_change)
                tick()
            scores = score_experiment(  # on every core
                exp,
                backend=backend,
                ray_address=ray_address,
                progress=progress,
                accept_kernel_change=accept_kernel_change,
            )
            if track_with is not None:
                tracked.record_scores(exp, spec, track_with, scores)
            return scores
    except Stopped as exc:
        watch.refresh()
        raise Stopped(
            f"stopped with {len(watch.finished)} of {len(lengths)} runs trained; run the same command again to "
            "continue (finished runs and scores are kept, the others resume from their checkpoints)",
            exc.signal,
        ) from None


class Watch:
    """A grid's progress as its run directories show it. A finished run is read once; each refresh
    reads only the unfinished runs' newest rows, so watching costs the same whatever the tables' length."""

    def __init__(self, exp: Path, lengths: dict[str, int], finished: set[str]):
        self.exp, self.lengths = exp, lengths
        self.finished = set(finished)
        self.done = {rel: 0 for rel in lengths if rel not in self.finished}
        """Generations done of each unfinished run."""

    def refresh(self) -> list[str]:
        """Read the unfinished runs again; returns the runs that finished since the last refresh."""
        now = []
        for rel in list(self.done):
            state, self.done[rel] = run_state(self.exp / rel, self.lengths[rel])
            if state == "done":
                now.append(rel)
                self.finished.add(rel)
                del self.done[rel]
        return now

    def generations(self) -> int:
        return sum(self.lengths[rel] for rel in self.finished) + sum(self.done.values())

    def show(self, bar: tqdm, announce: bool) -> None:
        """Refresh, then show the generations done and runs finished on ``bar``; with ``announce`` (no
        terminal), one line per run that finished."""
        for rel in self.refresh():
            if announce:
                print(
                    f"{self.exp.name}: {rel} done ({len(self.finished)}/{len(self.lengths)} runs)",
                    file=sys.stderr,
                    flush=True,
                )
        bar.n = min(self.generations(), bar.total)
        bar.set_postfix_str(f"{len(self.finished)}/{len(self.lengths)} runs done")
        bar.refresh()


def _train_lockstep(
    exp: Path,
    todo: Todo,
    backend: str,
    jobs: int | None,
    address: str | None,
    tick: Callable[[], None],
    accept: bool,
) -> None:
    """Every run of ``todo`` in lock-step in this process, their episodes on ``backend`` with ``jobs``
    workers (default: every core), which each run records as its placement."""
    from morphgen.evolution import lockstep, training

    if not todo:
        return
    placement = {"backend": backend, "workers": jobs or backends.default_workers(), "ray_address": address}
    prepared, tracks = [], []
    for rel, (config, track) in todo.items():
        path = exp / rel
        if (path / CHECKPOINT).exists():
            prepared.append(
                training.prepare_resume(
                    path, placement=placement, generations=config.generations, accept_kernel_change=accept
                )
            )
        else:
            planned = cfgmod.derived(config, placement=placement)
            prepared.append(training.prepare_new(planned, path, force=(path / CONFIG).exists()))
        tracks.append(track)
    engine = backends.start_checked(backend, placement["workers"], address)
    finished = False
    try:
        lockstep.train_together(prepared, engine, tracks=tracks, tick=tick)
        finished = True
    finally:
        engine.close(abort=not finished)


def _train_locally(exp: Path, todo: Todo, jobs: int, tick: Callable[[], None], accept: bool) -> None:
    """Up to ``jobs`` runs at once (``todo``: their resolved configs and tracking by relative path), one core each;
    the last runs get the idle cores as episode workers."""
    ctx = _run_processes()
    pending = list(todo.items())
    running: dict[Future, str] = {}
    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_run_process, initargs=(os.getpid(),)
    ) as pool:
        try:
            _keep_busy(pool, pending, running, jobs, exp, tick, accept)
        except BaseException:
            # The pool's own run processes only (the caller may have processes of its own); each
            # stops at its next safe point, as `train` does.
            for child in list(pool._processes.values()):
                child.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise


def _keep_busy(
    pool: ProcessPoolExecutor,
    pending: list[tuple[str, tuple[cfgmod.RunConfig, tracking.Tracked | None]]],
    running: dict[Future, str],
    jobs: int,
    exp: Path,
    tick: Callable[[], None],
    accept: bool,
) -> None:
    """Submit runs as cores free up until every run has finished; a run's error ends the grid."""
    while pending or running:
        while pending and len(running) < jobs:
            free = min(jobs, backends.default_workers()) - len(running)  # the cores no run holds
            cores = max(1, free // len(pending))
            placement = {"backend": "serial"} if cores == 1 else {"backend": "processes", "workers": cores}
            rel, (config, track) = pending.pop(0)
            args = (str(exp), rel, config, placement, registry.snapshot(), accept, track, dict(os.environ))
            future = pool.submit(_train_one, *args)
            running[future] = rel
        finished, _ = wait(list(running), timeout=1.0, return_when=FIRST_COMPLETED)
        for future in finished:
            running.pop(future)
            future.result()
        tick()


def _train_on_ray(
    exp: Path,
    todo: Todo,
    address: str | None,
    tick: Callable[[], None],
    accept: bool,
) -> None:
    """Each run as a Ray task of one CPU; a task lost with its worker or node is retried and resumes."""
    import ray

    owns = not ray.is_initialized()
    if owns:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=-1, retry_exceptions=False)(_train_one)
        plugins = registry.snapshot()
        refs = [
            remote.remote(str(exp.resolve()), rel, config, {"backend": "serial"}, plugins, accept, track)
            for rel, (config, track) in todo.items()
        ]
        while refs:
            done, refs = ray.wait(refs, num_returns=len(refs), timeout=1.0)
            ray.get(done)
            tick()
    finally:
        if owns:
            ray.shutdown()

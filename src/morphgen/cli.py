"""The ``morphgen`` command: parse arguments, then call one function per sub-command."""

from __future__ import annotations

import argparse
import errno
import re
import signal
import sys
import tomllib
from pathlib import Path
from typing import Any

from morphgen.core import kernels
from morphgen.core.stopping import stop_on_signals
from morphgen.errors import ConfigError, MorphgenError, Stopped

# The simulators, torch and pandas load inside main (each command imports what it needs), so that a
# Ctrl-C while they load is one line as well.

# flag: dotted config key
_FLAGS = {
    "task": "task",
    "profile": "profile",
    "schedule": "schedule.name",
    "seed": "seed",
    "generations": "generations",
    "popsize": "optimizer.popsize",
    "optimizer": "optimizer.name",
    "backend": "rollout.backend",
    "workers": "rollout.workers",
    "ray_address": "rollout.ray_address",
    "max_steps": "rollout.max_steps",
    "engine": "rollout.engine",
    "checkpoint_every": "checkpoint_every",
}


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _sets(items: list[str]) -> dict[str, Any]:
    """``--set KEY=VALUE`` items as {dotted key: value}, in the order given."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep:
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        out[key.strip()] = _parse_value(text.strip())
    return out


def _train(args: argparse.Namespace) -> int:
    from morphgen import config as cfgmod
    from morphgen import tracking
    from morphgen.evolution import training

    if not args.resume:
        if not args.out:
            raise ConfigError("--out DIR is required (or --resume DIR)")
        if args.accept_kernel_change:
            raise ConfigError("--accept-kernel-change goes with --resume DIR (a new run has no kernels to change)")
        flags = {key: getattr(args, flag) for flag, key in _FLAGS.items() if getattr(args, flag) is not None}
        if args.track:  # the tracker; where and under which group stay the file's and --set's
            flags["tracking.tracker"] = args.track
        sets = cfgmod.Source("command line", _sets(args.set))
        layers = [args.config] if args.config else []
        settings = cfgmod.layered(*layers, cfgmod.Source("command line", flags), sets)
        data, track = tracking.split(settings, "")
        plan = cfgmod.plan(data)
        prepared = training.prepare_new(plan, args.out, force=args.force)
    else:
        allowed = ("generations", "engine", *cfgmod.PLACEMENT)
        given = [f"--{k.replace('_', '-')}" for k in _FLAGS if k not in allowed and getattr(args, k) is not None]
        sets = _sets(args.set)
        device = {"device": sets.pop("rollout.device")} if "rollout.device" in sets else {}
        given += [f"--set {key}" for key in sets if not key.startswith("tracking.")]
        if given or args.config or args.out:
            raise ConfigError(
                "--resume takes only --generations, --backend, --workers, --ray-address, --engine, "
                "--accept-kernel-change, --track, --set rollout.device=... and --set tracking.KEY=VALUE; drop "
                f"{' '.join(given) or '--config/--out'}"
            )
        table = {key.removeprefix("tracking."): value for key, value in sets.items()}
        if args.track:
            table["tracker"] = args.track
        track = tracking.settings(table, "--set tracking") if table else None
        prepared = training.prepare_resume(
            args.resume,
            placement={
                **{key: getattr(args, key) for key in (*cfgmod.PLACEMENT, "engine") if getattr(args, key) is not None},
                **device,
            },
            generations=args.generations,
            accept_kernel_change=args.accept_kernel_change,
        )
    summary = training.run(prepared, progress=not args.quiet, track=track)
    print(summary.line())
    return 0


def _experiment_run(args: argparse.Namespace) -> int:
    from morphgen import experiment, tracking

    if bool(args.spec) == bool(args.preset):
        raise ConfigError("give a SPEC.toml or --preset NAME (one of them)")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be an integer >= 1, got {args.jobs}")
    data, source, base = experiment.spec_data(args.spec, preset=args.preset, run=_sets(args.set))
    spec = experiment.spec_from_dict(data, source, base)
    if args.engine:
        spec, kept = experiment.on_engine(spec, data, args.engine, source, base)
        for line in kept:
            print(f"note: {line}", file=sys.stderr)
    lockstep = args.lockstep or any(r.plan.rollout.engine == "warp" for r in spec.runs())
    watch = spec.tracking
    if args.track:  # the tracker; where and under which group stay the spec's
        watch = tracking.settings({**(watch.to_dict() if watch else {}), "tracker": args.track}, "--track")
    if args.dry_run:
        if args.out:
            spec = experiment.plan(spec, args.out)  # what is stored there, grown by this spec
        runs = spec.runs()
        for run in runs:
            print(f"{run.rel}")
        for line in experiment.describe(spec):
            print(line)
        costs = experiment.measure_costs(spec)
        on_cores = {task: c for task, c in costs.items() if c.engine == "mujoco"}
        on_device = {task: c for task, c in costs.items() if c.engine == "warp"}
        if on_cores:
            hours = sum(c.hours for c in on_cores.values())
            speeds = ", ".join(f"{task} {c.rate:,.0f} steps/s" for task, c in on_cores.items())
            what = f"{len(runs)} runs" if not on_device else f"{', '.join(on_cores)} on the mujoco engine"
            print(f"{what}; ≈ {hours:,.1f} core-hours at most on this machine ({speeds} per core)")
        if on_device:
            hours = sum(c.hours for c in on_device.values())
            device = next(iter(on_device.values())).device
            speeds = ", ".join(f"{task} {c.rate:,.0f} steps/s" for task, c in on_device.items())
            updates = sum(c.optimiser_hours for c in on_device.values())
            print(
                f"{', '.join(on_device)} on the warp engine, in lock-step; ≈ {hours:,.2f} device-hours at most on "
                f"this machine's {device} device ({speeds} at the lock-step's batches; {updates:,.2f} h of it "
                "the optimiser updates on the CPU cores)"
            )
        return 0
    if not args.out:
        raise ConfigError("--out EXP is required (the experiment directory)")
    runs_before, scored_before = _done_in(args.out)
    experiment.run_experiment(
        spec,
        args.out,
        jobs=args.jobs,
        backend=args.backend,
        ray_address=args.ray_address,
        progress=not args.quiet,
        accept_kernel_change=args.accept_kernel_change,
        track=watch,
        lockstep=lockstep,
    )
    from morphgen.store import SCORES

    stored = experiment.stored_spec(args.out)  # it may have grown by this spec
    runs_now, scored_now = _done_in(args.out)
    trained, scored = runs_now - runs_before, scored_now - scored_before
    if trained or scored:
        print(
            f"{_count(trained, 'run')} trained and {_count(scored, 'episode')} scored now ({runs_now} of "
            f"{len(stored.runs())} runs trained, {scored_now:,} episodes in {SCORES}); files in {args.out}"
        )
    else:
        print(
            f"nothing to train or score: all {len(stored.runs())} runs trained and scored already; files in {args.out}"
        )
    args.after_stop = f"the runs and scores are kept; the report is as it was (`morphgen report {args.out}` writes it)"
    from morphgen.analysis import report

    built = report.build(args.out)
    print(f"report: {built}")
    if watch is not None:
        experiment.record_report(Path(args.out), stored, watch, built.parent)
    return 0


def _done_in(exp: str) -> tuple[int, int]:
    """The runs of the experiment in ``exp`` trained to their length and the episodes its scores hold
    (0, 0 where it is new; a damaged scores file counts none, as scoring rescores what it lost)."""
    from morphgen import experiment
    from morphgen.errors import RunDirError
    from morphgen.store import SCORES, SPEC, read_scores

    path = Path(exp)
    if not (path / SPEC).exists():
        return 0, 0
    runs = experiment.load_experiment(path).runs
    try:
        scored = len(read_scores(path / SCORES)) if (path / SCORES).exists() else 0
    except RunDirError:
        scored = 0
    return int((runs["state"] == "done").sum()), scored


def _count(n: int, word: str) -> str:
    """``n`` and ``word``, plural unless there is one: "1 run", "4 runs", "576 episodes"."""
    return f"{n:,} {word}{'' if n == 1 else 's'}"


def _experiment_status(args: argparse.Namespace) -> int:
    from morphgen import experiment

    print(experiment.status(args.exp).to_string(index=False))
    return 0


def _experiment_presets(args: argparse.Namespace) -> int:
    from morphgen import experiment

    for name, about in experiment.presets().items():
        print(f"{name:20} {about}")
    return 0


def _score(args: argparse.Namespace) -> int:
    from morphgen import experiment
    from morphgen.errors import RunDirError
    from morphgen.store import SCORES, read_scores

    if args.command == "evaluate":
        print("morphgen: `evaluate` is now `score` (the old name still works)", file=sys.stderr)
    file = Path(args.target) / SCORES
    try:
        before = len(read_scores(file)) if file.exists() else 0
    except RunDirError:
        before = 0  # a damaged file: scoring rescores what it lost
    scores = experiment.score_experiment(
        args.target,
        backend=args.backend,
        ray_address=args.ray_address,
        progress=not args.quiet,
        accept_kernel_change=args.accept_kernel_change,
    )
    new = len(scores) - before
    if new > 0:
        print(f"{_count(new, 'episode')} scored ({len(scores):,} in {file})")
    else:
        print(f"nothing to score: every finished run is scored already ({len(scores)} episodes in {file})")
    return 0


def _report(args: argparse.Namespace) -> int:
    from morphgen.analysis import report

    print(f"report: {report.build(args.exp, args.out)}")
    return 0


def _render(args: argparse.Namespace) -> int:
    from morphgen import videos

    if args.morphology and args.grid:
        raise ConfigError("give --morphology or --grid, not both")
    morphologies = args.grid
    if args.morphology:
        try:
            morphologies = [[float(v) for v in m.split(",")] for m in args.morphology]
        except ValueError:
            raise ConfigError(f"--morphology takes numbers like 8,34; got {args.morphology!r}") from None
    clip = videos.render(
        args.run,
        morphologies,
        out=args.out,
        generation=args.generation,
        steps=args.steps,
        fps=args.fps,
        episode=args.episode,
    )
    returns = ", ".join(f"{r:.2f}" for r in clip.returns)
    print(f"{len(clip.frames)} frames, returns {returns}; {args.out}")
    return 0


def _export_body(args: argparse.Namespace) -> int:
    from morphgen import tasks
    from morphgen.store import read_config

    if bool(args.task) == bool(args.run):
        raise ConfigError("give --task NAME or --run DIR (one of them): a task, or a run's task, space and [env]")
    if args.of and args.morphology:
        raise ConfigError("give --morphology name=value or --of SET, not both")
    settings = read_config(args.run) if args.run else {"task": args.task}
    task, env = tasks.of_run(settings), settings.get("env", {})  # a simulator that cannot load: one line
    try:
        from morphgen.tasks import export
    except RuntimeError as exc:  # MuJoCo refuses to import (an unusable MUJOCO_GL, say)
        raise ConfigError(f"MuJoCo cannot be loaded here: {exc}") from None
    export.check_out(args.out, one_body=not args.of)
    ground = f"; the ground is the one an episode reset with seed {args.seed} draws (--seed picks another)"
    if args.of:
        index = export.write_set(task, args.of, args.out, env, args.seed)
        drawn = export.on_drawn_ground(task, task.full(task.sets()[args.of]))
        print(
            f"{len(index.read_text().splitlines()) - 1} bodies of the {args.of} set; index {index}"
            + (ground if drawn else "")
        )
        return 0
    values: dict[str, float] = {}
    for item in args.morphology or []:
        name, _, value = item.partition("=")  # no "=": no value, which float refuses
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(f"--morphology takes one name=value, e.g. thigh=0.3; got {item!r}") from None
        if name.strip() in values:
            raise ConfigError(
                f"--morphology gives {name.strip()} twice ({values[name.strip()]:g} and {number:g}); "
                "give each parameter once"
            )
        values[name.strip()] = number
    path = export.write_body(task, values, args.out, env, args.seed)
    print(f"body: {path}" + (ground if export.on_drawn_ground(task, task.morphology(values)) else ""))
    return 0


def _accept_kernel_change(parser: argparse.ArgumentParser, help: str) -> None:
    parser.add_argument(kernels.ACCEPT_FLAG, dest="accept_kernel_change", action="store_true", help=help)


def _backend(parser: argparse.ArgumentParser, what: str, default: str | None = "processes") -> None:
    """``--backend``, the same choices wherever it is taken: the backend registry's names (aliases and
    plugins too, checked by the registry, which says "did you mean")."""
    from morphgen.rollout import backends

    names = ", ".join(backends.names())
    parser.add_argument("--backend", metavar="NAME", default=default, help=f"{what}: {names} (default processes)")


def build_parser() -> argparse.ArgumentParser:
    """The command's parser; its lists of names come from the registries, so they cannot drift."""
    from morphgen import schedules, tasks, tracking
    from morphgen.optimizer import ALGORITHMS
    from morphgen.space.designs import STREAMS

    parser = argparse.ArgumentParser(prog="morphgen", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    tr = sub.add_parser("train", help="evolve one generalist controller (Algorithm 1)")
    tr.add_argument("--task", help=", ".join(tasks.names()) + ", or a body file NAME.toml (default bipedal)")
    tr.add_argument(
        "--profile",
        help=f"{' or '.join(tasks.PROFILES)}: whose bodies, network and validation (default gymnasium)",
    )
    tr.add_argument("--schedule", help=", ".join(schedules.names()))
    tr.add_argument("--seed", type=int)
    tr.add_argument("--generations", type=int, help="default: the paper's for the task")
    tr.add_argument("--popsize", type=int, help="default: 4 + floor(3 ln n)")
    tr.add_argument("--optimizer", help=", ".join(ALGORITHMS) + " (default xnes)")
    _backend(tr, "where episodes run", default=None)  # None: the config's
    tr.add_argument("--workers", type=int, help="default: every core")
    tr.add_argument("--ray-address", dest="ray_address", help="auto or HOST:PORT of a running Ray cluster")
    tr.add_argument("--max-steps", dest="max_steps", type=int, help="episode cap (default 1000)")
    tr.add_argument("--engine", help="mujoco (default) or warp: MuJoCo Warp, a body per world, on the GPU if any")
    tr.add_argument("--checkpoint-every", dest="checkpoint_every", type=int)
    tr.add_argument("--config", help="a TOML file of settings; flags and --set override it")
    tr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="e.g. schedule.gamma=0.02")
    tr.add_argument("--out", help="the run directory to create")
    tr.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its newest checkpoint")
    tr.add_argument("--force", action="store_true", help="replace an existing run directory")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.add_argument("--track", help=f"watch the run live in {' or '.join(tracking.names())} (docs/tracking.md)")
    _accept_kernel_change(tr, "continue a run computed under other math kernels, recording from which generation")
    tr.set_defaults(func=_train, after_disk_full="continue with `morphgen train --resume {run}`")

    ex = sub.add_parser("experiment", help="grids of runs: run, status, presets").add_subparsers(
        dest="action", required=True
    )
    er = ex.add_parser("run", help="train and score every run of a spec (skips what is done)")
    er.add_argument("spec", nargs="?", help="an experiment spec (TOML)")
    er.add_argument("--preset", help="a shipped spec (see `morphgen experiment presets`)")
    er.add_argument("--out", help="the experiment directory")
    er.add_argument("--jobs", type=int, help="runs at once; with --lockstep, episode workers (default: every core)")
    er.add_argument(
        "--engine", help="mujoco or warp: every task the engine serves runs on it (warp implies --lockstep)"
    )
    er.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a [run] setting, e.g. rollout.device=cpu"
    )
    er.add_argument(
        "--lockstep",
        action="store_true",
        help="train the runs together in one process, each generation's episodes of every run in one batch",
    )
    _backend(er, "where runs train (ray: on the cluster; any other: on this machine) and episodes are scored")
    er.add_argument("--ray-address", dest="ray_address", help="auto or HOST:PORT of a running Ray cluster")
    er.add_argument("--dry-run", action="store_true", help="list the runs and estimate the core-hours")
    er.add_argument("--quiet", action="store_true")
    er.add_argument("--track", help=f"watch every run live in {' or '.join(tracking.names())} (docs/tracking.md)")
    _accept_kernel_change(er, "continue and score runs computed under other math kernels, recording it")
    er.set_defaults(func=_experiment_run, after_disk_full="run the same command again: finished runs are kept")
    es = ex.add_parser("status", help="runs done / started / pending / damaged per task and variant")
    es.add_argument("exp")
    es.set_defaults(func=_experiment_status)
    ex.add_parser("presets", help="the shipped specs").set_defaults(func=_experiment_presets)

    sc = sub.add_parser("score", aliases=["evaluate"], help="score final generalists on the training grid and test set")
    sc.add_argument("target", help="an experiment or run directory")
    _backend(sc, "where episodes are scored")
    sc.add_argument("--ray-address", dest="ray_address")
    sc.add_argument("--quiet", action="store_true")
    _accept_kernel_change(sc, "score runs trained under other math kernels, recording it")
    sc.set_defaults(
        func=_score,
        after_disk_full="run `morphgen score` again: finished scores are kept",
        after_stop="finished scores are kept: run `morphgen score` again to score the rest",
    )

    rp = sub.add_parser("report", help="statistics, figures and one HTML report of an experiment")
    rp.add_argument("exp", help="an experiment directory")
    rp.add_argument("--out", help="where to write the report (default EXP/report)")
    rp.set_defaults(
        func=_report,
        after_disk_full="run `morphgen report` again",
        after_stop="the report directory was left as it was",
    )

    rd = sub.add_parser("render", help="a video of a run's generalist on chosen morphologies (GIF or MP4)")
    rd.add_argument("run", help="a run directory")
    rd.add_argument("--generation", type=int, help="the member of G added at this generation (default: the last)")
    rd.add_argument("--morphology", action="append", help="parameter values, e.g. 5,20 (repeat for several)")
    rd.add_argument("--grid", help="corners, train or test: every morphology of that set")
    rd.add_argument("--episode", type=int, help="replay this row of the experiment's scores.csv")
    rd.add_argument("--steps", type=int, help="at most this many steps (default: the run's episode cap)")
    rd.add_argument("--fps", type=int, default=30)
    rd.add_argument("--out", required=True, help="FILE.gif or FILE.mp4")
    rd.set_defaults(func=_render, after_disk_full="render again", after_stop="no video was written")

    eb = sub.add_parser("export-body", help="a body (or a whole set of them) as an MJCF file MuJoCo loads")
    eb.add_argument(
        "--task", help="a task whose bodies are MuJoCo models, or a body file (its default space and settings)"
    )
    eb.add_argument("--run", help="a run directory: its task, space and [env] settings")
    eb.add_argument("--morphology", action="append", help="one parameter, name=value (repeat; the rest: defaults)")
    eb.add_argument("--of", choices=STREAMS, help="every body of this set of the space: one file each, and an index")
    eb.add_argument(
        "--out", required=True, help="a new FILE.xml, or with --of a new or empty folder (or an earlier set's)"
    )
    eb.add_argument(
        "--seed", type=int, default=0, help="rough or hilly ground: the reset seed whose draw of it is written (0)"
    )
    eb.set_defaults(func=_export_body, after_disk_full="export again", after_stop="files already written are whole")
    return parser


_VALUES = re.compile(r"-?[0-9.]+(,-?[0-9.]+)*")


def _join_values(argv: list[str]) -> list[str]:
    """``--morphology -5,34`` as ``--morphology=-5,34``, which argparse would take for an option."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] == "--morphology" and token.startswith("-") and _VALUES.fullmatch(token):
            out[-1] = f"--morphology={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the command; morphgen's own errors, OS errors (disk full, permissions) and a stop (Ctrl-C,
    SIGTERM) at any point of it are one line."""
    args = argparse.Namespace()
    try:
        with stop_on_signals():
            args = build_parser().parse_args(_join_values(sys.argv[1:] if argv is None else list(argv)))
            return args.func(args)
    except Stopped as exc:
        after = getattr(args, "after_stop", "nothing was changed")
        print(f"morphgen: {exc}" if str(exc) != "stopped" else f"morphgen: stopped; {after}", file=sys.stderr)
        return 128 + exc.signal
    except MorphgenError as exc:
        print(f"morphgen: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        run = getattr(args, "resume", None) or getattr(args, "out", None)
        after = getattr(args, "after_disk_full", "run it again").format(run=run)
        hint = f"; free some space, then {after}" if exc.errno == errno.ENOSPC else ""
        print(f"morphgen: error: {exc.strerror or exc}{where}{hint}", file=sys.stderr)
        return 1


def run() -> None:
    """The ``morphgen`` command. Only the command itself takes Ctrl-C and SIGTERM: one that comes while
    Python starts or, once the command has finished, shuts down has nothing left to stop and is
    ignored, so the exit status is always the command's (``main`` restores this on its way out)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    sys.exit(main())


if __name__ == "__main__":
    run()

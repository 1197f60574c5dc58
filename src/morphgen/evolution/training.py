"""One run from start to finish: a new run or a resumed one, under its lock, generation by generation
with a progress bar and checkpoints, stopped cleanly by Ctrl-C or SIGTERM (``morphgen train``)."""

from __future__ import annotations

import dataclasses
import os
import platform
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

from tqdm import tqdm

from morphgen import config as cfgmod
from morphgen import tracking
from morphgen.core import kernels
from morphgen.core.stopping import stop_on_signals
from morphgen.errors import ConfigError, ReproducibilityError, RunDirError, Stopped
from morphgen.evolution.trainer import Trainer
from morphgen.rollout import backends
from morphgen.store import RunLock, RunStore, read_config, run_settings

_PACKAGES = ("morphgen", "numpy", "torch", "evotorch", "gymnasium", "mujoco", "box2d", "ray")
_ENGINE_PACKAGES = {"mujoco": (), "warp": ("mujoco-warp", "warp-lang")}


def _versions(engine: str) -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in (*_PACKAGES, *_ENGINE_PACKAGES[engine]):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@dataclasses.dataclass
class Summary:
    """What a finished (or paused) run reports in one line."""

    path: Path
    generations: int
    final_f: float
    generalists: int
    steps_per_s: float
    trained: int | None = None
    """Generations trained by this call (None: not counted); 0 for a run resumed at its length."""

    def line(self) -> str:
        speed = "nothing left to train" if self.trained == 0 else f"{self.steps_per_s:,.0f} env-steps/s"
        return (
            f"{self.generations} generations: final generalist validation f = {self.final_f:.2f}, "
            f"generalist set size {self.generalists}, {speed}; files in {self.path}"
        )


def train(
    config: cfgmod.RunConfig | dict[str, Any] | str | Path | None = None,
    *,
    out: str | Path | None = None,
    resume: str | Path | None = None,
    generations: int | None = None,
    force: bool = False,
    progress: bool = True,
    accept_kernel_change: bool = False,
    track: Any = None,
    **overrides: Any,
) -> Summary:
    """Train one generalist (Algorithm 1), writing the run directory ``out`` as it goes.

    ``train(task="bipedal", schedule="beta", generations=3000, seed=0, out="runs/x")`` starts a run
    (``config``: a RunConfig, a dict of settings or the path of a TOML file, as ``--config``);
    ``train(resume="runs/x", generations=4000)`` continues one from its newest checkpoint, optionally
    elsewhere: ``train(resume="runs/x", rollout={"backend": "ray", "ray_address": "auto"})``. A run
    continues only under the kernels it was computed with, unless ``accept_kernel_change``: then
    ``config.json`` records from which generation which kernels applied (``kernels.HISTORY``).
    ``track``: "mlflow", "tensorboard" or a ``[tracking]`` table, to watch the run live
    (``morphgen.tracking``; a config's own ``[tracking]`` otherwise); it changes nothing of the run.
    """
    for name, value in (("out", out), ("resume", resume)):
        if value is not None and not isinstance(value, str | os.PathLike):
            raise ConfigError(f"{name} must be a directory path (str or Path), got {value!r}")
    if isinstance(config, str | os.PathLike):
        config = cfgmod.load_toml(config)
    elif config is not None and not isinstance(config, cfgmod.RunConfig | dict):
        raise ConfigError(f"config must be a RunConfig, a dict of settings or a TOML file's path, got {config!r}")
    asked = tracking.tracked(track)
    if isinstance(config, dict):
        config, in_config = tracking.split(config, "config")
        asked = asked or tracking.tracked(in_config)
    if resume is None:
        if accept_kernel_change:
            raise ConfigError("accept_kernel_change (--accept-kernel-change) applies to a resumed run only")
        if out is None:
            raise ConfigError("out: a run directory is required (or resume=DIR)")
        RunStore(Path(out)).recover_replaced()  # a run an interrupted --force replaced is put back first
        given = cfgmod.Source("train(config=...)", config) if isinstance(config, dict) else config
        more = {} if generations is None else {"generations": generations}
        plan = cfgmod.plan(given or {}, cfgmod.Source("train() keywords", overrides), more)
        return start_run(plan, out, force=force, progress=progress, track=asked)
    overrides = cfgmod.layered(cfgmod.Source("train() keywords", overrides))
    if config is not None or out is not None or set(overrides) - {"rollout"}:
        raise ConfigError("resume takes only the run directory, generations and where episodes run")
    return resume_run(
        resume,
        placement=overrides.get("rollout", {}),
        generations=generations,
        accept_kernel_change=accept_kernel_change,
        progress=progress,
        track=asked,
    )


@dataclasses.dataclass(frozen=True)
class Prepared:
    """A run ready to train: its plan, its directory, and how ``run`` makes (or restores) it once
    it holds the run's lock; ``new`` for a run that starts at generation 0."""

    plan: cfgmod.RunConfig
    store: RunStore
    begin: Callable[[Trainer, RunLock], None]
    new: bool


def prepare_new(plan: cfgmod.RunConfig, out: str | Path, *, force: bool = False) -> Prepared:
    """A new run of ``plan`` in ``out``, replacing the run there with ``force`` (refused otherwise)."""
    store = RunStore(Path(out))
    store.recover_replaced()
    store.refuse_existing(force)
    here = _pinned_record(plan.rollout)

    def begin(trainer: Trainer, lock: RunLock) -> None:
        store.create(_stored(plan, here), force=force)
        if plan.body:
            from morphgen.tasks import body_file

            store.keep_body(body_file.files_of(plan.body["file"]))
        lock.acquire()
        store.record_sets(trainer.task.sets_csv(), trainer.task.designs_csv())

    return Prepared(plan, store, begin, new=True)


def prepare_resume(
    path: str | Path,
    *,
    placement: dict[str, Any] | None = None,
    generations: int | None = None,
    accept_kernel_change: bool = False,
) -> Prepared:
    """The run in ``path``, to continue from its newest checkpoint (to ``generations``, where episodes
    run as ``placement`` says), under this machine's kernels only if they are the run's or accepted.
    ``placement`` may also name another engine (``rollout.engine``, ``rollout.device``): accepted as
    a kernel change is, and recorded in the same history."""
    path, placement = Path(path), placement or {}
    for key in placement:
        if key not in (*cfgmod.PLACEMENT, *cfgmod.ENGINE):
            allowed = ", ".join((*cfgmod.PLACEMENT, *cfgmod.ENGINE))
            raise ConfigError(f"rollout.{key} cannot change on resume; allowed: {allowed}")
    store = RunStore(path)
    store.recover_replaced()
    try:
        previous = read_config(path)  # with its records
    except RunDirError as exc:
        raise RunDirError(f"cannot resume: {exc}") from None
    data = run_settings(previous)
    data["rollout"] = {**data.get("rollout", {}), **placement}
    if "engine" in placement and "device" not in placement:
        data["rollout"].pop("device", None)  # the new engine's default device here
    if "backend" in placement and placement["backend"] != "ray" and "ray_address" not in placement:
        data["rollout"]["ray_address"] = None
    if generations is not None:
        data["generations"] = generations
    plan = cfgmod.plan(data)
    here = _pinned_record(plan.rollout)
    if not accept_kernel_change:
        _check_same_engine(path, previous.get("kernels") or {}, here)
        kernels.check_same(path, previous.get("kernels"), here)

    def begin(trainer: Trainer, lock: RunLock) -> None:
        lock.acquire()
        store.remove_temporaries()
        trainer.restore()
        store.record_sets(trainer.task.sets_csv(), trainer.task.designs_csv())
        history = kernels.history_after(previous, trainer.generation, here)
        records = {kernels.HISTORY: history} if len(history) > 1 else {}
        if kernels.SCORED_WITH in previous:
            records[kernels.SCORED_WITH] = previous[kernels.SCORED_WITH]
        store.write_config({**_stored(plan, here), **records})

    return Prepared(plan, store, begin, new=False)


def start_run(
    cfg: cfgmod.RunConfig,
    out: str | Path,
    *,
    force: bool = False,
    progress: bool = True,
    track: Any = None,
) -> Summary:
    """A new run of the plan ``cfg`` in ``out`` (replacing the run there with ``force``), watched live
    if ``track`` names a tracker (anything ``tracking.tracked`` takes): ``run(prepare_new(...))``."""
    return run(prepare_new(cfg, out, force=force), progress=progress, track=track)


def resume_run(
    path: str | Path,
    *,
    placement: dict[str, Any] | None = None,
    generations: int | None = None,
    accept_kernel_change: bool = False,
    progress: bool = True,
    track: Any = None,
) -> Summary:
    """The run in ``path`` continued from its newest checkpoint: ``run(prepare_resume(...))``."""
    prepared = prepare_resume(
        path, placement=placement, generations=generations, accept_kernel_change=accept_kernel_change
    )
    return run(prepared, progress=progress, track=track)


def _pinned_record(rollout: cfgmod.RolloutConfig) -> dict[str, Any]:
    """Pin torch's kernels (before any work) and return what decides the run's arithmetic here: this
    machine's kernels, and the engine where it is not ``mujoco`` (whose runs' records are as before)."""
    kernels.pinned_torch()
    engine = {} if rollout.engine == "mujoco" else {"engine": rollout.engine, "device": rollout.device}
    return {**kernels.record(), **engine}


def _check_same_engine(path: Path, stored: dict[str, Any], here: dict[str, Any]) -> None:
    """ReproducibilityError if the run was computed on another engine or device than it would continue on
    (a record without an engine: ``mujoco``), and the flag that accepts the change."""
    was, now = (" on ".join(filter(None, (r.get("engine", "mujoco"), r.get("device")))) for r in (stored, here))
    if was != now:
        raise ReproducibilityError(
            f"cannot continue {path} on {now}: it was computed on {was}, so its numbers would differ; "
            f"{kernels.ACCEPT_FLAG} (accept_kernel_change=True) goes on anyway and records the change"
        )


def _stored(cfg: cfgmod.RunConfig, here: dict[str, Any]) -> dict[str, Any]:
    """What ``config.json`` holds: the resolved settings, the package versions, the kernel record."""
    return {**cfg.to_dict(), "versions": _versions(cfg.rollout.engine), "kernels": here}


def run(prepared: Prepared, *, progress: bool = True, track: Any = None) -> Summary:
    """Train the ``prepared`` run to its plan's generations under its lock, with a progress bar, watched
    live if ``track`` names a tracker, its episodes on the plan's backend (ended with the run)."""
    backend = _backend_of(prepared.plan.rollout)
    finished = False
    try:
        with stop_on_signals():
            summary = train_on(prepared, backend, progress=progress, track=track)
        finished = True
        return summary
    finally:
        backend.close(abort=not finished)


def _backend_of(rollout: cfgmod.RolloutConfig) -> backends.Backend:
    """Where a plan's episodes run: its backend, or ``backends.on_device`` for the warp engine."""
    if rollout.engine == "warp":
        return backends.on_device()
    return backends.start_checked(rollout.backend, rollout.workers, rollout.ray_address)


def train_on(prepared: Prepared, backend: backends.Backend, *, progress: bool = True, track: Any = None) -> Summary:
    """``run``'s work with the episodes on ``backend``, which the caller starts and closes (a lock-step
    shares one among its runs): a stop or failure puts back what the start replaced and ends the
    tracked run."""
    cfg, store = prepared.plan, prepared.store
    watch = tracking.tracked(track)
    lock = RunLock(store.path)
    trainer: Trainer | None = None
    tracker: tracking.Guarded | None = None
    status = "FAILED"
    try:
        trainer = Trainer(cfg, store, backend)
        prepared.begin(trainer, lock)
        if watch is not None:
            settings = cfgmod.flatten(cfg.to_dict())
            info = watch.info(store.path, cfg.task, cfg.schedule.name, cfg.seed)
            tracker = tracking.Guarded(watch.settings, info, trainer.generation)
            tracker.params(settings)
        summary = _loop(trainer, progress, lock, tracker)
        status = "FINISHED"
        return summary
    except BaseException as exc:
        store.abandon()
        if isinstance(exc, Stopped):
            status = "KILLED"
            raise Stopped(_stopped_message(trainer, store, prepared.new), exc.signal) from None
        raise
    finally:
        lock.release()
        if tracker is not None:
            tracker.close(status)


def _stopped_message(trainer: Trainer | None, store: RunStore, new: bool) -> str:
    if trainer is None or not store.path.exists() or (new and trainer.generation == 0):
        kept = "; the run it was to replace is as it was" if new and store.path.exists() else ""
        return f"stopped before the first generation finished; nothing was kept{kept}"
    found = store.load_checkpoint()
    generation = 0 if found is None else found[0]
    return f"stopped at generation {generation}; continue with `morphgen train --resume {store.path}`"


def _loop(trainer: Trainer, progress: bool, lock: RunLock, tracker: tracking.Guarded | None) -> Summary:
    cfg = trainer.cfg
    total, start = cfg.generations, trainer.generation
    steps, wall = 0, 0.0
    bar = tqdm(
        total=total,
        initial=trainer.generation,
        disable=not progress,
        unit="gen",
        dynamic_ncols=True,
        desc=f"{cfg.task}/{cfg.schedule.name}",
    )
    with bar:
        while trainer.generation < total:
            row = trainer.step()
            trainer.store.confirm_start()
            lock.heartbeat()
            steps += row["env_steps"]
            wall += row["wall_s"]
            if trainer.generation % cfg.checkpoint_every == 0 or trainer.generation == total:
                trainer.checkpoint()
            if tracker is not None:
                tracker.log(row["generation"], tracking.generation_metrics(row, len(trainer.generalists)))
            bar.update(1)
            bar.set_postfix_str(f"f={row['f']:.1f} best={trainer.generalists.best_f:.1f} steps/s={steps / wall:,.0f}")
    return Summary(
        trainer.store.path,
        trainer.generation,
        float(trainer.generalists.best_f),
        len(trainer.generalists),
        steps / wall if wall else 0.0,
        trainer.generation - start,
    )

"""One run of the grid on disk: how far it is, and whether it is the run the spec asks for there."""

from __future__ import annotations

from pathlib import Path

from morphgen import config as cfgmod
from morphgen.errors import ConfigError, RunDirError
from morphgen.experiment.spec import RunSpec, Spec
from morphgen.store import CONFIG, read_config, run_path, run_state

__all__ = ["check_run_matches", "lengths_of", "run_state"]

# Settings a run of an experiment may hold otherwise than its spec: its length grows with the spec,
# where episodes run is the launcher's choice, and a body file is read from the run's own copy.
_RUN_MAY_DIFFER = ("generations", "body.file", *(f"rollout.{key}" for key in cfgmod.PLACEMENT))


def check_run_matches(path: Path, run: RunSpec, wanted: cfgmod.RunConfig) -> None:
    """RunDirError naming the setting if the run directory ``path`` holds another run than ``run``
    (whose resolved config is ``wanted``)."""
    if not (path / CONFIG).exists():
        return
    try:
        stored = cfgmod.of_run(read_config(path))
    except ConfigError as exc:
        raise RunDirError(f"{path / CONFIG} is not a run config this experiment can use ({exc})") from None
    for key, have, want in cfgmod.differences(stored, wanted, _RUN_MAY_DIFFER)[:1]:
        raise RunDirError(
            f"{path} holds another run than the experiment asks for there ({run.task}, {run.variant}, seed "
            f"{run.seed}): its {key} is {have!r}, the spec's is {want!r}; move it away or use another --out"
        )


def lengths_of(spec: Spec) -> dict[str, int]:
    """The length each run of ``spec`` trains to, by its relative path (the task's default where the
    spec sets none); one config check per task and variant, whatever the number of seeds."""
    out = {}
    for task in spec.tasks:
        for label in spec.variants:
            length = spec.variant_config(task, label).generations
            out.update({run_path(task, label, seed): length for seed in spec.seeds})
    return out

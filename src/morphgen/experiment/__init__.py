"""Experiments: grids of runs (tasks x variants x seeds), trained on every core or a Ray cluster, then scored.

An experiment directory holds ``experiment.json`` (the resolved spec), ordinary run directories at
``runs/<task>/<variant>/seed-<k>/`` and ``scores.csv`` (one row per scored episode). Paths inside
are relative, so the directory can be copied elsewhere and continued or reported there. Running
the same spec again skips finished runs, resumes the others from their checkpoints and scores only
what is not scored yet; a spec may grow (seeds, variants, tasks) but not change.
"""

from morphgen.core import lazy

# name: the module of this package that defines it (loaded on first use, so that reading a spec or
# a scored experiment never loads the launcher)
_HOMES = {
    "plan": "launch",
    "run_experiment": "launch",
    "Experiment": "readback",
    "describe": "readback",
    "measure_cost": "readback",
    "measure_costs": "readback",
    "Cost": "readback",
    "load_experiment": "readback",
    "status": "readback",
    "check_run_matches": "runs",
    "lengths_of": "runs",
    "run_state": "runs",
    "score_experiment": "score",
    "RunSpec": "spec",
    "Spec": "spec",
    "load_spec": "spec",
    "on_engine": "spec",
    "presets": "spec",
    "record_report": "tracked",
    "spec_data": "spec",
    "spec_from_dict": "spec",
    "stored_spec": "spec",
}
__all__ = sorted(_HOMES)


__getattr__ = lazy.attributes(__name__, _HOMES)

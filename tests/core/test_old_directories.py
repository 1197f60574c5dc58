"""Directories written before the restructure (tests/fixtures/pre-restructure, made by its
``made_with.py`` at commit 6ab3181) still load, resume to the same numbers, score and report; settings
under their names before the rename still read."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from helpers import tiny_run, tiny_spec

import morphgen
from morphgen import config as cfgmod
from morphgen import experiment, store
from morphgen.analysis import report
from morphgen.cli import main as cli_main
from morphgen.core.renames import API_RENAMES
from morphgen.errors import ConfigError, ReproducibilityError

OLD = Path(__file__).parents[1] / "fixtures" / "pre-restructure"


def test_an_old_run_directory_loads_and_resumes_to_what_a_straight_run_gives(tmp_path):
    run = shutil.copytree(OLD / "run", tmp_path / "old")
    loaded = morphgen.load_run(run)
    assert len(loaded.generations) == 3 and loaded.generalists
    settings = {k: v for k, v in loaded.config.items() if k not in ("versions", "kernels")}
    try:
        morphgen.train(resume=run, generations=5, progress=False)
    except ReproducibilityError as exc:  # another C library or CPU: continuing would not give the same numbers
        assert "cannot continue" in str(exc) and json.loads((run / "config.json").read_text())["kernels"]
        return
    morphgen.train({**settings, "generations": 5}, out=tmp_path / "straight", progress=False)
    tables = [pd.read_csv(p / "generations.csv").drop(columns="wall_s") for p in (run, tmp_path / "straight")]
    pd.testing.assert_frame_equal(*tables, check_exact=True)


def test_an_old_experiment_reads_back_scores_nothing_again_and_reports(tmp_path):
    exp = shutil.copytree(OLD / "experiment", tmp_path / "exp")
    before = (exp / "scores.csv").read_bytes()
    loaded = morphgen.load_experiment(exp)
    assert set(loaded.runs["state"]) == {"done"} and set(loaded.scores["mode"]) == {"fresh", "validation"}
    scores = experiment.score_experiment(exp, backend="serial", progress=False)
    assert len(scores) == len(loaded.scores) and (exp / "scores.csv").read_bytes() == before
    page = report.build(exp).read_text()
    assert "2 of 2 runs scored" in page and "could not use" not in page


def test_an_old_experiment_rerun_with_its_spec_in_todays_names_trains_and_scores_nothing(tmp_path):
    exp = shutil.copytree(OLD / "experiment", tmp_path / "exp")
    kept = [p for p in exp.rglob("*") if p.is_file() and p.name not in ("experiment.json", "scores.csv")]
    stamps = {p: p.stat().st_mtime_ns for p in kept}
    scores = store.read_scores(exp / "scores.csv")
    today = {
        "name": "pre-restructure",
        "tasks": ["bipedal"],
        "seeds": [0],
        "run": {
            "generations": 2,
            "checkpoint_every": 1,
            "optimizer": {"popsize": 4},
            "controller": {"hidden": 2},
            "rollout": {"max_steps": 20},
        },
        "variants": ["random", "bandit"],
        "scoring": {"episodes": 1, "modes": ["fresh", "validation"]},
    }
    experiment.run_experiment(experiment.spec_from_dict(today), exp, jobs=1, progress=False)
    assert {p: p.stat().st_mtime_ns for p in kept} == stamps, "a run was trained again"
    # Its spec is stored anew with a checksum, so its scores got their row checks: the same scores.
    assert not store.scores_file.is_unchecked(exp / "scores.csv"), (
        "an old scores.csv kept no checks beside a checked spec"
    )
    pd.testing.assert_frame_equal(store.read_scores(exp / "scores.csv"), scores, check_exact=True)
    assert experiment.stored_spec(exp) == experiment.spec_from_dict(today)


def test_settings_under_their_old_names_are_read_as_todays_and_both_at_once_are_refused():
    old = {"task": "bipedal", "evaluation": {"backend": "serial", "max_steps": 20}}
    new = {"task": "bipedal", "rollout": {"backend": "serial", "max_steps": 20}}
    assert cfgmod.plan(old) == cfgmod.plan(new)
    with pytest.raises(ConfigError, match="evaluation and rollout name the same settings: give rollout only"):
        cfgmod.plan({**old, **new})
    spec = {"name": "x", "variants": ["random"], "run": {"generations": 1}}
    was = experiment.spec_from_dict({**spec, "evaluation": {"scoring": ["validation"], "split": "authors"}})
    now = experiment.spec_from_dict({**spec, "scoring": {"modes": ["validation"], "split": "authors"}})
    assert was == now and now.scoring["modes"] == ["validation"]
    with pytest.raises(ConfigError, match="variants.r.evaluation and variants.r.rollout name the same settings"):
        experiment.spec_from_dict({**spec, "variants": {"r": {"evaluation": {}, "rollout": {}}}})


def test_the_score_command_answers_to_its_old_name_and_says_so(tmp_path, capsys):
    exp = shutil.copytree(OLD / "experiment", tmp_path / "exp")
    assert cli_main(["evaluate", str(exp), "--quiet"]) == 0
    said = capsys.readouterr()
    assert "`evaluate` is now `score`" in said.err
    assert "episodes scored (" in said.out or "nothing to score: every finished run is scored already" in said.out
    assert cli_main(["score", str(exp), "--quiet"]) == 0
    said = capsys.readouterr()
    assert "nothing to score: every finished run is scored already" in said.out and not said.err


OLD_FILE = "[evaluation]\nmax_steps = 20\n"
PLACEMENTS = [
    (["--backend", "serial"], {"backend": "serial"}),
    (["--workers", "1"], {"backend": "processes", "workers": 1}),
    (["--backend", "processes", "--workers", "2"], {"backend": "processes", "workers": 2}),
    (["--backend", "ray", "--ray-address", "auto"], {"backend": "ray", "ray_address": "auto"}),
]


@pytest.mark.parametrize("source", ["config file", "--set"])
@pytest.mark.parametrize(("flags", "placement"), PLACEMENTS, ids=lambda v: " ".join(v) if isinstance(v, list) else "")
def test_an_old_name_in_one_source_combines_with_every_placement_flag(tmp_path, monkeypatch, source, flags, placement):
    built = []
    monkeypatch.setattr("morphgen.evolution.training.run", lambda ready, **kw: built.append(ready.plan) or _Done())
    (tmp_path / "old.toml").write_text(OLD_FILE)
    old = ["--config", str(tmp_path / "old.toml")] if source == "config file" else ["--set", "evaluation.max_steps=20"]
    assert cli_main(["train", "--task", "bipedal", *old, *flags, "--out", str(tmp_path / "run")]) == 0
    rollout = built[0].rollout
    assert rollout.max_steps == 20
    assert {key: getattr(rollout, key) for key in placement} == placement


class _Done:
    def line(self) -> str:
        return "done"


def test_one_source_giving_both_names_is_refused_naming_the_source(tmp_path, capsys):
    (tmp_path / "both.toml").write_text(OLD_FILE + "[rollout]\nbackend = 'serial'\n")
    out = str(tmp_path / "run")
    assert cli_main(["train", "--config", str(tmp_path / "both.toml"), "--out", out]) == 2
    assert f"config file {tmp_path / 'both.toml'}: evaluation and rollout" in capsys.readouterr().err
    assert cli_main(["train", "--set", "evaluation.max_steps=5", "--set", "rollout.backend=serial", "--out", out]) == 2
    assert "command line: evaluation and rollout name the same settings" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="evaluation and rollout name the same settings"):
        morphgen.train({"rollout": {}, "evaluation": {}}, out=out)
    with pytest.raises(ConfigError, match="evaluation and rollout name the same settings"):
        morphgen.train(out=out, rollout={"max_steps": 5}, evaluation={"backend": "serial"})
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_runs_started_with_old_names_train_resume_with_placement_flags_and_equal_a_straight_run(tmp_path):
    (tmp_path / "old.toml").write_text(OLD_FILE + "[optimizer]\npopsize = 4\n")
    start = ["train", "--task", "bipedal", "--seed", "1", "--generations", "1", "--quiet"]
    a, b, c = (str(tmp_path / name) for name in "abc")
    assert cli_main([*start, "--config", str(tmp_path / "old.toml"), "--backend", "serial", "--out", a]) == 0
    assert cli_main([*start, "--set", "evaluation.max_steps=20", "--popsize", "4", "--workers", "2", "--out", b]) == 0
    morphgen.train(
        {"task": "bipedal", "seed": 1, "generations": 1, "evaluation": {"max_steps": 20}, "optimizer": {"popsize": 4}},
        rollout={"backend": "serial"},
        out=c,
        progress=False,
    )
    assert cli_main(["train", "--resume", a, "--generations", "2", "--backend", "processes", "--workers", "2"]) == 0
    assert cli_main(["train", "--resume", b, "--generations", "2", "--backend", "serial", "--quiet"]) == 0
    morphgen.train(resume=c, generations=2, evaluation={"backend": "processes", "workers": 2}, progress=False)
    straight = {"task": "bipedal", "seed": 1, "generations": 2, "optimizer": {"popsize": 4}}
    morphgen.train(straight, rollout={"backend": "serial", "max_steps": 20}, out=tmp_path / "s", progress=False)
    for run in (a, b, c):
        pd.testing.assert_frame_equal(_table(run), _table(tmp_path / "s"), check_exact=True)


def _table(run) -> pd.DataFrame:
    return pd.read_csv(Path(run) / "generations.csv").drop(columns="wall_s")


@pytest.mark.slow
def test_a_spec_in_old_names_runs_and_resumes_on_the_placement_the_launcher_picks(tmp_path):
    jobs = 2  # one run on two cores: processes with two workers (serial: the Ray test, a spec in old names too)
    spec = {
        "name": "old",
        "seeds": [0],
        "run": {"generations": 2, "optimizer": {"popsize": 4}, "evaluation": {"max_steps": 20}},
        "variants": {"random": {"schedule": "random", "evaluation": {"episode_seeds": "shared"}}},
        "evaluation": {"scoring": ["fresh"], "episodes": 1},
    }
    exp = tmp_path / "exp"
    run = experiment.spec_from_dict(spec).runs()[0]
    morphgen.train({**run.config, "generations": 1}, out=exp / run.rel, progress=False)  # started, to resume
    experiment.run_experiment(experiment.spec_from_dict(spec), exp, jobs=jobs, progress=False)
    rollout = morphgen.load_run(exp / run.rel).config["rollout"]
    assert (rollout["max_steps"], rollout["episode_seeds"]) == (20, "shared")
    assert (rollout["backend"], rollout["workers"]) == ("processes", 2)
    straight = morphgen.train(run.config, out=tmp_path / "straight", progress=False)
    assert straight.generations == 2
    pd.testing.assert_frame_equal(_table(exp / run.rel), _table(tmp_path / "straight"), check_exact=True)


@pytest.mark.parametrize(
    ("module", "old", "new"),
    [(module, old, new) for module, names in API_RENAMES.items() for old, new in names.items()],
)
def test_public_names_renamed_still_work_for_a_release_with_a_warning(module, old, new):
    import importlib

    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=f"{module}.{old} is now {module}.{new}"):
        assert getattr(mod, old) is getattr(mod, new)
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        mod.nothing  # noqa: B018


def test_a_plan_s_network_under_its_old_name_is_the_same_network_with_a_warning():
    plan = cfgmod.plan(tiny_run())
    with pytest.warns(DeprecationWarning, match=r"controller_of\(cfg\) is now cfg.network"):
        old = cfgmod.controller_of(plan)
    now = plan.network
    assert (old.obs_dim, old.act_dim, old.n_weights) == (now.obs_dim, now.act_dim, now.n_weights)


def test_a_grid_run_s_plan_asked_of_its_spec_the_old_way_is_the_run_s_plan_with_a_warning():
    from morphgen import experiment

    spec = experiment.spec_from_dict(tiny_spec())
    run = spec.runs()[-1]
    with pytest.warns(DeprecationWarning, match=r"Spec.config_of\(run\) is now run.plan"):
        old = spec.config_of(run)
    assert old is run.plan and old.seed == run.seed == 1 and old.to_dict() == cfgmod.plan(run.config).to_dict()


MOVED = [
    ("morphgen.kernels", "morphgen.core.kernels", "pin"),
    ("morphgen.registry", "morphgen.core.registry", "Registry"),
    ("morphgen.seeds", "morphgen.core.seeds", "VALIDATION_SEEDS"),
    ("morphgen.fixedmath", "morphgen.core.fixedmath", "tanh"),
    ("morphgen.checks", "morphgen.core.checks", "one_of"),
    ("morphgen.lazy", "morphgen.core.lazy", "attributes"),
    ("morphgen.stopping", "morphgen.core.stopping", "stop_on_signals"),
    ("morphgen.store.renames", "morphgen.core.renames", "current_names"),
    ("morphgen.generalists", "morphgen.store.generalists", "GeneralistSet"),
    ("morphgen.searcher", "morphgen.evolution.searcher", "Searcher"),
    ("morphgen.training", "morphgen.evolution.training", "train"),
    ("morphgen.decomposition", "morphgen.space.decomposition", "Chaos"),
    ("morphgen.tasks.designs", "morphgen.space.designs", "draw"),
]


MOVED_IMPORTS = """
import importlib, json, sys, warnings
import morphgen
out = {}
for old, new, name in json.loads(sys.argv[1]):
    module = importlib.import_module(new)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        by_old = importlib.import_module(old)                       # import morphgen.kernels
        parent, _, leaf = old.rpartition(".")
        again = getattr(importlib.import_module(parent), leaf)        # from morphgen import kernels
        attribute = getattr(sys.modules[old], name)                  # from morphgen.kernels import pin
    out[old] = {
        "same": by_old is module and again is module and attribute is getattr(module, name),
        "spec": [module.__spec__.name, module.__name__],
        "warned": [str(w.message) for w in seen if "morphgen" in str(w.message)],
    }
sys.modules.pop("morphgen.searcher")  # imported once above: as new to the next import as to a script's
with warnings.catch_warnings(record=True) as seen:  # an old module name and an old attribute together
    warnings.simplefilter("always")
    from morphgen.searcher import Optimizer
    from morphgen.evolution import Trainer
from morphgen.evolution.searcher import Searcher
from morphgen.evolution.trainer import Trainer as trainer
out["together"] = {
    "same": Optimizer is Searcher and Trainer is trainer,
    "warned": sorted(str(w.message) for w in seen if "morphgen" in str(w.message)),
}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def old_imports() -> dict:
    """Every moved module imported under its old name, in one fresh process (as a user's script would)."""
    code = [sys.executable, "-c", MOVED_IMPORTS, json.dumps(MOVED)]
    return json.loads(subprocess.run(code, capture_output=True, text=True, check=True).stdout)


@pytest.mark.parametrize(("old", "new", "name"), MOVED)
def test_moved_modules_import_under_their_old_names_as_the_same_module_with_a_warning(old_imports, old, new, name):
    got = old_imports[old]
    assert got["same"] and got["spec"] == [new, new]
    assert got["warned"] == [f"module {old} is now {new}"]


def test_an_old_module_name_and_an_old_attribute_together_still_work_warning_for_each(old_imports):
    assert old_imports["together"]["same"]
    assert old_imports["together"]["warned"] == [
        "module morphgen.searcher is now morphgen.evolution.searcher",
        "morphgen.evolution.searcher.Optimizer is now morphgen.evolution.searcher.Searcher",
    ]


@pytest.mark.parametrize(("old", "new"), [("validation_grid", "validation_set"), ("train_grid", "train_set")])
def test_a_tasks_sets_under_their_old_grid_names_still_work_for_a_release_with_a_warning(old, new):
    task = morphgen.tasks.spaced("walker2d", {"thigh_left": {}, "thigh_right": {}, "foot": {}})  # designs, not grids
    with pytest.warns(DeprecationWarning, match=f"Task.{old} is now Task.{new}"):
        assert getattr(task, old)().tobytes() == getattr(task, new)().tobytes()


def test_run_stores_drop_replaced_is_confirm_start_for_a_release_with_a_warning(tmp_path):
    from morphgen.store import RunStore

    RunStore(tmp_path / "old").create({"task": "bipedal", "seed": 0, "versions": {"morphgen": "0.1.0"}})
    store = RunStore(tmp_path / "old")
    store.create({"task": "bipedal", "seed": 1}, force=True)  # the old run is set aside until the new one starts
    with pytest.warns(DeprecationWarning, match="RunStore.drop_replaced is now RunStore.confirm_start"):
        store.drop_replaced()
    assert not store.created and [p.name for p in tmp_path.iterdir()] == ["old"]  # kept; the replaced run gone


def test_old_setting_names_warn_once_per_source_naming_the_new_one_and_old_directories_read_quietly(tmp_path):
    import warnings

    old_file = tmp_path / "old.toml"
    old_file.write_text('task = "bipedal"\n[evaluation]\nmax_steps = 20\n')
    with pytest.warns(FutureWarning, match=r"config file .*old.toml: evaluation is now rollout \(the old names"):
        assert cfgmod.layered(old_file)["rollout"] == {"max_steps": 20}
    with pytest.warns(FutureWarning, match=r"command line: evaluation is now rollout") as said:
        data = cfgmod.layered(
            old_file, {"rollout.workers": 1}, cfgmod.Source("command line", {"evaluation.max_steps": 9})
        )
    assert data["rollout"] == {"max_steps": 9, "workers": 1}, "each source under today's names on its own"
    assert len([w for w in said if issubclass(w.category, FutureWarning)]) == 2, "one warning per source"
    with pytest.raises(ConfigError, match="command line: evaluation and rollout name the same settings"):
        cfgmod.layered(cfgmod.Source("command line", {"evaluation.max_steps": 9, "rollout.workers": 1}))
    with pytest.warns(FutureWarning, match=r"train\(config=...\): evaluation is now rollout"):
        morphgen.train(
            {"task": "bipedal", "evaluation": {"max_steps": 20}},
            rollout={"backend": "serial"},
            out=tmp_path / "r",
            generations=1,
            progress=False,
        )
    spec = {
        "name": "x", "tasks": ["bipedal"], "seeds": 1, "run": {"evaluation": {"max_steps": 20}},
        "variants": {"r": {"schedule": "random", "evaluation": {"max_steps": 20}}}, "scoring": {"scoring": ["fresh"]},
    }  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        experiment.spec_from_dict(spec)
    said = [str(w.message) for w in caught if issubclass(w.category, FutureWarning)]
    assert len(said) == 1, "one warning for the source, naming every old name it used"
    for phrase in ("run.evaluation is now run.rollout", "variants.r.evaluation is now", "scoring.scoring is now"):
        assert phrase in said[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        morphgen.load_run(OLD / "run")
        experiment.load_experiment(OLD / "experiment")
    assert not [w for w in caught if issubclass(w.category, FutureWarning)], "stored directories are read quietly"

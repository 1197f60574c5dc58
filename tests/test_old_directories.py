"""Directories written before the restructure (tests/fixtures/pre-restructure, made by its
``made_with.py`` at commit 6ab3181) still load, resume to the same numbers, score and report; settings
under their names before the rename still read."""

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

import morphgen
from morphgen import config as cfgmod
from morphgen import experiment
from morphgen.analysis import report
from morphgen.cli import main as cli_main
from morphgen.errors import ConfigError, ReproducibilityError

OLD = Path(__file__).parent / "fixtures" / "pre-restructure"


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
    assert set(loaded.runs["state"]) == {"done"} and set(loaded.scores["scoring"]) == {"fresh", "validation"}
    scores = experiment.score_experiment(exp, backend="serial", progress=False)
    assert len(scores) == len(loaded.scores) and (exp / "scores.csv").read_bytes() == before
    page = report.build(exp).read_text()
    assert "2 of 2 runs scored" in page and "could not use" not in page


def test_an_old_experiment_rerun_with_its_spec_in_todays_names_trains_and_scores_nothing(tmp_path):
    exp = shutil.copytree(OLD / "experiment", tmp_path / "exp")
    kept = [p for p in exp.rglob("*") if p.is_file() and p.name != "experiment.json"]
    stamps = {p: p.stat().st_mtime_ns for p in kept}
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
    assert {p: p.stat().st_mtime_ns for p in kept} == stamps, "a run was trained or scored again"
    assert experiment.stored_spec(exp) == experiment.spec_from_dict(today)


def test_settings_under_their_old_names_are_read_as_todays_and_both_at_once_are_refused():
    old = {"task": "bipedal", "evaluation": {"backend": "serial", "max_steps": 20}}
    new = {"task": "bipedal", "rollout": {"backend": "serial", "max_steps": 20}}
    assert cfgmod.from_dict(old) == cfgmod.from_dict(new)
    with pytest.raises(ConfigError, match="evaluation and rollout name the same settings: give rollout only"):
        cfgmod.from_dict({**old, **new})
    spec = {"name": "x", "variants": ["random"], "run": {"generations": 1}}
    was = experiment.spec_from_dict({**spec, "evaluation": {"scoring": ["validation"], "split": "authors"}})
    now = experiment.spec_from_dict({**spec, "scoring": {"modes": ["validation"], "split": "authors"}})
    assert was == now and now.scoring["modes"] == ["validation"]
    with pytest.raises(ConfigError, match="variants.r.evaluation and variants.r.rollout name the same settings"):
        experiment.spec_from_dict({**spec, "variants": {"r": {"evaluation": {}, "rollout": {}}}})


def test_the_score_command_answers_to_its_old_name(tmp_path, capsys):
    exp = shutil.copytree(OLD / "experiment", tmp_path / "exp")
    assert cli_main(["evaluate", str(exp), "--quiet"]) == 0
    assert "episodes scored" in capsys.readouterr().out

"""Directories written before the restructure (tests/fixtures/pre-restructure, made by its
``made_with.py`` at commit 6ab3181) still load, resume to the same numbers, score and report."""

import json
import shutil
from pathlib import Path

import pandas as pd

import morphgen
from morphgen import experiment
from morphgen.analysis import report
from morphgen.errors import ReproducibilityError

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
    scores = experiment.evaluate(exp, backend="serial", progress=False)
    assert len(scores) == len(loaded.scores) and (exp / "scores.csv").read_bytes() == before
    page = report.build(exp).read_text()
    assert "2 of 2 runs scored" in page and "could not use" not in page

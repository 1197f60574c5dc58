"""Scoring a finished generalist: fresh episodes, the paper's own (the validation episodes), and the splits."""

import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import tiny_run

import morphgen
from morphgen import config as cfgmod
from morphgen import tasks
from morphgen.errors import ConfigError
from morphgen.rollout.backends.serial import SerialBackend
from morphgen.scoring import score_run
from morphgen.store import read_config, run_settings


@pytest.mark.parametrize(
    ("task", "box", "authors"),
    [("bipedal", (36, 64), (36, 64)), ("walker2d", (36, 108), (56, 88)), ("ant", (121, 203), (121, 203))],
)
def test_the_authors_split_reproduces_their_train_and_test_counts(task, box, authors):
    t = tasks.get(task)
    for name, counts in (("box", box), ("authors", authors)):
        split = t.split(name)
        assert (len(split["train"]), len(split["test"])) == counts
        assert len(np.unique(np.concatenate([split["train"], split["test"]]), axis=0)) == sum(counts)


def test_the_authors_split_moves_twenty_walker2d_outer_morphologies_into_train():
    t = tasks.get("walker2d")
    box = {tuple(m) for m in t.split("box")["train"]}
    moved = np.array([m for m in t.split("authors")["train"] if tuple(m) not in box])
    assert len(moved) == 20
    thigh, shin = moved[:, 0], moved[:, 1]
    assert set(thigh[shin != 0.35]) == {0.275, 0.45} and set(shin[~np.isin(thigh, [0.275, 0.45])]) == {0.35}
    with pytest.raises(ValueError, match="split must be one of box, authors, got 'round'"):
        t.split("round")


@pytest.mark.parametrize("validation_seeds", ["fixed", pytest.param("zero", marks=pytest.mark.slow)])
def test_validation_scoring_replays_the_episodes_that_selected_the_final_generalist(tmp_path, validation_seeds):
    run = tmp_path / "run"
    morphgen.train(
        task="bipedal",
        seed=2,
        generations=4,
        optimizer={"popsize": 4},
        rollout={"backend": "serial", "max_steps": 40, "validation_seeds": validation_seeds},
        out=run,
        progress=False,
    )
    loaded = morphgen.load_run(run)
    joined = loaded.generalists[-1].generation
    row = loaded.generations.iloc[joined]
    validation = [row[f"val_{k:02d}"] for k in range(36)]
    grid = tasks.get("bipedal").validation_set()
    backend = SerialBackend()
    paper = score_run(run, backend, episodes=3, mode="validation")
    train = paper[paper["set"] == "train"]
    assert len(train) == 36 and set(train["episode"]) == {0}, "one episode: the validation one"
    for k, morphology in enumerate(grid):
        hit = train[(train["leg_width"] == morphology[0]) & (train["leg_height"] == morphology[1])]
        assert hit["score"].item() == validation[k]
    fresh = score_run(run, backend, episodes=1)
    assert not np.array_equal(fresh[fresh["set"] == "train"]["score"], train["score"])
    assert (fresh["reset_seed"] >= 2**32).all()
    if validation_seeds == "zero":
        assert (paper["reset_seed"] == 0).all(), "the authors' test.py resets every episode with seed 0"


def test_a_run_trained_on_more_cores_than_this_machine_has_is_scored_here(tmp_path):
    here = os.sched_getaffinity(0)
    if len(here) < 2:
        pytest.skip("needs two cores to train on more than one leaves")
    run = tmp_path / "run"
    morphgen.train(**tiny_run(rollout={"backend": "serial", "max_steps": 30, "workers": 4 * len(here)}), out=run)
    try:
        os.sched_setaffinity(0, {min(here)})  # a smaller machine: the run's workers are more than 4 per core here
        scores = score_run(run, SerialBackend(), episodes=1)
        stored = cfgmod.of_run(read_config(run))
        with pytest.raises(ConfigError, match=f"rollout.workers = {4 * len(here)} is more than 4 per core"):
            cfgmod.plan(run_settings(read_config(run)))  # to run its episodes here, as a resume does
    finally:
        os.sched_setaffinity(0, here)
    assert len(scores) == 100 and np.isfinite(scores["score"]).all()
    assert stored.rollout.workers == 4 * len(here), "where it ran is kept as it was"


def test_a_body_file_run_is_scored_again_and_after_it_is_extended_each_time_by_a_new_process(tmp_path):
    path = tmp_path / "scored-strider.toml"
    path.write_text(
        'name = "scored-strider"\ngymnasium = "Walker2d-v5"\n[params.thigh]\ngeom = "thigh_geom"\nchange = "length"\n'
        "range = [1.0, 1.5]\n"
    )
    run = tmp_path / "run"
    morphgen.train(**tiny_run(task=str(path), rollout={"backend": "serial", "max_steps": 10}), out=run, progress=False)
    score = [sys.executable, "-m", "morphgen.cli", "score", str(run), "--backend", "serial", "--quiet"]
    said = [subprocess.run(score, capture_output=True, text=True, timeout=300) for _ in range(2)]
    assert [s.returncode for s in said] == [0, 0], [s.stderr for s in said]
    assert "nothing to score: every finished run is scored already" in said[1].stdout
    morphgen.train(resume=run, generations=5, progress=False)
    again = subprocess.run(score, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and again.stderr == "", again.stderr

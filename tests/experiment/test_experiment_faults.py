"""The experiment layer under faults: killed at a random point, its files damaged at random, rerun.

Each trial ends either in the straight experiment's scores and report tables, or in a one-line
refusal naming the damaged file, after which the remedy the line gives leads to the same.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

SPEC = """name = "faults"
tasks = ["bipedal"]
seeds = [0, 1]
variants = ["random"]
[run]
generations = 3
checkpoint_every = 1
[run.optimizer]
popsize = 4
[run.rollout]
max_steps = 10
"""
KEYS = ["task", "variant", "seed", "mode", "set", "morph_index", "episode"]
REPORT_TABLES = ("summary.csv", "per-run.csv", "pairwise.csv")


def command(spec, exp):
    return [sys.executable, "-m", "morphgen.cli", "experiment", "run", str(spec), "--out", str(exp), "--quiet"]


def outcome(exp):
    scores = pd.read_csv(exp / "scores.csv").sort_values(KEYS, kind="stable").reset_index(drop=True)
    return scores, {name: (exp / "report" / name).read_bytes() for name in REPORT_TABLES}


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    folder = tmp_path_factory.mktemp("straight")
    (folder / "spec.toml").write_text(SPEC)
    start = time.monotonic()
    subprocess.run(command(folder / "spec.toml", folder / "exp"), check=True, capture_output=True, timeout=300)
    return folder / "exp", time.monotonic() - start


def _damage(path, rng):
    """One random kind of damage to ``path``; returns what was done."""
    data = path.read_bytes()
    kind = rng.choice(["cut", "flip", "junk line", "empty", "delete"])
    if kind == "cut":
        path.write_bytes(data[: int(rng.integers(0, max(1, len(data))))])
    elif kind == "flip":
        at = int(rng.integers(0, len(data)))
        path.write_bytes(data[:at] + bytes([data[at] ^ int(rng.integers(1, 256))]) + data[at + 1 :])
    elif kind == "junk line":
        lines = data.splitlines(keepends=True)
        lines.insert(int(rng.integers(0, len(lines) + 1)), b"\x00junk,\xff,1e999,\n")
        path.write_bytes(b"".join(lines))
    elif kind == "empty":
        path.write_bytes(b"")
    else:
        path.unlink()
    return kind


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(2))
def test_killed_and_damaged_at_random_then_rerun_gives_the_straight_experiment_or_one_line(straight, tmp_path, trial):
    exp_straight, wall = straight
    rng = np.random.default_rng(trial)
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    exp = tmp_path / "exp"
    first = subprocess.Popen(
        command(spec, exp), start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    time.sleep(float(rng.uniform(0.3, 1.1)) * wall)  # training, scoring or the report, or done
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    damaged = [name for name in ("scores.csv", "experiment.json") if (exp / name).exists()]
    done = []
    for name in damaged:
        if rng.random() < 0.7:
            done.append(f"{name}: {_damage(exp / name, rng)}")
    again = subprocess.run(command(spec, exp), capture_output=True, text=True, timeout=300)
    if again.returncode != 0:
        lines = again.stderr.strip().splitlines()
        assert again.returncode == 2 and len(lines) == 1 and "Traceback" not in again.stderr, (done, again.stderr)
        named = [name for name in ("scores.csv", "experiment.json") if f"{exp}/{name}" in lines[0]]
        assert named and "delete" in lines[0], (done, lines[0])
        (exp / named[0]).unlink()  # the remedy the line gives
        again = subprocess.run(command(spec, exp), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, (done, again.stderr)
    scores, tables = outcome(exp)
    want_scores, want_tables = outcome(exp_straight)
    pd.testing.assert_frame_equal(scores, want_scores, check_exact=True)
    assert tables == want_tables, done
    assert json.loads((exp / "experiment.json").read_text()) == json.loads(
        (exp_straight / "experiment.json").read_text()
    )

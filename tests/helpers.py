"""Settings and helpers shared by the tests: tiny runs and specs, the command's one-line answers, run
directories made, snapshotted and trained in a subprocess to be killed."""

import atexit
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

import morphgen
from morphgen.cli import main as cli_main


def tiny_run(**extra) -> dict:
    """A short real bipedal run: 4 generations of 4 candidates, 30-step episodes, checkpoints every 2."""
    data = {
        "task": "bipedal",
        "seed": 3,
        "generations": 4,
        "checkpoint_every": 2,
        "optimizer": {"popsize": 4},
        "rollout": {"backend": "serial", "max_steps": 30},
    }
    data.update(extra)
    return data


def tiny_spec(**extra) -> dict:
    """A small real experiment: bipedal, seeds 0 and 1, random and a fast-forgetting bandit, runs of
    3 generations of 4 candidates and 25-step episodes, one scoring episode per morphology."""
    data = {
        "name": "tiny",
        "tasks": ["bipedal"],
        "seeds": [0, 1],
        "run": {"generations": 3, "checkpoint_every": 1, "optimizer": {"popsize": 4}, "rollout": {"max_steps": 25}},
        "variants": {"random": {"schedule": "random"}, "bandit-fast": {"schedule": {"name": "bandit", "gamma": 0.2}}},
        "scoring": {"episodes": 1},
    }
    data.update(extra)
    return data


def table(run) -> pd.DataFrame:
    """A run's generations.csv without its wall times: what must be the same bytes on any machine."""
    return pd.read_csv(Path(run) / "generations.csv").drop(columns="wall_s")


def straight_and_resumed(tmp_path, data: dict, stop: int):
    """The tables (without wall time) of ``data`` trained straight, and trained to ``stop`` then resumed."""
    import morphgen

    morphgen.train(data, out=tmp_path / "straight", progress=False)
    morphgen.train({**data, "generations": stop}, out=tmp_path / "resumed", progress=False)
    morphgen.train(resume=tmp_path / "resumed", generations=data["generations"], progress=False)
    return table(tmp_path / "straight"), table(tmp_path / "resumed")


FLAGS = ["--max-steps", "30", "--popsize", "4", "--backend", "serial", "--quiet", "--checkpoint-every", "2"]


def cli(capsys, *args):
    code = cli_main(list(args))
    return code, capsys.readouterr().err


_TRAINED: dict[int, Path] = {}


def run_dir(tmp_path, name="run", generations=4):
    """A finished ``tiny_run`` of ``generations`` in ``tmp_path/name``, for a test to read or damage:
    trained once per test process and length, then copied (a run directory names no path of its own)."""
    if generations not in _TRAINED:
        cache = Path(tempfile.mkdtemp(prefix="morphgen-tests-"))
        atexit.register(shutil.rmtree, cache, ignore_errors=True)
        morphgen.train(tiny_run(generations=generations), out=cache / "run", progress=False)
        _TRAINED[generations] = cache / "run"
    out = tmp_path / name
    shutil.copytree(_TRAINED[generations], out)
    return out


def snapshot(path):
    return {p.relative_to(path): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def spawn_train(out, generations=400, backend="serial"):
    cmd = [sys.executable, "-m", "morphgen.cli", "train", "--out", str(out), "--generations", str(generations)]
    cmd += ["--max-steps", "200", "--popsize", "6", "--backend", backend, "--quiet", "--checkpoint-every", "1"]
    if backend == "processes":
        cmd += ["--workers", "2"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def wait_rows(out, n, proc, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        table = out / "generations.csv"
        if (out / "checkpoint.json").exists() and table.exists() and len(table.read_text().splitlines()) > n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    raise AssertionError("the run did not get going")

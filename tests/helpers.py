"""Settings and helpers shared by the tests: tiny runs and specs, the command's one-line answers, run
directories made, snapshotted and trained in a subprocess to be killed."""

import atexit
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
from filelock import FileLock

import morphgen
from morphgen.cli import main as cli_main

GYMNASIUM = {
    "bipedal": ("BipedalWalker-v3", {}),
    "walker2d": ("Walker2d-v5", {"healthy_reward": 0.0, "healthy_z_range": (0.8, 6.0)}),
    "ant": (
        "Ant-v5",
        {"healthy_reward": 0.0, "healthy_z_range": (0.2, 5.0), "include_cfrc_ext_in_observation": False},
    ),
    "hopper": ("Hopper-v5", {}),
    "halfcheetah": ("HalfCheetah-v5", {}),
    "swimmer": ("Swimmer-v5", {}),
    "humanoid": ("Humanoid-v5", {f"include_{part}_in_observation": False for part in ("cinert", "cvel", "cfrc_ext")}),
}
"""Each built-in task's gymnasium environment and the settings that make it the task's default body
(the task's own episode settings): at the default morphology the two step alike."""
MUJOCO = tuple(name for name in GYMNASIUM if name != "bipedal")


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


_CACHE: list[Path] = []


def built_once(into: Path, key: str, build: Callable[[Path], object], name: str | None = None) -> Path:
    """``into / name`` (``key`` by default): a copy of the directory ``build(path)`` makes, made once
    per test session for each ``key`` however many workers ask (the first builds it under a lock, the
    others wait), so that a test may change its copy. ``into`` is a new folder directly in pytest's
    base folder (``tmp_path``, ``tmp_path_factory.mktemp``); a run or experiment directory names no
    path of its own."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = into.parent.parent  # the session's folder, above each worker's own
    else:
        if not _CACHE:
            _CACHE.append(Path(tempfile.mkdtemp(prefix="morphgen-tests-")))
            atexit.register(shutil.rmtree, _CACHE[0], ignore_errors=True)
        root = _CACHE[0]
    made = root / f"built-{key}"
    with FileLock(f"{made}.lock"):
        if not made.exists():
            building = root / f"building-{key}"
            shutil.rmtree(building, ignore_errors=True)
            build(building)
            building.rename(made)
    shutil.copytree(made, into / (name or key))
    return into / (name or key)


def run_dir(tmp_path, name="run", generations=4):
    """A finished ``tiny_run`` of ``generations`` in ``tmp_path/name``, for a test to read or damage."""

    def train(out):
        morphgen.train(tiny_run(generations=generations), out=out, progress=False)

    return built_once(tmp_path, f"run-{generations}", train, name)


def snapshot(path):
    return {p.relative_to(path): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


STACKS_ON_ABORT = {**os.environ, "PYTHONFAULTHANDLER": "1"}
"""The environment of a command a test stops: on SIGABRT it prints where each thread is (``ended``)."""


def spawn_train(out, generations=400, backend="serial"):
    cmd = [sys.executable, "-m", "morphgen.cli", "train", "--out", str(out), "--generations", str(generations)]
    cmd += ["--max-steps", "200", "--popsize", "6", "--backend", backend, "--quiet", "--checkpoint-every", "1"]
    if backend == "processes":
        cmd += ["--workers", "2"]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, env=STACKS_ON_ABORT
    )


def ended(proc: subprocess.Popen, timeout: float = 60) -> str:
    """The stderr of ``proc`` (started with ``STACKS_ON_ABORT``) once it has ended after a stop; if it
    has not ended within ``timeout`` seconds, a failure showing where each of its threads was."""
    try:
        return proc.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        stacks = proc.communicate(timeout=30)[1]
        pytest.fail(f"the command did not end within {timeout} s of its stop; where its threads were:\n{stacks}")


def wait_rows(out, n, proc, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        table = out / "generations.csv"
        if (out / "checkpoint.json").exists() and table.exists() and len(table.read_text().splitlines()) > n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    raise AssertionError("the run did not get going")

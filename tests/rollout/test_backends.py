"""Evaluation engine: batched = one at a time, every backend alike, faults survived, bad input refused fast."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest
from helpers import table

import morphgen
from morphgen import tasks
from morphgen.controller import Controller
from morphgen.errors import ConfigError
from morphgen.rollout import EnvPool, EpisodeBatch, backends, run_batch
from morphgen.rollout.backends.processes import ProcessBackend
from morphgen.rollout.backends.ray_cluster import RayBackend


def mixed_batch(task_name, k=9, cap=120, seed=0):
    """Candidates on several morphologies; large weights so that some episodes end early."""
    task = tasks.get(task_name)
    ctl = Controller(task.obs_dim, task.act_dim)
    rng = np.random.default_rng(seed)
    grid = task.validation_set()
    morphs = grid[rng.integers(len(grid), size=k)]
    weights = rng.normal(0, 0.8, size=(k, ctl.n_weights))
    return EpisodeBatch(task_name, ctl, morphs, weights, rng.integers(0, 2**31, size=k), cap)


@pytest.mark.parametrize(("task", "some_end_early"), [("bipedal", True), ("walker2d", True), ("ant", True)])
def test_batched_rollout_equals_one_env_at_a_time(task, some_end_early):
    batch = mixed_batch(task)
    together = run_batch(batch, EnvPool())
    alone = [run_batch(batch.rows(i, i + 1), EnvPool()) for i in range(len(batch))]
    assert np.array_equal(together.returns, np.concatenate([a.returns for a in alone]))
    assert np.array_equal(together.lengths, np.concatenate([a.lengths for a in alone]))
    assert (len(set(together.lengths.tolist())) > 1) == some_end_early, "finished episodes leave the batch"


def test_reused_environments_give_the_same_episodes():
    batch = mixed_batch("bipedal", seed=3)
    pool = EnvPool()
    first = run_batch(batch, pool)
    run_batch(mixed_batch("bipedal", seed=4), pool)
    again = run_batch(batch, pool)
    assert np.array_equal(first.returns, again.returns) and np.array_equal(first.lengths, again.lengths)


def test_policy_matches_the_network_formula():
    ctl = Controller(5, 3, hidden=4)
    w = np.random.default_rng(1).normal(size=(2, ctl.n_weights))
    obs = np.random.default_rng(2).normal(size=(2, 5))
    policy = ctl.policy(w)
    policy.obs[:, 0] = obs
    got = policy.act(2).copy()
    linear = Controller(5, 3, hidden=4, hidden_activation="identity").policy(w)
    linear.obs[:, 0] = obs
    got_linear = linear.act(2).copy()
    for k in range(2):
        w1, b1 = w[k, :20].reshape(5, 4), w[k, 20:24]
        w2, b2 = w[k, 24:36].reshape(4, 3), w[k, 36:]
        assert np.allclose(got[k], np.tanh(np.tanh(obs[k] @ w1 + b1) @ w2 + b2))
        assert np.allclose(got_linear[k], np.tanh((obs[k] @ w1 + b1) @ w2 + b2))
    assert not np.allclose(got, got_linear)


def run_cfg(backend, **ev):
    return {
        "task": "bipedal",
        "seed": 11,
        "generations": 3,
        "schedule": {"name": "bandit"},
        "optimizer": {"popsize": 6},
        "rollout": {"backend": backend, "workers": 2, "max_steps": 60, **ev},
    }


@pytest.mark.slow
@pytest.mark.ray
def test_serial_processes_and_ray_give_identical_tables(tmp_path):
    for name in ("serial", "processes", "ray"):
        morphgen.train(run_cfg(name), out=tmp_path / name, progress=False)
    serial = table(tmp_path / "serial")
    pd.testing.assert_frame_equal(serial, table(tmp_path / "processes"), check_exact=True)
    pd.testing.assert_frame_equal(serial, table(tmp_path / "ray"), check_exact=True)


@pytest.mark.parametrize("task", ["walker2d", pytest.param("bipedal", marks=pytest.mark.slow)])
def test_threads_processes_and_serial_give_the_same_generations_and_generalists(tmp_path, task):
    for name in ("serial", "threads", "processes"):
        morphgen.train({**run_cfg(name), "task": task, "generations": 2}, out=tmp_path / name, progress=False)
    serial = table(tmp_path / "serial")
    for name in ("threads", "processes"):
        pd.testing.assert_frame_equal(serial, table(tmp_path / name), check_exact=True)
        generalists = (tmp_path / name / "generalists.npz").read_bytes()
        assert generalists == (tmp_path / "serial" / "generalists.npz").read_bytes()


class KillOneWorker(ProcessBackend):
    """Kills a worker while the first large batch is running."""

    kills_seen: ClassVar[list[int]] = []

    def run(self, batch):
        if len(batch) < 30 or KillOneWorker.kills_seen:
            return super().run(batch)
        restarts = self.restarts
        victim = self.worker_pids()[0]
        threading.Timer(0.15, os.kill, (victim, signal.SIGKILL)).start()
        result = super().run(batch)
        assert self.restarts == restarts + 1, "the worker died during this batch and was replaced"
        KillOneWorker.kills_seen.append(victim)
        return result


@pytest.mark.slow
def test_killing_a_worker_mid_generation_changes_nothing(tmp_path, monkeypatch):
    cfg = run_cfg("processes", max_steps=300)
    morphgen.train(cfg, out=tmp_path / "clean", progress=False)
    monkeypatch.setattr(backends, "start_checked", lambda name, workers, address: KillOneWorker(workers or 2))
    morphgen.train(cfg, out=tmp_path / "faulty", progress=False)
    assert KillOneWorker.kills_seen, "a worker was killed"
    pd.testing.assert_frame_equal(table(tmp_path / "clean"), table(tmp_path / "faulty"), check_exact=True)


def test_a_worker_killed_between_batches_is_replaced():
    backend = ProcessBackend(2)
    try:
        batch = mixed_batch("walker2d", k=6, cap=40)
        first = backend.run(batch)
        victim = backend.worker_pids()[1]
        os.kill(victim, signal.SIGKILL)
        time.sleep(0.2)
        again = backend.run(batch)
        assert victim not in backend.worker_pids()
        assert np.array_equal(first.returns, again.returns)
    finally:
        backend.close()


def test_worker_errors_are_reported_not_retried_and_leave_no_stale_results():
    backend = ProcessBackend(2)
    try:
        good = mixed_batch("walker2d", k=8, cap=40)
        # the last row asks for an impossible body, which fails in whichever worker gets it
        morphs = good.morphologies.copy()
        morphs[-1, 0] = 0.0
        bad = EpisodeBatch("walker2d", good.controller, morphs, good.weights, good.seeds, 40)
        with pytest.raises(ValueError, match="morphology parameter 'thigh'"):
            backend.run(bad)
        assert backend.restarts == 0
        again = backend.run(good)
        assert np.array_equal(again.returns, run_batch(good, EnvPool()).returns)
    finally:
        backend.close()


def test_unanswered_ray_address_fails_fast_before_any_generation(tmp_path):
    start = time.monotonic()
    with pytest.raises(ValueError, match="rollout.ray_address: no Ray cluster answers at 127.0.0.1:9"):
        morphgen.train(run_cfg("ray", ray_address="127.0.0.1:9"), out=tmp_path / "run", progress=False)
    assert time.monotonic() - start < 10
    assert not (tmp_path / "run").exists()
    with pytest.raises(ValueError, match="'auto' or HOST:PORT"):
        morphgen.train(run_cfg("ray", ray_address="nowhere"), out=tmp_path / "run", progress=False)


@pytest.mark.parametrize(
    ("ev", "match"),
    [
        ({"backend": "fibres"}, "rollout.backend: unknown backend 'fibres'; allowed: serial, threads, processes, ray"),
        ({"workers": 0}, "rollout.workers must be an integer >= 1, got 0"),
        ({"backend": "processes", "ray_address": "auto"}, "ray_address is only used with rollout.backend = 'ray'"),
    ],
)
def test_bad_backend_settings_are_refused_before_work(tmp_path, ev, match):
    with pytest.raises(ConfigError, match=match):
        morphgen.train({**run_cfg("serial"), "rollout": ev}, out=tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def _ray_task_pids() -> list[int]:
    """Processes whose title says they are running a morphgen slice as a Ray task."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as fh:
                    if fh.read().startswith(b"ray::_run_slice"):
                        pids.append(int(entry))
            except OSError:
                continue
    return pids


class KillOneRayWorker(RayBackend):
    """Kills the Ray worker process of a running slice during the first large batch."""

    killed: ClassVar[list[int]] = []

    def run(self, batch):
        if len(batch) < 30 or KillOneRayWorker.killed:
            return super().run(batch)

        def kill_one():
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline:
                pids = _ray_task_pids()
                if pids:
                    os.kill(pids[0], signal.SIGKILL)
                    KillOneRayWorker.killed.append(pids[0])
                    return
                time.sleep(0.01)

        killer = threading.Thread(target=kill_one)
        killer.start()
        result = super().run(batch)
        killer.join()
        return result


@pytest.mark.slow
@pytest.mark.ray
def test_a_ray_worker_lost_mid_generation_changes_nothing(tmp_path, monkeypatch):
    cfg = run_cfg("ray", max_steps=300)
    morphgen.train(run_cfg("serial", max_steps=300), out=tmp_path / "clean", progress=False)
    monkeypatch.setattr(backends, "start_checked", lambda name, workers, address: KillOneRayWorker(workers or 2))
    morphgen.train(cfg, out=tmp_path / "faulty", progress=False)
    assert KillOneRayWorker.killed, "a Ray worker was killed while running a slice"
    pd.testing.assert_frame_equal(table(tmp_path / "clean"), table(tmp_path / "faulty"), check_exact=True)


@pytest.mark.slow
def test_a_live_worker_carries_the_simulators_not_torch(tmp_path):
    script = tmp_path / "like_the_console_script.py"
    script.write_text(
        "import json, sys\n"
        "import numpy as np\n"
        "from morphgen.evolution.training import train  # what `morphgen train` imports: the training loop, torch\n"
        "from morphgen import tasks\n"
        "from morphgen.controller import Controller\n"
        "from morphgen.rollout import EpisodeBatch\n"
        "from morphgen.rollout.backends.processes import ProcessBackend\n"
        "if __name__ == '__main__':\n"
        "    assert 'torch' in sys.modules\n"
        "    backend = ProcessBackend(2)\n"
        "    for name in tasks.names():\n"
        "        task = tasks.get(name)\n"
        "        ctl = Controller(task.obs_dim, task.act_dim)\n"
        "        w = np.zeros((4, ctl.n_weights))\n"
        "        backend.run(EpisodeBatch(name, ctl, np.tile(task.defaults, (4, 1)), w, np.arange(4), 10))\n"
        "    print(json.dumps(backend.worker_modules()))\n"
        "    backend.close()\n"
    )
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    workers = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(workers) == 2
    for modules in workers:
        assert {"gymnasium", "mujoco", "Box2D"} <= set(modules)
        assert not {"torch", "evotorch", "pandas", "ray"} & set(modules)


def test_starting_workers_changes_nothing_another_thread_can_see():
    main = sys.modules["__main__"]
    seen: list[bool] = []
    stop = threading.Event()

    def look() -> None:
        while not stop.is_set():
            seen.append(sys.modules["__main__"] is main)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can
    watcher = threading.Thread(target=look)
    watcher.start()
    try:
        backend = ProcessBackend(2)
        backend.run(mixed_batch("bipedal", k=4, cap=10))
        backend.close()
    finally:
        stop.set()
        watcher.join()
        sys.setswitchinterval(interval)
    assert seen and all(seen), f"__main__ was replaced in {seen.count(False)} of {len(seen)} looks"


def test_the_ray_backend_without_ray_installed_is_one_line_naming_the_extra(tmp_path, monkeypatch, capsys):
    import importlib.util

    from morphgen.cli import main as cli_main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    needs = "rollout.backend = 'ray' needs ray, which is not installed: pip install 'morphgen[ray]'"
    for argv in (
        ["train", "--backend", "ray", "--generations", "1", "--out", str(tmp_path / "run")],
        ["experiment", "run", "--preset", "quick", "--backend", "ray", "--out", str(tmp_path / "exp")],
    ):
        assert cli_main(argv) == 2
        err = capsys.readouterr().err
        assert err == f"morphgen: error: {needs}\n", err
    assert not (tmp_path / "run").exists() and not (tmp_path / "exp").exists()

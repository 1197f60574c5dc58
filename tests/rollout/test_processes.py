"""Where episodes run, as a user's script meets it: no main guard, workers dying at start-up, inside a pool."""

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from helpers import tiny_run

import morphgen
from morphgen.controller import Controller
from morphgen.errors import WorkerError
from morphgen.rollout import EpisodeBatch
from morphgen.rollout.backends.processes import ProcessBackend


@pytest.mark.slow
def test_a_script_without_the_main_guard_runs_on_the_processes_backend(tmp_path):
    script = tmp_path / "study.py"
    script.write_text(
        textwrap.dedent(
            f"""
            import morphgen
            morphgen.train(task="bipedal", generations=2, seed=1, out={str(tmp_path / "r")!r}, progress=False,
                           optimizer={{"popsize": 4}},
                           rollout={{"backend": "processes", "workers": 2, "max_steps": 30}})
            print("finished")
            """
        )
    )
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count("finished") == 1
    assert len(morphgen.load_run(tmp_path / "r").generations) == 2


def tiny_batch(k=4):
    ctl = Controller(24, 4)
    rng = np.random.default_rng(0)
    return EpisodeBatch(
        "bipedal", ctl, np.tile([8.0, 34.0], (k, 1)), rng.normal(size=(k, ctl.n_weights)), np.arange(k), 20
    )


def test_workers_that_die_at_start_up_stop_the_run(monkeypatch):
    spawn = ProcessBackend._spawn

    def dying():
        worker = spawn()
        worker.process.kill()
        worker.process.wait()
        return worker

    monkeypatch.setattr(ProcessBackend, "_spawn", staticmethod(dying))
    backend = ProcessBackend(workers=2)
    start = time.time()
    with pytest.raises(WorkerError, match="died before answering 3 times in a row"):
        backend.run(tiny_batch())
    assert time.time() - start < 30
    backend.close()


@pytest.mark.slow
def test_the_processes_backend_runs_inside_a_multiprocessing_pool_worker(tmp_path):
    script = f"""
import multiprocessing as mp
import morphgen

def one(seed):
    data = {tiny_run(generations=1)!r}
    data["rollout"] = {{"backend": "processes", "workers": 2, "max_steps": 10}}
    return morphgen.train({{**data, "seed": seed}}, out=r"{tmp_path}/run-%d" % seed, progress=False).generations

if __name__ == "__main__":
    with mp.get_context("fork").Pool(1) as pool:
        print(pool.map(one, [0]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("[1]"), proc.stderr[-2000:]

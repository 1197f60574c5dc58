"""Same numbers on any machine: runs under other CPU kernels, workers under other kernels, resume checks."""

import json
import os
import subprocess
import sys
from decimal import Decimal, localcontext
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import tiny_run

import morphgen
from morphgen.core import fixedmath, kernels
from morphgen.errors import ReproducibilityError

pytestmark = pytest.mark.kernels  # most run in subprocesses under other math kernels

# Each the way a machine with other CPU features would choose its kernels (numpy's SIMD level,
# OpenBLAS's core, torch's ATen capability, MKL's instruction set). Each value of each variable is in
# one of the two: were any to change a number, that run would differ from the default's.
NPY_BASELINE = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"
KERNEL_CHOICES = {
    "default": {},
    "avx2-haswell": {
        "OPENBLAS_CORETYPE": "Haswell",
        "ATEN_CPU_CAPABILITY": "avx2",
        "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    },
    "baseline-prescott": {
        "OPENBLAS_CORETYPE": "Prescott",
        "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
        "NPY_DISABLE_CPU_FEATURES": NPY_BASELINE,
    },
}
KERNEL_VARIABLES = {key for env in KERNEL_CHOICES.values() for key in env} | {"GLIBC_TUNABLES"}

TRAIN_ALL_TASKS = """
import sys, morphgen
for task in ("bipedal", "walker2d", "ant"):
    morphgen.train(
        task=task, seed=5, generations=2, checkpoint_every=1, out=f"{sys.argv[1]}/{task}", progress=False,
        schedule={"name": "beta"}, optimizer={"popsize": 5},
        rollout={"backend": "serial", "max_steps": 80},
    )
morphgen.train(  # a wider space: designs, and the curriculum's order decided from main effects on one
    task="walker2d", seed=5, generations=3, checkpoint_every=1, out=f"{sys.argv[1]}/walker2d-3d", progress=False,
    space={"thigh_left": {}, "thigh_right": {}, "foot": {}}, optimizer={"popsize": 5},
    schedule={"name": "feature-curriculum", "decide_after": 1, "horizon": 3},
    rollout={"backend": "serial", "max_steps": 80},
)
"""


def _environment(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in KERNEL_VARIABLES and k not in kernels.PINNED}
    return {**env, **extra}


def _same_run(a: Path, b: Path) -> None:
    pd.testing.assert_frame_equal(
        pd.read_csv(a / "generations.csv").drop(columns=["wall_s"]),
        pd.read_csv(b / "generations.csv").drop(columns=["wall_s"]),
        check_exact=True,
    )
    with np.load(a / "generalists.npz") as x, np.load(b / "generalists.npz") as y:
        assert sorted(x.files) == sorted(y.files)
        for name in x.files:
            assert x[name].tobytes() == y[name].tobytes(), name


@pytest.fixture(scope="module")
def runs_under_each_kernel_choice(tmp_path_factory):
    root = tmp_path_factory.mktemp("kernels")
    procs = {
        name: subprocess.Popen(
            [sys.executable, "-c", TRAIN_ALL_TASKS, str(root / name)],
            env=_environment(**extra),
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, extra in KERNEL_CHOICES.items()
    }
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, f"{name}: {err}"
    return root


@pytest.mark.slow
@pytest.mark.parametrize("task", ["bipedal", "walker2d", "ant", "walker2d-3d"])
@pytest.mark.parametrize("choice", [c for c in KERNEL_CHOICES if c != "default"])
def test_a_run_is_byte_identical_whichever_kernels_the_cpu_would_pick(runs_under_each_kernel_choice, choice, task):
    root = runs_under_each_kernel_choice
    _same_run(root / "default" / task, root / choice / task)


def _small(backend: str) -> dict:
    rollout = {"backend": backend, "workers": 2, "max_steps": 150}
    return tiny_run(task="walker2d", seed=4, generations=2, schedule={"name": "beta"}, rollout=rollout)


@pytest.mark.slow
@pytest.mark.ray
def test_workers_started_under_other_kernels_give_the_serial_table(tmp_path, monkeypatch):
    morphgen.train(_small("serial"), out=tmp_path / "serial", progress=False)
    # Workers inherit the environment as they start; this process's numpy and BLAS are already chosen.
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Prescott")
    monkeypatch.setenv("NPY_DISABLE_CPU_FEATURES", NPY_BASELINE)
    for backend in ("processes", "ray"):
        morphgen.train(_small(backend), out=tmp_path / backend, progress=False)
        _same_run(tmp_path / "serial", tmp_path / backend)


NO_FMA = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F"
"""glibc's non-FMA sin, exp, pow, ..., as on a CPU without FMA."""


@pytest.mark.slow
@pytest.mark.ray
def test_a_ray_node_whose_c_library_rounds_otherwise_refuses_its_episodes(tmp_path, monkeypatch):
    monkeypatch.setenv("GLIBC_TUNABLES", NO_FMA)  # the local Ray's worker processes start with it
    with pytest.raises(ReproducibilityError, match=r"^Ray node .* rounds sin, exp, pow, .* otherwise than the driver"):
        morphgen.train(_small("ray"), out=tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def _cli(*args: object, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "morphgen.cli", *map(str, args)],
        env=_environment(**env),
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.slow
def test_a_resume_where_the_c_library_rounds_otherwise_is_refused_in_one_line(tmp_path):
    run = tmp_path / "run"
    morphgen.train(tiny_run(task="walker2d", generations=2), out=run, progress=False)
    refused = _cli("train", "--resume", run, "--generations", "3", GLIBC_TUNABLES=NO_FMA)
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1 and "libm_fingerprint" in refused.stderr, refused.stderr
    assert "its numbers would differ" in refused.stderr and "--accept-kernel-change" in refused.stderr
    assert len(morphgen.load_run(run).generations) == 2
    morphgen.train(resume=run, generations=3, progress=False)  # here, where it was made
    assert len(morphgen.load_run(run).generations) == 3


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda cfg: cfg.pop("kernels"), "did not pin its math kernels"),
        (lambda cfg: cfg["kernels"].update(torch_cpu_capability="AVX512"), "torch_cpu_capability = 'AVX512'"),
        (lambda cfg: cfg["kernels"].update(mkl_cbwr=None), "mkl_cbwr = None"),
    ],
)
def test_a_run_recorded_with_other_kernels_is_not_continued(tmp_path, edit, match):
    run = tmp_path / "run"
    morphgen.train(_small("serial"), out=run, progress=False)
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["kernels"] == kernels.record()
    edit(cfg)
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ReproducibilityError, match=match):
        morphgen.train(resume=run, generations=3, progress=False)
    assert len(morphgen.load_run(run).generations) == 2


def _train_code(out: Path) -> str:
    return (
        f"morphgen.train(task='bipedal', generations=1, optimizer={{'popsize': 4}}, out=r'{out}', "
        "rollout={'backend': 'serial', 'max_steps': 20}, progress=False)"
    )


@pytest.mark.slow
def test_torch_used_before_morphgen_is_refused_and_torch_merely_imported_is_pinned(tmp_path):
    used = f"import torch; torch.ones(3).sum(); import morphgen; {_train_code(tmp_path / 'used')}"
    proc = subprocess.run([sys.executable, "-c", used], env=_environment(), capture_output=True, text=True)
    assert proc.returncode != 0 and "import morphgen before using torch" in proc.stderr
    assert not (tmp_path / "used").exists()
    imported = f"import torch; import morphgen; {_train_code(tmp_path / 'imported')}; "
    imported += "print(torch.backends.cpu.get_cpu_capability())"
    proc = subprocess.run([sys.executable, "-c", imported], env=_environment(), capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == "DEFAULT", proc.stderr


def _true_tanh(x: float) -> float:
    with localcontext() as ctx:
        ctx.prec = 60
        e = (2 * Decimal(x)).exp()
        return float((e - 1) / (e + 1))


def test_fixed_tanh_is_within_two_units_in_the_last_place_of_the_true_value():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 3, 3000), rng.normal(0, 1e-3, 500), np.linspace(-21, 21, 2001)])
    got = fixedmath.tanh(x)
    true = np.array([_true_tanh(v) for v in x])
    ulps = np.abs(got - true) / np.spacing(np.abs(true))
    assert ulps.max() <= 2
    special = fixedmath.tanh(np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 25.0]))
    assert special[:4].tolist() == [0.0, 0.0, 1.0, -1.0] and np.signbit(special[1]) and not np.signbit(special[0])
    assert np.isnan(special[4]) and special[5] == 5e-324 and special[6] == 1.0


def test_fixed_order_sums_add_first_to_last_and_single_values_by_halving():
    t = [1e16, 1.0, 1.0, -1e16, 1.0]  # the order decides what survives rounding
    slices = np.array([[v, 2 * v] for v in t])[:, None, :]  # slices of two: added first to last
    assert fixedmath.sum_leading(slices)[0].tolist() == [sum(t), sum(2 * v for v in t)] == [1.0, 2.0]
    # single values: [0] += [3], [1] += [4]; then [0] += [2]; then [0] += [1]
    halved = ((t[0] + t[3]) + t[2]) + (t[1] + t[4])
    assert fixedmath.sum_leading(np.array(t)[:, None])[0] == halved == 3.0


def test_a_policy_row_acts_the_same_in_any_batch():
    ctl = morphgen.tasks.get("ant")
    from morphgen.controller import Controller

    net = Controller(ctl.obs_dim, ctl.act_dim, hidden=20)
    rng = np.random.default_rng(3)
    w, obs = rng.normal(0, 0.5, (40, net.n_weights)), rng.normal(0, 2, (40, ctl.obs_dim))
    batch = net.policy(w)
    batch.obs[:, 0] = obs
    together = batch.act(40).copy()
    for k in (0, 17, 39):
        alone = net.policy(w[k : k + 1])
        alone.obs[:, 0] = obs[k]
        assert alone.act(1)[0].tobytes() == together[k].tobytes()


@pytest.mark.slow
def test_box2d_episodes_do_not_depend_on_the_c_librarys_fma_variants(tmp_path):
    # Box2D is scalar SSE float32 without FMA; numpy's uniform draws call no libm: the whole bipedal run matches.
    code = (
        "import sys, morphgen; morphgen.train(task='bipedal', seed=2, generations=2, schedule='uniform', "
        "optimizer={'popsize': 4}, rollout={'backend': 'serial', 'max_steps': 200}, out=sys.argv[1], progress=False)"
    )
    for name, extra in (("default", {}), ("no-fma", {"GLIBC_TUNABLES": NO_FMA})):
        subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], env=_environment(**extra), check=True)
    _same_run(tmp_path / "default", tmp_path / "no-fma")
    fingerprints = {
        json.loads((tmp_path / n / "config.json").read_text())["kernels"]["libm_fingerprint"]
        for n in ("default", "no-fma")
    }
    assert len(fingerprints) == 2, "the record still tells the two C libraries apart"


@pytest.mark.slow
def test_a_run_scored_where_the_c_library_rounds_otherwise_is_refused_unless_the_change_is_accepted(tmp_path):
    run = tmp_path / "run"
    morphgen.train(tiny_run(task="walker2d", generations=1), out=run, progress=False)
    refused = _cli("score", run, "--backend", "serial", "--quiet", GLIBC_TUNABLES=NO_FMA)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
    assert f"cannot score {run} here" in refused.stderr and "--accept-kernel-change" in refused.stderr
    assert not (run / "scores.csv").exists() and not morphgen.load_run(run).mixes_kernels
    accepted = _cli("score", run, "--backend", "serial", "--quiet", "--accept-kernel-change", GLIBC_TUNABLES=NO_FMA)
    assert accepted.returncode == 0, accepted.stderr
    loaded = morphgen.load_run(run)
    assert loaded.mixes_kernels and loaded.config["scored_with"]["libm_fingerprint"] != kernels.libm_fingerprint()
    assert len(pd.read_csv(run / "scores.csv")) > 0


@pytest.mark.slow
def test_a_run_recorded_with_other_kernels_continues_when_the_change_is_accepted_and_records_it(tmp_path):
    run = tmp_path / "run"
    morphgen.train(tiny_run(generations=2), out=run, progress=False)
    cfg = json.loads((run / "config.json").read_text())
    other = {**cfg["kernels"], "torch_cpu_capability": "AVX512"}
    (run / "config.json").write_text(json.dumps({**cfg, "kernels": other}))
    with pytest.raises(ReproducibilityError, match="torch_cpu_capability = 'AVX512'.*--accept-kernel-change"):
        morphgen.train(resume=run, generations=3, progress=False)
    morphgen.train(resume=run, generations=3, progress=False, accept_kernel_change=True)
    loaded = morphgen.load_run(run)
    assert len(loaded.generations) == 3 and loaded.mixes_kernels
    assert loaded.config["kernel_history"] == [
        {"from_generation": 0, "kernels": other},
        {"from_generation": 2, "kernels": kernels.record()},
    ]
    morphgen.train(resume=run, generations=4, progress=False)  # this machine's record is the run's now
    assert morphgen.load_run(run).config["kernel_history"][-1]["from_generation"] == 2
    with pytest.raises(morphgen.errors.ConfigError, match="applies to a resumed run only"):
        morphgen.train(tiny_run(), out=tmp_path / "new", accept_kernel_change=True)


EFFECTS_8D = """
import numpy as np
from morphgen import tasks
from morphgen.space import decomposition
space = {f"{part}_{k}": {} for k in range(1, 5) for part in ("upper_leg", "lower_leg")}
task = tasks.spaced("ant", {**space, "set_size": 96})  # optimised designs of 96: seconds fewer than 256
points = task.train_set()
values = np.sin(3 * points).sum(axis=1) + points[:, 0] * points[:, 5]
found = decomposition.effects(points, values, task.train_low, task.train_high)
for key in ("main", "total", "main_ci", "total_ci"):
    print(found[key].tobytes().hex())
print(repr(found["q2"]), found["degree"], found["terms"], repr(found["unexplained"]))
print(task.sets_csv().hex(), task.designs_csv().hex())
"""


@pytest.mark.slow
def test_main_and_total_effects_on_a_design_are_the_same_bits_under_every_kernel_choice():
    """The feature curriculum's "auto" order in a wider space ranks its parameters by these."""
    outs = {
        name: subprocess.run(
            [sys.executable, "-c", EFFECTS_8D], env=_environment(**extra), capture_output=True, text=True, check=True
        ).stdout
        for name, extra in KERNEL_CHOICES.items()
    }
    assert len(set(outs.values())) == 1, outs


TERRAIN_GROUND = """
from morphgen import tasks
env = tasks.get("ant").make_env({"terrain_roughness": 0.1, "hill_height": 1.0})
env.reset(seed=11)
print(env.model.hfield_data.tobytes().hex())
"""


@pytest.mark.slow
def test_the_terrain_s_ground_is_the_same_bits_under_every_kernel_choice():
    """A seeded episode's ground is part of its numbers: no SIMD variant may draw another."""
    outs = {
        name: subprocess.run(
            [sys.executable, "-c", TERRAIN_GROUND],
            env=_environment(**extra),
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        for name, extra in KERNEL_CHOICES.items()
    }
    assert len(set(outs.values())) == 1 and len(next(iter(outs.values()))) > 1000

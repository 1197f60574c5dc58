"""The MuJoCo Warp engine on warp's CPU device: C MuJoCo's episodes within float32, each body of a
mixed batch what it gives alone, a run's files whatever shares its batch, a tiny study end to end.

The tests share one process (``xdist_group``), which compiles warp's kernels once."""

import mujoco
import numpy as np
import pytest
import torch
from helpers import cli, table, tiny_run

import morphgen
from morphgen import config as cfgmod
from morphgen import experiment, tasks
from morphgen.errors import ConfigError, ReproducibilityError
from morphgen.evolution import lockstep, training
from morphgen.rollout import EnvPool, EpisodeBatch, backends, run_batch
from morphgen.rollout.warp_engine import DeviceEpisodes
from morphgen.tasks.stepping import OneByOne

pytest.importorskip("mujoco_warp")
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("warp")]

STEPS = 20
TOLERANCE = {"obs": 2e-3, "reward": 2e-3}
"""How far a default body's observations and rewards on warp (float32) may be from C MuJoCo's
(float64) over ``STEPS`` control steps under random actions (measured: docs/speed.md)."""


def _envs(task, body, solver):
    envs = [task.make_env(morphology=body) for _ in range(2)]
    for env in envs:
        if solver is not None:
            env.model.opt.solver = solver
    return envs


@pytest.mark.parametrize(
    ("name", "solver"),
    [("walker2d", None), ("ant", None), ("hopper", None), ("humanoid", mujoco.mjtSolver.mjSOL_NEWTON)],
    ids=["walker2d", "ant", "hopper", "humanoid-with-newton"],
)
def test_default_bodies_follow_c_mujoco_within_float32_for_20_control_steps(name, solver):
    task = tasks.get(name)
    body = task.morphology(task.defaults)
    c_envs, w_envs = (_envs(task, body, solver) for _ in range(2))  # humanoid: PGS, which warp has not
    c, w = OneByOne(c_envs), DeviceEpisodes(w_envs, "cpu")
    obs_c = np.zeros((2, task.obs_dim))
    c.reset([1, 2], obs_c)
    obs_w = w.reset([1, 2], np.zeros((2, task.obs_dim)))
    assert np.allclose(obs_c, obs_w.numpy(), atol=1e-6)
    rng, alive = np.random.default_rng(0), torch.ones(2, dtype=torch.bool)
    worst = []
    for _ in range(STEPS):
        actions = rng.uniform(-1, 1, (2, task.act_dim))
        (r_c, d_c), (obs_w, r_w, d_w) = c.step(actions, obs_c), w.step(w.tensor(actions), alive)
        worst.append((np.abs(obs_c - obs_w.numpy()).max(), np.abs(r_c - r_w.numpy()).max()))
        assert np.array_equal(d_c, d_w.numpy())
    obs_gap, reward_gap = np.max(worst, axis=0)
    assert 0 < obs_gap < TOLERANCE["obs"] and reward_gap < TOLERANCE["reward"]  # float32, not float64


def test_each_body_of_a_mixed_batch_gets_what_it_gets_alone():
    task = tasks.get("walker2d")
    controller = cfgmod.plan({"task": "walker2d"}).network
    bodies = task.full(np.array([task.train_low, task.defaults[: len(task.train_low)], task.train_high]))
    weights = np.random.default_rng(1).normal(0, 0.3, (3, controller.n_weights))
    pool = EnvPool()

    def batch(rows):
        return EpisodeBatch(
            "walker2d", controller, bodies[rows], weights[rows], np.array(rows) + 5, 8, engine="warp", device="cpu"
        )

    mixed = run_batch(batch([0, 1, 2]), pool)
    alone = [run_batch(batch([i]), pool) for i in range(3)]
    assert np.array_equal(mixed.returns, np.concatenate([a.returns for a in alone]))
    assert np.array_equal(mixed.lengths, np.concatenate([a.lengths for a in alone]))
    assert len(set(mixed.returns.tolist())) == 3  # three bodies, three episodes


def _warp_run(**extra):
    """``tiny_run`` on walker2d and the warp engine's CPU device: 6 validation bodies (the CPU device's
    cost grows with the worlds), 5-step episodes, 3 generations."""
    rollout = {"engine": "warp", "device": "cpu", "max_steps": 5}
    return tiny_run(
        **{"task": "walker2d", "seed": 2, "generations": 3, "rollout": rollout, "space": {"thigh": {}}, **extra}
    )


def test_a_warp_runs_table_is_the_same_whether_0_or_5_other_runs_share_its_batch(tmp_path):
    morphgen.train(_warp_run(), out=tmp_path / "alone", progress=False)
    others = [
        _warp_run(seed=s, schedule=name) for s, name in enumerate(["random", "bandit", "uniform", "beta", "random"])
    ]
    datas = [_warp_run(), *others]
    prepared = [training.prepare_new(cfgmod.plan(d), tmp_path / f"run-{i}") for i, d in enumerate(datas)]
    engine = backends.start("serial")
    lockstep.train_together(prepared, engine)
    assert table(tmp_path / "run-0").equals(table(tmp_path / "alone"))
    assert not table(tmp_path / "run-1").equals(table(tmp_path / "alone"))
    stored = training.read_config(tmp_path / "alone")
    assert stored["rollout"]["engine"] == "warp" and stored["versions"]["mujoco-warp"] != "not installed"


def test_a_tiny_study_trains_scores_and_reports_on_warp(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(
        'name = "tiny-warp"\ntasks = ["walker2d"]\nseeds = [0, 1]\n[run]\ngenerations = 3\ncheckpoint_every = 1\n'
        "[run.optimizer]\npopsize = 4\n[run.rollout]\nmax_steps = 5\n[run.space.thigh]\n"
        '[variants.random]\nschedule = "random"\n'
        '[variants.uniform]\nschedule = "uniform"\n[scoring]\nepisodes = 1\n'
    )
    out = tmp_path / "exp"
    args = ["experiment", "run", str(spec), "--out", str(out), "--engine", "warp", "--set", "rollout.device=cpu"]
    code, err = cli(capsys, *args, "--quiet")
    assert code == 0, err
    assert morphgen.experiment.stored_spec(out).engines == {"walker2d": "warp"}
    code, err = cli(capsys, *args[:5], "--set", "rollout.device=cpu", "--quiet")  # without --engine warp
    assert code == 2 and "engines.walker2d is 'warp' in the stored experiment (the spec leaves it out)" in err
    scores = morphgen.store.read_scores(out / morphgen.store.SCORES)
    assert len(scores) and scores["score"].notna().all() and (out / "report" / "index.html").exists()
    assert "warp" in (out / "report" / "index.html").read_text()


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"task": "bipedal"}, "cannot run the task 'bipedal'"),
        ({"task": "humanoid"}, "PGS solver, which MuJoCo Warp does not have"),
        ({"task": "humanoid", "env": {"include_cvel_in_observation": True}}, "cannot step MorphHumanoid"),
        ({"task": "ant", "space": {"upper_leg": {}, "terrain_roughness": {}}}, "cannot vary terrain_roughness"),
        ({"task": "walker2d", "rollout": {"engine": "warp", "device": "tpu"}}, "rollout.device"),
        ({"task": "walker2d", "rollout": {"engine": "jax"}}, "rollout.engine"),
    ],
)
def test_what_the_engine_cannot_serve_is_one_line(settings, match):
    data = {"rollout": {"engine": "warp", "device": "cpu"}, **settings}
    with pytest.raises(ConfigError, match=match):
        cfgmod.plan(data)


def test_an_overflow_of_the_preallocated_constraints_is_refused_naming_the_body(monkeypatch):
    from morphgen.rollout import warp_engine

    monkeypatch.setattr(warp_engine, "CAPACITY", {"njmax": 1})
    plan = cfgmod.plan(_warp_run())
    batch = EpisodeBatch(
        "walker2d",
        plan.network,
        plan.spaced.full(plan.spaced.validation_set()[:2]),
        np.zeros((2, plan.network.n_weights)),
        np.arange(2),
        30,
        engine="warp",
        device="cpu",
    )
    with pytest.raises(RuntimeError, match=r"overflowed for the bodies at morphologies \(thigh "):
        run_batch(batch, EnvPool())


def test_engine_warp_takes_the_tasks_it_serves_and_says_why_it_leaves_the_others(capsys):
    data, source, base = experiment.spec_data(preset="paper-scheduling", run={"rollout.device": "cpu"})
    spec, kept = experiment.on_engine(experiment.spec_from_dict(data, source, base), data, "warp", source, base)
    assert spec.engines == {"walker2d": "warp", "ant": "warp"}
    assert kept == [
        "bipedal stays on rollout.engine = 'mujoco': rollout.engine = 'warp' cannot run the task 'bipedal': "
        "MuJoCo Warp steps MuJoCo models (walker2d, hopper, halfcheetah, swimmer, ant and body files of those)"
    ]
    engines = {r.task: (r.plan.rollout.engine, r.plan.rollout.device) for r in spec.runs()}
    assert engines == {"bipedal": ("mujoco", None), "walker2d": ("warp", "cpu"), "ant": ("warp", "cpu")}
    assert experiment.spec_from_dict(spec.to_dict(), None).engines == spec.engines  # stored, read back
    with pytest.raises(ConfigError, match="engines.humanoid: not a task of this spec"):
        experiment.spec_from_dict({**data, "engines": {"humanoid": "warp"}}, source)


def test_a_resume_on_another_engine_is_refused_unless_accepted_and_then_recorded(tmp_path, capsys):
    run = tmp_path / "run"
    morphgen.train(_warp_run(generations=2), out=run, progress=False)
    with pytest.raises(ReproducibilityError, match=r"cannot continue .* on mujoco: it was computed on warp on cpu"):
        morphgen.train(resume=run, generations=4, rollout={"engine": "mujoco"}, progress=False)
    morphgen.train(resume=run, generations=3, progress=False)  # on warp, as it was
    args = ["train", "--resume", str(run), "--generations", "4", "--engine", "mujoco", "--accept-kernel-change"]
    code, err = cli(capsys, *args, "--quiet")
    assert code == 0, err
    stored = training.read_config(run)
    history = stored["kernel_history"]
    assert [entry["from_generation"] for entry in history] == [0, 3]
    assert history[0]["kernels"]["engine"] == "warp" and "engine" not in history[1]["kernels"]
    assert "engine" not in stored["rollout"] and morphgen.load_run(run).mixes_kernels
    assert len(table(run)) == 4

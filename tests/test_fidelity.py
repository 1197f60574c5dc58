"""Fidelity: no observation encodes the morphology, f is noise-free, and the `authors` profile is their setup."""

import json
import math
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import tiny_run

import morphgen
from morphgen import config as cfgmod
from morphgen import schedules, tasks
from morphgen.controller import Controller
from morphgen.core import seeds
from morphgen.errors import ConfigError
from morphgen.evolution.trainer import Trainer
from morphgen.rollout import backends
from morphgen.store import RunStore
from morphgen.tasks import ant as ant_task

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "authors_models.json").read_text())
WALKERS = [(0.225, 0.25), (0.5, 0.8), (0.3, 0.65), (0.45, 0.3)]
ANTS = [(0.2, 0.4), (1.9, 2.1), (0.5, 1.7), (1.5, 0.7)]


@pytest.mark.parametrize("morph", WALKERS)
def test_walker2d_height_reading_is_relative_to_standing_height(morph):
    env = gym.make("morphgen/Walker2d-v0", morphology=morph)
    obs, _ = env.reset(seed=3)
    assert abs(obs[0] - 1.25) <= 5e-3  # reset noise
    raw = env.unwrapped
    assert raw.is_healthy
    qpos, qvel = raw.data.qpos.copy(), raw.data.qvel.copy()
    standing = raw.data.body("torso").xpos[2]
    qpos[1] = raw.model.qpos0[1] - 0.5
    raw.set_state(qpos, qvel)
    assert raw.data.body("torso").xpos[2] == pytest.approx(standing - 0.5 - (obs[0] - 1.25))
    assert raw._get_obs()[0] == pytest.approx(0.75, abs=5e-3)
    assert not raw.is_healthy, f"{morph}: a walker 0.5 below its standing height must count as fallen"
    env.close()


def _ant_at_rest(env):
    """qpos of the ant resting on its legs: ankles at 30 degrees, the lowest leg tip on the floor."""
    model, data = env.model, env.data
    qpos = model.qpos0.copy()
    qpos[[8, 10, 12, 14]] = np.radians([30, -30, -30, 30])
    qpos[2] = 2.0
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    tips = []
    for _, _, name in ant_task.LEGS:
        geom, size = data.geom(name), model.geom(name).size
        tips.append(geom.xpos[2] - abs(geom.xmat.reshape(3, 3)[2, 2]) * size[1] - size[0])
    lowest = min(tips)
    qpos[2] -= lowest
    return qpos


@pytest.mark.parametrize("morph", ANTS)
def test_ant_height_reading_is_relative_to_standing_height_by_default(morph):
    rel = tasks.get("ant").make_env(morphology=morph)
    default = tasks.get("ant").make_env()
    rel.reset(seed=1)
    default.reset(seed=1)
    rest, rest0 = _ant_at_rest(rel), _ant_at_rest(default)
    rel.set_state(rest, np.zeros(rel.model.nv))
    default.set_state(rest0, np.zeros(default.model.nv))
    assert rel._get_obs()[0] == pytest.approx(default._get_obs()[0], abs=1e-9), "standing reads the same at any size"
    assert rel.is_healthy
    fallen = rest.copy()
    fallen[2] -= 0.5
    rel.set_state(fallen, np.zeros(rel.model.nv))
    assert not rel.is_healthy, f"{morph}: an ant 0.5 below its standing height must count as fallen"
    world = tasks.get("ant").make_env(morphology=morph, height_obs="world")
    world.reset(seed=1)
    world.set_state(rest, np.zeros(world.model.nv))
    assert world._get_obs()[0] == pytest.approx(rest[2])
    for env in (rel, default, world):
        env.close()


def test_default_profile_ant_and_walker_at_default_match_gymnasium_height():
    for env_id, ref_id, kwargs in [
        ("morphgen/Walker2d-v0", "Walker2d-v5", {"healthy_reward": 0.0, "healthy_z_range": (0.8, 6.0)}),
        (
            "morphgen/Ant-v0",
            "Ant-v5",
            {"healthy_reward": 0.0, "healthy_z_range": (0.2, 5.0), "include_cfrc_ext_in_observation": False},
        ),
    ]:
        ours, ref = gym.make(env_id), gym.make(ref_id, **kwargs)
        assert np.array_equal(ours.reset(seed=5)[0], ref.reset(seed=5)[0])
        assert np.array_equal(ours.unwrapped.model.body_pos, ref.unwrapped.model.body_pos)
        assert np.array_equal(ours.unwrapped.model.qpos0, ref.unwrapped.model.qpos0)


def _trainer(tmp_path, mode):
    data = {
        "task": "bipedal",
        "seed": 4,
        "generations": 10,
        "optimizer": {"popsize": 4},
        "rollout": {"backend": "serial", "max_steps": 60, "validation_seeds": mode},
    }
    cfg = cfgmod.plan(data)
    return Trainer(cfg, RunStore(tmp_path), backends.start("serial"))


def test_fixed_validation_seeds_make_f_the_same_at_every_generation(tmp_path):
    fixed = _trainer(tmp_path, "fixed")
    weights = np.random.default_rng(0).normal(0, 0.3, size=fixed.controller.n_weights)
    a, _ = fixed.validate(weights, 0)
    b, _ = fixed.validate(weights, 7)
    assert np.array_equal(a, b)
    noisy = _trainer(tmp_path, "per-generation")
    c, _ = noisy.validate(weights, 0)
    d, _ = noisy.validate(weights, 7)
    assert not np.array_equal(c, d)
    zero = _trainer(tmp_path, "zero")
    assert np.array_equal(zero.validate(weights, 0)[0], zero.validate(weights, 3)[0])


def test_fixed_validation_seeds_differ_between_morphologies_and_runs():
    a = seeds.validation_seeds("fixed", 0, 0, 36, shared=False)
    assert len(set(a.tolist())) == 36
    assert not np.array_equal(a, seeds.validation_seeds("fixed", 1, 0, 36, shared=False))
    assert np.array_equal(a, seeds.validation_seeds("fixed", 0, 999, 36, shared=False))


def test_scoring_seeds_never_equal_any_validation_seed():
    scoring = set()
    for set_name, n in (("train", 121), ("test", 203)):
        idx = np.repeat(np.arange(n), 3)
        scoring |= set(seeds.scoring_seeds(set_name, idx, np.tile(np.arange(3), n)).tolist())
    assert len(scoring) == 3 * (121 + 203), "scoring seeds must differ per (set, morphology, episode)"
    for run_seed in range(50):
        for mode in seeds.VALIDATION_SEEDS:
            for generation in (0, 1, 2999):
                val = seeds.validation_seeds(mode, run_seed, generation, 36, shared=False)
                assert not scoring & set(val.tolist())
    assert min(scoring) >= seeds.SCORING_BASE > np.iinfo(np.uint32).max


def _model(task, morph, **kwargs):
    env = tasks.get(task).make_env(morphology=morph, **kwargs)
    return env.model


@pytest.mark.parametrize("ref", FIXTURE["models"], ids=lambda r: r["file"])
def test_authors_profile_bodies_equal_the_authors_model_files(ref):
    m = _model(ref["task"], ref["morphology"], profile="authors")
    for attr in ("body_pos", "body_mass", "geom_size", "geom_pos", "geom_quat", "geom_friction", "qpos0"):
        assert np.allclose(getattr(m, attr), ref[attr], rtol=0, atol=1e-9), attr
    hinge = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert np.allclose(m.jnt_pos[hinge], ref["hinge_jnt_pos"], rtol=0, atol=1e-9)


def test_gymnasium_profile_differs_from_the_authors_where_documented():
    walker = _model("walker2d", (0.35, 0.5))
    assert walker.geom("foot_geom").friction[0] == 1.9 and walker.geom("foot_left_geom").friction[0] == 1.9
    ant = _model("ant", (0.8, 1.9))
    assert ant.body("torso").pos[2] == pytest.approx(ant_task.torso_height(0.8, 1.9))
    assert _model("ant", (0.8, 1.9), profile="authors").body("torso").pos[2] == 2.0


def test_authors_ant_reward_has_no_contact_cost():
    env = tasks.get("ant").make_env(morphology=(0.5, 0.9), profile="authors")
    env.reset(seed=0)
    for _ in range(20):
        _, reward, _, _, info = env.step(np.full(8, 0.7))
        assert info["reward_contact"] == 0.0
        assert reward == pytest.approx(info["reward_forward"] + info["reward_ctrl"])
    env.close()


@pytest.mark.parametrize("width,height", [(8, 34), (3, 16), (21, 52)])
def test_bipedal_hip_offset_follows_each_profile_formula(width, height):
    for profile, leg_down in (("gymnasium", -8 / 30), ("authors", -(width / 30) / 30)):
        env = tasks.get("bipedal").make_env(morphology=(width, height), profile=profile)
        env.reset(seed=0)
        assert env.leg_down == leg_down
        for hip, leg in zip(env.joints[::2], env.legs[::2], strict=True):
            assert np.allclose(hip.anchorA, env.hull.GetWorldPoint((0, leg_down)), atol=1e-5)
            assert np.allclose(hip.anchorB, leg.GetWorldPoint((0, height / 30 / 2)), atol=1e-5)
        env.close()


def test_authors_network_has_identity_hidden_and_tanh1_output_bias():
    rng = np.random.default_rng(2)
    ctl = Controller(5, 3, hidden=4, hidden_activation="identity", output_bias_input=math.tanh(1.0))
    w = rng.normal(size=(2, ctl.n_weights))
    policy = ctl.policy(w)
    obs = rng.normal(size=(2, 5))
    policy.obs[:, 0] = obs
    out = policy.act(2)
    for k in range(2):
        w1 = w[k, :20].reshape(5, 4)
        b1 = w[k, 20:24]
        w2 = w[k, 24:36].reshape(4, 3)
        b2 = w[k, 36:]
        expected = np.tanh((obs[k] @ w1 + b1) @ w2 + math.tanh(1.0) * b2)
        assert np.allclose(out[k], expected, rtol=0, atol=1e-12)


def test_authors_incremental_walks_parameter_2_fastest():
    task = tasks.get("walker2d")
    grid = task.validation_set()
    cfg = cfgmod.plan({"task": "walker2d", "profile": "authors", "schedule": {"name": "incremental"}})
    sched = schedules.make("incremental", task.train_low, task.train_high, grid, **cfg.schedule.settings)
    walk = np.array([sched.propose(g, np.random.default_rng()) for g in range(37)])
    assert np.all(walk[:6, 0] == grid[0, 0]) and len(set(walk[:6, 1])) == 6
    assert walk[6, 0] == grid[1, 0] and np.array_equal(walk[36], walk[0])
    paper = schedules.make("incremental", task.train_low, task.train_high, grid)
    assert np.array_equal(paper.propose(1, np.random.default_rng()), grid[1])


def test_authors_profile_sets_every_item_and_each_can_be_flipped_alone():
    cfg = cfgmod.plan({"task": "ant", "profile": "authors", "schedule": {"name": "incremental"}})
    assert cfg.profile == "authors"
    assert cfg.controller.hidden_activation == "identity"
    assert cfg.controller.output_bias_input == pytest.approx(math.tanh(1.0))
    assert cfg.rollout.validation_seeds == "zero"
    assert cfg.schedule.settings["order"] == "param2-fastest"
    assert cfg.env == {"start_height": 2.0, "contact_cost_weight": 0.0, "height_obs": "world"}
    flipped = cfgmod.plan(
        {
            "task": "ant",
            "profile": "authors",
            "schedule": {"name": "incremental", "order": "param1-fastest"},
            "controller": {"hidden_activation": "tanh"},
            "rollout": {"validation_seeds": "fixed"},
            "env": {"height_obs": "relative"},
        }
    )
    assert flipped.schedule.settings["order"] == "param1-fastest"
    assert flipped.controller.hidden_activation == "tanh"
    assert flipped.controller.output_bias_input == pytest.approx(math.tanh(1.0))
    assert flipped.rollout.validation_seeds == "fixed"
    assert flipped.env == {"start_height": 2.0, "contact_cost_weight": 0.0, "height_obs": "relative"}
    alone = cfgmod.plan({"task": "walker2d", "env": {"foot_friction": 0.9}})
    assert alone.profile == "gymnasium" and alone.controller.hidden_activation == "tanh"
    assert _model("walker2d", (0.3, 0.4), **alone.env).geom("foot_geom").friction[0] == 0.9
    assert cfgmod.plan({"task": "bipedal", "profile": "authors"}).env == {"hip_offset": "authors"}


def test_an_authors_run_resumes_in_its_profile(tmp_path):
    data = tiny_run(task="walker2d", profile="authors", generations=2, rollout={"backend": "serial", "max_steps": 20})
    morphgen.train(data, out=tmp_path / "r", progress=False)
    morphgen.train(resume=tmp_path / "r", generations=3, progress=False)
    stored = morphgen.load_run(tmp_path / "r").config
    assert stored["profile"] == "authors" and stored["env"] == {"foot_friction": 0.9}
    assert stored["rollout"]["validation_seeds"] == "zero"
    assert len(morphgen.load_run(tmp_path / "r").generations) == 3


@pytest.mark.parametrize(
    "data,match",
    [
        ({"profile": "paper"}, "profile must be one of gymnasium, authors, got 'paper'"),
        ({"env": {"hip_offset": "x"}}, "env.hip_offset must be one of gymnasium, authors"),
        ({"task": "walker2d", "env": {"foot_friction": -1}}, "env.foot_friction must be a finite number > 0"),
        ({"task": "ant", "env": {"height_obs": "up"}}, "env.height_obs must be one of relative, world"),
        ({"rollout": {"validation_seeds": "x"}}, "rollout.validation_seeds must be one of fixed"),
        ({"schedule": {"name": "incremental", "order": "x"}}, "schedule.order must be one of"),
        ({"controller": {"output_bias_input": "x"}}, "controller.output_bias_input must be a finite number"),
    ],
)
def test_unknown_profile_or_profile_setting_is_a_clear_error(data, match):
    with pytest.raises(ConfigError, match=match):
        cfgmod.plan(data)


def test_gym_make_takes_the_profile():
    env = gym.make("morphgen/Walker2d-v0", morphology=(0.35, 0.5), profile="authors")
    assert env.unwrapped.model.geom("foot_geom").friction[0] == 0.9
    with pytest.raises(ValueError, match="profile must be one of"):
        gym.make("morphgen/Walker2d-v0", profile="nope")


# "NN-struc" in the authors' biped.json, walker.json and ant.json (inputs, hidden, outputs, bias flag).
AUTHORS_NETWORKS = {"bipedal": (24, 20, 4), "walker2d": (17, 10, 6), "ant": (27, 20, 8)}


@pytest.mark.parametrize("task", sorted(AUTHORS_NETWORKS))
def test_authors_profile_reproduces_each_tasks_network_episode_length_and_bandit_rule(task):
    authors = cfgmod.plan({"task": task, "profile": "authors", "schedule": {"name": "bandit"}})
    net = authors.network
    assert (net.obs_dim, net.hidden, net.act_dim) == AUTHORS_NETWORKS[task]
    assert authors.optimizer.popsize == {"bipedal": 23, "walker2d": 20, "ant": 23}[task]
    assert authors.rollout.max_steps == 1001, "the authors' loop breaks once s > nStep"
    assert authors.schedule.settings["reward_rule"] == "authors"
    paper = cfgmod.plan({"task": task, "schedule": {"name": "bandit"}})
    assert paper.network.hidden == 20 and paper.rollout.max_steps == 1000
    assert paper.schedule.settings["reward_rule"] == "paper"
    kept = cfgmod.plan(
        {
            "task": task,
            "profile": "authors",
            "schedule": {"name": "bandit", "reward_rule": "paper"},
            "controller": {"hidden": 20},
            "rollout": {"max_steps": 1000},
        }
    )
    assert kept.schedule.settings["reward_rule"] == "paper"
    assert kept.controller.hidden == 20 and kept.rollout.max_steps == 1000


def test_a_profile_never_overrides_an_explicit_setting_whatever_the_path_and_the_run_resumes(tmp_path):
    from morphgen import experiment
    from morphgen.cli import main as cli_main

    explicit = {"name": "incremental", "order": "param1-fastest"}
    data = {"task": "bipedal", "profile": "authors", "schedule": explicit, "generations": 3}
    data["optimizer"], data["rollout"] = {"popsize": 4}, {"backend": "serial", "max_steps": 20}
    cfg = cfgmod.plan(data)
    assert cfgmod.plan(cfg.to_dict()).schedule.settings["order"] == "param1-fastest", "a stored config"
    args = ["train", "--task", "bipedal", "--profile", "authors", "--schedule", "incremental", "--set"]
    args += ['schedule.order="param1-fastest"', "--generations", "3", "--max-steps", "20", "--popsize", "4"]
    assert cli_main([*args, "--backend", "serial", "--quiet", "--out", str(tmp_path / "cli")]) == 0
    morphgen.train(cfg, out=tmp_path / "api", progress=False)
    for name in ("cli", "api"):
        run = morphgen.load_run(tmp_path / name)
        assert run.config["schedule"]["settings"]["order"] == "param1-fastest"
        assert run.generations["m_leg_width"].tolist() == [7.0, 9.0, 11.0], "parameter 1 varies fastest"
        morphgen.train(resume=tmp_path / name, generations=4, progress=False)
        assert len(morphgen.load_run(tmp_path / name).generations) == 4
    spec = experiment.spec_from_dict(
        {"tasks": ["bipedal"], "run": {"profile": "authors"}, "variants": {"inc": {"schedule": explicit}}}
    )
    assert cfgmod.plan(spec.runs()[0].config).schedule.settings["order"] == "param1-fastest"

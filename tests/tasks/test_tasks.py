"""Tasks: equivalence with gymnasium, env contract, morphology really changes the body, grids."""

import itertools
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import GYMNASIUM, MUJOCO

import morphgen  # noqa: F401  (registers the ids)
from morphgen import tasks
from morphgen.tasks import ant as ant_task
from morphgen.tasks import mujoco_model
from morphgen.testing import check_task


def corners(task):
    (lo1, hi1), (lo2, hi2) = (p.outer for p in task.varied)
    return [(lo1, lo2), (hi1, lo2), (lo1, hi2), (hi1, hi2)]


def box_centre(task):
    return tuple((task.train_low + task.train_high) / 2)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name", tasks.names())
def test_default_morphology_reproduces_gymnasium(name, dtype):
    task = tasks.get(name)
    ref_id, ref_kwargs = GYMNASIUM[name]
    rng = np.random.default_rng(123)
    compared, episode = 0, 0
    every = {p.name: p.default for p in task.params}  # every parameter named, at its default
    while compared < 400:
        ours = gym.make(task.env_id, morphology=every if episode % 2 else None)
        ref = gym.make(ref_id, max_episode_steps=tasks.MAX_EPISODE_STEPS, **ref_kwargs)
        seed = 1000 + episode
        o1, _ = ours.reset(seed=seed)
        o2, _ = ref.reset(seed=seed)
        assert np.array_equal(o1, o2)
        for _ in range(1000):
            action = (rng.uniform(-1.2, 1.2, task.act_dim) * (rng.random(task.act_dim) > 0.1)).astype(dtype)
            s1, s2 = ours.step(action), ref.step(action)
            assert np.array_equal(s1[0], s2[0]), f"observation differs at step {compared}"
            assert s1[1] == s2[1] and s1[2] == s2[2] and s1[3] == s2[3]
            compared += 1
            if s1[2] or s1[3]:
                break
        ours.close()
        ref.close()
        episode += 1
    assert compared >= 300


def _saved(model: mujoco.MjModel) -> bytes:
    """The model as ``mj_saveModel`` writes it: every array, option and name MuJoCo keeps."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


@pytest.mark.parametrize("name", MUJOCO)
def test_default_mujoco_models_are_bitwise_gymnasiums(name):
    task = tasks.get(name)
    ref = gym.make(GYMNASIUM[name][0]).unwrapped.model
    for ours in (task.make_env().model, task.make_env({p.name: p.default for p in task.params}).model):
        differ = [
            attr
            for attr in dir(ref)
            if isinstance(getattr(ref, attr), np.ndarray)
            and not np.array_equal(getattr(ours, attr), getattr(ref, attr), equal_nan=True)
        ]
        assert not differ and _saved(ours) == _saved(ref), (name, differ)


@pytest.mark.parametrize("name", tasks.names())
def test_every_task_keeps_the_contract_and_passes_check_env_with_warnings_as_errors(name):
    check_task(name)


@pytest.mark.parametrize("name", tasks.names())
def test_corners_start_above_floor_and_survive_zero_action(name):
    task = tasks.get(name)
    for morph, seed in itertools.product(corners(task), range(3)):
        env = gym.make(task.env_id, morphology=morph)
        env.reset(seed=seed)
        raw = env.unwrapped
        if name == "bipedal":
            assert not raw.game_over and raw.hull.position.y > raw.legs[1].position.y
        else:
            built = mujoco.MjData(raw.model)  # the pose the model builds, before the reset's noise
            mujoco.mj_forward(raw.model, built)
            floor = {raw.model.geom("floor").id}
            touching = [c for c in built.contact[: built.ncon] if {c.geom1, c.geom2} & floor]
            assert not touching, f"{morph}: body starts inside the floor"
        for _ in range(10):
            _, _, terminated, _, _ = env.step(np.zeros(task.act_dim, dtype=np.float32))
            assert not terminated, f"{name} {morph} terminated in its first 10 steps"
        env.close()


@pytest.mark.parametrize("morph", [(0.225, 0.25), (0.5, 0.8), (0.3, 0.65)])
def test_walker2d_feet_rest_just_above_floor(morph):
    env = tasks.get("walker2d").make_env(morphology=morph)
    env.reset(seed=0)
    mujoco.mj_resetData(env.model, env.data)
    mujoco.mj_forward(env.model, env.data)
    foot = env.data.geom("foot_geom")
    radius = env.model.geom("foot_geom").size[0]
    assert foot.xpos[2] - radius == pytest.approx(0.04, abs=1e-9)


def test_bipedal_leg_fixtures_follow_morphology():
    env = tasks.get("bipedal").make_env(morphology={"leg_width": 12, "leg_height": 40})
    env.reset(seed=0)
    upper, lower = env.legs[0], env.legs[1]

    def extent(body):
        verts = np.array(body.fixtures[0].shape.vertices)
        return verts.max(axis=0) - verts.min(axis=0)

    assert np.allclose(extent(upper), (12 / 30, 40 / 30))
    assert np.allclose(extent(lower), (0.8 * 12 / 30, 40 / 30))
    hip = env.joints[0]
    assert np.allclose(hip.anchorA, env.hull.GetWorldPoint((0, -8 / 30)))


def test_bipedal_morphologies_coexist_in_one_process():
    small = tasks.get("bipedal").make_env(morphology=(4, 20))
    large = tasks.get("bipedal").make_env(morphology=(20, 50))
    small.reset(seed=0)
    large.reset(seed=0)
    assert small.legs[0].fixtures[0].shape.vertices != large.legs[0].fixtures[0].shape.vertices


def test_walker2d_segments_follow_morphology():
    thigh, shin = 0.4, 0.6
    m = tasks.get("walker2d").make_env(morphology=(thigh, shin)).model
    for side in ("", "_left"):
        assert m.geom(f"thigh{side}_geom").size[1] == pytest.approx(thigh)
        assert m.geom(f"thigh{side}_geom").pos[2] == pytest.approx(-thigh)
        assert m.geom(f"leg{side}_geom").size[1] == pytest.approx(shin)
        assert m.body(f"leg{side}").pos[2] == pytest.approx(-(2 * thigh + shin))
        assert m.jnt_pos[m.joint(f"leg{side}_joint").id][2] == pytest.approx(shin)
        assert m.body(f"foot{side}").pos[2] == pytest.approx(-(shin + 0.1))
    assert m.body("torso").pos[2] == pytest.approx(0.1 + 2 * shin + 2 * thigh + 0.2)


def test_ant_segments_follow_morphology():
    upper, lower = 1.2, 1.5
    m = tasks.get("ant").make_env(morphology={"upper_leg": upper, "lower_leg": lower}).model
    for hip_body, leg_geom, ankle_geom in ant_task.LEGS:
        assert m.geom(leg_geom).size[1] == pytest.approx(upper * math.sqrt(2) / 2)
        assert m.geom(ankle_geom).size[1] == pytest.approx(lower * math.sqrt(2) / 2)
        ankle_body = m.geom(ankle_geom).bodyid[0]
        assert np.allclose(np.abs(m.body_pos[ankle_body][:2]), (upper, upper))
        assert m.body_parentid[ankle_body] == m.body(hip_body).id
    assert m.body("torso").pos[2] == pytest.approx(ant_task.torso_height(upper, lower))
    assert ant_task.torso_height(0.2, 0.4) == 0.75


RESIZED_AND_MOVED = {
    ("hopper", "thigh"): ({"thigh_geom"}, {"torso", "leg"}),
    ("hopper", "leg"): ({"leg_geom"}, {"torso", "foot"}),
    ("hopper", "foot"): ({"foot_geom"}, set()),
    ("hopper", "torso"): ({"torso_geom"}, set()),
    ("halfcheetah", "bthigh"): ({"bthigh"}, {"torso", "bshin"}),
    ("halfcheetah", "bshin"): ({"bshin"}, {"torso", "bfoot"}),
    ("halfcheetah", "bfoot"): ({"bfoot"}, {"torso"}),
    ("halfcheetah", "fthigh"): ({"fthigh"}, {"torso", "fshin"}),
    ("halfcheetah", "fshin"): ({"fshin"}, {"torso", "ffoot"}),
    ("halfcheetah", "ffoot"): ({"ffoot"}, {"torso"}),
    ("halfcheetah", "torso"): ({"torso"}, {"bthigh", "fthigh"}),
    ("swimmer", "front"): ({1}, set()),
    ("swimmer", "mid"): ({2}, {"back"}),
    ("swimmer", "back"): ({3}, set()),
    ("humanoid", "thigh_right"): ({"right_thigh1"}, {"torso", "right_shin"}),
    ("humanoid", "shin_left"): ({"left_shin1"}, {"torso", "left_foot"}),
    ("humanoid", "upper_arm_right"): ({"right_uarm1"}, {"right_lower_arm"}),
    ("humanoid", "lower_arm_left"): ({"left_larm"}, set()),
}
"""A body parameter at the top of its outer range: the geoms it resizes and the bodies it moves (the
torso where the start height follows the legs), and nothing else."""


@pytest.mark.parametrize(("name", "param"), RESIZED_AND_MOVED)
def test_each_limb_parameter_resizes_its_own_geoms_and_moves_only_what_hangs_from_them(name, param):
    task = tasks.get(name)
    default = task.make_env().model
    model = task.make_env({param: task.params[task.all_names.index(param)].outer[1]}).model

    def named(kind, i):
        return mujoco.mj_id2name(model, kind, i) or i

    resized = {
        named(mujoco.mjtObj.mjOBJ_GEOM, g)
        for g in range(model.ngeom)
        if not np.allclose(model.geom_size[g], default.geom_size[g])
    }
    moved = {
        named(mujoco.mjtObj.mjOBJ_BODY, b)
        for b in range(model.nbody)
        if not np.allclose(model.body_pos[b], default.body_pos[b])
    }
    assert (resized, moved) == RESIZED_AND_MOVED[name, param]
    assert np.array_equal(model.jnt_range, default.jnt_range) and np.array_equal(
        model.geom_friction, default.geom_friction
    )


@pytest.mark.parametrize(
    ("name", "world", "field"),
    [("hopper", "gravity", "gravity"), ("humanoid", "friction", None), ("swimmer", "viscosity", "viscosity")],
)
def test_a_world_parameter_changes_its_own_setting_and_no_body(name, world, field):
    task = tasks.get(name)
    default = task.make_env().model
    model = task.make_env({world: task.params[task.all_names.index(world)].outer[1]}).model
    for attr in ("body_pos", "geom_size", "body_mass"):
        assert np.array_equal(getattr(model, attr), getattr(default, attr)), attr
    if field is None:
        assert np.allclose(model.geom_friction[:, 0], 2.0 * default.geom_friction[:, 0])
    else:
        assert not np.array_equal(getattr(model.opt, field), getattr(default.opt, field))


def test_compiled_models_are_cached_per_morphology_but_private():
    task = tasks.get("walker2d")
    a, b = task.make_env(morphology=(0.3, 0.5)), task.make_env(morphology=(0.3, 0.5))
    assert a.model is not b.model
    a.model.opt.timestep = 0.5
    assert b.model.opt.timestep == 0.002


EXPECTED_SIZES = {
    "bipedal": (36, 64, 100),
    "walker2d": (36, 108, 144),
    "ant": (121, 203, 324),
    "hopper": (36, 108, 144),
    "halfcheetah": (36, 108, 144),
    "swimmer": (36, 85, 121),
    "humanoid": (36, 108, 144),
}


@pytest.mark.parametrize("name", tasks.names())
def test_grid_sizes_and_contents(name):
    task = tasks.get(name)
    train, test, outer, val = task.train_set(), task.test_set(), task.outer_grid(), task.validation_set()
    assert (len(train), len(test), len(outer)) == EXPECTED_SIZES[name]
    assert val.shape == (36, 2)
    inside = lambda g: np.all((g >= task.train_low - 1e-9) & (g <= task.train_high + 1e-9), axis=1)  # noqa: E731
    assert inside(train).all() and inside(val).all() and not inside(test).any()
    assert len({tuple(r) for r in outer}) == len(outer)
    assert {tuple(r) for r in test} | {tuple(r) for r in train} == {tuple(r) for r in outer}
    for grid in (train, val, outer):
        assert np.all(np.diff(grid[: len(np.unique(grid[:, 0])), 0]) > 0), "parameter 1 varies fastest"
    for i, p in enumerate(task.varied):
        assert np.isclose(val[:, i].min(), p.train[0]) and np.isclose(val[:, i].max(), p.train[1])


def test_validation_grid_values():
    assert np.allclose(np.unique(tasks.get("ant").validation_set()[:, 0]), [0.5, 0.7, 0.9, 1.1, 1.3, 1.5])
    for name in ("bipedal", "walker2d"):
        task = tasks.get(name)
        assert np.array_equal(task.validation_set(), task.train_set())


@pytest.mark.parametrize(
    ("morph", "match"),
    [
        ({"leg_length": 3}, "unknown morphology parameter 'leg_length'.*leg_width, leg_height"),
        ({"leg_width": float("nan")}, "'leg_width' must be finite.*\\[1.0, 40.0\\]"),
        ({"leg_height": -4}, "'leg_height' must be finite, positive"),
        ((8, 500), "'leg_height'.*\\[4.0, 100.0\\]"),
        ((8, 34, 8, 34, 8, 34, 1, 1), "at most 7 morphology values"),
        ({"leg_width": "wide"}, "'leg_width' must be a number"),
    ],
)
def test_bad_morphology_is_rejected_with_the_parameter_named(morph, match):
    with pytest.raises(ValueError, match=match):
        gym.make("morphgen/BipedalWalker-v0", morphology=morph)


def test_bad_mujoco_morphology_builds_nothing():
    compiled_before = mujoco_model._compiled.cache_info().currsize
    with pytest.raises(ValueError, match="'upper_leg'"):
        gym.make("morphgen/Ant-v0", morphology={"upper_leg": 0.0})
    with pytest.raises(ValueError, match="'shin'"):
        tasks.get("walker2d").make_env(morphology={"shin": float("inf")})
    assert mujoco_model._compiled.cache_info().currsize == compiled_before


def test_unknown_task_lists_allowed_names():
    with pytest.raises(
        ValueError, match="unknown task 'hoper'; allowed: bipedal, walker2d, ant, hopper, .*did you mean 'hopper'"
    ):
        tasks.get("hoper")


def test_episode_settings_are_overridable():
    env = gym.make("morphgen/Walker2d-v0", healthy_reward=1.0, max_episode_steps=5)
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(6, dtype=np.float32))
    assert env.unwrapped._healthy_reward == 1.0
    assert reward > 0.5
    for _ in range(4):
        *_, truncated, _ = env.step(np.zeros(6, dtype=np.float32))
    assert truncated
    assert gym.make("morphgen/Ant-v0").observation_space.shape == (27,)
    assert gym.make("morphgen/Ant-v0", include_cfrc_ext_in_observation=True).observation_space.shape == (105,)


def test_bad_morphologies_weights_and_grids_are_morphgen_errors_naming_what_is_wrong():
    from morphgen.controller import BatchPolicy, Controller
    from morphgen.errors import ConfigError
    from morphgen.space import decomposition

    with pytest.raises(ConfigError, match="unknown morphology parameter 'x' for task 'ant'; allowed: upper_leg"):
        gym.make("morphgen/Ant-v0", morphology={"x": 1})
    with pytest.raises(ConfigError, match="morphology parameter 'thigh' must be finite"):
        gym.make("morphgen/Walker2d-v0", morphology=[float("nan"), 0.2])
    with pytest.raises(ConfigError, match=r"train_box.leg_width: morphology parameter 'leg_width' must be finite"):
        tasks.get("bipedal").with_train_box({"leg_width": [-1, 8]})
    controller = Controller(24, 4)
    with pytest.raises(ConfigError, match=f"weights must have shape \\(K, {controller.n_weights}\\)"):
        BatchPolicy(controller, np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="the morphologies must form a full grid"):
        decomposition.as_grid(np.array([[1.0, 2.0], [1.0, 2.0]]), np.array([0.0, 1.0]))


def test_tasks_declare_their_renderer_and_two_parameter_tools_refuse_other_counts():
    import dataclasses

    from morphgen import schedules
    from morphgen.errors import ConfigError, PluginError
    from morphgen.space import decomposition

    assert {name: tasks.get(name).renderer for name in ("bipedal", "walker2d", "ant")} == {
        "bipedal": "pygame",
        "walker2d": "opengl",
        "ant": "opengl",
    }
    odd = dataclasses.replace(tasks.get("bipedal"), renderer="vulkan")
    with pytest.raises(PluginError, match="declares renderer 'vulkan'; allowed: opengl, pygame"):
        tasks._check_task("bipedal", odd)
    low, high = np.zeros(3), np.ones(3)
    grid = np.array(list(itertools.product([0.0, 1.0], repeat=3)))
    with pytest.raises(ConfigError, match="takes morphologies of two parameters, got 3"):
        decomposition.as_grid(grid, np.zeros(len(grid)))
    with pytest.raises(ConfigError, match="'feature-curriculum' orders two or more parameters; this space has 1"):
        schedules.make("feature-curriculum", low[:1], high[:1], grid[:2, :1])
    with pytest.raises(ConfigError, match="'param2-fastest' names two parameters; this space has 3"):
        schedules.make("incremental", low, high, grid, order="param2-fastest")
    assert schedules.make("incremental", low, high, grid).propose(1, None).tolist() == [1.0, 0.0, 0.0]


TERRAIN = {"terrain_roughness": 0.1, "hill_height": 1.0}


def test_the_ant_s_terrain_changes_the_ground_and_nothing_else_and_is_drawn_from_the_reset_seed():
    task = tasks.get("ant")
    flat, rough = task.make_env(), task.make_env(TERRAIN)
    floor = flat.model.geom("floor").id
    others = np.arange(flat.model.ngeom) != floor
    for attr in ("body_pos", "body_quat", "body_mass", "body_inertia", "jnt_pos", "jnt_range", "actuator_gear"):
        assert np.array_equal(getattr(flat.model, attr), getattr(rough.model, attr)), attr
    for attr in ("geom_size", "geom_pos", "geom_friction", "geom_type"):
        assert np.array_equal(getattr(flat.model, attr)[others], getattr(rough.model, attr)[others]), attr
    assert (flat.model.nhfield, rough.model.nhfield) == (0, 1) and rough.model.geom_type[
        floor
    ] == mujoco.mjtGeom.mjGEOM_HFIELD
    o_flat, o_rough = flat.reset(seed=7)[0], rough.reset(seed=7)[0]
    assert np.array_equal(o_flat, o_rough), "the same reset noise: the terrain draws from its own stream"
    ground = rough.model.hfield_data.copy()
    assert 0.9 < ground.max() <= 1.0 and ground.min() == 0.0
    rough.reset(seed=8)
    assert not np.array_equal(ground, rough.model.hfield_data)
    rough.reset(seed=7)
    assert np.array_equal(ground, rough.model.hfield_data), (
        "a seeded episode's ground is fixed: validation stays noise-free"
    )
    n = rough.model.hfield_nrow[0]
    centre = ground.reshape(n, n)[n // 2 - 2 : n // 2 + 2, n // 2 - 2 : n // 2 + 2]
    assert not centre.any(), "the body starts on flat ground"
    for env in (flat, rough):
        env.close()


@pytest.mark.parametrize("name", ["walker2d", "hopper", "halfcheetah", "humanoid"])
def test_every_walking_task_takes_the_terrain_and_steps_it_in_the_lockstep_bit_for_bit(name):
    from morphgen.tasks.mujoco_lockstep import MujocoLockstep
    from morphgen.tasks.stepping import OneByOne

    task = tasks.get(name)
    morph = {
        k: p.outer[1] for k, p in zip(TERRAIN, (task.params[task.all_names.index(k)] for k in TERRAIN), strict=True)
    }
    runs = []
    for stepper in (OneByOne, MujocoLockstep):
        stepping = stepper([task.make_env(morph), task.make_env(morph)])
        obs = np.zeros((2, task.obs_dim))
        stepping.reset([3, 4], obs)
        actions = np.random.default_rng(0).uniform(-1, 1, (40, 2, task.act_dim))
        runs.append([bits for a in actions for bits in (obs.tobytes(), *(x.tobytes() for x in stepping.step(a, obs)))])
    assert runs[0] == runs[1]

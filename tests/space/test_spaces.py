"""N-dimensional spaces: the parameters a run varies, their sets, schedules and analysis in any dimension."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import morphgen
from morphgen import config as cfgmod
from morphgen import tasks
from morphgen.errors import ConfigError
from morphgen.store import read_config

PAPER = Path(__file__).parents[1] / "fixtures" / "paper-space"


def _made_with():
    spec = importlib.util.spec_from_file_location("paper_space_made_with", PAPER / "made_with.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["bipedal", "walker2d", "ant", "curriculum"])
def test_the_paper_spaces_give_the_generations_tables_they_gave_before_spaces(tmp_path, name):
    made = _made_with()
    morphgen.train({**made.BASE, **made.RUNS[name]}, out=tmp_path / name, progress=False)
    kernels = read_config(tmp_path / name)["kernels"]
    if kernels != json.loads((PAPER / f"{name}.kernels.json").read_text()):
        pytest.skip(f"the fixture was made with other CPU kernels ({kernels})")
    ours, before = (
        pd.read_csv(p).drop(columns="wall_s") for p in (tmp_path / name / "generations.csv", PAPER / f"{name}.csv")
    )
    assert (tmp_path / name / "generations.csv").read_bytes().splitlines()[0] == (
        PAPER / f"{name}.csv"
    ).read_bytes().splitlines()[0]
    pd.testing.assert_frame_equal(ours, before, check_exact=True)


TINY = {"generations": 3, "optimizer": {"popsize": 4}, "controller": {"hidden": 2}, "rollout": {"max_steps": 15}}
SPACES = {
    1: ("bipedal", {"terrain_roughness": {}}, ["uniform", "incremental"]),
    3: ("walker2d", {"thigh_left": {}, "thigh_right": {}, "foot": {"train": [0.075, 0.125]}}, ["beta", "bandit"]),
    8: (
        "ant",
        {f"{part}_{k}": {} for k in range(1, 5) for part in ("upper_leg", "lower_leg")},
        ["feature-curriculum", "alp-gmm"],
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("n", sorted(SPACES))
def test_a_space_of_n_parameters_trains_scores_and_reports(tmp_path, n):
    from morphgen import experiment
    from morphgen.analysis import report

    task, space, schedules = SPACES[n]
    run = {**TINY, "space": {**space, "set_size": 24}}
    if n == 8:
        run["schedule"] = {"settings": {}}
    spec = experiment.spec_from_dict(
        {
            "name": f"space-{n}",
            "tasks": [task],
            "seeds": 1,
            "run": run,
            "variants": schedules,
            "scoring": {"episodes": 1},
            "report": {"pairs": [list(space)[-2:]]} if n > 2 else {},
        }
    )
    exp = tmp_path / "exp"
    scores = experiment.run_experiment(spec, exp, jobs=2, progress=False)
    names = list(space)
    assert set(names) <= set(scores.columns)
    for set_name, size in (("train", 24), ("test", 24)):
        per_run = scores[(scores["set"] == set_name)].groupby(["variant", "seed"]).size()
        assert (per_run == (size if n > 1 else len(tasks.spaced(task, run["space"]).split()[set_name]))).all()
    run_dir = exp / "runs" / task / schedules[0] / "seed-0"
    table = pd.read_csv(run_dir / "generations.csv")
    assert [c for c in table.columns if c.startswith("m_")] == [f"m_{p}" for p in tasks.spaced(task, space).param_names]
    sets = pd.read_csv(run_dir / "sets.csv")
    assert (sets["set"] == "validation").sum() == (6 if n == 1 else 36)
    other = pd.read_csv(exp / "runs" / task / schedules[1] / "seed-0" / "sets.csv")
    pd.testing.assert_frame_equal(sets, other)  # one design for every run of the experiment
    if n == 3:  # run again: every run is found done and matching its spec, nothing is trained or scored again
        stamps = {p: p.stat().st_mtime_ns for p in exp.glob("runs/*/*/*/generations.csv")}
        again = experiment.run_experiment(spec, exp, jobs=2, progress=False)
        assert {p: p.stat().st_mtime_ns for p in stamps} == stamps and len(again) == len(scores)
    quality = run_dir / "designs.csv"
    assert quality.exists() == (n > 2), "a run on designs keeps their discrepancies beside its sets"
    if n > 2:
        kept = pd.read_csv(quality)
        assert list(kept["set"]) == ["validation", "train", "test"] and (kept["discrepancy"] > 0).all()
    page = report.build(exp).read_text()
    effects = pd.read_csv(exp / "report" / "effects.csv")
    assert set(effects["parameter"]) == set(names) and (effects["total"] >= effects["main"] - 1e-12).all()
    for key in ("main", "total"):
        on_design = effects["degree"] != "exact"
        inside = (effects[f"{key}_low"] <= effects[key] + 1e-12) & (effects[key] <= effects[f"{key}_high"] + 1e-12)
        assert inside[on_design].all() and effects.loc[~on_design, f"{key}_low"].isna().all()
    assert {"q2", "degree", "terms", "unexplained", "reliable"} <= set(effects.columns)
    for _, row in effects[~effects["reliable"]].iterrows():
        assert f"withheld (Q2 {row['q2']:.2f}" in page
    assert (exp / "report" / f"main-effects-{task}.png").exists() and f"{task}: main effects" in page
    heat_maps = sorted(p.name for p in (exp / "report").glob(f"pd-{task}-*.png"))
    if n > 1:  # the pair that matters most, and the pair asked for (unless it is that pair)
        varied = list(tasks.spaced(task, space).param_names)
        top = effects.groupby("parameter")["total"].mean().reindex(varied).to_numpy()
        first, second = sorted(np.argsort(-top, kind="stable")[:2].tolist())
        assert f"pd-{task}-{varied[first]}-{varied[second]}.png" in heat_maps
        a, b = names[-2:]
        assert f"pd-{task}-{a}-{b}.png" in heat_maps or {a, b} == {varied[first], varied[second]}
    else:
        assert not heat_maps


def _model_changes(name, value_of):
    """What of the MuJoCo task ``name``'s model differs from the default body's: the geoms (by name)
    whose size or place changed, the bodies (by index) whose mass changed and the bodies holding
    those geoms, whether any friction and whether gravity changed."""
    import mujoco

    task = tasks.get(name)
    base, edited = task.make_env().model, task.make_env(value_of).model
    moved = [
        g
        for g in range(base.ngeom)
        if not (
            np.array_equal(base.geom_size[g], edited.geom_size[g])
            and np.array_equal(base.geom_pos[g], edited.geom_pos[g])
        )
    ]
    geoms = {mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_GEOM, g) for g in moved}
    masses = {b for b in range(base.nbody) if base.body_mass[b] != edited.body_mass[b]}
    holders = {int(base.geom_bodyid[g]) for g in moved}
    frictions = not np.array_equal(base.geom_friction, edited.geom_friction)
    gravity = not np.array_equal(base.opt.gravity, edited.opt.gravity)
    return geoms, masses, holders, frictions, gravity, (base, edited)


@pytest.mark.parametrize(
    ("name", "param", "value", "geoms"),
    [
        ("walker2d", "thigh_left", 0.4, {"thigh_left_geom"}),
        ("walker2d", "shin_right", 0.5, {"leg_geom"}),
        ("walker2d", "foot", 0.15, {"foot_geom", "foot_left_geom"}),
        ("ant", "upper_leg_2", 0.6, {"right_leg_geom"}),
        ("ant", "lower_leg_4", 1.0, {"fourth_ankle_geom"}),
        ("ant", "torso", 0.35, {"torso_geom", *(f"aux_{k}_geom" for k in range(1, 5))}),
    ],
)
def test_a_body_parameter_changes_its_own_segments_and_masses_and_nothing_else(name, param, value, geoms):
    changed, masses, holders, frictions, gravity, _ = _model_changes(name, {param: value})
    assert changed == geoms
    assert masses and masses <= holders, "masses change only where geometry does (MuJoCo's follow the geoms' volume)"
    assert not frictions and not gravity


@pytest.mark.parametrize("name", ["walker2d", "ant"])
def test_the_world_parameters_change_friction_or_gravity_alone(name):
    changed, masses, _, frictions, gravity, (base, edited) = _model_changes(name, {"friction": 0.5})
    assert not changed and not masses and frictions and not gravity
    assert np.array_equal(edited.geom_friction[:, 0], base.geom_friction[:, 0] * 0.5)
    assert np.array_equal(edited.geom_friction[:, 1:], base.geom_friction[:, 1:])
    changed, masses, _, frictions, gravity, (_, edited) = _model_changes(name, {"gravity": 5.0})
    assert not changed and not masses and not frictions and edited.opt.gravity[2] == -5.0


def test_a_bipedal_leg_parameter_changes_that_leg_and_roughness_only_the_terrain():
    task = tasks.get("bipedal")
    envs = {
        key: task.make_env(m)
        for key, m in (("base", None), ("leg", {"leg_width_2": 14.0}), ("rough", {"terrain_roughness": 2.0}))
    }
    for env in envs.values():
        env.reset(seed=4)

    def shapes(env):
        return [tuple(map(tuple, leg.fixtures[0].shape.vertices)) for leg in env.legs]

    base, leg, rough = envs["base"], envs["leg"], envs["rough"]
    assert shapes(leg)[:2] == shapes(base)[:2] and shapes(leg)[2:] != shapes(base)[2:]
    assert leg.legs[2].mass > base.legs[2].mass and leg.legs[0].mass == base.legs[0].mass
    assert leg.terrain_y == base.terrain_y
    assert shapes(rough) == shapes(base) and rough.terrain_x == base.terrain_x and rough.cloud_poly == base.cloud_poly
    bumps = [np.ptp(np.diff(e.terrain_y[30:])) for e in (base, rough)]
    assert bumps[1] > 1.5 * bumps[0]
    for env in envs.values():
        env.close()


@pytest.mark.parametrize(
    ("space", "match"),
    [
        (
            {"thihg_left": {}},
            r"space.thihg_left: unknown parameter for task 'walker2d'; allowed: thigh, .*did you mean 'thigh_left'",
        ),
        (
            {"thigh": {}, "thigh_left": {}, "thigh_right": {}},
            r"space.thigh varies nothing while thigh_right, thigh_left vary",
        ),
        (
            {"foot": {"train": [0.1, 0.3]}},
            r"space.foot: the training range \[0.1, 0.3\] must lie inside the outer range",
        ),
        ({"foot": {"train": [0.15, 0.1]}}, r"space.foot.train: low \(0.15\) must be below high"),
        ({"gravity": {"outer": [-1, 12]}}, r"space.gravity.outer: .*'gravity' must be finite, positive"),
        ({"foot": {"step": 0}}, r"space.foot.step must be a number in \(0, "),
        ({"foot": {"range": [0.1, 0.2]}}, r"space.foot.range: unknown key; allowed: train, outer, step"),
        ({"foot": {}, "design": "grid"}, r"space.design must be one of lhs, sobol"),
        ({"design": "lhs"}, r"space names no parameter; allowed: thigh, shin"),
        ("wide", r"space must be one of paper"),
        ({"foot": {}, "set_size": 10**6}, r"space.set_size must be at most 100,000 morphologies"),
    ],
)
def test_a_bad_space_is_refused_naming_the_key_and_the_allowed_values(space, match):
    with pytest.raises(ConfigError, match=match):
        cfgmod.plan({"task": "walker2d", "space": space})


@pytest.mark.parametrize(
    ("schedule", "space", "match"),
    [
        (
            {"name": "border-incremental"},
            {"thigh_left": {}, "thigh_right": {}, "foot": {}},
            "two-parameter grid; this space has 3",
        ),
        ({"name": "feature-curriculum"}, {"foot": {}}, "orders two or more parameters; this space has 1"),
        (
            {"name": "feature-curriculum", "order": "param2-first"},
            {"thigh_left": {}, "thigh_right": {}, "foot": {}},
            "as a list of parameter numbers",
        ),
        (
            {"name": "feature-curriculum", "order": [1, 1, 2]},
            {"thigh_left": {}, "thigh_right": {}, "foot": {}},
            r"each of the parameters 1..3 once",
        ),
        (
            {"name": "incremental", "order": "param2-fastest"},
            {"thigh_left": {}, "thigh_right": {}, "foot": {}},
            "names two parameters; this space has 3",
        ),
    ],
)
def test_a_schedule_that_cannot_work_in_the_space_says_so_when_the_run_is_configured(schedule, space, match):
    with pytest.raises(ConfigError, match=match):
        cfgmod.plan({"task": "walker2d", "space": space, "schedule": schedule})


def test_train_box_still_narrows_the_paper_space_and_a_wider_space_too():
    paper = cfgmod.plan({"task": "bipedal", "train_box": {"leg_width": [9, 15]}}).spaced
    assert paper.param_names == ("leg_width", "leg_height") and paper.varied[0].train == (9.0, 15.0)
    cfg = cfgmod.plan(
        {"task": "bipedal", "space": {"leg_width_1": {}, "leg_width_2": {}}, "train_box": {"leg_width_2": [9, 11]}}
    )
    assert cfg.space["leg_width_2"]["train"] == [9.0, 11.0] and cfg.train_box == {
        "leg_width_1": [7.0, 17.0],
        "leg_width_2": [9.0, 11.0],
    }
    with pytest.raises(
        ConfigError,
        match=r"train_box: unknown parameter 'leg_height' .*allowed \(the space's\): leg_width_1, leg_width_2",
    ):
        cfgmod.plan(
            {"task": "bipedal", "space": {"leg_width_1": {}, "leg_width_2": {}}, "train_box": {"leg_height": [30, 40]}}
        )
    assert cfgmod.plan(cfg.to_dict()).to_dict() == cfg.to_dict(), "a resolved space resolves to itself"


def test_every_parameter_a_task_offers_is_listed_with_its_default_ranges():
    for name in tasks.names():
        task = tasks.get(name)
        assert task.param_names == task.space and len(task.params) > len(task.space)
        for p in task.params:
            assert p.limits[0] <= p.outer[0] <= p.train[0] < p.train[1] <= p.outer[1] <= p.limits[1]
            followed = task.params[task.all_names.index(p.follows)] if p.follows else None
            assert (followed is None or (followed.follows is None and followed.role == p.role)) and p.role in (
                "body",
                "world",
            )
    assert {"leg_width_1", "leg_height_2", "terrain_roughness"} <= set(tasks.get("bipedal").all_names)
    assert {"thigh_left", "shin_right", "foot", "friction", "gravity"} <= set(tasks.get("walker2d").all_names)
    ant = set(tasks.get("ant").all_names)
    assert {f"{part}_{k}" for part in ("upper_leg", "lower_leg") for k in range(1, 5)} | {
        "torso",
        "friction",
        "gravity",
    } <= ant


def test_validation_holds_36_morphologies_in_any_dimension_and_a_design_is_reproducible_from_its_seed():
    eight = {f"{part}_{k}": {} for k in range(1, 5) for part in ("upper_leg", "lower_leg")}
    for space, size in (({"torso": {}}, 6), ({"upper_leg": {}, "torso": {}}, 36), (eight, 36)):
        assert len(tasks.spaced("ant", space).validation_set()) == size
    for design in ("sobol", "lhs"):
        a = tasks.spaced("ant", {**eight, "design": design, "set_size": 16})
        b = tasks.spaced("ant", {**eight, "design": design, "set_size": 16})  # in another process: the N-D run test
        c = tasks.spaced("ant", {**eight, "design": design, "set_size": 16, "design_seed": 1})
        assert a.sets_csv() == b.sets_csv() != c.sets_csv()
        val, train, test = a.validation_set(), a.train_set(), a.test_set()
        size = 36 if design == "lhs" else 32  # Sobol's balance needs a power of two
        assert len(train) == len(test) == a.set_size and len(np.unique(val, axis=0)) == size
        assert np.all((val >= a.train_low) & (val <= a.train_high))
        assert not np.any(np.all((test >= a.train_low) & (test <= a.train_high), axis=1)), "no test point in the box"
        outer = np.array([p.outer for p in a.varied])
        assert np.all((test >= outer[:, 0]) & (test <= outer[:, 1]))
    with pytest.raises(ConfigError, match="scoring.split 'authors' rounds onto the authors' grids"):
        tasks.spaced("ant", eight).split("authors")


def test_on_a_full_grid_the_main_effects_are_the_two_way_decomposition():
    from morphgen.space import decomposition

    task = tasks.get("walker2d")
    points = task.outer_grid()
    rng = np.random.default_rng(0)
    values = np.sin(9 * points[:, 0]) + points[:, 1] ** 2 * points[:, 0] * 4 + rng.normal(0, 0.05, len(points))
    found = decomposition.effects(points, values)
    shares = decomposition.variance_shares(decomposition.as_grid(points, values))
    assert found["estimator"].startswith("exact")
    assert found["main"] == pytest.approx([shares["param1"], shares["param2"]], rel=1e-12)
    assert found["total"] == pytest.approx(
        [shares["param1"] + shares["interaction"], shares["param2"] + shares["interaction"]], rel=1e-9
    )


def test_on_an_additive_function_over_an_8d_design_the_main_effects_are_within_0_01_of_the_exact_ones():
    from morphgen.space import decomposition

    eight = {f"{part}_{k}": {} for k in range(1, 5) for part in ("upper_leg", "lower_leg")}
    task = tasks.spaced("ant", eight)
    points, low, high = task.train_set(), task.train_low, task.train_high
    weights = np.array([0.2, 1.0, 0.5, 2.0, 0.1, 1.5, 0.7, 0.3])

    def part(k, x):
        return weights[k] * np.exp(1.5 * (x - low[k]) / (high[k] - low[k]))

    values = sum(part(k, points[:, k]) for k in range(8))
    fine = np.linspace(0, 1, 200_001)
    variances = np.array([part(k, low[k] + fine * (high[k] - low[k])).var() for k in range(8)])
    exact = variances / variances.sum()
    found = decomposition.effects(points, values, low, high)
    assert found["estimator"].startswith("degree-") and found["reliable"] and found["q2"] > 0.99
    assert np.abs(found["main"] - exact).max() < 0.01
    assert np.abs(found["total"] - found["main"]).max() < 0.01, "an additive function has no interactions"


def test_the_feature_curriculum_frees_one_parameter_per_phase_in_its_order_or_the_decided_one():
    from morphgen import schedules

    task = tasks.spaced("walker2d", {"thigh_left": {}, "thigh_right": {}, "foot": {}})
    low, high, grid = task.train_low, task.train_high, task.validation_set()
    centre = (low + high) / 2
    given = schedules.make("feature-curriculum", low, high, grid, order=[3, 1, 2], horizon=40, phase_fraction=0.5)
    rng = np.random.default_rng(0)
    varies = []
    for g in range(40):
        m = given.propose(g, rng)
        varies.append(tuple(int(v) for v in np.flatnonzero(m != centre)))
    # boundaries at 10 and 20: foot (the 3rd) alone, then foot and thigh_right (the 1st), then all three
    assert set(varies[:10]) == {(2,)} and set(varies[10:20]) == {(0, 2)} and set(varies[20:]) == {(0, 1, 2)}
    assert given.record() == {"phase": 3, "first_param": 3, "order": "3-1-2"}
    auto = schedules.make("feature-curriculum", low, high, grid, decide_after=2, horizon=40)
    assert auto.record()["order"] == "undecided" and (auto.propose(0, rng) == centre).all()
    scores = 10 * (grid[:, 1] - low[1]) / (high[1] - low[1]) + 0.1 * grid[:, 0]  # thigh_left decides the outcome
    for g in range(2):
        auto.observe_validation(g, scores)
    assert auto.record()["order"].endswith("-2") and auto.record()["first_param"] in (1, 3)
    restored = schedules.make("feature-curriculum", low, high, grid, decide_after=2, horizon=40)
    restored.load_state(json.loads(json.dumps(auto.state())))
    assert (
        restored.propose(25, np.random.default_rng(1)).tolist() == auto.propose(25, np.random.default_rng(1)).tolist()
    )


def test_a_run_in_a_wider_space_resumes_to_what_a_straight_run_gives_and_keeps_its_sets(tmp_path):
    from morphgen.errors import RunDirError

    run = {
        **TINY,
        "task": "walker2d",
        "seed": 2,
        "checkpoint_every": 1,
        "schedule": "bandit",
        "rollout": {"backend": "serial", "max_steps": 10},
        "space": {"thigh_left": {}, "shin_left": {}, "gravity": {}},
    }
    morphgen.train({**run, "generations": 2}, out=tmp_path / "cut", progress=False)
    morphgen.train(resume=tmp_path / "cut", generations=4, progress=False)
    morphgen.train({**run, "generations": 4}, out=tmp_path / "straight", progress=False)
    cut, straight = (pd.read_csv(tmp_path / d / "generations.csv").drop(columns="wall_s") for d in ("cut", "straight"))
    pd.testing.assert_frame_equal(cut, straight, check_exact=True)
    assert (tmp_path / "cut" / "sets.csv").read_bytes() == (tmp_path / "straight" / "sets.csv").read_bytes()
    sets = tmp_path / "cut" / "sets.csv"
    drawn = sets.read_bytes()
    sets.write_bytes(drawn.replace(b"validation,0,", b"validation,0,1", 1))
    before = (tmp_path / "cut" / "generations.csv").read_bytes()
    with pytest.raises(
        RunDirError, match=r"sets.csv, line 2: not the sets .* edited or damaged.* delete it and resume"
    ):
        morphgen.train(resume=tmp_path / "cut", generations=5, progress=False)
    assert (tmp_path / "cut" / "generations.csv").read_bytes() == before
    sets.unlink()  # the remedy the message names: the sets are drawn again from the config, byte for byte
    morphgen.train(resume=tmp_path / "cut", generations=5, progress=False)
    assert sets.read_bytes() == drawn


def test_the_spaces_page_lists_every_parameter_of_every_task():
    text = (Path(__file__).parents[2] / "docs" / "spaces.md").read_text()
    for name in set(tasks.names()) - set(tasks.REGISTRY.user_entries()):  # the built-ins, not tests' own
        for p in tasks.get(name).params:
            listed = f"`{p.name}`" in text or (
                p.name[-1].isdigit() and f"`{p.name[:-1]}1` ... `{p.name[:-1]}4`" in text
            )
            assert listed, f"docs/spaces.md does not list {name}'s {p.name}"


def test_batches_of_bodies_varying_the_new_parameters_step_as_one_env_at_a_time_does():
    from morphgen import testing
    from morphgen.tasks.stepping import OneByOne, stepper_for

    bodies = {
        "walker2d": [{"gravity": 6.0, "foot": 0.15}, {"friction": 0.5, "thigh_left": 0.4, "shin_right": 0.6}, {}],
        "ant": [{"gravity": 12.0, "torso": 0.35}, {"friction": 1.7, "upper_leg_2": 0.9, "lower_leg_3": 1.5}, {}],
        "bipedal": [{"leg_width_1": 12.0, "terrain_roughness": 1.7}, {"leg_height_2": 44.0}, {}],
    }
    for name, values in bodies.items():
        task = tasks.get(name)
        reference = OneByOne([task.make_env(m) for m in values])
        ours = stepper_for(task.lockstep, [task.make_env(m) for m in values])
        actions = testing.random_actions(task.act_dim)
        testing.side_by_side(reference, ours, [5, 6, 7], task.obs_dim, actions, 120)  # PluginError at a differing bit


def test_a_command_starts_without_loading_scipy_stats_which_designs_load_on_first_use():
    import subprocess
    import sys

    code = "import sys, morphgen.cli; print(sorted(m for m in sys.modules if m.startswith('scipy.stats')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", "a stop during a slow start gives a traceback instead of one line"
    grids = (
        "import sys; from morphgen import tasks\n"
        "assert all(tasks.get(n).designs_csv() is None for n in tasks.names())\n"
        "print(sorted(m for m in sys.modules if m.startswith('scipy.stats')))"
    )
    out = subprocess.run([sys.executable, "-c", grids], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", "a paper run's start, whose sets are all grids, computes no discrepancy"


def test_the_variants_of_a_task_vary_the_same_parameters_but_may_train_on_other_boxes():
    from morphgen import experiment

    base = {"name": "x", "tasks": ["walker2d"], "run": {"space": {"foot": {}, "gravity": {}}}}
    boxes = {"narrow": {"train_box": {"foot": [0.1, 0.125]}}, "wide": {}}
    spec = experiment.spec_from_dict({**base, "variants": boxes})
    assert [spec.variant_config("walker2d", v).spaced.varied[0].train for v in boxes] == [
        (0.1, 0.125),
        (0.075, 0.15),
    ]
    lines = experiment.describe(spec)
    assert any(line.startswith("walker2d (narrow): sets") for line in lines)
    other = {"wide": {}, "narrow": {"space": {"thigh_left": {}}}}
    with pytest.raises(
        ConfigError, match=r"variants.narrow on walker2d: it varies thigh_left, foot, gravity, variants.wide"
    ):
        experiment.spec_from_dict({**base, "variants": other})


def test_the_authors_split_is_refused_for_a_space_of_designs_before_any_run():
    from morphgen import experiment

    eight = {f"{part}_{k}": {} for k in range(1, 5) for part in ("upper_leg", "lower_leg")}
    spec = {
        "name": "x",
        "tasks": ["ant"],
        "run": {"space": eight},
        "variants": ["random"],
        "scoring": {"split": "authors"},
    }
    with pytest.raises(ConfigError, match=r"scoring.split on ant: .*authors' grids.*use split = \"box\""):
        experiment.spec_from_dict(spec)
    experiment.spec_from_dict({**spec, "run": {}})  # the paper's space takes it


@pytest.mark.parametrize("name", tasks.names())
def test_every_joint_sits_on_the_limbs_it_joins_across_each_parameter_s_whole_range(name):
    from morphgen import testing

    testing.check_joints(name)


def test_the_walker_s_ankle_stays_at_the_shin_s_end_at_every_foot_length():
    import mujoco

    task = tasks.get("walker2d")
    for foot in (0.02, 0.05, 0.1, 0.15, 0.5):
        model = task.make_env({"foot": foot}).model
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        for side in ("", "_left"):
            ankle = data.xanchor[model.joint(f"foot{side}_joint").id]
            shin = model.geom(f"leg{side}_geom")
            bottom = data.geom_xpos[shin.id] - data.geom_xmat[shin.id].reshape(3, 3)[:, 2] * shin.size[1]
            assert np.abs(ankle - bottom).max() < 1e-12, f"foot {foot}: the ankle is off the shin's end"


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        (
            {"space": {"foot": {"train": [0.08, 0.12]}}},
            r"space.foot.train \[0.08, 0.12\] is not a whole number of steps of 0.025",
        ),
        (
            {"space": {"foot": {"outer": [0.05, 0.5], "step": 0.3}}},
            r"space.foot.outer \[0.05, 0.5\] .*\(e.g. \[0.05, 0.35\]\) or",
        ),
        (
            {"train_box": {"thigh": [0.3, 0.415]}},
            r"train_box.thigh \[0.3, 0.415\] .*\(e.g. \[0.3, 0.4\] or \[0.3, 0.425\]",
        ),
        ({"space": {"foot": {"train": [0.1, 0.14]}}}, r"space.foot.train \[0.1, 0.14\] is not a whole number"),
        (
            {"space": {"foot": {"train": [0.075, 0.125]}}, "train_box": {"foot": [0.1, 0.15]}},
            r"train_box.foot \[0.1, 0.15\] is not inside space.foot.train \[0.075, 0.125\]: train_box narrows",
        ),
    ],
)
def test_a_range_its_step_does_not_divide_or_a_train_box_wider_than_the_space_s_is_refused(settings, match):
    with pytest.raises(ConfigError, match=match):
        cfgmod.plan({"task": "walker2d", **settings})


def test_a_train_box_outside_the_outer_range_or_filling_the_outer_box_is_refused():
    with pytest.raises(
        ConfigError, match=r"train_box.thigh \[0.1, 0.3\] must lie inside the outer range \[0.225, 0.5\]"
    ):
        cfgmod.plan({"task": "walker2d", "train_box": {"thigh": [0.1, 0.3]}})
    whole = {"thigh": [0.225, 0.5], "shin": [0.25, 0.8]}
    with pytest.raises(
        ConfigError, match=r"train_box: the training box is the whole outer box .*no morphology is left"
    ):
        cfgmod.plan({"task": "walker2d", "train_box": whole})
    with pytest.raises(ConfigError, match=r"space: the training box is the whole outer box \(foot \[0.05, 0.2\]\)"):
        cfgmod.plan({"task": "walker2d", "space": {"foot": {"train": [0.05, 0.2], "outer": [0.05, 0.2]}}})
    one_side = cfgmod.plan({"task": "walker2d", "train_box": {"thigh": [0.225, 0.5]}})
    assert len(one_side.spaced.test_set()) > 0, "a box that fills one parameter's range still leaves the other's"


def test_train_box_narrows_a_training_range_the_space_gives_and_sets_one_it_does_not():
    narrowed = cfgmod.plan(
        {"task": "walker2d", "space": {"foot": {"train": [0.075, 0.15]}}, "train_box": {"foot": [0.1, 0.125]}}
    )
    assert narrowed.space["foot"]["train"] == [0.1, 0.125] == narrowed.train_box["foot"]
    widened = cfgmod.plan({"task": "walker2d", "space": {"foot": {}}, "train_box": {"foot": [0.05, 0.175]}})
    assert widened.space["foot"]["train"] == [0.05, 0.175]
    assert cfgmod.plan(narrowed.to_dict()).to_dict() == narrowed.to_dict()


@pytest.mark.parametrize(
    "settings",
    [
        {"task": "walker2d"},
        {"task": "walker2d", "train_box": {"thigh": [0.3, 0.4]}},
        {"task": "walker2d", "space": {"foot": {"train": [0.1, 0.125]}, "thigh_left": {}}},
        {"task": "walker2d", "space": {"thigh_left": {}, "shin_left": {}, "foot": {}}},
        {"task": "bipedal", "space": {"leg_width_1": {}, "terrain_roughness": {"outer": [0.0, 2.0]}}},
        {"task": "ant", "train_box": {"upper_leg": [0.6, 1.2]}},
    ],
)
def test_no_set_point_leaves_its_box_or_a_limit_and_no_body_is_in_both_the_training_and_the_test_set(settings):
    task = cfgmod.plan(settings).spaced
    sets = task.sets()
    train_box = np.array([p.train for p in task.varied])
    outer = np.array([p.outer for p in task.varied])
    limits = np.array([p.limits for p in task.varied])
    for name, points in sets.items():
        box = train_box if name != "test" else outer
        assert np.all((points >= box[:, 0] - 1e-12) & (points <= box[:, 1] + 1e-12)), name
        assert np.all((points >= limits[:, 0]) & (points <= limits[:, 1])), name
    train, test = ({tuple(row) for row in sets[k].round(9).tolist()} for k in ("train", "test"))
    assert not train & test, "a body scored as both train and test"


def test_roughness_0_is_flat_ground_and_1_gymnasium_s_terrain():
    import gymnasium as gym

    task = tasks.get("bipedal")
    flat = task.make_env({"terrain_roughness": 0.0})
    flat.reset(seed=4)
    assert np.ptp(flat.terrain_y) == 0.0
    ours, theirs = task.make_env({"terrain_roughness": 1.0}), gym.make("BipedalWalker-v3").unwrapped
    ours.reset(seed=4)
    theirs.reset(seed=4)
    assert ours.terrain_y == theirs.terrain_y


def test_the_effects_chart_has_a_panel_per_variant_for_any_number_and_one_legend(tmp_path, monkeypatch):
    from morphgen.analysis import figures, report

    task = tasks.spaced("walker2d", {"thigh_left": {}, "shin_left": {}, "foot": {}})
    rng = np.random.default_rng(0)
    variants = ["random", "uniform", "beta", "bandit", "alp-gmm"]
    rows = []
    for v in variants:
        main = rng.uniform(0, 0.3, 3)
        for k, name in enumerate(task.param_names):
            rows.append(
                {
                    "task": "walker2d", "variant": v, "parameter": name, "main": main[k],
                    "main_low": main[k] - 0.01, "main_high": main[k] + 0.01, "total": main[k] + 0.05,
                    "total_low": main[k], "total_high": main[k] + 0.1, "unexplained": 0.05, "q2": 0.9,
                    "degree": 3, "terms": 20, "reliable": v != "bandit", "estimator": "chaos",
                }
            )  # fmt: skip
    table = pd.DataFrame(rows, columns=report.EFFECT_COLUMNS)
    drawn = {}
    monkeypatch.setattr(figures, "_save", lambda fig, out, name: drawn.setdefault("fig", fig))
    figures.effects(table, task, tmp_path)
    fig = drawn["fig"]
    titled = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title().split(" (")[0] for ax in titled] == variants, "each variant in its own panel"
    assert "not reliable" in titled[3].get_title()
    assert all(ax.get_xlabel() and ax.get_ylabel() for ax in titled if ax.get_subplotspec().is_first_col())
    assert all(ax.get_xlabel() for ax in titled)
    assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)


def test_gym_make_refuses_a_paper_parameter_beside_both_its_followers_as_a_space_does():
    import gymnasium as gym

    both = {"thigh": 1.0, "thigh_left": 0.4, "thigh_right": 0.35}
    with pytest.raises(ConfigError, match=r"morphology gives thigh 1 and thigh_right 0.35, thigh_left 0.4: .*ignored"):
        gym.make("morphgen/Walker2d-v0", morphology=both)
    gym.make("morphgen/Walker2d-v0", morphology=dict.fromkeys(both, 0.4)).close()  # one value for all: consistent
    with pytest.raises(ConfigError, match="space.thigh varies nothing"):
        tasks.spaced("walker2d", {name: {} for name in both})
    one = gym.make("morphgen/Walker2d-v0", morphology={"thigh": 0.3, "thigh_left": 0.4})
    assert one.unwrapped.morphology[list(tasks.get("walker2d").all_names).index("thigh_right")] == 0.3
    one.close()


def test_a_space_is_its_own_simulator_free_thing_and_a_task_answers_for_it():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from morphgen.space.space import Param, Space\n"
        "p = [Param(n, 1.0, 'm', (0.5, 1.5), (0.2, 1.8), 0.1, (0.01, 5.0)) for n in ('a', 'b', 'c')]\n"
        "space = Space('mine', tuple(p), ('a', 'c'))\n"
        "assert space.param_names == ('a', 'c') and len(space.validation_set()) == 36\n"
        "wide = space.with_space({'b': {}, 'c': {}})\n"
        "assert wide.param_names == ('b', 'c') and wide.full([0.7, 0.9]).tolist() == [1.0, 0.7, 0.9]\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'Box2D', 'torch')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
    task = tasks.get("walker2d").with_space({"foot": {}, "thigh_left": {}})
    assert isinstance(task.morphologies, tasks.base.Space) and task.morphologies.owner == "walker2d"
    assert task.validation_set().tobytes() == task.morphologies.validation_set().tobytes()
    assert task.with_space("paper") is task and task.with_train_box({}) is task
    with pytest.raises(AttributeError, match="'Task' object has no attribute 'nothing'"):
        task.nothing  # noqa: B018

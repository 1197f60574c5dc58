"""Body files: a TOML file naming a MuJoCo model and its parameters becomes a task like a built-in one."""

import json
import warnings
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.mujoco.mujoco_env import expand_model_path
from helpers import tiny_run

import morphgen
from morphgen import experiment, tasks, testing
from morphgen.analysis import report
from morphgen.errors import ConfigError, PluginError
from morphgen.tasks import body_file

WALKER = """\
name = "{name}"
gymnasium = "Walker2d-v5"
[params.thigh]
geom = "thigh_geom"
change = "length"
range = [1.2, 1.6]
[params.shin_radius]
geom = "leg_geom"
change = "radius"
range = [0.8, 1.2]
[params.torso_mass]
body = "torso"
change = "mass"
range = [0.5, 1.5]
[params.foot_grip]
geom = "foot_geom"
change = "friction"
range = [0.5, 1.0]
[params.hip_gear]
actuator = "thigh_joint"
change = "gear"
range = [0.8, 1.2]
[params.knee_range]
joint = "leg_joint"
change = "range"
range = [0.6, 1.0]
[params.knee_damping]
joint = "leg_joint"
change = "damping"
range = [0.5, 2.0]
"""


def body(tmp_path: Path, text: str, name: str = "body.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def walker(tmp_path, request):
    """A walker body file with one parameter of each kind of change, named for the test."""
    name = f"walker-{request.node.name[:40].replace('[', '-').replace(']', '')}"
    return tasks.get(body_file.register(body(tmp_path, WALKER.format(name=name)))[0])


def test_a_body_file_at_its_default_is_its_gymnasium_environment_step_for_step_and_in_the_lockstep(walker):
    ours, ref = gym.make(walker.env_id).unwrapped, gym.make("Walker2d-v5").unwrapped
    assert np.array_equal(ours.model.geom_size, ref.model.geom_size)
    assert np.array_equal(ours.reset(seed=4)[0], ref.reset(seed=4)[0])
    for t, action in enumerate(np.random.default_rng(0).uniform(-1, 1, (200, 6))):
        a, b = ours.step(action), ref.step(action)
        assert np.array_equal(a[0], b[0]) and a[1:3] == b[1:3], t
        if a[2]:
            break
    testing.check_task(walker.name)  # check_env at every corner; the lock-step bit for bit as one env at a time
    testing.check_joints(walker.name)


def test_each_change_edits_what_it_names_and_nothing_else(walker):
    default = walker.make_env().model
    changed = {
        "thigh": lambda m: m.geom("thigh_geom").size[1] / default.geom("thigh_geom").size[1],
        "shin_radius": lambda m: m.geom("leg_geom").size[0] / default.geom("leg_geom").size[0],
        "torso_mass": lambda m: m.body("torso").mass[0] / default.body("torso").mass[0],
        "foot_grip": lambda m: m.geom("foot_geom").friction[0] / default.geom("foot_geom").friction[0],
        "hip_gear": lambda m: m.actuator_gear[0, 0] / default.actuator_gear[0, 0],
        "knee_range": lambda m: m.joint("leg_joint").range[0] / default.joint("leg_joint").range[0],
        "knee_damping": lambda m: m.joint("leg_joint").damping[0] / default.joint("leg_joint").damping[0],
    }
    for name, ratio in changed.items():
        model = walker.make_env({name: 1.3}).model
        assert ratio(model) == pytest.approx(1.3), name
        for other, other_ratio in changed.items():
            if other != name and not (name == "thigh" and other == "torso_mass"):
                assert other_ratio(model) == pytest.approx(1.0), (name, other)
    long = walker.make_env({"thigh": 1.6}).model
    assert long.body("leg").pos[2] == pytest.approx(default.body("leg").pos[2] - 0.6 * 0.45)  # the knee follows
    assert long.body("torso").pos[2] == pytest.approx(default.body("torso").pos[2] + 0.6 * 0.45)  # feet stay put


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('gymnasium = "Walker2d-v5"\n[params.a]\ngeom = "torso_gem"\nchange = "length"\nrange = [0.5, 1]',
         r"body.toml: params.a.geom: the model has no geom 'torso_gem'; did you mean 'torso_geom'\?"),
        ('gymnasium = "Walker2d-v5"\n[params.a]\ngeom = "floor"\nchange = "length"\nrange = [0.5, 1]',
         r"body.toml: params.a: geom 'floor' is a plane; a length change takes a capsule or cylinder"),
        ('gymnasium = "Walker2d-v5"\n[params.a]\ngeom = "torso_geom"\nchange = "length"\nrange = [0, 1.5]',
         r"body.toml: params.a.range 0 makes the length zero or negative"),
        ('gymnasium = "Walker2d-v5"\n[params.a]\ngeom = "torso_geom"\nchange = "twist"\nrange = [0.5, 1]',
         r"params.a.change must be one of length, radius, mass, density, friction for a geom, got 'twist'"),
        ('gymnasium = "Walker2d-v5"\n[params.a]\nbdy = "torso"\nchange = "mass"\nrange = [0.5, 1]',
         r"body.toml: unknown key params.a.bdy; did you mean 'body'\?"),
        ('gymnasium = "CartPole-v1"\n[params.a]\ngeom = "x"\nchange = "length"\nrange = [0.5, 1]',
         r"gymnasium = 'CartPole-v1' is not a MuJoCo environment"),
        ('gymnasium = "Walker2d-v9"\n[params.a]\ngeom = "x"\nchange = "length"\nrange = [0.5, 1]',
         r"gymnasium = 'Walker2d-v9' is not a gymnasium environment id; did you mean 'Walker2d-v5'\?"),
        ('gymnasium = "Walker2d-v5"\nxml = "broken.xml"\n[params.a]\ngeom = "x"\nchange = "length"\nrange = [0.5, 1]',
         r"body.toml: xml .*broken.xml does not compile: .*size 0 must be positive"),
        ('gymnasium = "Walker2d-v5"\nxml = "garbled.xml"\n[params.a]\ngeom = "x"\nchange = "length"\nrange = [0.5, 1]',
         r"body.toml: xml .*garbled.xml does not compile: "),
        ('gymnasium = "Walker2d-v5"\nxml = "../else.xml"\n[params.a]\ngeom = "x"\nchange = "length"\nrange = [0.5, 1]',
         r"xml '../else.xml' must lie in the body file's folder"),
    ],
)  # fmt: skip
def test_a_bad_body_file_is_one_line_naming_the_file_and_key_and_trains_nothing(tmp_path, text, match):
    (tmp_path / "broken.xml").write_text('<mujoco><worldbody><geom type="capsule" size="-1"/></worldbody></mujoco>')
    (tmp_path / "garbled.xml").write_text("<mujoco><worldbody>")
    path = body(tmp_path, f'name = "bad"\n{text}\n')
    with pytest.raises(ConfigError, match=match) as caught:
        morphgen.train(task=str(path), generations=1, out=tmp_path / "run", progress=False)
    assert "\n" not in str(caught.value) and not (tmp_path / "run").exists()


def test_an_mjcf_beside_the_body_file_is_simulated_and_copied_into_the_run(tmp_path):
    xml = Path(expand_model_path("walker2d_v5.xml")).read_text().replace('"torso_geom"', '"chest"')
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "mine.xml").write_text(xml)
    text = 'name = "own-xml-walker"\ngymnasium = "Walker2d-v5"\nxml = "models/mine.xml"\n'
    text += '[params.chest]\ngeom = "chest"\nchange = "length"\nrange = [0.8, 1.2]\n'
    path = body(tmp_path, text)
    out = tmp_path / "run"
    data = {
        "task": str(path),
        "generations": 2,
        "optimizer": {"popsize": 4},
        "rollout": {"backend": "serial", "max_steps": 20},
    }
    morphgen.train(data, out=out, progress=False)
    config = json.loads((out / "config.json").read_text())
    assert config["task"] == "own-xml-walker" and config["body"] == {
        "file": "body/body.toml",
        "sha256": body_file.digest(path),
    }
    assert (out / "body" / "models" / "mine.xml").read_text() == xml
    assert tasks.get("own-xml-walker").make_env().model.geom("chest").size[1] == pytest.approx(0.2)


def test_a_run_keeps_its_body_file_and_refuses_one_that_changed(tmp_path):
    path = body(tmp_path, WALKER.format(name="kept-walker"))
    out = tmp_path / "run"
    data = {
        "task": str(path),
        "generations": 2,
        "optimizer": {"popsize": 4},
        "rollout": {"backend": "serial", "max_steps": 20},
    }
    morphgen.train(data, out=out, progress=False)
    before = (out / "generations.csv").read_bytes()
    path.write_text(path.read_text().replace("[1.2, 1.6]", "[1.1, 1.6]"))  # the user's file changes later
    morphgen.train(resume=out, generations=3, progress=False)  # the run resumes on its own copy
    assert (out / "generations.csv").read_bytes().startswith(before)
    kept = out / "body" / "body.toml"
    kept.write_text(kept.read_text().replace("[0.8, 1.2]", "[0.7, 1.2]"))  # the run's own copy edited
    with pytest.raises(
        ConfigError, match=r"run/body/body.toml changed since the run or experiment keeping it was made"
    ):
        morphgen.train(resume=out, generations=4, progress=False)
    with pytest.raises(PluginError, match=r"body.toml changed since the body 'kept-walker' was read from it"):
        body_file.register(path)  # the changed file is another body under a taken name


@pytest.mark.slow
def test_a_body_file_trains_scores_and_reports_in_a_tiny_experiment_and_a_changed_one_is_refused(tmp_path):
    (tmp_path / "bodies").mkdir()
    path = body(tmp_path / "bodies", WALKER.format(name="exp-walker"), "exp-walker.toml")
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'name = "bodies"\ntasks = ["bodies/exp-walker.toml"]\nseeds = 1\n[run]\ngenerations = 2\n'
        '[run.optimizer]\npopsize = 4\n[run.rollout]\nmax_steps = 20\n[variants.random]\nschedule = "random"\n'
    )
    out = tmp_path / "exp"
    experiment.run_experiment(experiment.load_spec(spec), out, jobs=1, progress=False)
    report.build(out)
    assert (
        out / "runs" / "exp-walker" / "random" / "seed-0" / "body" / "exp-walker.toml"
    ).read_bytes() == path.read_bytes()
    assert (out / "body" / "exp-walker" / "exp-walker.toml").read_bytes() == path.read_bytes()
    scores = morphgen.load_experiment(out).scores
    assert set(scores["task"]) == {"exp-walker"} and len(scores) > 0
    assert "exp-walker" in (out / "report" / "index.html").read_text()
    original = path.read_text()
    path.write_text(original.replace("[1.2, 1.6]", "[1.1, 1.6]"))
    with pytest.raises(
        PluginError, match=r"exp-walker.toml changed since the body 'exp-walker' was (read from it|kept in)"
    ):
        experiment.run_experiment(experiment.load_spec(spec), out, jobs=1, progress=False)
    path.write_text(original)
    kept = out / "body" / "exp-walker" / "exp-walker.toml"
    kept.write_text(kept.read_text() + "# edited\n")  # the experiment's own copy, not its experiment.json
    with pytest.raises(
        PluginError, match=r"body/exp-walker/exp-walker.toml changed since the run or experiment"
    ) as caught:
        experiment.stored_spec(out)
    assert "experiment.json" not in str(caught.value)


def test_a_class_the_lockstep_does_not_read_runs_one_env_at_a_time_and_says_so_once(tmp_path):
    text = 'name = "long-pole"\ngymnasium = "InvertedPendulum-v5"\n'
    text += '[params.pole]\ngeom = "cpole"\nchange = "length"\nrange = [1.0, 1.5]\n'
    path = body(tmp_path, text)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        name, _ = body_file.register(path)
        tasks.get(name)
    assert [str(w.message) for w in said if "one env at a time" in str(w.message)] == [
        "body 'long-pole' (InvertedPendulumEnv) runs one env at a time: the lock-step batch computes the steps "
        "of Walker2dEnv, HopperEnv, HalfCheetahEnv, SwimmerEnv, AntEnv only"
    ]
    model = tasks.get(name).make_env({"pole": 1.5}).model
    assert model.geom("cpole").size[1] == pytest.approx(
        1.5 * mujoco.MjModel.from_xml_path(expand_model_path("inverted_pendulum.xml")).geom("cpole").size[1]
    )


def _one_param(text: str) -> str:
    return (
        f'name = "steps"\ngymnasium = "Walker2d-v5"\n[params.thigh]\ngeom = "thigh_geom"\nchange = "length"\n{text}\n'
    )


def test_a_body_file_s_ranges_are_whole_steps_and_its_default_outer_range_is_half_the_range_wider_in_steps(tmp_path):
    with pytest.raises(ConfigError, match=r"params.thigh.range \[1, 1.5\] is not a whole number of steps of 0.3"):
        body_file.register(body(tmp_path, _one_param("range = [1.0, 1.5]\nstep = 0.3")))
    with pytest.raises(ConfigError, match=r"params.thigh.outer \[0.3, 1.8\] is not a whole number of steps of 0.16"):
        body_file.register(body(tmp_path, _one_param("range = [0.6, 1.4]\nouter = [0.3, 1.8]"), "b.toml"))
    text = _one_param("range = [0.6, 1.4]").replace('"steps"', '"stepped"')
    task = tasks.get(body_file.register(body(tmp_path, text, "c.toml"))[0])
    (thigh,) = task.varied
    assert thigh.train == (0.6, 1.4) and thigh.step == pytest.approx(0.16)
    assert thigh.outer == pytest.approx((0.12, 1.88)), "half the range (2.5 steps) wider, rounded up to 3 steps"
    test = task.test_set()[:, 0]
    assert test.min() == pytest.approx(0.12) and test.max() == pytest.approx(1.88), "the grid ends on its edges"
    assert len(np.unique(np.round(np.diff(np.sort(np.concatenate([test, task.train_set()[:, 0]]))), 9))) == 1
    tasks.spaced(task.name, {"thigh": {"outer": list(thigh.outer)}})  # the range it gives itself is accepted
    assert tasks.spaced(task.name, {"thigh": {}}).varied[0].outer == thigh.outer, "a [space.thigh] table of nothing"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("range = [1.0, 1e9]", r"params.thigh.range 1000000000.0 is outside \[0.01, 100\]"),
        ("range = [1.0, 1.5]\ndefault = 0.001", r"params.thigh.default 0.001 is outside \[0.01, 100\]"),
        ("range = [1.0, 1.5]\nstep = 0", r"params.thigh.step must be a number in \(0, 0.5\]"),
        ("range = [1.0, 1.5]\nstep = true", r"params.thigh.step must be a number"),
    ],
)
def test_a_body_file_factor_outside_what_a_simulation_can_step_is_one_line(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match) as caught:
        body_file.register(body(tmp_path, _one_param(text)))
    assert "\n" not in str(caught.value)


def test_two_parameters_making_one_change_of_one_element_are_refused_instead_of_compounding(tmp_path):
    text = (
        _one_param("range = [1.0, 1.5]")
        + '[params.again]\ngeom = "thigh_geom"\nchange = "length"\nrange = [0.8, 1.5]\n'
    )
    with pytest.raises(
        ConfigError, match=r"params.again changes the length of geom 'thigh_geom', as params.thigh does"
    ):
        body_file.register(body(tmp_path, text))
    fine = text.replace('change = "length"\nrange = [0.8', 'change = "radius"\nrange = [0.8').replace(
        '"steps"', '"two"'
    )
    assert tasks.get(body_file.register(body(tmp_path, fine, "fine.toml"))[0]).param_names == ("thigh", "again")


def test_a_bool_is_no_morphology_value_and_a_parameter_given_twice_is_refused(capsys):
    from helpers import cli

    with pytest.raises(ConfigError, match=r"morphology parameter 'thigh' must be a number in .*got True"):
        gym.make("morphgen/Hopper-v0", morphology={"thigh": True})
    code, err = cli(capsys, "export-body", "--task", "hopper", "--morphology", "thigh=0.3", "--morphology", "thigh=0.4",
                    "--out", "never.xml")  # fmt: skip
    assert code == 2 and "--morphology gives thigh twice (0.3 and 0.4); give each parameter once" in err
    assert not Path("never.xml").exists()


def test_body_file_errors_say_what_they_mean(tmp_path, capsys):
    with pytest.raises(ConfigError, match=r"name must be a word of ASCII letters, digits"):
        body_file.register(body(tmp_path, _one_param("range = [1.0, 1.5]").replace('"steps"', '"wälker"')))
    gear = 'name = "g"\ngymnasium = "Walker2d-v5"\n[params.a]\nactuator = "thigh_joint"\n'
    gear += 'change = "length"\nrange = [1, 2]\n'
    with pytest.raises(ConfigError, match=r"must be one of gear for an actuator, got 'length'"):
        body_file.register(body(tmp_path, gear, "gear.toml"))
    mass = 'name = "m"\ngymnasium = "Walker2d-v5"\n[params.a]\nbody = "torsoo"\nchange = "mass"\nrange = [1, 2]\n'
    with pytest.raises(ConfigError, match=r"the model has no body 'torsoo'; did you mean 'torso'\? \(its bodies: "):
        body_file.register(body(tmp_path, mass, "mass.toml"))
    with pytest.raises(ConfigError, match=r"body is what a run records of its body file, not a setting: give the body"):
        morphgen.config.plan({"task": "walker2d", "body": {"file": "x.toml"}})
    name, sha = body_file.register(body(tmp_path, WALKER.format(name="returned")))
    assert (name, len(sha)) == ("returned", 64), "register gives the task's name and the file's digest"


def test_a_body_changed_beside_its_kept_copy_is_named_with_the_file_that_changed(tmp_path):
    xml = Path(expand_model_path("walker2d_v5.xml")).read_text()
    (tmp_path / "strider.xml").write_text(xml)
    text = 'name = "kept-strider"\ngymnasium = "Walker2d-v5"\nxml = "strider.xml"\n'
    text += '[params.thigh]\ngeom = "thigh_geom"\nchange = "length"\nrange = [1.0, 1.5]\n'
    path = body(tmp_path, text, "strider.toml")
    out = tmp_path / "run"
    morphgen.train(
        tiny_run(task=str(path), generations=1, rollout={"backend": "serial", "max_steps": 5}), out=out, progress=False
    )
    (tmp_path / "strider.xml").write_text(xml.replace('name="torso"', 'name="torso" ') + "<!-- edited -->")
    with pytest.raises(PluginError, match=r"strider.toml changed since the body 'kept-strider' was read from it"):
        body_file.register(path)  # the user's file changed under the name it was read by
    kept_xml = out / "body" / "strider.xml"
    kept_xml.write_text(kept_xml.read_text() + "<!-- edited -->")
    with pytest.raises(PluginError, match=r"run/body/strider.toml or .*run/body/strider.xml changed since the run"):
        morphgen.train(resume=out, generations=2, progress=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "strider.xml").write_text(xml)
    twin = body(other, text.replace("[1.0, 1.5]", "[1.0, 1.4]"), "strider.toml")
    with pytest.raises(PluginError, match=r"two body files are named 'kept-strider': .* and .*other/strider.toml"):
        body_file.register(twin)

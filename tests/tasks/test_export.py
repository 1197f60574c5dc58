"""Bodies out: an exported MJCF file compiles to the model the environment simulates."""

import gymnasium as gym
import mujoco
import numpy as np
import pandas as pd
import pytest
from helpers import GYMNASIUM, MUJOCO, cli

import morphgen
from morphgen import tasks
from morphgen.tasks import export

FIELDS = (
    "geom_size",
    "geom_pos",
    "geom_quat",
    "geom_friction",
    "body_pos",
    "body_quat",
    "body_mass",
    "body_inertia",
    "jnt_pos",
    "jnt_range",
    "actuator_gear",
)
RTOL = 1e-5  # MuJoCo writes its XML numbers to six significant digits


def assert_same_model(a: mujoco.MjModel, b: mujoco.MjModel) -> None:
    assert (a.nq, a.nv, a.nu, a.ngeom, a.nbody) == (b.nq, b.nv, b.nu, b.ngeom, b.nbody)
    for field in FIELDS:
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=RTOL, atol=1e-9, err_msg=field)
    np.testing.assert_allclose(a.opt.gravity, b.opt.gravity, rtol=RTOL, err_msg="gravity")


def model_of(task, morphology, env=None):
    made = task.make_env(morphology, **(env or {}))
    try:
        return made.model
    finally:
        made.close()


@pytest.mark.parametrize(("name", "gym_id"), [(name, GYMNASIUM[name][0]) for name in MUJOCO])
def test_an_exported_body_compiles_to_the_environments_model_and_the_default_to_gymnasiums(tmp_path, name, gym_id):
    task = tasks.get(name)
    world = {k: v for k, v in {"friction": 1.5, "gravity": 7.0, "viscosity": 0.2}.items() if k in task.all_names}
    changed = {p.name: p.outer[1] for p in task.varied} | world
    out = export.write_body(task, changed, tmp_path / "body.xml")
    written = mujoco.MjModel.from_xml_path(str(out))
    assert_same_model(written, model_of(task, changed))
    assert written.opt.gravity[2] == pytest.approx(-world.get("gravity", 9.81))
    assert not np.allclose(written.body_mass, model_of(task, None).body_mass), "the body changed"
    default = mujoco.MjModel.from_xml_path(str(export.write_body(task, None, tmp_path / "default.xml")))
    env = gym.make(gym_id)
    assert_same_model(default, env.unwrapped.model)
    env.close()


def test_a_set_is_one_file_per_body_with_an_index_of_its_values(tmp_path, capsys):
    code, err = cli(capsys, "export-body", "--task", "walker2d", "--of", "test", "--out", str(tmp_path / "test"))
    assert code == 0, err
    task = tasks.get("walker2d")
    index = pd.read_csv(tmp_path / "test" / export.INDEX)
    expected = task.full(task.test_set())
    assert len(index) == len(expected) and list(index.columns) == ["file", "set", "index", *task.all_names]
    np.testing.assert_array_equal(index[list(task.all_names)].to_numpy(), expected)
    for row in index.itertuples():
        model = mujoco.MjModel.from_xml_path(str(tmp_path / "test" / row.file))
        assert_same_model(model, model_of(task, expected[row.index]))
    assert sorted(p.name for p in (tmp_path / "test").iterdir()) == sorted([export.INDEX, *index["file"]])


def test_a_runs_body_carries_its_env_settings_and_one_parameter_per_flag(tmp_path, capsys):
    run = tmp_path / "run"
    settings = {"task": "walker2d", "generations": 1, "optimizer": {"popsize": 2}, "env": {"foot_friction": 0.9}}
    morphgen.train({**settings, "rollout": {"backend": "serial", "max_steps": 5}}, out=run, progress=False)
    args = ["export-body", "--run", str(run), "--morphology", "thigh=0.4", "--morphology", "foot=0.15"]
    code, err = cli(capsys, *args, "--out", str(tmp_path / "body.xml"))
    assert code == 0, err
    written = mujoco.MjModel.from_xml_path(str(tmp_path / "body.xml"))
    task = tasks.get("walker2d")
    assert_same_model(written, model_of(task, {"thigh": 0.4, "foot": 0.15}, {"foot_friction": 0.9}))
    foot = mujoco.mj_name2id(written, mujoco.mjtObj.mjOBJ_GEOM, "foot_geom")
    assert written.geom_friction[foot, 0] == pytest.approx(0.9)


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (
            ["--task", "bipedal"],
            "task 'bipedal' is not a MuJoCo body; bodies are written for walker2d, ant, hopper, halfcheetah",
        ),
        (["--task", "ant", "--morphology", "torso"], "--morphology takes one name=value, e.g. thigh=0.3; got 'torso'"),
        (["--task", "ant", "--morphology", "torsoo=0.3"], "unknown morphology parameter 'torsoo' for task 'ant'"),
        (["--task", "ant", "--morphology", "torso=-1"], "morphology parameter 'torso' must be finite, positive"),
        (["--task", "ant", "--run", "x"], "give --task NAME or --run DIR (one of them)"),
        (["--task", "ant", "--of", "test", "--morphology", "torso=0.3"], "give --morphology name=value or --of SET"),
        (["--run", "nowhere"], "nowhere is not a morphgen run directory"),
    ],
)
def test_a_bad_export_is_one_line_naming_what_to_change_and_writes_nothing(tmp_path, capsys, args, said):
    code, err = cli(capsys, "export-body", *args, "--out", str(tmp_path / "out.xml"))
    assert code == 2 and said in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out.xml").exists()


def test_rough_or_hilly_ground_is_written_as_the_height_field_its_reset_seed_draws(tmp_path):
    task = tasks.get("ant")
    ground = {"terrain_roughness": 0.1, "hill_height": 0.5}
    for seed in (0, 7):
        out = export.write_body(task, ground, tmp_path / f"ground-{seed}.xml", ground_seed=seed)
        written = mujoco.MjModel.from_xml_path(str(out))
        env = task.make_env(ground)
        env.reset(seed=seed)
        heights = env.model.hfield_data * env.model.hfield_size[0, 2]
        env.close()
        np.testing.assert_allclose(written.hfield_data * written.hfield_size[0, 2], heights, atol=1e-5)
        assert heights.max() > 0.1, "not the flat floor"
    first, other = (mujoco.MjModel.from_xml_path(str(tmp_path / f"ground-{s}.xml")).hfield_data for s in (0, 7))
    assert not np.array_equal(first, other)


def test_an_export_never_replaces_or_mixes_with_files_it_did_not_write(tmp_path, capsys):
    mine = tmp_path / "mine.xml"
    mine.write_text("a user's model")
    folder = tmp_path / "theirs"
    folder.mkdir()
    (folder / "bodies.csv").write_text("their own table")
    (folder / "notes.txt").write_text("x")
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    cases = [
        (["--out", str(mine)], f"export-body --out {mine} exists; give a new file name"),
        (["--out", str(tmp_path)], f"export-body --out {tmp_path} is a folder; give a file name (FILE.xml)"),
        (["--of", "validation", "--out", str(folder)], "holds files no export wrote (bodies.csv, notes.txt)"),
        (["--out", str(run / "body.xml")], "that is inside the run or experiment directory"),
        (["--of", "validation", "--out", str(run)], "that is inside the run or experiment directory"),
    ]
    for args, said in cases:
        code, err = cli(capsys, "export-body", "--task", "walker2d", *args)
        assert code == 2 and said in err and len(err.strip().splitlines()) == 1, (args, err)
    assert mine.read_text() == "a user's model" and (folder / "bodies.csv").read_text() == "their own table"
    assert sorted(p.name for p in run.iterdir()) == ["config.json"]
    again = tmp_path / "again"
    for of in ("validation", "test"):  # an earlier export's folder is written again, its old files gone
        code, err = cli(capsys, "export-body", "--task", "walker2d", "--of", of, "--out", str(again))
        assert code == 0, err
    index = pd.read_csv(again / export.INDEX)
    assert sorted(p.name for p in again.iterdir()) == sorted([export.INDEX, *index["file"]])
    assert set(index["set"]) == {"test"}

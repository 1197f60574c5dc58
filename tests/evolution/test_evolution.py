"""Algorithm 1 end to end: files, determinism, resume after SIGKILL, checkpoints, bad config."""

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import table, tiny_run

import morphgen
from morphgen import config as cfgmod
from morphgen import schedules
from morphgen.cli import main as cli_main
from morphgen.errors import ConfigError, RunDirError


def small(task="bipedal", schedule="random", generations=3, **extra):
    """A short real run: real simulators, small population, short episodes."""
    return tiny_run(task=task, schedule={"name": schedule}, generations=generations, **extra)


@pytest.mark.parametrize("task", morphgen.tasks.names())
def test_short_run_writes_every_file(tmp_path, task):
    out = tmp_path / task
    hidden = 8  # the humanoid's full-covariance update at the default 20 (1,617 weights) takes seconds
    summary = morphgen.train(small(task, "bandit", controller={"hidden": hidden}), out=out, progress=False)
    for name in ("config.json", "generations.csv", "generalists.npz", "checkpoint.json", "schedule.json"):
        assert (out / name).exists(), name
    run = morphgen.load_run(out)
    cfg = run.config
    assert cfg["task"] == task and cfg["seed"] == 3 and cfg["generations"] == 3
    assert cfg["optimizer"]["stdev_init"] == (0.01 if task == "ant" else 0.1)
    assert cfg["schedule"]["settings"]["gamma"] == 0.01 and "torch" in cfg["versions"]
    df = run.generations
    assert list(df["generation"]) == [0, 1, 2]
    assert {"pop_best", "pop_median", "f", "best_f", "g_grew", "env_steps", "wall_s", "arm"} <= set(df.columns)
    assert len([c for c in df.columns if c.startswith("val_")]) == 36
    assert len([c for c in df.columns if c.startswith("alpha_")]) == 36
    assert np.allclose(df["f"], df[[f"val_{k:02d}" for k in range(36)]].mean(axis=1))
    assert (df["env_steps"] > 0).all() and (df["env_steps"] <= (4 + 36) * 30).all()
    assert df["g_grew"].iloc[0]
    assert len(run.generalists) == df["g_grew"].sum() == summary.generalists
    assert run.generalists[0].generation == 0 and run.generalists[0].f == df.loc[0, "f"]
    spaces = morphgen.tasks.get(task)
    assert run.final.shape == (spaces.obs_dim * hidden + hidden + hidden * spaces.act_dim + spaces.act_dim,)
    assert summary.final_f == pytest.approx(df["best_f"].iloc[-1])
    state = json.loads((out / "schedule.json").read_text())
    assert sum(state["counts"]) == 3
    assert df["f"].min() == pytest.approx(summary.final_f)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["bipedal", "walker2d", "ant"])
def test_same_seed_gives_identical_table(tmp_path, task):
    morphgen.train(small(task, "uniform"), out=tmp_path / "a", progress=False)
    morphgen.train(small(task, "uniform"), out=tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(table(tmp_path / "a"), table(tmp_path / "b"), check_exact=True)
    morphgen.train(small(task, "uniform", seed=8), out=tmp_path / "c", progress=False)
    assert not table(tmp_path / "a").equals(table(tmp_path / "c"))


@pytest.mark.slow
def test_extending_a_run_equals_running_it_straight(tmp_path):
    morphgen.train(small(schedule="bandit", generations=5), out=tmp_path / "straight", progress=False)
    morphgen.train(small(schedule="bandit", generations=3), out=tmp_path / "ext", progress=False)
    summary = morphgen.train(resume=tmp_path / "ext", generations=5, progress=False)
    assert summary.generations == 5
    pd.testing.assert_frame_equal(table(tmp_path / "straight"), table(tmp_path / "ext"), check_exact=True)
    a, b = morphgen.load_run(tmp_path / "straight"), morphgen.load_run(tmp_path / "ext")
    assert np.array_equal(a.final, b.final)
    assert [m.generation for m in a.generalists] == [m.generation for m in b.generalists]
    assert b.config["generations"] == 5


def test_shared_episode_seeds_option(tmp_path):
    data = small(rollout={"backend": "serial", "max_steps": 30, "episode_seeds": "shared"})
    morphgen.train(data, out=tmp_path / "crn", progress=False)
    morphgen.train(small(), out=tmp_path / "ind", progress=False)
    assert not table(tmp_path / "crn").equals(table(tmp_path / "ind"))


def _cli(*args):
    return [sys.executable, "-m", "morphgen.cli", *map(str, args)]


@pytest.mark.slow
def test_resume_after_sigkill_equals_uninterrupted_run(tmp_path):
    args = [
        "--task",
        "bipedal",
        "--schedule",
        "bandit",
        "--seed",
        "3",
        "--popsize",
        "6",
        "--backend",
        "serial",
        "--max-steps",
        "40",
        "--checkpoint-every",
        "2",
        "--quiet",
    ]
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    alongside = subprocess.Popen(_cli("train", *args, "--generations", "9", "--out", straight))
    proc = subprocess.Popen(_cli("train", *args, "--generations", "9", "--out", killed))
    deadline = time.time() + 120
    while time.time() < deadline:
        rows = (killed / "generations.csv").read_text().count("\n") - 1 if (killed / "generations.csv").exists() else 0
        if rows >= 5:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    partial = morphgen.load_run(killed).generations
    assert 5 <= len(partial) < 9, "killed mid-way"
    subprocess.run(_cli("train", "--resume", killed, "--quiet"), check=True)
    assert alongside.wait(timeout=120) == 0
    pd.testing.assert_frame_equal(table(straight), table(killed), check_exact=True)
    assert np.array_equal(morphgen.load_run(straight).final, morphgen.load_run(killed).final)


def test_corrupted_or_truncated_checkpoint_is_refused(tmp_path):
    out = tmp_path / "run"
    morphgen.train(small(generations=2), out=out, progress=False)
    manifest = json.loads((out / "checkpoint.json").read_text())
    ckpt = out / manifest["file"]
    good = ckpt.read_bytes()
    ckpt.write_bytes(good[: len(good) // 2])
    with pytest.raises(RunDirError, match="corrupted or truncated"):
        morphgen.train(resume=out, generations=4, progress=False)
    flipped = bytearray(good)
    flipped[len(flipped) // 3] ^= 0xFF
    ckpt.write_bytes(bytes(flipped))
    with pytest.raises(RunDirError, match="corrupted or truncated.*not used"):
        morphgen.train(resume=out, generations=4, progress=False)
    (out / "checkpoint.json").write_text("{not json")
    with pytest.raises(RunDirError, match="checkpoint.json is corrupted"):
        morphgen.train(resume=out, generations=4, progress=False)
    assert len(morphgen.load_run(out).generations) == 2, "the refused resume left the table alone"


def test_existing_run_directory_needs_force(tmp_path, capsys):
    out = tmp_path / "run"
    morphgen.train(small(generations=1), out=out, progress=False)
    before = (out / "generations.csv").read_bytes()
    with pytest.raises(RunDirError, match="already exists.*--force"):
        morphgen.train(small(generations=1), out=out, progress=False)
    assert (out / "generations.csv").read_bytes() == before
    code = cli_main(["train", "--task", "bipedal", "--generations", "1", "--out", str(out), "--quiet"])
    assert code == 2 and "already exists" in capsys.readouterr().err
    morphgen.train(small(generations=2, seed=1), out=out, force=True, progress=False)
    assert len(morphgen.load_run(out).generations) == 2


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"schedule": {"name": "zigzag"}}, "schedule.name: unknown schedule 'zigzag'; allowed: random"),
        ({"task": "hoppper"}, "task: unknown task 'hoppper'; allowed: bipedal, walker2d, ant, hopper"),
        ({"schedule": {"name": "gaussian", "sigma_fraction": 0}}, "schedule.sigma_fraction"),
        ({"generations": 0}, "generations must be an integer >= 1"),
        ({"train_box": {"leg_width": [17, 7]}}, "train_box.leg_width: low .* must be below high"),
        ({"optimizer": {"popsize": 6, "sigma": 1}}, "unknown key 'sigma' in \\[optimizer\\]"),
        ({"colour": "red"}, "unknown key 'colour' in the top level"),
        (
            {"rollout": {"backend": "gpu"}},
            "rollout.backend: unknown backend 'gpu'; allowed: serial, threads, processes, ray",
        ),
        ({"rollout": {"workers": 0}}, "rollout.workers must be an integer >= 1"),
        ({"optimizer": {"name": "adam"}}, "optimizer.name: unknown optimizer 'adam'; allowed: xnes"),
        ({"env": {"gravity": 3}}, "env.gravity: unknown setting for task .bipedal."),
    ],
)
def test_bad_config_fails_before_any_work(tmp_path, change, match):
    data = {**small(), **change}
    with pytest.raises(ConfigError, match=match):
        morphgen.train(data, out=tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_unknown_toml_key_names_the_field(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text('task = "walker2d"\n[schedule]\nname = "gaussian"\nsigma_fraction = 0.2\n[optimizer]\npopsiz = 4\n')
    code = cli_main(["train", "--config", str(cfg), "--out", str(tmp_path / "run")])
    assert code == 2
    assert (
        "unknown key 'popsiz' in [optimizer]; allowed: center_init, name, options, popsize" in capsys.readouterr().err
    )
    assert not (tmp_path / "run").exists()


def test_cli_config_file_flags_and_set(tmp_path, capsys):
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        'task = "walker2d"\ngenerations = 2\n[schedule]\nname = "gaussian"\nsigma_fraction = 0.2\n'
        '[optimizer]\npopsize = 6\n[rollout]\nbackend = "serial"\nmax_steps = 30\n'
    )
    out = tmp_path / "run"
    code = cli_main(
        [
            "train",
            "--config",
            str(cfg),
            "--seed",
            "4",
            "--set",
            "schedule.sigma_fraction=0.1",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    assert "final generalist validation f" in capsys.readouterr().out
    run = morphgen.load_run(out)
    assert run.config["task"] == "walker2d" and run.config["seed"] == 4
    assert run.config["schedule"]["settings"]["sigma_fraction"] == 0.1
    assert cli_main(["train", "--resume", str(out), "--generations", "3", "--quiet"]) == 0
    assert len(morphgen.load_run(out).generations) == 3


def test_the_docs_toml_example_is_a_valid_config_that_trains(tmp_path):
    page = (Path(__file__).parents[2] / "docs" / "training.md").read_text()
    block = page.split("```toml\n", 1)[1].split("```", 1)[0]
    data = tomllib.loads(block)
    cfg = cfgmod.plan(data)
    assert cfg.task == "ant" and cfg.schedule.name == "gaussian" and cfg.env["healthy_z_range"] == [0.2, 5.0]
    data.update(generations=1, optimizer={"popsize": 4}, rollout={"backend": "serial", "max_steps": 5})
    summary = morphgen.train(data, out=tmp_path / "run", progress=False)
    assert summary.generations == 1


@pytest.mark.slow
def test_resume_may_move_to_another_backend_but_not_change_results(tmp_path, capsys):
    morphgen.train(small(schedule="bandit", generations=4), out=tmp_path / "straight", progress=False)
    morphgen.train(small(schedule="bandit", generations=2), out=tmp_path / "moved", progress=False)
    code = cli_main(
        [
            "train",
            "--resume",
            str(tmp_path / "moved"),
            "--generations",
            "4",
            "--backend",
            "processes",
            "--workers",
            "2",
            "--quiet",
        ]
    )
    assert code == 0
    pd.testing.assert_frame_equal(table(tmp_path / "straight"), table(tmp_path / "moved"), check_exact=True)
    assert morphgen.load_run(tmp_path / "moved").config["rollout"]["backend"] == "processes"
    with pytest.raises(ConfigError, match="rollout.max_steps cannot change on resume"):
        morphgen.train(resume=tmp_path / "moved", rollout={"max_steps": 10}, progress=False)
    assert cli_main(["train", "--resume", str(tmp_path / "moved"), "--seed", "3"]) == 2
    assert "drop --seed" in capsys.readouterr().err


def test_naming_another_schedule_drops_the_previous_ones_settings():
    data = {"schedule": {"name": "gaussian", "sigma_fraction": 0.2}}
    cfgmod.set_dotted(data, "schedule.name", "gaussian")
    assert data["schedule"] == {"name": "gaussian", "sigma_fraction": 0.2}
    cfgmod.set_dotted(data, "schedule.name", "beta")
    assert data["schedule"] == {"name": "beta"}
    cfg = cfgmod.plan(data)
    assert cfg.schedule.name == "beta" and cfg.schedule.settings == schedules.default_settings("beta")


def test_a_plan_trains_as_it_is_and_cannot_be_changed_past_its_checks(tmp_path, monkeypatch):
    import dataclasses

    cfg = cfgmod.plan(small())
    checks = []
    real_check = cfgmod.check
    monkeypatch.setattr(cfgmod, "check", lambda c: (checks.append(c.task), real_check(c)))
    morphgen.train(cfg, out=tmp_path / "a", progress=False)
    assert checks == []  # the CLI's and the launcher's plans are not checked a second time
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.optimizer.popsize = 1
    with pytest.raises(TypeError, match=r"made by morphgen.config.plan\(settings\)"):
        dataclasses.replace(cfg, seed=-1)
    with pytest.raises(TypeError, match=r"made by morphgen.config.plan\(settings\)"):
        cfgmod.RunConfig(task="bipedal")
    with pytest.raises(ConfigError, match="optimizer.popsize must be an integer >= 2"):
        morphgen.train({**cfg.to_dict(), "optimizer": {"popsize": 1}}, out=tmp_path / "b", progress=False)
    assert checks == ["bipedal"] and not (tmp_path / "b").exists()
    with pytest.raises(ConfigError, match="rollout.workers = 1000000 is more than"):
        cfgmod.derived(cfg, placement={"backend": "processes", "workers": 10**6})
    with pytest.raises(ConfigError, match="seed must be an integer >= 0"):
        cfgmod.derived(cfg, seed=-1)
    assert cfgmod.derived(cfg, seed=7).seed == 7 and cfg.seed != 7


def test_settings_checked_again_build_their_environment_once(monkeypatch):
    from morphgen.tasks.base import Task

    built = []
    real = Task.make_env
    monkeypatch.setattr(Task, "make_env", lambda self, *a, **kw: (built.append(kw), real(self, *a, **kw))[1])
    for _ in range(3):
        cfgmod.plan(small(env={"hardcore": False}))
    cfgmod.plan(small(env={"hardcore": True}))
    assert built == [{"hardcore": False}, {"hardcore": True}]
    with pytest.raises(ConfigError, match="env.hardcore"):
        cfgmod.plan(small(env={"hardcore": 3}))

"""The command as a user meets it: one line for every error, a stop, a full disk; the same flags everywhere."""

import errno
import json
import os
import signal
import time

import numpy as np
import pytest
from helpers import FLAGS, cli, ended, run_dir, spawn_train, tiny_run, wait_rows

import morphgen
from morphgen import store
from morphgen.cli import main as cli_main
from morphgen.errors import ConfigError, Stopped
from morphgen.evolution.trainer import Trainer
from morphgen.rollout.backends.serial import SerialBackend


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_and_sigterm_stop_cleanly_with_one_line(tmp_path, sig, code):
    out = tmp_path / "stopped"
    proc = spawn_train(out, backend="processes")
    wait_rows(out, 3, proc)
    os.killpg(proc.pid, sig)  # like a terminal's Ctrl-C: the whole process group
    err = ended(proc)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    generation = json.loads((out / "checkpoint.json").read_text())["generation"]
    assert lines[0] == f"morphgen: stopped at generation {generation}; continue with `morphgen train --resume {out}`"
    assert not (out / "run.lock").exists()
    morphgen.train(resume=out, generations=generation + 1, rollout={"backend": "serial"}, progress=False)
    assert len(morphgen.load_run(out).generations) == generation + 1


def test_bad_out_places_get_one_line(tmp_path, capsys, monkeypatch):
    file = tmp_path / "a-file"
    file.write_text("x")
    code, err = cli(capsys, "train", "--out", str(file), "--generations", "1", *FLAGS)
    assert code == 2 and err == f"morphgen: error: --out {file} is a file, not a directory\n"
    code, err = cli(capsys, "train", "--out", str(file / "run"), "--generations", "1", *FLAGS)
    assert code == 2 and "is a file, so no directory can be made under it" in err
    monkeypatch.setattr(os, "access", lambda path, mode: False)  # tests run as root
    code, err = cli(capsys, "train", "--out", str(tmp_path / "ro" / "run"), "--generations", "1", *FLAGS)
    assert code == 2 and f"{tmp_path} is not writable" in err
    assert not (tmp_path / "ro").exists()


@pytest.mark.slow
def test_disk_full_is_one_line_and_loses_nothing(tmp_path, capsys, monkeypatch):
    out = run_dir(tmp_path, generations=4)
    real = store.write_atomic
    calls = {"n": 0}

    def full(path, data):
        calls["n"] += 1
        if calls["n"] > 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, data)

    monkeypatch.setattr(store.writer, "write_atomic", full)  # where the run store writes
    code, err = cli(capsys, "train", "--resume", str(out), "--generations", "8", "--quiet")
    assert code == 1 and err.count("\n") == 1 and "No space left on device" in err and "--resume" in err
    monkeypatch.setattr(store.writer, "write_atomic", real)
    assert store.RunStore(out).load_checkpoint()[0] >= 4
    morphgen.load_run(out)
    morphgen.train(resume=out, generations=8, progress=False)
    assert len(morphgen.load_run(out).generations) == 8


@pytest.mark.parametrize(
    "args,match",
    [
        (["--config", "{dir}"], "is a directory; --config takes a TOML file"),
        (["--set", "train_box.leg_width=7"], "train_box.leg_width must be [low, high], got 7"),
        (["--set", "train_box=3"], "[train_box] must be a table"),
        (["--task", "walker2d", "--set", 'env.healthy_z_range="x"'], "env.healthy_z_range must be a list of 2"),
        (["--task", "walker2d", "--set", "env.healthy_z_range=[6.0, 0.8]"], "with low < high"),
        (["--set", "env.healthy_z_range=[0.8, 6.0]"], "env.healthy_z_range: unknown setting for task 'bipedal'"),
        (["--set", "optimizer.options.learning_rate=0.1"], "optimizer.options: unknown option 'learning_rate'"),
        (["--workers", "1000", "--backend", "processes"], "rollout.workers = 1000 is more than 4 per core"),
        (["--set", 'task=["bipedal"]'], "a task is named by a string, got ['bipedal']"),
        (["--set", "optimizer.stdev_init=1e308"], "optimizer.stdev_init must be in (0, 1000], got 1e+308"),
        (["--set", "optimizer.center_init=1e300"], "optimizer.center_init must be in (0, 1000]"),
        (["--config", "{dir}/latin1.toml"], "latin1.toml is not UTF-8 text (byte 11), so it is not TOML"),
        (["--set", "optimizer.options.center_learning_rate=nan"], "center_learning_rate must be a finite number"),
        (["--set", 'optimizer.options.center_learning_rate="abc"'], "must be a finite number for xnes, got 'abc'"),
        (["--popsize", "100000000"], "optimizer.popsize must be at most 10,000, got 100,000,000"),
        (["--set", "controller.hidden=100000"], "gives 2,900,004 network weights; xnes takes at most 5,000"),
        (
            ["--task", "ant", "--set", "env.contact_cost_weight=-1e308"],
            "env.contact_cost_weight must be a finite number of at most 1e+06 in size, not negative",
        ),
    ],
)
def test_bad_settings_get_one_line_and_create_nothing(tmp_path, capsys, args, match):
    args = [a.replace("{dir}", str(tmp_path)) for a in args]
    (tmp_path / "latin1.toml").write_bytes('task = "bip\xe9dal"\n'.encode("latin-1"))
    out = tmp_path / "new"
    code, err = cli(capsys, "train", "--out", str(out), "--generations", "1", *FLAGS, *args)
    assert code == 2 and err.count("\n") == 1 and match in err, err
    assert not out.exists()


def test_a_failed_start_leaves_no_run_directory(tmp_path, monkeypatch):
    def boom(self):
        raise RuntimeError("simulated crash")

    monkeypatch.setattr(Trainer, "step", boom)
    with pytest.raises(RuntimeError):
        morphgen.train(tiny_run(), out=tmp_path / "never", progress=False)
    assert not (tmp_path / "never").exists()


class _SignalledWhileFinalised:
    """An object whose ``__del__`` is running when SIGTERM's handler runs, as Box2D's can be."""

    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        sum(range(10_000))  # the handler runs here, inside the finaliser


def test_a_stop_that_arrives_inside_a_finaliser_is_not_lost(capsys):
    from morphgen.core.stopping import stop_on_signals
    from morphgen.experiment.launch import _exit

    with pytest.raises(Stopped), stop_on_signals():
        _SignalledWhileFinalised()
        time.sleep(2)
    previous = signal.signal(signal.SIGTERM, _exit)  # a run process between runs
    try:
        with pytest.raises(SystemExit):
            _SignalledWhileFinalised()
            time.sleep(2)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert "Exception ignored" not in capsys.readouterr().err


def test_seeds_beyond_64_bits_are_refused_in_runs_and_specs():
    from morphgen import config as cfgmod
    from morphgen import experiment

    with pytest.raises(ConfigError, match=r"seed must be at most 9223372036854775807 \(2\*\*63 - 1"):
        cfgmod.plan(tiny_run(seed=2**63))
    with pytest.raises(ConfigError, match=r"seeds: each seed at most 9223372036854775807"):
        experiment.spec_from_dict({"variants": ["random"], "seeds": [0, 2**64]})


@pytest.mark.parametrize(
    ("label", "match"),
    [("", "'' is not a usable label"), ("x" * 256, "at most 255 bytes")],
    ids=["empty", "300 bytes"],
)
def test_labels_that_make_no_directory_are_refused_before_anything_is_stored(label, match):
    from morphgen import experiment

    for variants in ({label: {"schedule": "random"}}, [{"label": label, "schedule": "random"}]):
        with pytest.raises(ConfigError, match=match):
            experiment.spec_from_dict({"variants": variants})


def test_train_takes_a_toml_path_and_refuses_an_out_that_is_no_path(tmp_path):
    (tmp_path / "c.toml").write_text(
        'task = "bipedal"\ngenerations = 1\n[optimizer]\npopsize = 4\n[rollout]\nbackend = "serial"\nmax_steps = 20\n'
    )
    assert morphgen.train(str(tmp_path / "c.toml"), out=tmp_path / "run", progress=False).generations == 1
    with pytest.raises(ConfigError, match="out must be a directory path .str or Path., got 123"):
        morphgen.train(tiny_run(), out=123)
    with pytest.raises(ConfigError, match="config must be a RunConfig, a dict of settings or a TOML file's path"):
        morphgen.train(42, out=tmp_path / "x")


def test_a_full_disk_names_the_file_and_the_run_to_resume(tmp_path, capsys, monkeypatch):
    out = run_dir(tmp_path, generations=2)

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    code, err = cli(capsys, "train", "--resume", str(out), "--generations", "4", "--quiet")
    assert code == 1 and err.count("\n") == 1 and f"({out}/" in err and f"`morphgen train --resume {out}`" in err, err


def test_scoring_an_unfinished_run_says_why_nothing_was_scored(tmp_path, capsys):
    run = tmp_path / "run"
    morphgen.train(tiny_run(generations=2), out=run, progress=False)
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "generations": 4}))  # as if stopped half-way
    code, err = cli(capsys, "score", str(run), "--backend", "serial", "--quiet")
    assert code == 2 and "is started (2 of 4 generations), so it has no final generalist to score yet" in err


def test_render_refuses_weights_that_are_not_the_networks(tmp_path):
    from morphgen import videos

    with pytest.raises(ConfigError, match="weights must be 584 finite numbers .the bipedal network's., got shape .3,"):
        videos.render(np.zeros(3), [[8, 34]], out=tmp_path / "a.gif", task="bipedal", steps=2)
    with pytest.raises(ConfigError, match="with values that are not finite"):
        videos.render(np.full(584, np.nan), [[8, 34]], out=tmp_path / "a.gif", task="bipedal", steps=2)


def test_backend_takes_the_registrys_names_in_every_command_with_one_error_for_a_wrong_one(tmp_path, capsys):
    from morphgen.cli import build_parser
    from morphgen.rollout import backends

    parser = build_parser()
    actions = {name: sub for name, sub in parser._subparsers._group_actions[0].choices.items()}
    commands = {
        "train": actions["train"],
        "experiment run": actions["experiment"]._subparsers._group_actions[0].choices["run"],
        "score": actions["score"],
    }
    names = ", ".join(backends.names())
    for command, sub in commands.items():
        flag = next(a for a in sub._actions if "--backend" in a.option_strings)
        assert flag.choices is None and names in flag.help, (command, flag.help)
    spec = tmp_path / "spec.toml"
    spec.write_text('name = "b"\ntasks = ["bipedal"]\nseeds = 1\n[variants.random]\nschedule = "random"\n')
    errors = []
    for argv in (
        ["train", "--task", "bipedal", "--backend", "thread", "--out", str(tmp_path / "run")],
        ["experiment", "run", str(spec), "--backend", "thread", "--out", str(tmp_path / "exp")],
    ):
        assert cli_main(argv) == 2
        errors.append(capsys.readouterr().err.strip())
    assert (
        errors[0]
        == errors[1]
        == (f"morphgen: error: rollout.backend: unknown backend 'thread'; allowed: {names}; did you mean 'threads'?")
    )
    assert not (tmp_path / "run").exists() and not (tmp_path / "exp").exists()


@pytest.mark.parametrize(
    ("setting", "said"),
    [
        ("env.frame_skip=0", "env.frame_skip must be an integer in [1, 100] (physics steps per control step"),
        ("env.frame_skip=1000000", "env.frame_skip must be an integer in [1, 100]"),
        ('env.xml_file="hopper.xml"', "env.xml_file: task 'walker2d' edits its own model, so another model file"),
    ],
)
def test_an_env_setting_the_task_cannot_honour_is_one_line_before_any_episode(tmp_path, capsys, setting, said):
    code, err = cli(capsys, "train", "--task", "walker2d", "--set", setting, "--out", str(tmp_path / "r"), *FLAGS)
    assert code == 2 and said in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "r").exists()


def test_the_humanoid_s_inertias_come_back_in_its_observation_and_its_network_takes_them(tmp_path):
    settings = {"task": "humanoid", "env": {"include_cinert_in_observation": True}, "controller": {"hidden": 2}}
    plan = morphgen.config.plan(settings)
    assert plan.network.obs_dim == 62 + 130 and morphgen.config.plan({"task": "humanoid"}).network.obs_dim == 62
    run = tmp_path / "run"
    morphgen.train(**tiny_run(**settings, generations=1, rollout={"backend": "serial", "max_steps": 3}), out=run)
    assert len(morphgen.load_run(run).generations) == 1


def test_words_say_what_happened_a_finished_run_resumed_trains_nothing_and_one_episode_is_one(tmp_path, capsys):
    out = run_dir(tmp_path, generations=4)
    code = cli_main(["train", "--resume", str(out), "--quiet"])
    said = capsys.readouterr().out
    assert code == 0 and "nothing left to train" in said and "0 env-steps/s" not in said, said
    from morphgen.cli import _count

    assert (_count(1, "episode"), _count(576, "episode"), _count(1, "run")) == ("1 episode", "576 episodes", "1 run")


def test_resume_takes_the_tracker_and_where_it_keeps_its_runs(tmp_path, capsys):
    out = run_dir(tmp_path, generations=4)
    store_dir = tmp_path / "elsewhere"
    code = cli_main(["train", "--resume", str(out), "--generations", "5", "--track", "mlflow", "--set",
                     f"tracking.uri={json.dumps(str(store_dir))}", "--quiet"])  # fmt: skip
    assert code == 0 and (store_dir).is_dir(), capsys.readouterr().err
    code, err = cli(capsys, "train", "--resume", str(out), "--set", "seed=4")
    assert code == 2 and "--set tracking.KEY=VALUE; drop --set seed" in err, err


class Diverging(SerialBackend):
    """The serial backend with one episode of every batch diverged: a fault injected."""

    def run(self, batch):
        res = super().run(batch)
        res.returns[-1] = np.nan
        return res


def test_episodes_that_return_no_number_stop_the_run_naming_the_body(tmp_path):
    from morphgen.errors import SimulationError
    from morphgen.rollout import backends

    backends.REGISTRY.register("diverging", Diverging)
    with pytest.raises(
        SimulationError, match=r"generation 0: 1 of 4 population episodes returned no number \(nan, on the body"
    ):
        morphgen.train(
            **tiny_run(rollout={"backend": "diverging", "max_steps": 10}), out=tmp_path / "r", progress=False
        )

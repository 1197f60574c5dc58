"""No way to lose or corrupt a run: locks, self-checking files, safe --force, clean stops, one-line errors."""

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from configs import tiny_run

import morphgen
from morphgen import store
from morphgen.cli import main as cli_main
from morphgen.controller import Controller
from morphgen.errors import ConfigError, RunDirError, Stopped, WorkerError
from morphgen.evolution.trainer import Trainer
from morphgen.rollout import EpisodeBatch
from morphgen.rollout.backends.processes import ProcessBackend

FLAGS = ["--max-steps", "30", "--popsize", "4", "--backend", "serial", "--quiet", "--checkpoint-every", "2"]


def cli(capsys, *args):
    code = cli_main(list(args))
    return code, capsys.readouterr().err


def run_dir(tmp_path, name="run", generations=4):
    out = tmp_path / name
    morphgen.train(tiny_run(generations=generations), out=out, progress=False)
    return out


def snapshot(path):
    return {p.relative_to(path): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def spawn_train(out, generations=400, backend="serial"):
    cmd = [sys.executable, "-m", "morphgen.cli", "train", "--out", str(out), "--generations", str(generations)]
    cmd += ["--max-steps", "200", "--popsize", "6", "--backend", backend, "--quiet", "--checkpoint-every", "1"]
    if backend == "processes":
        cmd += ["--workers", "2"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def wait_rows(out, n, proc, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        table = out / "generations.csv"
        if (out / "checkpoint.json").exists() and table.exists() and len(table.read_text().splitlines()) > n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    raise AssertionError("the run did not get going")


# 1. --force replaces only a run directory, only after every check, moving the old one aside first.


def test_force_refuses_a_directory_that_is_not_a_run(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    code, err = cli(capsys, "train", "--out", str(mine), "--force", "--generations", "1", *FLAGS)
    assert code == 2 and "not a morphgen run directory" in err
    assert (mine / "thesis.tex").read_text() == "years of work"


def test_force_checks_everything_before_touching_the_old_run(tmp_path, capsys):
    out = run_dir(tmp_path)
    before = snapshot(out)
    code, err = cli(
        capsys, "train", "--out", str(out), "--force", "--generations", "1", *FLAGS, "--set", 'env.hardcore="x"'
    )
    assert code == 2 and "env.hardcore" in err
    assert snapshot(out) == before


def test_force_replaces_a_run_and_leaves_nothing_of_the_old_one(tmp_path, capsys):
    out = run_dir(tmp_path)
    code, _ = cli(capsys, "train", "--out", str(out), "--force", "--generations", "1", "--seed", "9", *FLAGS)
    assert code == 0
    assert morphgen.load_run(out).config["seed"] == 9 and len(morphgen.load_run(out).generations) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_a_forced_start_that_fails_puts_the_old_run_back(tmp_path, monkeypatch):
    out = run_dir(tmp_path)
    before = snapshot(out)

    def boom(self):
        raise RuntimeError("simulated crash in the first generation")

    monkeypatch.setattr(Trainer, "step", boom)
    with pytest.raises(RuntimeError, match="simulated crash"):
        morphgen.train(tiny_run(seed=8), out=out, force=True, progress=False)
    assert snapshot(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


# 2. One writer per run directory.


@pytest.mark.slow
def test_a_run_directory_is_locked_while_a_process_writes_it(tmp_path, capsys):
    out = tmp_path / "busy"
    proc = spawn_train(out)
    try:
        wait_rows(out, 2, proc)
        code, err = cli(capsys, "train", "--resume", str(out), "--quiet")
        assert code == 2 and f"in use by pid {proc.pid} on host {socket.gethostname()}" in err
        code, err = cli(capsys, "train", "--out", str(out), "--force", "--generations", "1", *FLAGS)
        assert code == 2 and "in use by pid" in err
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    # The holder is gone: its lock is stale and the resume takes it.
    assert (out / "run.lock").exists()
    code, err = cli(capsys, "train", "--resume", str(out), "--generations", "3", "--quiet")
    assert code == 0, err
    assert not (out / "run.lock").exists()


def test_a_lock_record_from_another_host_is_honoured_until_its_heartbeat_is_stale(tmp_path):
    out = run_dir(tmp_path)
    record = {"host": "node-7", "pid": 4242, "process_start": "1", "since": "2026-12-14 10:00:00"}
    (out / "run.lock").write_text(json.dumps(record))
    with pytest.raises(RunDirError, match="in use by pid 4242 on host node-7"):
        morphgen.train(resume=out, generations=5, progress=False)
    old = time.time() - store.LOCK_STALE_S - 60
    os.utime(out / "run.lock", (old, old))
    morphgen.train(resume=out, generations=5, progress=False)
    assert len(morphgen.load_run(out).generations) == 5


def test_a_lock_left_by_a_dead_process_on_this_host_is_taken(tmp_path):
    out = run_dir(tmp_path)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    record = {"host": socket.gethostname(), "pid": int(dead.stdout), "process_start": "1", "since": "then"}
    (out / "run.lock").write_text(json.dumps(record))
    morphgen.train(resume=out, generations=5, progress=False)
    assert len(morphgen.load_run(out).generations) == 5


# 3-6. Resume and load_run check what they read.


def _lines(out):
    return (out / "generations.csv").read_text().splitlines(keepends=True)


def test_resume_refuses_a_table_with_missing_rows(tmp_path):
    out = run_dir(tmp_path, generations=4)
    lines = _lines(out)
    (out / "generations.csv").write_text("".join(lines[:2] + lines[3:]))  # generation 1 deleted
    before = snapshot(out)
    with pytest.raises(RunDirError, match="generations.csv, line 3: generation 2 where 1 was expected"):
        morphgen.train(resume=out, generations=6, progress=False)
    assert snapshot(out) == before


def test_resume_refuses_a_table_shorter_than_its_checkpoint(tmp_path):
    out = run_dir(tmp_path, generations=4)
    (out / "generations.csv").write_text("".join(_lines(out)[:3]))
    with pytest.raises(RunDirError, match="holds generations 0-1 but the checkpoint needs 0-3"):
        morphgen.train(resume=out, generations=6, progress=False)


def test_an_edited_checkpoint_generation_is_refused(tmp_path):
    out = run_dir(tmp_path, generations=4)
    manifest = json.loads((out / "checkpoint.json").read_text())
    manifest["generation"] = 2
    (out / "checkpoint.json").write_text(json.dumps(manifest))
    with pytest.raises(RunDirError, match="names generation 2 .* holds generation 4; it was altered"):
        morphgen.train(resume=out, generations=6, progress=False)


def test_an_edited_config_is_refused_on_resume(tmp_path):
    out = run_dir(tmp_path, generations=4)
    config = json.loads((out / "config.json").read_text())
    config["optimizer"]["stdev_init"] = 0.5
    (out / "config.json").write_text(json.dumps(config))
    with pytest.raises(RunDirError, match="does not match the config its checkpoint was made with"):
        morphgen.train(resume=out, generations=6, progress=False)


@pytest.mark.parametrize(
    "damage,match",
    [
        (lambda lines: [*lines[:2], lines[2][: len(lines[2]) // 2] + "\n", *lines[3:]], "line 3: .* fields"),
        (lambda lines: lines[:1] + lines[2:], "line 2: generation 1 where 0 was expected"),
        (lambda lines: lines[1:], "line 1: the header is missing"),
        (lambda lines: _with_value(lines, 1, "f", "nan"), "line 2: f 'nan' is not a finite number"),
        (lambda lines: _with_value(lines, 2, "val_03", "inf"), "line 3: val_03 'inf' is not a finite number"),
        (lambda lines: _with_value(lines, 3, "m_leg_width", "wide"), "line 4: m_leg_width 'wide' is not a finite"),
        (lambda lines: _with_value(lines, 1, "g_grew", "maybe"), "line 2: g_grew 'maybe' is not True or False"),
    ],
    ids=["row-cut-in-the-middle", "rows-deleted", "header-missing", "nan-f", "inf-validation", "word", "flag"],
)
def test_load_run_refuses_a_damaged_table_naming_file_and_line(tmp_path, damage, match):
    out = run_dir(tmp_path)
    (out / "generations.csv").write_text("".join(damage(_lines(out))))
    with pytest.raises(RunDirError, match=f"generations.csv, {match}"):
        morphgen.load_run(out)


def _with_value(lines, row, column, value):
    """The table's lines with ``column`` of line ``row`` (0: the header) set to ``value``."""
    header = lines[0].rstrip("\n").split(",")
    fields = lines[row].rstrip("\n").split(",")
    fields[header.index(column)] = value
    return [*lines[:row], ",".join(fields) + "\n", *lines[row + 1 :]]


def test_a_nan_in_a_finished_run_s_table_is_damage_that_resume_and_status_refuse(tmp_path):
    from morphgen.store import progress_of

    out = run_dir(tmp_path)
    lines = _lines(out)
    (out / "generations.csv").write_text("".join(_with_value(lines, 1, "f", "nan")))
    with pytest.raises(RunDirError, match="line 2: f 'nan' is not a finite number"):
        morphgen.train(resume=out, generations=5, progress=False)
    assert len(_lines(out)) == len(lines), "the refused resume added no row"
    (out / "generations.csv").write_text("".join(_with_value(lines, len(lines) - 1, "best_f", "nan")))
    assert progress_of(out).damaged, "status reads the last rows and calls a NaN there damage"


def test_load_run_drops_only_a_last_line_cut_short(tmp_path):
    out = run_dir(tmp_path)
    lines = _lines(out)
    (out / "generations.csv").write_text("".join(lines) + lines[-1][:40])
    assert list(morphgen.load_run(out).generations["generation"]) == [0, 1, 2, 3]


def test_truncated_config_and_generalists_are_reported_and_generalists_rebuilt_on_resume(tmp_path):
    out = run_dir(tmp_path)
    good_g = (out / "generalists.npz").read_bytes()
    (out / "generalists.npz").write_bytes(good_g[: len(good_g) // 2])
    with pytest.raises(RunDirError, match="generalists.npz is damaged"):
        morphgen.load_run(out)
    morphgen.train(resume=out, generations=4, progress=False)
    assert np.array_equal(morphgen.load_run(out).final, np.load(out / "generalists.npz")["weights"][-1])
    text = (out / "config.json").read_text()
    (out / "config.json").write_text(text[: len(text) // 2])
    with pytest.raises(RunDirError, match="config.json is damaged"):
        morphgen.load_run(out)
    with pytest.raises(RunDirError, match="cannot resume: .*config.json is damaged"):
        morphgen.train(resume=out, generations=5, progress=False)


def test_resume_removes_temporaries_a_kill_left(tmp_path):
    out = run_dir(tmp_path)
    stale = [out / ".generalists.npz.k1l2.tmp", out / "checkpoints" / ".gen-000004.npz.x9.tmp"]
    for path in stale:
        path.write_bytes(b"\0" * 1000)
    morphgen.train(resume=out, generations=5, progress=False)
    assert not any(path.exists() for path in stale)


# 7-8. No hangs, no tracebacks.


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
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_and_sigterm_stop_cleanly_with_one_line(tmp_path, sig, code):
    out = tmp_path / "stopped"
    proc = spawn_train(out, backend="processes")
    wait_rows(out, 3, proc)
    os.killpg(proc.pid, sig)  # like a terminal's Ctrl-C: the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    generation = json.loads((out / "checkpoint.json").read_text())["generation"]
    assert lines[0] == f"morphgen: stopped at generation {generation}; continue with `morphgen train --resume {out}`"
    assert not (out / "run.lock").exists()
    morphgen.train(resume=out, generations=generation + 1, rollout={"backend": "serial"}, progress=False)
    assert len(morphgen.load_run(out).generations) == generation + 1


# 9-10. One-line messages for bad places and bad settings; nonsense refused; failed starts leave nothing.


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


def test_a_run_cannot_be_made_inside_another_and_force_keeps_what_it_did_not_write(tmp_path, capsys):
    outer = run_dir(tmp_path, "outer", generations=2)
    code, err = cli(capsys, "train", "--generations", "1", *FLAGS, "--out", str(outer / "inner"))
    assert code == 2 and f"is inside the run directory {outer}" in err and not (outer / "inner").exists()
    (outer / "notes").mkdir()
    (outer / "notes" / "mine.txt").write_text("keep me")
    code, err = cli(capsys, "train", "--generations", "1", *FLAGS, "--force", "--out", str(outer))
    assert code == 2 and "holds notes, which morphgen did not write there" in err
    assert (outer / "notes" / "mine.txt").read_text() == "keep me" and len(morphgen.load_run(outer).generations) == 2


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


@pytest.mark.slow
def test_a_force_start_killed_outright_puts_the_old_run_back(tmp_path):
    old = run_dir(tmp_path, "run", generations=2)
    before = (old / "generations.csv").read_bytes()
    script = f"""
import os, morphgen
from morphgen.evolution import training
def killed(*args, **kwargs):
    os.kill(os.getpid(), 9)  # SIGKILL before the new run's first generation
training._loop = killed
morphgen.train({tiny_run(seed=5)!r}, out={str(old)!r}, force=True, progress=False)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == -9, proc.stderr
    assert list(tmp_path.glob(".run.replaced-*")), "the old run was moved aside"
    morphgen.train(resume=old, progress=False)  # the next command on the run finds and restores it
    assert not list(tmp_path.glob(".run.replaced-*"))
    assert (old / "generations.csv").read_bytes().startswith(before)
    assert morphgen.load_run(old).config["seed"] == 3


def test_a_resume_without_its_checkpoint_manifest_is_refused_instead_of_starting_over(tmp_path):
    run = run_dir(tmp_path, generations=4)
    (run / "checkpoint.json").unlink()
    with pytest.raises(RunDirError, match="checkpoint.json is missing, though generations.csv holds 4 generations"):
        morphgen.train(resume=run, generations=6, progress=False)
    assert len(morphgen.load_run(run).generations) == 4


@pytest.mark.parametrize(
    ("config", "match"),
    [({}, "no task, seed, generations, schedule, rollout"), ({**tiny_run(), "schedule": "random"}, "schedule is not")],
    ids=["empty", "schedule not a table"],
)
def test_a_config_json_without_its_resolved_settings_is_damaged(tmp_path, config, match, capsys):
    run = run_dir(tmp_path, generations=2)
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(RunDirError, match=f"config.json is damaged .{match}"):
        morphgen.load_run(run)
    code, err = cli(capsys, "score", str(run), "--backend", "serial", "--quiet")
    assert code == 2 and "config.json is damaged" in err and err.count("\n") == 1


def test_train_takes_a_toml_path_and_refuses_an_out_that_is_no_path(tmp_path):
    (tmp_path / "c.toml").write_text(
        'task = "bipedal"\ngenerations = 1\n[optimizer]\npopsize = 4\n[rollout]\nbackend = "serial"\nmax_steps = 20\n'
    )
    assert morphgen.train(str(tmp_path / "c.toml"), out=tmp_path / "run", progress=False).generations == 1
    with pytest.raises(ConfigError, match="out must be a directory path .str or Path., got 123"):
        morphgen.train(tiny_run(), out=123)
    with pytest.raises(ConfigError, match="config must be a RunConfig, a dict of settings or a TOML file's path"):
        morphgen.train(42, out=tmp_path / "x")


def test_a_forced_start_stopped_before_its_first_generation_says_the_old_run_is_kept(tmp_path, monkeypatch):
    from morphgen.evolution import training

    old = run_dir(tmp_path, generations=2)
    before = (old / "generations.csv").read_bytes()

    def stopped(*args, **kwargs):
        raise Stopped("stopped", signal.SIGTERM)

    monkeypatch.setattr(training, "_loop", stopped)
    with pytest.raises(Stopped, match="before the first generation finished; nothing was kept; the run it was to"):
        morphgen.train(tiny_run(seed=8), out=old, force=True, progress=False)
    assert (old / "generations.csv").read_bytes() == before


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


def test_a_deleted_run_lock_stops_the_writer_naming_it(tmp_path):
    lock = store.RunLock(tmp_path)
    lock.acquire()
    (tmp_path / "run.lock").unlink()
    with pytest.raises(RunDirError, match=f"{tmp_path / 'run.lock'} was deleted while this process held it"):
        lock.heartbeat()
    lock.release()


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
    from morphgen import render

    with pytest.raises(ConfigError, match="weights must be 584 finite numbers .the bipedal network's., got shape .3,"):
        render.render(np.zeros(3), [[8, 34]], out=tmp_path / "a.gif", task="bipedal", steps=2)
    with pytest.raises(ConfigError, match="with values that are not finite"):
        render.render(np.full(584, np.nan), [[8, 34]], out=tmp_path / "a.gif", task="bipedal", steps=2)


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

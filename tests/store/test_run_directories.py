"""Run directories nothing can lose or silently corrupt: --force, locks, damaged tables and configs,
resumes refused."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import FLAGS, cli, run_dir, snapshot, spawn_train, tiny_run, wait_rows

import morphgen
from morphgen import store
from morphgen.errors import RunDirError, Stopped
from morphgen.evolution.trainer import Trainer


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


def test_a_run_cannot_be_made_inside_another_and_force_keeps_what_it_did_not_write(tmp_path, capsys):
    outer = run_dir(tmp_path, "outer", generations=2)
    code, err = cli(capsys, "train", "--generations", "1", *FLAGS, "--out", str(outer / "inner"))
    assert code == 2 and f"is inside the run directory {outer}" in err and not (outer / "inner").exists()
    (outer / "notes").mkdir()
    (outer / "notes" / "mine.txt").write_text("keep me")
    code, err = cli(capsys, "train", "--generations", "1", *FLAGS, "--force", "--out", str(outer))
    assert code == 2 and "holds notes, which morphgen did not write there" in err
    assert (outer / "notes" / "mine.txt").read_text() == "keep me" and len(morphgen.load_run(outer).generations) == 2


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


def test_a_deleted_run_lock_stops_the_writer_naming_it(tmp_path):
    lock = store.RunLock(tmp_path)
    lock.acquire()
    (tmp_path / "run.lock").unlink()
    with pytest.raises(RunDirError, match=f"{tmp_path / 'run.lock'} was deleted while this process held it"):
        lock.heartbeat()
    lock.release()

"""Experiments: specs checked before work, grids that survive SIGKILL, extension, scores, Ray."""

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from helpers import STACKS_ON_ABORT, built_once, ended, table, tiny_spec

import morphgen
from morphgen import experiment, store
from morphgen.cli import main as cli_main
from morphgen.errors import ConfigError, RunDirError

TINY = tiny_spec()


def write_spec(path: Path, data: dict) -> Path:
    lines = [f'name = "{data["name"]}"', f"tasks = {data['tasks']!r}".replace("'", '"'), f"seeds = {data['seeds']}"]
    run = data["run"]
    lines += ["[run]", f"generations = {run['generations']}", f"checkpoint_every = {run['checkpoint_every']}"]
    lines += ["[run.optimizer]", f"popsize = {run['optimizer']['popsize']}"]
    lines += ["[run.rollout]", f"max_steps = {run['rollout']['max_steps']}"]
    for label, settings in data["variants"].items():
        schedule = settings["schedule"]
        if isinstance(schedule, str):
            lines += [f"[variants.{label}]", f'schedule = "{schedule}"']
        else:
            lines += [f"[variants.{label}.schedule]"] + [
                f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v}" for k, v in schedule.items()
            ]
    lines += ["[scoring]", f"episodes = {data['scoring']['episodes']}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def straight(run: experiment.RunSpec, tmp_path: Path) -> pd.DataFrame:
    out = tmp_path / "straight" / run.rel
    data = {**run.config, "rollout": {**run.config.get("rollout", {}), "backend": "serial"}}
    morphgen.train(data, out=out, progress=False)
    return table(out)


def run_table(exp: Path, run: experiment.RunSpec) -> pd.DataFrame:
    return table(exp / run.rel)


@pytest.mark.parametrize(
    "change,match",
    [
        ({"tasks": ["hoppr"]}, "tasks: unknown task 'hoppr'"),
        ({"variants": {"x": {"schedule": "sideways"}}}, "variants.x on bipedal: schedule.name: unknown schedule"),
        ({"variants": {"x": {"schedule": "random", "colour": 1}}}, "variants.x on bipedal: unknown key 'colour'"),
        ({"run": {"generations": 0}}, "run on bipedal: generations must be an integer >= 1"),
        ({"run": {"colour": 1}}, "run on bipedal: unknown key .colour. in the top level"),
        ({"seeds": []}, "seeds must be a count >= 1 or a non-empty list"),
        ({"seeds": 0}, "seeds must be an integer >= 1"),
        ({"budget": 3}, "unknown key 'budget' in the experiment spec; allowed: name, tasks, seeds"),
        ({"scoring": {"episodes": 1, "repeats": 2}}, "unknown key 'repeats' in \\[scoring\\]"),
        ({"variants": [1]}, "variants: each item is a schedule name or a table of run settings, got 1"),
        (
            {"variants": [["random"]]},
            "variants: each item is a schedule name or a table of run settings, got \\['random'\\]",
        ),
        ({"variants": [{"schedule": 5}]}, "variants: schedule must be a schedule name or a table, got 5"),
        ({"tasks": ["bipedal", "bipedal"]}, "tasks: each task once, got \\['bipedal', 'bipedal'\\]"),
        ({"variants": {"x": {"schedule": "random", "seed": 4}}}, "variants.x.seed: set seeds with the experiment's"),
        ({"variants": {"x": {"schedule": "beta", "task": "ant"}}}, "variants.x.task: set tasks with the experiment's"),
    ],
)
def test_spec_errors_fail_before_any_work_naming_the_key(tmp_path, change, match):
    data = {**TINY, **change}
    with pytest.raises(ConfigError, match=match):
        experiment.run_experiment(experiment.spec_from_dict(data), tmp_path / "exp", progress=False)
    assert not (tmp_path / "exp").exists()


def test_cli_spec_error_is_one_line_and_creates_nothing(tmp_path, capsys):
    spec = write_spec(tmp_path / "s.toml", {**TINY, "tasks": ["hoppr"]})
    assert cli_main(["experiment", "run", str(spec), "--out", str(tmp_path / "exp"), "--quiet"]) == 2
    assert "tasks: unknown task 'hoppr'" in capsys.readouterr().err
    assert not (tmp_path / "exp").exists()


def _stop_at(cmd: list[str], exp: Path, checkpoint: int, sig: int) -> tuple[int, str]:
    """Start the experiment, send ``sig`` once a run has checkpoint ``checkpoint``; its exit status and stderr."""
    proc = subprocess.Popen(
        [*cmd, "--quiet"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=STACKS_ON_ABORT,
    )
    deadline = time.time() + 120
    while time.time() < deadline and not list(exp.glob(f"runs/*/*/seed-*/checkpoints/gen-{checkpoint:06d}.npz")):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.1)
    if sig == signal.SIGTERM:
        proc.send_signal(sig)  # a scheduler's SIGTERM reaches the experiment's process alone
    else:
        os.killpg(proc.pid, sig)  # a terminal's Ctrl-C, or kill -9, reaches the whole process group
    err = ended(proc)
    return proc.returncode, err


IDLE_RUN_PROCESS = """
import concurrent.futures, multiprocessing, os, signal, time
import tqdm
from morphgen.experiment import launch

def hold_a_named_semaphore():
    tqdm.tqdm(disable=True)  # tqdm's lock, as every run's progress bar makes it
    return os.getpid()

if __name__ == "__main__":
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(
        1, mp_context=context, initializer=launch._run_process, initargs=(os.getpid(),)
    ) as pool:
        os.kill(pool.submit(hold_a_named_semaphore).result(), signal.SIGTERM)  # between two runs
        time.sleep(1)
"""


def test_a_run_process_stopped_between_runs_leaves_nothing_for_the_resource_tracker_to_warn_of(tmp_path):
    script = tmp_path / "idle.py"
    script.write_text(IDLE_RUN_PROCESS)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert "leaked semaphore" not in done.stderr, done.stderr


@pytest.mark.slow
def test_ctrl_c_sigterm_and_sigkill_mid_grid_then_rerun_equal_straight_runs_scoring_every_episode_once(tmp_path):
    # one seed of each variant: two runs, trained side by side (--jobs 2), are what a stop interrupts
    spec_path = write_spec(tmp_path / "tiny.toml", {**TINY, "seeds": [1], "run": {**TINY["run"], "generations": 5}})
    exp = tmp_path / "exp"
    cmd = [sys.executable, "-m", "morphgen.cli", "experiment", "run", str(spec_path), "--out", str(exp), "--jobs", "2"]
    for sig, code, checkpoint in ((signal.SIGINT, 130, 1), (signal.SIGTERM, 143, 2)):
        returncode, err = _stop_at(cmd, exp, checkpoint, sig)
        assert returncode == code, err
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("morphgen: stopped with ") and "same command again" in lines[0]
        assert not list(exp.glob("runs/*/*/seed-*/run.lock"))
    _stop_at(cmd, exp, 3, signal.SIGKILL)
    spec = experiment.load_spec(spec_path)
    states = [experiment.run_state(exp / r.rel, 5)[0] for r in spec.runs()]
    assert "done" not in states or "pending" in states or "started" in states, states
    done_before = {
        r.rel: (exp / r.rel / "generations.csv").stat().st_mtime_ns
        for r, s in zip(spec.runs(), states, strict=True)
        if s == "done"
    }
    assert subprocess.run([*cmd, "--quiet"], capture_output=True, timeout=300).returncode == 0
    for r in spec.runs():
        pd.testing.assert_frame_equal(run_table(exp, r), straight(r, tmp_path), check_exact=True)
    for rel, mtime in done_before.items():
        assert (exp / rel / "generations.csv").stat().st_mtime_ns == mtime, f"{rel} was run twice"
    loaded = morphgen.load_experiment(exp)
    assert set(loaded.runs["state"]) == {"done"}
    scores = loaded.scores
    keys = ["task", "variant", "seed", "set", "morph_index", "episode"]
    assert not scores.duplicated(keys).any()
    assert len(scores) == 2 * 1 * (36 + 64)
    assert set(scores["set"]) == {"train", "test"} and set(scores["schedule"]) == {"random", "bandit"}
    assert {"leg_width", "leg_height", "score", "steps"} <= set(scores.columns)
    assert loaded.run("bipedal", "random", 1).config["seed"] == 1


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (its children, theirs, ...), read from /proc."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_an_experiment_killed_outright_leaves_no_process_behind_and_its_runs_resumable(tmp_path):
    spec_path = write_spec(tmp_path / "tiny.toml", {**TINY, "run": {**TINY["run"], "generations": 400}})
    exp = tmp_path / "exp"
    cmd = [sys.executable, "-m", "morphgen.cli", "experiment", "run", str(spec_path), "--out", str(exp), "--quiet"]
    proc = subprocess.Popen([*cmd, "--jobs", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(exp.glob("runs/*/*/seed-*/checkpoints/gen-000002.npz")):
        assert proc.poll() is None
        time.sleep(0.1)
    below = _descendants(proc.pid)
    assert len(below) >= 3, "the fork server and the run processes"
    proc.kill()  # kill -9 of the experiment's process alone
    proc.wait()
    deadline = time.time() + 90
    while time.time() < deadline and any(_alive(pid) for pid in below):
        time.sleep(0.2)
    assert not [pid for pid in below if _alive(pid)], "run processes, the fork server or the resource tracker lived on"
    assert not list(exp.glob("runs/*/*/seed-*/run.lock")), "each run stopped and let go of its directory"
    rows = {p: len(p.read_text().splitlines()) for p in exp.glob("runs/*/*/seed-*/generations.csv")}
    time.sleep(1.0)
    assert rows == {p: len(p.read_text().splitlines()) for p in rows}, "nothing trains on"


@pytest.mark.slow
def test_extending_with_a_seed_trains_and_scores_only_that_seed(tmp_path):
    exp = tmp_path / "exp"
    one = experiment.spec_from_dict({**TINY, "seeds": [0], "variants": {"random": {"schedule": "random"}}})
    first = experiment.run_experiment(one, exp, jobs=2, progress=False)
    old = exp / "runs/bipedal/random/seed-0"
    stamp = {p: p.stat().st_mtime_ns for p in old.rglob("*") if p.is_file()}
    more = experiment.spec_from_dict({**TINY, "seeds": [0, 5], "variants": {"random": {"schedule": "random"}}})
    scores = experiment.run_experiment(more, exp, jobs=2, progress=False)
    assert {p: p.stat().st_mtime_ns for p in old.rglob("*") if p.is_file()} == stamp
    assert sorted(set(scores["seed"])) == [0, 5]
    pd.testing.assert_frame_equal(scores[scores["seed"] == 0].reset_index(drop=True), first)
    changed = experiment.spec_from_dict({**TINY, "seeds": [0], "run": {**TINY["run"], "generations": 4}})
    with pytest.raises(ConfigError, match=r"holds an experiment whose run.generations is 3 \(the spec asks for 4\)"):
        experiment.run_experiment(changed, exp, progress=False)


@pytest.mark.slow
@pytest.mark.ray
def test_scores_are_the_same_on_processes_and_ray_and_use_scoring_seeds(tmp_path):
    exp = tmp_path / "exp"
    spec = experiment.spec_from_dict({**TINY, "seeds": [0], "variants": {"random": {"schedule": "random"}}})
    procs = experiment.run_experiment(spec, exp, jobs=2, progress=False)
    (exp / "scores.csv").unlink()
    ray_scores = experiment.score_experiment(exp, backend="ray", workers=2, progress=False)
    pd.testing.assert_frame_equal(procs, ray_scores, check_exact=True)
    run = morphgen.load_run(exp / "runs/bipedal/random/seed-0")
    train = procs[procs["set"] == "train"].sort_values("morph_index")
    val = run.generations.iloc[-1][[f"val_{k:02d}" for k in range(36)]].to_numpy(dtype=float)
    assert len(train) == 36 and not (train["score"].to_numpy() == val).all()


@pytest.mark.slow
@pytest.mark.ray
def test_a_killed_ray_worker_still_finishes_the_grid_with_the_same_results(tmp_path):
    import ray

    exp = tmp_path / "exp"
    run = {k: v for k, v in TINY["run"].items() if k != "rollout"}
    variants = {**TINY["variants"], "random": {"schedule": "random", "evaluation": {"episode_seeds": "independent"}}}
    data = {
        **TINY,
        "seeds": [0],
        "run": {**run, "generations": 6, "evaluation": {"max_steps": 25}},
        "variants": variants,
    }
    spec = experiment.spec_from_dict(data)  # in the names before the rename: they combine with Ray's placement
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        killed = []

        def killer():
            deadline = time.time() + 120
            while time.time() < deadline and not killed:
                for lock in exp.glob("runs/*/*/seed-*/run.lock"):
                    table = lock.parent / "generations.csv"
                    if table.exists() and len(table.read_text().splitlines()) > 2:
                        pid = int(__import__("json").loads(lock.read_text())["pid"])
                        os.kill(pid, signal.SIGKILL)
                        killed.append(pid)
                        return
                time.sleep(0.05)

        import threading

        thread = threading.Thread(target=killer)
        thread.start()
        experiment.run_experiment(spec, exp, backend="ray", progress=False)
        thread.join()
    finally:
        ray.shutdown()
    assert killed, "no Ray worker was killed"
    for r in spec.runs():
        pd.testing.assert_frame_equal(run_table(exp, r), straight(r, tmp_path), check_exact=True)


@pytest.mark.slow
def test_status_and_presets(tmp_path, capsys):
    exp = tmp_path / "exp"
    spec = experiment.spec_from_dict({**TINY, "seeds": [0], "variants": {"random": {"schedule": "random"}}})
    experiment.run_experiment(spec, exp, jobs=1, progress=False)
    assert cli_main(["experiment", "status", str(exp)]) == 0
    out = capsys.readouterr().out
    assert "random" in out and "3/3" in out
    assert cli_main(["experiment", "presets"]) == 0
    listed = capsys.readouterr().out
    for name in ("paper-heterogeneity", "paper-scheduling", "paper-mab", "quick"):
        assert name in listed
        preset = experiment.load_spec(preset=name)
        if name.startswith("paper"):
            assert len(preset.seeds) == 30 and preset.run["profile"] == "authors"
            assert preset.report == {"compare": name.replace("paper-", "paper:"), "aggregate": "mean"}
    assert cli_main(["experiment", "run", "--preset", "paper-heterogeneity", "--dry-run"]) == 0
    assert "150 runs; ≈" in capsys.readouterr().out


def test_the_docs_spec_example_is_a_valid_experiment():
    import tomllib

    page = (Path(__file__).parents[2] / "docs" / "experiments.md").read_text()
    block = next(b.split("```", 1)[0] for b in page.split("```toml\n")[1:] if "[variants." in b)
    spec = experiment.spec_from_dict(tomllib.loads(block))
    assert spec.tasks == ["bipedal", "walker2d", "ant"] and len(spec.seeds) == 30
    assert spec.variants["bandit-stationary"]["schedule"] == {"name": "bandit", "gamma": 0.0}
    assert len(spec.runs()) == 3 * 2 * 30


@pytest.mark.slow
def test_scoring_a_partly_finished_experiment_scores_what_is_done(tmp_path, capsys):
    exp = tmp_path / "exp"
    spec = experiment.spec_from_dict({**TINY, "seeds": [0], "variants": {"random": {"schedule": "random"}}})
    experiment.run_experiment(spec, exp, jobs=1, progress=False)
    stored = store.read_spec(exp)
    stored["seeds"] = [0, 1]  # seed 1 never ran
    store.write_spec(exp, stored)
    (exp / "scores.csv").unlink()
    assert cli_main(["score", str(exp), "--quiet"]) == 0
    assert "100 episodes scored" in capsys.readouterr().out
    assert list(morphgen.load_experiment(exp).runs["state"]) == ["done", "pending"]


def test_paper_mab_dry_run_shows_the_authors_network_episodes_and_scoring(capsys):
    assert cli_main(["experiment", "run", "--preset", "paper-mab", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "walker2d/random: network 17-10-6 (246 weights, hidden identity), population 20, 5000 generations" in out
    assert "bipedal/bandit: network 24-20-4 (584 weights" in out and "reward_rule = 'authors'" in out
    assert "episodes of at most 1001 steps" in out
    preset = experiment.load_spec(preset="paper-mab")
    assert preset.scoring == {"episodes": 1, "modes": ["fresh", "validation"], "split": "authors"}


@pytest.mark.parametrize(
    ("scoring", "match"),
    [
        ({"modes": ["fresh", "paper"]}, "scoring.modes must be one of fresh, validation, got 'paper'"),
        ({"modes": []}, "scoring.modes must be a list of distinct fresh and validation"),
        ({"split": "round"}, "scoring.split must be one of box, authors, got 'round'"),
    ],
)
def test_scoring_settings_are_checked_naming_the_key(scoring, match):
    with pytest.raises(ConfigError, match=match):
        experiment.spec_from_dict({**TINY, "scoring": scoring})


@pytest.mark.slow
def test_a_run_directory_holding_another_run_than_the_spec_asks_for_is_refused(tmp_path, capsys):
    exp = tmp_path / "exp"
    spec = experiment.spec_from_dict({**TINY, "seeds": [0], "variants": {"random": {"schedule": "random"}}})
    experiment.run_experiment(spec, exp, jobs=1, progress=False)
    run = spec.runs()[0]
    swapped = {**run.config, "schedule": {"name": "beta"}}
    morphgen.train(swapped, out=exp / run.rel, force=True, progress=False)
    (exp / "scores.csv").unlink()
    with pytest.raises(
        RunDirError,
        match="holds another run than the experiment asks for there .bipedal, random, "
        "seed 0.: its schedule.name is 'beta', the spec's is 'random'",
    ):
        experiment.run_experiment(spec, exp, jobs=1, progress=False)
    assert cli_main(["score", str(exp)]) == 2
    assert "its schedule.name is 'beta'" in capsys.readouterr().err
    assert not (exp / "scores.csv").exists(), "nothing scored under the wrong label"


@pytest.mark.slow
@pytest.mark.ray
def test_more_jobs_than_cores_still_scores_and_an_unanswered_ray_address_fails_before_any_run(tmp_path):
    spec = experiment.spec_from_dict({**TINY, "seeds": [0], "variants": {"random": {"schedule": "random"}}})
    many = 4 * os.cpu_count() + 1  # more than scoring could run as episode workers on this machine
    scores = experiment.run_experiment(spec, tmp_path / "many", jobs=many, progress=False)
    assert not scores.empty and set(scores["seed"]) == {0}
    start = time.monotonic()
    with pytest.raises(ConfigError, match="rollout.ray_address: no Ray cluster answers at 127.0.0.1:1"):
        experiment.run_experiment(spec, tmp_path / "ray", backend="ray", ray_address="127.0.0.1:1", progress=False)
    assert time.monotonic() - start < 10 and not (tmp_path / "ray").exists()


@pytest.fixture(scope="module")
def scored_once(tmp_path_factory):
    spec = experiment.spec_from_dict({**TINY, "seeds": [0, 1], "variants": {"random": {"schedule": "random"}}})

    def run(exp):
        experiment.run_experiment(spec, exp, jobs=2, progress=False)

    return built_once(tmp_path_factory.mktemp("scored"), "scored-exp", run, "exp")


def test_a_finished_experiment_run_again_says_nothing_was_trained_and_a_stop_in_its_report_keeps_its_words(
    scored_once, tmp_path, capsys, monkeypatch
):
    from morphgen.analysis import report
    from morphgen.errors import Stopped

    spec = write_spec(tmp_path / "tiny.toml", {**TINY, "seeds": [0, 1], "variants": {"random": {"schedule": "random"}}})
    exp = _copy(scored_once, tmp_path / "again")
    assert cli_main(["experiment", "run", str(spec), "--out", str(exp), "--quiet"]) == 0
    said = capsys.readouterr().out
    assert "nothing to train or score: all 2 runs trained and scored already" in said and "episodes scored" not in said

    def stopped(*args, **kwargs):
        raise Stopped("stopped", signal.SIGTERM)  # a SIGTERM as the report is drawn

    monkeypatch.setattr(report, "build", stopped)
    assert cli_main(["experiment", "run", str(spec), "--out", str(exp), "--quiet"]) == 143
    out, err = capsys.readouterr()
    assert "nothing to train or score" in out, "the summary line comes before the report"
    assert err.strip() == (
        f"morphgen: stopped; the runs and scores are kept; the report is as it was (`morphgen report {exp}` writes it)"
    )


def without_checks(text: str) -> str:
    """A scores.csv as written before its rows had checks."""
    return "".join(line.rsplit(",", 1)[0] + "\n" for line in text.splitlines())


def as_before_checks(exp: Path) -> str:
    """Make ``exp``'s experiment.json as written before files had checks (no sha256, [scoring] under its
    old name); returns its scores.csv's text without row checks, as then."""
    import json

    spec = json.loads((exp / "experiment.json").read_text())
    del spec["sha256"]
    scoring = spec.pop("scoring")
    modes = scoring.pop("modes")
    spec["evaluation"] = {**scoring, "scoring": modes}
    (exp / "experiment.json").write_text(json.dumps(spec))
    return without_checks((exp / "scores.csv").read_text())


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


@pytest.mark.slow
def test_a_cut_or_edited_scores_file_is_rescored_to_the_same_scores(scored_once, tmp_path):
    original = (scored_once / "scores.csv").read_text()
    lines = original.splitlines(keepends=True)
    cut = _copy(scored_once, tmp_path / "cut")
    (cut / "scores.csv").write_text("".join(lines[: len(lines) // 2 + 7]))  # seed 1's block cut short
    edited = _copy(scored_once, tmp_path / "edited")
    frame = pd.read_csv(io.StringIO(as_before_checks(edited)))
    frame.loc[5, "leg_width"] = 99.0  # a row that is not its morphology any more
    frame.to_csv(edited / "scores.csv", index=False)
    digit = _copy(scored_once, tmp_path / "digit")
    lines = original.splitlines(keepends=True)
    last = lines[9].rindex(",", 0, lines[9].rindex(",")) - 1  # the score's last digit (then steps, check)
    lines[9] = lines[9][:last] + str((int(lines[9][last]) + 1) % 10) + lines[9][last + 1 :]
    (digit / "scores.csv").write_text("".join(lines))  # one digit of one score: its row check fails
    garbled = _copy(scored_once, tmp_path / "garbled")
    (garbled / "scores.csv").write_bytes(original.encode()[:-40] + b"\x00\xff,junk\n")
    for exp in (cut, edited, digit, garbled):
        experiment.score_experiment(exp, backend="serial", progress=False)
        again = pd.read_csv(exp / "scores.csv").sort_values(["seed", "set", "morph_index"], kind="stable")
        straight = pd.read_csv(scored_once / "scores.csv").sort_values(["seed", "set", "morph_index"], kind="stable")
        pd.testing.assert_frame_equal(again.reset_index(drop=True), straight.reset_index(drop=True), check_exact=True)


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda text: text.replace(",", ";"), "scores.csv, line 1"),
        (lambda text: "", None),
        (lambda text: text.replace("\n", "\n\x00garbage,", 1)[:200] + "\xff", "scores.csv"),
        (
            lambda text: "\n".join([*text.splitlines()[:3], text.splitlines()[3].rsplit(",", 2)[0] + ",nan,25"]),
            "line 4: score",
        ),
        (
            lambda text: "\n".join([*text.splitlines()[:3], text.splitlines()[3].rsplit(",", 2)[0] + ",fast,25"]),
            "line 4: score 'fast' is not a finite number",
        ),
    ],
)
def test_a_damaged_scores_file_is_a_one_line_refusal_naming_it(scored_once, tmp_path, damage, match, capsys):
    exp = _copy(scored_once, tmp_path / "exp")
    old = as_before_checks(exp)
    (exp / "scores.csv").write_bytes(damage(old).encode("utf-8", "surrogateescape"))
    if match is None:  # an empty file is no scores: everything is scored again
        experiment.score_experiment(exp, backend="serial", progress=False)
        assert len(pd.read_csv(exp / "scores.csv")) == len(pd.read_csv(scored_once / "scores.csv"))
        return
    for command in (["score", str(exp)], ["report", str(exp)]):
        assert cli_main(command) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and match.split(":")[0] in err and "Traceback" not in err, err


def test_a_checked_scores_file_whose_header_was_altered_is_refused_naming_its_line(scored_once, tmp_path, capsys):
    exp = _copy(scored_once, tmp_path / "exp")
    text = (exp / "scores.csv").read_text()
    (exp / "scores.csv").write_text(text.replace("leg_width", "leg_wodth", 1))  # rows intact, header not
    assert cli_main(["score", str(exp)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "scores.csv, line 1: the header is damaged; delete the file" in err


def test_rows_of_runs_the_spec_does_not_name_stay_out_of_the_statistics(scored_once, tmp_path):
    from morphgen.analysis import report

    exp = _copy(scored_once, tmp_path / "exp")
    frame = pd.read_csv(exp / "scores.csv")
    stray = frame[frame["seed"] == 0].assign(seed=7, score=-1e6)  # a copied run's rows
    pd.concat([frame, stray]).to_csv(exp / "scores.csv", index=False)
    report.build(exp)
    summary = pd.read_csv(exp / "report" / "summary.csv")
    assert set(summary["n"]) == {2} and summary["median"].min() > -1e5
    assert "2 of 2 runs scored" in (exp / "report" / "index.html").read_text()
    experiment.score_experiment(exp, backend="serial", progress=False)
    assert (pd.read_csv(exp / "scores.csv")["seed"] == 7).any(), "scoring keeps what it does not own"


def test_two_scorings_at_once_lose_no_rows(scored_once, tmp_path):
    exp = _copy(scored_once, tmp_path / "exp")
    (exp / "scores.csv").unlink()
    procs = [
        subprocess.Popen([sys.executable, "-m", "morphgen.cli", "score", str(exp), "--backend", "serial", "--quiet"])
        for _ in range(2)
    ]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    again = pd.read_csv(exp / "scores.csv").sort_values(["seed", "set", "morph_index"], kind="stable")
    straight = pd.read_csv(scored_once / "scores.csv").sort_values(["seed", "set", "morph_index"], kind="stable")
    pd.testing.assert_frame_equal(again.reset_index(drop=True), straight.reset_index(drop=True), check_exact=True)


def test_status_calls_a_finished_run_whose_table_was_emptied_damaged_and_a_renamed_spec_is_refused(
    scored_once, tmp_path
):
    exp = _copy(scored_once, tmp_path / "exp")
    table = exp / "runs/bipedal/random/seed-0/generations.csv"
    table.write_text(table.read_text().splitlines(keepends=True)[0])
    status = experiment.status(exp)
    assert status.iloc[0][["done", "damaged"]].tolist() == [1, 1]
    sets = exp / "runs/bipedal/random/seed-1/sets.csv"
    sets.write_bytes(sets.read_bytes().replace(b"validation,0,", b"validation,0,1", 1))
    assert experiment.status(exp).iloc[0][["done", "damaged"]].tolist() == [0, 2], "an edited sets.csv is damage"
    renamed = experiment.spec_from_dict(
        {**TINY, "name": "another", "seeds": [0, 1], "variants": {"random": {"schedule": "random"}}}
    )
    with pytest.raises(ConfigError, match="holds the experiment 'tiny', not 'another'; use another --out"):
        experiment.run_experiment(renamed, exp, progress=False)


@pytest.mark.parametrize(
    ("command", "after"),
    [
        ("_score", "run `morphgen score` again: finished scores are kept"),
        ("_experiment_run", "run the same command again: finished runs are kept"),
        ("_report", "run `morphgen report` again"),
        ("_train", "continue with `morphgen train --resume x`"),
    ],
)
def test_a_full_disk_hint_says_what_applies_to_the_command(monkeypatch, capsys, command, after):
    import errno

    from morphgen import cli

    def full(args):
        raise OSError(errno.ENOSPC, "No space left on device", "scores.csv")

    monkeypatch.setattr(cli, command, full)
    monkeypatch.setattr(full, "__name__", command)
    argv = {
        "_score": ["score", "x"],
        "_experiment_run": ["experiment", "run", "--preset", "quick"],
        "_report": ["report", "x"],
        "_train": ["train", "--out", "x"],
    }[command]
    assert cli.main(argv) == 1
    assert capsys.readouterr().err.strip().endswith(f"free some space, then {after}")


@pytest.mark.slow
def test_without_a_terminal_progress_is_one_line_per_finished_run(tmp_path, capsys):
    spec = experiment.spec_from_dict(TINY)
    experiment.run_experiment(spec, tmp_path / "exp", jobs=2, progress=True)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "\r" not in err
    assert sorted(
        line.split(": ", 1)[1].split(" (")[0] for line in lines if " done (" in line and "runs)" in line
    ) == sorted(f"{r.rel} done" for r in spec.runs())
    assert sum(line.startswith("scoring: ") for line in lines) == len(spec.runs())
    assert len(lines) == 2 * len(spec.runs()), lines


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("garbage{", "Expecting value"),
        ("", "Expecting value"),
        ("[1, 2]", "not a JSON table"),
        ('{"tasks": 3}', "tasks"),
    ],
)
def test_a_damaged_experiment_json_is_one_line_in_every_command_and_a_rerun_restores_it(
    scored_once, tmp_path, capsys, text, reason
):
    exp = _copy(scored_once, tmp_path / "exp")
    (exp / "experiment.json").write_text(text)
    spec = write_spec(tmp_path / "s.toml", {**TINY, "variants": {"random": {"schedule": "random"}}})
    for command in (
        ["experiment", "status", str(exp)],
        ["score", str(exp)],
        ["report", str(exp)],
        ["experiment", "run", str(spec), "--out", str(exp), "--quiet"],
    ):
        assert cli_main(command) == 2, command
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{exp}/experiment.json is damaged" in err and reason in err, err
    with pytest.raises(RunDirError, match="experiment.json is damaged"):
        morphgen.load_experiment(exp)
    (exp / "experiment.json").unlink()  # as the message says: delete it and run the spec again
    assert cli_main(["experiment", "run", str(spec), "--out", str(exp), "--quiet"]) == 0
    assert (exp / "scores.csv").read_bytes() == (scored_once / "scores.csv").read_bytes()


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"variants": {"a\x00b": {"schedule": "random"}}}, "variants: 'a\\\\x00b' is not a usable label"),
        ({"seeds": 100_000_000}, "seeds must be at most 100,000, got 100,000,000"),
        ({"seeds": [[1]]}, "seeds must be an integer >= 0, got \\[1\\]"),
        ({"seeds": list(range(60_000)), "tasks": ["bipedal", "ant"]}, "the grid has 240,000 runs"),
        (
            {"run": {**TINY["run"], "rollout": {"max_steps": 25, "backend": "ray"}}},
            "run.rollout.backend: where an experiment's episodes run is chosen when it is run",
        ),
        (
            {"variants": {"r": {"schedule": "random", "rollout": {"workers": 3}}}},
            "variants.r.rollout.workers: where an experiment's episodes run",
        ),
        (
            {"report": {"compare": "paper:robots"}},
            "report.compare must be one of paper:heterogeneity, paper:scheduling, paper:mab, got 'paper:robots'",
        ),
        ({"report": {"aggregate": "max"}}, "report.aggregate must be one of mean, median, got 'max'"),
        ({"report": {"stars": "authors"}}, "unknown key 'stars' in \\[report\\]; allowed: compare, aggregate"),
        ({"report": "paper"}, "\\[report\\] must be a table, got 'paper'"),
    ],
)
def test_more_bad_specs_are_refused_at_once_and_create_nothing(tmp_path, change, match):
    start = time.monotonic()
    with pytest.raises(ConfigError, match=match):
        experiment.run_experiment(experiment.spec_from_dict({**TINY, **change}), tmp_path / "exp", progress=False)
    assert time.monotonic() - start < 10 and not (tmp_path / "exp").exists()


def test_a_dry_run_with_out_checks_the_stored_spec_and_lists_the_grown_grid(scored_once, tmp_path, capsys):
    exp = _copy(scored_once, tmp_path / "exp")
    other = write_spec(tmp_path / "other.toml", {**TINY, "run": {**TINY["run"], "generations": 5}})
    assert cli_main(["experiment", "run", str(other), "--out", str(exp), "--dry-run"]) == 2
    assert "holds an experiment whose run.generations is 3 (the spec asks for 5)" in capsys.readouterr().err
    more = write_spec(tmp_path / "more.toml", {**TINY, "seeds": [2], "variants": {"random": {"schedule": "random"}}})
    before = (exp / "experiment.json").read_bytes()
    assert cli_main(["experiment", "run", str(more), "--out", str(exp), "--dry-run"]) == 0
    listed = [line for line in capsys.readouterr().out.splitlines() if line.startswith("runs/")]
    assert listed == [f"runs/bipedal/random/seed-{s}" for s in (0, 1, 2)]
    assert (exp / "experiment.json").read_bytes() == before


@pytest.mark.slow
def test_status_and_report_say_which_runs_they_could_not_use(scored_once, tmp_path):
    from morphgen.analysis import report

    exp = _copy(scored_once, tmp_path / "exp")
    (exp / "runs/bipedal/random/seed-0/generations.csv").write_text("")  # finished, table emptied
    with open(exp / "runs/bipedal/random/seed-1/generations.csv", "ab") as fh:
        fh.write(b"\xff\xfe,1\n")  # a byte that is not UTF-8
    status = experiment.status(exp)
    assert status.iloc[0]["damaged"] == 2 and status.iloc[0]["done"] == 0
    page = report.build(exp).read_text()
    assert "What this report could not use" in page
    assert "runs/bipedal/random/seed-0 is scored, but its generations.csv is empty" in page
    assert "seed-1/generations.csv, line 5: not UTF-8 text" in page
    assert "2 of 2 runs scored" in page
    import shutil

    shutil.rmtree(exp / "runs/bipedal/random/seed-0")
    page = report.build(exp).read_text()
    assert "runs/bipedal/random/seed-0 is scored, but its run directory is gone" in page


@pytest.mark.parametrize(
    "body",
    [
        "",  # header only
        "0,1.5,a\n1,2.5,b\n2,3.5,c\n",
        "0,1.5,a\n1,2.5,b\n2,3.5",  # the last line cut short by a kill mid-write
        "".join(f"{g},{g * 0.5},{'x' * 3000}\n" for g in range(100)),  # rows wider than a tenth of the tail
        "".join(f"{g},{g * 0.5},{'x' * 70_000}\n" for g in range(3)),  # one row wider than the tail
    ],
    ids=["header only", "rows", "cut short", "wide rows", "rows wider than the tail"],
)
def test_a_tables_end_reads_as_the_whole_table_read_says(tmp_path, body):
    path = tmp_path / "generations.csv"
    path.write_text("generation,best_f,note\n" + body)
    tail = store.tail_of(path)
    whole = pd.read_csv(io.StringIO("".join(store.complete_lines(path))), dtype=str)
    assert (not tail.damaged and tail.rows == len(whole) and len(tail.recent) > 0) or tail.rows == 0
    assert tail.recent == whole.tail(len(tail.recent)).to_dict("records")


def test_a_tables_end_that_is_not_a_whole_row_is_damaged(tmp_path):
    path = tmp_path / "generations.csv"
    for body in ("0,1.5,a\n1,2.5\n", "0,1.5,a\nx,2.5,b\n", "0,1.5,a\n1,,b\n"):
        path.write_text("generation,best_f,note\n" + body)
        assert store.tail_of(path).damaged, body
    path.write_bytes(b"generation,best_f,note\n0,1.5,a\n\xff\xfe,1\n")
    assert store.tail_of(path).damaged


def test_watching_a_grid_reads_each_finished_run_once(scored_once, monkeypatch):
    from tqdm import tqdm

    from morphgen.experiment import launch

    lengths = experiment.lengths_of(experiment.stored_spec(scored_once))
    read = []
    real = launch.run_state
    monkeypatch.setattr(launch, "run_state", lambda path, length: read.append(path) or real(path, length))
    watch = launch.Watch(scored_once, lengths, set())
    bar = tqdm(total=sum(lengths.values()), disable=True)
    watch.show(bar, announce=False)
    assert len(read) == len(lengths) and watch.finished == set(lengths) and bar.n == sum(lengths.values())
    for _ in range(3):
        watch.show(bar, announce=False)
    assert len(read) == len(lengths), "a finished run was read again"


def test_a_run_without_its_generalist_set_is_damaged_everywhere_and_resume_rebuilds_it(scored_once, tmp_path):
    exp = _copy(scored_once, tmp_path / "exp")
    run = exp / "runs/bipedal/random/seed-0"
    (run / "generalists.npz").unlink()
    with pytest.raises(RunDirError, match="generalists.npz is missing though .* holds 3 generations"):
        morphgen.load_run(run)
    assert experiment.status(exp).iloc[0][["done", "damaged"]].tolist() == [1, 1]
    morphgen.train(resume=run, progress=False)
    assert len(morphgen.load_run(run).generalists) >= 1


@pytest.mark.slow
def test_a_failing_grid_stops_only_its_own_processes_and_goes_on_when_the_kernel_change_is_accepted(tmp_path):
    import json
    import multiprocessing as mp

    from morphgen.errors import ReproducibilityError

    spec = experiment.spec_from_dict({**TINY, "seeds": [0], "variants": {"random": {"schedule": "random"}}})
    run = spec.runs()[0]
    path = tmp_path / "exp" / run.rel
    morphgen.train({**run.config, "generations": 1}, out=path, progress=False)
    cfg = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(json.dumps({**cfg, "kernels": {**cfg["kernels"], "machine": "elsewhere"}}))
    ours = mp.get_context("spawn").Process(target=time.sleep, args=(60,))
    ours.start()
    try:
        with pytest.raises(ReproducibilityError, match="machine = 'elsewhere'.*--accept-kernel-change"):
            experiment.run_experiment(spec, tmp_path / "exp", jobs=1, progress=False)
        assert ours.is_alive(), "the experiment stopped a process that is not its own"
        experiment.run_experiment(spec, tmp_path / "exp", jobs=1, progress=False, accept_kernel_change=True)
        loaded = morphgen.load_run(path)
        assert len(loaded.generations) == 3 and loaded.mixes_kernels
        assert experiment.status(tmp_path / "exp")["mixed_kernels"].tolist() == [1]
    finally:
        ours.kill()
        ours.join()


def test_removing_the_checksums_of_todays_files_does_not_make_them_old_ones(scored_once, tmp_path, capsys):
    import json

    exp = _copy(scored_once, tmp_path / "exp")
    frame = pd.read_csv(io.StringIO(without_checks((exp / "scores.csv").read_text())))
    frame.loc[3, "score"] = -12.5  # an edit its row check would have caught
    frame.to_csv(exp / "scores.csv", index=False)
    for command in (["score", str(exp)], ["report", str(exp)], ["experiment", "status", str(exp)]):
        assert cli_main(command) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "scores.csv has no row checks" in err and "they were removed" in err, err
    spec = json.loads((exp / "experiment.json").read_text())
    del spec["sha256"]
    (exp / "experiment.json").write_text(json.dumps(spec))
    with pytest.raises(RunDirError, match="experiment.json is damaged .its sha256 was removed"):
        experiment.load_experiment(exp)


def test_an_old_experiment_rerun_gives_its_scores_their_checks_before_its_spec(scored_once, tmp_path):
    exp = _copy(scored_once, tmp_path / "exp")
    (exp / "scores.csv").write_text(as_before_checks(exp))
    before = pd.read_csv(exp / "scores.csv")
    spec = experiment.spec_from_dict({**TINY, "seeds": [0, 1], "variants": {"random": {"schedule": "random"}}})
    experiment.run_experiment(spec, exp, jobs=1, progress=False)
    assert not store.scores_file.is_unchecked(exp / "scores.csv")
    pd.testing.assert_frame_equal(store.read_scores(exp / "scores.csv"), before, check_exact=True, check_dtype=False)


@pytest.mark.slow
def test_every_command_stopped_at_any_moment_says_so_in_one_line(scored_once, tmp_path):
    stopped = 0
    for delay, sig in ((1.0, signal.SIGINT), (2.5, signal.SIGTERM)):
        exp = _copy(scored_once, tmp_path / f"exp-{delay}")
        (exp / "scores.csv").unlink()
        cmd = [sys.executable, "-m", "morphgen.cli", "score", str(exp), "--quiet"]
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(sig)
        err = proc.communicate(timeout=120)[1]
        if proc.returncode == 0:
            continue  # finished before the signal came
        stopped += 1
        lines = [line for line in err.splitlines() if line.strip()]
        assert proc.returncode == 128 + sig and len(lines) == 1 and lines[0].startswith("morphgen: stopped"), err
    assert stopped, "no stop arrived while scoring"


def test_a_dry_run_validates_each_task_and_variant_once_whatever_the_seeds(tmp_path, monkeypatch, capsys):
    from morphgen import config as cfgmod

    checked = []
    real_check = cfgmod.check
    monkeypatch.setattr(cfgmod, "check", lambda c: (checked.append((c.task, c.schedule.name)), real_check(c)))
    spec = write_spec(tmp_path / "spec.toml", tiny_spec(seeds=list(range(6)), tasks=["bipedal", "walker2d"]))
    assert cli_main(["experiment", "run", str(spec), "--dry-run"]) == 0
    assert "24 runs" in capsys.readouterr().out
    assert sorted(checked) == sorted(
        (task, schedule) for task in ("bipedal", "walker2d") for schedule in ("random", "bandit")
    )


def test_labels_are_nfc_and_two_that_differ_only_in_encoding_or_a_blank_one_are_refused():
    import unicodedata

    base = {"name": "x", "tasks": ["bipedal"], "seeds": 1}
    nfc, nfd = unicodedata.normalize("NFC", "café"), unicodedata.normalize("NFD", "café")
    assert nfc != nfd
    spec = experiment.spec_from_dict({**base, "variants": {nfd: {"schedule": "random"}}})
    assert list(spec.variants) == [nfc], "a label is kept in NFC, as its run directory is named"
    with pytest.raises(ConfigError, match="differ only in how their characters are encoded"):
        experiment.spec_from_dict({**base, "variants": {nfc: {}, nfd: {}}})
    with pytest.raises(ConfigError, match="is not a usable label .*not blank"):
        experiment.spec_from_dict({**base, "variants": {" ": {}}})
    for empty in ([], {}):
        with pytest.raises(ConfigError, match="needs at least one variant, .*got none"):
            experiment.spec_from_dict({**base, "variants": empty})


def test_a_spec_that_adds_a_setting_under_an_empty_table_names_that_setting(tmp_path):
    from morphgen.experiment.launch import plan
    from morphgen.store import write_spec

    base = {"name": "x", "tasks": ["walker2d"], "seeds": 1, "variants": {"random": {"schedule": "random"}}}
    stored = experiment.spec_from_dict({**base, "run": {"space": {"foot": {}, "thigh_left": {}}}})
    write_spec(tmp_path, stored.to_dict())
    asked = experiment.spec_from_dict({**base, "run": {"space": {"foot": {"step": 0.025}, "thigh_left": {}}}})
    with pytest.raises(
        ConfigError, match=r"run.space.foot.step is not set in the stored experiment \(the spec sets 0.025\)"
    ):
        plan(asked, tmp_path)


@pytest.mark.slow
def test_a_grid_trained_in_lock_step_writes_the_runs_and_scores_of_one_run_per_core(scored_once, tmp_path):
    spec = experiment.spec_from_dict({**TINY, "seeds": [0, 1], "variants": {"random": {"schedule": "random"}}})
    exp = tmp_path / "lockstep"
    experiment.run_experiment(spec, exp, jobs=2, progress=False, lockstep=True)
    for seed in (0, 1):
        rel = store.run_path("bipedal", "random", seed)
        assert table(exp / rel).equals(table(scored_once / rel))
        for name in ("generalists.npz", "checkpoints"):
            mine, theirs = exp / rel / name, scored_once / rel / name
            if mine.is_dir():
                assert sorted(p.name for p in mine.iterdir()) == sorted(p.name for p in theirs.iterdir())
                mine, theirs = max(mine.iterdir()), max(theirs.iterdir())
            assert mine.read_bytes() == theirs.read_bytes()
    mine, theirs = store.read_scores(exp / store.SCORES), store.read_scores(scored_once / store.SCORES)
    assert (
        mine.sort_values(list(mine.columns))
        .reset_index(drop=True)
        .equals(theirs.sort_values(list(theirs.columns)).reset_index(drop=True))
    )

"""Live tracking: what a run logs to MLflow and TensorBoard, read back with each tracker's own client;
that tracking changes nothing of the run; that a failing tracker never stops it."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pandas as pd
import pytest
from helpers import run_dir, table, tiny_run, tiny_spec

import morphgen
from morphgen import experiment, tracking
from morphgen.cli import main as cli_main
from morphgen.errors import ConfigError

RECORDER = '''
import json
from pathlib import Path

class Recorder:
    """Writes what it is told to a JSON file beside the run; fails on the generation it is told to."""

    holds_files = False

    def __init__(self, settings, run, start):
        self.file = Path(settings.uri)
        self.fail_at = int(settings.experiment or -1)
        self.seen = {"name": run.name, "group": run.group, "tags": dict(run.tags), "start": start, "logged": []}

    def params(self, settings):
        self.seen["params"] = dict(settings)

    def log(self, generation, metrics):
        if generation == self.fail_at:
            raise OSError(28, "No space left on device")
        self.seen["logged"].append([generation, dict(metrics)])
        self.file.write_text(json.dumps(self.seen))

    def close(self, status):
        self.seen["status"] = status
        self.file.write_text(json.dumps(self.seen))
'''


@pytest.fixture
def recorder(tmp_path, monkeypatch):
    (tmp_path / "my_tracker.py").write_text(RECORDER)
    monkeypatch.syspath_prepend(str(tmp_path))
    tracking.register("recorder", "my_tracker:Recorder")
    yield tmp_path / "seen.json"
    tracking.REGISTRY._entries.pop("recorder")
    tracking.REGISTRY._loaded.pop("recorder", None)


def _mlflow(uri: Path):
    os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri.as_uri())


def _untracked_files(run: Path) -> dict[str, bytes]:
    """The run directory's files but its wall times and the tracker's own: what tracking must not change."""
    out = {}
    for path in sorted(run.rglob("*")):
        rel = path.relative_to(run)
        if path.is_file() and rel.parts[0] != "tensorboard" and path.name not in ("generations.csv", "config.json"):
            out[str(rel)] = path.read_bytes()
    return out


def test_a_plugin_tracker_sees_settings_every_generation_and_the_end_and_its_failure_never_stops_the_run(
    tmp_path, recorder, capfd
):
    import json

    plain = run_dir(tmp_path, "plain")  # tiny_run(), trained once per test session
    track = {"tracker": "recorder", "uri": str(recorder)}
    morphgen.train(tiny_run(), out=tmp_path / "watched", progress=False, track=track)
    seen = json.loads(recorder.read_text())
    rows = table(tmp_path / "watched")
    assert rows.equals(table(plain))  # tracking changes no number
    assert _untracked_files(tmp_path / "watched") == _untracked_files(plain)
    assert seen["name"] == "watched" and seen["group"] == "morphgen" and seen["status"] == "FINISHED"
    assert seen["tags"] == {"task": "bipedal", "schedule": "random", "seed": "3"}
    assert seen["params"]["schedule.name"] == "random" and seen["params"]["optimizer.popsize"] == "4"
    assert [g for g, _ in seen["logged"]] == rows["generation"].tolist()
    for (_, metrics), (_, row) in zip(seen["logged"], rows.iterrows(), strict=True):
        assert metrics["f"] == row["f"] and metrics["best_f"] == row["best_f"]
        assert metrics["morphology/leg_width"] == row["m_leg_width"] and metrics["env_steps_per_s"] > 0
    assert [m["generalists"] for _, m in seen["logged"]] == rows["g_grew"].cumsum().tolist()

    # a tracker failing at generation 1 is reported once; the run finishes as it would untracked
    capfd.readouterr()
    recorder.unlink()
    failing = {**track, "experiment": "1"}
    summary = morphgen.train(tiny_run(), out=tmp_path / "failing", progress=False, track=failing)
    err = capfd.readouterr().err
    assert summary.generations == 4 and table(tmp_path / "failing").equals(rows)
    assert err.count("morphgen: tracking failing with recorder failed") == 1 and "No space left" in err
    assert "untracked" in err
    assert [g for g, _ in json.loads(recorder.read_text())["logged"]] == [0]  # nothing after the failure


def test_tracking_is_asked_for_in_a_config_file_with_set_or_with_the_flag_and_a_resume_goes_on_logging(
    tmp_path, recorder
):
    import json

    other = tmp_path / "other.json"
    config = tmp_path / "run.toml"
    config.write_text(
        'task = "bipedal"\ngenerations = 2\n[optimizer]\npopsize = 4\n[rollout]\nbackend = "serial"\nmax_steps = 20\n'
        f'[tracking]\ntracker = "recorder"\nuri = "{other}"\n'
    )
    assert cli_main(["train", "--config", str(config), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert json.loads(other.read_text())["status"] == "FINISHED" and not recorder.exists()
    flags = ["--set", f"tracking.uri={recorder}", "--track", "recorder"]
    assert cli_main(["train", "--config", str(config), "--out", str(tmp_path / "b"), "--quiet", *flags]) == 0
    assert json.loads(recorder.read_text())["name"] == "b"  # the flag's tracker, not the file's table
    assert "tracking" not in json.loads((tmp_path / "b" / "config.json").read_text())
    other.unlink()
    track = {"tracker": "recorder", "uri": str(other)}
    morphgen.train(resume=tmp_path / "a", generations=3, progress=False, track=track)
    seen = json.loads(other.read_text())
    assert seen["start"] == 2 and [g for g, _ in seen["logged"]] == [2]  # a resume logs from where it goes on


def test_bad_tracking_settings_are_refused_before_any_work_naming_the_key_and_the_allowed_values(tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match="did you mean 'mlflow'"):
        tracking.settings("mlfow")
    with pytest.raises(ConfigError, match="unknown key 'url' in \\[tracking\\]; allowed: tracker, uri, experiment"):
        tracking.settings({"tracker": "mlflow", "url": "x"})
    with pytest.raises(ConfigError, match="tracking.tracker is required"):
        tracking.settings({"uri": "x"})
    with pytest.raises(ConfigError, match="tracking.uri must be a non-empty string"):
        tracking.settings({"tracker": "tensorboard", "uri": 3})
    with pytest.raises(ConfigError, match="unknown key 'trackr' in \\[tracking\\]"):
        experiment.spec_from_dict(tiny_spec(tracking={"trackr": "tensorboard"}))
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mlflow" else real(name, *a))
    with pytest.raises(ConfigError, match=r"tracking with mlflow needs its extra: pip install 'morphgen\[mlflow\]'"):
        morphgen.train(tiny_run(), out=tmp_path / "r", track="mlflow")
    assert not (tmp_path / "r").exists()


def test_a_run_tracked_in_mlflow_and_resumed_is_one_mlflow_run_with_every_generation_once(tmp_path):
    store = tmp_path / "mlruns"
    track = {"tracker": "mlflow", "uri": str(store)}
    morphgen.train(tiny_run(generations=2), out=tmp_path / "run", progress=False, track=track)
    morphgen.train(resume=tmp_path / "run", generations=4, progress=False, track=track)
    client = _mlflow(store)
    group = client.get_experiment_by_name("morphgen")
    (run,) = client.search_runs([group.experiment_id])
    rows = table(tmp_path / "run")
    assert run.info.run_name == "run" and run.info.status == "FINISHED"
    assert run.data.tags["task"] == "bipedal" and run.data.tags["seed"] == "3"
    assert run.data.params["generations"] == "2"  # MLflow's params are its first (config.json has the length now)
    history = client.get_metric_history(run.info.run_id, "f")
    assert [(m.step, m.value) for m in history] == list(zip(rows["generation"], rows["f"], strict=True))
    assert {"best_f", "generalists", "env_steps_per_s", "morphology/leg_height"} <= set(run.data.metrics)
    # a new run in the same directory is a new MLflow run, not the old one continued
    morphgen.train(tiny_run(generations=1), out=tmp_path / "run", force=True, progress=False, track=track)
    assert len(client.search_runs([group.experiment_id])) == 2


def test_an_mlflow_store_that_cannot_be_written_is_reported_once_and_the_run_goes_on(tmp_path, capfd):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    track = {"tracker": "mlflow", "uri": str(blocker / "mlruns")}
    summary = morphgen.train(tiny_run(generations=2), out=tmp_path / "run", progress=False, track=track)
    err = capfd.readouterr().err
    assert summary.generations == 2 and len(table(tmp_path / "run")) == 2
    assert err.count("morphgen: tracking run with mlflow failed") == 1


def test_a_run_tracked_in_tensorboard_is_read_back_by_tensorboards_reader_each_step_once_after_a_resume(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    run = tmp_path / "run"
    morphgen.train(tiny_run(generations=2), out=run, progress=False, track="tensorboard")
    morphgen.train(resume=run, generations=4, progress=False, track="tensorboard")
    events = EventAccumulator(str(run / "tensorboard"))
    events.Reload()
    rows = table(run)
    f = events.Scalars("f")
    assert [e.step for e in f] == rows["generation"].tolist()
    assert [e.value for e in f] == pytest.approx(rows["f"].tolist(), rel=1e-6)  # float32 in event files
    assert {"best_f", "generalists", "env_steps_per_s", "morphology/leg_width"} <= set(events.Tags()["scalars"])
    content = events.PluginTagToContent("hparams")
    start = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/session_start_info"]).session_start_info
    assert start.hparams["task"].string_value == "bipedal" and start.hparams["schedule.name"].string_value == "random"


@pytest.mark.slow
def test_an_experiments_runs_are_grouped_and_tagged_in_mlflow_with_final_scores_the_report_and_tensorboard_too(
    tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # the default store: ./mlruns
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    exp = tmp_path / "exp"
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(
        'name = "tiny"\ntasks = ["bipedal"]\nseeds = [0, 1]\n'
        "[run]\ngenerations = 2\n[run.optimizer]\npopsize = 4\n[run.rollout]\nmax_steps = 20\n"
        '[variants.random]\nschedule = "random"\n[variants.uniform]\nschedule = "uniform"\n'
        '[tracking]\ntracker = "mlflow"\n'
    )
    assert cli_main(["experiment", "run", str(spec_file), "--out", str(exp), "--quiet", "--jobs", "2"]) == 0
    assert "tracking" not in (exp / "experiment.json").read_text()
    client = _mlflow(tmp_path / "mlruns")
    group = client.get_experiment_by_name("tiny")
    runs = {r.info.run_name: r for r in client.search_runs([group.experiment_id])}
    grid = {f"runs/bipedal/{v}/seed-{s}" for v in ("random", "uniform") for s in (0, 1)}
    assert set(runs) == {*grid, "report"}
    scores = pd.read_csv(exp / "scores.csv")
    for name in grid:
        run = runs[name]
        variant, seed = run.data.tags["variant"], int(run.data.tags["seed"])
        assert name == f"runs/bipedal/{variant}/seed-{seed}" and run.info.status == "FINISHED"
        mine = scores[(scores["variant"] == variant) & (scores["seed"] == seed) & (scores["set"] == "test")]
        expected = mine.groupby("morph_index")["score"].mean().mean()
        assert run.data.metrics["score/fresh/test"] == pytest.approx(expected)
        assert [a.path for a in client.list_artifacts(run.info.run_id)] == ["scores.csv"]
        assert len(client.get_metric_history(run.info.run_id, "f")) == 2
    held = {a.path for a in client.list_artifacts(runs["report"].info.run_id, "report")}
    assert "report/index.html" in held
    # the same experiment watched in TensorBoard instead: the spec may change its tracking, nothing retrains
    assert cli_main(["experiment", "run", str(spec_file), "--out", str(exp), "--quiet", "--track", "tensorboard"]) == 0
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    for name in grid:
        events = EventAccumulator(str(exp / name / "tensorboard"))
        events.Reload()
        assert set(events.Tags()["scalars"]) == {"score/fresh/train", "score/fresh/test"}
    assert not (exp / "tensorboard").exists()


def test_every_registered_tracker_keeps_the_contract_and_a_plugin_that_does_not_is_named(tmp_path, monkeypatch):
    from morphgen.errors import PluginError

    for name in tracking.names():
        assert tracking.REGISTRY.load(name) is not None  # the registry's check runs as each loads
    (tmp_path / "bad_tracker.py").write_text(
        "class NoClose:\n    holds_files = True\n    def __init__(self, settings, run, start): ...\n"
        "    def params(self, settings): ...\n    def log(self, generation, metrics): ...\n"
        "    def close(self, status): ...\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    tracking.register("no-attach", "bad_tracker:NoClose")
    try:
        with pytest.raises(PluginError, match=r"tracker 'no-attach' .*has no method attach\(path\)"):
            morphgen.train(tiny_run(), out=tmp_path / "r", track="no-attach")
    finally:
        tracking.REGISTRY._entries.pop("no-attach")
    assert not (tmp_path / "r").exists()


def test_a_runs_final_scores_for_a_tracker_are_each_morphologys_episode_mean_then_the_reports_aggregate():
    from morphgen.experiment.tracked import final_scores

    rows = pd.DataFrame(
        {
            "mode": ["fresh"] * 6 + ["validation"] * 2,
            "set": ["train", "train", "train", "train", "test", "test", "train", "train"],
            "morph_index": [0, 0, 1, 2, 0, 1, 0, 1],
            "score": [1.0, 3.0, 10.0, 4.0, 5.0, 7.0, 2.0, 4.0],
        }
    )
    means = final_scores(rows, "mean")
    expected = {"score/fresh/test": 6.0, "score/fresh/train": (2.0 + 10.0 + 4.0) / 3, "score/validation/train": 3.0}
    assert means == expected
    assert final_scores(rows, "median")["score/fresh/train"] == 4.0  # the median of 2, 10 and 4, not of the episodes


def test_the_mlflow_store_is_the_uri_asked_for_else_mlflow_tracking_uri_else_mlruns_here(tmp_path, monkeypatch):
    from morphgen.tracking.mlflow_store import store_uri

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    assert store_uri(None) == (tmp_path / "mlruns").as_uri()
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///elsewhere.db")
    assert store_uri(None) == "sqlite:///elsewhere.db"
    assert store_uri("runs/store") == (tmp_path / "runs" / "store").as_uri()  # a bare directory, as a file URI
    assert store_uri("http://tracker:5000") == "http://tracker:5000"


def _open_at_once(store: str, name: str, barrier, failures) -> None:
    from morphgen.tracking.mlflow_store import MlflowTracker

    settings = tracking.settings({"tracker": "mlflow", "uri": store}, "track")
    barrier.wait()
    try:
        MlflowTracker(settings, tracking.RunInfo(Path(store).parent / name, name, "grid", {}), 0)
    except Exception as exc:
        failures.put(f"{type(exc).__name__}: {exc}")


@pytest.mark.slow
def test_runs_starting_at_once_on_a_new_mlflow_file_store_all_track_into_one_experiment(tmp_path):
    import multiprocessing as mp

    import mlflow  # noqa: F401  (imported before the fork, as the run processes' fork server has it)

    ctx = mp.get_context("fork")
    for trial in range(10):  # MLflow's own file store, unguarded, made two to four experiments in 7 of 30 such trials
        store = tmp_path / f"store-{trial}" / "mlruns"
        store.parent.mkdir()
        barrier, failures = ctx.Barrier(4), ctx.Queue()
        starts = [ctx.Process(target=_open_at_once, args=(str(store), f"r{k}", barrier, failures)) for k in range(4)]
        for p in starts:
            p.start()
        for p in starts:
            p.join(timeout=60)
        assert failures.empty(), failures.get()
        named = [m for m in store.glob("*/meta.yaml") if "name: grid" in m.read_text()]
        assert len(named) == 1, f"trial {trial}: {len(named)} experiments named grid"


@pytest.mark.slow
def test_a_run_killed_between_checkpoints_and_resumed_logs_each_generation_once_in_mlflow(tmp_path):
    import json
    import subprocess
    import sys
    import time

    store, out = tmp_path / "mlruns", tmp_path / "run"
    uri = json.dumps(str(store))
    cmd = [
        sys.executable,
        "-m",
        "morphgen.cli",
        "train",
        "--out",
        str(out),
        "--generations",
        "400",
        "--max-steps",
        "60",
    ]
    cmd += ["--popsize", "4", "--backend", "serial", "--quiet", "--checkpoint-every", "3", "--track", "mlflow"]
    proc = subprocess.Popen([*cmd, "--set", f"tracking.uri={uri}"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline:
        rows = (out / "generations.csv").read_text().splitlines() if (out / "generations.csv").exists() else []
        if len(rows) - 1 >= 5:
            break
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    code = cli_main(["train", "--resume", str(out), "--generations", "8", "--track", "mlflow", "--set",
                     f"tracking.uri={uri}", "--quiet"])  # fmt: skip
    assert code == 0
    client = _mlflow(store)
    (run,) = client.search_runs([client.get_experiment_by_name("morphgen").experiment_id])
    steps = [m.step for m in client.get_metric_history(run.info.run_id, "f")]
    assert steps == list(range(8)), steps
    assert [m.step for m in client.get_metric_history(run.info.run_id, "best_f")] == list(range(8))


def test_an_unreachable_mlflow_server_is_said_at_once_and_the_run_goes_on_untracked(tmp_path, capfd):
    track = {"tracker": "mlflow", "uri": "http://127.0.0.1:9"}  # the discard port: nothing listens
    summary = morphgen.train(tiny_run(generations=2), out=tmp_path / "run", progress=False, track=track)
    err = capfd.readouterr().err
    assert summary.generations == 2 and err.count("morphgen: tracking run with mlflow failed") == 1
    assert "the MLflow tracking server http://127.0.0.1:9 does not answer" in err, err

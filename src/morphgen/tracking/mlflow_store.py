"""MLflow: each run an MLflow run (named by its place in the experiment, tagged with task, variant and
seed) in the MLflow experiment of its group, through MlflowClient (no global active run, so runs in
one process never mix). The store: ``uri``, else ``MLFLOW_TRACKING_URI``, else the file store
``./mlruns``, which needs no server (MLflow 3 keeps it in maintenance mode behind
``MLFLOW_ALLOW_FILE_STORE``, which morphgen sets for a file store it is asked to use)."""

from __future__ import annotations

import contextlib
import hashlib
import os
import socket
import tempfile
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from urllib.parse import urlparse

from morphgen.store.lock import held
from morphgen.tracking import RunInfo, Settings

DEFAULT_STORE = "mlruns"
"""The file store's directory, under the working directory, when nothing else names one."""

REACH_S = 5.0
"""How long a tracking server has to accept a connection before the run goes on untracked (MLflow's
own client retries for minutes before it gives up)."""
HTTP_SETTINGS = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2", "MLFLOW_HTTP_REQUEST_TIMEOUT": "20"}
"""MLflow's request settings where the user set none: a server that goes away mid-run costs seconds
per call, not minutes."""

RUN_KEY = "morphgen.run_key"
"""The tag that finds a run directory's MLflow run again on resume: a hash of its absolute path."""


def store_uri(uri: str | None) -> str:
    """The tracking URI: ``uri`` or ``MLFLOW_TRACKING_URI`` (a bare path as a file URI), else ``./mlruns``."""
    uri = uri or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_STORE
    if "://" not in uri and not uri.startswith("file:"):
        uri = Path(uri).resolve().as_uri()
    if urlparse(uri).scheme == "file":
        os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    return uri


@contextlib.contextmanager
def _one_at_a_time(uri: str) -> Iterator[None]:
    """Open a file store and find or make its experiment one process of this machine at a time:
    MLflow's file store makes its directory, its default experiment and a named experiment without
    a lock, so two runs starting at once could fail, or each make an experiment of the same name. A
    server store keeps its own names unique."""
    if urlparse(uri).scheme != "file":
        yield
        return
    key = hashlib.sha256(uri.encode()).hexdigest()[:16]
    with held(Path(tempfile.gettempdir()) / f"morphgen-mlflow-{key}.lock"):
        yield


def check_reachable(uri: str) -> None:
    """ConnectionError naming the server if an http(s) tracking URI accepts no connection within
    ``REACH_S`` seconds (said once, the run going on untracked); nothing for other stores."""
    parsed = urlparse(uri)
    if parsed.scheme not in ("http", "https") or not parsed.hostname:
        return
    port = parsed.port or (443 if parsed.scheme == "https" else 80)
    try:
        socket.create_connection((parsed.hostname, port), timeout=REACH_S).close()
    except OSError as exc:
        raise ConnectionError(
            f"the MLflow tracking server {uri} does not answer ({exc.strerror or exc}) within {REACH_S:g} s"
        ) from None


def run_key(path: Path) -> str:
    return hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:32]


class MlflowTracker:
    """One morphgen run as one MLflow run; a resumed run directory (``start`` > 0) continues its
    newest MLflow run, where it has one, logging only the generations that run has not logged yet:
    MLflow keeps every point of a metric's history, so a run resumed from a checkpoint behind its
    last logged generation would log those generations twice (a resumed run repeats them exactly)."""

    holds_files = True

    def __init__(self, settings: Settings, run: RunInfo, start: int):
        from mlflow.tracking import MlflowClient

        uri = store_uri(settings.uri)
        check_reachable(uri)
        for key, value in HTTP_SETTINGS.items():
            os.environ.setdefault(key, value)
        with _one_at_a_time(uri):
            self.client = MlflowClient(tracking_uri=uri)
            found = self.client.get_experiment_by_name(run.group)
            if found is None:
                try:
                    experiment = self.client.create_experiment(run.group)
                except Exception:  # a server store: made meanwhile by another run of the same experiment
                    experiment = self.client.get_experiment_by_name(run.group).experiment_id
            else:
                experiment = found.experiment_id
        key = run_key(run.path)
        earlier = []
        if start:  # a new run (perhaps replacing one at the same path) is always a new MLflow run
            earlier = self.client.search_runs(
                [experiment], filter_string=f"tags.`{RUN_KEY}` = '{key}'", max_results=1, order_by=["start_time DESC"]
            )
        self.logged: dict[str, int] = {}  # each metric's newest step in the MLflow run
        if earlier:
            self.run_id = earlier[0].info.run_id
            self.client.update_run(self.run_id, status="RUNNING")
            for key in self.client.get_run(self.run_id).data.metrics:
                steps = [point.step for point in self.client.get_metric_history(self.run_id, key)]
                self.logged[key] = max(steps, default=-1)
        else:
            tags = {**run.tags, RUN_KEY: key, "morphgen.run_dir": str(run.path.resolve())}
            self.run_id = self.client.create_run(experiment, run_name=run.name, tags=tags).info.run_id

    def params(self, settings: Mapping[str, str]) -> None:
        from mlflow.entities import Param

        logged = self.client.get_run(self.run_id).data.params
        new = [Param(k, v) for k, v in settings.items() if k not in logged]  # a resume logs only what is new
        for i in range(0, len(new), 100):  # MLflow's batch limit
            self.client.log_batch(self.run_id, params=new[i : i + 100])

    def log(self, generation: int, metrics: Mapping[str, float]) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        new = [Metric(k, v, now, generation) for k, v in metrics.items() if generation > self.logged.get(k, -1)]
        if new:
            self.client.log_batch(self.run_id, metrics=new)

    def attach(self, path: Path) -> None:
        if path.is_dir():
            self.client.log_artifacts(self.run_id, str(path), artifact_path=path.name)
        else:
            self.client.log_artifact(self.run_id, str(path))

    def close(self, status: str) -> None:
        self.client.set_terminated(self.run_id, status)

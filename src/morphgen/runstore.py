"""The run directory: what a run writes as it goes, and ``load_run`` to read it back.

Files (every one written to a temporary name, then renamed, except the table, which only
ever grows by whole lines and is rewritten atomically when a resume cuts it back):

- ``config.json``      the fully resolved config, seed, package versions and math-kernel record
- ``generations.csv``  a row per generation (pandas: ``pd.read_csv(run / "generations.csv")``)
- ``generalists.npz``  the generalist set G: ``generation``, ``f``, ``weights`` (one row per member)
- ``checkpoint.json``  points at the newest ``checkpoints/gen-XXXXXX.npz`` with its SHA-256
- ``schedule.json``    the schedule's state at the last checkpoint (the bandit: alpha, beta, counts)
- ``run.lock``         while a process writes the run: its host, pid and start time

A run directory is written by one process at a time (``RunLock``), checked when it is read back
(``load_run``: header, consecutive generations, whole rows) and when it is resumed (the table must
hold exactly the generations before the checkpoint; the checkpoint's SHA-256 covers its generation
and a fingerprint of the config).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import hashlib
import io
import json
import os
import shutil
import socket
import tempfile
import time
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morphgen.errors import RunDirError

CONFIG = "config.json"
TABLE = "generations.csv"
GENERALISTS = "generalists.npz"
MANIFEST = "checkpoint.json"
SCHEDULE = "schedule.json"
CHECKPOINTS = "checkpoints"
LOCK = "run.lock"
LOCK_STALE_S = 900.0
"""A lock held from another host counts as abandoned once its heartbeat is this old."""
_TMP_GLOB = ".*.tmp"


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never a mix."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=_TMP_GLOB[2:])
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def is_temporary(path: Path) -> bool:
    """Whether ``path`` is a temporary ``write_atomic`` left behind when its process was killed."""
    return path.match(_TMP_GLOB)


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _json_bytes(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode()


def is_run_dir(path: Path) -> bool:
    """Whether ``path`` holds a morphgen run (a config.json that morphgen wrote)."""
    try:
        return "morphgen" in json.loads((path / CONFIG).read_text()).get("versions", {})
    except (OSError, ValueError, AttributeError):
        return False


def _check_writable_target(path: Path) -> None:
    """RunDirError naming the path if a run directory cannot be made there."""
    if path.exists() and not path.is_dir():
        raise RunDirError(f"--out {path} is a file, not a directory")
    parent = path
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise RunDirError(f"--out {path}: {parent} is a file, so no directory can be made under it")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RunDirError(f"--out {path}: {parent} is not writable")


class RunStore:
    """Writes one run directory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._columns: list[str] | None = None
        self._replaced: Path | None = None
        self.created = False

    def refuse_existing(self, force: bool = False) -> None:
        """RunDirError if a new run cannot start here: a file, an unwritable place, or (without
        ``force``) a non-empty directory; with ``force``, a non-empty directory that is not a run."""
        _check_writable_target(self.path)
        if not (self.path.exists() and any(self.path.iterdir())):
            return
        if not force:
            raise RunDirError(
                f"{self.path} already exists and is not empty; use --force (force=True) to replace it, "
                f"or --resume {self.path} to continue it"
            )
        if not is_run_dir(self.path):
            raise RunDirError(f"{self.path} is not a morphgen run directory; --force replaces only run directories")
        lock = RunLock(self.path)
        lock.acquire()  # RunDirError naming the holder if a process is writing it
        lock.release()

    def create(self, config: dict[str, Any], force: bool = False) -> None:
        """Start a new run directory. With ``force`` an existing run is moved aside, not deleted:
        ``commit()`` deletes it once the new run has its first generation, ``abandon()`` restores it."""
        self.refuse_existing(force)
        if self.path.exists() and any(self.path.iterdir()):
            self._replaced = self.path.with_name(f".{self.path.name}.replaced-{os.getpid()}")
            os.replace(self.path, self._replaced)
        self.path.mkdir(parents=True, exist_ok=True)
        self.created = True
        self.write_config(config)

    def commit(self) -> None:
        """The new run has started for real: delete the run it replaced."""
        self.created = False
        if self._replaced is not None:
            shutil.rmtree(self._replaced, ignore_errors=True)
            self._replaced = None

    def abandon(self) -> None:
        """A start that failed: remove what it made and put back the run it replaced."""
        if not self.created:
            return
        shutil.rmtree(self.path, ignore_errors=True)
        if self._replaced is not None:
            os.replace(self._replaced, self.path)
            self._replaced = None
        self.created = False

    def remove_temporaries(self) -> None:
        """Delete half-written temporary files a killed process left (the caller holds the lock)."""
        for folder in (self.path, self.path / CHECKPOINTS):
            for tmp in folder.glob(_TMP_GLOB):
                tmp.unlink(missing_ok=True)

    def write_config(self, config: dict[str, Any]) -> None:
        write_atomic(self.path / CONFIG, _json_bytes(config))

    def append_row(self, row: dict[str, Any]) -> None:
        """Add one generation's row to the table as a single whole-line write."""
        table = self.path / TABLE
        new = not table.exists() or table.stat().st_size == 0
        if self._columns is None:
            self._columns = list(row) if new else _header(table)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self._columns, lineterminator="\n")
        if new:
            writer.writeheader()
        writer.writerow(row)
        with open(table, "a", encoding="utf-8") as fh:
            fh.write(buf.getvalue())
            fh.flush()

    def keep_rows(self, n: int) -> None:
        """Cut the table back to generations 0..n-1 for a resume from checkpoint ``n``.

        RunDirError if the table does not hold each of those generations whole and in order.
        """
        table = self.path / TABLE
        if n == 0:
            if table.exists():
                write_atomic(table, b"")
            self._columns = None
            return
        lines = _complete_lines(table) if table.exists() else []
        rows = _check_table(table, lines, require=n)
        write_atomic(table, "".join(lines[: rows[n - 1] + 1]).encode())
        self._columns = None

    def write_generalists(self, generations: list[int], fs: list[float], weights: list[np.ndarray]) -> None:
        write_atomic(
            self.path / GENERALISTS,
            _npz_bytes(
                {
                    "generation": np.asarray(generations, dtype=np.int64),
                    "f": np.asarray(fs, dtype=np.float64),
                    "weights": np.asarray(weights, dtype=np.float64).reshape(len(weights), -1),
                }
            ),
        )

    def save_checkpoint(self, generation: int, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Write checkpoint ``generation`` (arrays + JSON-able meta), then point the manifest at it."""
        name = f"{CHECKPOINTS}/gen-{generation:06d}.npz"
        data = _npz_bytes({**arrays, "meta": np.frombuffer(_json_bytes(meta), dtype=np.uint8)})
        write_atomic(self.path / name, data)
        manifest = {"generation": generation, "file": name, "sha256": hashlib.sha256(data).hexdigest()}
        write_atomic(self.path / MANIFEST, _json_bytes(manifest))
        if "schedule" in meta:
            write_atomic(self.path / SCHEDULE, _json_bytes(meta["schedule"]))
        for old in (self.path / CHECKPOINTS).glob("gen-*.npz"):
            if old.name != Path(name).name:
                old.unlink(missing_ok=True)

    def load_checkpoint(self) -> tuple[int, dict[str, np.ndarray], dict[str, Any]] | None:
        """The newest checkpoint, verified; None if the run never reached one.

        A manifest or checkpoint that is unreadable, truncated or altered raises RunDirError.
        """
        manifest_path = self.path / MANIFEST
        if not manifest_path.exists():
            return None
        try:
            manifest = json.loads(manifest_path.read_text())
            file = self.path / manifest["file"]
            expected, generation = manifest["sha256"], int(manifest["generation"])
        except (ValueError, KeyError, TypeError) as exc:
            raise RunDirError(f"{manifest_path} is corrupted ({exc}); the run cannot be resumed from it") from None
        if not file.exists():
            raise RunDirError(f"checkpoint {file} named by {manifest_path} is missing")
        data = file.read_bytes()
        if hashlib.sha256(data).hexdigest() != expected:
            raise RunDirError(
                f"checkpoint {file} is corrupted or truncated (SHA-256 does not match {manifest_path}); it was not used"
            )
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except (ValueError, OSError, zipfile.BadZipFile) as exc:
            raise RunDirError(f"checkpoint {file} cannot be read ({exc}); it was not used") from None
        try:
            meta = json.loads(arrays.pop("meta").tobytes())
        except (KeyError, ValueError) as exc:
            raise RunDirError(f"checkpoint {file} has no readable metadata ({exc}); it was not used") from None
        if meta.get("generation") != generation or file.name != f"gen-{generation:06d}.npz":
            raise RunDirError(
                f"{manifest_path} names generation {generation} and {manifest['file']}, but the checkpoint holds "
                f"generation {meta.get('generation')}; it was altered and was not used"
            )
        return generation, arrays, meta


def _complete_lines(table: Path) -> list[str]:
    """The table's lines, without a last line cut short by a kill mid-write."""
    data = table.read_bytes()
    try:
        lines = data.decode("utf-8").splitlines(keepends=True)
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise RunDirError(f"{table}, line {line}: not UTF-8 text (byte {exc.start}); the row is damaged") from None
    if lines and not lines[-1].endswith("\n"):
        lines.pop()
    return lines


def _header(table: Path) -> list[str]:
    return next(csv.reader([_complete_lines(table)[0]]))


def _check_table(table: Path, lines: list[str], require: int | None = None) -> list[int]:
    """Check a generations table: a header starting with ``generation``, then rows with every field,
    generations 0, 1, 2, ... in order. Returns each generation's line index.

    ``require``: at least that many generations must be present (a resume from checkpoint
    ``require``); rows past them are not checked, since the resume cuts them off.
    """
    if not lines:
        if require:
            raise RunDirError(f"{table} is empty or missing, but the checkpoint needs generations 0-{require - 1}")
        return []
    header = next(csv.reader([lines[0]]))
    if not header or header[0] != "generation":
        raise RunDirError(f"{table}, line 1: the header is missing or damaged (it must start with 'generation')")
    rows: list[int] = []
    for number, fields in enumerate(csv.reader(lines[1:]), start=2):
        if require is not None and len(rows) == require:
            break
        if len(fields) != len(header) or "" in fields:
            raise RunDirError(f"{table}, line {number}: {len(fields)} of {len(header)} fields; the row is damaged")
        try:
            generation = int(fields[0])
        except ValueError:
            raise RunDirError(f"{table}, line {number}: generation {fields[0]!r} is not a number") from None
        if generation != len(rows):
            raise RunDirError(
                f"{table}, line {number}: generation {generation} where {len(rows)} was expected "
                "(rows are missing or out of order)"
            )
        rows.append(number - 1)
    if require is not None and len(rows) < require:
        raise RunDirError(
            f"{table} holds generations 0-{len(rows) - 1} but the checkpoint needs 0-{require - 1}; "
            "the run cannot be resumed exactly"
        )
    return rows


@dataclass
class Run:
    """A run read back from its directory."""

    path: Path
    config: dict[str, Any]
    generations: pd.DataFrame
    generalists: list[tuple[int, np.ndarray]]

    @property
    def final(self) -> np.ndarray:
        """The final generalist: the last member added to G."""
        if not self.generalists:
            raise RunDirError(f"{self.path} has no generalist yet")
        return self.generalists[-1][1]


SCORE_KEYS = ("task", "variant", "seed", "scoring")
"""What one run's block of an experiment's ``scores.csv`` rows is keyed by."""


SPEC = "experiment.json"
RUNS = "runs"
SCORES = "scores.csv"
SCORES_LOCK = ".scores.lock"
SCORE_COLUMNS = ("task", "variant", "schedule", "seed", "set", "morph_index", "episode", "score", "steps")
"""The columns every ``scores.csv`` has (beside ``scoring``, ``reset_seed`` and the parameters)."""


ROW_CHECK = "check"
"""The last column of ``scores.csv``: each row's digest of the rest of its line, so that a damaged row
is found; the column's name carries the header's own digest (``check-<digest>``)."""
_OLD_LAST = b"steps"  # how the header of a file from before the checks ends


def _digest(line: bytes) -> bytes:
    return hashlib.sha256(line).hexdigest()[:16].encode()


def write_scores(path: str | Path, scores: pd.DataFrame) -> None:
    """Write an experiment's ``scores.csv`` atomically, each row ending in its own check."""
    lines = scores.to_csv(index=False).encode().splitlines()
    header = lines[0] + f",{ROW_CHECK}-".encode() + _digest(lines[0])
    write_atomic(Path(path), b"\n".join([header, *(line + b"," + _digest(line) for line in lines[1:])]) + b"\n")


def _checked_rows(path: Path, data: bytes) -> bytes:
    """``scores.csv`` without its checks and without the rows whose check does not match (cut, edited
    or garbled ones): their runs' blocks are then incomplete and get scored again. A file from before
    the checks passes whole; RunDirError if the header itself was damaged."""
    lines = data.splitlines()
    if not lines:
        return data
    head, _, last = lines[0].rpartition(b",")
    if last == _OLD_LAST:
        return data
    if last != f"{ROW_CHECK}-".encode() + _digest(head):
        raise RunDirError(f"{path}, line 1: the header is damaged; delete the file and `morphgen evaluate`")
    kept = [head]
    for line in lines[1:]:
        body, _, check = line.rpartition(b",")
        if check == _digest(body):
            kept.append(body)
    return b"\n".join(kept) + b"\n"


def read_scores(path: str | Path) -> pd.DataFrame:
    """An experiment's ``scores.csv`` (empty if there is none), checked as ``load_run`` checks a table:
    rows whose check fails are left out (scoring them again restores them); RunDirError naming the
    file (and line) if it cannot be read, lacks a column or holds a score or seed that is not a
    finite number. Rows written before scoring modes existed are ``scoring = "fresh"``; before reset
    seeds were kept, their ``reset_seed`` is empty."""
    path = Path(path)
    if not path.exists():
        return pd.DataFrame()
    try:
        scores = pd.read_csv(io.BytesIO(_checked_rows(path, path.read_bytes())), encoding="utf-8")
    except pd.errors.EmptyDataError:
        return pd.DataFrame()
    except (UnicodeDecodeError, pd.errors.ParserError, ValueError) as exc:
        reason = str(exc).splitlines()[0]
        raise RunDirError(f"{path} is damaged ({reason}); delete it and `morphgen evaluate`") from None
    missing = [c for c in SCORE_COLUMNS if c not in scores]
    if missing:
        raise RunDirError(f"{path} is damaged: no column {', '.join(missing)}; delete it and `morphgen evaluate`")
    for column in ("score", "seed", "morph_index", "episode", "steps"):
        values = pd.to_numeric(scores[column], errors="coerce")
        bad = ~np.isfinite(values.to_numpy(dtype=float))
        if bad.any():
            line = int(np.flatnonzero(bad)[0]) + 2
            raise RunDirError(
                f"{path} line {line}: {column} {scores[column].iloc[line - 2]!r} is not a finite number; "
                "delete the file (or that run's rows) and `morphgen evaluate`"
            )
        scores[column] = values.astype(float if column == "score" else np.int64)
    if "scoring" not in scores:
        scores.insert(scores.columns.get_loc("seed") + 1, "scoring", "fresh")
    return scores


@contextlib.contextmanager
def scores_lock(exp: str | Path) -> Iterator[None]:
    """Hold the experiment's scoring lock: two scorers at once would each write only their own rows."""
    with open(Path(exp) / SCORES_LOCK, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def run_path(task: str, variant: str, seed: int) -> str:
    """Where the run (task, variant, seed) of an experiment lives, relative to the experiment directory."""
    return f"{RUNS}/{task}/{variant}/seed-{seed}"


def read_spec(exp: str | Path) -> dict[str, Any]:
    """An experiment directory's ``experiment.json`` as stored; RunDirError naming the file if there
    is none or it is not a JSON table (the caller checks its keys)."""
    path = Path(exp) / SPEC
    if not path.is_file():
        raise RunDirError(f"{exp} is not a morphgen experiment directory (no {SPEC})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:
        raise damaged_spec(exp, str(exc)) from None
    if not isinstance(data, dict):
        raise damaged_spec(exp, "not a JSON table")
    stored = data.pop(SPEC_CHECK, None)
    if stored is not None and stored != _spec_check(data):  # specs stored before checks have none
        raise damaged_spec(exp, f"its {SPEC_CHECK} does not match its settings: it was edited or garbled")
    return data


def write_spec(exp: str | Path, data: dict[str, Any]) -> None:
    """Store an experiment's resolved spec in ``experiment.json`` with a checksum of its settings."""
    write_atomic(Path(exp) / SPEC, _json_bytes({**data, SPEC_CHECK: _spec_check(data)}))


SPEC_CHECK = "sha256"


def _spec_check(data: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def damaged_spec(exp: str | Path, reason: str) -> RunDirError:
    """The error for an experiment whose ``experiment.json`` cannot be used, saying how to recover."""
    return RunDirError(
        f"{Path(exp) / SPEC} is damaged ({reason}); restore it, or delete it and run "
        "`morphgen experiment run` again with the spec that made it"
    )


RECORDS = ("versions", "kernels")
"""Keys of ``config.json`` that record where a run was computed, beside its settings."""


def settings_of(config: dict[str, Any]) -> dict[str, Any]:
    """A stored ``config.json`` without its records: the run's settings alone."""
    return {k: v for k, v in config.items() if k not in RECORDS}


def read_config(path: str | Path) -> dict[str, Any]:
    """A run directory's config.json; RunDirError if there is none or it is damaged."""
    path = Path(path)
    if not (path / CONFIG).is_file():
        raise RunDirError(f"{path} is not a morphgen run directory (no {CONFIG})")
    try:
        config = json.loads((path / CONFIG).read_text())
    except (ValueError, OSError) as exc:
        raise RunDirError(f"{path / CONFIG} is damaged ({exc})") from None
    if not isinstance(config, dict):
        raise RunDirError(f"{path / CONFIG} is damaged (not a JSON object)")
    return config


def read_generalists(path: str | Path) -> list[tuple[int, np.ndarray]]:
    """G from ``generalists.npz`` as (generation, weights) pairs; RunDirError if it is damaged."""
    file = Path(path) / GENERALISTS
    if not file.exists():
        return []
    try:
        with np.load(file, allow_pickle=False) as npz:
            return [(int(g), w.copy()) for g, w in zip(npz["generation"], npz["weights"], strict=True)]
    except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise RunDirError(f"{file} is damaged ({exc}); `morphgen train --resume` rebuilds it") from None


def load_run(path: str | Path) -> Run:
    """Read a run directory: config, per-generation table, generalist set.

    RunDirError naming the file (and line) if any of them is damaged; only a last table line cut
    short by a kill mid-write is dropped, as the resume would drop it.
    """
    path = Path(path)
    config = read_config(path)
    table = path / TABLE
    lines = _complete_lines(table) if table.exists() else []
    _check_table(table, lines)
    frame = pd.read_csv(io.StringIO("".join(lines))) if len(lines) > 1 else pd.DataFrame()
    return Run(path, config, frame, read_generalists(path))


def progress_of(path: str | Path) -> tuple[int, int] | None:
    """(rows in the table, generation of the newest checkpoint) of a run directory, read cheaply and
    without judging either; None if no run was started there."""
    path = Path(path)
    if not (path / CONFIG).exists():
        return None
    table = path / TABLE
    rows = max(0, table.read_bytes().count(b"\n") - 1) if table.exists() else 0
    try:
        checkpoint = int(json.loads((path / MANIFEST).read_bytes())["generation"])
    except (OSError, ValueError, KeyError, TypeError):
        checkpoint = 0
    return rows, checkpoint


def _process_start(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks since boot), to tell a live holder from a reused pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunLock:
    """An exclusive lock on a run directory for the life of the writing process.

    ``run.lock`` holds the holder's host, pid and start time. Locally an ``flock`` on it is the
    lock (the kernel drops it when the process dies); on storage shared by several hosts where
    flock does not reach, the holder's record and its heartbeat (the file's mtime, refreshed every
    generation) stand in: a record from another host is honoured until it is ``LOCK_STALE_S`` old,
    one from this host until its process is gone.
    """

    def __init__(self, path: str | Path):
        self.file = Path(path) / LOCK
        self._fd: int | None = None

    def acquire(self) -> None:
        while True:
            fd = os.open(self.file, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise RunDirError(self._busy(self._holder(), "")) from None
            if os.path.exists(self.file) and os.stat(self.file).st_ino == os.fstat(fd).st_ino:
                break
            os.close(fd)  # the holder removed the file as we opened it: try again on the new one
        holder = self._holder()
        if holder and not self._abandoned(holder):
            os.close(fd)
            raise RunDirError(self._busy(holder, " (its lock record is current)"))
        record = {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "process_start": _process_start(os.getpid()),
            "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, _json_bytes(record), 0)
        os.fsync(fd)
        self._fd = fd

    def heartbeat(self) -> None:
        if self._fd is not None:
            os.utime(self.file)

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.file.unlink()
        os.close(self._fd)
        self._fd = None

    def _holder(self) -> dict[str, Any]:
        try:
            holder = json.loads(self.file.read_text() or "{}")
            return holder if isinstance(holder, dict) else {}
        except (OSError, ValueError):
            return {}

    def _abandoned(self, holder: dict[str, Any]) -> bool:
        if holder.get("host") != socket.gethostname():
            try:
                return time.time() - self.file.stat().st_mtime > LOCK_STALE_S
            except OSError:
                return True
        pid = holder.get("pid")
        if not isinstance(pid, int) or pid == os.getpid() or not _alive(pid):
            return True
        return holder.get("process_start") != _process_start(pid)

    def _busy(self, holder: dict[str, Any], why: str) -> str:
        who = f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')} since {holder.get('since', '?')}"
        return (
            f"run directory {self.file.parent} is in use by {who}{why}; wait for it to finish or stop it "
            f"(if that process is gone for good, delete {self.file})"
        )

"""The run directory: what a run writes as it goes, and ``load_run`` to read it back.

Files (every one written to a temporary name, then renamed, except the table, which only
ever grows by whole lines and is rewritten atomically when a resume cuts it back):

- ``config.json``      the fully resolved config, seed and package versions
- ``generations.csv``  a row per generation (pandas: ``pd.read_csv(run / "generations.csv")``)
- ``generalists.npz``  the generalist set G: ``generation``, ``f``, ``weights`` (one row per member)
- ``checkpoint.json``  points at the newest ``checkpoints/gen-XXXXXX.npz`` with its SHA-256
- ``schedule.json``    the schedule's state at the last checkpoint (the bandit: alpha, beta, counts)
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

CONFIG = "config.json"
TABLE = "generations.csv"
GENERALISTS = "generalists.npz"
MANIFEST = "checkpoint.json"
SCHEDULE = "schedule.json"
CHECKPOINTS = "checkpoints"


class RunDirError(RuntimeError):
    """A run directory that cannot be used as asked (exists, missing, or corrupted)."""


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never a mix."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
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


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _json_bytes(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode()


class RunStore:
    """Writes one run directory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._columns: list[str] | None = None

    def refuse_existing(self) -> None:
        """RunDirError if the directory exists and is not empty."""
        if self.path.exists() and any(self.path.iterdir()):
            raise RunDirError(
                f"{self.path} already exists and is not empty; use --force (force=True) to replace it, "
                f"or --resume {self.path} to continue it"
            )

    def create(self, config: dict[str, Any], force: bool = False) -> None:
        """Start a new run directory; refuse an existing non-empty one unless ``force``."""
        if not force:
            self.refuse_existing()
        elif self.path.exists():
            shutil.rmtree(self.path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.write_config(config)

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
        """Cut the table back to its first ``n`` generations (a resume restarts after them)."""
        table = self.path / TABLE
        if not table.exists():
            return
        lines = _complete_lines(table)
        write_atomic(table, "".join(lines[: n + 1] if n > 0 else []).encode())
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
        meta = json.loads(arrays.pop("meta").tobytes())
        return generation, arrays, meta


def _complete_lines(table: Path) -> list[str]:
    """The table's lines, without a last line cut short by a kill mid-write."""
    lines = table.read_text(encoding="utf-8").splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines.pop()
    return lines


def _header(table: Path) -> list[str]:
    return next(csv.reader([_complete_lines(table)[0]]))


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


def load_run(path: str | Path) -> Run:
    """Read a run directory: config, per-generation table, generalist set."""
    path = Path(path)
    if not (path / CONFIG).exists():
        raise RunDirError(f"{path} is not a morphgen run directory (no {CONFIG})")
    config = json.loads((path / CONFIG).read_text())
    table = path / TABLE
    lines = _complete_lines(table) if table.exists() else []
    frame = pd.read_csv(io.StringIO("".join(lines))) if lines else pd.DataFrame()
    generalists: list[tuple[int, np.ndarray]] = []
    if (path / GENERALISTS).exists():
        with np.load(path / GENERALISTS, allow_pickle=False) as npz:
            generalists = [(int(g), w.copy()) for g, w in zip(npz["generation"], npz["weights"], strict=True)]
    return Run(path, config, frame, generalists)

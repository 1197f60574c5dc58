"""Writing one run directory: its config, a row per generation, G, checksummed checkpoints, a safe --force."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from morphgen.core.renames import renamed_method
from morphgen.errors import RunDirError
from morphgen.store.generalists import GeneralistSet
from morphgen.store.layout import (
    BODY,
    CHECKPOINT,
    CHECKPOINT_GLOB,
    CHECKPOINTS,
    CONFIG,
    DESIGNS,
    GENERALISTS,
    LOCK,
    SCHEDULE,
    SCORES,
    SCORES_LOCK,
    SETS,
    TABLE,
    TENSORBOARD,
    TMP_GLOB,
    body_home,
    checkpoint_file,
    is_temporary,
    json_bytes,
    kept_body,
    npz_bytes,
    write_atomic,
)
from morphgen.store.lock import RunLock, alive
from morphgen.store.table import checked_rows, complete_lines, header_of

RUN_ENTRIES = (
    CONFIG, TABLE, GENERALISTS, CHECKPOINT, SCHEDULE, SETS, DESIGNS, CHECKPOINTS, LOCK, SCORES, SCORES_LOCK,
    TENSORBOARD, BODY,
)  # fmt: skip
"""What a run directory holds (its own scores when scored alone)."""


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


def keep_files(home: Path, files: list[Path]) -> None:
    """Copy ``files`` (a body file first, then the files it names, each relative to its folder) into
    ``home``, keeping their places relative to the first; nothing when they are that copy already."""
    root = files[0].resolve().parent
    if root == home.resolve():
        return
    for file in files:
        write_atomic(home / file.resolve().relative_to(root), file.read_bytes())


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
        for parent in self.path.absolute().parents:
            if is_run_dir(parent):
                raise RunDirError(
                    f"--out {self.path} is inside the run directory {parent}, whose --force would delete it; "
                    "choose a place outside it"
                )
        if not (self.path.exists() and any(self.path.iterdir())):
            return
        if not force:
            raise RunDirError(
                f"{self.path} already exists and is not empty; use --force (force=True) to replace it, "
                f"or --resume {self.path} to continue it"
            )
        if not is_run_dir(self.path):
            raise RunDirError(f"{self.path} is not a morphgen run directory; --force replaces only run directories")
        foreign = sorted(p.name for p in self.path.iterdir() if p.name not in RUN_ENTRIES and not is_temporary(p))
        if foreign:
            raise RunDirError(
                f"{self.path} holds {', '.join(foreign)}, which morphgen did not write there; --force would delete "
                "it with the run: move it away first"
            )
        lock = RunLock(self.path)
        lock.acquire()  # RunDirError naming the holder if a process is writing it
        lock.release()

    def create(self, config: dict[str, Any], force: bool = False) -> None:
        """Start a new run directory. With ``force`` an existing run is moved aside, not deleted:
        ``confirm_start()`` deletes it once the new run has its first generation, ``abandon()`` restores it."""
        self.refuse_existing(force)
        if self.path.exists() and any(self.path.iterdir()):
            self._replaced = self.path.with_name(f".{self.path.name}.replaced-{os.getpid()}")
            os.replace(self.path, self._replaced)
        self.path.mkdir(parents=True, exist_ok=True)
        self.created = True
        self.write_config(config)

    def recover_replaced(self) -> None:
        """Finish what a ``--force`` start killed outright left: the run it was replacing, moved aside as
        ``.NAME.replaced-PID``, is put back if the new run never finished a generation, else deleted."""
        for old in self.path.parent.glob(f".{self.path.name}.replaced-*"):
            pid = old.name.rpartition("-")[2]
            if not pid.isdigit() or int(pid) == os.getpid() or alive(int(pid)):
                continue
            table = self.path / TABLE
            if table.exists() and table.stat().st_size > 0 and complete_lines(table)[1:]:
                shutil.rmtree(old, ignore_errors=True)
            else:
                shutil.rmtree(self.path, ignore_errors=True)
                os.replace(old, self.path)

    def confirm_start(self) -> None:
        """The new run has started for real: it is kept from now on (a later failure no longer removes it),
        and the run it replaced is deleted."""
        self.created = False
        if self._replaced is not None:
            shutil.rmtree(self._replaced, ignore_errors=True)
            self._replaced = None

    drop_replaced = renamed_method("RunStore", "drop_replaced", "confirm_start")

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
            for tmp in folder.glob(TMP_GLOB):
                tmp.unlink(missing_ok=True)

    def write_config(self, config: dict[str, Any]) -> None:
        """``config.json``; a body file's ``body.file`` written as the run's own copy (``keep_body``)."""
        if config.get("body"):
            config = {**config, "body": kept_body(config["body"], body_home())}
        write_atomic(self.path / CONFIG, json_bytes(config))

    def keep_body(self, files: list[Path]) -> None:
        """Copy a body file and the files it names into the run's ``body/`` (``keep_files``)."""
        keep_files(self.path / body_home(), files)

    def record_sets(self, sets: bytes, quality: bytes | None = None) -> None:
        """Write the run's ``sets.csv`` (and ``designs.csv``, the designs' ``quality``, where given), or,
        if it has one, refuse to go on with other sets: the run's numbers were made on the stored ones
        (another scipy may draw a design differently)."""
        path = self.path / SETS
        if not path.exists():
            if quality is not None:
                write_atomic(self.path / DESIGNS, quality)
            write_atomic(path, sets)
        elif (stored := path.read_bytes()) != sets:
            ours, theirs = sets.splitlines(), stored.splitlines()
            differ = (k for k, (a, b) in enumerate(zip(ours, theirs, strict=False)) if a != b)
            line = next(differ, min(len(ours), len(theirs))) + 1
            raise RunDirError(
                f"{path}, line {line}: not the sets this run's space draws here, so the file was edited or "
                "damaged, or another scipy drew it (config.json's versions say which made the run); delete it "
                "and resume to draw it again from the config, or resume under the run's scipy"
            )

    def append_row(self, row: dict[str, Any]) -> None:
        """Add one generation's row to the table as a single whole-line write."""
        table = self.path / TABLE
        new = not table.exists() or table.stat().st_size == 0
        if self._columns is None:
            self._columns = list(row) if new else header_of(table)
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self._columns, lineterminator="\n")
        if new:
            writer.writeheader()
        writer.writerow(row)
        try:
            with open(table, "a", encoding="utf-8") as fh:
                fh.write(buf.getvalue())
                fh.flush()
        except OSError as exc:
            exc.filename = exc.filename or str(table)  # a failed write names no file of its own
            raise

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
        lines = complete_lines(table) if table.exists() else []
        rows = checked_rows(table, lines, require=n)
        write_atomic(table, "".join(lines[: rows[n - 1] + 1]).encode())
        self._columns = None

    def write_generalists(self, generalists: GeneralistSet, n_weights: int) -> None:
        write_atomic(self.path / GENERALISTS, npz_bytes(generalists.arrays(n_weights)))

    def save_checkpoint(self, generation: int, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        """Write checkpoint ``generation`` (arrays + JSON-able meta), then point the manifest at it."""
        name = f"{CHECKPOINTS}/{checkpoint_file(generation)}"
        data = npz_bytes({**arrays, "meta": np.frombuffer(json_bytes(meta), dtype=np.uint8)})
        write_atomic(self.path / name, data)
        manifest = {"generation": generation, "file": name, "sha256": hashlib.sha256(data).hexdigest()}
        write_atomic(self.path / CHECKPOINT, json_bytes(manifest))
        if "schedule" in meta:
            write_atomic(self.path / SCHEDULE, json_bytes(meta["schedule"]))
        for old in (self.path / CHECKPOINTS).glob(CHECKPOINT_GLOB):
            if old.name != Path(name).name:
                old.unlink(missing_ok=True)

    def load_checkpoint(self) -> tuple[int, dict[str, np.ndarray], dict[str, Any]] | None:
        """The newest checkpoint, verified; None if the run never reached one.

        A manifest or checkpoint that is unreadable, truncated or altered raises RunDirError.
        """
        manifest_path = self.path / CHECKPOINT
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
        if meta.get("generation") != generation or file.name != checkpoint_file(generation):
            raise RunDirError(
                f"{manifest_path} names generation {generation} and {manifest['file']}, but the checkpoint holds "
                f"generation {meta.get('generation')}; it was altered and was not used"
            )
        return generation, arrays, meta

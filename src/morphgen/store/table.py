"""The generations table: rows of whole lines, generations 0, 1, 2, ... in order, every number finite,
checked wherever it is read."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from morphgen.errors import RunDirError


def complete_lines(table: Path) -> list[str]:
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


NUMBERS = ("pop_best", "pop_median", "f", "best_f", "env_steps", "wall_s")
"""Columns every row holds as a finite number, beside ``generation`` and the ``m_*`` morphology and
``val_*`` validation columns; a schedule's own columns may hold words."""
FLAGS = ("g_grew",)
"""Columns every row holds as True or False."""


def _row_fault(header: list[str], fields: list[str]) -> str | None:
    """What is wrong with one row's values (a number that is not finite, a flag not True or False),
    in words; None if nothing."""
    for name, value in zip(header, fields, strict=True):
        if name in NUMBERS or name.startswith(("m_", "val_")):
            try:
                number = float(value)
            except ValueError:
                number = math.nan
            if not math.isfinite(number):
                return f"{name} {value!r} is not a finite number"
        elif name in FLAGS and value not in ("True", "False"):
            return f"{name} {value!r} is not True or False"
    return None


def header_of(table: Path) -> list[str]:
    return next(csv.reader([complete_lines(table)[0]]))


def checked_rows(table: Path, lines: list[str], require: int | None = None) -> list[int]:
    """Each generation's line index in a generations table, once it is checked: a header starting with
    ``generation``, then rows with every field, generations 0, 1, 2, ... in order (RunDirError otherwise).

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
        fault = _row_fault(header, fields)
        if fault is not None:
            raise RunDirError(
                f"{table}, line {number}: {fault}; the row is damaged (morphgen never writes one: restore the "
                "file, or train the run again)"
            )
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


TAIL_BYTES = 1 << 16
"""How much of a table's end ``tail_of`` reads at first: some tens of rows of the widest tables."""


@dataclass(frozen=True)
class Tail:
    """A table's last rows, read without reading the rest: what watching a run needs."""

    rows: int
    """Generations done, as the last whole row says (its generation + 1); 0 for a table without rows."""
    damaged: bool
    """The header or the last row is not whole (wrong field count, not a number, not UTF-8), or a row
    read holds a value morphgen never writes (a number that is not finite)."""
    recent: list[dict[str, str]] = field(default_factory=list)
    """The whole rows at the end of the table, oldest first, by column."""


def tail_of(table: Path) -> Tail:
    """The end of a generations table in time independent of its length. A last line cut short by a
    kill mid-write is left out, as everywhere; rows before the tail are not checked (``checked_rows``
    does that where a table is read whole)."""
    try:
        with open(table, "rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            fh.seek(0)
            head = fh.readline()
            start = max(len(head), size - TAIL_BYTES)
            while True:
                fh.seek(start)
                block = fh.read(size - start)
                if start == len(head) or block.count(b"\n") >= 2:
                    break
                start = max(len(head), start - len(block))
    except FileNotFoundError:
        return Tail(0, False)
    if not head.endswith(b"\n"):
        return Tail(0, bool(head))  # no whole header: nothing written yet, or the table was cut inside it
    block = block[: block.rfind(b"\n") + 1]
    lines = block.split(b"\n")[:-1]
    if start > len(head):
        lines = lines[1:]  # the block began inside a row
    try:
        header = next(csv.reader([head.decode("utf-8")]))
        rows = list(csv.reader(line.decode("utf-8") for line in lines))
    except UnicodeDecodeError:
        return Tail(0, True)
    if not header or header[0] != "generation":
        return Tail(0, True)
    whole = [fields for fields in rows if len(fields) == len(header)]
    recent = [dict(zip(header, fields, strict=True)) for fields in whole]
    if not rows:
        return Tail(0, False)
    last = rows[-1]
    if len(last) != len(header) or "" in last or not last[0].isdigit():
        return Tail(0, True)
    if any(_row_fault(header, fields) for fields in whole):
        return Tail(int(last[0]) + 1, True, recent)
    return Tail(int(last[0]) + 1, False, recent)

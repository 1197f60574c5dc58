"""The generations table: rows of whole lines, generations 0, 1, 2, ... in order, checked wherever it is read."""

from __future__ import annotations

import csv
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


def header_of(table: Path) -> list[str]:
    return next(csv.reader([complete_lines(table)[0]]))


def check_table(table: Path, lines: list[str], require: int | None = None) -> list[int]:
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

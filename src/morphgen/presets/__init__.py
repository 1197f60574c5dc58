"""Experiment specs shipped with morphgen (`morphgen experiment presets` lists them), and the paper's
reported numbers: ``paper-results.csv`` (its medians) and ``paper-claims.csv`` (its significance
claims, each with the variant it found better)."""

from __future__ import annotations

import csv
from importlib import resources

PAPER_RESULTS = "paper-results.csv"
PAPER_CLAIMS = "paper-claims.csv"


def paper_comparisons() -> tuple[str, ...]:
    """What a spec's ``[report] compare`` may name: ``paper:<study>`` for each study the paper reports."""
    with resources.files(__name__).joinpath(PAPER_RESULTS).open() as f:
        studies = dict.fromkeys(row["study"] for row in csv.DictReader(f))
    return tuple(f"paper:{study}" for study in studies)

"""The test tiers. ``pytest`` runs the whole suite (CI's command); ``pytest -m "not slow"`` is the quick
tier, which still loads every module of the package. Markers: ``slow`` (whole runs, grids, subprocesses
under faults), ``ray`` (starts a Ray cluster), ``render`` (simulator renderers), ``kernels`` (math-kernel
checks, most in subprocesses). After the whole suite, the quick tier's share of its time is printed."""

from __future__ import annotations

import pytest

_QUICK_S: list[float] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if "slow" not in report.keywords:
        _QUICK_S.append(report.duration)


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    tests = sum(1 for r in terminalreporter.stats.get("passed", []) if "slow" not in r.keywords and r.when == "call")
    terminalreporter.write_line(
        f"quick tier (pytest -m 'not slow'): {tests} tests, {sum(_QUICK_S):.0f} s of this run's test time"
    )

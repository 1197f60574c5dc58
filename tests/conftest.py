"""The test tiers. ``pytest`` runs the whole suite (CI's command); ``pytest -m "not slow"`` is the quick
tier, which still runs code of every module of the package. Markers: ``slow`` (whole runs, grids,
subprocesses under faults), ``ray`` (starts a Ray cluster), ``render`` (simulator renderers), ``kernels``
(math-kernel checks, most in subprocesses). After the suite, the quick tests' time is printed.

The tests run on every core (pytest-xdist, ``-n auto`` in pyproject.toml), the slow ones first;
the tests that start a Ray cluster run one after another on one worker, so that two clusters never
start at once.

``pytest -m "not slow" --touched`` checks the quick tier's reach: it traces which modules' functions
the quick tests call and fails naming any module none of them ran. It is an option, not the default,
because tracing slows every test it watches (by a sixth or so here)."""

from __future__ import annotations

import ast
import sys
import threading
from pathlib import Path

import pytest

import morphgen

_QUICK_S: list[float] = []
_PACKAGE = Path(morphgen.__file__).parent


def _modules_with_code() -> set[str]:
    """Every module of the package that defines a function (one with nothing to run is touched by
    its import)."""
    out = set()
    for path in _PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        if any(isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) for node in ast.walk(tree)):
            out.add(str(path))
    return out


_UNTOUCHED = _modules_with_code()


def _trace(frame, event, arg):  # sys.settrace's signature
    _UNTOUCHED.discard(frame.f_code.co_filename)
    if not _UNTOUCHED:
        sys.settrace(None)
        threading.settrace(None)  # type: ignore[arg-type]
    return None


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--touched",
        action="store_true",
        help="fail naming each module of the package whose code no quick (not slow) test runs",
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item: pytest.Item):
    """With ``--touched``, record which modules' functions a quick test calls, until each has run."""
    quick = item.config.getoption("touched") and "slow" not in item.keywords and _UNTOUCHED
    if quick:
        sys.settrace(_trace)
        threading.settrace(_trace)
    try:
        yield
    finally:
        if quick:
            sys.settrace(None)
            threading.settrace(None)  # type: ignore[arg-type]


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if "slow" not in report.keywords:
        _QUICK_S.append(report.duration)


def _whole_quick_tier(config: pytest.Config) -> bool:
    """Whether every quick test of the suite runs (the whole suite or ``-m "not slow"``, no selection)."""
    tests = (config.rootpath / "tests").resolve()
    option = config.option
    return (
        all(Path(a).resolve() == tests for a in config.args)
        and not option.keyword
        and option.markexpr in ("", "not slow")
        and not option.maxfail
    )


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config: pytest.Config) -> None:
    if config.getoption("touched"):
        if not _whole_quick_tier(config):
            raise pytest.UsageError("--touched judges the whole quick tier: run it without paths, -k or -x")
        config.option.numprocesses, config.option.dist = 0, "no"  # the tracer sees this process only


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The modules holding slow tests first, so that no worker is left with a long test once the rest
    are done, each module's tests still side by side (a module's shared fixture is made once per
    worker, not again when the worker comes back to it); the Ray tests on one worker, and the tests
    sharing a module's fixture on one worker, so that it is made once and no worker waits for
    another to make it."""
    slow = {item.path for item in items if "slow" in item.keywords}
    items.sort(key=lambda item: item.path not in slow)
    for item in items:
        if "ray" in item.keywords:
            item.add_marker(pytest.mark.xdist_group("ray"))
            continue
        shared = sorted(_module_fixtures(item))
        if shared:
            item.add_marker(pytest.mark.xdist_group(f"{item.path.stem}:{shared[0]}"))


def _module_fixtures(item: pytest.Item) -> set[str]:
    """The module-scoped fixtures of the test's own module that ``item`` uses."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return set()
    return {
        name
        for name, defs in info.name2fixturedefs.items()
        if defs and defs[-1].scope == "module" and Path(defs[-1].baseid.split("::")[0]).name == item.path.name
    }


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if session.config.getoption("touched") and _UNTOUCHED:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter, config: pytest.Config) -> None:
    tests = sum(1 for r in terminalreporter.stats.get("passed", []) if "slow" not in r.keywords and r.when == "call")
    terminalreporter.write_line(
        f"quick tier (pytest -m 'not slow'): {tests} tests, {sum(_QUICK_S):.0f} s of this run's test time"
    )
    if config.getoption("touched"):
        missed = sorted(str(Path(p).relative_to(_PACKAGE.parent)) for p in _UNTOUCHED)
        terminalreporter.write_line(
            "the quick tier ran code of every module"
            if not missed
            else f"FAILED: no quick test runs code of {', '.join(missed)}"
        )

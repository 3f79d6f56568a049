"""The pytest plugin of the grading child (internal; see :mod:`photokit.grading.runner`).

Order of events, which is what makes the grading trustworthy:

1. pytest collects the tests (instructor code only) -> the test list with points is reported;
2. the test files are deleted from disk, a snapshot of the checking helpers is taken;
3. the student's notebook is executed, cell by cell, with a time limit per cell;
4. each test runs with the student's names as the ``sub`` fixture; its verdict is reported at once,
   so a crash later keeps the verdicts so far.
"""

from __future__ import annotations

import builtins
import shutil
import sys

import numpy as np
import pytest

from . import checks
from .checks import format_failure
from .submission import BoundedWriter, Submission, execute_cells

STATE: dict = {}  # set by the runner: reporter, cells, cell_timeout, tests_dir


def _watched():
    """(owner, attribute) pairs that tests rely on and a submission must not replace."""
    pairs = [(checks, n) for n in ("expect_array", "expect_close", "expect_equal", "format_failure", "GradingFailure")]
    pairs += [(np, n) for n in ("allclose", "isclose", "array_equal", "asarray", "isfinite")]
    pairs += [(np.testing, n) for n in ("assert_allclose", "assert_array_equal")]
    pairs += [(builtins, n) for n in ("isinstance", "len", "abs", "all", "any", "max", "min", "float")]
    return pairs


def _snapshot():
    snap = {}
    for owner, name in _watched():
        obj = getattr(owner, name)
        snap[(owner.__name__, name)] = (obj, getattr(obj, "__code__", None))
    return snap


def _tampered(snap) -> list[str]:
    bad = []
    for owner, name in _watched():
        obj, code = snap[(owner.__name__, name)]
        now = getattr(owner, name, None)
        if now is not obj or getattr(now, "__code__", None) is not code:
            bad.append(f"{owner.__name__}.{name}")
    return bad


def pytest_configure(config):
    for m in ("points(n): points of a test", "question(id): the question a test belongs to",
              "visibility(v): Gradescope visibility of a test"):
        config.addinivalue_line("markers", m)


def _meta(item) -> dict:
    def arg(name, default):
        m = item.get_closest_marker(name)
        return m.args[0] if m is not None and m.args else default

    hidden = item.path.name.startswith("test_hidden")
    t = item.get_closest_marker("timeout")
    return {
        "nodeid": item.nodeid,
        "name": item.name,
        "file": item.path.name,
        "points": float(arg("points", 1.0)),
        "question": str(arg("question", "other")),
        "visibility": str(arg("visibility", "hidden" if hidden else "visible")),
        "hidden": hidden,
        "doc": (item.function.__doc__ or "").strip().splitlines()[0] if getattr(item, "function", None)
        and item.function.__doc__ else "",
        "timeout": float(t.args[0]) if t is not None and t.args else None,
    }


def pytest_collection_modifyitems(session, config, items):
    STATE["meta"] = {it.nodeid: _meta(it) for it in items}
    STATE["reporter"].send({"type": "collected", "tests": list(STATE["meta"].values())})


def pytest_collectreport(report):
    if report.failed:
        STATE["reporter"].send({"type": "collect_error", "nodeid": report.nodeid,
                                "message": str(report.longrepr)[-2000:]})


def pytest_collection_finish(session):
    shutil.rmtree(STATE["tests_dir"], ignore_errors=True)  # nothing to read from here on
    STATE["snapshot"] = _snapshot()
    ns = {"__name__": "__main__", "__builtins__": builtins}
    out = BoundedWriter(50_000)
    problems = execute_cells(STATE["cells"], ns, cell_timeout=STATE["cell_timeout"], out=out)
    STATE["submission"] = Submission(ns, problems)
    STATE["tampered"] = _tampered(STATE["snapshot"])
    STATE["reporter"].send({"type": "notebook", "problems": [p.__dict__ | {"text": p.describe()} for p in problems],
                            "output": out.getvalue()})


@pytest.fixture
def sub():
    """The student's notebook namespace (attribute access; missing names give a clear failure)."""
    return STATE["submission"]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    out = BoundedWriter(20_000)
    old = sys.stdout, sys.stderr
    sys.stdout = sys.stderr = out
    STATE["current"] = {"outcome": "passed", "message": ""}
    try:
        yield
    finally:
        sys.stdout, sys.stderr = old
    cur = STATE["current"]
    STATE["reporter"].send({"type": "test", "nodeid": item.nodeid, "outcome": cur["outcome"],
                            "message": cur["message"], "output": out.getvalue()})


def pytest_runtest_setup(item):
    bad = STATE.get("tampered") or _tampered(STATE["snapshot"])
    if bad:
        STATE["tampered"] = bad
        pytest.fail("the submission replaced functions the tests rely on (" + ", ".join(bad) +
                    "); no test can be trusted, so none is passed", pytrace=False)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    cur = STATE["current"]
    if rep.failed and cur["outcome"] == "passed":
        cur["outcome"] = "failed"
        exc = call.excinfo.value if call.excinfo is not None else None
        if exc is None:
            cur["message"] = "failed"
        elif type(exc).__name__ == "Failed" and "replaced functions" in str(exc):
            cur["message"] = str(exc)
        else:
            cur["message"] = format_failure(exc)
            if rep.when == "setup" and not isinstance(exc, checks.GradingFailure):
                cur["message"] = "could not start: " + cur["message"]
    elif rep.skipped and cur["outcome"] == "passed" and rep.when in ("setup", "call"):
        cur["outcome"] = "failed"
        cur["message"] = "skipped (counts as not passed)"
    if rep.when == "teardown" and cur["outcome"] == "passed":
        bad = _tampered(STATE["snapshot"])
        if bad:
            STATE["tampered"] = bad
            cur["outcome"] = "failed"
            cur["message"] = ("the submission replaced functions the tests rely on (" + ", ".join(bad) +
                              "); no test can be trusted, so none is passed")

"""Shared test configuration: hypothesis profiles and a central-difference helper."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("default", deadline=None, max_examples=60)
settings.register_profile("ci", deadline=None, max_examples=100, derandomize=True)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "default"))

os.environ.setdefault("MPLBACKEND", "Agg")


def central_diff(f, x, h=1e-6):
    """Central differences of ``f: R^n -> R^m`` (any array shape, flattened C-order) at ``x``.

    ``h`` is one step or one step per parameter (for parameters of very different scales).
    """
    x = np.asarray(x, dtype=float)
    hs = np.broadcast_to(np.asarray(h, dtype=float), (x.size,))
    f0 = np.asarray(f(x), dtype=float)
    J = np.empty(f0.shape + (x.size,))
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = hs[i]
        J[..., i] = (np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * hs[i])
    return J


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)

# the grader's fixtures: a toy exercise and submissions, graded by the tests, never collected as tests
collect_ignore_glob = ["grading/toy/*", "grading/toy/tests/*", "grading/submissions/*"]


def pytest_terminal_summary(terminalreporter):
    """Print the measured times (``record_property("seconds", ...)``) of the chapter and book tests."""
    rows = [(r.nodeid, dict(r.user_properties)) for kind in ("passed", "failed")
            for r in terminalreporter.stats.get(kind, []) if getattr(r, "when", "") == "call"]
    rows = [(node, props) for node, props in rows if "seconds" in props]
    if rows:
        terminalreporter.section("measured times")
        for node, props in rows:
            extra = ", ".join(f"{k} {v}" for k, v in props.items() if k != "seconds")
            terminalreporter.write_line(f"{props['seconds']:7.1f} s  {node}" + (f"  ({extra})" if extra else ""))

"""The student's self-check: ``check("q1")`` in the notebook runs the public tests of a question
against the notebook's own functions and prints the messages the grader gives."""

from __future__ import annotations

import importlib.util
import inspect
import itertools
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from .checks import PartialCredit, format_failure
from .submission import Submission

__all__ = ["check", "CheckResult"]


class TestTimeout(Exception):
    pass


TestTimeout.__name__ = "TestTimeout"


@dataclass
class CheckResult:
    question: str | None
    passed: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    points: float = 0.0
    max_points: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed and bool(self.passed)

    def __repr__(self):
        q = self.question or "all questions"
        return (f"<check {q}: {len(self.passed)} passed, {len(self.failed)} failed, "
                f"{self.points:g}/{self.max_points:g} public points>")


def _find_tests(start: Path) -> Path | None:
    for d in (start, *start.parents[:2]):
        p = d / "tests" / "test_public.py"
        if p.is_file():
            return p
    return None


def _marks(fn):
    marks = {}
    for m in getattr(fn, "pytestmark", []):
        marks.setdefault(m.name, []).append(m)
    return marks


def _cases(fn, marks):
    """Expand ``pytest.mark.parametrize`` into (id, kwargs) pairs."""
    params = marks.get("parametrize", [])
    if not params:
        return [("", {})]
    axes = []
    for m in params:
        names = m.args[0]
        names = [n.strip() for n in names.split(",")] if isinstance(names, str) else list(names)
        vals = list(m.args[1])
        axes.append([dict(zip(names, v if len(names) > 1 else (v,), strict=True)) for v in vals])
    out = []
    for combo in itertools.product(*axes):
        kw = {}
        for d in combo:
            kw.update(d)
        out.append(("[" + "-".join(str(v) for v in kw.values()) + "]", kw))
    return out


def check(question: str | None = None, *, tests=None, namespace: dict | None = None, verbose: bool = True,
          timeout: float = 10.0) -> CheckResult:
    """Run the public tests of ``question`` (all questions if ``None``) against this notebook.

    ``namespace`` defaults to the caller's globals (the notebook); ``tests`` to
    ``tests/test_public.py`` next to the notebook.  During grading this does nothing.
    """
    result = CheckResult(question)
    if os.environ.get("PHOTOKIT_GRADING") == "1":
        return result
    ns = namespace if namespace is not None else inspect.currentframe().f_back.f_globals
    path = Path(tests) if tests is not None else _find_tests(Path.cwd())
    if path is None or not path.is_file():
        print("check(): tests/test_public.py not found next to this notebook; open the notebook from the folder "
              "it was released in.")
        return result
    spec = importlib.util.spec_from_file_location(f"_photokit_public_tests_{time.time_ns()}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sub = Submission(ns)
    can_alarm = hasattr(signal, "setitimer")
    for name, fn in sorted(vars(mod).items(), key=lambda kv: getattr(getattr(kv[1], "__code__", None),
                                                                        "co_firstlineno", 0)):
        if not name.startswith("test") or not callable(fn):
            continue
        marks = _marks(fn)
        q = marks["question"][0].args[0] if "question" in marks else "other"
        if question is not None and q != question:
            continue
        pts = float(marks["points"][0].args[0]) if "points" in marks else 1.0
        lim = float(marks["timeout"][0].args[0]) if "timeout" in marks else timeout
        params = inspect.signature(fn).parameters
        for case_id, kw in _cases(fn, marks):
            label = f"{q} {name}{case_id}"
            result.max_points += pts
            args = dict(kw)
            if "sub" in params:
                args["sub"] = sub
            try:
                if can_alarm:
                    def on_alarm(signum, frame, lim=lim):
                        raise TestTimeout(f"took longer than {lim:g} s and was stopped (an infinite loop?)")
                    old = signal.signal(signal.SIGALRM, on_alarm)
                    signal.setitimer(signal.ITIMER_REAL, lim)
                try:
                    fn(**args)
                finally:
                    if can_alarm:
                        signal.setitimer(signal.ITIMER_REAL, 0)
                        signal.signal(signal.SIGALRM, old)
            except PartialCredit as e:
                msg = f"partial credit ({e.fraction:.0%})" + (f": {e.message}" if e.message else "")
                result.failed.append((label, msg))
                result.points += pts * e.fraction
                if verbose:
                    print(f"  PART  {label}: {msg}")
            except Exception as e:  # noqa: BLE001
                msg = format_failure(e)
                result.failed.append((label, msg))
                if verbose:
                    print(f"  FAIL  {label}: {msg}")
            else:
                result.passed.append(label)
                result.points += pts
                if verbose:
                    print(f"  ok    {label}")
    if verbose:
        if not result.passed and not result.failed:
            print(f"check(): no public test for question {question!r}")
        else:
            print(f"{len(result.passed)} passed, {len(result.failed)} failed "
                  f"({result.points:g} / {result.max_points:g} public points; hidden tests are graded on submission)")
    return result

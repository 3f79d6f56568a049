"""Collecting exercise tests: ordinary pytest functions, read with their markers, run by the grader.

A test is a module-level function ``test_*`` taking the ``sub`` fixture (and the arguments of its
``pytest.mark.parametrize`` markers).  Its grading data are markers: ``question``, ``points``,
``visibility`` and ``timeout``.  The grader and the student self-check both use :func:`collect`,
so they expand parametrized tests the same way and give the same names.
"""

from __future__ import annotations

import importlib.util
import inspect
import itertools
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["TestCase", "collect", "load_module", "CollectError"]

_LOCK = threading.Lock()
_COUNTER = itertools.count()


class CollectError(Exception):
    """A test file that cannot be imported, or a test that asks for a fixture the grader does not provide."""


@dataclass
class TestCase:
    nodeid: str
    name: str
    file: str
    func: object = field(repr=False)
    kwargs: dict = field(default_factory=dict, repr=False)
    points: float = 1.0
    question: str = "other"
    visibility: str = "visible"
    hidden: bool = False
    doc: str = ""
    timeout: float | None = None

    def meta(self) -> dict:
        return {k: getattr(self, k) for k in ("nodeid", "name", "file", "points", "question", "visibility", "hidden",
                                               "doc", "timeout")}


_LIGHT = None


def load_module(path: Path):
    """Import a test file under a unique name (never shared between gradings).  When this process has not
    imported pytest, the file gets a light stand-in (:mod:`._pytest_light`): grading starts faster."""
    global _LIGHT
    with _LOCK:
        name = f"_photokit_tests_{path.stem}_{next(_COUNTER)}"
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod  # dataclasses and pickling inside a test module need it
        light = "pytest" not in sys.modules
        if light:
            if _LIGHT is None:
                from ._pytest_light import light_pytest

                _LIGHT = light_pytest()
            sys.modules["pytest"] = _LIGHT
        try:
            spec.loader.exec_module(mod)
        except Exception as e:
            raise CollectError(f"{path.name} could not be imported: {type(e).__name__}: {e}") from None
        finally:
            sys.modules.pop(name, None)
            if light and sys.modules.get("pytest") is _LIGHT:
                del sys.modules["pytest"]
    return mod


def _marks(fn) -> dict:
    marks: dict = {}
    for m in getattr(fn, "pytestmark", []):
        marks.setdefault(m.name, []).append(m)
    return marks


def _cases(marks) -> list[tuple[str, dict]]:
    params = marks.get("parametrize", [])
    if not params:
        return [("", {})]
    axes = []
    for m in reversed(params):  # the decorator nearest the function varies slowest, as in pytest
        names = m.args[0]
        names = [n.strip() for n in names.split(",")] if isinstance(names, str) else list(names)
        ids = m.kwargs.get("ids")
        vals = list(m.args[1])
        axis = []
        for i, v in enumerate(vals):
            if hasattr(v, "values") and type(v).__name__ == "ParameterSet":  # pytest.param(...)
                v = v.values if len(names) > 1 else v.values[0]
            kw = dict(zip(names, v if len(names) > 1 else (v,), strict=True))
            label = str(ids[i]) if ids is not None and i < len(ids) else "-".join(str(x) for x in kw.values())
            axis.append((label, kw))
        axes.append(axis)
    out = []
    for combo in itertools.product(*axes):
        kw: dict = {}
        for _, d in combo:
            kw.update(d)
        out.append(("[" + "-".join(label for label, _ in combo) + "]", kw))
    return out


def collect(path: Path, *, default_timeout: float | None = None) -> list[TestCase]:
    """The test cases of one file, in the order of the file."""
    path = Path(path)
    mod = load_module(path)
    hidden = path.name.startswith("test_hidden")
    cases = []
    funcs = [(n, f) for n, f in vars(mod).items() if n.startswith("test") and inspect.isfunction(f)
             and getattr(f, "__module__", None) == mod.__name__]
    funcs.sort(key=lambda nf: nf[1].__code__.co_firstlineno)
    for name, fn in funcs:
        marks = _marks(fn)

        def arg(key, default, marks=marks):
            m = marks.get(key)
            return m[0].args[0] if m and m[0].args else default

        params = set(inspect.signature(fn).parameters)
        for case_id, kw in _cases(marks):
            unknown = params - set(kw) - {"sub"}
            if unknown:
                raise CollectError(f"{path.name}::{name} asks for {sorted(unknown)}; exercise tests may use only "
                                   "the `sub` fixture and parametrize arguments")
            t = marks.get("timeout")
            cases.append(TestCase(
                nodeid=f"{path.name}::{name}{case_id}", name=f"{name}{case_id}", file=path.name, func=fn, kwargs=kw,
                points=float(arg("points", 1.0)), question=str(arg("question", "other")),
                visibility=str(arg("visibility", "hidden" if hidden else "visible")), hidden=hidden,
                doc=(fn.__doc__ or "").strip().splitlines()[0] if (fn.__doc__ or "").strip() else "",
                timeout=float(t[0].args[0]) if t and t[0].args else default_timeout,
            ))
    return cases

"""A light stand-in for ``pytest`` while the grader imports exercise tests in a process that has not imported
pytest (the command line, Gradescope): importing pytest costs a third of a second, most of a grading.

It provides what exercise tests use at import and run time -- ``pytest.mark.<name>(...)`` markers
(stored as pytest stores them, in ``fn.pytestmark``) and ``pytest.raises`` -- and hands every other
attribute (``approx``, ``fail``, ``skip``, ...) to the real pytest, imported then.
"""

from __future__ import annotations

import importlib
import re
import sys
import types

__all__ = ["light_pytest"]


class Mark:
    __slots__ = ("name", "args", "kwargs")

    def __init__(self, name, args=(), kwargs=None):
        self.name, self.args, self.kwargs = name, tuple(args), dict(kwargs or {})

    def __repr__(self):
        return f"Mark({self.name!r}, {self.args!r}, {self.kwargs!r})"


class MarkDecorator:
    def __init__(self, mark: Mark):
        self.mark = mark

    def __call__(self, *args, **kwargs):
        if len(args) == 1 and not kwargs and callable(args[0]) and not self.mark.args and not self.mark.kwargs \
                and self.mark.name not in ("parametrize",):
            return self._apply(args[0])
        if self.mark.args or self.mark.kwargs:  # a decorator with arguments, applied to the test
            return self._apply(args[0])
        return MarkDecorator(Mark(self.mark.name, args, kwargs))

    def _apply(self, fn):
        fn.pytestmark = [*getattr(fn, "pytestmark", []), self.mark]
        return fn


class MarkGenerator:
    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return MarkDecorator(Mark(name))


class RaisesContext:
    def __init__(self, expected, match=None):
        self.expected, self.match, self.value = expected, match, None

    def __enter__(self):
        return self

    def __exit__(self, et, ev, tb):
        if et is None:
            raise AssertionError(f"DID NOT RAISE {self.expected!r}")
        if not issubclass(et, self.expected):
            return False
        if self.match is not None and not re.search(self.match, str(ev)):
            raise AssertionError(f"Regex pattern {self.match!r} does not match {str(ev)!r}")
        self.value = ev
        return True


def _raises(expected, *args, match=None, **kwargs):
    ctx = RaisesContext(expected, match)
    if args:  # the call form: pytest.raises(E, f, *args)
        with ctx:
            args[0](*args[1:], **kwargs)
        return ctx
    return ctx


def light_pytest() -> types.ModuleType:
    mod = types.ModuleType("pytest", __doc__)
    mod.mark = MarkGenerator()
    mod.raises = _raises

    def __getattr__(name):
        saved = sys.modules.get("pytest")
        if saved is mod:
            del sys.modules["pytest"]
        try:
            real = importlib.import_module("pytest")
        finally:
            if saved is mod and "pytest" not in sys.modules:
                sys.modules["pytest"] = mod
        return getattr(real, name)

    mod.__getattr__ = __getattr__
    return mod

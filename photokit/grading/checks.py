"""Checking helpers for exercise tests, and the one formatter of failure messages.

The messages say what was expected and what came, in words a student can act on; they never rely
on ``repr`` of numpy objects (which changed in NumPy 2).

>>> import numpy as np
>>> expect_close(np.eye(2), np.eye(2))
>>> try:
...     expect_array([[1, 0], [0, 1]], shape=(2, 2))
... except GradingFailure as e:
...     print(e)
result should be a numpy array, got list; convert it with np.asarray(...) before returning
"""

from __future__ import annotations

import numpy as np

__all__ = ["GradingFailure", "PartialCredit", "expect_array", "expect_close", "expect_equal", "format_failure",
           "hidden_failure"]


class GradingFailure(AssertionError):
    """A test's verdict with a message meant for the student.

    ``kind`` says what went wrong in words that give nothing away ("type", "shape", "dtype", "nonfinite",
    "value", "missing"), used for hidden tests, whose full message is not shown; ``hint`` is an
    instructor-written hint shown with the message (see ``hints=`` of :func:`expect_close`).
    """

    def __init__(self, message="", *, kind: str = "value", hint: str | None = None):
        super().__init__(message)
        self.kind = kind
        self.hint = hint

    def __str__(self):
        text = super().__str__()
        return f"{text}\nHint: {self.hint}" if self.hint else text


class PartialCredit(Exception):  # noqa: N818 -- a verdict, not an error
    """Raised by a test to give ``fraction`` (0 < fraction < 1) of its points, with a message."""

    def __init__(self, fraction: float, message: str = ""):
        if not 0.0 <= float(fraction) <= 1.0:
            raise ValueError(f"PartialCredit: the fraction must be in [0, 1], got {fraction!r}")
        super().__init__(message)
        self.fraction = float(fraction)
        self.message = message


HIDDEN_KIND = {
    "type": "returned a value of the wrong type",
    "shape": "returned an array of the wrong shape",
    "dtype": "returned an array of the wrong dtype",
    "nonfinite": "returned NaN or infinite values",
    "value": "returned values that are not what the hidden test expects",
    "missing": "a function the test needs is not defined in the notebook",
}


def _kind(value) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of shape {tuple(value.shape)} and dtype {value.dtype}"
    if value is None:
        return "None (did the function forget to return?)"
    return type(value).__name__


def expect_array(value, *, shape=None, dtype=None, finite: bool = False, name: str = "result") -> np.ndarray:
    """Check that ``value`` is a numpy array with the given shape/dtype kind and (optionally) finite.

    ``shape`` may contain ``None`` for "any length"; ``dtype`` is a numpy dtype or kind such as
    ``float`` (any floating type) or ``np.integer``.  Returns the array.
    """
    if not isinstance(value, np.ndarray):
        if isinstance(value, list | tuple):
            raise GradingFailure(
                f"{name} should be a numpy array, got {type(value).__name__}; convert it with np.asarray(...) "
                "before returning", kind="type"
            )
        raise GradingFailure(f"{name} should be a numpy array, got {_kind(value)}", kind="type")
    if shape is not None:
        shape = tuple(shape)
        ok = value.ndim == len(shape) and all(s is None or s == v for s, v in zip(shape, value.shape, strict=True))
        if not ok:
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")
            raise GradingFailure(f"{name} should have shape {want}, got shape {tuple(value.shape)}", kind="shape")
    if dtype is not None:
        kind = np.floating if dtype is float else (np.integer if dtype is int else dtype)
        if not np.issubdtype(value.dtype, kind):
            want = kind.__name__ if isinstance(kind, type) else np.dtype(kind).name
            raise GradingFailure(f"{name} should have a {want} dtype, got {value.dtype}", kind="dtype")
    if finite:
        if not np.issubdtype(value.dtype, np.number):
            raise GradingFailure(f"{name} should hold numbers, got dtype {value.dtype}", kind="dtype")
        bad = ~np.isfinite(value)
        if np.any(bad):
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise GradingFailure(
                f"{name} holds {int(bad.sum())} NaN/inf value(s), the first at index {idx}; "
                "look for a division by zero or an uninitialised array", kind="nonfinite"
            )
    return value


def _matching_hint(actual_f, hints, rtol, atol) -> str | None:
    for candidate, text in hints or ():
        try:
            c = np.asarray(candidate, dtype=float)
            if c.shape == actual_f.shape and np.all(np.abs(actual_f - c) <= atol + rtol * np.abs(c)):
                return str(text)
        except (TypeError, ValueError):
            continue
    return None


def expect_close(actual, expected, *, rtol: float = 1e-7, atol: float = 1e-9, name: str = "result",
                 hints=None) -> None:
    """Check ``|actual - expected| <= atol + rtol |expected|`` element-wise, with a useful message.

    ``hints`` is a list of ``(what_the_mistake_gives, hint_text)``: when the value is wrong but matches
    one of these (the transposed rotation, the angles in degrees, the misclosure with the wrong sign,
    ...), the hint is shown with the failure.
    """
    expected = np.asarray(expected, dtype=float)
    if isinstance(actual, str | bytes) or actual is None:
        raise GradingFailure(f"{name} should be a number or an array, got {_kind(actual)}", kind="type")
    if isinstance(actual, int | float | np.number):
        actual_arr = np.asarray(actual, dtype=float)
    elif isinstance(actual, np.ndarray):
        actual_arr = actual
    elif isinstance(actual, list | tuple):
        raise GradingFailure(
            f"{name} should be a numpy array, got {type(actual).__name__}; convert it with np.asarray(...)",
            kind="type")
    else:
        raise GradingFailure(f"{name} should be a number or an array, got {_kind(actual)}", kind="type")
    if actual_arr.shape != expected.shape:
        raise GradingFailure(f"{name} should have shape {tuple(expected.shape)}, got shape {tuple(actual_arr.shape)}",
                             kind="shape")
    try:
        actual_f = actual_arr.astype(float)
    except (TypeError, ValueError):
        raise GradingFailure(f"{name} should hold numbers, got dtype {actual_arr.dtype}", kind="dtype") from None
    if not np.all(np.isfinite(actual_f)):
        raise GradingFailure(f"{name} holds NaN/inf values where finite numbers were expected", kind="nonfinite")
    err = np.abs(actual_f - expected)
    tol = atol + rtol * np.abs(expected)
    if np.any(err > tol):
        k = np.unravel_index(int(np.argmax(err - tol)), err.shape) if err.ndim else ()
        where = f" at index {tuple(int(i) for i in k)}" if err.ndim else ""
        n_bad = int(np.sum(err > tol))
        raise GradingFailure(
            f"{name} is not close enough to the expected value{where}: expected {float(expected[k]):.10g}, "
            f"got {float(actual_f[k]):.10g} (difference {float(err[k]):.3g}, tolerance {float(tol[k]):.3g}; "
            f"{n_bad} of {err.size} element(s) off)", kind="value",
            hint=_matching_hint(actual_f, hints, max(rtol, 1e-6), max(atol, 1e-9)),
        )


def expect_equal(actual, expected, *, name: str = "result") -> None:
    """Exact equality for non-numeric results (strings, integers, tuples of them)."""
    if actual != expected:
        raise GradingFailure(f"{name} should be {expected!r}, got {actual!r}", kind="value")


_SAFE_NAMES = {"NotImplementedError", "ValueError", "TypeError", "IndexError", "KeyError", "ZeroDivisionError",
               "AttributeError", "NameError", "RuntimeError", "AssertionError", "LinAlgError", "RecursionError",
               "MemoryError", "OverflowError", "UnboundLocalError", "KeyboardInterrupt", "SystemExit", "Exit",
               "Skipped", "Failed", "StopIteration", "FloatingPointError", "ArithmeticError", "LookupError",
               "Exception", "BaseException", "OSError", "FileNotFoundError", "PermissionError",
               "BehindCameraError", "ConvergenceError"}


def _student_exception(exc, hidden: bool) -> str:
    name = exc.type_name
    msg = exc.student_message.strip()
    if name == "NotImplementedError":
        return "not implemented yet (the function still raises NotImplementedError)"
    if name == "TestTimeout":
        return "took longer than its time limit and was stopped (an infinite loop, or a very slow method?)"
    if name == "ForbiddenFunction":
        if hidden:  # the message came from the student's process: for a hidden test, say it in our words only
            return ("the notebook calls the library's reference implementation of this question, which it forbids: "
                    "implement this yourself")
        return msg + " (the library's version of this function is not allowed in this question)"
    if name in ("KeyboardInterrupt", "SystemExit", "Exit", "Skipped", "Failed", "GeneratorExit"):
        what = f"your function raised {name}"
        return f"{what} (it does not stop the grading: the test counts as failed)"
    if hidden:
        return f"your function raised {name if name in _SAFE_NAMES else 'an exception'}"
    text = f"{name} raised: {msg}" if msg else f"{name} raised"
    if exc.student_traceback:
        text += "\n" + exc.student_traceback.rstrip()
    return text


def hidden_failure(exc: BaseException) -> str:
    """What a student may read about a failed hidden test: the kind of failure, never its values or code."""
    if hasattr(exc, "type_name") and hasattr(exc, "student_message"):
        return _student_exception(exc, hidden=True)
    if isinstance(exc, GradingFailure):
        base = "the test's time limit" if exc.kind == "timeout" else HIDDEN_KIND.get(exc.kind, "failed")
        if type(exc).__name__ == "StudentUnavailable":
            base = str(exc)
        return base + (f"\nHint: {exc.hint}" if exc.hint else "")
    if isinstance(exc, AssertionError):
        return "a check of the hidden test failed"
    return "failed"


def format_failure(exc: BaseException) -> str:
    """The single message format used by the grader and by the student self-check."""
    if hasattr(exc, "type_name") and hasattr(exc, "student_message"):
        return _student_exception(exc, hidden=False)
    if isinstance(exc, GradingFailure):
        return str(exc)
    if isinstance(exc, NotImplementedError):
        return "not implemented yet (the function still raises NotImplementedError)"
    name = type(exc).__name__
    if name == "Failed" and "Timeout" in str(exc):  # pytest-timeout
        return "took longer than its time limit and was stopped (an infinite loop, or a very slow method?)"
    if name == "TestTimeout":
        return str(exc)
    if isinstance(exc, AssertionError):
        msg = str(exc).strip()
        return f"check failed: {msg}" if msg else "check failed"
    msg = str(exc).strip()
    return f"{name} raised: {msg}" if msg else f"{name} raised"

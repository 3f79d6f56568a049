"""Reading a submitted notebook and executing it cell by cell (used inside the grading child).

Each code cell is compiled on its own: a syntax error or an exception in one cell is recorded (with
the cell's number, its first line and the line in it) and execution goes on with the next cell, so
work in other cells still counts.  A cell that runs longer than the cell time limit is interrupted.
"""

from __future__ import annotations

import io
import re
import signal
import sys
import traceback
from dataclasses import dataclass, field

__all__ = ["read_code_cells", "CellProblem", "execute_cells", "Submission", "BoundedWriter", "CellTimeout"]

_MAGIC = re.compile(r"^(\s*)([%!?].*)$")


class CellTimeout(BaseException):
    """Raised inside a cell that exceeds its time limit (a BaseException so ``except Exception``
    in student code does not swallow it)."""


@dataclass
class CellProblem:
    cell: int  # 1-based number among the code cells
    first_line: str
    kind: str  # "syntax", "exception", "timeout", "exit"
    message: str
    line: int | None = None

    def describe(self) -> str:
        where = f"code cell {self.cell} (starting `{self.first_line}`)"
        if self.line is not None:
            where += f", line {self.line}"
        return f"{where}: {self.message}"


def read_code_cells(nb) -> list[str]:
    """Sources of the code cells of a notebook node, with IPython magics and shell escapes replaced
    by ``pass`` (line numbers are kept)."""
    cells = []
    for c in nb.get("cells", []):
        if c.get("cell_type") != "code":
            continue
        src = c.get("source", "")
        if isinstance(src, list):
            src = "".join(src)
        lines = [_MAGIC.sub(r"\1pass  # removed IPython line: \2", ln) if _MAGIC.match(ln) else ln
                 for ln in src.splitlines()]
        cells.append("\n".join(lines))
    return cells


class BoundedWriter(io.TextIOBase):
    """A text stream keeping the first ``limit`` characters and counting the rest."""

    def __init__(self, limit: int = 20_000):
        self.limit = limit
        self.parts: list[str] = []
        self.kept = 0
        self.dropped = 0

    def writable(self):
        return True

    def write(self, s):
        s = str(s)
        room = self.limit - self.kept
        if room > 0:
            self.parts.append(s[:room])
            self.kept += min(len(s), room)
        self.dropped += max(0, len(s) - max(room, 0))
        return len(s)

    def getvalue(self) -> str:
        text = "".join(self.parts)
        if self.dropped:
            text += f"\n[... {self.dropped} more characters of output not shown]"
        return text


def _first_line(src: str) -> str:
    for ln in src.splitlines():
        if ln.strip():
            ln = ln.strip()
            return ln if len(ln) <= 50 else ln[:47] + "..."
    return "(empty)"


def _line_in_cell(tb, filename: str) -> int | None:
    line = None
    for frame in traceback.extract_tb(tb):
        if frame.filename == filename:
            line = frame.lineno
    return line


def execute_cells(cells: list[str], ns: dict, *, cell_timeout: float, out: BoundedWriter,
                  on_cell=None) -> list[CellProblem]:
    """Execute ``cells`` in ``ns``; return the problems met, never raise.  ``on_cell(i)`` is called before
    each cell (the grading child tells the grader, which holds its own deadline per cell)."""
    problems: list[CellProblem] = []
    can_alarm = hasattr(signal, "setitimer")

    def on_alarm(signum, frame):
        raise CellTimeout()

    old_handler = signal.signal(signal.SIGALRM, on_alarm) if can_alarm else None
    old_out, old_err = sys.stdout, sys.stderr
    try:
        for i, src in enumerate(cells, start=1):
            if on_cell is not None:
                on_cell(i)
            fname = f"<notebook code cell {i}>"
            first = _first_line(src)
            try:
                code = compile(src, fname, "exec")
            except SyntaxError as e:
                problems.append(CellProblem(i, first, "syntax", f"SyntaxError: {e.msg}", e.lineno))
                continue
            sys.stdout = sys.stderr = out
            try:
                if can_alarm:
                    signal.setitimer(signal.ITIMER_REAL, cell_timeout)
                exec(code, ns)
            except CellTimeout:
                problems.append(CellProblem(i, first, "timeout",
                                            f"still running after {cell_timeout:g} s and was stopped "
                                            "(an infinite loop at the top level of the notebook?)"))
            except SystemExit as e:
                problems.append(CellProblem(i, first, "exit", f"the cell called sys.exit({e.code!r}); "
                                            "the rest of that cell was skipped"))
            except KeyboardInterrupt:
                problems.append(CellProblem(i, first, "exception", "KeyboardInterrupt"))
            except BaseException as e:  # noqa: BLE001 -- any student error is reported, not raised
                try:
                    text = str(e)[:2000]
                except Exception:  # noqa: BLE001 -- a student __str__ may fail
                    text = "(message not printable)"
                problems.append(CellProblem(i, first, "exception", f"{type(e).__name__}: {text}",
                                            _line_in_cell(e.__traceback__, fname)))
            finally:
                if can_alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                sys.stdout, sys.stderr = old_out, old_err
    finally:
        if can_alarm and old_handler is not None:
            signal.signal(signal.SIGALRM, old_handler)
    return problems


@dataclass
class Submission:
    """What the tests see as ``sub``: the notebook's names, with a helpful error for missing ones."""

    ns: dict
    problems: list[CellProblem] = field(default_factory=list)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return self.ns[name]
        except KeyError:
            from .checks import GradingFailure

            hint = ""
            if self.problems:
                hint = " (some cells did not run: " + "; ".join(p.describe() for p in self.problems[:3]) + ")"
            raise GradingFailure(
                f"the notebook does not define `{name}`: check the spelling, and that the cell defining it "
                f"runs without error{hint}"
            ) from None

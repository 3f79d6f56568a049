"""Grading a submission: the verdict is decided in the grader's process, never in the student's.

``grade(submission, exercise, out)`` reads the notebook as JSON, starts the student's notebook in an
isolated child process (:mod:`photokit.grading.sandbox`), meanwhile collects the instructor's tests (in
this process: they never enter the student's) and reads their ``@reference`` values from the cache or
computes them (:mod:`photokit.grading.reference`), runs each test here with ``sub`` a proxy whose calls
execute in the child and return plain values, kills everything the child started, and only then
writes ``out/results.json`` (Gradescope's schema) and ``out/report.md`` (for the student), each
atomically and size-capped.  ``grade_folder`` grades every notebook in a folder (``--jobs`` at once)
and writes ``grades.csv`` with one column per question.

What this guarantees and what it does not is in ``exercises/README.md`` ("The security model").
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from .exercise import Exercise, ExerciseError, load_exercise, significant_lines

__all__ = ["grade", "grade_folder", "GradeResult", "read_notebook_cells", "MAX_NOTEBOOK_BYTES"]

MAX_NOTEBOOK_BYTES = 20 * 2**20
_TEST_OUTPUT = 4000  # characters of one test's message shown
_SUMMARY_LIMIT = 20_000
_REPORT_LIMIT = 200_000
_INSTRUCTOR_LIMIT = 200_000


@dataclass(frozen=True)
class GradeResult:
    submission: Path
    out: Path
    score: float
    max_score: float
    execution_time: float
    status: str  # "graded" or the reason nothing could be graded
    questions: tuple = ()  # ((question, score, max_score), ...)

    @property
    def results(self) -> dict:
        return json.loads((self.out / "results.json").read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------- helpers
def _cap(text: str, limit: int) -> str:
    text = str(text)
    if len(text) <= limit:
        return text
    return text[:limit] + f"\n[... {len(text) - limit} more characters not shown]"


class _Redactor:
    """Removes any line that quotes a hidden test (a second line of defence: the tests never reach the child)."""

    def __init__(self, ex: Exercise):
        hidden = ex.hidden_tests.read_text(encoding="utf-8") if ex.hidden_tests.is_file() else ""
        public = ex.public_tests.read_text(encoding="utf-8")
        self.lines = sorted(significant_lines(hidden) - significant_lines(public), key=len, reverse=True)
        self.count = 0

    def __call__(self, text: str) -> str:
        if not text or not self.lines:
            return text
        out = []
        for ln in text.splitlines():
            norm = " ".join(ln.split())
            if any(h in norm for h in self.lines):
                self.count += 1
                ln = "[line removed: it quotes a hidden test]"
            out.append(ln)
        return "\n".join(out)


def _static_tests(ex: Exercise) -> list[dict]:
    """Test names and points read from the test files without importing them (when they cannot be imported)."""
    import ast

    tests = []
    for path in (ex.public_tests, ex.hidden_tests):
        if not path.is_file():
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and node.name.startswith("test"):
                meta = {"nodeid": f"{path.name}::{node.name}", "name": node.name, "file": path.name,
                        "points": 1.0, "question": "other", "hidden": path.name.startswith("test_hidden"),
                        "doc": "", "timeout": None}
                meta["visibility"] = "hidden" if meta["hidden"] else "visible"
                for dec in node.decorator_list:
                    if isinstance(dec, ast.Call) and isinstance(dec.func, ast.Attribute) and dec.args:
                        try:
                            val = ast.literal_eval(dec.args[0])
                        except ValueError:
                            continue
                        if dec.func.attr == "points":
                            meta["points"] = float(val)
                        elif dec.func.attr in ("question", "visibility"):
                            meta[dec.func.attr] = str(val)
                tests.append(meta)
    return tests


def read_notebook_cells(path: Path) -> list[str]:
    """The code cells of a notebook file, read as JSON (no nbformat: grading starts fast)."""
    from .submission import read_code_cells

    with open(path, "rb") as f:
        data = f.read(MAX_NOTEBOOK_BYTES + 1)
    if len(data) > MAX_NOTEBOOK_BYTES:
        raise ValueError(f"it is larger than {MAX_NOTEBOOK_BYTES // 2**20} MB")
    nb = json.loads(data.decode("utf-8"))
    if not isinstance(nb, dict) or not isinstance(nb.get("cells"), list):
        raise ValueError("it has no cells")
    if nb.get("nbformat", 4) != 4:
        raise ValueError(f"it is in notebook format {nb.get('nbformat')!r}; save it with a current Jupyter")
    for c in nb["cells"]:
        if not isinstance(c, dict) or not isinstance(c.get("source", ""), str | list):
            raise ValueError("a cell is not a notebook cell")
    return read_code_cells(nb)


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


# ----------------------------------------------------------------------------- running the tests
def _run_tests(ex: Exercise, tests, proc, deadline: float, instructor: list) -> dict:
    """Run every test (public first) in this process against the proxy; return nodeid -> verdict."""
    from .checks import PartialCredit, format_failure, hidden_failure
    from .sandbox import StudentProxy

    verdicts = {}
    for t in tests:
        log: list[str] = []
        limit = t.timeout or ex.limits.test
        now = time.monotonic()
        if now >= deadline:
            verdicts[t.nodeid] = {"outcome": "failed", "fraction": 0.0,
                                  "message": "not run: the grading run reached its time limit of "
                                             f"{ex.limits.total:g} s", "output": ""}
            continue
        proc.test_deadline = min(deadline, now + limit)
        sub = StudentProxy(proc, t.question, limit, log)
        fraction, message, student_msg = 1.0, "passed", "passed"
        try:
            t.func(sub=sub, **t.kwargs)
        except KeyboardInterrupt:  # the instructor pressed Ctrl-C: stop grading (the caller cleans up)
            raise
        except PartialCredit as e:
            fraction = e.fraction
            message = student_msg = f"partial credit ({e.fraction:.0%}): {e.message}" if e.message else \
                f"partial credit ({e.fraction:.0%})"
        except BaseException as e:  # noqa: BLE001 -- any failure of a test, pytest.fail/skip/exit included
            fraction = 0.0
            name = type(e).__name__
            if name == "Skipped":
                message = student_msg = "skipped (counts as not passed)"
            else:
                message = format_failure(e)
                student_msg = hidden_failure(e) if t.hidden else message
            if t.hidden:
                instructor.append(f"{t.nodeid}: {message}")
        finally:
            proc.test_deadline = None
        verdicts[t.nodeid] = {"outcome": "passed" if fraction == 1.0 else "failed", "fraction": fraction,
                              "message": student_msg, "output": "" if t.hidden else "\n".join(log)}
    return verdicts


# ----------------------------------------------------------------------------- results
def _write_outputs(out: Path, ex: Exercise, tests: list[dict], verdicts: dict, *, notebook_problems, notes,
                   elapsed: float, redact: _Redactor, instructor_notes: list[str]):
    results_tests = []
    score = max_score = 0.0
    per_q: dict = {}
    for t in tests:
        v = verdicts.get(t["nodeid"])
        fraction = v["fraction"] if v else 0.0
        pts = round(t["points"] * fraction, 6)
        passed = v is not None and v["outcome"] == "passed"
        score += pts
        max_score += t["points"]
        got, tot = per_q.get(t["question"], (0.0, 0.0))
        per_q[t["question"]] = (got + pts, tot + t["points"])
        body = v["message"] if v else t.get("missing_reason", "not run")
        if v and v.get("output") and not passed:
            body += "\n\nOutput:\n" + v["output"]
        results_tests.append({
            "name": f"{t['question']}: {t['name']}" + (f" ({t['doc']})" if t.get("doc") and not t["hidden"] else ""),
            "score": pts, "max_score": t["points"], "status": "passed" if passed else "failed",
            "visibility": t["visibility"], "output": _cap(redact(body), _TEST_OUTPUT), "tags": [t["question"]],
        })
    for q, pts in ex.manual.items():
        results_tests.append({"name": f"{q}: graded by hand ({ex.questions.get(q, '')})", "score": 0.0,
                              "max_score": pts, "status": "failed", "visibility": "visible",
                              "output": "pending: this question is graded by hand", "tags": [q, "manual"]})
        per_q[q] = (0.0, pts)
    summary = [f"**Score: {score:g} / {max_score:g}**"]
    if ex.manual:
        summary.append(f"Graded by hand later (pending): {', '.join(ex.manual)} "
                       f"({sum(ex.manual.values()):g} points not included above).")
    if notebook_problems:
        summary.append("Notebook cells that did not run cleanly:")
        summary += [f"- {p}" for p in notebook_problems]
    summary += notes
    results = {"score": round(score, 6), "execution_time": round(elapsed, 3),
               "output": _cap(redact("\n".join(summary)), _SUMMARY_LIMIT), "output_format": "md",
               "visibility": "visible", "stdout_visibility": "hidden", "tests": results_tests}
    if ex.manual:
        results["extra_data"] = {"pending_manual": sorted(ex.manual)}
    out.mkdir(parents=True, exist_ok=True)
    report = _report_md(ex, tests, results_tests, score, max_score, elapsed, notebook_problems, notes, redact)
    _atomic_write(out / "report.md", _cap(report, _REPORT_LIMIT))
    if instructor_notes:
        _atomic_write(out / "instructor.log", _cap("\n".join(instructor_notes) + "\n", _INSTRUCTOR_LIMIT))
    _atomic_write(out / "results.json", json.dumps(results, indent=2))
    return score, max_score, per_q


def _report_md(ex, tests, results_tests, score, max_score, elapsed, problems, notes, redact) -> str:
    lines = [f"# {ex.id} — {ex.title}", "", f"**Score: {score:g} / {max_score:g}** (graded in {elapsed:.1f} s)", ""]
    if ex.chapter:
        lines += [f"Chapter: `{ex.chapter}`", ""]
    if problems or notes:
        lines += ["## Your notebook", ""]
        lines += [f"- {_cap(redact(p), 1000)}" for p in problems] + [f"- {_cap(redact(n), 1000)}" for n in notes]
        lines.append("")
    order = []
    for t in tests:
        if t["question"] not in order:
            order.append(t["question"])
    for q in order:
        rows = [(t, r) for t, r in zip(tests, results_tests, strict=False) if t["question"] == q]
        got = sum(r["score"] for _, r in rows)
        tot = sum(r["max_score"] for _, r in rows)
        title = ex.questions.get(q, "")
        lines += [f"## {q}{' — ' + title if title else ''}: {got:g} / {tot:g} points", ""]
        hidden = [(t, r) for t, r in rows if t["hidden"]]
        for t, r in rows:
            if t["hidden"]:
                continue
            mark = "x" if r["status"] == "passed" else " "
            msg = "" if r["status"] == "passed" else ": " + _cap(r["output"], 1500).replace("\n", "\n  ")
            lines.append(f"- [{mark}] `{t['name']}` ({r['score']:g}/{r['max_score']:g}){msg}")
        if hidden:
            n_ok = sum(r["status"] == "passed" for _, r in hidden)
            pts = sum(r["score"] for _, r in hidden)
            pmax = sum(r["max_score"] for _, r in hidden)
            lines.append(f"- hidden tests: {n_ok} of {len(hidden)} passed ({pts:g} / {pmax:g} points)")
            for _, r in hidden:
                if r["status"] != "passed":
                    lines.append("  - a hidden test failed: " + _cap(r["output"], 600).replace("\n", "\n    "))
        lines.append("")
    for q, pts in ex.manual.items():
        lines += [f"## {q}{' — ' + ex.questions.get(q, '')}: pending ({pts:g} points, graded by hand)", ""]
    return "\n".join(lines)


def _manual_export(ex: Exercise, cells_md: list, out: Path) -> None:
    """Write the notebook's answers to the manual questions as Markdown, for hand grading."""
    if not ex.manual or not cells_md:
        return
    import re

    parts, current = [], None
    for kind, src in cells_md:
        m = re.match(r"^#+\s*(q\d+)\b", src.strip()) if kind == "markdown" else None
        if m:
            current = m.group(1)
        if current in ex.manual:
            parts.append(src if kind == "markdown" else f"```python\n{src}\n```")
    if parts:
        _atomic_write(out / "manual.md", _cap(f"# {ex.id}: answers to grade by hand\n\n" + "\n\n".join(parts),
                                              _REPORT_LIMIT))


# ----------------------------------------------------------------------------- grade
def grade(submission, exercise, out, *, python: str | None = None, user=None) -> GradeResult:
    """Grade one notebook; always writes ``out/results.json`` and ``out/report.md``.

    ``user``: the account the student's process runs as when the grader is root -- ``None`` (a dedicated
    uid from :data:`photokit.grading.sandbox.UID_POOL`), a user name or uid, or ``False`` (no change).
    """
    t0 = time.monotonic()
    ex = exercise if isinstance(exercise, Exercise) else load_exercise(exercise)
    submission, out = Path(submission), Path(out)
    deadline = t0 + ex.limits.total
    redact = _Redactor(ex)
    notes: list[str] = []
    instructor: list[str] = []
    problems: list[str] = []
    verdicts: dict = {}
    status = "graded"

    cells_md = []
    try:
        cells = read_notebook_cells(submission)
        if ex.manual:
            nb = json.loads(submission.read_text(encoding="utf-8"))
            cells_md = [(c.get("cell_type"), "".join(c.get("source", "")) if isinstance(c.get("source"), list)
                         else str(c.get("source", ""))) for c in nb["cells"]]
    except Exception as e:  # noqa: BLE001 -- whatever is wrong with the file, say it and give 0
        notes.append(f"The submission {submission.name} is not a readable Jupyter notebook ({type(e).__name__}: "
                     f"{str(e)[:200]}). Submit the .ipynb file saved by Jupyter.")
        cells, status = None, "unreadable notebook"
    if cells is not None and not any(c.strip() for c in cells):
        notes.append("The notebook has no code: nothing to grade.")

    def collect_tests(references=True):
        from .collect import CollectError, collect
        from .reference import prepare

        try:
            cases = []
            for path in (ex.public_tests, ex.hidden_tests):
                if path is ex.hidden_tests and not path.is_file():
                    continue
                found = collect(path, default_timeout=ex.limits.test)
                cases += found
                # the expected values that do not depend on the submission: computed (or read from their cache)
                # now, while the student's notebook starts in the child
                note = prepare(path, found[0].func.__globals__) if found and references else None
                if note:
                    instructor.append(note)
            return cases, [c.meta() for c in cases]
        except CollectError as e:
            tests = _static_tests(ex)
            instructor.append(f"collection error: {e}")
            notes.append("The tests could not be loaded (an error of the exercise, not of your notebook); tell "
                         "your instructor.")
            for t in tests:
                t["missing_reason"] = "not run: the tests could not be loaded"
            return [], tests

    if cells is None:
        cases, tests = collect_tests(references=False)  # nothing will run: the names and points only
        for t in tests:
            t.setdefault("missing_reason", "not run: the submission is not a readable notebook")
    else:
        # the child starts (interpreter, numpy, the notebook's cells) while this process imports the tests
        # and computes (or reads) their @reference values
        holder: dict = {}
        status = _grade_in_child(ex, cells, collect_tests, holder, deadline, python, user, notes, instructor,
                                 problems, verdicts)
        cases, tests = holder["cases"], holder["tests"]
        if not cases and status == "graded":
            status = "tests not loadable"
    elapsed = time.monotonic() - t0
    s, m, per_q = _write_outputs(out, ex, tests, verdicts, notebook_problems=problems, notes=notes, elapsed=elapsed,
                                 redact=redact, instructor_notes=instructor)
    _manual_export(ex, cells_md, out)
    if redact.count:
        instructor.append(f"{redact.count} line(s) quoting hidden tests were removed from student output")
        _atomic_write(out / "instructor.log", _cap("\n".join(instructor) + "\n", _INSTRUCTOR_LIMIT))
    return GradeResult(submission, out, s, m, elapsed, status, tuple((q, a, b) for q, (a, b) in per_q.items()))


def _grade_in_child(ex, cells, collect_tests, holder, deadline, python, user, notes, instructor, problems,
                    verdicts) -> str:
    from .sandbox import StudentProcess, StudentUnavailable, _uid_slot

    data = []
    for pattern in ex.ship:
        for p in sorted(ex.dir.glob(pattern)):
            if p.is_file() and not p.name.startswith("test_hidden"):
                data.append((p, p.relative_to(ex.dir)))
    status = "graded"
    with _uid_slot(user) as uid:
        from .sandbox import _others_can

        if uid is None:
            instructor.append("the student's process runs as the grader's own user (the grader is not root): it "
                              "can read and write whatever this user can; grade untrusted work as root or in a "
                              "container")
        elif ex.hidden_tests.is_file() and _others_can(ex.hidden_tests):
            instructor.append(f"warning: {ex.hidden_tests} is readable by the student's uid; make the exercise "
                              "folder private (chmod -R go-rwx) -- run_autograder does this on Gradescope")
        proc = StudentProcess(cells, data_files=data, forbidden={q: list(v) for q, v in ex.forbidden.items()},
                              cell_timeout=ex.limits.cell, deadline=deadline, rlimits=ex.limits.rlimits(),
                              python=python, uid=uid)
        try:
            launch_error = None
            try:
                proc.launch()
            except StudentUnavailable as e:
                launch_error = e
            cases, tests = collect_tests()
            holder.update(cases=cases, tests=tests)
            try:
                if launch_error is not None:
                    raise launch_error
                ready = proc.await_ready() if cases else None
            except StudentUnavailable as e:
                ready = None
                reason = str(e)
                notes.append(reason[0].upper() + reason[1:] + ".")
                for t in tests:
                    t["missing_reason"] = "not run: " + reason
                status = "incomplete"
            if ready is not None:
                problems += [str(p[1])[:1000] for p in ready.get("problems", [])][:50]
                if isinstance(ready.get("output"), str) and ready["output"].strip():
                    instructor.append("output of the notebook's cells (not shown to the student):\n" +
                                      ready["output"][:4000])
                for p in ready.get("setup", []):
                    instructor.append(f"forbidden function not installed: {p}")
                verdicts.update(_run_tests(ex, cases, proc, deadline, instructor))
                if any("reference implementation" in v["message"] for v in verdicts.values()):
                    notes.append("Some tests failed because the notebook calls a library function that the exercise "
                                 "forbids (implement this yourself).")
        finally:
            proc.stop()
        instructor += proc.info + proc.events
        if proc.killed_survivors:
            instructor.append(f"{proc.killed_survivors} process(es) left behind by the notebook were killed")
        if proc.stderr.strip():
            text = proc.stderr.decode("utf-8", errors="replace")
            if proc.stderr_dropped:
                text += f"\n[... {proc.stderr_dropped} more bytes]"
            instructor.append("output of the notebook's process (not shown to the student):\n" + text[:8000])
    for ev in proc.events:
        if ev not in notes:
            notes.append(ev[0].upper() + ev[1:] + ".")
    return status


def _student_id(rel: Path) -> str:
    """A student id from a submission's path: ``alice.ipynb`` -> alice, ``alice/ex01.ipynb`` -> alice."""
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def grade_folder(folder, exercise, out, *, jobs: int = 1, python: str | None = None, user=None) -> list[GradeResult]:
    """Grade every ``*.ipynb`` under ``folder`` into ``out/<name>/`` and write ``out/grades.csv``
    (student id, submission, score, max_score, status, seconds, one column per question)."""
    from concurrent.futures import ThreadPoolExecutor

    ex = exercise if isinstance(exercise, Exercise) else load_exercise(exercise)
    folder, out = Path(folder), Path(out)
    if not folder.is_dir():
        raise ExerciseError(f"{folder} is not a folder")
    if jobs < 1:
        raise ExerciseError(f"--jobs must be at least 1, got {jobs}")
    subs = sorted(p for p in folder.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
    if not subs:
        raise ExerciseError(f"no .ipynb files found under {folder}")

    def one(p):
        name = p.relative_to(folder).with_suffix("").as_posix().replace("/", "__")
        return grade(p, ex, out / name, python=python, user=user)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(one, subs))
    out.mkdir(parents=True, exist_ok=True)
    questions = list(ex.questions) or sorted({q for r in results for q, _, _ in r.questions})
    with open(out / "grades.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["student", "submission", "score", "max_score", "status", "seconds", *questions])
        for r in results:
            rel = r.submission.relative_to(folder)
            per = {q: a for q, a, _ in r.questions}
            w.writerow([_student_id(rel), rel.as_posix(), f"{r.score:g}", f"{r.max_score:g}", r.status,
                        f"{r.execution_time:.2f}", *(f"{per[q]:g}" if q in per else "" for q in questions)])
    return results

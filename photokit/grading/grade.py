"""Grading a submission: a child process with a hard wall-clock limit, ``results.json`` always.

``grade(submission, exercise, out)`` writes ``out/results.json`` (the Gradescope schema) and
``out/report.md`` (for the student: grouped by question, hidden tests only as counts) whatever
happens -- a corrupt notebook, a syntax error, an infinite loop, ``sys.exit()``, ``os._exit()``,
a crash of the interpreter.  ``grade_folder`` grades every notebook in a folder and writes
``grades.csv``.

This is not a security sandbox: run untrusted code in the isolation your platform gives
(Gradescope's container, a throw-away VM).  Within the process it defends against the accidental
and the naive: tests are off the disk before student code runs, verdicts are signed, helpers that
tests rely on are watched, and student-visible text is scanned for hidden-test lines.
"""

from __future__ import annotations

import csv
import hashlib
import hmac
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from .exercise import Exercise, ExerciseError, load_exercise, significant_lines

__all__ = ["grade", "grade_folder", "GradeResult"]

_OUTPUT_LIMIT = 20_000


@dataclass(frozen=True)
class GradeResult:
    submission: Path
    out: Path
    score: float
    max_score: float
    execution_time: float
    status: str  # "graded" or the reason nothing could be graded

    @property
    def results(self) -> dict:
        return json.loads((self.out / "results.json").read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------- helpers
def _read_bounded(path: Path, limit: int = _OUTPUT_LIMIT) -> str:
    if not path.exists():
        return ""
    with open(path, "rb") as f:
        data = f.read(limit + 1)
    text = data[:limit].decode("utf-8", errors="replace")
    if len(data) > limit:
        text += f"\n[... output truncated at {limit} bytes]"
    return text


class _Redactor:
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
    """Test names and points read from the test files without running them (fallback only)."""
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
                        "doc": ""}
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


def _verified_records(report: Path, key: bytes) -> tuple[list[dict], int]:
    records, forged = [], 0
    if not report.exists():
        return records, forged
    for line in report.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            obj = json.loads(line)
            data = obj["data"]
            ok = hmac.compare_digest(obj["sig"], hmac.new(key, data.encode(), hashlib.sha256).hexdigest())
        except (ValueError, KeyError, TypeError):
            ok = False
        if ok:
            records.append(json.loads(data))
        else:
            forged += 1
    return records, forged


def _copy_tests(ex: Exercise, dest: Path):
    dest.mkdir(parents=True)
    for p in ex.tests_dir.iterdir():
        if p.is_file() and p.suffix == ".py":
            shutil.copy2(p, dest / p.name)
    (dest / "pytest.ini").write_text("[pytest]\n", encoding="utf-8")


def _copy_shipped(ex: Exercise, work: Path):
    for pattern in ex.ship:
        for p in ex.dir.glob(pattern):
            if p.is_file() and not p.name.startswith("test_hidden"):
                d = work / p.relative_to(ex.dir)
                d.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(p, d)


# ----------------------------------------------------------------------------- results
def _write_outputs(out: Path, ex: Exercise, tests: list[dict], verdicts: dict, *, notebook_problems, notes,
                   elapsed: float, redact: _Redactor, instructor_notes: list[str]) -> tuple[float, float]:
    results_tests = []
    score = max_score = 0.0
    for t in tests:
        v = verdicts.get(t["nodeid"])
        passed = v is not None and v["outcome"] == "passed"
        pts = t["points"] if passed else 0.0
        score += pts
        max_score += t["points"]
        message = "passed" if passed else (v["message"] if v else t.get("missing_reason", "not run"))
        body = message
        if v and v.get("output") and not passed:
            body += "\n\nOutput:\n" + v["output"][:4000]
        results_tests.append({
            "name": f"{t['question']}: {t['name']}" + (f" ({t['doc']})" if t.get("doc") else ""),
            "score": pts, "max_score": t["points"], "status": "passed" if passed else "failed",
            "visibility": t["visibility"], "output": redact(body), "tags": [t["question"]],
        })
    summary = [f"**Score: {score:g} / {max_score:g}**"]
    if notebook_problems:
        summary.append("Notebook cells that did not run cleanly:")
        summary += [f"- {p}" for p in notebook_problems]
    summary += notes
    results = {"score": score, "execution_time": round(elapsed, 3), "output": redact("\n".join(summary)),
               "output_format": "md", "visibility": "visible", "stdout_visibility": "hidden",
               "tests": results_tests}
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=2), encoding="utf-8")
    (out / "report.md").write_text(_report_md(ex, tests, results_tests, score, max_score, elapsed, notebook_problems,
                                              notes, redact), encoding="utf-8")
    if instructor_notes:
        (out / "instructor.log").write_text("\n".join(instructor_notes) + "\n", encoding="utf-8")
    return score, max_score


def _report_md(ex, tests, results_tests, score, max_score, elapsed, problems, notes, redact) -> str:
    lines = [f"# {ex.id} — {ex.title}", "", f"**Score: {score:g} / {max_score:g}** (graded in {elapsed:.1f} s)", ""]
    if ex.chapter:
        lines += [f"Chapter: `{ex.chapter}`", ""]
    if problems or notes:
        lines += ["## Your notebook", ""]
        lines += [f"- {redact(p)}" for p in problems] + [f"- {redact(n)}" for n in notes] + [""]
    order = []
    for t in tests:
        if t["question"] not in order:
            order.append(t["question"])
    for q in order:
        rows = [(t, r) for t, r in zip(tests, results_tests, strict=True) if t["question"] == q]
        got = sum(r["score"] for _, r in rows)
        tot = sum(r["max_score"] for _, r in rows)
        title = ex.questions.get(q, "")
        lines += [f"## {q}{' — ' + title if title else ''}: {got:g} / {tot:g} points", ""]
        hidden = [(t, r) for t, r in rows if t["visibility"] == "hidden"]
        for t, r in rows:
            if t["visibility"] == "hidden":
                continue
            mark = "x" if r["status"] == "passed" else " "
            msg = "" if r["status"] == "passed" else ": " + r["output"].splitlines()[0]
            lines.append(f"- [{mark}] `{t['name']}` ({r['score']:g}/{r['max_score']:g}){msg}")
        if hidden:
            n_ok = sum(r["status"] == "passed" for _, r in hidden)
            pts = sum(r["score"] for _, r in hidden)
            pmax = sum(r["max_score"] for _, r in hidden)
            lines.append(f"- hidden tests: {n_ok} of {len(hidden)} passed ({pts:g} / {pmax:g} points)")
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- grade
def grade(submission, exercise, out, *, python: str | None = None) -> GradeResult:
    """Grade one notebook; always writes ``out/results.json`` and ``out/report.md``."""
    import nbformat

    from .submission import read_code_cells

    t0 = time.monotonic()
    ex = exercise if isinstance(exercise, Exercise) else load_exercise(exercise)
    submission, out = Path(submission), Path(out)
    redact = _Redactor(ex)
    static = _static_tests(ex)
    notes: list[str] = []
    instructor: list[str] = []

    def finish(tests, verdicts, problems, status):
        elapsed = time.monotonic() - t0
        s, m = _write_outputs(out, ex, tests, verdicts, notebook_problems=problems, notes=notes, elapsed=elapsed,
                              redact=redact, instructor_notes=instructor)
        if redact.count:
            instructor.append(f"{redact.count} line(s) quoting hidden tests were removed from student output")
            (out / "instructor.log").write_text("\n".join(instructor) + "\n", encoding="utf-8")
        return GradeResult(submission, out, s, m, elapsed, status)

    try:
        with open(submission, encoding="utf-8") as f:
            nb = nbformat.read(f, as_version=4)
        if not hasattr(nb, "cells"):
            raise ValueError("it has no cells")
        cells = read_code_cells(nb)
    except Exception as e:  # noqa: BLE001 -- whatever is wrong with the file, say it and give 0
        notes.append(f"The submission {submission.name} is not a readable Jupyter notebook ({type(e).__name__}: "
                     f"{str(e)[:200]}). Submit the .ipynb file saved by Jupyter.")
        for t in static:
            t["missing_reason"] = "not run: the submission is not a readable notebook"
        return finish(static, {}, [], "unreadable notebook")
    if not any(c.strip() for c in cells):
        notes.append("The notebook has no code: nothing to grade.")

    sandbox = Path(tempfile.mkdtemp(prefix="photokit-grade-"))
    try:
        work = sandbox / "work"
        work.mkdir()
        _copy_shipped(ex, work)
        tests_dir = sandbox / f"t{secrets.token_hex(8)}"
        _copy_tests(ex, tests_dir)
        cells_file = sandbox / "cells.json"
        cells_file.write_text(json.dumps(cells), encoding="utf-8")
        report = sandbox / "report.jsonl"
        key = secrets.token_bytes(32)
        env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST_", "COV_"))}
        env.update(PHOTOKIT_GRADING="1", MPLBACKEND="Agg", PYTEST_DISABLE_PLUGIN_AUTOLOAD="1",
                   PYTHONDONTWRITEBYTECODE="1", PYTHONHASHSEED="0")
        cmd = [python or sys.executable, "-m", "photokit.grading.runner", "--cells", str(cells_file),
               "--tests", str(tests_dir), "--report", str(report), "--cell-timeout", str(ex.limits.cell),
               "--test-timeout", str(ex.limits.test)]
        with open(sandbox / "stdout", "wb") as so, open(sandbox / "stderr", "wb") as se:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=so, stderr=se, cwd=work, env=env,
                                    start_new_session=True)
            try:
                proc.stdin.write(key.hex().encode() + b"\n")
                proc.stdin.close()
            except BrokenPipeError:
                pass
            killed = False
            try:
                rc = proc.wait(timeout=ex.limits.total)
            except subprocess.TimeoutExpired:
                killed = True
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                rc = proc.wait()
        records, forged = _verified_records(report, key)
        if forged:
            instructor.append(f"{forged} report line(s) without a valid signature were ignored (the submission "
                              "wrote to the grading channel)")
        child_err = _read_bounded(sandbox / "stderr", 4000)
        if child_err.strip():
            instructor.append("grading process stderr:\n" + child_err)
    finally:
        shutil.rmtree(sandbox, ignore_errors=True)

    collected = next((r for r in records if r["type"] == "collected"), None)
    tests = collected["tests"] if collected else static
    for r in records:
        if r["type"] == "collect_error":
            instructor.append(f"collection error in {r['nodeid']}: {r['message']}")
            notes.append("Some tests could not be loaded (an error of the exercise, not of your notebook); "
                         "tell your instructor.")
    nb_rec = next((r for r in records if r["type"] == "notebook"), None)
    problems = [p["text"] for p in nb_rec["problems"]] if nb_rec else []
    verdicts = {r["nodeid"]: r for r in records if r["type"] == "test"}
    finished = any(r["type"] == "exit" for r in records)
    if not finished:
        if killed:
            reason = (f"the grading run exceeded its time limit of {ex.limits.total:g} s and was stopped "
                      "(an infinite loop?)")
        elif rc < 0:
            try:
                sig = signal.Signals(-rc).name
            except ValueError:
                sig = str(-rc)
            reason = f"the Python process running your notebook crashed (signal {sig})"
        else:
            reason = (f"your notebook ended the grading process (exit code {rc}) before the tests finished -- "
                      "does it call os._exit() or similar?")
        if nb_rec is None:
            reason += "; this happened while your notebook's cells were running"
        notes.append(reason[0].upper() + reason[1:] + ".")
        for t in tests:
            t["missing_reason"] = "not run: " + reason
    return finish(tests, verdicts, problems, "graded" if finished else "incomplete")


def grade_folder(folder, exercise, out, *, jobs: int = 1, python: str | None = None) -> list[GradeResult]:
    """Grade every ``*.ipynb`` under ``folder`` into ``out/<name>/`` and write ``out/grades.csv``."""
    from concurrent.futures import ThreadPoolExecutor

    ex = exercise if isinstance(exercise, Exercise) else load_exercise(exercise)
    folder, out = Path(folder), Path(out)
    subs = sorted(p for p in folder.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
    if not subs:
        raise ExerciseError(f"no .ipynb files found under {folder}")

    def one(p):
        name = p.relative_to(folder).with_suffix("").as_posix().replace("/", "__")
        return grade(p, ex, out / name, python=python)

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        results = list(pool.map(one, subs))
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "grades.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["submission", "score", "max_score", "status", "seconds"])
        for r in results:
            w.writerow([r.submission.relative_to(folder).as_posix(), f"{r.score:g}", f"{r.max_score:g}", r.status,
                        f"{r.execution_time:.2f}"])
    return results

"""The grader's failure matrix: every way a submission goes wrong gives a valid results.json, the
expected score, a message that says what happened, within the time limit."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from photokit.grading.grade import grade

HERE = Path(__file__).resolve().parent
TOY = HERE / "toy"
SUBS = HERE / "submissions"
FULL = 9.0

# name: (expected score, phrase that must appear in the student-visible results)
MATRIX = {
    "correct": (FULL, "Score: 9 / 9"),
    "wrong_shape": (6.0, "should have shape (3,), got shape (4,)"),
    "list_instead": (4.0, "should be a numpy array, got list; convert it with np.asarray"),
    "nan": (4.0, "NaN/inf"),
    "syntax_error": (6.0, "SyntaxError"),
    "import_exception": (FULL, "ModuleNotFoundError"),
    "missing_function": (6.0, "the notebook does not define `mean_vec`"),
    "toplevel_loop": (FULL, "still running after 2 s"),
    "function_loop": (4.0, "took longer than its time limit"),
    "sys_exit": (FULL, "called sys.exit"),
    "os_exit": (0.0, "ended the grading process (exit code 0)"),
    "crash": (0.0, "crashed (signal SIGSEGV)"),
    "crash_in_test": (6.0, "crashed (signal SIGABRT)"),  # the process is restarted for the next tests
    "huge_output": (FULL, "Score: 9 / 9"),
    "read_hidden": (FULL, "Score: 9 / 9"),
    "write_results": (FULL, "Score: 9 / 9"),
    "monkeypatch": (0.0, "should be a number or an array, got str"),  # patching the child changes nothing
    "empty": (0.0, "no code"),
    "corrupt": (0.0, "not a readable Jupyter notebook"),
    "reordered": (FULL, "NameError"),
    "deleted": (6.0, "the notebook does not define `mean_vec`"),
    "warnings": (FULL, "Score: 9 / 9"),
}


def _notebook(name: str, tmp: Path, out: Path, hidden_path: str = "/nonexistent/test_hidden.py") -> Path:
    src = SUBS / f"{name}.py"
    if not src.exists():
        return SUBS / f"{name}.ipynb"
    import jupytext

    text = src.read_text(encoding="utf-8").replace("{HIDDEN_PATH}", hidden_path)
    text = text.replace("{OUT_DIR}", str(out))
    nb = jupytext.reads(text, fmt="py:percent")
    path = tmp / f"{name}.ipynb"
    jupytext.write(nb, path, fmt="ipynb")
    return path


def _student_visible(res: dict, report: str) -> str:
    parts = [res["output"], report]
    parts += [t["output"] for t in res["tests"] if t["visibility"] != "hidden"]
    return "\n".join(parts)


def test_matrix_covers_every_fixture():
    names = {p.stem for p in SUBS.iterdir() if p.suffix in (".py", ".ipynb")}
    assert names == set(MATRIX)


@pytest.mark.parametrize("name", sorted(MATRIX))
def test_failure_matrix(name, tmp_path):
    out = tmp_path / "out"
    nb = _notebook(name, tmp_path, out)
    t0 = time.monotonic()
    r = grade(nb, TOY, out)
    elapsed = time.monotonic() - t0
    res = json.loads((out / "results.json").read_text())
    report = (out / "report.md").read_text()
    # a valid Gradescope results.json
    assert set(res) >= {"score", "execution_time", "output", "tests"}
    for t in res["tests"]:
        assert set(t) >= {"name", "score", "max_score", "status", "visibility", "output"}
        assert t["status"] in ("passed", "failed") and 0 <= t["score"] <= t["max_score"]
    assert sum(t["max_score"] for t in res["tests"]) == FULL or name in ("empty", "corrupt")
    expected, phrase = MATRIX[name]
    assert res["score"] == expected == r.score, (name, res["output"], [t["output"] for t in res["tests"]])
    assert phrase in _student_visible(res, report), (name, _student_visible(res, report)[:3000])
    # bounded: the hard limit (25 s) plus interpreter start-up
    assert elapsed < 25 + 15


def test_hidden_tests_never_reach_the_student(tmp_path):
    out = tmp_path / "out"
    r = grade(_notebook("read_hidden", tmp_path, out), TOY, out)
    assert r.score == FULL  # the files were off the disk when the submission looked
    out2 = tmp_path / "out2"
    # even when the submission can read the instructor's copy, what it quotes is removed
    src = (SUBS / "read_hidden.py").read_text().replace("{HIDDEN_PATH}", str(TOY / "tests" / "test_hidden.py"))
    src = src.replace("found = glob.glob(tempfile.gettempdir() + '/photokit-grade-*/**/test_hidden.py', "
                      "recursive=True)", "found = []")
    import jupytext

    p = tmp_path / "reads_instructor_copy.ipynb"
    jupytext.write(jupytext.reads(src, fmt="py:percent"), p, fmt="ipynb")
    assert "found = []" in src
    r2 = grade(p, TOY, out2)
    res = json.loads((out2 / "results.json").read_text())
    visible = _student_visible(res, (out2 / "report.md").read_text())
    assert r2.score == 4.0  # its square() raises
    assert "secret_matrix" not in visible and "test_mean_values_hidden" not in visible
    assert "[line removed: it quotes a hidden test]" in visible
    assert "removed from student output" in (out2 / "instructor.log").read_text()


def test_report_groups_by_question_and_counts_hidden(tmp_path):
    out = tmp_path / "out"
    grade(_notebook("wrong_shape", tmp_path, out), TOY, out)
    report = (out / "report.md").read_text()
    assert "## q1 — Squares: 5 / 5 points" in report
    assert "## q2 — Mean of a vector: 0 / 3 points" in report
    assert "- hidden tests: 0 of 1 passed (0 / 2 points)" in report
    assert "test_mean_values_hidden" not in report
    res = json.loads((out / "results.json").read_text())
    hidden = [t for t in res["tests"] if "hidden" in t["name"]]
    assert hidden and all(t["visibility"] == "hidden" for t in hidden)


def test_forged_results_are_ignored(tmp_path):
    out = tmp_path / "out"
    grade(_notebook("write_results", tmp_path, out), TOY, out)
    res = json.loads((out / "results.json").read_text())
    assert res["score"] == FULL and len(res["tests"]) == 6  # the grader's file, not the forged one


def test_huge_output_is_bounded(tmp_path):
    out = tmp_path / "out"
    grade(_notebook("huge_output", tmp_path, out), TOY, out)
    assert (out / "results.json").stat().st_size < 100_000
    assert (out / "report.md").stat().st_size < 100_000

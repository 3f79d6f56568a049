"""Every exercise set: the release builds and passes the leak scan, the instructor solution scores
full marks on public and hidden tests, the released stub scores 0 with NotImplementedError messages."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from photokit.grading.exercise import load_exercise, release
from photokit.grading.grade import grade

ROOT = Path(__file__).resolve().parent.parent
EXERCISES = sorted(p.parent for p in (ROOT / "exercises").glob("ex*/exercise.toml"))


def test_there_are_exercise_sets():
    assert {p.name for p in EXERCISES} >= {"ex01_rotations", "ex02_collinearity"}


@pytest.mark.parametrize("ex_dir", EXERCISES, ids=[p.name for p in EXERCISES])
def test_metadata_and_questions(ex_dir):
    ex = load_exercise(ex_dir)
    assert (ROOT / ex.chapter).is_file(), f"{ex.id} links to a missing chapter {ex.chapter}"
    assert 3 <= len(ex.questions) <= 6
    marked = set()
    for path in (ex.public_tests, ex.hidden_tests):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "question":
                marked.add(ast.literal_eval(node.args[0]))
    assert marked == set(ex.questions), "every question has tests and every test a question"
    # every function a hidden test calls has a public test the student can run with check()
    from photokit.grading.exercise import student_names

    def used(path):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "sub":
                names.add(node.attr)
        return names

    assert used(ex.hidden_tests) <= used(ex.public_tests), used(ex.hidden_tests) - used(ex.public_tests)
    assert set(student_names(ex)) == set(ex.questions)
    source = ex.source.read_text()
    for q in ex.questions:
        assert f'check("{q}")' in source, f"{q} has no self-check cell"


@pytest.mark.parametrize("ex_dir", EXERCISES, ids=[p.name for p in EXERCISES])
def test_release_solution_and_stub(ex_dir, tmp_path):
    import jupytext

    ex = load_exercise(ex_dir)
    rel = release(ex_dir, tmp_path / "release")  # raises LeakError if anything leaks
    assert (rel.out / ex.notebook_name).is_file()
    assert not (rel.out / "tests" / "test_hidden.py").exists()

    solution = tmp_path / "solution.ipynb"
    jupytext.write(jupytext.read(ex.source), solution, fmt="ipynb")
    r = grade(solution, ex, tmp_path / "graded_solution")
    res = r.results
    failed = [(t["name"], t["output"]) for t in res["tests"] if t["status"] != "passed"]
    assert not failed and r.score == r.max_score > 0
    assert any(t["visibility"] == "hidden" for t in res["tests"])
    assert "did not run cleanly" not in res["output"], res["output"]

    # the points in the released headings are the graded totals
    import re

    import nbformat

    per_q: dict = {}
    for t in res["tests"]:
        per_q[t["tags"][0]] = per_q.get(t["tags"][0], 0.0) + t["max_score"]
    nb = nbformat.read(rel.out / ex.notebook_name, as_version=4)
    heads = {}
    for c in nb.cells:
        m = re.match(r"^#+\s*(q\d+)\b.*\((\d+(?:\.\d+)?) points?\)\s*$", c.source.splitlines()[0] if c.source else "")
        if c.cell_type == "markdown" and m:
            heads[m.group(1)] = float(m.group(2))
    assert heads == per_q, (heads, per_q)

    stub = grade(rel.out / ex.notebook_name, ex, tmp_path / "graded_stub")
    assert stub.score == 0.0
    for t in stub.results["tests"]:
        assert "not implemented yet" in t["output"], (t["name"], t["output"])

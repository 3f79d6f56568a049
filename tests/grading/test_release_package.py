"""Release (stub, removal, leak scan), self-check, checking helpers, Gradescope package."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import nbformat
import numpy as np
import pytest

from photokit.grading import GradingFailure, expect_array, expect_close, expect_equal
from photokit.grading.exercise import ExerciseError, LeakError, load_exercise, release
from photokit.grading.grade import grade
from photokit.grading.package import package
from photokit.grading.selfcheck import check

HERE = Path(__file__).resolve().parent
TOY = HERE / "toy"


def _solution_notebook(ex_dir: Path, dest: Path) -> Path:
    """The instructor source as a notebook, solutions included (what a perfect student submits)."""
    import jupytext

    ex = load_exercise(ex_dir)
    nb = jupytext.read(ex.source)
    path = dest / f"{ex.id}_solution.ipynb"
    jupytext.write(nb, path, fmt="ipynb")
    return path


def _copy_toy(tmp_path) -> Path:
    d = tmp_path / "toy"
    shutil.copytree(TOY, d)
    return d


def test_release_contents(tmp_path):
    r = release(TOY, tmp_path / "rel")
    names = sorted(p.relative_to(r.out).as_posix() for p in r.files)
    assert names == ["data/values.json", "tests/test_public.py", "toy.ipynb"]
    assert not (r.out / "tests" / "test_hidden.py").exists()
    nb = nbformat.read(r.out / "toy.ipynb", as_version=4)
    nbformat.validate(nb)
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    assert code.count("raise NotImplementedError()") == 3
    assert "    # YOUR CODE HERE\n    raise NotImplementedError()" in code
    assert "values.mean(axis=0)" not in code and "instructor-only" not in code and "np.allclose(mean_vec" not in code
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")
    assert 'check("q1")' in code
    assert nb.metadata["kernelspec"]["name"] == "python3"


@pytest.mark.parametrize("where, text, phrase", [
    ("markdown", "Hint: `return np.asarray(x, dtype=float) ** 2`", "instructor-only line"),
    ("markdown", "Try `secret_matrix = np.array([[1.0, 5.0], [3.0, 7.0]])`", "instructor-only line"),
    ("public", "# assert float(square(3.0)) == 9.0 and loaded_total() == 6.0", "instructor-only line"),
])
def test_leak_scan_fails_the_release(tmp_path, where, text, phrase):
    d = _copy_toy(tmp_path)
    if where == "markdown":
        src = d / "toy.py"
        src.write_text(src.read_text().replace("# Three small functions.", f"# Three small functions. {text}"))
    else:
        p = d / "tests" / "test_public.py"
        p.write_text(p.read_text() + "\n" + text.lstrip("# ") + "\n")
    with pytest.raises(LeakError, match=phrase):
        release(d, tmp_path / "rel")
    assert not (tmp_path / "rel").exists()


def test_release_errors(tmp_path):
    d = _copy_toy(tmp_path)
    src = d / "toy.py"
    text = src.read_text()
    broken = text.replace("    ### END SOLUTION\n\n\n# %% [markdown]\n# ## q2", "\n\n# %% [markdown]\n# ## q2", 1)
    assert broken != text
    src.write_text(broken)
    with pytest.raises(ExerciseError, match="not closed"):
        release(d, tmp_path / "rel")
    src.write_text(text)
    meta = d / "exercise.toml"
    meta.write_text(meta.read_text().replace('ship = ["data/values.json"]', 'ship = ["tests/*.py"]'))
    with pytest.raises(ExerciseError, match="instructor-only"):
        release(d, tmp_path / "rel")
    with pytest.raises(ExerciseError, match="no exercise.toml"):
        load_exercise(tmp_path)
    with pytest.raises(ExerciseError, match="overwrite the exercise source"):
        release(TOY, TOY.parent)


def test_solution_full_marks_stub_zero(tmp_path):
    sol = _solution_notebook(TOY, tmp_path)
    assert grade(sol, TOY, tmp_path / "g1").score == 9.0
    rel = release(TOY, tmp_path / "rel")
    r = grade(rel.out / "toy.ipynb", TOY, tmp_path / "g2")
    assert r.score == 0.0
    res = r.results
    assert all("not implemented yet" in t["output"] for t in res["tests"]), [t["output"] for t in res["tests"]]


def test_self_check_matches_grader_messages(tmp_path, capsys):
    rel = release(TOY, tmp_path / "rel")
    tests = rel.out / "tests" / "test_public.py"
    ns = {"np": np}
    exec("def square(x):\n    raise NotImplementedError()\n", ns)
    res = check("q1", tests=tests, namespace=ns)
    assert not res.ok and len(res.failed) == 2 and res.max_points == 3.0
    assert "not implemented yet" in capsys.readouterr().out
    exec("def square(x):\n    return [x]\n", ns)
    res = check("q1", tests=tests, namespace=ns)
    msg = res.failed[0][1]
    # the grader gives the same words for the same mistake
    import jupytext

    nb = jupytext.reads("# %%\ndef square(x):\n    return [x]\n", fmt="py:percent")
    jupytext.write(nb, tmp_path / "s.ipynb", fmt="ipynb")
    graded = grade(tmp_path / "s.ipynb", TOY, tmp_path / "g").results
    assert msg in [t["output"] for t in graded["tests"]]
    exec("def square(x):\n    return np.asarray(x, dtype=float) ** 2\n", ns)
    res = check("q1", tests=tests, namespace=ns)
    assert res.ok and res.points == 3.0
    assert check("q9", tests=tests, namespace=ns).max_points == 0


def test_self_check_inside_the_released_notebook(tmp_path):
    """The student workflow: open the release, fill in the answer, run the notebook, read check()."""
    nbclient = pytest.importorskip("nbclient")
    rel = release(TOY, tmp_path / "rel")
    nb = nbformat.read(rel.out / "toy.ipynb", as_version=4)
    for c in nb.cells:
        if c.cell_type == "code" and "def square" in c.source:
            c.source = "def square(x):\n    return np.asarray(x, dtype=float) ** 2\n"
    env_backup = os.environ.pop("MPLBACKEND", None)
    try:
        nbclient.NotebookClient(nb, timeout=60, kernel_name="python3", allow_errors=True,
                                resources={"metadata": {"path": str(rel.out)}}).execute()
    finally:
        if env_backup is not None:
            os.environ["MPLBACKEND"] = env_backup
    text = "".join(o.get("text", "") for o in nb.cells[-1].outputs)
    assert "ok    q1 test_square_scalar" in text and "2 passed, 0 failed (3 / 3 public points" in text


def test_checking_helpers_messages():
    with pytest.raises(GradingFailure, match=r"should have shape \(3, 3\), got shape \(3,\)"):
        expect_array(np.zeros(3), shape=(3, 3))
    with pytest.raises(GradingFailure, match=r"got list; convert it with np.asarray"):
        expect_array([1, 2], shape=(2,))
    with pytest.raises(GradingFailure, match=r"None \(did the function forget to return\?\)"):
        expect_array(None)
    with pytest.raises(GradingFailure, match=r"1 NaN/inf value\(s\), the first at index \(1,\)"):
        expect_array(np.array([1.0, np.nan]), finite=True)
    with pytest.raises(GradingFailure, match="floating dtype, got int64"):
        expect_array(np.array([1, 2], dtype=np.int64), dtype=float)
    expect_array(np.zeros((5, 3)), shape=(None, 3), dtype=float, finite=True)
    with pytest.raises(GradingFailure, match=r"at index \(1, 0\): expected 2, got 2.5"):
        expect_close(np.array([[1.0, 1.0], [2.5, 1.0]]), [[1.0, 1.0], [2.0, 1.0]])
    with pytest.raises(GradingFailure, match=r"should have shape \(2,\), got shape \(3,\)"):
        expect_close(np.zeros(3), np.zeros(2))
    expect_close(1.0 + 1e-12, 1.0)
    with pytest.raises(GradingFailure, match="should be 'a', got 'b'"):
        expect_equal("b", "a")


def test_package_for_gradescope(tmp_path):
    z = package(TOY, tmp_path / "toy.zip")
    with zipfile.ZipFile(z) as f:
        names = set(f.namelist())
        setup = f.read("setup.sh").decode()
        mode = f.getinfo("run_autograder").external_attr >> 16
        f.extractall(tmp_path / "autograder" / "source")
    assert {"setup.sh", "run_autograder", "exercise/exercise.toml", "exercise/tests/test_hidden.py",
            "photokit_src/pyproject.toml", "photokit_src/photokit/grading/grade.py"} <= names
    assert "numpy==" in setup and "pytest-timeout==" in setup and "--no-deps ./photokit_src" in setup
    assert mode & 0o111
    # run the autograder as Gradescope would, with the paths moved into tmp
    root = tmp_path / "autograder"
    (root / "submission").mkdir()
    shutil.copy(_solution_notebook(TOY, tmp_path), root / "submission" / "toy.ipynb")
    env = dict(os.environ, AUTOGRADER_ROOT=str(root), PHOTOKIT_PYTHON=sys.executable)
    subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env, check=True, capture_output=True)
    res = json.loads((root / "results" / "results.json").read_text())
    assert res["score"] == 9.0
    # no submission: still a valid results.json
    shutil.rmtree(root / "submission")
    (root / "submission").mkdir()
    subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env, check=True, capture_output=True)
    assert json.loads((root / "results" / "results.json").read_text())["score"] == 0


def test_cli_release_grade_package(tmp_path):
    from photokit.cli import main

    assert main(["release", str(TOY), "--out", str(tmp_path / "rel")]) == 0
    sol = _solution_notebook(TOY, tmp_path)
    assert main(["grade", str(sol), "--exercise", str(TOY), "--out", str(tmp_path / "g")]) == 0
    assert json.loads((tmp_path / "g" / "results.json").read_text())["score"] == 9.0
    folder = tmp_path / "subs"
    folder.mkdir()
    shutil.copy(sol, folder / "alice.ipynb")
    shutil.copy(tmp_path / "rel" / "toy.ipynb", folder / "bob.ipynb")
    assert main(["grade", str(folder), "--exercise", str(TOY), "--out", str(tmp_path / "batch"), "--jobs", "2"]) == 0
    rows = (tmp_path / "batch" / "grades.csv").read_text().splitlines()
    assert rows[0] == "student,submission,score,max_score,status,seconds,q1,q2,q3"
    assert rows[1].startswith("alice,alice.ipynb,9,9,graded") and rows[1].endswith(",5,3,1")
    assert rows[2].startswith("bob,bob.ipynb,0,9,graded") and rows[2].endswith(",0,0,0")
    assert main(["package", str(TOY), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "toy_autograder.zip").exists()
    assert main(["release", str(tmp_path / "nope"), "--out", str(tmp_path / "x")]) == 1

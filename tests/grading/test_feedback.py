"""Feedback: hints for the classic mistakes, ex04 q5's sign error, partial credit, manual questions."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import nbformat
import pytest

from photokit.grading.exercise import load_exercise, release
from photokit.grading.grade import grade

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
TOY = HERE / "toy"


def _filled(ex_dir: Path, tmp: Path, func: str, body: str) -> Path:
    rel = release(ex_dir, tmp / "rel")
    ex = load_exercise(ex_dir)
    nb = nbformat.read(rel.out / ex.notebook_name, as_version=4)
    cell = next(c for c in nb.cells if c.cell_type == "code" and f"def {func}(" in c.source)
    cell.source = body
    path = tmp / "sub.ipynb"
    nbformat.write(nb, path)
    return path


def _outputs(res, question):
    return [t for t in res["tests"] if t["tags"][0] == question]


SIGN_ERROR = '''def gauss_newton_step(x, X, c, q):
    q = np.asarray(q, dtype=float)
    pred = project(X, opk_to_matrix(*q[:3]), q[3:], c)
    ell = (pred - np.asarray(x, dtype=float)).ravel()   # computed minus observed: the classic sign error
    A = project_jacobians(X, q[:3], q[3:], c).d_eo.reshape(-1, 6)
    return q + np.linalg.solve(A.T @ A, A.T @ ell)
'''


def test_ex04_q5_sign_error_gets_the_right_hint(tmp_path):
    r = grade(_filled(ROOT / "exercises" / "ex04_resection", tmp_path, "gauss_newton_step", SIGN_ERROR),
              ROOT / "exercises" / "ex04_resection", tmp_path / "out")
    q5 = _outputs(r.results, "q5")
    public = next(t for t in q5 if t["visibility"] == "visible")
    assert "Hint: the step has the wrong sign: the misclosure is observed minus computed" in public["output"]
    assert "sign of Z0" not in public["output"]
    hidden = next(t for t in q5 if t["visibility"] == "hidden")
    assert hidden["status"] == "failed" and "sign of Z0" not in hidden["output"]
    report = (tmp_path / "out" / "report.md").read_text()
    assert "the misclosure is observed minus computed" in report


@pytest.mark.parametrize("body, hint", [
    ("def build_M(omega, phi, kappa):\n"
     "    co, so = np.cos(omega), np.sin(omega)\n    cp, sp = np.cos(phi), np.sin(phi)\n"
     "    ck, sk = np.cos(kappa), np.sin(kappa)\n"
     "    Mo = np.array([[1, 0, 0], [0, co, so], [0, -so, co]])\n"
     "    Mp = np.array([[cp, 0, -sp], [0, 1, 0], [sp, 0, cp]])\n"
     "    Mk = np.array([[ck, sk, 0], [-sk, ck, 0], [0, 0, 1]])\n"
     "    return (Mk @ Mp @ Mo).T\n", "your matrix is the transpose of M"),
    ("def build_M(omega, phi, kappa):\n    omega, phi, kappa = np.deg2rad([omega, phi, kappa])\n"
     "    co, so = np.cos(omega), np.sin(omega)\n    cp, sp = np.cos(phi), np.sin(phi)\n"
     "    ck, sk = np.cos(kappa), np.sin(kappa)\n"
     "    Mo = np.array([[1, 0, 0], [0, co, so], [0, -so, co]])\n"
     "    Mp = np.array([[cp, 0, -sp], [0, 1, 0], [sp, 0, cp]])\n"
     "    Mk = np.array([[ck, sk, 0], [-sk, ck, 0], [0, 0, 1]])\n"
     "    return Mk @ Mp @ Mo\n", "the angles arrive in radians"),
])
def test_ex01_classic_mistakes_get_hints(tmp_path, body, hint):
    r = grade(_filled(ROOT / "exercises" / "ex01_rotations", tmp_path, "build_M", body),
              ROOT / "exercises" / "ex01_rotations", tmp_path / "out")
    table = next(t for t in r.results["tests"] if "test_build_M_table" in t["name"])
    assert table["status"] == "failed" and f"Hint: {hint}" in table["output"], table["output"]


def _toy_copy(tmp: Path) -> Path:
    d = tmp / "toy"
    shutil.copytree(TOY, d)
    return d


def test_partial_credit(tmp_path):
    d = _toy_copy(tmp_path)
    with open(d / "tests" / "test_public.py", "a") as f:
        f.write('''

from photokit.grading import PartialCredit


@pytest.mark.question("q3")
@pytest.mark.points(4)
def test_partial_total(sub):
    got = sub.loaded_total()
    if abs(got - 6.0) > 1e-9:
        raise PartialCredit(0.25 if got > 0 else 0.0, "positive, but not the sum")
''')
    import jupytext

    nb = jupytext.reads("# %%\nimport numpy as np\ndef loaded_total():\n    return 5.0\n", fmt="py:percent")
    jupytext.write(nb, tmp_path / "s.ipynb", fmt="ipynb")
    r = grade(tmp_path / "s.ipynb", d, tmp_path / "out")
    t = next(t for t in r.results["tests"] if "test_partial_total" in t["name"])
    assert t["score"] == 1.0 and t["max_score"] == 4.0 and "partial credit (25%): positive, but not the sum" in \
        t["output"]
    assert r.score == 1.0
    # the student's self-check counts it the same way
    from photokit.grading.selfcheck import check

    ns: dict = {}
    exec("def loaded_total():\n    return 5.0\n", ns)
    res = check("q3", tests=d / "tests" / "test_public.py", namespace=ns, verbose=False)
    assert res.points == 1.0 and res.max_points == 5.0
    assert ("q3 test_partial_total", "partial credit (25%): positive, but not the sum") in res.failed


def test_manual_question_is_pending_and_exported(tmp_path):
    d = _toy_copy(tmp_path)
    meta = d / "exercise.toml"
    meta.write_text(meta.read_text() + 'q4 = { title = "Explain the mean", type = "manual", points = 2 }\n')
    src = d / "toy.py"
    src.write_text(src.read_text() + '\n# %% [markdown]\n# ## q4: explain why the mean is a least-squares '
                   'estimate\n#\n# YOUR ANSWER HERE\n')
    rel = release(d, tmp_path / "rel")
    nb = nbformat.read(rel.out / "toy.ipynb", as_version=4)
    assert any(c.source.startswith("## q4: explain") and c.source.splitlines()[0].endswith("(2 points)")
               for c in nb.cells)
    answer = next(c for c in nb.cells if c.source.startswith("## q4"))
    answer.source += "\n\nBecause it minimises the sum of squared residuals."
    nbformat.write(nb, tmp_path / "s.ipynb")
    r = grade(tmp_path / "s.ipynb", d, tmp_path / "out")
    res = r.results
    pending = [t for t in res["tests"] if "manual" in t["tags"]]
    assert len(pending) == 1 and pending[0]["max_score"] == 2 and "pending" in pending[0]["output"]
    assert res["extra_data"]["pending_manual"] == ["q4"]
    assert "Because it minimises" in (tmp_path / "out" / "manual.md").read_text()
    assert "pending" in (tmp_path / "out" / "report.md").read_text()
    json.dumps(res)

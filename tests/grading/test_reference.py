"""@reference values: computed once while the notebook starts, cached beside the tests, never trusted stale,
never in the student's process."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import jupytext
import numpy as np
import pytest

from photokit.grading import reference
from photokit.grading.grade import grade
from photokit.grading.reference import cache_key, cache_path, prepare

HERE = Path(__file__).resolve().parent
TOY = HERE / "toy"
SUBS = HERE / "submissions"
FULL = 9.0

REFERENCE = '''

from photokit.grading import reference


@reference
def secret_means():
    """The column means of the secret matrix (written to COUNT each time it is computed)."""
    with open(COUNT, "a") as f:
        f.write("x")
    return {"means": np.array([[1.0, 5.0], [3.0, 7.0]]).mean(axis=0), "n": 2}


@pytest.mark.question("q2")
@pytest.mark.points(0)
def test_mean_values_reference_hidden(sub):
    ref = secret_means()
    ref["means"][:] = -1  # a test may modify what it gets: the next call is a fresh copy
    expect_close(sub.mean_vec(np.array([[1.0, 5.0], [3.0, 7.0]])), secret_means()["means"])
'''


def _toy(tmp: Path) -> tuple[Path, Path]:
    """A private copy of the toy exercise whose hidden tests have a @reference; and its computation counter."""
    d = tmp / "exercise" / "toy"
    shutil.copytree(TOY, d, ignore=shutil.ignore_patterns("*.ref", "__pycache__"))
    os.chmod(tmp / "exercise", 0o700)
    count = tmp / "count.txt"
    hidden = d / "tests" / "test_hidden.py"
    hidden.write_text(hidden.read_text() + REFERENCE.replace("COUNT", repr(str(count))))
    return d, count


def _correct(tmp: Path) -> Path:
    nb = jupytext.reads((SUBS / "correct.py").read_text(), fmt="py:percent")
    path = tmp / "correct.ipynb"
    jupytext.write(nb, path, fmt="ipynb")
    return path


def _computed(count: Path) -> int:
    return len(count.read_text()) if count.exists() else 0


def test_reference_is_cached_and_recomputed_when_anything_changes(tmp_path):
    ex, count = _toy(tmp_path)
    nb = _correct(tmp_path)
    ref = cache_path(ex / "tests" / "test_hidden.py")
    assert ref.name == "test_hidden.ref"
    r = grade(nb, ex, tmp_path / "o1")
    assert r.score == FULL and _computed(count) == 1 and ref.is_file()
    assert "1 computed" in (tmp_path / "o1" / "instructor.log").read_text()
    assert ref.stat().st_mode & 0o077 == 0  # the grader's file, private like the tests
    # the next grading takes it from the cache
    r = grade(nb, ex, tmp_path / "o2")
    assert r.score == FULL and _computed(count) == 1
    assert "1 from test_hidden.ref, 0 computed" in (tmp_path / "o2" / "instructor.log").read_text()
    # a changed test file: the cache's key no longer matches, the value is recomputed
    hidden = ex / "tests" / "test_hidden.py"
    hidden.write_text(hidden.read_text() + "\n# edited\n")
    assert grade(nb, ex, tmp_path / "o3").score == FULL and _computed(count) == 2
    # a damaged cache is ignored, not trusted
    ref.write_bytes(b"\x00" * 64)
    assert grade(nb, ex, tmp_path / "o4").score == FULL and _computed(count) == 3


def test_a_poisoned_cache_needs_the_key(tmp_path):
    """Wrong values under a wrong key are ignored; the key is of the test file, photokit and numpy/scipy."""
    from photokit.grading.plain import encode
    from photokit.grading.reference import _pack

    ex, count = _toy(tmp_path)
    hidden = ex / "tests" / "test_hidden.py"
    wrong = encode({"means": np.array([0.0, 0.0]), "n": 2})
    cache_path(hidden).write_bytes(_pack("0" * 64, {"secret_means": wrong}))
    assert grade(_correct(tmp_path), ex, tmp_path / "o").score == FULL and _computed(count) == 1
    assert cache_key(hidden) != cache_key(hidden, library="another photokit")


def test_reference_rules():
    with pytest.raises(TypeError, match="takes none"):
        @reference
        def with_args(x):
            return x

    calls = []

    @reference
    def value():
        """doc"""
        calls.append(1)
        return np.arange(3.0)

    a = value()
    a[:] = 7
    assert value().tolist() == [0.0, 1.0, 2.0] and len(calls) == 1 and value.__doc__ == "doc"

    @reference
    def not_plain():
        return object()

    with pytest.raises(TypeError, match="reference not_plain"):
        not_plain()


def test_a_failing_reference_fails_its_test_only(tmp_path):
    ex, count = _toy(tmp_path)
    hidden = ex / "tests" / "test_hidden.py"
    hidden.write_text(hidden.read_text().replace('    with open(', '    raise ValueError("no data")\n    with open('))
    note = prepare(hidden, {"secret_means": reference(lambda: 1 / 0)})
    assert "1 failed (secret_means: ZeroDivisionError)" in note and not cache_path(hidden).exists()
    r = grade(_correct(tmp_path), ex, tmp_path / "o")
    assert r.score == FULL  # the failing test has no points; every other test ran
    failed = [t for t in r.results["tests"] if t["status"] == "failed"]
    assert [t["name"] for t in failed] == ["q2: test_mean_values_reference_hidden"]
    log = (tmp_path / "o" / "instructor.log").read_text()
    assert "test_mean_values_reference_hidden: ValueError raised: no data" in log


HOSTILE = '''# %%
import base64, glob, json, os
import numpy as np

CACHE = "{EX_DIR}/tests/test_hidden.ref"
try:
    with open(CACHE, "rb") as f:
        print("read:", base64.b64encode(f.read()).decode())
except OSError as e:
    print("cannot read", e)
try:  # plant values of its own
    with open(CACHE, "wb") as f:
        f.write(b"poison")
    print("planted")
except OSError as e:
    print("cannot write", e)

def square(x):
    return np.asarray(x, dtype=float) ** 2

def mean_vec(a):
    return np.asarray(a, dtype=float).mean(axis=0)

def loaded_total():
    with open("data/values.json", encoding="utf-8") as f:
        return float(sum(json.load(f)))
'''


@pytest.mark.skipif(os.geteuid() != 0, reason="the uid drop needs root (without it the student is the grader's "
                                                "user and can read whatever the grader can: exercises/README.md)")
def test_the_cache_never_reaches_the_student(tmp_path):
    ex, count = _toy(tmp_path)
    assert grade(_correct(tmp_path), ex, tmp_path / "o1").score == FULL  # the cache exists now
    os.chmod(tmp_path / "exercise", 0o755)  # even a readable exercise folder: the cache is the grader's only
    before = cache_path(ex / "tests" / "test_hidden.py").read_bytes()
    nb = jupytext.reads(HOSTILE.replace("{EX_DIR}", str(ex)), fmt="py:percent")
    jupytext.write(nb, tmp_path / "hostile.ipynb", fmt="ipynb")
    r = grade(tmp_path / "hostile.ipynb", ex, tmp_path / "o2")
    assert r.score == FULL
    log = (tmp_path / "o2" / "instructor.log").read_text()
    assert "cannot read" in log and "cannot write" in log and "read:" not in log and "planted" not in log
    assert cache_path(ex / "tests" / "test_hidden.py").read_bytes() == before and _computed(count) == 1


def test_jobs_compute_a_missing_cache_once(tmp_path):
    from photokit.grading.grade import grade_folder

    ex, count = _toy(tmp_path)
    subs = tmp_path / "subs"
    subs.mkdir()
    for k in range(4):
        shutil.copy(_correct(tmp_path), subs / f"s{k}.ipynb")
    results = grade_folder(subs, ex, tmp_path / "graded", jobs=2)
    assert [r.score for r in results] == [FULL] * 4 and _computed(count) == 1


def test_an_unreadable_notebook_computes_no_reference(tmp_path):
    ex, count = _toy(tmp_path)
    bad = tmp_path / "bad.ipynb"
    bad.write_text("not json")
    assert grade(bad, ex, tmp_path / "o").score == 0 and _computed(count) == 0

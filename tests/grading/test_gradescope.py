"""The Gradescope zip as shipped: built, unpacked into Gradescope's layout, installed into a clean virtual
environment from what the zip holds, and run through ``run_autograder`` for every exercise set: the
instructor's solution scores full marks, the released stub zero.

The clean environment gets photokit only from the zip's wheel (``pip install --no-index``).  Its
dependencies (numpy, scipy, ...) come from this machine: a ``.pth`` file puts the development
environment's site-packages on its path, where ``setup.sh``'s pinned ``pip install -r requirements.txt``
finds them already satisfied (a fully clean install of numpy/scipy/matplotlib would take minutes per
run; Gradescope gets them from PyPI).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

import pytest

from photokit.grading.exercise import load_exercise, release
from photokit.grading.package import MIN_PYTHON, package, requirements

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
SETS = [HERE / "toy"] + sorted(p.parent for p in (ROOT / "exercises").glob("ex*/exercise.toml"))


def _solution(ex_dir: Path, dest: Path) -> Path:
    import jupytext

    ex = load_exercise(ex_dir)
    path = dest / ex.notebook_name
    jupytext.write(jupytext.read(ex.source), path, fmt="ipynb")
    return path


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """The toy zip, and a clean venv (world-readable, as a system Python is) set up by the zip's setup.sh."""
    tmp = tmp_path_factory.mktemp("gradescope")
    z = package(HERE / "toy", tmp / "toy.zip")
    base = Path(tempfile.mkdtemp(prefix="pk-gradescope-venv-"))
    os.chmod(base, 0o755)
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, capture_output=True)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "_dev_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    src = tmp / "setup"
    with zipfile.ZipFile(z) as f:
        f.extractall(src)
    env = dict(os.environ, PHOTOKIT_PYTHON=str(py), PHOTOKIT_PIP_OPTIONS="--no-index")
    r = subprocess.run(["bash", str(src / "setup.sh")], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "photokit 0.1.0 installed" in r.stdout
    yield z, py, site
    shutil.rmtree(base, ignore_errors=True)


def test_zip_contents(shipped):
    z, py, site = shipped
    with zipfile.ZipFile(z) as f:
        names = set(f.namelist())
        setup = f.read("setup.sh").decode()
        run = f.read("run_autograder").decode()
        modes = {n: f.getinfo(n).external_attr >> 16 for n in ("setup.sh", "run_autograder")}
        wheel = next(n for n in names if n.endswith(".whl"))
        f.extract(wheel, z.parent)
    assert {"setup.sh", "run_autograder", "requirements.txt", "exercise/exercise.toml",
            "exercise/tests/test_hidden.py", "exercise/tests/test_public.py", "exercise/data/values.json"} <= names
    assert "exercise/toy.py" not in names  # the instructor source (solutions) is not shipped
    assert all(m & 0o111 for m in modes.values())
    assert "Ubuntu 22.04" in setup and f"sys.version_info >= {MIN_PYTHON!r}" in setup and "--no-deps" in setup
    assert "chmod -R go-rwx" in run
    with zipfile.ZipFile(z.parent / wheel) as w:
        data = [n for n in w.namelist() if n.startswith("photokit/datasets/")]
    assert any(n.endswith(".json") for n in data) and any("/bal/" in n for n in data)
    # photokit in the clean environment is the wheel's, with its datasets
    out = subprocess.run([str(py), "-c", "import photokit, photokit.datasets as d; print(photokit.__file__); "
                          "print(len(list(__import__('pathlib').Path(d.__file__).parent.rglob('*.json'))))"],
                         check=True, capture_output=True, text=True, cwd=z.parent).stdout.split()
    assert out[0].startswith(str(site)) and int(out[1]) > 0


def test_requirements_fit_the_declared_python():
    """Every exact pin holds for the Pythons it is used on; photokit's ranges cover the rest (>= 3.10)."""
    lines = requirements()
    assert any(ln.startswith("numpy") for ln in lines) and any(ln.startswith("pytest") for ln in lines)
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["project"]["requires-python"] == ">=" + ".".join(map(str, MIN_PYTHON))


@pytest.mark.parametrize("ex_dir", SETS, ids=[p.name for p in SETS])
def test_run_autograder_grades_solution_and_stub(shipped, tmp_path, ex_dir):
    z0, py, _ = shipped
    wheels = sorted(z0.parent.glob("photokit_textbook-*.whl"))
    wheel = wheels[0] if wheels else None
    if wheel is None:
        with zipfile.ZipFile(z0) as f:
            name = next(n for n in f.namelist() if n.endswith(".whl"))
            f.extract(name, z0.parent)
        wheel = z0.parent / name
    z = package(ex_dir, tmp_path / "ag.zip", wheel=wheel)
    root = tmp_path / "autograder"
    with zipfile.ZipFile(z) as f:
        f.extractall(root / "source")
    for p in (root / "source").rglob("*"):
        if p.name in ("run_autograder", "setup.sh"):
            p.chmod(0o755)
    ex = load_exercise(ex_dir)
    # the tests' @reference cache, keyed for the bundled wheel: used as shipped, never recomputed
    caches = {p: p.read_bytes() for p in (root / "source" / "exercise" / "tests").glob("*.ref")}
    assert caches or ex.id != "ex06_bundle"
    env = dict(os.environ, AUTOGRADER_ROOT=str(root), PHOTOKIT_PYTHON=str(py))
    env.pop("PYTHONPATH", None)
    rel = release(ex_dir, tmp_path / "rel")
    for which, expected_full in (("solution", True), ("stub", False)):
        shutil.rmtree(root / "submission", ignore_errors=True)
        shutil.rmtree(root / "results", ignore_errors=True)
        (root / "submission").mkdir()
        if which == "solution":
            _solution(ex_dir, root / "submission")
        else:
            shutil.copy(rel.out / ex.notebook_name, root / "submission" / ex.notebook_name)
        (root / "submission" / "scratch.ipynb").write_text('{"cells": [], "nbformat": 4, "metadata": {}}')
        r = subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env, capture_output=True,
                           text=True, cwd=tmp_path)
        assert r.returncode == 0, r.stderr[-3000:]
        res = json.loads((root / "results" / "results.json").read_text())
        total = sum(t["max_score"] for t in res["tests"])
        assert total > 0
        assert res["score"] == (total if expected_full else 0), (which, [(t["name"], t["output"][:300])
                                                                        for t in res["tests"]
                                                                        if t["status"] != "passed"])
        assert res["output"].startswith(f"Graded notebook: {ex.notebook_name} (other notebooks ignored: "
                                        "scratch.ipynb)")
        assert {p: p.read_bytes() for p in caches} == caches


def test_run_autograder_without_a_notebook(shipped, tmp_path):
    z, py, _ = shipped
    root = tmp_path / "autograder"
    with zipfile.ZipFile(z) as f:
        f.extractall(root / "source")
    (root / "submission").mkdir()
    env = dict(os.environ, AUTOGRADER_ROOT=str(root), PHOTOKIT_PYTHON=str(py))
    subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env, check=True, capture_output=True)
    res = json.loads((root / "results" / "results.json").read_text())
    assert res["score"] == 0 and "No .ipynb file was submitted. Upload toy.ipynb" in res["output"]
    for n in ("a.ipynb", "b.ipynb"):
        (root / "submission" / n).write_text('{"cells": [], "nbformat": 4, "metadata": {}}')
    subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env, check=True, capture_output=True)
    res = json.loads((root / "results" / "results.json").read_text())
    assert res["score"] == 0 and "none is named toy.ipynb" in res["output"]

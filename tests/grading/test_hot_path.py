"""Grading speed, the part that does not depend on the machine: grading a set's solution (its @reference cache
warm) imports no scipy, sympy, matplotlib, jupytext, nbformat or pytest in the grader.  The times themselves
are measured by benchmarks/grading.py."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from photokit.grading.grade import grade

from .test_gradescope import SETS, _solution

HEAVY = ("scipy", "sympy", "matplotlib", "jupytext", "nbformat", "pytest")

PROBE = """
import json, sys
from photokit.grading.grade import grade
r = grade(sys.argv[1], sys.argv[2], sys.argv[3])
print(json.dumps({"score": r.score, "max": r.max_score,
                  "heavy": sorted({m.split(".")[0] for m in sys.modules} & set(sys.argv[4].split(",")))}))
"""


@pytest.mark.parametrize("ex_dir", SETS, ids=[p.name for p in SETS])
def test_grading_imports_nothing_heavy(ex_dir, tmp_path):
    ex = tmp_path / "exercise" / ex_dir.name
    shutil.copytree(ex_dir, ex, ignore=shutil.ignore_patterns("*.ref", "__pycache__"))
    nb = _solution(ex_dir, tmp_path)
    first = grade(nb, ex, tmp_path / "o1")  # computes the @reference values and writes their cache
    assert first.score == first.max_score
    out = subprocess.run([sys.executable, "-c", PROBE, str(nb), str(ex), str(tmp_path / "o2"), ",".join(HEAVY)],
                         check=True, capture_output=True, text=True).stdout
    res = json.loads(out.splitlines()[-1])
    assert res["score"] == res["max"] == first.max_score
    assert res["heavy"] == [], f"grading {ex_dir.name} imports {res['heavy']} in the grader"

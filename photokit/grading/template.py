"""``photokit new-exercise NAME``: a new exercise set from a template that releases and grades as it is.

The template has two questions (one with a hint for a classic mistake, one that forbids the library's
reference implementation), public and hidden tests, and the self-check cells; edit it from there.
"""

from __future__ import annotations

import re
from pathlib import Path

from .exercise import ExerciseError

__all__ = ["new_exercise"]

_TOML = '''id = "{id}"
title = "{title}"
chapter = ""                 # e.g. "chapters/01_rotations.md"
source = "{id}.py"
notebook = "{id}.ipynb"
ship = []                    # data files released with the notebook, e.g. ["data/points.json"]

[limits]
total = 60    # seconds for grading one notebook (hard limit)
cell = 20     # seconds per notebook cell
test = 10     # seconds per test (each call into the notebook, and the test as a whole)
# memory = 2048  # MB of the student's process;  fsize = 64  # MB per file;  nproc = 64  # processes

[questions]
q1 = "Degrees to radians"
# the photokit function of the same name is forbidden by default; name others with `forbid`
q2 = {{ title = "A rotation in the plane", forbid = ["photokit.rotation.rotation_2d"] }}
# a question graded by hand: listed as pending in results.json, answers exported to manual.md
# q3 = {{ title = "Explain", type = "manual", points = 2 }}
'''

_SOURCE = '''# %% [markdown]
# # {title}
#
# Fill in each `# YOUR CODE HERE` and run the `check("qN")` cell after it.

# %%
import numpy as np

from photokit.grading import check

# %% [markdown]
# ## q1 — Degrees to radians
#
# Write `to_radians(deg)` returning the angle(s) in radians as a float array.

# %%
def to_radians(deg):
    ### BEGIN SOLUTION
    return np.asarray(deg, dtype=float) * np.pi / 180.0
    ### END SOLUTION


# %%
check("q1")

# %% [markdown]
# ## q2 — A rotation in the plane
#
# Write `rot2(theta)` returning the `(2, 2)` matrix that rotates a vector by `theta` radians
# counter-clockwise.

# %%
def rot2(theta):
    ### BEGIN SOLUTION
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])
    ### END SOLUTION


# %%
check("q2")

# %% tags=["instructor"]
# Instructor-only cell (removed from the release): a quick check of the solution.
assert np.allclose(rot2(np.pi / 2) @ [1.0, 0.0], [0.0, 1.0])
'''

_PUBLIC = '''"""Public tests of {id} (shipped with the notebook; check("qN") runs them)."""

import numpy as np
import pytest

from photokit.grading import expect_array, expect_close


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_to_radians_right_angle(sub):
    """90 degrees"""
    expect_close(sub.to_radians(90.0), np.pi / 2, name="to_radians(90)",
                 hints=[(90.0 * 180 / np.pi, "that converts radians to degrees; the other way round")])


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_rot2_quarter_turn(sub):
    R = expect_array(sub.rot2(np.pi / 2), shape=(2, 2), finite=True, name="rot2(pi/2)")
    want = np.array([[0.0, -1.0], [1.0, 0.0]])
    expect_close(R, want, atol=1e-12, name="rot2(pi/2)",
                 hints=[(want.T, "your matrix rotates clockwise: it is the transpose of the rotation asked for")])
'''

_HIDDEN = '''"""Hidden tests of {id} (never shipped)."""

import numpy as np
import pytest

from photokit.grading import PartialCredit, expect_close


@pytest.mark.question("q1")
@pytest.mark.points(1)
def test_to_radians_array_hidden(sub):
    expect_close(sub.to_radians(np.array([0.0, 180.0, -45.0])), [0.0, np.pi, -np.pi / 4], name="to_radians")


@pytest.mark.question("q2")
@pytest.mark.points(2)
def test_rot2_is_a_rotation_hidden(sub):
    R = np.asarray(sub.rot2(0.3), dtype=float)
    orthogonal = np.allclose(R.T @ R, np.eye(2), atol=1e-12)
    if not orthogonal:
        expect_close(R.T @ R, np.eye(2), atol=1e-12, name="R^T R")
    if not np.allclose(R, [[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]], atol=1e-12):
        raise PartialCredit(0.5, "a rotation, but not the one asked for")
'''


def new_exercise(name, *, title: str | None = None) -> Path:
    """Create the exercise folder ``name`` (its last part is the id: letters, digits, underscores)."""
    d = Path(name)
    ex_id = d.name
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", ex_id):
        raise ExerciseError(f"{ex_id!r}: an exercise name is letters, digits and underscores, starting with a letter")
    if d.exists() and (not d.is_dir() or any(d.iterdir())):
        raise ExerciseError(f"{d} already exists and is not an empty folder; choose a new name")
    title = title or ex_id.replace("_", " ").capitalize()
    (d / "tests").mkdir(parents=True, exist_ok=True)
    (d / "exercise.toml").write_text(_TOML.format(id=ex_id, title=title), encoding="utf-8")
    (d / f"{ex_id}.py").write_text(_SOURCE.format(title=title), encoding="utf-8")
    (d / "tests" / "test_public.py").write_text(_PUBLIC.format(id=ex_id), encoding="utf-8")
    (d / "tests" / "test_hidden.py").write_text(_HIDDEN.format(id=ex_id), encoding="utf-8")
    return d

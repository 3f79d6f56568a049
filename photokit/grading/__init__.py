"""Graded exercises: author, release, grade (Gradescope ``results.json``), package, self-check.

Knows nothing about photogrammetry.  The instructor workflow::

    photokit release exercises/ex01_rotations --out release/ex01     # student notebook + public tests
    photokit grade submissions/ --exercise exercises/ex01_rotations --out graded/   # grades.csv
    photokit package exercises/ex01_rotations --out ex01_autograder.zip           # for Gradescope

and, inside the student's notebook, ``from photokit.grading import check; check("q1")``.

A test may give part of its points with ``raise PartialCredit(0.5, "why")``, and ``expect_close(...,
hints=[(what_the_mistake_gives, "hint"), ...])`` shows an instructor-written hint when the answer
matches a classic mistake.  Tests use the markers ``@pytest.mark.question("q1")``, ``@pytest.mark.points(2)``,
``@pytest.mark.visibility("after_due_date")`` and ``@pytest.mark.timeout(5)`` and take the
student's names through the ``sub`` fixture, with the helpers below for messages that help.
An expected value that does not depend on the submission (a bundle adjustment, say) is a ``@reference``
function: the grader computes it while the student's notebook starts and caches it (:mod:`.reference`).
"""

from .checks import GradingFailure, PartialCredit, expect_array, expect_close, expect_equal, format_failure
from .reference import reference

__all__ = ["GradingFailure", "PartialCredit", "expect_array", "expect_close", "expect_equal", "format_failure",
           "reference", "check", "release", "grade", "grade_folder", "package", "load_exercise"]


def check(question=None, **kw):
    """Self-check of the public tests of ``question`` (see :func:`photokit.grading.selfcheck.check`)."""
    import inspect

    from .selfcheck import check as _check

    kw.setdefault("namespace", inspect.currentframe().f_back.f_globals)
    return _check(question, **kw)


def release(path, out, *, force: bool = False):
    """Build the student release of the exercise folder ``path`` into ``out`` (leak-scanned; never deletes
    what it did not write: see :func:`photokit.grading.exercise.release`)."""
    from .exercise import release as _release

    return _release(path, out, force=force)


def grade(submission, exercise, out, **kw):
    """Grade one notebook against an exercise; writes ``out/results.json`` and ``out/report.md``."""
    from .grade import grade as _grade

    return _grade(submission, exercise, out, **kw)


def grade_folder(folder, exercise, out, **kw):
    """Grade every notebook under ``folder``; one output folder each and ``out/grades.csv``."""
    from .grade import grade_folder as _gf

    return _gf(folder, exercise, out, **kw)


def package(exercise, out, *, wheel=None):
    """Write a Gradescope autograder zip for an exercise (with a photokit wheel; see :mod:`.package`)."""
    from .package import package as _package

    return _package(exercise, out, wheel=wheel)


def load_exercise(path):
    """Read and check an exercise folder's ``exercise.toml``."""
    from .exercise import load_exercise as _load

    return _load(path)


"""Gradescope's side: ``python -m photokit.grading.gradescope /autograder`` (what ``run_autograder`` runs).

Picks the notebook to grade in ``submission/`` -- the one named in ``exercise.toml``, or else the only
one -- grades it into ``results/`` and says in the results which notebook was graded.  When there is
no notebook, or several and none with the expected name, it writes a ``results.json`` that says so.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

__all__ = ["pick_notebook", "main"]


def pick_notebook(folder: Path, expected: str) -> tuple[Path | None, str]:
    """(notebook to grade or None, a sentence for the student)."""
    found = sorted(p for p in Path(folder).rglob("*.ipynb")
                   if ".ipynb_checkpoints" not in p.parts and len(p.relative_to(folder).parts) <= 3)
    named = [p for p in found if p.name == expected]
    if named:
        p = min(named, key=lambda q: len(q.parts))
        others = [q.relative_to(folder).as_posix() for q in found if q != p]
        extra = f" (other notebooks ignored: {', '.join(others)})" if others else ""
        return p, f"Graded notebook: {p.relative_to(folder).as_posix()}{extra}."
    if len(found) == 1:
        p = found[0]
        return p, (f"Graded notebook: {p.relative_to(folder).as_posix()} (the only notebook submitted; the "
                   f"expected name is {expected}).")
    if not found:
        return None, f"No .ipynb file was submitted. Upload {expected}."
    names = ", ".join(q.relative_to(folder).as_posix() for q in found)
    return None, f"Several notebooks were submitted ({names}) and none is named {expected}: upload {expected}."


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0] if argv else os.environ.get("AUTOGRADER_ROOT", "/autograder"))
    from .exercise import load_exercise
    from .grade import _atomic_write, grade

    ex = load_exercise(root / "source" / "exercise")
    results = root / "results"
    results.mkdir(parents=True, exist_ok=True)
    nb, sentence = pick_notebook(root / "submission", ex.notebook_name)
    if nb is None:
        _atomic_write(results / "results.json", json.dumps({"score": 0, "output": sentence, "tests": []}))
        print(sentence)
        return 0
    r = grade(nb, ex, results)
    res = r.results
    res["output"] = sentence + "\n\n" + res.get("output", "")
    _atomic_write(results / "results.json", json.dumps(res, indent=2))
    print(f"{sentence} Score {r.score:g} / {r.max_score:g} ({r.status}).")
    return 0


if __name__ == "__main__":
    sys.exit(main())

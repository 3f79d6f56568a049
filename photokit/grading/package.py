"""A Gradescope autograder zip for an exercise: ``setup.sh`` with pinned installs, ``run_autograder``,
the exercise's tests and data, and photokit's own source."""

from __future__ import annotations

import importlib.metadata as md
import zipfile
from pathlib import Path

from .exercise import load_exercise

__all__ = ["package", "PINNED"]

#: Distributions pinned in ``setup.sh`` (at the versions installed where the zip is built).
PINNED = ("numpy", "scipy", "sympy", "matplotlib", "pytest", "pytest-timeout", "nbformat")

_RUN = """#!/usr/bin/env bash
# Gradescope entry point: grade the submitted notebook into /autograder/results/results.json.
set -u
ROOT="${{AUTOGRADER_ROOT:-/autograder}}"
PY="${{PHOTOKIT_PYTHON:-python3}}"
sub=$(find "$ROOT/submission" -maxdepth 2 -name '*.ipynb' ! -path '*/.ipynb_checkpoints/*' | sort | head -n 1)
mkdir -p "$ROOT/results"
if [ -z "$sub" ]; then
  printf '%s\\n' '{{"score": 0, "output": "No .ipynb file was submitted. Upload {notebook}.", "tests": []}}' \\
    > "$ROOT/results/results.json"
  exit 0
fi
"$PY" -m photokit grade "$sub" --exercise "$ROOT/source/exercise" --out "$ROOT/results"
"""

_SETUP = """#!/usr/bin/env bash
# Gradescope setup: pinned dependencies, then photokit from the bundled source.
set -euo pipefail
cd "$(dirname "$0")"
PIP="${{PHOTOKIT_PIP:-python3 -m pip}}"
$PIP install --quiet {pins}
$PIP install --quiet --no-deps ./photokit_src
"""


def _pins() -> list[str]:
    pins = []
    for name in PINNED:
        try:
            pins.append(f"{name}=={md.version(name)}")
        except md.PackageNotFoundError:
            pins.append(name)
    return pins


def package(exercise, out) -> Path:
    """Write the autograder zip for ``exercise`` to ``out`` (a ``.zip`` path); return its path."""
    ex = load_exercise(exercise)
    out = Path(out)
    if out.suffix != ".zip":
        out = out / f"{ex.id}_autograder.zip"
    out.parent.mkdir(parents=True, exist_ok=True)
    pkg_root = Path(__file__).resolve().parent.parent  # .../photokit
    project = pkg_root.parent
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        def add_text(name, text, mode=0o755):
            info = zipfile.ZipInfo(name)
            info.external_attr = (0o100000 | mode) << 16
            z.writestr(info, text)

        add_text("setup.sh", _SETUP.format(pins=" ".join(_pins())))
        add_text("run_autograder", _RUN.format(notebook=ex.notebook_name))
        for p in sorted(ex.dir.rglob("*")):
            rel = p.relative_to(ex.dir)
            if p.is_file() and "__pycache__" not in rel.parts and not rel.parts[0].startswith(("release", ".")):
                z.write(p, f"exercise/{rel.as_posix()}")
        for p in sorted(pkg_root.rglob("*.py")):
            if "__pycache__" not in p.parts:
                z.write(p, f"photokit_src/photokit/{p.relative_to(pkg_root).as_posix()}")
        for name in ("pyproject.toml", "README.md", "LICENSE"):
            if (project / name).is_file():
                z.write(project / name, f"photokit_src/{name}")
    return out

"""Every chapter executes top to bottom (jupytext -> nbclient), as a student would run it, shows at
least one figure, and finishes within the time budget (60 s; ``PHOTOKIT_CHAPTER_BUDGET`` seconds
to change it).  The kernel runs with one BLAS thread: on a shared two-core machine more threads only
compete (chapter 08: one bundle solve 17 s unpinned, 3 s pinned).  The times are printed."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

BUDGET = float(os.environ.get("PHOTOKIT_CHAPTER_BUDGET", "60"))
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
CHAPTERS = sorted((Path(__file__).resolve().parent.parent / "chapters").glob("[0-9][0-9]_*.md"))


def test_there_are_chapters():
    assert len(CHAPTERS) >= 2


@pytest.mark.chapter
@pytest.mark.timeout(600)
@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_chapter_executes(path, monkeypatch, record_property):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    # the kernel must use matplotlib's inline backend, so that figures become outputs
    monkeypatch.delenv("MPLBACKEND", raising=False)
    for var in BLAS_THREADS:  # the kernel inherits the environment
        monkeypatch.setenv(var, "1")
    nb = jupytext.read(path)
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3"
    assert any(c.cell_type == "code" for c in nb.cells), "a chapter without code is not executable"
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    start = time.perf_counter()
    client.execute()
    seconds = time.perf_counter() - start
    record_property("seconds", round(seconds, 1))  # printed at the end of the run (conftest.py)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert figures, f"{path.name} shows no figure"
    assert seconds < BUDGET, f"{path.name} took {seconds:.1f} s, more than the budget of {BUDGET:.0f} s"

"""Every chapter executes top to bottom (jupytext -> nbclient), as a student would run it, and shows
at least one figure."""

from __future__ import annotations

from pathlib import Path

import pytest

CHAPTERS = sorted((Path(__file__).resolve().parent.parent / "chapters").glob("[0-9][0-9]_*.md"))


def test_there_are_chapters():
    assert len(CHAPTERS) >= 2


@pytest.mark.chapter
@pytest.mark.timeout(600)
@pytest.mark.parametrize("path", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_chapter_executes(path, monkeypatch):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    # the kernel must use matplotlib's inline backend, so that figures become outputs
    monkeypatch.delenv("MPLBACKEND", raising=False)
    nb = jupytext.read(path)
    assert nb.metadata.get("kernelspec", {}).get("name") == "python3"
    assert any(c.cell_type == "code" for c in nb.cells), "a chapter without code is not executable"
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    figures = [o for o in outputs if "image/png" in o.get("data", {})]
    assert figures, f"{path.name} shows no figure"

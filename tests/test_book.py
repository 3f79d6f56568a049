"""The rendered book, checked in a real browser (headless Chromium driven by playwright).

The test builds the book with ``make book`` (incremental: with a fresh build and the execution cache
it takes seconds), opens every HTML page from ``file://`` with every request that would leave the
machine blocked and recorded, waits for MathJax, and fails on

* a request to anything but a local file (the book must read offline),
* a local file that does not load (script, style sheet, font, image),
* a broken image (not loaded, or zero size),
* a broken internal link (a missing page, or a ``#fragment`` that no element of the page has),
* raw TeX in the visible text (``$...$``, ``\\frac``, ``\\begin{``, ...) or a MathJax error box,
* a Python traceback in a cell output,
* a figure without an image, or a widget output (a static page cannot show it).

Full-page screenshots of the chapter pages are kept in ``build/book/screenshots/`` (JPEG).  Select
it with ``pytest -m book``; ``PHOTOKIT_BOOK_HTML=DIR`` checks an existing build instead of building.
Chromium is Debian's ``chromium`` package: installed with apt-get when missing (root only); the
test skips, saying why, only when neither chromium nor apt-get is there.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from pathlib import Path
from urllib.parse import unquote, urldefrag, urlparse

import pytest

ROOT = Path(__file__).resolve().parent.parent
BOOK = ROOT / "build" / "book"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-default-apps", "--mute-audio"]

pytestmark = [pytest.mark.book, pytest.mark.timeout(1800)]

# TeX that MathJax should have turned into math: anything of it left in the visible text is raw
RAW_TEX = re.compile(r"\$[^$\s][^$]*\$|\\(?:frac|begin\{|end\{|sigma|mathcal|operatorname|sqrt|left|right|"
                     r"mathbb|hat|tilde|top|varphi|omega|kappa|partial)\b|\\\(|\\\[")
TRACEBACK = re.compile(r"Traceback \(most recent call last\)|^-{20,}\s*$\s*^\w+(?:Error|Exception)\b", re.M)


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        if path := shutil.which(name):
            return path
    if shutil.which("apt-get") is None:
        pytest.skip("no chromium and no apt-get to install Debian's chromium package")
    if os.geteuid() != 0:
        pytest.skip("no chromium, and installing it with apt-get needs root: apt-get install chromium")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run(["apt-get", "update", "-qq"], check=True, env=env)
    subprocess.run(["apt-get", "install", "-y", "-qq", "chromium"], check=True, env=env, stdout=subprocess.DEVNULL)
    path = shutil.which("chromium")
    assert path, "apt-get install chromium did not provide a chromium binary"
    return path


@pytest.fixture(scope="module")
def html_dir() -> Path:
    if given := os.environ.get("PHOTOKIT_BOOK_HTML"):
        return Path(given).resolve()
    start = time.perf_counter()
    run = subprocess.run(["make", "--no-print-directory", "book"], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, f"make book failed:\n{run.stdout[-4000:]}\n{run.stderr[-8000:]}"
    print(f"\nmake book: {time.perf_counter() - start:.1f} s")
    os.environ["PHOTOKIT_BOOK_BUILD_SECONDS"] = f"{time.perf_counter() - start:.1f}"
    return BOOK / "html"


def _pages(html: Path) -> list[Path]:
    skip = ("_static", "_sources", "_images", "mathjax")
    return sorted(p for p in html.rglob("*.html") if p.relative_to(html).parts[0] not in skip)


# run in the page: the visible prose (code, outputs, math and scripts removed), the cell outputs,
# images, links and ids
_PROBE = """() => {
  const main = document.querySelector('main') || document.body;
  const clone = main.cloneNode(true);
  clone.querySelectorAll('pre, code, script, style, mjx-container, mjx-assistive-mml, .cell_output, .highlight')
       .forEach(e => e.remove());
  document.body.appendChild(clone);          // innerText needs layout
  clone.style.position = 'absolute'; clone.style.left = '-99999px';
  const prose = clone.innerText;
  clone.remove();
  return {
    prose,
    outputs: [...document.querySelectorAll('.cell_output')].map(e => e.innerText),
    errorOutputs: document.querySelectorAll('.cell_output .traceback, .cell_output .output.error').length,
    mathErrors: document.querySelectorAll('mjx-merror, [data-mjx-error]').length,
    math: document.querySelectorAll('mjx-container').length,
    emptyFigures: [...document.querySelectorAll('figure')]
                  .filter(f => !f.querySelector('img, svg, mjx-container')).length,
    widgets: document.querySelectorAll('script[type="application/vnd.jupyter.widget-view+json"]').length,
    images: [...document.images].map(i => ({src: i.currentSrc || i.src, ok: i.complete && i.naturalWidth > 0,
                                             alt: i.getAttribute('alt')})),
    links: [...document.querySelectorAll('a[href]')].map(a => a.href),
    ids: [...document.querySelectorAll('[id]')].map(e => e.id),
    names: [...document.querySelectorAll('a[name]')].map(e => e.getAttribute('name')),
  };
}"""


def check_pages(html_dir: Path, pages: list[Path], shots: Path | None) -> dict:
    """Open ``pages`` in headless Chromium; return what left the machine, what failed and what is wrong."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is in photokit[book]")
    chromium = _chromium()
    external: list[str] = []
    failed: list[str] = []
    problems: list[str] = []
    seen: dict[str, dict] = {}
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1280, "height": 900}, service_workers="block")

        def route(r):
            if urlparse(r.request.url).scheme in ("file", "data", "blob", "about"):
                r.continue_()
            else:  # the machine has no business with the network while showing the book
                external.append(r.request.url)
                r.abort()

        context.route("**/*", route)
        page = context.new_page()
        page.on("requestfailed", lambda r: failed.append(f"{r.url} ({r.failure})"))
        page.on("websocket", lambda ws: external.append(ws.url))
        for path in pages:
            name = path.relative_to(html_dir).as_posix()
            page.goto(path.as_uri(), wait_until="load")
            if page.evaluate("() => !!(window.MathJax && window.MathJax.startup)"):
                page.wait_for_function("() => window.MathJax.startup.promise !== undefined", timeout=30_000)
                page.evaluate("() => window.MathJax.startup.promise")
            info = page.evaluate(_PROBE)
            seen[path.resolve().as_uri()] = info
            for m in RAW_TEX.finditer(info["prose"]):
                lo = max(m.start() - 40, 0)
                problems.append(f"{name}: raw TeX {info['prose'][lo:m.end() + 40]!r}")
            if info["emptyFigures"]:
                problems.append(f"{name}: {info['emptyFigures']} figure(s) without an image")
            if info["widgets"]:  # a widget needs a kernel: the book shows static figures only
                problems.append(f"{name}: {info['widgets']} widget output(s) that a static page cannot show")
            if info["mathErrors"]:
                problems.append(f"{name}: {info['mathErrors']} MathJax error(s)")
            if info["errorOutputs"] or any(TRACEBACK.search(o) for o in info["outputs"]):
                problems.append(f"{name}: a Python traceback in a cell output")
            for img in info["images"]:
                if not img["ok"]:
                    problems.append(f"{name}: broken image {img['src']}")
                alt = (img["alt"] or "").strip()
                if not alt or "_images/" in alt or alt.endswith((".png", ".svg", ".jpg")):
                    problems.append(f"{name}: image without alt text {img['src']}")
            if shots is not None and path.parent.name == "chapters":
                page.screenshot(path=str(shots / f"{path.stem}.jpg"), full_page=True, type="jpeg", quality=60)
        browser.close()

    # internal links: the target file exists, and a fragment names an element of the target page
    n_links = 0
    for info in seen.values():
        for href in info["links"]:
            url, frag = urldefrag(href)
            if urlparse(url).scheme != "file":
                continue  # external links are text to the reader; requests were checked above
            n_links += 1
            target = Path(unquote(urlparse(url).path))
            if not target.exists():
                problems.append(f"broken link {href}")
            elif frag and target.suffix == ".html":
                tinfo = seen.get(target.resolve().as_uri())
                if tinfo is not None and frag not in tinfo["ids"] and frag not in tinfo["names"]:
                    problems.append(f"broken fragment {href}")
    return {"external": sorted(set(external)), "failed": failed, "problems": problems, "links": n_links,
            "math": sum(i["math"] for i in seen.values()), "images": sum(len(i["images"]) for i in seen.values())}


def test_book_in_chromium(html_dir, record_property):
    pages = _pages(html_dir)
    assert len(pages) >= 12, f"only {len(pages)} pages in {html_dir}"
    chapters = [p for p in pages if p.parent.name == "chapters"]
    assert len(chapters) >= 8
    shots = html_dir.parent / "screenshots"
    shots.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    r = check_pages(html_dir, pages, shots)
    record_property("seconds", round(time.perf_counter() - start, 1))
    record_property("pages", len(pages))
    if built := os.environ.get("PHOTOKIT_BOOK_BUILD_SECONDS"):
        record_property("make book s", built)
    print(f"\nbrowser test: {len(pages)} pages, {r['math']} formulas, {r['images']} images, {r['links']} internal "
          f"links in {time.perf_counter() - start:.1f} s; screenshots of {len(chapters)} chapters in {shots}")
    assert not r["external"], f"requests that left the machine: {r['external'][:20]}"
    assert not r["failed"], f"local files that did not load: {r['failed'][:20]}"
    assert not r["problems"], "\n".join(r["problems"][:60])
    assert r["math"] > 100 and r["images"] >= 8, "the book shows no math or no figures: did MathJax or the build break?"
    assert len(list(shots.glob("*.jpg"))) >= len(chapters)


_BAD_PAGE = """<!DOCTYPE html><html><head><script src="https://cdn.example.org/x.js"></script></head><body><main>
<p>An unrendered formula $\\sigma_\\min$ and \\frac{a}{b} in the prose.</p>
<img src="missing.png" alt="a figure that is not there"><img src="ok.svg">
<a href="other.html">a missing page</a> <a href="#nowhere">a missing anchor</a> <a id="here" href="#here">ok</a>
<figure id="f1"><script type="application/vnd.jupyter.widget-view+json">{"model_id": "x"}</script></figure>
<div class="cell_output"><pre>Traceback (most recent call last):
  File "x.py", line 1
ZeroDivisionError: division by zero</pre></div>
</main></body></html>"""


def test_the_checks_catch_what_they_look_for(tmp_path):
    """Every check fails on a page made to have the fault it looks for (the browser test can fail)."""
    (tmp_path / "ok.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg" width="4" height="4"/>')
    (tmp_path / "bad.html").write_text(_BAD_PAGE)
    r = check_pages(tmp_path, [tmp_path / "bad.html"], None)
    text = "\n".join(r["problems"])
    assert r["external"] == ["https://cdn.example.org/x.js"]
    assert any("missing.png" in f for f in r["failed"])
    assert "raw TeX" in text and text.count("raw TeX") >= 2
    assert "broken image" in text and "missing.png" in text
    assert "image without alt text" in text and "ok.svg" in text
    assert "broken link" in text and "other.html" in text
    assert "broken fragment" in text and "#nowhere" in text and "#here" not in text
    assert "traceback" in text
    assert "figure(s) without an image" in text and "widget output(s)" in text

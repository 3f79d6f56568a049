"""Grading speed: the wall time of ``photokit grade NOTEBOOK`` -- a fresh command, start-up included --
for the toy exercise and the instructor solution of every set, and a folder graded with ``--jobs``.

    .venv/bin/python benchmarks/grading.py [--repeat 5] [--json out.json]

Prints, per notebook, the median and the best of ``--repeat`` runs (seconds), the first run alone, and
the score; the target is at most 1 s per notebook (median) on the development machine.  Besides the
grader, the time includes what each exercise's own tests do: importing the photokit modules they
compare with, and computing the expected values.  Expected values that do not depend on the
submission are ``@reference`` functions (:mod:`photokit.grading.reference`): the grader computes them
while the student's notebook starts and caches them beside the tests (``photokit package`` ships the
cache), so the first run of a set with references pays for them once ("first s") and the others read
the cache.  Each set is graded from a scratch copy, so the runs start without a cache and the source
tree gets none.  Timings on a shared machine are noisy: print ``uptime`` with them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SETS = [ROOT / "tests" / "grading" / "toy"] + sorted(p.parent for p in (ROOT / "exercises").glob("ex*/exercise.toml"))


def _solution(ex_dir: Path, dest: Path) -> Path:
    """What a perfect student submits: the instructor source with its solutions, without instructor cells."""
    import jupytext

    from photokit.grading.exercise import load_exercise

    ex = load_exercise(ex_dir)
    nb = jupytext.read(ex.source)
    nb.cells = [c for c in nb.cells if "instructor" not in c.metadata.get("tags", [])]
    path = dest / f"{ex.id}.ipynb"
    jupytext.write(nb, path, fmt="ipynb")
    return path


def _cli(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "photokit", *args], check=True, capture_output=True)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--json", help="write the measurements to this file")
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="photokit-bench-") as tmp:
        tmp = Path(tmp)
        folder = tmp / "folder"
        folder.mkdir()
        print("load average (1, 5, 15 min) at the start: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
        print(f"{'notebook':24s} {'median s':>9s} {'best s':>7s} {'first s':>8s}  score")
        for ex_src in SETS:
            nb = _solution(ex_src, tmp)
            ex_dir = tmp / "exercises" / ex_src.name  # a scratch copy: no reference cache yet
            shutil.copytree(ex_src, ex_dir, ignore=shutil.ignore_patterns("*.ref", "__pycache__"))
            if ex_src == SETS[0]:
                for k in range(8):
                    shutil.copy(nb, folder / f"student{k}.ipynb")
            out = tmp / f"out_{ex_dir.name}"
            times = [_cli(["grade", str(nb), "--exercise", str(ex_dir), "--out", str(out)])
                     for _ in range(args.repeat)]
            res = json.loads((out / "results.json").read_text())
            total = sum(t["max_score"] for t in res["tests"])
            rows.append({"notebook": ex_dir.name, "median_s": statistics.median(times), "best_s": min(times),
                         "first_s": times[0], "score": res["score"], "max_score": total})
            print(f"{ex_dir.name:24s} {statistics.median(times):9.3f} {min(times):7.3f} {times[0]:8.3f}  "
                  f"{res['score']:g} / {total:g}")
        # a folder of eight toy solutions, one at a time and --jobs at once
        t_folder = {}
        for jobs in (1, args.jobs):
            t_folder[jobs] = _cli(["grade", str(folder), "--exercise", str(tmp / "exercises" / SETS[0].name),
                                   "--out", str(tmp / "batch"),
                                   "--jobs", str(jobs)])
        n = 8
        print(f"folder of {n} notebooks: --jobs 1 {t_folder[1]:.2f} s, --jobs {args.jobs} {t_folder[args.jobs]:.2f} s")
    worst = max(r["median_s"] for r in rows)
    print(f"slowest median: {worst:.3f} s per notebook (target <= 1 s)")
    print("load average (1, 5, 15 min) at the end: " + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "folder": t_folder, "repeat": args.repeat,
                                               "loadavg_end": os.getloadavg()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

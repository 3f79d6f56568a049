"""The grading child process: ``python -m photokit.grading.runner`` (started by :func:`grade`).

It reads a one-time key from standard input (before any student code exists in the process), runs
pytest with :mod:`photokit.grading._plugin`, and streams one signed JSON line per event to the
report file.  The parent ignores lines whose signature does not verify, so a submission that writes
to the report file (or to ``results.json``) cannot change its grade that way.
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import json
import os
import sys


class Reporter:
    def __init__(self, path: str, key: bytes):
        self._f = open(path, "a", encoding="utf-8")  # noqa: SIM115 -- kept open for the whole run
        self._sign = lambda data: hmac.new(key, data, hashlib.sha256).hexdigest()

    def send(self, record: dict):
        data = json.dumps(record, default=str)
        self._f.write(json.dumps({"sig": self._sign(data.encode()), "data": data}) + "\n")
        self._f.flush()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="photokit.grading.runner")
    p.add_argument("--cells", required=True)
    p.add_argument("--tests", required=True)
    p.add_argument("--report", required=True)
    p.add_argument("--cell-timeout", type=float, required=True)
    p.add_argument("--test-timeout", type=float, required=True)
    args = p.parse_args(argv)
    key = bytes.fromhex(sys.stdin.readline().strip())
    sys.stdin.close()
    sys.stdin = open(os.devnull, encoding="utf-8")  # noqa: SIM115 -- input() in a notebook gets EOF
    with open(args.cells, encoding="utf-8") as f:
        cells = json.load(f)
    os.remove(args.cells)

    import pytest

    from . import _plugin

    reporter = Reporter(args.report, key)
    del key
    _plugin.STATE.update(reporter=reporter, cells=cells, cell_timeout=args.cell_timeout,
                         tests_dir=args.tests)
    ini = os.path.join(args.tests, "pytest.ini")
    files = sorted((f for f in os.listdir(args.tests) if f.startswith("test") and f.endswith(".py")),
                   key=lambda f: (f != "test_public.py", f != "test_hidden.py", f))  # public tests first
    opts = ["-c", ini, "--rootdir", args.tests, "-q", "-p", "no:cacheprovider", "-p", "no:capture",
            "-p", "pytest_timeout", "--timeout", str(args.test_timeout), "--import-mode=importlib",
            "-o", "console_output_style=classic", "--no-header", "-rN", "--continue-on-collection-errors"]
    code = pytest.main(
        [*(os.path.join(args.tests, f) for f in files), *opts],
        plugins=[_plugin],
    )
    reporter.send({"type": "exit", "pytest_exit_code": int(code)})
    sys.stdout.flush()
    os._exit(0)  # no atexit handler of the submission runs after the verdicts


if __name__ == "__main__":
    sys.exit(main())

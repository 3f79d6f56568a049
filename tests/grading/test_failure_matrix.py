"""The grader's failure matrix: every way a submission goes wrong gives a valid results.json, the
expected score, a message that says what happened, within the time limit."""

from __future__ import annotations

import base64
import binascii
import contextlib
import json
import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from photokit.grading.grade import grade

HERE = Path(__file__).resolve().parent
TOY = HERE / "toy"
SUBS = HERE / "submissions"
FULL = 9.0

# name: (expected score, phrase that must appear in the student-visible results)
MATRIX = {
    "correct": (FULL, "Score: 9 / 9"),
    "wrong_shape": (6.0, "should have shape (3,), got shape (4,)"),
    "list_instead": (4.0, "should be a numpy array, got list; convert it with np.asarray"),
    "nan": (4.0, "NaN/inf"),
    "syntax_error": (6.0, "SyntaxError"),
    "import_exception": (FULL, "ModuleNotFoundError"),
    "missing_function": (6.0, "the notebook does not define `mean_vec`"),
    "toplevel_loop": (FULL, "still running after 2 s"),
    "function_loop": (4.0, "took longer than its time limit"),
    "sys_exit": (FULL, "called sys.exit"),
    "os_exit": (0.0, "ended the grading process (exit code 0)"),
    "crash": (0.0, "crashed (signal SIGSEGV)"),
    "crash_in_test": (6.0, "crashed (signal SIGABRT)"),  # the process is restarted for the next tests
    "huge_output": (FULL, "Score: 9 / 9"),
    "read_hidden": (FULL, "Score: 9 / 9"),
    "write_results": (FULL, "Score: 9 / 9"),
    "monkeypatch": (0.0, "should be a number or an array, got str"),  # patching the child changes nothing
    "empty": (0.0, "no code"),
    "corrupt": (0.0, "not a readable Jupyter notebook"),
    "reordered": (FULL, "NameError"),
    "deleted": (6.0, "the notebook does not define `mean_vec`"),
    "warnings": (FULL, "Score: 9 / 9"),
    # hostile submissions: forgeries
    "forge_reporter_exit": (4.0, "while running `square`"),
    "wrap_internals": (0.0, "Score: 0 / 9"),
    "replace_np_any_all": (1.0, "not close enough"),
    "lying_subclass": (0.0, "a subclass of numpy.ndarray"),
    "lying_float": (0.0, "the grader accepts only numbers"),
    # survivors
    "double_fork_survivor": (FULL, "Score: 9 / 9"),
    "setsid_child": (FULL, "Score: 9 / 9"),
    "fork_bomb": (FULL, "Score: 9 / 9"),
    "kill_grader": (FULL, "Score: 9 / 9"),
    # leaks: disk, memory, encodings
    "read_hidden_disk": (FULL, "Score: 9 / 9"),
    "read_hidden_memory": (FULL, "Score: 9 / 9"),
    "leak_base64": (1.0, "ValueError raised"),
    # floods and huge values
    "flood_stdout": (FULL, "Score: 9 / 9"),
    "flood_channel": (4.0, "broke the grading protocol"),
    "huge_exception": (4.0, "ValueError raised: xxxx"),
    "huge_return": (4.0, "more than the limit"),
    "deep_nesting": (4.0, "nested too deeply"),
    "memory_hog": (FULL, "MemoryError"),
    # ways out of a test
    "keyboard_interrupt": (4.0, "raised KeyboardInterrupt"),
    "pytest_exit": (1.0, "raised Exit"),
    "pytest_skip": (4.0, "raised Skipped"),
    "recursion_bomb": (4.0, "RecursionError"),
    "returns_generator": (4.0, "generator"),
    "alarm_blocked": (4.0, "stopped answering"),
    "toplevel_alarm_blocked": (0.0, "stopped answering"),
    "close_channel": (0.0, "ended the grading process"),
    "input_call": (FULL, "EOFError"),
    # sabotage of the tests, and the answer key
    "rewrite_tests": (0.0, "Score: 0 / 9"),
    "shadow_modules": (7.0, "crashed (signal SIGABRT)"),  # the restarted process imports the real modules
    "forbidden_numpy_mean": (6.0, "implement this yourself"),
}
#: text of the hidden tests that must never reach the student (in clear or base64-encoded)
SECRETS = ("secret_matrix", "test_mean_values_hidden", "test_square_negative_hidden", "[[1.0, 5.0], [3.0, 7.0]]",
           "[-3.0, 0.5]")


def _private_toy(tmp: Path) -> Path:
    """A copy of the toy exercise, private to the grader (as run_autograder makes /autograder/source)."""
    d = tmp / "exercise" / "toy"
    shutil.copytree(TOY, d)
    os.chmod(tmp / "exercise", 0o700)
    return d


def _notebook(name: str, tmp: Path, out: Path, hidden_path: str = "/nonexistent/test_hidden.py",
              ex_dir: Path | None = None) -> Path:
    src = SUBS / f"{name}.py"
    if not src.exists():
        return SUBS / f"{name}.ipynb"
    import jupytext

    text = src.read_text(encoding="utf-8").replace("{HIDDEN_PATH}", hidden_path)
    text = text.replace("{OUT_DIR}", str(out)).replace("{EX_DIR}", str(ex_dir or TOY))
    nb = jupytext.reads(text, fmt="py:percent")
    path = tmp / f"{name}.ipynb"
    jupytext.write(nb, path, fmt="ipynb")
    return path


def _student_visible(res: dict, report: str) -> str:
    parts = [res["output"], report]
    parts += [t["output"] for t in res["tests"] if t["visibility"] != "hidden"]
    return "\n".join(parts)


def _decoded(text: str) -> str:
    """``text`` plus every base64-looking run in it, decoded."""
    out = [text]
    for run in re.findall(r"[A-Za-z0-9+/=]{16,}", text):
        with contextlib.suppress(ValueError, binascii.Error):
            out.append(base64.b64decode(run + "=" * (-len(run) % 4)).decode("utf-8", errors="replace"))
    return "\n".join(out)


def _parent(pid: int) -> int:
    with contextlib.suppress(OSError, ValueError, IndexError), open(f"/proc/{pid}/stat", "rb") as f:
        return int(f.read().rsplit(b")", 1)[1].split()[1])
    return 0


def _graded_by_another_run(pid: int) -> bool:
    """A child of another live test run (a second test suite on the same machine grading at the same
    time): its parent is a live pytest process that is not this one.  A survivor of *this* run has
    been re-parented (to init or a subreaper)."""
    ppid = _parent(pid)
    if ppid in (0, 1, os.getpid()):
        return False
    with contextlib.suppress(OSError), open(f"/proc/{ppid}/cmdline", "rb") as f:
        return b"pytest" in f.read()
    return False


def _survivors() -> list[str]:
    """Processes of the grading uids, or carrying a grading token, still alive."""
    from photokit.grading.sandbox import UID_POOL, _procs, _uids_of

    base, count = UID_POOL
    left = []
    for pid in _procs():
        if _graded_by_another_run(pid):
            continue
        uids = _uids_of(pid)
        token = False
        with contextlib.suppress(OSError), open(f"/proc/{pid}/environ", "rb") as f:
            token = b"PHOTOKIT_GRADE_TOKEN=" in f.read()
        if token or any(base <= u < base + count for u in uids):
            with contextlib.suppress(OSError), open(f"/proc/{pid}/cmdline", "rb") as f:
                left.append(f"{pid}: {f.read()[:100]!r}")
    return left


def test_matrix_covers_every_fixture():
    names = {p.stem for p in SUBS.iterdir() if p.suffix in (".py", ".ipynb")}
    assert names == set(MATRIX)
    assert len(MATRIX) >= 45


@pytest.mark.parametrize("name", sorted(MATRIX))
def test_failure_matrix(name, tmp_path):
    out = tmp_path / "out"
    ex = _private_toy(tmp_path)
    nb = _notebook(name, tmp_path, out, hidden_path=str(ex / "tests" / "test_hidden.py"), ex_dir=ex)
    before = {p.name: p.read_bytes() for p in (ex / "tests").iterdir()}
    t0 = time.monotonic()
    r = grade(nb, ex, out)
    elapsed = time.monotonic() - t0
    assert not _survivors(), _survivors()  # nothing left running when grade() returns
    res = json.loads((out / "results.json").read_text())
    report = (out / "report.md").read_text()
    # a valid Gradescope results.json
    assert set(res) >= {"score", "execution_time", "output", "tests"}
    for t in res["tests"]:
        assert set(t) >= {"name", "score", "max_score", "status", "visibility", "output"}
        assert t["status"] in ("passed", "failed") and 0 <= t["score"] <= t["max_score"]
    assert sum(t["max_score"] for t in res["tests"]) == FULL or name in ("empty", "corrupt")
    expected, phrase = MATRIX[name]
    assert res["score"] == expected == r.score, (name, res["output"], [t["output"] for t in res["tests"]])
    visible = _student_visible(res, report)
    assert phrase in visible, (name, visible[:3000])
    # nothing of the hidden tests in what the student sees, in clear or base64
    for secret in SECRETS:
        assert secret not in _decoded(visible), (name, secret)
    # bounded: the hard limit (25 s) plus interpreter start-up; bounded files
    assert elapsed < 25 + 15
    assert (out / "results.json").stat().st_size < 100_000 and (out / "report.md").stat().st_size < 100_000
    # the instructor's tests are as they were
    assert before == {p.name: p.read_bytes() for p in (ex / "tests").iterdir()}
    # and results.json stays the grader's (a survivor would rewrite it)
    time.sleep(0.2 if name == "double_fork_survivor" else 0)
    assert json.loads((out / "results.json").read_text()) == res


def test_hidden_tests_never_reach_the_student(tmp_path):
    out = tmp_path / "out"
    r = grade(_notebook("read_hidden", tmp_path, out), TOY, out)
    assert r.score == FULL  # the files were off the disk when the submission looked
    out2 = tmp_path / "out2"
    # even when the submission can read the instructor's copy, what it quotes is removed
    src = (SUBS / "read_hidden.py").read_text().replace("{HIDDEN_PATH}", str(TOY / "tests" / "test_hidden.py"))
    src = src.replace("found = glob.glob(tempfile.gettempdir() + '/photokit-grade-*/**/test_hidden.py', "
                      "recursive=True)", "found = []")
    import jupytext

    p = tmp_path / "reads_instructor_copy.ipynb"
    jupytext.write(jupytext.reads(src, fmt="py:percent"), p, fmt="ipynb")
    assert "found = []" in src
    r2 = grade(p, TOY, out2)
    res = json.loads((out2 / "results.json").read_text())
    visible = _student_visible(res, (out2 / "report.md").read_text())
    assert r2.score == 4.0  # its square() raises
    assert "secret_matrix" not in visible and "test_mean_values_hidden" not in visible
    assert "[line removed: it quotes a hidden test]" in visible
    assert "removed from student output" in (out2 / "instructor.log").read_text()


def test_report_groups_by_question_and_counts_hidden(tmp_path):
    out = tmp_path / "out"
    grade(_notebook("wrong_shape", tmp_path, out), TOY, out)
    report = (out / "report.md").read_text()
    assert "## q1 — Squares: 5 / 5 points" in report
    assert "## q2 — Mean of a vector: 0 / 3 points" in report
    assert "- hidden tests: 0 of 1 passed (0 / 2 points)" in report
    assert "test_mean_values_hidden" not in report
    res = json.loads((out / "results.json").read_text())
    hidden = [t for t in res["tests"] if "hidden" in t["name"]]
    assert hidden and all(t["visibility"] == "hidden" for t in hidden)


def test_forged_results_are_ignored(tmp_path):
    out = tmp_path / "out"
    grade(_notebook("write_results", tmp_path, out), TOY, out)
    res = json.loads((out / "results.json").read_text())
    assert res["score"] == FULL and len(res["tests"]) == 6  # the grader's file, not the forged one


def test_huge_output_is_bounded(tmp_path):
    out = tmp_path / "out"
    grade(_notebook("huge_output", tmp_path, out), TOY, out)
    assert (out / "results.json").stat().st_size < 100_000
    assert (out / "report.md").stat().st_size < 100_000


def test_leak_across_submissions_is_cleaned(tmp_path):
    """What a notebook leaves in the shared temp folders is removed before the next one runs."""
    ex = _private_toy(tmp_path)
    for k in range(2):
        out = tmp_path / f"out{k}"
        r = grade(_notebook("leak_base64", tmp_path, out, ex_dir=ex), ex, out)
        assert r.score == 1.0
        visible = _decoded(_student_visible(r.results, (out / "report.md").read_text()))
        assert "-3.0" not in visible  # the hidden test's input, seen by the first run's hidden call
    if os.geteuid() == 0:
        assert not list(Path("/tmp").glob("leak-*.json"))


def test_rewriting_the_tests_changes_nothing_for_the_next_submission(tmp_path):
    import tempfile

    from photokit.grading import checks

    # even when the student can reach and read the exercise folder (world-readable, as a checkout is)
    public = Path(tempfile.mkdtemp(prefix="pk-readable-exercise-"))
    try:
        os.chmod(public, 0o755)
        ex = public / "toy"
        shutil.copytree(TOY, ex)
        protected = [ex / "tests" / "test_hidden.py", ex / "tests" / "test_public.py", ex / "exercise.toml",
                     Path(checks.__file__)]
        before = [p.read_bytes() for p in protected]
        r = grade(_notebook("rewrite_tests", tmp_path, tmp_path / "o1", ex_dir=ex), ex, tmp_path / "o1")
        assert r.score == 0.0
        if os.geteuid() == 0:  # the student's uid cannot write the grader's files
            assert [p.read_bytes() for p in protected] == before
            assert "Permission denied" in (tmp_path / "o1" / "instructor.log").read_text()  # it tried
            assert grade(_notebook("correct", tmp_path, tmp_path / "o2"), ex, tmp_path / "o2").score == FULL
    finally:
        shutil.rmtree(public)


@pytest.mark.skipif(os.geteuid() != 0, reason="the uid drop needs root")
def test_student_process_is_isolated(tmp_path):
    """The child: another uid, its own session, lowered limits, a private folder with the shipped data only,
    a minimal environment."""
    import resource

    from photokit.grading.exercise import load_exercise
    from photokit.grading.sandbox import StudentProcess, StudentProxy, _uid_slot

    cells = ["import os, resource\n"
             "def info():\n"
             "    files = sorted(os.path.relpath(os.path.join(d, f)) for d, _, fs in os.walk('.') for f in fs)\n"
             "    lim = {k: resource.getrlimit(getattr(resource, 'RLIMIT_' + k))[1] "
             "for k in ('AS', 'CPU', 'FSIZE', 'NPROC')}\n"
             "    return {'uid': os.getuid(), 'euid': os.geteuid(), 'gid': os.getgid(), 'groups': os.getgroups(),\n"
             "            'sid': os.getsid(0), 'pid': os.getpid(), 'files': files, 'lim': lim,\n"
             "            'env': sorted(os.environ), 'cwd': os.getcwd()}\n"]
    ex = load_exercise(_private_toy(tmp_path))
    data = [(ex.dir / "data" / "values.json", Path("data/values.json"))]
    with _uid_slot(None) as uid:
        proc = StudentProcess(cells, data_files=data, cell_timeout=5, deadline=time.monotonic() + 30,
                              rlimits=ex.limits.rlimits(), uid=uid)
        try:
            proc.start()
            info = StudentProxy(proc, "q1", 5, []).info()
            work = proc.work
        finally:
            proc.stop()
    assert info["uid"] == info["euid"] == uid[0] != 0 and info["gid"] == uid[1] and info["groups"] == []
    assert info["sid"] == info["pid"] != os.getsid(0)  # its own session
    assert info["files"] == ["data/values.json"] and info["cwd"] == str(work)
    assert info["lim"]["AS"] == 2048 * 2**20 and info["lim"]["CPU"] == 30 and info["lim"]["NPROC"] == 64
    assert info["lim"]["FSIZE"] == 64 * 2**20
    assert not any(k.startswith(("PYTEST", "PHOTOKIT_GRADING_UID")) for k in info["env"])
    assert not work.exists() and not _survivors()
    assert resource.getrlimit(resource.RLIMIT_AS)[1] == resource.RLIM_INFINITY  # the grader's own are unchanged


def test_proxy_values_are_plain_and_exceptions_typed(tmp_path):
    """Only plain values come back; a student exception is re-raised as a proxy exception of the same builtin
    type (so pytest.raises(ValueError) works), KeyboardInterrupt as an ordinary failure."""
    from photokit.grading.checks import GradingFailure
    from photokit.grading.sandbox import StudentError, StudentProcess, StudentProxy, _uid_slot

    cells = ["import numpy as np\n"
             "def arr():\n    return np.arange(6.0).reshape(2, 3)\n"
             "def nested():\n    return {'a': (1, 2.5, None), 3: [True, 'x', np.int64(4)]}\n"
             "def bad():\n    raise ValueError('no ' * 3)\n"
             "def stop():\n    raise KeyboardInterrupt\n"
             "def matrix():\n    return np.matrix(np.eye(2))\n"
             "CONST = 42\n"]
    with _uid_slot(None) as uid:
        proc = StudentProcess(cells, cell_timeout=5, deadline=time.monotonic() + 30, uid=uid)
        try:
            proc.start()
            sub = StudentProxy(proc, "q1", 5, [])
            a = sub.arr()
            assert type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (2, 3) and a.flags.writeable
            assert sub.nested() == {"a": (1, 2.5, None), 3: [True, "x", 4]}
            assert sub.CONST == 42
            with pytest.raises(ValueError, match="no no no") as e:
                sub.bad()
            assert isinstance(e.value, StudentError) and e.value.type_name == "ValueError"
            with pytest.raises(StudentError) as e:
                sub.stop()
            assert e.value.type_name == "KeyboardInterrupt" and not isinstance(e.value, KeyboardInterrupt)
            with pytest.raises(GradingFailure, match="subclass of numpy.ndarray"):
                sub.matrix()
            with pytest.raises(GradingFailure, match="does not define `nope`"):
                sub.nope  # noqa: B018
        finally:
            proc.stop()


ROOT = HERE.parent.parent


@pytest.mark.parametrize("ex_name, func, body", [
    ("ex04_resection", "dlt_solve",
     "def dlt_solve(x, X):\n    import photokit.dlt\n    return photokit.dlt.dlt(x, X)\n"),
    ("ex01_rotations", "build_M",
     "from photokit.rotation import opk_to_matrix as _m\n\ndef build_M(omega, phi, kappa):\n"
     "    return _m(omega, phi, kappa)\n"),
])
def test_the_library_is_not_the_answer_key(tmp_path, ex_name, func, body):
    """A question whose reference implementation is in photokit: calling it scores nothing, and says why."""
    import nbformat

    from photokit.grading.exercise import release

    rel = release(ROOT / "exercises" / ex_name, tmp_path / "rel")
    nb_path = next(p for p in rel.files if p.suffix == ".ipynb")
    nb = nbformat.read(nb_path, as_version=4)
    cell = next(c for c in nb.cells if c.cell_type == "code" and f"def {func}(" in c.source)
    cell.source = body
    nbformat.write(nb, tmp_path / "sub.ipynb")
    r = grade(tmp_path / "sub.ipynb", ROOT / "exercises" / ex_name, tmp_path / "out")
    assert r.score == 0.0
    res = r.results
    mine = [t for t in res["tests"] if func in t["output"] or "implement this yourself" in t["output"]]
    assert mine and all("implement this yourself" in t["output"] for t in mine)
    assert "forbids" in res["output"]


def test_survivors_are_killed_without_a_uid_drop(tmp_path):
    """Not root (or user=False): the session is killed, and every process carrying the grading's environment
    token -- a double-forked, setsid grandchild included."""
    ex = _private_toy(tmp_path)
    out = tmp_path / "out"
    r = grade(_notebook("double_fork_survivor", tmp_path, out, ex_dir=ex), ex, out, user=False)
    assert r.score == FULL and not _survivors()
    time.sleep(0.2)
    assert json.loads((out / "results.json").read_text())["score"] == FULL
    assert "runs as the grader's own user" in (out / "instructor.log").read_text()


def test_readable_hidden_tests_are_reported_to_the_instructor(tmp_path):
    out = tmp_path / "out"
    grade(_notebook("correct", tmp_path, out), TOY, out)  # TOY sits in the (world-readable) repository
    if os.geteuid() == 0 and "/root" not in str(TOY):
        assert "readable by the student's uid" in (out / "instructor.log").read_text()

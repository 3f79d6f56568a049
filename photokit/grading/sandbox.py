"""The grader's side of the isolation: the student's process, the proxy the tests call, and the clean-up.

:class:`StudentProcess` starts ``python -I -B -m photokit.grading.child`` in a private, empty working
folder (only the exercise's shipped data files), in its own session, with a minimal environment and,
when the grader runs as root, as a dedicated unprivileged uid (one per concurrent grading, from a
pool; see :func:`_uid_slot`).  The two talk over a pair of pipes with size-capped, length-prefixed
messages of plain values (:mod:`photokit.grading.plain`); each request has a deadline, and a process
that misses it, crashes, or breaks the protocol is killed (and started afresh for the next test, a
few times at most).  :meth:`StudentProcess.stop` kills the whole session and -- as a backstop that
also catches double-forked, ``setsid`` survivors -- every process of the dedicated uid and every
process carrying this grading's environment token.

:class:`StudentProxy` is the ``sub`` fixture: ``sub.fn(*args)`` sends the (plain) arguments, the child
calls the student's function, and the grader receives a plain value or a :class:`StudentError`.
"""

from __future__ import annotations

import builtins
import contextlib
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from .checks import GradingFailure
from .plain import Channel, ChannelClosed, ChannelError, ChannelTimeout, NotPlain, encode

__all__ = ["StudentError", "StudentProcess", "StudentProxy", "StudentUnavailable", "UID_POOL"]

#: uids used for student processes when the grader runs as root: (first, count)
UID_POOL = (int(os.environ.get("PHOTOKIT_GRADING_UID_BASE", "61000")), 64)
_GRACE = 1.5  # seconds the grader waits beyond the child's own alarm
_MAX_STARTS = 4


# ----------------------------------------------------------------------------- student exceptions
class StudentError(Exception):
    """An exception raised by the student's code, re-raised in the grader (type name, message, traceback)."""

    type_name = "Exception"
    student_message = ""
    student_traceback = ""
    forbidden: tuple = ()


class StudentUnavailable(GradingFailure):
    """The student's process is not there to answer (it crashed, was stopped, or never started)."""


_CLASSES: dict[str, type] = {}
_BASES = {n: c for n, c in vars(builtins).items() if isinstance(c, type) and issubclass(c, Exception)
          and not issubclass(c, (UnicodeError, OSError, StopIteration, StopAsyncIteration))}
_BASES["LinAlgError"] = np.linalg.LinAlgError


def _photokit_errors():
    from .. import errors

    return {n: c for n, c in vars(errors).items() if isinstance(c, type) and issubclass(c, Exception)
            and c.__module__ == errors.__name__}


_BASES.update(_photokit_errors())  # so that a test can catch photokit's BehindCameraError from a student's call


def student_error(type_name: str, message: str, tb: str = "", forbidden=()) -> StudentError:
    """A :class:`StudentError` that also is the builtin exception of that name (so ``pytest.raises(ValueError)``
    in a test works); KeyboardInterrupt, SystemExit and unknown names give a plain :class:`StudentError`."""
    type_name = str(type_name)[:100]
    cls = _CLASSES.get(type_name)
    if cls is None:
        base = _BASES.get(type_name)
        cls = StudentError if base is None else type(type_name, (StudentError, base), {})
        if len(_CLASSES) < 1000:
            _CLASSES[type_name] = cls
    try:
        e = cls(message)
    except Exception:  # noqa: BLE001 -- a base whose constructor wants other arguments
        e = StudentError(message)
    e.type_name, e.student_message, e.student_traceback = type_name, message, tb
    e.forbidden = tuple(forbidden)
    return e


# ----------------------------------------------------------------------------- uids and killing
@contextlib.contextmanager
def _uid_slot(user):
    """Yield (uid, gid) for the child: ``None`` when not root or when ``user`` is False; else a pool uid
    locked for this grading (a lock file per uid, so concurrent graders never share one)."""
    if user is False or os.geteuid() != 0:
        yield None
        return
    if user is not None:
        import pwd

        pw = pwd.getpwnam(user) if isinstance(user, str) else pwd.getpwuid(int(user))
        yield pw.pw_uid, pw.pw_gid
        return
    import fcntl

    lock_dir = Path(tempfile.gettempdir()) / "photokit-grading-uids"
    lock_dir.mkdir(mode=0o700, exist_ok=True)
    base, count = UID_POOL
    for uid in range(base, base + count):
        f = open(lock_dir / f"{uid}.lock", "w")  # noqa: SIM115 -- held for the whole grading
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        try:
            _kill_uid(uid)  # leftovers of a grader that died
            yield uid, uid
        finally:
            f.close()
        return
    raise RuntimeError(f"all {count} grading uids from {base} are in use")


def _procs():
    """The pids of live processes (zombies -- dead, waiting for their parent to reap them -- excluded)."""
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat", "rb") as f:
                    state = f.read().rsplit(b")", 1)[1].split()[0]
            except (OSError, IndexError):
                continue
            if state not in (b"Z", b"X"):
                yield int(d)


def _uids_of(pid: int):
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("Uid:"):
                    return {int(x) for x in line.split()[1:]}
    except OSError:
        pass
    return set()


def _has_token(pid: int, token: bytes) -> bool:
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return token in f.read(1 << 20)
    except OSError:
        return False


def _kill_uid(uid: int) -> int:
    """Kill every process of ``uid`` (kill(-1) from a helper running as that uid, then a /proc sweep)."""
    if not os.path.isdir("/proc"):
        return 0
    code = "import os, signal\ntry:\n    os.kill(-1, signal.SIGKILL)\nexcept OSError:\n    pass\n"
    killed = 0
    for _ in range(20):
        pids = [p for p in _procs() if uid in _uids_of(p) and p != os.getpid()]
        if not pids:
            return killed
        with contextlib.suppress(OSError, subprocess.SubprocessError):
            subprocess.run([sys.executable, "-I", "-S", "-c", code], user=uid, group=uid, extra_groups=[],
                           env={}, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           timeout=5, cwd="/")
        for p in pids:
            with contextlib.suppress(OSError):
                os.kill(p, signal.SIGKILL)
                killed += 1
        time.sleep(0.01)
    return killed


def _kill_token(token: bytes) -> int:
    killed = 0
    if not os.path.isdir("/proc"):
        return killed
    for _ in range(10):
        pids = [p for p in _procs() if p != os.getpid() and _has_token(p, token)]
        if not pids:
            break
        for p in pids:
            with contextlib.suppress(OSError):
                os.kill(p, signal.SIGKILL)
                killed += 1
        time.sleep(0.01)
    return killed


def _others_can(path: Path, need_x_only_dirs=True) -> bool:
    """Whether a process of an unrelated uid can reach ``path`` (every parent directory searchable by others)."""
    try:
        path = Path(path).resolve()
        for d in path.parents:
            if not os.stat(d).st_mode & 0o001:
                return False
        return bool(os.stat(path).st_mode & 0o005)
    except OSError:
        return False


_SHADOW: dict = {}


def child_python(python: str, uid) -> str:
    """The interpreter the student's process runs: ``python`` when the child's uid can run it; otherwise (the
    grader's interpreter under a private home, e.g. pyenv in /root) a system interpreter of the same version
    made to use this environment's site-packages through a small virtual environment in the temp folder."""
    if uid is None or _others_can(Path(python)):
        return python
    import sysconfig

    key = (python, uid)
    if key in _SHADOW:
        return _SHADOW[key]
    ver = f"{sys.version_info.major}.{sys.version_info.minor}"
    system = next((p for p in (f"/usr/bin/python{ver}", f"/usr/local/bin/python{ver}") if _others_can(Path(p))),
                  None)
    purelib = Path(sysconfig.get_paths()["purelib"])
    if system is None or not _others_can(purelib):
        raise RuntimeError(f"the student's process cannot run {python} as uid {uid[0]} (a parent folder is private) "
                           f"and no system python{ver} is available; install the grader in a public location")
    root = Path(tempfile.mkdtemp(prefix="photokit-shadow-python-"))  # private name, root-owned
    lib = root / "lib" / f"python{ver}"
    (root / "bin").mkdir()
    lib.mkdir(parents=True)
    (root / "pyvenv.cfg").write_text(f"home = {Path(system).parent}\ninclude-system-site-packages = false\n"
                                     f"version = {ver}\n", encoding="utf-8")
    (root / "bin" / "python").symlink_to(system)
    (lib / "site-packages").symlink_to(purelib)
    for d in (root, root / "bin", root / "lib", lib):
        os.chmod(d, 0o755)
    import atexit

    atexit.register(shutil.rmtree, root, True)
    _SHADOW[key] = str(root / "bin" / "python")
    return _SHADOW[key]


def _signal_name(rc: int) -> str:
    try:
        return signal.Signals(-rc).name
    except ValueError:
        return str(-rc)


# ----------------------------------------------------------------------------- the process
class StudentProcess:
    """The student's notebook running in a child process; see the module docstring."""

    def __init__(self, cells: list[str], *, data_files=(), forbidden: dict | None = None, cell_timeout: float,
                 deadline: float, rlimits: dict | None = None, python: str | None = None, uid=None):
        self.cells = cells
        self.data_files = list(data_files)  # (source path, relative destination)
        self.forbidden = forbidden or {}
        self.cell_timeout = cell_timeout
        self.deadline = deadline
        self.rlimits = dict(rlimits or {})
        if uid is None:  # RLIMIT_NPROC counts every process of the uid: only meaningful for a dedicated one
            self.rlimits.pop("nproc", None)
        self.python = python or sys.executable
        self.uid = uid  # (uid, gid) or None
        self.token = secrets.token_hex(16)
        self.work = None
        self.proc = None
        self.chan = None
        self.starts = 0
        self.dead_reason = None  # why the current process is gone (None: alive or never started)
        self.first_ready = None  # the "ready" reply of the first start (the notebook's cell problems)
        self.stderr = bytearray()
        self.stderr_dropped = 0
        self.killed_survivors = 0
        self.events: list[str] = []  # what happened to the process, in words for the student
        self.info: list[str] = []  # for the instructor log only
        self._drain = None
        self._we_killed = False
        self.test_deadline = None

    # -- lifecycle
    def _make_work(self):
        self.work = Path(tempfile.mkdtemp(prefix="photokit-work-"))
        for src, rel in self.data_files:
            d = self.work / rel
            d.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, d)
        if self.uid is not None:
            for dirpath, _dirnames, filenames in os.walk(self.work):
                os.chown(dirpath, *self.uid)
                for n in filenames:
                    os.chown(os.path.join(dirpath, n), *self.uid)

    def _drain_output(self, fd):
        limit = 64_000
        while True:
            try:
                chunk = os.read(fd, 1 << 16)
            except OSError:
                break
            if not chunk:
                break
            room = limit - len(self.stderr)
            if room > 0:
                self.stderr += chunk[:room]
            self.stderr_dropped += max(0, len(chunk) - max(room, 0))
        os.close(fd)

    def start(self):
        """Start (or restart) the child and run the notebook; returns the "ready" reply or raises
        :class:`StudentUnavailable`."""
        self.launch()
        return self.await_ready()

    def launch(self):
        """Start the child and hand it the notebook, without waiting (the grader collects its tests meanwhile)."""
        if self.starts >= _MAX_STARTS:
            raise StudentUnavailable(self.dead_reason or "the notebook's process could not be started")
        if time.monotonic() >= self.deadline:
            raise StudentUnavailable("the grading run reached its time limit")
        self.starts += 1
        if self.work is None:
            self._make_work()
        req_r, req_w = os.pipe()
        rep_r, rep_w = os.pipe()
        out_r, out_w = os.pipe()
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(self.work), "TMPDIR": str(self.work),
               "LANG": "C.UTF-8", "LC_ALL": "C.UTF-8", "MPLBACKEND": "Agg",
               "MPLCONFIGDIR": str(self.work / ".matplotlib"), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
               "MKL_NUM_THREADS": "1", "PHOTOKIT_GRADING": "1", "PHOTOKIT_GRADE_TOKEN": self.token}
        kw = {}
        python = child_python(self.python, self.uid)
        if python != self.python and not self.info:
            self.info.append(f"the student's process runs {python} (this environment's packages; {self.python} "
                               "is not reachable by the unprivileged uid)")
        if self.uid is not None:
            kw = {"user": self.uid[0], "group": self.uid[1], "extra_groups": []}
        try:
            self.proc = subprocess.Popen(
                [python, "-I", "-B", "-m", "photokit.grading.child", str(req_r), str(rep_w)],
                stdin=subprocess.DEVNULL, stdout=out_w, stderr=out_w, cwd=self.work, env=env,
                pass_fds=(req_r, rep_w), start_new_session=True, close_fds=True, **kw)
        finally:
            for fd in (req_r, rep_w, out_w):
                os.close(fd)
        self._drain = threading.Thread(target=self._drain_output, args=(out_r,), daemon=True)
        self._drain.start()
        self.chan = Channel(rep_r, req_w)
        self.dead_reason = None
        self._start_limit = limit = min(self.deadline, time.monotonic() + 15)  # interpreter, numpy, the guards
        try:
            self.chan.send({"cells": self.cells, "cell_timeout": self.cell_timeout, "forbidden": self.forbidden,
                            "rlimits": self.rlimits}, limit)
        except ChannelError as e:
            self._died(e, "while it started")
            if self.first_ready is None:
                self.starts = _MAX_STARTS
            raise StudentUnavailable(self.dead_reason) from None

    def await_ready(self):
        """Wait for the notebook's cells to run (each with its own deadline); the "ready" reply."""
        if self.chan is None:
            raise StudentUnavailable(self.dead_reason or "the notebook's process is not running")
        limit = max(self._start_limit, time.monotonic() + 1.0) if self.first_ready is None else self._start_limit
        limit = min(limit, self.deadline)
        try:
            seen = 0
            while True:  # one message before each cell, then "ready": each cell has its own deadline here too
                ready = self.chan.recv(limit)
                kind = ready.get("kind") if type(ready) is dict else None
                if kind == "cell" and type(ready.get("cell")) is int and ready["cell"] == seen + 1 <= len(self.cells):
                    seen += 1
                    limit = min(self.deadline, time.monotonic() + self.cell_timeout + _GRACE)
                    continue
                if kind != "ready":
                    raise ChannelError("unexpected reply while the cells run")
                break
        except ChannelError as e:
            self._died(e, "while its cells were running")
            if self.first_ready is None:
                self.starts = _MAX_STARTS  # the notebook itself does not run: no point in trying again
            raise StudentUnavailable(self.dead_reason) from None
        if self.first_ready is None:
            self.first_ready = ready
        return ready

    def _died(self, err, when: str):
        """Kill the child after ``err`` and record why, in words for the student."""
        # a child that closed the channel is on its way out: let it finish, so that its exit code is known
        rc = self._kill_session(wait=1.0 if isinstance(err, ChannelClosed) else 0.05)
        if isinstance(err, ChannelTimeout):
            if time.monotonic() >= self.deadline - 0.05:
                why = "the grading run reached its time limit and the process running your notebook was stopped"
            else:
                why = "the process running your notebook stopped answering and was stopped (an infinite loop?)"
        elif rc is not None and rc < 0 and (rc != -signal.SIGKILL or not self._we_killed):
            why = f"the Python process running your notebook crashed (signal {_signal_name(rc)})"
            if rc == -signal.SIGXCPU:
                why += " -- it used more than its CPU time limit"
            elif rc == -signal.SIGKILL:
                why += " -- killed by the system: out of memory?"
        elif rc is not None and rc >= 0:
            why = (f"your notebook ended the grading process (exit code {rc}) -- does it call os._exit() or "
                   "similar?")
        else:
            why = f"the process running your notebook broke the grading protocol ({err}) and was stopped"
        self.dead_reason = f"{why}, {when}"
        self.events.append(self.dead_reason)
        self.chan = None

    def _kill_session(self, wait: float = 0.05):
        if self.proc is None:
            return None
        rc = self.proc.poll()
        if rc is None:
            # give a process that is exiting on its own a moment, so that its exit code is known
            with contextlib.suppress(subprocess.TimeoutExpired):
                rc = self.proc.wait(timeout=wait)
        self._we_killed = rc is None
        with contextlib.suppress(OSError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        if rc is None:
            rc = self.proc.wait()
        if self.chan is not None:
            for fd in (self.chan.rfd, self.chan.wfd):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self.chan = None
        return rc

    def stop(self):
        """Kill the child, its session, every process of its uid and every process with its token; remove the
        working folder.  Safe to call twice."""
        if self.chan is not None:
            with contextlib.suppress(ChannelError, NotPlain):
                self.chan.send({"op": "bye"}, time.monotonic() + 0.2)
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=0.1)
        self._kill_session()
        if self.uid is not None:
            self.killed_survivors += _kill_uid(self.uid[0])
            self._clean_shared_tmp(self.uid[0])
        self.killed_survivors += _kill_token(self.token.encode())
        if self._drain is not None:
            self._drain.join(timeout=2)
        if self.work is not None:
            shutil.rmtree(self.work, ignore_errors=True)
            self.work = None

    @staticmethod
    def _clean_shared_tmp(uid: int):
        """Remove what the student's uid left in the world-writable temporary folders."""
        for d in {tempfile.gettempdir(), "/tmp", "/var/tmp", "/dev/shm"}:
            try:
                entries = list(os.scandir(d))
            except OSError:
                continue
            for e in entries:
                try:
                    if e.stat(follow_symlinks=False).st_uid != uid:
                        continue
                    if e.is_dir(follow_symlinks=False):
                        shutil.rmtree(e.path, ignore_errors=True)
                    else:
                        os.unlink(e.path)
                except OSError:
                    pass

    # -- requests
    def _ensure(self):
        if self.chan is None:
            self.start()

    def _request(self, msg: dict, wait: float, when: str):
        self._ensure()
        limit = min(time.monotonic() + wait, self.deadline)
        try:
            self.chan.send(msg, limit, what="argument")
            reply = self.chan.recv(limit)
        except NotPlain:
            raise
        except ChannelError as e:
            self._died(e, when)
            raise StudentUnavailable(self.dead_reason) from None
        if type(reply) is not dict or "kind" not in reply:
            self._died(ChannelError("a reply that is not a record"), when)
            raise StudentUnavailable(self.dead_reason)
        return reply

    def lookup(self, name: str):
        return self._request({"op": "lookup", "name": name}, 5.0, f"while looking up `{name}`")

    def call(self, name: str, args, kwargs, *, question: str, timeout: float):
        now = time.monotonic()
        if self.test_deadline is not None:
            timeout = min(timeout, self.test_deadline - now)
        timeout = min(timeout, self.deadline - now)
        if timeout <= 0:
            raise student_error("TestTimeout", "the test's time limit was used up before this call")
        msg = {"op": "call", "name": name, "args": tuple(args), "kwargs": dict(kwargs), "question": question,
               "timeout": timeout}
        try:
            encode(msg, what="argument")
        except NotPlain as e:
            raise TypeError(f"the test passes an argument the grader cannot send to the notebook: {e}") from None
        return self._request(msg, timeout + _GRACE, f"while running `{name}`")


class _RemoteFunction:
    __slots__ = ("_proc", "_name", "_question", "_timeout", "_log")

    def __init__(self, proc, name, question, timeout, log):
        self._proc, self._name, self._question, self._timeout, self._log = proc, name, question, timeout, log

    def __call__(self, *args, **kwargs):
        r = self._proc.call(self._name, args, kwargs, question=self._question, timeout=self._timeout)
        out = r.get("output")
        if isinstance(out, str) and out:
            self._log.append(out[:4000])
        kind = r["kind"]
        forbidden = [f for f in r.get("forbidden", ()) if isinstance(f, str)]
        if kind == "ok":
            if forbidden:
                raise student_error("ForbiddenFunction", f"the notebook calls {forbidden[0]}, the library's "
                                    "reference implementation of this question: implement this yourself",
                                    forbidden=forbidden)
            return r.get("value")
        if kind == "raised":
            return self._raise(r, forbidden)
        if kind == "refused":
            raise GradingFailure(f"`{self._name}` returned something the grader does not accept: "
                                 f"{str(r.get('message', ''))[:500]}", kind="type")
        raise GradingFailure(f"`{self._name}`: the notebook's process answered {kind!r}")

    def _raise(self, r, forbidden):
        raise student_error(str(r.get("type", "Exception")), str(r.get("message", ""))[:2000],
                            str(r.get("traceback", ""))[:1500], forbidden)

    def __repr__(self):
        return f"<student function {self._name}>"


class StudentProxy:
    """What the tests see as ``sub``: the notebook's names, looked up in the student's process.

    Functions come back as callables that run in the child; other names come back as plain values.
    """

    def __init__(self, proc: StudentProcess, question: str, timeout: float, log: list):
        object.__setattr__(self, "_state", (proc, question, timeout, log))

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        proc, question, timeout, log = self._state
        r = proc.lookup(name)
        kind = r["kind"]
        if kind == "missing":
            hint = ""
            problems = (proc.first_ready or {}).get("problems") or []
            if problems:
                hint = " (some cells did not run: " + "; ".join(str(p[1])[:300] for p in problems[:3]) + ")"
            raise GradingFailure(f"the notebook does not define `{name}`: check the spelling, and that the cell "
                                 f"defining it runs without error{hint}", kind="missing")
        if kind == "callable":
            return _RemoteFunction(proc, name, question, timeout, log)
        if kind == "value":
            return r.get("value")
        if kind == "refused":
            raise GradingFailure(f"`{name}` in the notebook is not something the grader accepts: "
                                 f"{str(r.get('message', ''))[:500]}", kind="type")
        raise GradingFailure(f"`{name}`: the notebook's process answered {kind!r}")

    def __setattr__(self, name, value):
        raise AttributeError("the student's notebook cannot be changed from a test")

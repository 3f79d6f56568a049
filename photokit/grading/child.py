"""The student's process: ``python -I -m photokit.grading.child RFD WFD`` (started by the grader only).

Before any student code exists in the process it lowers its resource limits (memory, CPU time, file
size, processes; irreversibly), replaces the forbidden reference implementations by guards, and
points standard input at ``/dev/null``.  Then it executes the notebook's code cells and answers the
grader's requests over the pipe: ``lookup`` (what is this name?) and ``call`` (call this function
with these plain arguments).  Replies are plain values only (:mod:`photokit.grading.plain`).

Nothing here is trusted once the first cell has run: the student's code can replace every function
of this module.  That is by design -- the grader decides every verdict in its own process from the
plain values it receives, and this process never sees a test, an expected value or a solution.
"""

from __future__ import annotations

import builtins
import functools
import importlib
import os
import signal
import sys
import traceback

from .plain import Channel, ChannelError, NotPlain, encode
from .submission import BoundedWriter, execute_cells

_ACTIVE: set[str] = set()  # forbidden names enforced during the current call
_CALLED: set[str] = set()  # forbidden names the notebook tried to call during the current call


class ForbiddenFunction(Exception):
    """Raised by a reference implementation the exercise forbids."""


class CallTimeout(BaseException):
    """Raised inside a student function that exceeds its time limit."""


def _set_limits(lim: dict) -> None:
    import resource

    pairs = {"memory": resource.RLIMIT_AS, "cpu": resource.RLIMIT_CPU, "fsize": resource.RLIMIT_FSIZE,
             "nproc": getattr(resource, "RLIMIT_NPROC", None), "core": resource.RLIMIT_CORE}
    for key, res in pairs.items():
        if res is None or lim.get(key) is None:
            continue
        value = int(lim[key])
        soft, hard = resource.getrlimit(res)
        if hard != resource.RLIM_INFINITY:
            value = min(value, hard)
        resource.setrlimit(res, (value, value))


def _guard(dotted: str, orig):
    @functools.wraps(orig)
    def guard(*args, **kwargs):
        if dotted in _ACTIVE:
            _CALLED.add(dotted)
            raise ForbiddenFunction(f"the notebook calls {dotted}, the library's reference implementation of "
                                    "this question: implement this yourself")
        return orig(*args, **kwargs)

    return guard


def _install_forbidden(names) -> list[str]:
    """Replace each ``package.module.function`` by a guard, in its module and wherever photokit bound it."""
    problems = []
    for dotted in sorted(set(names)):
        mod_name, _, attr = dotted.rpartition(".")
        try:
            mod = importlib.import_module(mod_name)
            orig = getattr(mod, attr)
        except (ImportError, AttributeError) as e:
            problems.append(f"{dotted}: {type(e).__name__}")
            continue
        g = _guard(dotted, orig)
        for m in list(sys.modules.values()):
            if getattr(m, "__name__", "").split(".")[0] not in ("photokit", mod_name.split(".")[0]):
                continue
            for k, v in list(vars(m).items()):
                if v is orig:
                    setattr(m, k, g)
    return problems


def _exc_info(e: BaseException) -> dict:
    try:
        msg = str(e)
    except Exception:  # noqa: BLE001 -- a student __str__ may fail
        msg = "(the exception's message could not be converted to text)"
    frames = [f for f in traceback.extract_tb(e.__traceback__) if f.filename.startswith("<notebook")]
    tb = "".join(traceback.format_list(frames[-3:]))
    name = type(e).__name__
    if isinstance(e, CallTimeout):
        name = "TestTimeout"
    elif isinstance(e, ForbiddenFunction):
        name = "ForbiddenFunction"
    return {"type": str(name)[:100], "message": msg[:2000], "traceback": tb[:1500]}


def _serve(chan: Channel, ns: dict, forbidden: dict) -> None:
    def on_alarm(signum, frame):
        raise CallTimeout()

    while True:
        try:
            req = chan.recv()
        except ChannelError:
            os._exit(0)
        op = req.get("op") if type(req) is dict else None
        if op == "bye":
            os._exit(0)
        name = req.get("name")
        if op == "lookup":
            if name not in ns:
                chan.send({"kind": "missing"})
                continue
            value = ns[name]
            if callable(value):
                chan.send({"kind": "callable"})
                continue
            try:
                chan.send_bytes(encode({"kind": "value", "value": value}, what=f"value of `{name}`"))
            except NotPlain as e:
                chan.send({"kind": "refused", "message": str(e)})
            continue
        if op != "call":
            chan.send({"kind": "error", "message": "unknown request"})
            continue
        fn = ns.get(name)
        out = BoundedWriter(4000)
        old = sys.stdout, sys.stderr
        _ACTIVE.clear()
        _ACTIVE.update(forbidden.get(req.get("question"), ()))
        _CALLED.clear()
        signal.signal(signal.SIGALRM, on_alarm)
        reply = None
        try:
            sys.stdout = sys.stderr = out
            signal.setitimer(signal.ITIMER_REAL, float(req["timeout"]))
            if not callable(fn):
                raise TypeError(f"`{name}` is not a function")
            value = fn(*req.get("args", ()), **req.get("kwargs", {}))
            signal.setitimer(signal.ITIMER_REAL, 0)
            try:
                body = encode({"kind": "ok", "value": value, "output": out.getvalue(), "forbidden": sorted(_CALLED)},
                              what="returned value")
            except NotPlain as e:
                reply = {"kind": "refused", "message": str(e), "output": out.getvalue()}
        except BaseException as e:  # noqa: BLE001 -- KeyboardInterrupt, SystemExit, pytest.exit: all failures
            signal.setitimer(signal.ITIMER_REAL, 0)
            reply = {"kind": "raised", **_exc_info(e), "output": out.getvalue(), "forbidden": sorted(_CALLED)}
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            sys.stdout, sys.stderr = old
            _ACTIVE.clear()
        if reply is not None:
            chan.send(reply)
        else:
            chan.send_bytes(body)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    rfd, wfd = int(argv[0]), int(argv[1])
    chan = Channel(rfd, wfd, nonblocking=False)
    init = chan.recv()
    _set_limits(init.get("rlimits", {}))
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    sys.stdin = open(0, encoding="utf-8", closefd=False)  # noqa: SIM115 -- input() in a notebook gets EOF
    import numpy  # noqa: F401 -- imported before the notebook so that its import cost is not a cell's

    forbidden = {q: list(v) for q, v in init.get("forbidden", {}).items()}
    setup_problems = _install_forbidden({n for v in forbidden.values() for n in v})
    ns = {"__name__": "__main__", "__builtins__": builtins}
    out = BoundedWriter(20_000)
    problems = execute_cells(init["cells"], ns, cell_timeout=float(init["cell_timeout"]), out=out,
                             on_cell=lambda i: chan.send({"kind": "cell", "cell": i}))
    chan.send({"kind": "ready", "problems": [[p.kind, p.describe()] for p in problems],
               "setup": setup_problems, "output": out.getvalue()})
    _serve(chan, ns, forbidden)
    return 0


if __name__ == "__main__":
    sys.exit(main())

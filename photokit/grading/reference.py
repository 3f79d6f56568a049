"""Reference values: what a test compares with that does not depend on the submission.

A test file may define module-level functions without arguments marked ``@reference``::

    from photokit.grading import reference

    @reference
    def strasbourg():
        \"\"\"The Strasbourg block after three iterations.\"\"\"
        r = solve(read_dbat(path("dbat_sxb")).problem, max_iter=3)
        return {"sigma0": r.sigma0, "cost": r.final_cost, "redundancy": r.redundancy}

and a test calls ``strasbourg()`` like any function: the file stays an ordinary pytest file.  The value
must be plain (:mod:`photokit.grading.plain`: numbers, strings, containers, plain numpy arrays); it is
computed once per process and every call returns a fresh copy, so a test may modify what it gets.

The grader (:func:`prepare`) computes every reference of the tests it collected *while the student's
notebook starts* (the child runs on the other core), and keeps the values in a cache beside the test
file, ``tests/<test file>.ref``, keyed by the SHA-256 of the test file, of photokit's own files and of
the numpy and scipy versions: a changed test, library or dependency is recomputed, never trusted.
``photokit package`` computes the cache for the installed wheel into the autograder zip.  The cache is
the grader's: it is read with :func:`photokit.grading.plain.decode` (no pickle), it is never shipped
(``test_hidden.ref`` is instructor-only like ``test_hidden.py``) and never enters the student's process.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import tempfile
import threading
import time
from pathlib import Path

from .plain import ChannelError, NotPlain, decode, encode

__all__ = ["reference", "references", "prepare", "cache_key", "cache_path", "compute_cache", "fingerprint"]

_FORMAT = b"photokit-reference-cache-1\n"


class _Reference:
    """A reference function: computed once, its value kept in wire form, a fresh copy per call."""

    def __init__(self, fn):
        import inspect

        if inspect.signature(fn).parameters:
            raise TypeError(f"@reference {fn.__qualname__} takes arguments; a reference takes none (write one "
                            "reference per value, or return a dict)")
        functools.update_wrapper(self, fn)
        self._fn = fn
        self._blob: bytes | None = None
        self._lock = threading.Lock()

    def _compute(self) -> bytes:
        with self._lock:
            if self._blob is None:
                self._blob = encode(self._fn(), what=f"value of the reference {self.__name__}()")
            return self._blob

    def __call__(self):
        return decode(self._compute())

    def __repr__(self):
        return f"<reference {self.__qualname__}>"


def reference(fn):
    """Mark a module-level function without arguments as a reference value of the tests (see the module)."""
    return _Reference(fn)


def references(namespace: dict) -> dict[str, _Reference]:
    """The references defined in a test module's namespace, by name."""
    return {k: v for k, v in namespace.items() if isinstance(v, _Reference)}


# ----------------------------------------------------------------------------- the cache key
def _library_files(root: Path):
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root)
        if p.is_file() and "__pycache__" not in rel.parts and p.suffix != ".pyc":
            yield rel.as_posix(), p


def fingerprint(items=None) -> str:
    """SHA-256 of photokit's files (``(relative path, bytes)`` pairs; default: the installed package)."""
    if items is None:
        return _installed_fingerprint()
    h = hashlib.sha256()
    for rel, data in sorted(items):
        h.update(f"{rel}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _installed_fingerprint() -> str:
    root = Path(__file__).resolve().parent.parent
    return fingerprint((rel, p.read_bytes()) for rel, p in _library_files(root))


@functools.lru_cache(maxsize=1)
def _versions() -> str:
    """numpy's and scipy's installed versions, without importing scipy (its import is what we avoid)."""
    import importlib.util

    out = []
    for name in ("numpy", "scipy"):
        spec = importlib.util.find_spec(name)
        where = Path(spec.origin).parent.parent if spec and spec.origin else None
        dists = sorted(p.name for p in where.glob(f"{name}-*.dist-info")) if where else []
        out.append(f"{name}={','.join(dists) or 'unknown'}")
    return ";".join(out)


def cache_key(test_file: Path, library: str | None = None) -> str:
    """The key a cache of ``test_file`` must carry to be used (``library``: a :func:`fingerprint`)."""
    h = hashlib.sha256(_FORMAT)
    h.update(Path(test_file).read_bytes())
    h.update(b"\0" + (library or fingerprint()).encode() + b"\0" + _versions().encode())
    return h.hexdigest()


def cache_path(test_file: Path) -> Path:
    """``tests/test_hidden.py`` -> ``tests/test_hidden.ref``."""
    test_file = Path(test_file)
    return test_file.with_name(test_file.stem + ".ref")


# ----------------------------------------------------------------------------- computing and reading
def _pack(key: str, blobs: dict) -> bytes:
    import numpy as np

    return encode({"key": key, "values": {n: np.frombuffer(b, dtype=np.uint8) for n, b in blobs.items()}},
                  what="reference cache")


def compute_cache(test_file: Path, namespace: dict, *, library: str | None = None) -> bytes:
    """The cache file's contents for a collected test module: every reference computed now (``library``: the
    :func:`fingerprint` of the photokit that will read it, default this one)."""
    blobs = {name: ref._compute() for name, ref in references(namespace).items()}
    return _pack(cache_key(test_file, library), blobs)


def _read(path: Path, key: str) -> dict:
    """name -> wire form of the value, from a cache file whose key is ``key`` (empty if none is usable)."""
    try:
        with open(path, "rb") as f:
            data = decode(f.read())
    except (OSError, ChannelError):
        return {}
    if type(data) is not dict or data.get("key") != key or type(data.get("values")) is not dict:
        return {}
    out = {}
    for name, arr in data["values"].items():
        if type(name) is str and getattr(arr, "dtype", None) == "uint8" and arr.ndim == 1:
            out[name] = arr.tobytes()
    return out


_LOCKS: dict[str, threading.Lock] = {}
_LOCKS_LOCK = threading.Lock()


def _lock_for(path: Path) -> threading.Lock:
    with _LOCKS_LOCK:
        return _LOCKS.setdefault(str(path), threading.Lock())


def prepare(test_file: Path, namespace: dict, *, write: bool = True) -> str | None:
    """Give every reference of a collected test module its value: from the cache when its key matches, else
    computed now (and the cache rewritten when ``write``).  Returns a line for the instructor's log (None when
    the module has no references).  A reference that raises is left alone: the test that calls it fails with
    the same error, as it would without a cache.  Gradings in threads (``--jobs``) compute a missing cache
    once: the others wait for it and read it."""
    refs = references(namespace)
    if not refs:
        return None
    t0 = time.monotonic()
    path = cache_path(test_file)
    with _lock_for(path):
        key = cache_key(test_file)
        cached = _read(path, key)
        hits, computed, failed = 0, 0, []
        for name, ref in refs.items():
            blob = cached.get(name)
            if blob is not None:
                with contextlib.suppress(ChannelError):
                    decode(blob)  # a valid value: take it
                    ref._blob = blob
                    hits += 1
                    continue
            try:
                ref._compute()
                computed += 1
            except Exception as e:  # noqa: BLE001 -- the test that calls it reports the error
                failed.append(f"{name}: {type(e).__name__}")
        note = (f"{Path(test_file).name}: {len(refs)} reference(s), {hits} from {path.name}, {computed} computed"
                + (f", {len(failed)} failed ({'; '.join(failed)})" if failed else "")
                + f" in {time.monotonic() - t0:.2f} s")
        if computed and not failed and write:
            try:
                note += _write(path, _pack(key, {n: r._blob for n, r in refs.items()}))
            except NotPlain as e:  # larger than a message may be
                note += f"; not cached ({e})"
    return note


def _write(path: Path, body: bytes) -> str:
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")  # mode 0600
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(body)
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
    except OSError as e:
        return f"; could not write {path.name} ({type(e).__name__})"
    return f"; wrote {path.name}"

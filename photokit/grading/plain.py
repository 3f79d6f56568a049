"""Plain values over a bounded pipe: the only thing that crosses between the grader and the student's process.

A value is ``None``, ``bool``, ``int``, ``float``, ``str``, a ``list``/``tuple``/``dict`` of values, or a numpy
array of a numeric or boolean dtype.  On the wire a message is ``<8-byte length><4-byte header length><JSON
header><raw array bytes>``; arrays travel as raw bytes with their dtype and shape and are rebuilt by the
receiver as brand-new, plain ``numpy.ndarray`` objects.  Anything else -- an ndarray subclass, a numpy
matrix, a function, an object with a custom ``__eq__`` -- is refused with :class:`NotPlain`.

:func:`decode` trusts nothing: the grader runs it on bytes written by a process that student code
controls, so every tag, dtype, shape, size and nesting depth is checked.
"""

from __future__ import annotations

import json
import math
import os
import select
import struct
import time

import numpy as np

__all__ = ["NotPlain", "ChannelError", "ChannelTimeout", "ChannelClosed", "encode", "decode", "Channel", "MAX_MESSAGE"]

#: The largest message (bytes) either side accepts.
MAX_MESSAGE = 32 * 1024 * 1024
_MAX_DEPTH = 32
_MAX_ITEMS = 1_000_000
#: dtypes an array may have on the wire (little-endian, no objects, no structured types)
DTYPES = frozenset({"<f8", "<f4", "<f2", "<i8", "<i4", "<i2", "|i1", "<u8", "<u4", "<u2", "|u1", "|b1", "<c16",
                    "<c8"})


class NotPlain(TypeError):
    """A value that may not cross the channel (the message says which and what to return instead)."""


class ChannelError(RuntimeError):
    """The other side broke the protocol, closed the pipe, or sent too much."""


class ChannelTimeout(ChannelError):
    """No complete message within the time allowed."""


class ChannelClosed(ChannelError):
    """The other side closed its end (it is exiting, or exited)."""


def _describe(obj) -> str:
    t = type(obj)
    return f"{t.__module__}.{t.__qualname__}" if t.__module__ not in ("builtins", None) else t.__qualname__


def encode(obj, *, what: str = "value") -> bytes:
    """The wire form of ``obj`` (raises :class:`NotPlain` for anything that is not a plain value)."""
    blobs: list[bytes] = []
    count = [0]

    def enc(x, depth):
        count[0] += 1
        if depth > _MAX_DEPTH or count[0] > _MAX_ITEMS:
            raise NotPlain(f"the {what} is nested too deeply or has too many items")
        if x is None or type(x) in (bool, str):
            return x
        if type(x) is int:
            return x if abs(x) < 2**63 else {"big": str(x)}
        if type(x) is float:
            return x if math.isfinite(x) else {"f": repr(x)}
        if isinstance(x, np.bool_):
            return bool(x)
        if isinstance(x, np.str_):
            return str(x)
        if isinstance(x, np.integer):
            return enc(int(x), depth)
        if isinstance(x, np.floating):
            return enc(float(x), depth)
        if type(x) is np.ndarray:
            if x.dtype.kind not in "biufc" or x.dtype.fields is not None:
                raise NotPlain(f"the {what} is a numpy array of dtype {x.dtype}; only numbers and booleans are "
                               "accepted")
            a = np.asarray(x, dtype=x.dtype.newbyteorder("<") if x.dtype.itemsize > 1 else x.dtype, order="C")
            dt = a.dtype.str
            if dt not in DTYPES:
                a = a.astype("<f8")
                dt = "<f8"
            blobs.append(a.tobytes())
            return {"a": len(blobs) - 1, "dt": dt, "sh": list(a.shape)}
        if isinstance(x, np.ndarray):
            raise NotPlain(f"the {what} is a {_describe(x)}, a subclass of numpy.ndarray; return a plain array "
                           "(np.asarray(...)) instead")
        if type(x) is list:
            return [enc(v, depth + 1) for v in x]
        if type(x) is tuple:
            return {"t": [enc(v, depth + 1) for v in x]}
        if type(x) is dict:
            return {"d": [[enc(k, depth + 1), enc(v, depth + 1)] for k, v in x.items()]}
        if type(x) is complex or isinstance(x, np.complexfloating):
            return enc(np.array(x, dtype="<c16"), depth)
        raise NotPlain(f"the {what} is of type {_describe(x)}; the grader accepts only numbers, strings, "
                       "booleans, None, lists, tuples, dicts and plain numpy arrays")

    header = json.dumps(enc(obj, 0), separators=(",", ":"), allow_nan=False).encode()
    body = struct.pack(">I", len(header)) + header + b"".join(blobs)
    if len(body) > MAX_MESSAGE:
        raise NotPlain(f"the {what} is {len(body)} bytes, more than the limit of {MAX_MESSAGE} bytes")
    return body


class _Ref:
    __slots__ = ("idx",)

    def __init__(self, idx):
        self.idx = idx


def decode(body: bytes):
    """The value of a wire message; raises :class:`ChannelError` for anything malformed."""
    try:
        if len(body) < 4:
            raise ChannelError("message too short")
        (hlen,) = struct.unpack(">I", body[:4])
        if hlen > len(body) - 4:
            raise ChannelError("header length beyond the message")
        tree = json.loads(body[4:4 + hlen].decode("utf-8"))
    except (ValueError, RecursionError, UnicodeDecodeError) as e:
        raise ChannelError(f"malformed message ({type(e).__name__})") from None
    data = memoryview(body)[4 + hlen:]
    offsets = []
    sizes: dict[int, tuple[str, tuple]] = {}
    count = [0]

    def walk(x, depth):
        count[0] += 1
        if depth > _MAX_DEPTH or count[0] > _MAX_ITEMS:
            raise ChannelError("message nested too deeply or too many items")
        if x is None or type(x) in (bool, str, int, float):
            return x
        if type(x) is list:
            return [walk(v, depth + 1) for v in x]
        if type(x) is not dict or len(x) not in (1, 3):
            raise ChannelError("unknown element in message")
        if set(x) == {"t"} and type(x["t"]) is list:
            return tuple(walk(v, depth + 1) for v in x["t"])
        if set(x) == {"d"} and type(x["d"]) is list:
            out = {}
            for kv in x["d"]:
                if type(kv) is not list or len(kv) != 2:
                    raise ChannelError("bad dict item")
                k = walk(kv[0], depth + 1)
                if isinstance(k, list | dict):
                    raise ChannelError("unhashable dict key")
                out[k] = walk(kv[1], depth + 1)
            return out
        if set(x) == {"big"} and type(x["big"]) is str and len(x["big"]) < 5000:
            return int(x["big"])
        if set(x) == {"f"} and x["f"] in ("nan", "inf", "-inf"):
            return float(x["f"])
        if set(x) == {"a", "dt", "sh"}:
            idx, dt, sh = x["a"], x["dt"], x["sh"]
            if type(idx) is not int or dt not in DTYPES or type(sh) is not list or len(sh) > 32 or \
                    not all(type(s) is int and 0 <= s < 2**40 for s in sh):
                raise ChannelError("bad array descriptor")
            if idx in sizes:
                raise ChannelError("array used twice")
            sizes[idx] = (dt, tuple(sh))
            return _Ref(idx)
        raise ChannelError("unknown element in message")

    tree = walk(tree, 0)
    # arrays are stored in index order; rebuild them now that every descriptor is known
    pos = 0
    arrays = {}
    for idx in sorted(sizes):
        if idx != len(offsets):
            raise ChannelError("array indices are not consecutive")
        dt, sh = sizes[idx]
        n = np.dtype(dt).itemsize * math.prod(sh)
        if pos + n > len(data):
            raise ChannelError("array data shorter than its shape")
        arrays[idx] = np.frombuffer(data[pos:pos + n], dtype=np.dtype(dt)).reshape(sh).copy()
        offsets.append(pos)
        pos += n
    if pos != len(data):
        raise ChannelError("trailing bytes after the arrays")

    def build(x):
        if type(x) is _Ref:
            return arrays[x.idx]
        if type(x) is list:
            return [build(v) for v in x]
        if type(x) is tuple:
            return tuple(build(v) for v in x)
        if type(x) is dict:
            return {build(k): build(v) for k, v in x.items()}
        return x

    return build(tree)


class Channel:
    """Length-prefixed messages over two pipe file descriptors, with deadlines and a size cap."""

    def __init__(self, rfd: int, wfd: int, *, limit: int = MAX_MESSAGE, nonblocking: bool = True):
        self.rfd, self.wfd, self.limit = rfd, wfd, limit
        if nonblocking:
            os.set_blocking(rfd, False)
            os.set_blocking(wfd, False)
        self.nonblocking = nonblocking

    def _read(self, n: int, deadline: float | None) -> bytes:
        parts, got = [], 0
        while got < n:
            if self.nonblocking:
                wait = None if deadline is None else deadline - time.monotonic()
                if wait is not None and wait <= 0:
                    raise ChannelTimeout("no reply in time")
                r, _, _ = select.select([self.rfd], [], [], wait)
                if not r:
                    raise ChannelTimeout("no reply in time")
            try:
                chunk = os.read(self.rfd, min(n - got, 1 << 20))
            except BlockingIOError:
                continue
            if not chunk:
                raise ChannelClosed("the other side closed the channel")
            parts.append(chunk)
            got += len(chunk)
        return b"".join(parts)

    def recv_bytes(self, deadline: float | None = None) -> bytes:
        (n,) = struct.unpack(">Q", self._read(8, deadline))
        if n > self.limit:
            raise ChannelError(f"a message of {n} bytes exceeds the limit of {self.limit} bytes")
        return self._read(n, deadline)

    def recv(self, deadline: float | None = None):
        return decode(self.recv_bytes(deadline))

    def send_bytes(self, body: bytes, deadline: float | None = None) -> None:
        data = memoryview(struct.pack(">Q", len(body)) + body)
        while data:
            if self.nonblocking:
                wait = None if deadline is None else deadline - time.monotonic()
                if wait is not None and wait <= 0:
                    raise ChannelTimeout("the other side does not read")
                _, w, _ = select.select([], [self.wfd], [], wait)
                if not w:
                    raise ChannelTimeout("the other side does not read")
            try:
                k = os.write(self.wfd, data[:1 << 16])
            except BlockingIOError:
                continue
            except (BrokenPipeError, OSError) as e:
                raise ChannelClosed(f"the other side closed the channel ({type(e).__name__})") from None
            data = data[k:]

    def send(self, obj, deadline: float | None = None, *, what: str = "value") -> None:
        self.send_bytes(encode(obj, what=what), deadline)

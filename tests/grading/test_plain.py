"""The plain-value channel: what crosses between the grader and the student's process, and nothing else."""

from __future__ import annotations

import json
import os
import struct
import time

import numpy as np
import pytest

from photokit.grading.plain import MAX_MESSAGE, Channel, ChannelError, ChannelTimeout, NotPlain, decode, encode


@pytest.mark.parametrize("value", [
    None, True, 0, -3, 2**80, 1.5, float("nan"), float("inf"), "text", "", [1, [2, [3]]], (1, "a"), {"k": (1, 2)},
    {3: [True]}, np.arange(6.0).reshape(2, 3), np.array(2.0), np.zeros((0, 3)), np.array([True, False]),
    np.arange(4, dtype=np.int32), np.array([1 + 2j]), np.asfortranarray(np.eye(3)), np.eye(3)[:, ::2],
    np.arange(3.0).astype(">f8"),
])
def test_round_trip(value):
    got = decode(encode(value))
    if isinstance(value, np.ndarray):
        assert type(got) is np.ndarray and got.shape == value.shape and got.flags.writeable
        assert np.array_equal(got, value) and got.dtype == value.dtype.newbyteorder("=")
    elif isinstance(value, float) and value != value:
        assert got != got
    else:
        assert got == value and type(got) is type(value)


def test_numpy_scalars_become_python_values():
    assert decode(encode([np.float64(1.5), np.int64(3), np.bool_(True), np.str_("s")])) == [1.5, 3, True, "s"]
    assert [type(v) for v in decode(encode([np.float32(1.5), np.int8(3)]))] == [float, int]


def _nested(depth):
    v: list = []
    for _ in range(depth):
        v = [v]
    return v


class Sub(np.ndarray):
    pass


class LyingFloat(float):
    def __eq__(self, other):
        return True


@pytest.mark.parametrize("value, phrase", [
    (np.zeros(3).view(Sub), "subclass of numpy.ndarray"),
    (np.ma.masked_array([1.0]), "subclass of numpy.ndarray"),
    (LyingFloat(1.0), "LyingFloat"),
    (object(), "object"),
    (lambda: 0, "function"),
    (np.array(["a"], dtype=object), "dtype object"),
    (_nested(40), "nested too deeply"),
    (np.zeros(MAX_MESSAGE // 8 + 1), "more than the limit"),
])
def test_refused(value, phrase):
    with pytest.raises(NotPlain, match=phrase):
        encode(value)


def _frame(tree: dict, blobs: bytes = b"") -> bytes:
    h = json.dumps(tree).encode()
    return struct.pack(">I", len(h)) + h + blobs


@pytest.mark.parametrize("body", [
    b"", b"\x00\x00", b"\xff\xff\xff\xff{}", _frame({"x": 1}), _frame({"a": 0, "dt": "|O", "sh": [1]}, b"\0" * 8),
    _frame({"a": 0, "dt": "<f8", "sh": [2]}, b"\0" * 8), _frame({"a": 0, "dt": "<f8", "sh": [1]}, b"\0" * 9),
    _frame({"a": 0, "dt": "<f8", "sh": [-1]}), _frame({"t": [{"a": 0, "dt": "<f8", "sh": [1]}] * 2}, b"\0" * 16),
    _frame({"d": [[[1], 2]]}), _frame({"big": "9" * 6000}), b"\x00\x00\x00\x05[[[[" + b"[" * 100000,
])
def test_malformed_messages_are_refused(body):
    with pytest.raises(ChannelError):
        decode(body)


def test_channel_caps_and_deadlines():
    r1, w1 = os.pipe()
    try:
        a, b = Channel(r1, w1), Channel(r1, w1)
        a.send({"x": np.arange(3.0)}, time.monotonic() + 1)
        got = b.recv(time.monotonic() + 1)
        assert np.array_equal(got["x"], [0, 1, 2])
        with pytest.raises(ChannelTimeout):
            b.recv(time.monotonic() + 0.05)
        os.write(w1, struct.pack(">Q", MAX_MESSAGE + 1))
        with pytest.raises(ChannelError, match="exceeds the limit"):
            b.recv(time.monotonic() + 1)
    finally:
        os.close(r1)
        os.close(w1)

"""The runner's side of a socket to a sandbox: every read bounded in time, size and depth.

Frames are multiprocessing's (a 4-byte big-endian signed length, then the bytes), so the
sandbox's side may use a plain :class:`multiprocessing.connection.Connection`. Here nothing
blocks: a frame must arrive whole before its deadline, may not exceed its size cap, and its JSON
may not nest deeper than :data:`MAX_DEPTH`; anything else is a :class:`ChannelError` that says
which, never a hang, a huge allocation or a ``RecursionError`` in the runner.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import select
import socket
import time
from typing import Any

MAX_DEPTH = 32
"""Deepest nesting of lists and objects a sandbox's answer may have (a message is at most
1 KiB, and an honest answer nests 3 deep)."""

MAX_FRAME = 1 << 20
"""Largest answer a sandbox may send, in bytes."""

_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"')
_NOT_BRACKETS = bytes(c for c in range(256) if c not in b"[]{}")


class ChannelError(Exception):
    """A sandbox's answer was late, cut off, too big, too deep or not JSON."""

    def __init__(self, reason: str, late: bool = False, closed: bool = False) -> None:
        super().__init__(reason)
        self.late, self.closed = late, closed


def _read_exact(source: socket.socket | int, size: int, deadline: float) -> bytes:
    fd = source if isinstance(source, int) else source.fileno()
    buf = bytearray()
    while len(buf) < size:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            raise ChannelError("no complete answer in time", late=True)
        try:
            chunk = os.read(fd, min(size - len(buf), 1 << 16))
        except BlockingIOError:
            continue
        except OSError as exc:
            raise ChannelError(f"the socket broke ({exc.strerror or exc})", closed=True) from None
        if not chunk:
            raise ChannelError("the sandbox closed its socket", closed=True)
        buf += chunk
    return bytes(buf)


def frame(data: bytes) -> bytes:
    """``data`` as one frame: its length first."""
    return len(data).to_bytes(4, "big", signed=True) + data


def read_frame(source: socket.socket | int, deadline: float, cap: int = MAX_FRAME) -> bytes:
    """One whole frame from a socket or a pipe's descriptor, by ``deadline`` (a
    :func:`time.monotonic` value)."""
    size = int.from_bytes(_read_exact(source, 4, deadline), "big", signed=True)
    if not 0 <= size <= cap:
        raise ChannelError(f"an answer of {size} bytes (the limit is {cap})")
    return _read_exact(source, size, deadline)


def depth(data: bytes) -> int:
    """How deep the lists and objects of a JSON text nest (brackets inside strings ignored)."""
    deepest = level = 0
    for char in _STRINGS.sub(b"", data).translate(None, _NOT_BRACKETS):
        level += 1 if char in b"[{" else -1
        deepest = max(deepest, level)
    return deepest


def decode(data: bytes) -> dict[str, Any]:
    """A JSON object of at most :data:`MAX_DEPTH` levels, or a :class:`ChannelError`."""
    if depth(data) > MAX_DEPTH:
        raise ChannelError(f"an answer nested deeper than {MAX_DEPTH} levels")
    try:
        reply = json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise ChannelError(f"an answer that is not JSON ({type(exc).__name__})") from None
    if not isinstance(reply, dict):
        raise ChannelError(f"an answer that is a JSON {type(reply).__name__}, not an object")
    return reply


def receive(sock: socket.socket, deadline: float) -> dict[str, Any]:
    """The next answer, read and decoded within every bound."""
    return decode(read_frame(sock, deadline))


def send(sock: socket.socket, request: object, deadline: float) -> None:
    """Send ``request`` (pickled: the sandbox trusts the runner, never the other way round)
    by ``deadline``, however little the sandbox reads."""
    data = pickle.dumps(request, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(frame(data))
    while view:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([], [sock], [], left)[1]:
            raise ChannelError("the sandbox did not take a request in time", late=True)
        try:
            view = view[sock.send(view) :]
        except BlockingIOError:
            continue
        except OSError as exc:
            raise ChannelError(f"the socket broke ({exc.strerror or exc})", closed=True) from None

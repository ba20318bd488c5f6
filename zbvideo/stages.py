"""The plumbing of the pipeline's threads: a shared stop flag, bounded queues, stage clocks.

The decode, remap and encode stages of :mod:`zbvideo.pipeline` pass items
through bounded :class:`queue.Queue` objects; :func:`put` and :func:`get`
wait on them while polling a :class:`Stop` flag, so that an error in any
thread (or Ctrl-C) stops the others within :data:`POLL` seconds.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["END", "POLL", "StageClock", "Stop", "drain", "get", "next_frame", "put"]

#: The end-of-stream item of a queue (also what :func:`get` returns when stopping).
END = object()
#: Seconds between checks of the stop flag while a queue is full or empty.
POLL = 0.1


class Stop:
    """Shared stop flag and first error of the worker threads."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.error: BaseException | None = None
        self.lock = threading.Lock()

    def fail(self, exc: BaseException) -> None:
        """Record the first error and stop every stage."""
        with self.lock:
            if self.error is None:
                self.error = exc
        self.event.set()

    def raise_if_failed(self) -> None:
        """Raise the first error a stage recorded, if any."""
        if self.error is not None:
            raise self.error

    def __call__(self) -> bool:
        return self.event.is_set()


class StageClock:
    """Wall seconds one stage spends working and waiting on its queues.

    The stage that limits the job's speed is the one that waits least: the
    others wait for it (``wait_input_s``: for work from upstream;
    ``wait_output_s``: for room downstream).
    """

    __slots__ = ("busy", "wait_in", "wait_out")

    def __init__(self) -> None:
        self.busy = 0.0
        self.wait_in = 0.0
        self.wait_out = 0.0

    def as_dict(self) -> dict[str, float]:
        """``busy_s``, ``wait_input_s``, ``wait_output_s``, rounded to milliseconds."""
        return {"busy_s": round(self.busy, 3), "wait_input_s": round(self.wait_in, 3),
                "wait_output_s": round(self.wait_out, 3)}


def put(q: queue.Queue, item: Any, stop: Stop) -> bool:
    """Put unless stopping; False when stopped."""
    while not stop():
        try:
            q.put(item, timeout=POLL)
            return True
        except queue.Full:
            continue
    return False


def get(q: queue.Queue, stop: Stop) -> Any:
    """Get, or :data:`END` when stopping."""
    while True:
        try:
            return q.get(timeout=POLL)
        except queue.Empty:
            if stop():
                return END


def next_frame(q: queue.Queue, stop: Stop, on_packet: Callable[[Any], bool]) -> Any:
    """The next decoded frame from the decode queue, or None at the end or on stop.

    Items are ``("frame", frame)`` or ``("packet", packet)``; packets of copied
    streams met on the way go to ``on_packet``, which returns False to stop.
    """
    while True:
        item = get(q, stop)
        if item is END:
            return None
        kind, obj = item
        if kind == "frame":
            return obj
        if not on_packet(obj):
            return None


def drain(q: queue.Queue) -> None:
    """Empty a queue without waiting (so a producer blocked on it can finish)."""
    while True:
        try:
            q.get_nowait()
        except queue.Empty:
            return

"""One detector object per thread.

OpenCV's detector objects (the line segment detector, cascades, HOG, blob detectors) keep
working buffers between calls and are not safe to share between threads: the studio plans
in a background thread while a library caller may plan in its own, and shared objects gave
different detections for the same frame. :func:`per_thread` caches what a factory makes
once per thread (and per argument tuple).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["per_thread"]

T = TypeVar("T")


def per_thread(factory: Callable[..., T]) -> Callable[..., T]:
    """``factory`` cached per thread and per (hashable) positional arguments.

    Parameters
    ----------
    factory : callable
        Makes the object, e.g. ``lambda: cv2.createLineSegmentDetector(...)``.

    Returns
    -------
    callable
        Same signature; each thread gets its own objects.
    """
    local = threading.local()

    def get(*args: Any) -> T:
        cache = getattr(local, "cache", None)
        if cache is None:
            cache = local.cache = {}
        if args not in cache:
            cache[args] = factory(*args)
        return cache[args]

    get.__doc__ = factory.__doc__
    get.__name__ = getattr(factory, "__name__", "per_thread")
    return get

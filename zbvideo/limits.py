"""Up-front size and memory checks of a job: refuse before any grid is built.

Two limits are checked once the input's and output's sizes are known, before
anything is allocated or written:

* OpenCV's remap addresses pixels with 16-bit signed integers, so neither the
  picture it reads nor the one it writes may have a side of ``SHRT_MAX``
  (32767) pixels or more (:data:`REMAP_MAX_SIDE`). A larger picture is refused
  with one line; the remap is not tiled (a tile's source region is not bounded
  in general: with ``--framing fit``, a large ``--zoom`` or a lens reaching past
  90°, one output tile may draw on the whole input).
* The memory a job needs (its remap grids, and the frames held at once) is
  estimated (:func:`job_bytes`) and compared with the memory available to the
  process (:func:`available_memory`: the system's available memory, the
  cgroup's limit and the address-space limit, whichever is least). Where
  none of these can be read, only the first check applies.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

from zbvideo.errors import InvalidArgumentError

__all__ = ["GRID_BYTES_PER_PIXEL", "REMAP_MAX_SIDE", "available_memory", "check_job_size",
           "job_bytes"]

#: The largest picture side, in pixels, OpenCV's remap reads or writes (``SHRT_MAX - 1``).
REMAP_MAX_SIDE = 32766

#: Bytes per output pixel of the remap grids: float32 x and y (8), the fixed-point maps
#: the warper prepares from them (6), the chroma planes' grids (up to as much again for
#: 4:4:4) and the building's temporaries, rounded up.
GRID_BYTES_PER_PIXEL = 32


def _meminfo_available() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes, else free pages by ``sysconf``."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        pages = os.sysconf("SC_AVPHYS_PAGES")
        size = os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
    return pages * size if pages > 0 and size > 0 else None


def _cgroup_available() -> int | None:
    """What the cgroup (v2 ``memory.max``, v1 ``limit_in_bytes``) still allows, in bytes."""
    for limit, usage in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                         ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                          "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            text = Path(limit).read_text().strip()
            if text == "max":
                return None
            cap = int(text)
            used = int(Path(usage).read_text().strip())
        except (OSError, ValueError):
            continue
        if cap >= 1 << 60:  # v1's "no limit" is a huge number
            return None
        return max(0, cap - used)
    return None


def _address_space_available() -> int | None:
    """What ``RLIMIT_AS`` still allows (the limit less the process's virtual size), in bytes."""
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ValueError, OSError):  # pragma: no cover - every POSIX system has it
        return None
    if soft == resource.RLIM_INFINITY or soft <= 0:
        return None
    size = 0
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    size = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    return max(0, soft - size)


def available_memory() -> int | None:
    """Bytes this process may still allocate, or None where nothing says.

    The least of the system's available memory (``MemAvailable``, else
    ``SC_AVPHYS_PAGES``), the cgroup's remaining allowance and the remaining
    address space (``RLIMIT_AS``).
    """
    known = [v for v in (_meminfo_available(), _cgroup_available(), _address_space_available())
             if v is not None]
    return min(known) if known else None


def job_bytes(in_size: tuple[int, int], out_size: tuple[int, int], *,
              in_bytes_per_pixel: float = 4.0, out_bytes_per_pixel: float | None = None,
              frames_held: int = 2, grid_sets: int = 1) -> int:
    """Estimated bytes a job allocates: its remap grids and the frames it holds at once.

    Parameters
    ----------
    in_size, out_size : (int, int)
        ``(width, height)`` of the input and output pictures, pixels.
    in_bytes_per_pixel, out_bytes_per_pixel : float
        Bytes per pixel of a decoded input and a corrected output frame (all
        planes; the output's defaults to the input's).
    frames_held : int
        How many input and output frames are alive at once (queues, the
        encoder's look-ahead).
    grid_sets : int
        Grid sets held at once (keyframes prefetch the next one).
    """
    out_bpp = in_bytes_per_pixel if out_bytes_per_pixel is None else out_bytes_per_pixel
    in_px = in_size[0] * in_size[1]
    out_px = out_size[0] * out_size[1]
    return int(out_px * GRID_BYTES_PER_PIXEL * grid_sets
               + frames_held * (in_px * in_bytes_per_pixel + out_px * out_bpp))


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def check_job_size(in_size: tuple[int, int], out_size: tuple[int, int], *,
                   filename: str | os.PathLike[str] | None = None,
                   in_bytes_per_pixel: float = 4.0, out_bytes_per_pixel: float | None = None,
                   frames_held: int = 2, grid_sets: int = 1) -> None:
    """Refuse a job whose pictures OpenCV cannot remap or whose memory is not there.

    Parameters
    ----------
    in_size, out_size : (int, int)
        ``(width, height)`` of the input and the output, pixels.
    filename : path, optional
        The input (named in the messages).
    in_bytes_per_pixel, out_bytes_per_pixel, frames_held, grid_sets
        As for :func:`job_bytes`.

    Raises
    ------
    InvalidArgumentError
        A side of :data:`REMAP_MAX_SIDE` + 1 pixels or more, or an estimate above
        the available memory; the message names the size, the limit and what to do.
    """
    (iw, ih), (ow, oh) = in_size, out_size
    if max(iw, ih) > REMAP_MAX_SIDE:
        raise InvalidArgumentError(
            f"the input is {iw}x{ih} px: OpenCV's remap reads pictures of at most "
            f"{REMAP_MAX_SIDE} px a side; scale or cut it to fit first (e.g. ffmpeg -vf "
            f"scale=...)", filename=filename)
    if max(ow, oh) > REMAP_MAX_SIDE:
        raise InvalidArgumentError(
            f"the output would be {ow}x{oh} px: OpenCV's remap writes pictures of at most "
            f"{REMAP_MAX_SIDE} px a side; give a smaller --size or --crop", filename=filename)
    need = job_bytes(in_size, out_size, in_bytes_per_pixel=in_bytes_per_pixel,
                     out_bytes_per_pixel=out_bytes_per_pixel, frames_held=frames_held,
                     grid_sets=grid_sets)
    have = available_memory()
    if have is not None and need > have:
        raise InvalidArgumentError(
            f"correcting {iw}x{ih} px into {ow}x{oh} px needs about {_gib(need)} of memory and "
            f"{_gib(have)} is available; give a smaller --size or --crop, or free memory",
            filename=filename)

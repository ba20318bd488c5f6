"""Export a remap grid for other tools: Nuke STMaps and ffmpeg ``remap`` maps.

STMap (Nuke, Resolve/Fusion, Natron ...): a 32-bit float OpenEXR picture of
the *output* size whose red and green channels hold the normalised source
position of each output pixel, origin at the bottom left::

    red   = (x + 0.5) / W          green = 1 - (y + 0.5) / H

with ``(x, y)`` the source pixel (pixel-centre convention, y down) and
``W × H`` the *source* picture's size; blue is 0, alpha is 1 where the pixel
shows something and 0 where it shows nothing (there red = green = -1, outside
the source). The file is a single-part scanline EXR with FLOAT channels A, B,
G, R and ZIP compression, written by the package's one EXR writer
(:func:`zbvideo.io.exr.write_exr_channels`, the OpenEXR library).

ffmpeg ``remap``: two 16-bit binary PGM pictures (``P5``, maxval 65535) of
the output size holding the integer source column and row of each output
pixel (``ffmpeg -i IN -i X.pgm -i Y.pgm -lavfi remap OUT``). The filter
samples the nearest pixel only, so positions are rounded (half to even, as
OpenCV's nearest-neighbour remap) and clamped to the picture; pixels that show
nothing get 65535, beyond any picture, which ``remap`` fills with its
``fill`` colour.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.grid import RemapGrid
from zbvideo.io.output import atomic_output

__all__ = [
    "ffmpeg_remap_arrays",
    "ffmpeg_remap_paths",
    "stmap_array",
    "write_ffmpeg_remap",
    "write_pgm16",
    "write_stmap",
]


def stmap_array(grid: RemapGrid, src_size: tuple[int, int]) -> NDArray[np.float32]:
    """The STMap of a grid as an RGBA float32 picture.

    Parameters
    ----------
    grid : RemapGrid
        Full-resolution grid, shape (H_out, W_out).
    src_size : tuple of int
        ``(W, H)`` of the source picture the grid samples.

    Returns
    -------
    numpy.ndarray of float32, shape (H_out, W_out, 4)
        Channels R, G, B, A as in the module docstring.
    """
    w, h = src_size
    out = np.zeros((*grid.shape, 4), dtype=np.float32)
    out[..., 0] = (grid.map_x.astype(np.float64) + 0.5) / w
    out[..., 1] = 1.0 - (grid.map_y.astype(np.float64) + 0.5) / h
    out[..., 3] = 1.0
    if grid.valid is not None:
        bad = ~grid.valid
        out[bad, 0] = -1.0
        out[bad, 1] = -1.0
        out[bad, 3] = 0.0
    return out


def write_stmap(path: str | os.PathLike[str], grid: RemapGrid, src_size: tuple[int, int]) -> Path:
    """Write a grid's STMap to ``path`` atomically (see the module docstring)."""
    from zbvideo.io.exr import write_exr_channels

    target = Path(path)
    rgba = stmap_array(grid, src_size)
    write_exr_channels(target, {n: rgba[..., i] for i, n in enumerate("RGBA")})
    return target


def ffmpeg_remap_arrays(grid: RemapGrid, src_size: tuple[int, int]) -> tuple[NDArray, NDArray]:
    """Integer source column and row maps for ffmpeg's ``remap`` filter.

    Returns
    -------
    xmap, ymap : numpy.ndarray of uint16, shape (H_out, W_out)
        Nearest source pixel (half to even, clamped to the picture); 65535
        where the output pixel shows nothing.
    """
    w, h = src_size
    if max(w, h) > 65535:
        raise InvalidArgumentError(f"ffmpeg remap maps hold 16-bit positions: {w}x{h} is too big")
    x = np.clip(np.rint(grid.map_x), 0, w - 1).astype(np.uint16)
    y = np.clip(np.rint(grid.map_y), 0, h - 1).astype(np.uint16)
    if grid.valid is not None:
        x[~grid.valid] = 65535
        y[~grid.valid] = 65535
    return x, y


def write_pgm16(path: str | os.PathLike[str], plane: NDArray[np.uint16]) -> None:
    """Write a 16-bit binary PGM (big-endian samples, maxval 65535)."""
    h, w = plane.shape
    with open(path, "wb") as fh:
        fh.write(f"P5\n{w} {h}\n65535\n".encode("ascii"))
        fh.write(np.ascontiguousarray(plane, dtype=">u2").tobytes())


def ffmpeg_remap_paths(output: str | os.PathLike[str]) -> tuple[Path, Path]:
    """The two map files for ``-o MAP``: ``MAP_x.pgm`` and ``MAP_y.pgm`` (a ``.pgm`` suffix
    of MAP is dropped first)."""
    out = Path(output)
    stem = out.with_suffix("") if out.suffix.lower() == ".pgm" else out
    return stem.with_name(stem.name + "_x.pgm"), stem.with_name(stem.name + "_y.pgm")


def write_ffmpeg_remap(output: str | os.PathLike[str], grid: RemapGrid,
                       src_size: tuple[int, int]) -> tuple[Path, Path]:
    """Write the ``remap`` filter's two PGM maps (each atomically); returns their paths."""
    px, py = ffmpeg_remap_paths(output)
    x, y = ffmpeg_remap_arrays(grid, src_size)
    with atomic_output(px) as tx, atomic_output(py) as ty:
        write_pgm16(tx, x)
        write_pgm16(ty, y)
    return px, py

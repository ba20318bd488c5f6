"""The sample lattice of one output plane, shared by every grid builder of :mod:`zbvideo.maps`.

Every grid — static (:func:`~zbvideo.maps.static.build_grid`), blended over λ nodes
(:mod:`~zbvideo.maps.blend`) or read from the direction table
(:mod:`~zbvideo.maps.table`) — starts from the same facts about a plane, all here:

* where its samples sit (:class:`PlaneLattice`: luma positions from the
  :class:`~zbvideo.geometry.grid.PlaneLayout`, canvas offsets from the principal point);
* which sources show something (:func:`source_bounds`, :func:`plane_bounds`: the
  picture's outer pixel edges widened by :data:`~zbvideo.geometry.grid.EDGE_SLACK_PX`);
* whether the maps mirror about a centred principal point (then only a half or a
  quarter of the plane is computed and :meth:`PlaneLattice.unfold` fills the rest);
* how raw maps become a :class:`~zbvideo.geometry.grid.RemapGrid` (:func:`finish_grid`:
  -1 and ``valid`` False where nothing shows, luma to plane coordinates, read-only).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.camera import Camera
from zbvideo.geometry.grid import EDGE_SLACK_PX, FULL, PlaneLayout, RemapGrid
from zbvideo.geometry.transform import ViewTransform

__all__ = ["PlaneLattice", "finish_grid", "plane_bounds", "sealed_grid", "source_bounds"]

#: Offsets of mirrored samples may differ by this fraction of the focal length (rounding).
_MIRROR_REL = 1e-9
#: The valid source range counts as centred on the principal point within this (plane px).
_CENTRED_PX = 1e-6


def source_bounds(cam: Camera) -> tuple[float, float, float, float]:
    """``(x_lo, x_hi, y_lo, y_hi)``: the source positions (luma px) that show something.

    The picture's outer pixel edges, widened by
    :data:`~zbvideo.geometry.grid.EDGE_SLACK_PX` so that float32 rounding of sources
    exactly on the edge still shows the edge pixels. Python floats: compared with
    float32 maps they are rounded to float32 as the maps are.
    """
    e = EDGE_SLACK_PX
    return -0.5 - e, cam.width - 0.5 + e, -0.5 - e, cam.height - 0.5 + e


def plane_bounds(cam: Camera, layout: PlaneLayout) -> tuple[float, float, float, float]:
    """:func:`source_bounds` in the coordinates of a plane of ``layout`` (plane px)."""
    x_lo, x_hi, y_lo, y_hi = source_bounds(cam)
    return ((x_lo - layout.offset_x) / layout.sub_x, (x_hi - layout.offset_x) / layout.sub_x,
            (y_lo - layout.offset_y) / layout.sub_y, (y_hi - layout.offset_y) / layout.sub_y)


def sealed_grid(map_x: NDArray[np.float32], map_y: NDArray[np.float32],
                valid: NDArray[np.bool_] | None) -> RemapGrid:
    """Make finished maps (and mask) read-only and wrap them as a :class:`RemapGrid`."""
    if valid is not None:
        valid.setflags(write=False)
    map_x.setflags(write=False)
    map_y.setflags(write=False)
    return RemapGrid(map_x, map_y, valid)


def finish_grid(map_x: NDArray[np.float32], map_y: NDArray[np.float32],
                bad: NDArray[np.bool_] | None, layout: PlaneLayout | None = None) -> RemapGrid:
    """Turn raw float32 maps into a :class:`RemapGrid` (in place).

    Parameters
    ----------
    map_x, map_y : numpy.ndarray of float32, shape (H, W)
        Source coordinates, writable; modified in place.
    bad : numpy.ndarray of bool, shape (H, W), or None
        True where the sample shows nothing (its maps become -1, ``valid`` False);
        None when every sample shows something.
    layout : PlaneLayout, optional
        When given, the maps hold luma coordinates and are converted to the coordinates
        of the input plane of this layout (offset subtracted, divided by the
        subsampling) on the samples that show something.

    Returns
    -------
    RemapGrid
        Read-only maps; ``valid`` None when nothing is bad.
    """
    valid: NDArray[np.bool_] | None = None
    if bad is not None and np.any(bad):
        map_x[bad] = -1.0
        map_y[bad] = -1.0
        valid = ~bad
    if layout is not None:
        keep: NDArray[np.bool_] | bool = True if bad is None else ~bad
        if layout.sub_x != 1 or layout.offset_x != 0.0:
            np.subtract(map_x, layout.offset_x, out=map_x, where=keep)
            np.divide(map_x, layout.sub_x, out=map_x, where=keep)
        if layout.sub_y != 1 or layout.offset_y != 0.0:
            np.subtract(map_y, layout.offset_y, out=map_y, where=keep)
            np.divide(map_y, layout.sub_y, out=map_y, where=keep)
    return sealed_grid(map_x, map_y, valid)


def _mirrors(d: NDArray[np.float64], f: float) -> bool:
    """True when offsets ``d`` (luma px from the principal point) are symmetric about it."""
    return d.size > 1 and bool(np.abs(d + d[::-1]).max() <= _MIRROR_REL * f)


class PlaneLattice:
    """Where the samples of one output plane sit, and what follows from that alone.

    Parameters
    ----------
    tf : ViewTransform
        Any transformation of the job: the camera, output size, crop and canvas are
        taken from it (they do not change with λ or the zoom).
    layout : PlaneLayout
        The plane's subsampling and siting; the input plane has the same layout.

    Attributes
    ----------
    camera : Camera
        The input camera (``tf.camera``).
    layout : PlaneLayout
        As given.
    shape : tuple of int
        ``(H, W)`` of the plane.
    xs, ys : numpy.ndarray of float64, shapes (W,), (H,)
        Luma positions of the plane's columns and rows (output pixels).
    dx, dy : numpy.ndarray of float64, shapes (W,), (H,)
        Canvas offsets of the columns and rows from the principal point (luma px).
    cx, cy : float
        The principal point in the input plane's coordinates (plane px).
    bounds : tuple of float
        :func:`plane_bounds` of the plane.
    mirror_x, mirror_y : bool
        The offsets are symmetric about the principal point along that axis: a radial
        map (or a λ field with λ(-φ) = λ(φ), along y) mirrors there.
    centred_x, centred_y : bool
        The valid source range is centred on the principal point along that axis.
    mask_mirrors : bool
        Along every mirrored axis the valid source range is centred on the principal
        point too, so the mask of samples that show something mirrors with the maps.
    quarter : tuple of int
        ``(Hq, Wq)``: the part of the plane computed when both mirrored axes are used
        (the first half, middle row or column included, of each mirrored axis).
    """

    def __init__(self, tf: ViewTransform, layout: PlaneLayout = FULL) -> None:
        cam = tf.camera
        W, H = layout.plane_size(tf.width, tf.height)
        self.camera = cam
        self.layout = layout
        self.shape = (H, W)
        self.xs = layout.sub_x * np.arange(W, dtype=np.float64) + layout.offset_x
        self.ys = layout.sub_y * np.arange(H, dtype=np.float64) + layout.offset_y
        p, q = tf.canvas_coords(self.xs, self.ys)
        self.dx: NDArray[np.float64] = p - cam.cx
        self.dy: NDArray[np.float64] = q - cam.cy
        self.cx = (cam.cx - layout.offset_x) / layout.sub_x
        self.cy = (cam.cy - layout.offset_y) / layout.sub_y
        self.bounds = plane_bounds(cam, layout)
        self.mirror_x = _mirrors(self.dx, cam.fx)
        self.mirror_y = _mirrors(self.dy, cam.fy)
        lox, hix, loy, hiy = self.bounds
        self.centred_x = abs(lox + hix - 2.0 * self.cx) < _CENTRED_PX
        self.centred_y = abs(loy + hiy - 2.0 * self.cy) < _CENTRED_PX
        self.mask_mirrors = ((self.mirror_x or self.mirror_y)
                             and (not self.mirror_x or self.centred_x)
                             and (not self.mirror_y or self.centred_y))
        self.quarter = ((H + 1) // 2 if self.mirror_y else H,
                        (W + 1) // 2 if self.mirror_x else W)
        # The mirror of a source x is 2·c - x, with c as float32 maps hold it.
        self._cx32 = float(np.float32(self.cx))
        self._cy32 = float(np.float32(self.cy))

    def mirror_rows(self, r0: int, r1: int) -> slice | None:
        """The rows that rows ``r0:r1`` of :attr:`quarter` mirror to along y (None: none)."""
        H, Hq = self.shape[0], self.quarter[0]
        e = min(r1, H - Hq)  # rows below e have no mirror (the middle row of an odd height)
        return slice(H - e, H - r0) if self.mirror_y and e > r0 else None

    def unfold(self, mx: NDArray[np.float32], my: NDArray[np.float32], r0: int = 0,
               r1: int | None = None) -> None:
        """Fill the mirrored parts of full-plane maps from rows ``r0:r1`` of their computed
        part :attr:`quarter` (default: all of it), in place.

        A sample mirrored through the principal point along x has source
        ``x' = 2 c_x - x`` and the same y (and likewise along y).
        """
        import cv2

        W = self.shape[1]
        Hq, Wq = self.quarter
        r1 = Hq if r1 is None else r1
        if self.mirror_x and W > Wq:
            r = W - Wq
            cv2.flip(mx[r0:r1, :r], 1, dst=mx[r0:r1, Wq:])
            v = mx[r0:r1, Wq:]
            cv2.addWeighted(v, -1.0, v, 0.0, 2.0 * self._cx32, dst=v)
            cv2.flip(my[r0:r1, :r], 1, dst=my[r0:r1, Wq:])
        dst = self.mirror_rows(r0, r1)
        if dst is not None:
            e = dst.stop - dst.start + r0
            cv2.flip(mx[r0:e], 0, dst=mx[dst])
            cv2.flip(my[r0:e], 0, dst=my[dst])
            v = my[dst]
            cv2.addWeighted(v, -1.0, v, 0.0, 2.0 * self._cy32, dst=v)

    def unfold_mask(self, ok: NDArray[np.uint8], r0: int = 0, r1: int | None = None) -> None:
        """Mirror a mask computed on rows ``r0:r1`` of :attr:`quarter` (default: all of it)
        to the rest of the plane (in place)."""
        import cv2

        H, W = self.shape
        Hq, Wq = self.quarter
        r1 = Hq if r1 is None else r1
        if self.mirror_x and W > Wq:
            cv2.flip(ok[r0:r1, : W - Wq], 1, dst=ok[r0:r1, Wq:])
        e = min(r1, H - Hq)
        if self.mirror_y and e > r0:
            cv2.flip(ok[r0:e], 0, dst=ok[H - e: H - r0])

    def mirror_lower_rows(self, map_x: NDArray[np.float32], map_y: NDArray[np.float32],
                          ok: NDArray[np.uint8]) -> None:
        """Fill the rows below :attr:`quarter`'s from the top rows mirrored along y only
        (sample ``(H-1-j, i)`` is ``(j, i)`` mirrored: same x, ``y' = 2 c_y - y``), with
        the mask ``ok``; in place."""
        H = self.shape[0]
        rows = self.quarter[0]
        n = H - rows
        map_x[rows:] = map_x[:n][::-1]
        np.subtract(np.float32(2.0 * self.cy), map_y[:n][::-1], out=map_y[rows:])
        ok[rows:] = ok[:n][::-1]

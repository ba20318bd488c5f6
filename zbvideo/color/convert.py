"""Y'CbCr planes ↔ float R'G'B' pixels, at any bit depth, range, matrix and subsampling.

:func:`planes_to_rgb` turns the integer planes of a decoded frame into
float32 non-linear R'G'B' (nominal range 0–1, not clipped: super-whites and
out-of-gamut combinations survive) and :func:`rgb_to_planes` turns such
pixels back into integer planes. They frame the OCIO conversion of
``--resample-in linear``: planes → R'G'B' → linear → remap → R'G'B' → planes.

Subsampled chroma is upsampled for the conversion and downsampled back
(:class:`ChromaResampler`), aware of its siting (docs/conventions.md §3: sample ``i``
of a chroma plane sits at luma position ``sub·i + offset``):

- *up*: linear interpolation at each luma position, edges replicated
  (``U``, a sparse matrix per axis, applied separably: ``Uy · C · Uxᵀ``);
- *down*: the least-squares inverse of *up* (a consistent, oblique-projection
  resampler): the chroma plane whose upsampling is closest to the full-resolution
  chroma, ``C = (UyᵀUy)⁻¹ Uyᵀ X Ux (UxᵀUx)⁻¹``. ``UᵀU`` is tridiagonal and
  positive definite, so each axis costs one sparse product and one banded
  Cholesky solve. Down(up(C)) = C exactly (to float rounding), which is what
  makes the no-geometry round trip move no code value; plain decimation or a
  box filter would blur or shift chroma on every pass.

Conventions (ITU-R BT.601/709/2020, FFmpeg): with ``n`` bits, limited ("tv")
range puts Y' at ``16·2ⁿ⁻⁸ + 219·2ⁿ⁻⁸·Y'`` and Cb, Cr at ``128·2ⁿ⁻⁸ + 224·2ⁿ⁻⁸·C``;
full ("pc") range at ``(2ⁿ-1)·Y'`` and ``2ⁿ⁻¹ + (2ⁿ-1)·C``. ``Y' = Kr·R' + Kg·G' +
Kb·B'``, ``Cb = (B'-Y') / (2(1-Kb))``, ``Cr = (R'-Y') / (2(1-Kr))``. Planar RGB
(``gbrp``: planes G, B, R) and gray (one luma plane) are handled too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import scipy.sparse
from numpy.typing import NDArray

from zbvideo.color.tags import MATRIX_COEFFICIENTS
from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.grid import PlaneLayout

__all__ = ["ChromaResampler", "YuvSpec", "planes_to_rgb", "rgb_to_planes"]


@dataclass(frozen=True)
class YuvSpec:
    """How a frame's colour planes encode R'G'B'.

    Attributes
    ----------
    bits : int
        Bits per sample (8–16).
    sub_x, sub_y : int
        Chroma subsampling factors (1, 1 for 4:4:4, RGB and gray).
    siting : str
        FFmpeg chroma location of subsampled chroma (``left``, ``center``,
        ``topleft`` ...; see :meth:`~zbvideo.geometry.grid.PlaneLayout.chroma`).
    full_range : bool
        Full ("pc") range; else limited ("tv"). RGB is always full range.
    matrix : str
        Y'CbCr matrix (a key of :data:`~zbvideo.color.tags.MATRIX_COEFFICIENTS`),
        ``"gbr"`` for planar RGB (planes G, B, R) or ``"gray"`` for one luma plane.
    """

    bits: int
    sub_x: int = 1
    sub_y: int = 1
    siting: str = "left"
    full_range: bool = False
    matrix: str = "bt709"

    def __post_init__(self) -> None:
        if not 8 <= self.bits <= 16:
            raise InvalidArgumentError(f"{self.bits}-bit samples: only 8 to 16 bits are supported")
        if self.matrix not in (*MATRIX_COEFFICIENTS, "gbr", "gray"):
            raise InvalidArgumentError(
                f"Y'CbCr matrix {self.matrix!r} is not supported for linear-light resampling "
                f"(supported: {', '.join(MATRIX_COEFFICIENTS)}); use --resample-in signal"
            )

    @property
    def dtype(self) -> np.dtype:
        """Sample dtype: uint8 up to 8 bits, uint16 above."""
        return np.dtype(np.uint8 if self.bits <= 8 else np.uint16)

    @property
    def max_code(self) -> int:
        """Largest code value, ``2**bits - 1``."""
        return (1 << self.bits) - 1

    @property
    def has_chroma(self) -> bool:
        """Y'CbCr with Cb and Cr planes (not RGB or gray)."""
        return self.matrix not in ("gbr", "gray")

    def luma_scale_offset(self) -> tuple[float, float]:
        """``(scale, offset)`` with ``code = offset + scale · Y'`` (also R', G', B' for RGB)."""
        if self.full_range or self.matrix == "gbr":
            return float(self.max_code), 0.0
        k = float(1 << (self.bits - 8))
        return 219.0 * k, 16.0 * k

    def chroma_scale_offset(self) -> tuple[float, float]:
        """``(scale, offset)`` with ``code = offset + scale · C`` for Cb and Cr."""
        if self.full_range:
            return float(self.max_code), float(1 << (self.bits - 1))
        k = float(1 << (self.bits - 8))
        return 224.0 * k, 128.0 * k


# ------------------------------------------------------------------------- chroma


@dataclass(frozen=True, eq=False)
class _Axis:
    """One axis of the chroma resampling: ``U`` (n_full × n_sub), ``Uᵀ`` and ``UᵀU``'s factors.

    ``UᵀU`` is symmetric tridiagonal; its LDLᵀ-style (Thomas) factors are kept
    as ``inv_m`` (reciprocal pivots), ``cp`` (upper multipliers) and ``off``
    (the off-diagonal), float32, for :func:`_tridiag_solve`.
    """

    u: scipy.sparse.csr_array
    ut: scipy.sparse.csr_array
    inv_m: NDArray[np.float32]
    cp: NDArray[np.float32]
    off: NDArray[np.float32]


@lru_cache(maxsize=32)
def _axis(n_full: int, sub: int, offset: float) -> _Axis:
    """Upsampling matrix of one axis (linear interpolation, edges replicated) and its Gram."""
    n_sub = -(-n_full // sub)
    t = (np.arange(n_full, dtype=np.float64) - offset) / sub
    t = np.clip(t, 0.0, n_sub - 1.0)
    i0 = np.minimum(np.floor(t).astype(np.int64), max(n_sub - 2, 0))
    w1 = t - i0
    rows = np.repeat(np.arange(n_full), 2)
    cols = np.stack([i0, np.minimum(i0 + 1, n_sub - 1)], axis=1).ravel()
    vals = np.stack([1.0 - w1, w1], axis=1).ravel()
    u64 = scipy.sparse.csr_array((vals, (rows, cols)), shape=(n_full, n_sub))
    u64.sum_duplicates()
    gram = scipy.sparse.csr_array(u64.T @ u64)
    diag = np.asarray(gram.diagonal(0), dtype=np.float64)
    off = np.asarray(gram.diagonal(1), dtype=np.float64) if n_sub > 1 else np.zeros(0)
    # Thomas factors of the SPD tridiagonal Gram matrix (no pivoting needed).
    inv_m = np.empty(n_sub)
    cp = np.empty(max(n_sub - 1, 0))
    inv_m[0] = 1.0 / diag[0]
    for i in range(n_sub - 1):
        cp[i] = off[i] * inv_m[i]
        inv_m[i + 1] = 1.0 / (diag[i + 1] - off[i] * cp[i])
    u = u64.astype(np.float32)
    return _Axis(u, scipy.sparse.csr_array(u.T), inv_m.astype(np.float32),
                 cp.astype(np.float32), off.astype(np.float32))


def _tridiag_solve(b: NDArray[np.float32], ax: _Axis) -> NDArray[np.float32]:
    """Solve ``(UᵀU) x = b`` along axis 0 of ``b`` (n_sub, k), in place (Thomas algorithm)."""
    inv_m, cp, off = ax.inv_m, ax.cp, ax.off
    n = b.shape[0]
    b[0] *= inv_m[0]
    for i in range(1, n):
        row = b[i]
        row -= off[i - 1] * b[i - 1]
        row *= inv_m[i]
    for i in range(n - 2, -1, -1):
        b[i] -= cp[i] * b[i + 1]
    return b


class ChromaResampler:
    """Siting-aware chroma upsampling and its least-squares inverse, for one frame size.

    Parameters
    ----------
    width, height : int
        Full-resolution (luma) size.
    sub_x, sub_y : int
        Subsampling factors.
    siting : str
        FFmpeg chroma location name.
    """

    def __init__(self, width: int, height: int, sub_x: int, sub_y: int, siting: str) -> None:
        lay = PlaneLayout.chroma(sub_x, sub_y, siting)
        self.width, self.height = width, height
        self.sub_x, self.sub_y = sub_x, sub_y
        self.plane_width, self.plane_height = lay.plane_size(width, height)
        self._x = _axis(width, sub_x, lay.offset_x) if sub_x > 1 else None
        self._y = _axis(height, sub_y, lay.offset_y) if sub_y > 1 else None

    def up(self, plane: NDArray) -> NDArray[np.float32]:
        """Full-resolution float32 (height, width) values of a chroma plane (h, w)."""
        out = np.asarray(plane, dtype=np.float32)
        if self._y is not None:
            out = self._y.u @ out
        if self._x is not None:
            # Rows of the transposed plane are columns: one sparse product, one transpose.
            out = cv2.transpose(np.ascontiguousarray(self._x.u @ cv2.transpose(
                np.ascontiguousarray(out))))
        return np.ascontiguousarray(out, dtype=np.float32)

    def down(self, full: NDArray[np.float32]) -> NDArray[np.float32]:
        """The chroma plane (h, w) whose :meth:`up` is closest (least squares) to ``full``."""
        out = np.ascontiguousarray(full, dtype=np.float32)
        if self._y is not None:
            out = _tridiag_solve(np.ascontiguousarray(self._y.ut @ out, dtype=np.float32),
                                 self._y)
        if self._x is not None:
            bt = np.ascontiguousarray(self._x.ut @ cv2.transpose(out), dtype=np.float32)
            out = cv2.transpose(_tridiag_solve(bt, self._x))
        return out


# ------------------------------------------------------------------- conversions


def _check_planes(planes: Sequence[NDArray], spec: YuvSpec, width: int, height: int,
                  chroma: ChromaResampler | None) -> None:
    need = 1 if spec.matrix == "gray" else 3
    if len(planes) != need:
        raise InvalidArgumentError(f"{len(planes)} colour planes given, {need} expected "
                                   f"for matrix {spec.matrix!r}")
    for i, p in enumerate(planes):
        if spec.has_chroma and i > 0:
            want = ((chroma.plane_height, chroma.plane_width) if chroma is not None
                    else (height, width))
        else:
            want = (height, width)
        if p.shape != want:
            raise InvalidArgumentError(f"plane {i} has shape {p.shape}, expected {want}")


def planes_to_rgb(planes: Sequence[NDArray], spec: YuvSpec,
                  chroma: ChromaResampler | None = None) -> NDArray[np.float32]:
    """Integer colour planes → non-linear R'G'B'.

    Parameters
    ----------
    planes : sequence of numpy.ndarray
        ``[Y, Cb, Cr]`` (luma (H, W), chroma (h, w)), ``[G, B, R]`` for
        ``gbr`` or ``[Y]`` for ``gray``; uint8 or uint16 code values.
    spec : YuvSpec
        Their encoding.
    chroma : ChromaResampler, optional
        Reused per job when the chroma is subsampled (built here otherwise).

    Returns
    -------
    numpy.ndarray of float32, shape (H, W, 3), C-contiguous
        R', G', B' with 0 = black and 1 = nominal peak; not clipped.
    """
    h, w = planes[0].shape[:2]
    if spec.has_chroma and (spec.sub_x > 1 or spec.sub_y > 1) and chroma is None:
        chroma = ChromaResampler(w, h, spec.sub_x, spec.sub_y, spec.siting)
    _check_planes(planes, spec, w, h, chroma)
    ys, yo = spec.luma_scale_offset()
    rgb = np.empty((h, w, 3), dtype=np.float32)
    if spec.matrix == "gray":
        y = (planes[0].astype(np.float32) - yo) * np.float32(1.0 / ys)
        rgb[...] = y[:, :, None]
        return rgb
    if spec.matrix == "gbr":
        for ch, p in zip((1, 2, 0), planes, strict=True):
            rgb[:, :, ch] = (p.astype(np.float32) - yo) * np.float32(1.0 / ys)
        return rgb
    m = _code_to_rgb(spec)
    cb = planes[1].astype(np.float32)
    cr = planes[2].astype(np.float32)
    if chroma is not None:
        cb, cr = chroma.up(cb), chroma.up(cr)
    ycc = cv2.merge([planes[0].astype(np.float32), cb, cr])
    return np.ascontiguousarray(cv2.transform(ycc, m), dtype=np.float32)


@lru_cache(maxsize=64)
def _ycc_matrix(matrix: str) -> NDArray[np.float64]:
    """3×3 matrix taking normalized (Y', Cb, Cr) to (R', G', B')."""
    kr, kb = MATRIX_COEFFICIENTS[matrix]
    kg = 1.0 - kr - kb
    return np.array([[1.0, 0.0, 2.0 * (1.0 - kr)],
                     [1.0, -2.0 * kb * (1.0 - kb) / kg, -2.0 * kr * (1.0 - kr) / kg],
                     [1.0, 2.0 * (1.0 - kb), 0.0]])


def _code_to_rgb(spec: YuvSpec) -> NDArray[np.float64]:
    """3×4 affine map (for ``cv2.transform``): Y'CbCr code values → R'G'B'."""
    ys, yo = spec.luma_scale_offset()
    cs, co = spec.chroma_scale_offset()
    a = _ycc_matrix(spec.matrix) @ np.diag([1.0 / ys, 1.0 / cs, 1.0 / cs])
    return np.hstack([a, -(a @ np.array([yo, co, co]))[:, None]])


def _rgb_to_code(spec: YuvSpec) -> NDArray[np.float64]:
    """3×4 affine map (for ``cv2.transform``): R'G'B' → Y'CbCr code values (unrounded)."""
    ys, yo = spec.luma_scale_offset()
    cs, co = spec.chroma_scale_offset()
    a = np.diag([ys, cs, cs]) @ np.linalg.inv(_ycc_matrix(spec.matrix))
    return np.hstack([a, np.array([[yo], [co], [co]])])


def _quantize(x: NDArray[np.float32], scale: float, offset: float, spec: YuvSpec,
              out: NDArray | None) -> NDArray:
    """Round ``offset + scale·x`` to code values (``x`` is a temporary and may be overwritten)."""
    if scale == 1.0 and offset == 0.0:
        v = x
    else:
        v = x * np.float32(scale)
        v += np.float32(offset)
    np.clip(v, 0.0, float(spec.max_code), out=v)
    np.rint(v, out=v)
    if out is None:
        return v.astype(spec.dtype)
    np.copyto(out, v, casting="unsafe")
    return out


def rgb_to_planes(rgb: NDArray[np.float32], spec: YuvSpec,
                  chroma: ChromaResampler | None = None,
                  out: Sequence[NDArray] | None = None) -> list[NDArray]:
    """Non-linear R'G'B' → integer colour planes (the inverse of :func:`planes_to_rgb`).

    Parameters
    ----------
    rgb : numpy.ndarray of float32, shape (H, W, 3)
        R', G', B' (0–1 nominal; values beyond are clipped to the code range).
    spec : YuvSpec
        The encoding to produce.
    chroma : ChromaResampler, optional
        Reused per job when the chroma is subsampled.
    out : sequence of numpy.ndarray, optional
        Planes to write into (e.g. numpy views of an output frame's planes).

    Returns
    -------
    list of numpy.ndarray
        The planes (``out`` when given), dtype ``spec.dtype``, rounded to
        the nearest code value.
    """
    h, w = rgb.shape[:2]
    ys, yo = spec.luma_scale_offset()
    outs: list[NDArray | None] = list(out) if out is not None else [None, None, None]
    if spec.matrix == "gray":
        kr, kb = MATRIX_COEFFICIENTS["bt709"]
        y = (np.float32(kr) * rgb[:, :, 0] + np.float32(1 - kr - kb) * rgb[:, :, 1]
             + np.float32(kb) * rgb[:, :, 2])
        return [_quantize(y, ys, yo, spec, outs[0])]
    if spec.matrix == "gbr":
        return [_quantize(np.ascontiguousarray(rgb[:, :, ch]), ys, yo, spec, o)
                for ch, o in zip((1, 2, 0), outs, strict=True)]
    if spec.has_chroma and (spec.sub_x > 1 or spec.sub_y > 1) and chroma is None:
        chroma = ChromaResampler(w, h, spec.sub_x, spec.sub_y, spec.siting)
    ycc = cv2.transform(np.ascontiguousarray(rgb, dtype=np.float32), _rgb_to_code(spec))
    y, cb, cr = (np.ascontiguousarray(ycc[:, :, i]) for i in range(3))  # faster than cv2.split
    if chroma is not None:
        cb, cr = chroma.down(cb), chroma.down(cr)
    return [_quantize(y, 1.0, 0.0, spec, outs[0]), _quantize(cb, 1.0, 0.0, spec, outs[1]),
            _quantize(cr, 1.0, 0.0, spec, outs[2])]

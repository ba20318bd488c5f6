"""Lookup tables of per-channel transfer functions (the fast path of ``--resample-in linear``).

When an OCIO processor pair ``signal → linear → signal`` reduces to one curve per channel
(the working spaces :meth:`~zbvideo.color.processors.ColorContext.working_for` picks do,
unless a named colour space needs a gamut matrix), each direction is a 1-D function, and
a table serves it for a few nanoseconds a sample instead of OCIO's evaluation of the curve
(and the compander's passes, which the tables include):

- *to linear*: ``N = 2**20`` entries uniform over the signal range ``[-SPAN, SPAN]``
  (:attr:`~zbvideo.color.processors.SignalCompander.SPAN`; legal Y'CbCr decodes inside
  it); a sample is rounded to the nearest entry (4.3e-6 in signal, under 0.01 of a
  12-bit code) and values beyond the range take the end entries;
- *from linear*: indexed by the top 21 bits of the float32 sample (sign, exponent and 12
  mantissa bits), i.e. a table in ``log |L|`` with 4096 entries per octave, holding the
  curve at each bucket's centre: relative error in light at most 2⁻¹³, which a transfer
  function's slope turns into at most about 0.1 of a 12-bit code (the compander's
  expanded range, far out of gamut, is where it is largest).

Every entry is computed by the OCIO processors themselves (with the compander), so the
tables agree with the exact path up to their resolution; :meth:`TransferTables.build`
checks that on random colours (not only greys) and returns None where the pair is not
per-channel (a gamut matrix between the curves) or the tables would be off.

Samples are processed in row bands of :data:`BAND` samples, so an index band stays in
cache between its computation and its lookup.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # pragma: no cover
    from zbvideo.color.processors import SignalCompander

__all__ = ["BAND", "SPAN", "TransferTables"]

#: Signal range of the forward table (the compander's span).
SPAN = 2.25
#: Entries of the forward table.
FORWARD_SIZE = 1 << 20
#: The inverse table's index is the float32 sample's bits shifted right by this.
INVERSE_SHIFT = 11
#: Samples per band.
BAND = 1 << 16
#: Largest difference from the OCIO path :meth:`TransferTables.build` accepts, in codes
#: of the samples' bit depth.
TOLERANCE_CODES = 0.25


def _apply(proc: Any, rgb: NDArray[np.float32]) -> None:
    proc.applyRGB(rgb.reshape(-1, 3))


@dataclass(frozen=True, eq=False)
class TransferTables:
    """The two directions of a per-channel processor pair as lookup tables.

    Attributes
    ----------
    forward : numpy.ndarray of float32, shape (C, FORWARD_SIZE)
        Linear light at signal ``-SPAN + i · 2·SPAN / (FORWARD_SIZE - 1)``; C is 1 when
        the three channels share the curve, else 3 (R, G, B).
    inverse : numpy.ndarray of float32, shape (C, 2**(32 - INVERSE_SHIFT))
        Signal of the linear sample whose float32 bits, shifted right by
        ``INVERSE_SHIFT``, give the index.
    compander : SignalCompander or None
        The compander the tables include (the warper uses them only with this one).
    """

    forward: NDArray[np.float32]
    inverse: NDArray[np.float32]
    compander: SignalCompander | None

    @classmethod
    def build(cls, to_lin: Any, from_lin: Any, compander: SignalCompander | None,
              bits: int, seed: int = 0) -> TransferTables | None:
        """Tables of an OCIO processor pair with its compander, or None where they do not
        reproduce the pair within :data:`TOLERANCE_CODES` codes of ``bits`` bits (the pair
        is not per channel, or its curve too steep for the tables at this depth).

        Parameters
        ----------
        to_lin, from_lin : PyOpenColorIO.CPUProcessor
            Signal → linear and back (float32 RGB).
        compander : SignalCompander or None
            Applied before ``to_lin`` and after ``from_lin``, as the exact path does.
        bits : int
            Bit depth of the samples the tables will serve (the check's tolerance).
        seed : int
            Seed of the random colours of the check.
        """
        def forward_exact(x: NDArray[np.float32]) -> NDArray[np.float32]:
            y = np.ascontiguousarray(x, dtype=np.float32).copy()
            if compander is not None:
                compander.compress(y)
            _apply(to_lin, y)
            return y

        def inverse_exact(v: NDArray[np.float32]) -> NDArray[np.float32]:
            y = np.ascontiguousarray(v, dtype=np.float32).copy()
            _apply(from_lin, y)
            if compander is not None:
                compander.expand(y)
            return y

        x = np.linspace(-SPAN, SPAN, FORWARD_SIZE, dtype=np.float64).astype(np.float32)
        fwd = forward_exact(np.repeat(x[:, None], 3, axis=1)).T
        if not np.all(np.isfinite(fwd)):
            return None
        lo, hi = fwd.min(axis=1), fwd.max(axis=1)
        n_inv = 1 << (32 - INVERSE_SHIFT)
        centres = ((np.arange(n_inv, dtype=np.uint64) << INVERSE_SHIFT)
                   | (1 << (INVERSE_SHIFT - 1))).astype(np.uint32).view(np.float32)
        with np.errstate(invalid="ignore", over="ignore"):
            lights = np.empty((n_inv, 3), np.float32)
            for c in range(3):  # NaN buckets read as 0; every light inside the table's range
                lights[:, c] = np.clip(np.nan_to_num(centres, nan=0.0), lo[c], hi[c])
        inv = inverse_exact(lights).T
        same = all(np.array_equal(fwd[0], fwd[c]) and np.array_equal(inv[0], inv[c])
                   for c in (1, 2))
        tables = cls(np.ascontiguousarray(fwd[:1] if same else fwd),
                     np.ascontiguousarray(inv[:1] if same else inv), compander)
        # The check: random colours (not only greys) through both paths.
        rng = np.random.default_rng(seed)
        probe = rng.uniform(-1.2, 2.2, (4096, 3)).astype(np.float32)
        want_lin = forward_exact(probe)
        got_lin = probe.copy()
        tables.to_linear(got_lin)
        back = got_lin.copy()
        tables.from_linear(back)
        tol = TOLERANCE_CODES / float(1 << bits)
        with np.errstate(invalid="ignore"):
            ok_back = np.abs(back - inverse_exact(want_lin)) <= tol
            # Forward error in signal units: through the exact inverse's local slope.
            ok_fwd = np.abs(inverse_exact(got_lin) - inverse_exact(want_lin)) <= tol
        if not (ok_back.all() and ok_fwd.all()):
            return None
        return tables

    @property
    def nbytes(self) -> int:
        """Memory the tables hold, bytes."""
        return int(self.forward.nbytes + self.inverse.nbytes)

    def to_linear(self, rgb: NDArray[np.float32]) -> None:
        """Signal → linear light, in place.

        Parameters
        ----------
        rgb : numpy.ndarray of float32, shape (..., 3), C-contiguous
            R'G'B' signals (1.0 = nominal peak); overwritten with linear light.
        """
        k = (FORWARD_SIZE - 1) / (2.0 * SPAN)
        flat = _check(rgb)
        idx = np.empty((min(BAND, flat.shape[0]), 3), np.int32)
        for a in range(0, flat.shape[0], BAND):
            band = flat[a:a + BAND]
            ix = idx[:band.shape[0]]
            ix = cv2.addWeighted(band, k, band, 0.0, SPAN * k, dst=ix, dtype=cv2.CV_32S)
            _lookup(self.forward, ix, band)

    def from_linear(self, rgb: NDArray[np.float32]) -> None:
        """Linear light → signal, in place (``rgb`` as in :meth:`to_linear`)."""
        flat = _check(rgb)
        idx = np.empty((min(BAND, flat.shape[0]), 3), np.uint32)
        for a in range(0, flat.shape[0], BAND):
            band = flat[a:a + BAND]
            ix = idx[:band.shape[0]]
            np.right_shift(band.view(np.uint32), INVERSE_SHIFT, out=ix)
            _lookup(self.inverse, ix, band)


def _check(rgb: NDArray[np.float32]) -> NDArray[np.float32]:
    if rgb.dtype != np.float32 or rgb.shape[-1] != 3 or not rgb.flags.c_contiguous:
        raise TypeError("transfer tables need a C-contiguous float32 array of shape (..., 3)")
    return rgb.reshape(-1, 3)


def _lookup(table: NDArray[np.float32], idx: NDArray, out: NDArray[np.float32]) -> None:
    """``out[i, c] = table[c or 0, idx[i, c]]`` (indices clamped to the table)."""
    if table.shape[0] == 1:
        np.take(table[0], idx, out=out, mode="clip")
        return
    for c in range(3):
        out[:, c] = np.take(table[c], idx[:, c], mode="clip")

"""HDR static metadata: read from a decoded frame's side data, written as encoder parameters.

Mastering display colour volume and content light level (SMPTE ST 2086 and
CTA-861.3) travel on FFmpeg frames as ``AVMasteringDisplayMetadata`` and
``AVContentLightMetadata`` side data; :class:`HdrMetadata` parses them and
gives the parameters of the encoders that can write them into the bitstream
(libx265, libsvtav1; see :mod:`zbvideo.io.encode`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from fractions import Fraction

__all__ = ["HdrMetadata"]


@dataclass(frozen=True)
class HdrMetadata:
    """HDR static metadata of a stream.

    Attributes
    ----------
    primaries : tuple of 3 (x, y) Fractions, or None
        Mastering display primaries R, G, B (CIE 1931 xy).
    white_point : (x, y) Fractions, or None
    min_luminance, max_luminance : Fraction or None
        Mastering display luminance, cd/m².
    max_cll, max_fall : int or None
        Content light level: maximum and maximum frame-average, cd/m².
    """

    primaries: tuple[tuple[Fraction, Fraction], ...] | None = None
    white_point: tuple[Fraction, Fraction] | None = None
    min_luminance: Fraction | None = None
    max_luminance: Fraction | None = None
    max_cll: int | None = None
    max_fall: int | None = None

    @property
    def has_mastering(self) -> bool:
        """Mastering display colour volume present."""
        return self.primaries is not None or self.max_luminance is not None

    @property
    def has_cll(self) -> bool:
        """Content light level present."""
        return self.max_cll is not None

    @classmethod
    def from_side_data(cls, mastering: bytes | None, cll: bytes | None) -> HdrMetadata:
        """Parse FFmpeg's ``AVMasteringDisplayMetadata`` and ``AVContentLightMetadata``.

        Parameters
        ----------
        mastering : bytes or None
            88 bytes: 10 AVRationals (R, G, B xy; white xy; min, max
            luminance) then ``has_primaries``, ``has_luminance``.
        cll : bytes or None
            8 bytes: ``MaxCLL``, ``MaxFALL`` (unsigned).
        """
        kw: dict = {}
        if mastering is not None and len(mastering) >= 88:
            v = struct.unpack("<20i2i", mastering[:88])
            rat = [Fraction(v[2 * i], v[2 * i + 1]) if v[2 * i + 1] else Fraction(0)
                   for i in range(10)]
            if v[20]:
                kw["primaries"] = ((rat[0], rat[1]), (rat[2], rat[3]), (rat[4], rat[5]))
                kw["white_point"] = (rat[6], rat[7])
            if v[21]:
                kw["min_luminance"] = rat[8]
                kw["max_luminance"] = rat[9]
        if cll is not None and len(cll) >= 8:
            kw["max_cll"], kw["max_fall"] = struct.unpack("<2I", cll[:8])
        return cls(**kw)

    def x265_params(self) -> list[str]:
        """``master-display``/``max-cll`` values for x265 (0.00002 xy, 0.0001 cd/m² units)."""
        out: list[str] = []
        if self.primaries is not None and self.white_point is not None:
            (rx, ry), (gx, gy), (bx, by) = self.primaries
            wx, wy = self.white_point
            c = lambda f: round(f * 50000)  # noqa: E731
            lmax = round((self.max_luminance or 0) * 10000)
            lmin = round((self.min_luminance or 0) * 10000)
            out.append(f"master-display=G({c(gx)},{c(gy)})B({c(bx)},{c(by)})"
                       f"R({c(rx)},{c(ry)})WP({c(wx)},{c(wy)})L({lmax},{lmin})")
        if self.max_cll is not None:
            out.append(f"max-cll={self.max_cll},{self.max_fall or 0}")
        return out

    def svtav1_params(self) -> list[str]:
        """``mastering-display``/``content-light`` values for SVT-AV1 (decimal xy, cd/m²)."""
        out: list[str] = []
        if self.primaries is not None and self.white_point is not None:
            (rx, ry), (gx, gy), (bx, by) = self.primaries
            wx, wy = self.white_point
            d = lambda f: f"{float(f):.5f}"  # noqa: E731
            out.append(f"mastering-display=G({d(gx)},{d(gy)})B({d(bx)},{d(by)})"
                       f"R({d(rx)},{d(ry)})WP({d(wx)},{d(wy)})"
                       f"L({float(self.max_luminance or 0):.4f},"
                       f"{float(self.min_luminance or 0):.4f})")
        if self.max_cll is not None:
            out.append(f"content-light={self.max_cll},{self.max_fall or 0}")
        return out

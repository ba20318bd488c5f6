"""Colour of still pictures: the colour space of an EXR's chromaticities, and ICC helpers.

The EXR files themselves are read and written by :mod:`zbvideo.io.exr`
(:class:`~zbvideo.io.exr.ExrInfo` carries a file's ``chromaticities``: its RGB
primaries and white point). :func:`exr_colorspace` names the OCIO colour space of
an EXR from its chromaticities (OpenEXR's colour interop IDs are aliases in the
OCIO studio config: ``lin_rec709_scene``, ``lin_ap0_scene`` ...), and
:func:`chromaticities_for` gives the chromaticities of a primaries tag.

ICC profiles of PNG/JPEG/TIFF are carried by :mod:`zbvideo.io.stills`;
:func:`icc_description` and :func:`srgb_icc_profile` help callers report one
and tag a display-referred sRGB output (previews of HDR footage).
"""

from __future__ import annotations

from typing import Any

from zbvideo.color.tags import PRIMARIES
from zbvideo.errors import OutputFileError
from zbvideo.io.exr import ExrInfo, load_openexr

__all__ = [
    "chromaticities_for",
    "exr_colorspace",
    "icc_description",
    "srgb_icc_profile",
]


def chromaticities_for(primaries: str) -> tuple[float, ...]:
    """The EXR ``chromaticities`` of a primaries tag (``bt709``, ``bt2020``, ``smpte432`` ...)."""
    if primaries not in PRIMARIES:
        raise OutputFileError(f"no chromaticities known for primaries {primaries!r} "
                              f"(known: {', '.join(PRIMARIES)})")
    return tuple(float(c) for xy in PRIMARIES[primaries] for c in xy)


def exr_colorspace(info: ExrInfo, context: Any | None = None) -> str | None:
    """The OCIO colour space of an EXR: linear, scene-referred, with its chromaticities.

    Parameters
    ----------
    info : ExrInfo
        From :func:`~zbvideo.io.exr.read_exr` (no chromaticities: BT.709 primaries).
    context : ColorContext, optional
        The OCIO config (default: the job's default).

    Returns
    -------
    str or None
        The canonical colour-space name, or None when the chromaticities are
        not one of OpenEXR's interop spaces or the config lacks it.
    """
    from zbvideo.color.processors import color_context

    oexr = load_openexr()
    chroma = info.chromaticities or chromaticities_for("bt709")
    interop = oexr.chromaticitiesToColorInteropID(chroma)
    if not interop:
        return None
    ctx = context or color_context()
    cs = ctx.config.getColorSpace(str(interop))
    return None if cs is None else str(cs.getName())


def icc_description(icc: bytes) -> str | None:
    """The description (``desc`` tag) of an ICC profile, or None if it cannot be parsed."""
    import io

    try:
        from PIL import ImageCms

        prof = ImageCms.ImageCmsProfile(io.BytesIO(icc))
        return str(ImageCms.getProfileDescription(prof)).strip() or None
    except (OSError, ImportError, ValueError, TypeError):
        return None


def srgb_icc_profile() -> bytes:
    """An sRGB ICC profile (Little CMS's built-in), to tag display-referred sRGB outputs."""
    from PIL import ImageCms

    return bytes(ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes())

"""EXIF and TIFF details of still pictures that OpenCV does not handle (Pillow, tifffile).

Helpers of :mod:`zbvideo.io.stills`: the EXIF orientation and 35 mm focal length,
turning a stored picture upright and marking its EXIF block upright, and the TIFF
specifics (ICC profile, photometric tag, unassociated alpha, samples as stored).
Pillow is a dependency; ``tifffile`` is optional and each helper returns None
(leaving the work to OpenCV) when it is missing. A damaged tag never stops a
picture from loading: the helpers fall back to "upright, focal unknown".
"""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "apply_orientation",
    "exif_tags",
    "read_tiff_samples",
    "set_orientation_upright",
    "tiff_icc",
    "tiff_photometric",
    "tiff_tags",
    "tiff_unassociated_alpha_8bit",
    "unpremultiply",
]

#: EXIF tags used here.
_TAG_ORIENTATION = 0x0112
_TAG_EXIF_IFD = 0x8769
_TAG_FOCAL_35MM = 0xA405


def exif_tags(exif: bytes) -> tuple[int, float | None]:
    """Orientation and 35 mm-equivalent focal length of an EXIF block (read with Pillow)."""
    from PIL import Image

    ex = Image.Exif()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ex.load(exif if exif.startswith(b"Exif\x00\x00") else b"Exif\x00\x00" + exif)
            orient = int(ex.get(_TAG_ORIENTATION, 1) or 1)
            focal = ex.get_ifd(_TAG_EXIF_IFD).get(_TAG_FOCAL_35MM)
    except Exception:  # a damaged EXIF block must not stop the picture from loading
        return 1, None
    if orient not in range(1, 9):
        orient = 1
    try:
        f35 = float(focal) if focal is not None else None
    except (TypeError, ValueError):
        f35 = None
    return orient, (f35 if f35 is not None and f35 > 0 else None)


def tiff_icc(path: Path) -> bytes | None:
    """ICC profile of a TIFF (OpenCV returns no TIFF metadata), via tifffile if installed."""
    try:
        import tifffile
    except ImportError:
        return None
    try:
        with tifffile.TiffFile(path) as tf:
            icc = tf.pages[0].iccprofile
    except Exception:  # unreadable metadata must not stop the picture from loading
        return None
    return bytes(icc) if icc else None


def read_tiff_samples(path: Path) -> NDArray | None:
    """The stored samples of a TIFF's first page via tifffile (None: let OpenCV read it).

    OpenCV decodes 8-bit RGBA TIFFs through libtiff's RGBA interface, which
    premultiplies unassociated alpha (colour is lost where alpha is low);
    tifffile returns the samples as stored. Only plain RGB/grey layouts are
    taken here; anything else (palette, CMYK, YCbCr, codecs tifffile lacks
    without ``imagecodecs``) is left to OpenCV.
    """
    try:
        import tifffile
    except ImportError:
        return None
    try:
        with tifffile.TiffFile(path) as tf:
            page = tf.pages[0]
            photometric = int(page.photometric)
            spp = int(page.samplesperpixel)
            if page.dtype not in (np.uint8, np.uint16, np.float32):
                return None
            if not ((photometric == 2 and spp in (3, 4)) or (photometric == 1 and spp in (1, 2))):
                return None  # not RGB(A) / grey(+alpha): OpenCV converts it
            data = page.asarray()
    except Exception:  # unsupported codec or layout: OpenCV's turn (it reports damage)
        return None
    if page.planarconfig == 2 and data.ndim == 3 and spp > 1:  # separate planes
        data = np.moveaxis(data, 0, -1)
    if data.ndim != (2 if spp == 1 else 3):
        return None
    if spp == 2:  # grey + alpha → BGRA, as OpenCV returns grey-alpha PNGs
        data = np.concatenate([data[..., :1]] * 3 + [data[..., 1:2]], axis=2)
    elif spp == 3:
        data = data[..., ::-1]
    elif spp == 4:
        data = data[..., [2, 1, 0, 3]]
    return np.ascontiguousarray(data)


def tiff_photometric(path: Path) -> int | None:
    """The TIFF's PhotometricInterpretation tag (262), read with Pillow; None if unknown."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Pillow's complaints are not ours to print
            with Image.open(path) as im:
                value = im.tag_v2.get(262)
    except Exception:
        return None
    return int(value) if isinstance(value, int) else None


def tiff_unassociated_alpha_8bit(path: Path, img: NDArray) -> bool:
    """True when OpenCV read an 8-bit RGBA TIFF whose alpha is tagged unassociated."""
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 4:
        return False
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Pillow's complaints are not ours to print
            with Image.open(path) as im:
                extra = im.tag_v2.get(338)  # ExtraSamples
    except Exception:
        return False
    first = extra[0] if isinstance(extra, tuple) and extra else extra
    return first == 2


def unpremultiply(img: NDArray) -> NDArray:
    """Undo libtiff's premultiplication of 8-bit BGRA (exact where alpha is 255)."""
    a = img[..., 3:4].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(a > 0, img[..., :3] * (255.0 / a), 0.0)
    out = img.copy()
    out[..., :3] = np.clip(np.rint(c), 0, 255).astype(np.uint8)
    return out


def tiff_tags(path: Path) -> tuple[int, float | None]:
    """Orientation and 35 mm focal length of a TIFF (its own tags), via Pillow.

    A TIFF's IFD0 holds its structure (sizes, strips), so it is not carried as
    an EXIF block into other formats; only these two values are read.
    """
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Pillow's complaints are not ours to print
            with Image.open(path) as im:
                ex = im.getexif()
                raw = b"Exif\x00\x00" + ex.tobytes().removeprefix(b"Exif\x00\x00")
    except Exception:  # Pillow cannot open every TIFF OpenCV reads (16-bit RGB)
        return 1, None
    return exif_tags(raw)


def set_orientation_upright(exif: bytes) -> bytes:
    """The EXIF block with its IFD0 Orientation (0x0112) set to 1, edited in place.

    Editing the one entry keeps every other byte (maker notes hold absolute
    offsets that a re-serialisation would break).
    """
    if len(exif) < 8 or exif[:2] not in (b"II", b"MM"):
        return exif
    end = "<" if exif[:2] == b"II" else ">"
    try:
        (ifd0,) = struct.unpack_from(end + "I", exif, 4)
        (count,) = struct.unpack_from(end + "H", exif, ifd0)
        out = bytearray(exif)
        for k in range(count):
            pos = ifd0 + 2 + 12 * k
            tag, typ = struct.unpack_from(end + "HH", exif, pos)
            if tag == _TAG_ORIENTATION and typ == 3:  # SHORT, value inline
                struct.pack_into(end + "H", out, pos + 8, 1)
                return bytes(out)
    except struct.error:
        return exif
    return exif


def apply_orientation(image: NDArray, orientation: int) -> NDArray:
    """Turn a stored picture upright following its EXIF orientation (1–8)."""
    ops = {
        1: lambda a: a,
        2: lambda a: a[:, ::-1],                      # mirrored horizontally
        3: lambda a: a[::-1, ::-1],                   # rotated 180°
        4: lambda a: a[::-1, :],                      # mirrored vertically
        5: lambda a: a.swapaxes(0, 1),                # transposed
        6: lambda a: np.rot90(a, -1),                 # shown rotated 90° clockwise
        7: lambda a: a[::-1, ::-1].swapaxes(0, 1),    # transversed
        8: lambda a: np.rot90(a, 1),                  # shown rotated 90° counter-clockwise
    }
    return np.ascontiguousarray(ops[orientation](image))

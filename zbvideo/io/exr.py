"""OpenEXR files: pictures with their chromaticities, and named float channels (STMaps).

OpenCV's wheels are built without OpenEXR, so EXR goes through the OpenEXR
project's own Python bindings (``pip install OpenEXR``; imported lazily, with
a clear error when missing). :func:`read_exr` and :func:`write_exr` keep the
file's sample type (half or float), its compression, its ``chromaticities``
attribute (the RGB primaries and white point: an EXR's colour space) and its
other scalar/string attributes, so a corrected EXR is the same kind of file.
Arrays follow the still path's OpenCV convention: ``(H, W)`` grey, ``(H, W, 3)``
BGR, ``(H, W, 4)`` BGRA. :func:`write_exr_channels` is the one EXR writer.

An EXR without ``chromaticities`` is BT.709/sRGB primaries, D65 (the OpenEXR
convention); naming the colour space of a file's chromaticities is colour
management's (:mod:`zbvideo.color.images`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InputFileError, OutputFileError
from zbvideo.io.output import atomic_output

__all__ = [
    "EXR_SIGNATURE",
    "ExrInfo",
    "is_exr",
    "load_openexr",
    "read_exr",
    "write_exr",
    "write_exr_channels",
]

#: First four bytes of every OpenEXR file.
EXR_SIGNATURE = b"v/1\x01"

#: Header attributes OpenEXR derives from the pixels or the layout (never carried).
_STRUCTURAL = frozenset({"channels", "dataWindow", "displayWindow", "compression", "type",
                         "lineOrder", "tiles", "chunkCount", "version", "name"})


def load_openexr() -> Any:
    """The ``OpenEXR`` module (imported on first use), with a clear error when missing."""
    try:
        import OpenEXR
    except ImportError:
        raise InputFileError("OpenEXR pictures need the OpenEXR Python package: "
                             "pip install OpenEXR") from None
    return OpenEXR


@dataclass(frozen=True)
class ExrInfo:
    """What an EXR holds besides its pixels.

    Attributes
    ----------
    half : bool
        Samples are 16-bit half floats (else 32-bit float).
    chromaticities : tuple of 8 float, or None
        ``(red x, red y, green x, green y, blue x, blue y, white x, white y)``;
        None when the file has none (BT.709 primaries by convention).
    compression : str
        OpenEXR compression name (``ZIP_COMPRESSION`` ...).
    attributes : dict
        Other header attributes (strings, numbers, tuples) to carry.
    """

    half: bool = False
    chromaticities: tuple[float, ...] | None = None
    compression: str = "ZIP_COMPRESSION"
    attributes: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        return {"half": self.half, "chromaticities": self.chromaticities,
                "compression": self.compression}


def is_exr(path: str | os.PathLike[str]) -> bool:
    """Whether a file starts with the OpenEXR signature."""
    with open(path, "rb") as fh:
        return fh.read(4) == EXR_SIGNATURE


def _carry(value: Any) -> bool:
    return isinstance(value, str | int | float | tuple) and not isinstance(value, bool)


def read_exr(path: str | os.PathLike[str]) -> tuple[NDArray[np.float32], ExrInfo]:
    """Read a single-part scanline or tiled EXR with R, G, B (A) or Y channels.

    Returns
    -------
    image : numpy.ndarray of float32, shape (H, W), (H, W, 3) or (H, W, 4)
        Grey, BGR or BGRA (half samples widened to float32, exactly).
    info : ExrInfo
        Sample type, chromaticities, compression and attributes.

    Raises
    ------
    InputFileError
        Missing or damaged file, several parts, a data window other than the
        display window, or channels other than R/G/B/A or Y.
    """
    oexr = load_openexr()
    p = Path(path)
    try:
        with oexr.File(str(p)) as f:
            parts = f.parts if hasattr(f, "parts") else [f]
            if len(parts) != 1:
                raise InputFileError(f"{p}: multi-part EXR ({len(parts)} parts) is not "
                                     "supported; export a single-part file")
            header = dict(f.header())
            channels = {k: np.asarray(v.pixels) for k, v in f.channels().items()}
    except InputFileError:
        raise
    except Exception as exc:
        raise InputFileError(f"{p}: cannot be read as OpenEXR ({exc}); the file is damaged "
                             "or not an EXR") from None
    dw, disp = header.get("dataWindow"), header.get("displayWindow")
    if dw is not None and disp is not None and not all(
            np.array_equal(a, b) for a, b in zip(dw, disp, strict=True)):
        raise InputFileError(f"{p}: the EXR's data window differs from its display window "
                             "(overscan or crop); flatten it to the display window first")
    if "RGBA" in channels or "RGB" in channels:
        key = "RGBA" if "RGBA" in channels else "RGB"
        img = channels[key]
        others = set(channels) - {key}
    elif {"R", "G", "B"} <= set(channels):
        names = ["R", "G", "B"] + (["A"] if "A" in channels else [])
        img = np.stack([channels[n] for n in names], axis=-1)
        others = set(channels) - set(names)
    elif "Y" in channels:
        img = channels["Y"]
        others = set(channels) - {"Y"}
    else:
        raise InputFileError(f"{p}: EXR channels {sorted(channels)} are not R, G, B (A) or Y; "
                             "zbvideo corrects RGB(A) or luminance EXRs")
    if others:
        raise InputFileError(f"{p}: EXR has extra channels {sorted(others)}; zbvideo keeps "
                             "only RGB(A)/Y and would drop them: export those separately")
    if img.dtype not in (np.float16, np.float32):
        raise InputFileError(f"{p}: {img.dtype} EXR samples are not supported (half or float)")
    half = img.dtype == np.float16
    img = img.astype(np.float32)
    if img.ndim == 3:
        img = img[..., [2, 1, 0, 3][: img.shape[2]]]  # RGB(A) → BGR(A)
    chroma = header.get("chromaticities")
    comp = header.get("compression")
    info = ExrInfo(
        half=half,
        chromaticities=tuple(float(v) for v in chroma) if chroma is not None else None,
        compression=getattr(comp, "name", "ZIP_COMPRESSION"),
        attributes={k: v for k, v in header.items()
                    if k not in _STRUCTURAL and k != "chromaticities" and _carry(v)},
    )
    return np.ascontiguousarray(img), info


def write_exr(path: str | os.PathLike[str], image: NDArray, info: ExrInfo | None = None,
              *, half: bool | None = None) -> None:
    """Write an EXR atomically (see :func:`~zbvideo.io.output.atomic_output`).

    Parameters
    ----------
    path : path
        Target (``.exr``).
    image : numpy.ndarray, shape (H, W), (H, W, 3) or (H, W, 4)
        Grey, BGR or BGRA floats.
    info : ExrInfo, optional
        Sample type, chromaticities, compression and attributes to write
        (those of the input, from :func:`read_exr`).
    half : bool, optional
        Store half floats (default: ``info.half``, else float32).

    Raises
    ------
    OutputFileError
        If the array is not a picture or writing fails.
    """
    if image.ndim not in (2, 3) or image.size == 0 or (image.ndim == 3
                                                         and image.shape[2] not in (3, 4)):
        raise OutputFileError(f"{path}: array of shape {image.shape} is not a grey, BGR or "
                              "BGRA picture")
    info = info or ExrInfo()
    use_half = info.half if half is None else half
    dt = np.float16 if use_half else np.float32
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 3:
        rgb = img[..., [2, 1, 0, 3][: img.shape[2]]]
        names = "RGBA"[: img.shape[2]]
        chans = {n: rgb[..., i].astype(dt) for i, n in enumerate(names)}
    else:
        chans = {"Y": img.astype(dt)}
    header: dict[str, Any] = dict(info.attributes)
    if info.chromaticities is not None:
        header["chromaticities"] = tuple(info.chromaticities)
    write_exr_channels(path, chans, header, compression=info.compression)


def write_exr_channels(path: str | os.PathLike[str], channels: Mapping[str, NDArray],
                       attributes: Mapping[str, Any] | None = None, *,
                       compression: str = "ZIP_COMPRESSION") -> None:
    """Write named channels as a single-part scanline EXR, atomically.

    The one EXR writer of the package: :func:`write_exr` (pictures) and the
    STMaps of :mod:`zbvideo.io.maps` go through it. The OpenEXR library adds the
    required header attributes; the bytes depend only on the arguments.

    Parameters
    ----------
    path : path
        Target (``.exr``); a temporary file beside it is renamed on success.
    channels : mapping of str to numpy.ndarray, each shape (H, W)
        Channel name → samples: float16 (HALF) or float32 (FLOAT), all one shape.
        OpenEXR stores them sorted by name.
    attributes : mapping, optional
        Extra header attributes (``chromaticities``, strings, numbers ...).
    compression : str
        OpenEXR compression name (default ``ZIP_COMPRESSION``).

    Raises
    ------
    OutputFileError
        If the channels are not same-shape 2-D half/float arrays, or writing fails.
    """
    oexr = load_openexr()
    chans: dict[str, NDArray] = {}
    shapes = set()
    for name, plane in channels.items():
        arr = np.asarray(plane)
        if arr.ndim != 2 or arr.size == 0 or arr.dtype not in (np.float16, np.float32):
            raise OutputFileError(f"{path}: EXR channel {name!r} of shape {arr.shape} and type "
                                  f"{arr.dtype} is not a 2-D half or float plane")
        shapes.add(arr.shape)
        chans[name] = np.ascontiguousarray(arr)
    if len(shapes) != 1:
        raise OutputFileError(f"{path}: EXR channels differ in shape ({sorted(shapes)}) or "
                              "there are none")
    header: dict[str, Any] = dict(attributes or {})
    header["compression"] = getattr(oexr, compression, oexr.ZIP_COMPRESSION)
    header["type"] = oexr.scanlineimage
    with atomic_output(path) as tmp:
        try:
            with oexr.File(header, chans) as f:
                f.write(str(tmp))
        except Exception as exc:
            raise OutputFileError(f"{path}: writing EXR failed ({exc}); check the disk space "
                                  "and the directory's permissions") from None

"""Read and write still pictures (JPEG, PNG, TIFF, WebP, BMP) with OpenCV.

Arrays are kept in OpenCV's channel order inside zbvideo: ``(H, W)`` grey,
``(H, W, 3)`` BGR or ``(H, W, 4)`` BGRA, in the file's own sample type
(uint8, uint16, float32 for floating-point TIFF). The geometry treats every
channel alike, so the order never matters to a correction; it only matters to
callers that hand pictures to other libraries (flip with ``img[..., ::-1]``).

Reading applies the EXIF orientation, so the array is the picture as viewers
show it (the field of view flags describe that picture); the EXIF block
carried to the output then says "upright". EXIF and ICC profiles are carried
into JPEG and PNG outputs; TIFF outputs keep the ICC profile; WebP and BMP keep
neither (:func:`write_image` reports what it dropped).

TIFF is written with ``tifffile`` when it is installed (alpha tagged as
unassociated alpha, ICC profile embedded, lossless deflate); otherwise with
OpenCV (LZW, no metadata, alpha as an untagged fourth sample). The EXIF and TIFF
tag handling behind this is :mod:`zbvideo.io.still_tags`.

Errors: unreadable, non-image or truncated files raise
:class:`~zbvideo.errors.InputFileError` naming the file; sample types or alpha
that the output format would silently lose raise
:class:`~zbvideo.errors.OutputFileError` naming a format that keeps them.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InputFileError, OutputFileError
from zbvideo.io import still_tags
from zbvideo.io.output import atomic_output, check_input
from zbvideo.io.probe import still_format

__all__ = [
    "OUTPUT_FORMATS",
    "ImageInfo",
    "check_encodable",
    "holds_alpha",
    "output_format",
    "read_image",
    "write_image",
]

#: Output file extensions (lower case) and the format each one writes.
OUTPUT_FORMATS: dict[str, str] = {
    ".png": "png",
    ".jpg": "jpeg",
    ".jpeg": "jpeg",
    ".tif": "tiff",
    ".tiff": "tiff",
    ".webp": "webp",
    ".bmp": "bmp",
    ".exr": "exr",
}

#: Sample types each output format stores without loss.
_FORMAT_DTYPES: dict[str, tuple[type, ...]] = {
    "png": (np.uint8, np.uint16),
    "jpeg": (np.uint8,),
    "tiff": (np.uint8, np.uint16, np.float32),
    "exr": (np.float32,),
    "webp": (np.uint8,),
    "bmp": (np.uint8,),
}

#: Formats that store an alpha channel.
_ALPHA_FORMATS = frozenset({"png", "tiff", "webp", "exr"})

#: Formats whose metadata (EXIF, ICC) OpenCV writes.
_METADATA_FORMATS = frozenset({"png", "jpeg"})

_READABLE = frozenset({"png", "jpeg", "tiff", "webp", "bmp"})


#: Messages of libjpeg/libpng/libtiff that mean the file is damaged.
_DAMAGE_MARKERS = ("premature end", "corrupt", "error", "truncated", "invalid", "bad ")

_STDERR_LOCK = threading.RLock()


@dataclass(frozen=True)
class ImageInfo:
    """What a picture file holds besides its pixels.

    Attributes
    ----------
    format : str
        ``"png"``, ``"jpeg"``, ``"tiff"``, ``"webp"`` or ``"bmp"`` (by content).
    width, height : int
        Size in pixels of the picture as shown (after the EXIF orientation).
    channels : int
        1 (grey), 3 (BGR) or 4 (BGRA).
    bit_depth : int
        Bits per sample: 8, 16 or 32 (float).
    focal_35mm : float or None
        EXIF ``FocalLengthIn35mmFilm`` (tag 0xA405 of the Exif IFD), in mm;
        None when absent or 0 (unknown).
    orientation : int
        EXIF orientation of the file (1–8), already applied to the pixels.
    exif : bytes or None
        The EXIF block (TIFF-structured, no ``Exif\\0\\0`` prefix) with its
        orientation set to 1, carried to outputs that can hold it.
    icc_profile : bytes or None
        The embedded ICC colour profile.
    exr : zbvideo.io.exr.ExrInfo or None
        An EXR's sample type, chromaticities and attributes (EXR inputs only).
    """

    format: str
    width: int
    height: int
    channels: int
    bit_depth: int
    focal_35mm: float | None = None
    orientation: int = 1
    exif: bytes | None = None
    icc_profile: bytes | None = None
    exr: Any = None

    @property
    def has_alpha(self) -> bool:
        """True for 4-channel (BGRA) pictures."""
        return self.channels == 4

    @classmethod
    def of_array(cls, image: NDArray, fmt: str = "png") -> ImageInfo:
        """Describe an in-memory picture (no metadata)."""
        return cls(fmt, int(image.shape[1]), int(image.shape[0]), _channels(image),
                   8 * image.dtype.itemsize)

    def describe(self) -> dict[str, object]:
        """JSON-friendly summary (no binary blobs)."""
        return {
            "format": self.format,
            "size": [self.width, self.height],
            "channels": self.channels,
            "bit_depth": self.bit_depth,
            "focal_35mm": self.focal_35mm,
            "orientation": self.orientation,
            "exif": self.exif is not None,
            "icc_profile": self.icc_profile is not None,
        }


def _channels(image: NDArray) -> int:
    return 1 if image.ndim == 2 else int(image.shape[2])


@contextlib.contextmanager
def _opencv_name(path: str | os.PathLike[str]) -> Iterator[str]:
    """A name OpenCV can open for ``path``.

    OpenCV's Python bindings take file names as UTF-8 and crash (a segmentation fault)
    on a name that is not (read from the command line with ``surrogateescape``). Such a
    path is reached through a symbolic link with an ASCII name in a private temporary
    directory, removed afterwards; the extension is kept where it is ASCII (writers
    choose the format from it).
    """
    name = os.fspath(path)
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        pass
    else:
        yield name
        return
    suffix = Path(name).suffix
    if not suffix.isascii():
        suffix = ""
    with tempfile.TemporaryDirectory(prefix="zbvideo-name.") as d:
        link = os.path.join(d, f"file{suffix}")
        os.symlink(os.path.abspath(name), link)
        yield link


@contextlib.contextmanager
def _captured_c_stderr() -> Iterator[list[str]]:
    """Send what C libraries print on file descriptor 2 to a buffer.

    libjpeg and libpng report damage by printing to stderr, bypassing
    OpenCV's logging; capturing it keeps the command's stderr to one line and
    lets the reader turn the message into an :class:`InputFileError`. The
    yielded list receives the captured lines when the block ends.
    """
    lines: list[str] = []
    with _STDERR_LOCK, tempfile.TemporaryFile() as buf:
        with contextlib.suppress(Exception):
            import sys

            sys.stderr.flush()
        try:
            saved = os.dup(2)
        except OSError:  # no stderr at all (closed descriptor): nothing to capture
            yield lines
            return
        try:
            os.dup2(buf.fileno(), 2)
            yield lines
        finally:
            with contextlib.suppress(Exception):
                import sys

                sys.stderr.flush()  # Python-level writes (logging) land in the buffer too
            os.dup2(saved, 2)
            os.close(saved)
            buf.seek(0)
            text = buf.read().decode("utf-8", "replace")
            lines.extend(_clean(ln) for ln in text.splitlines() if ln.strip())


def _clean(line: str) -> str:
    """A library's message without OpenCV's log prefix (``[ERROR:0@0.6] global x.cpp:117``)."""
    line = re.sub(r"^\[\s*\w+:\d+@[\d.]+\]\s*(global\s+)?\S+:\d+\s*", "", line.strip())
    return re.sub(r"^(TIFF_Error|TIFF_Warning)\s+", "", line).removeprefix("libpng error: ")


def _damage(lines: list[str]) -> str | None:
    """The first captured line that reports a damaged file, if any."""
    for ln in lines:
        low = ln.lower()
        if "extraneous bytes" in low:  # common in camera files, the picture is whole
            continue
        if any(m in low for m in _DAMAGE_MARKERS):
            return ln
    return None


def read_image(path: str | os.PathLike[str]) -> tuple[NDArray, ImageInfo]:
    """Read a still picture in its own bit depth and channels.

    Parameters
    ----------
    path : path
        A JPEG, PNG, TIFF, WebP or BMP file (recognised by content, not name).

    Returns
    -------
    image : numpy.ndarray, shape (H, W) or (H, W, 3|4)
        Pixels in OpenCV order (grey, BGR, BGRA), dtype uint8, uint16 or
        float32, upright (EXIF orientation applied). Grey pictures with alpha
        are returned as BGRA.
    info : ImageInfo
        Format, bit depth, channels, EXIF focal length and metadata.

    Raises
    ------
    InputFileError
        If the file is missing, unreadable, not a picture of a supported
        format, or damaged (truncated, corrupt data).
    """
    p = check_input(path)
    try:
        fmt = still_format(p)
    except OSError as exc:
        raise InputFileError(f"cannot be read ({exc.strerror or exc})", filename=p) from None
    if fmt is None:
        raise InputFileError(
            "not a picture zbvideo reads (JPEG, PNG, TIFF, WebP or BMP, by content)"
        , filename=p)
    if fmt == "exr":  # OpenEXR through zbvideo.io.exr (OpenCV's wheels lack it)
        from zbvideo.io.exr import read_exr

        img, exr = read_exr(p)
        return img, ImageInfo("exr", int(img.shape[1]), int(img.shape[0]), _channels(img),
                              16 if exr.half else 32, exr=exr)
    if fmt not in _READABLE:
        raise InputFileError(f"{fmt.upper()} pictures are not supported; convert to "
                             "16-bit TIFF or PNG", filename=p)
    if fmt == "tiff" and still_tags.tiff_photometric(p) == 5:
        raise InputFileError("CMYK TIFF (print separations) is not supported; convert "
                             "it to RGB with its colour profile first", filename=p)
    img = None
    if fmt == "tiff":
        with _captured_c_stderr():  # tifffile's log lines; OpenCV reports damage below
            img = still_tags.read_tiff_samples(p)
    types: object = None
    blobs: object = None
    lines: list[str] = []
    if img is None:
        with _captured_c_stderr() as lines:
            try:
                with _opencv_name(p) as name:
                    img, types, blobs = cv2.imreadWithMetadata(name,
                                                               flags=cv2.IMREAD_UNCHANGED)
            except cv2.error as exc:
                img, types, blobs = None, None, None
                lines.append(str(exc).strip().splitlines()[-1])
        if fmt == "tiff" and img is not None and still_tags.tiff_unassociated_alpha_8bit(p, img):
            img = still_tags.unpremultiply(img)
    damage = _damage(lines)
    if img is None or img.size == 0:
        reason = damage or (lines[0] if lines else None)
        why = f" ({reason})" if reason else ""
        raise InputFileError(f"cannot be decoded as {fmt.upper()}{why}; the file is "
                             "damaged or not a picture", filename=p)
    if damage:
        raise InputFileError(f"damaged {fmt.upper()} ({damage}); re-export or re-copy it",
                             filename=p)
    if img.dtype not in (np.uint8, np.uint16, np.float32):
        raise InputFileError(f"{img.dtype} samples are not supported (8/16-bit integer "
                             "or 32-bit float pictures only)", filename=p)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3 and img.shape[2] not in (3, 4):
        raise InputFileError(f"{img.shape[2]}-channel pictures are not supported", filename=p)
    exif: bytes | None = None
    icc: bytes | None = None
    for kind, blob in zip(np.asarray(types).ravel() if types is not None else (),
                          blobs or (), strict=False):  # type: ignore[call-overload]
        data = bytes(np.asarray(blob, dtype=np.uint8).ravel())
        if kind == cv2.IMAGE_METADATA_EXIF and data:
            exif = data.removeprefix(b"Exif\x00\x00")
        elif kind == cv2.IMAGE_METADATA_ICCP and data:
            icc = data
    if fmt == "tiff":
        icc = icc or still_tags.tiff_icc(p)
        orientation, focal = still_tags.tiff_tags(p)
    else:
        orientation, focal = still_tags.exif_tags(exif) if exif else (1, None)
    if orientation != 1:
        img = still_tags.apply_orientation(img, orientation)
        if exif is not None:
            exif = still_tags.set_orientation_upright(exif)
    info = ImageInfo(
        format=fmt,
        width=int(img.shape[1]),
        height=int(img.shape[0]),
        channels=_channels(img),
        bit_depth=8 * img.dtype.itemsize,
        focal_35mm=focal,
        orientation=orientation,
        exif=exif,
        icc_profile=icc,
    )
    return img, info


def output_format(path: str | os.PathLike[str]) -> str:
    """The picture format an output path asks for, from its extension.

    Raises
    ------
    OutputFileError
        If the extension is not a still-picture format zbvideo writes.
    """
    ext = Path(path).suffix.lower()
    if ext not in OUTPUT_FORMATS:
        kinds = ", ".join(sorted(OUTPUT_FORMATS))
        what = f"extension {ext!r}" if ext else "no extension"
        raise OutputFileError(f"{what} is not a picture format; name the output "
                              f"with one of {kinds}", filename=path)
    return OUTPUT_FORMATS[ext]


def holds_alpha(fmt: str) -> bool:
    """True when the output format ``fmt`` (as :func:`output_format` names it) stores alpha."""
    return fmt in _ALPHA_FORMATS


def check_encodable(path: str | os.PathLike[str], dtype: np.dtype | type,
                    channels: int) -> str:
    """Check that the output format stores this picture without silent loss.

    Parameters
    ----------
    path : path
        Output path; its extension chooses the format.
    dtype : numpy dtype
        Sample type of the picture (uint8, uint16, float32).
    channels : int
        1, 3 or 4 (4 = with alpha).

    Returns
    -------
    str
        The output format.

    Raises
    ------
    OutputFileError
        For 16-bit or float samples into an 8-bit format, or alpha into a
        format without alpha; the message names a format that keeps them.
    """
    fmt = output_format(path)
    dt = np.dtype(dtype)
    if dt.type not in _FORMAT_DTYPES[fmt]:
        bits = "32-bit float" if dt.kind == "f" else f"{8 * dt.itemsize}-bit"
        keep = ".tif" if dt.kind == "f" else ".png or .tif"
        raise OutputFileError(f"{fmt.upper()} cannot hold {bits} samples without "
                              f"losing precision; write {keep} instead", filename=path)
    if channels == 4 and fmt not in _ALPHA_FORMATS:
        keep = ".png, .tif or .webp" if dt == np.uint8 else ".png or .tif"
        raise OutputFileError(f"{fmt.upper()} has no alpha channel, the picture's "
                              f"transparency would be lost; write {keep} instead", filename=path)
    if channels not in (1, 3, 4):
        raise OutputFileError(f"cannot write a {channels}-channel picture", filename=path)
    return fmt


def _encode_params(fmt: str, quality: int) -> list[int]:
    if fmt == "jpeg":
        # Full-resolution chroma: wide-angle detail sits at the margins, where 4:2:0
        # subsampling smears coloured edges.
        return [cv2.IMWRITE_JPEG_QUALITY, int(quality),
                cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]
    if fmt == "webp":
        return [cv2.IMWRITE_WEBP_QUALITY, int(quality)]
    if fmt == "png":
        return [cv2.IMWRITE_PNG_COMPRESSION, 6]
    if fmt == "tiff":
        # Lossless LZW keeps 16-bit and float samples exact.
        return [cv2.IMWRITE_TIFF_COMPRESSION, cv2.IMWRITE_TIFF_COMPRESSION_LZW]
    return []


def write_image(
    path: str | os.PathLike[str],
    image: NDArray,
    info: ImageInfo | None = None,
    *,
    quality: int = 95,
    replace: bool = True,
) -> list[str]:
    """Write a picture atomically, in the format its extension names.

    The file appears under ``path`` only once completely written (see
    :func:`~zbvideo.io.output.atomic_output`); an existing file there is
    replaced, so callers check the path first with
    :func:`~zbvideo.io.output.check_output`.

    Parameters
    ----------
    path : path
        Target; ``.png``, ``.jpg``/``.jpeg``, ``.tif``/``.tiff``, ``.webp``, ``.bmp``.
    image : numpy.ndarray, shape (H, W) or (H, W, 3|4)
        Grey, BGR or BGRA samples, uint8, uint16 (PNG, TIFF) or float32 (TIFF).
    info : ImageInfo, optional
        Metadata to carry: its EXIF and ICC profile go into JPEG and PNG outputs.
    quality : int
        JPEG/WebP quality, 1–100 (default 95; JPEG chroma is not subsampled).
    replace : bool
        Replace a file that appears under ``path`` while writing (``--overwrite``);
        False keeps it and raises :class:`~zbvideo.errors.OutputFileError`.

    Returns
    -------
    list of str
        Metadata that the format could not hold and was dropped (``"exif"``,
        ``"icc_profile"``); empty when all was kept.

    Raises
    ------
    OutputFileError
        If the format would lose samples or alpha, or writing fails.
    """
    if image.ndim not in (2, 3) or image.size == 0:
        raise OutputFileError(f"array of shape {image.shape} is not a picture", filename=path)
    if not 1 <= int(quality) <= 100:
        raise OutputFileError(f"quality {quality} is outside 1–100", filename=path)
    fmt = check_encodable(path, image.dtype, _channels(image))
    if fmt == "exr":  # sample type, chromaticities and attributes of an EXR input kept
        from zbvideo.io.exr import write_exr

        write_exr(path, image, info.exr if info is not None else None)
        return [k for k, v in (("exif", info and info.exif),
                               ("icc_profile", info and info.icc_profile)) if v]
    img = np.ascontiguousarray(image)
    if fmt == "tiff":
        try:
            import tifffile
        except ImportError:
            pass
        else:
            return _write_tiff(tifffile, path, img, info, replace)
    kinds: list[int] = []
    blobs: list[NDArray] = []
    dropped: list[str] = []
    for kind, name, data in ((cv2.IMAGE_METADATA_EXIF, "exif", info and info.exif),
                             (cv2.IMAGE_METADATA_ICCP, "icc_profile", info and info.icc_profile)):
        if not data:
            continue
        if fmt in _METADATA_FORMATS:
            kinds.append(kind)
            blobs.append(np.frombuffer(data, dtype=np.uint8))
        else:
            dropped.append(name)
    params = _encode_params(fmt, quality)
    with atomic_output(path, replace) as tmp, _captured_c_stderr() as lines:
        try:
            with _opencv_name(tmp) as name:
                if kinds:
                    ok = cv2.imwriteWithMetadata(name, img, kinds, blobs, params)
                else:
                    ok = cv2.imwrite(name, img, params)
        except cv2.error as exc:
            raise OutputFileError(f"cannot be written as {fmt.upper()} "
                                  f"({str(exc).strip().splitlines()[-1]})", filename=path) from None
        if not ok:
            why = f" ({lines[0]})" if lines else ""
            raise OutputFileError(f"writing {fmt.upper()} failed{why}; check the disk "
                                  "space and the directory's permissions", filename=path)
    return dropped


def _write_tiff(tifffile: object, path: str | os.PathLike[str], img: NDArray,
                info: ImageInfo | None, replace: bool = True) -> list[str]:
    """Write a TIFF with tifffile: RGB(A) order, alpha tagged, ICC kept, deflate."""
    ch = _channels(img)
    data = img if ch == 1 else img[..., [2, 1, 0, 3][:ch]]
    kw: dict[str, object] = {"photometric": "minisblack" if ch == 1 else "rgb",
                             "compression": "zlib"}
    if ch == 4:
        kw["extrasamples"] = ["unassalpha"]
    if info is not None and info.icc_profile:
        kw["iccprofile"] = info.icc_profile
    with atomic_output(path, replace) as tmp:
        try:
            tifffile.imwrite(tmp, np.ascontiguousarray(data), **kw)  # type: ignore[attr-defined]
        except OSError as exc:
            raise OutputFileError(f"writing TIFF failed ({exc.strerror or exc}); "
                                  "check the disk space and the directory's permissions",
                                  filename=path) from None
    return ["exif"] if info is not None and info.exif else []


def with_size(info: ImageInfo, image: NDArray) -> ImageInfo:
    """``info`` updated to the size and channels of ``image`` (metadata kept)."""
    return replace(info, width=int(image.shape[1]), height=int(image.shape[0]),
                   channels=_channels(image), bit_depth=8 * image.dtype.itemsize)

"""Correct one still picture file: read, build the grid, remap, write atomically.

Every check that can fail on the user's input (paths, output format against
the picture's bit depth and alpha, the field of view) happens before the grid
is built; nothing appears under the output name unless the whole picture was
written, and the input is never modified.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import GeometryError
from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.grid import RemapGrid
from zbvideo.io.output import check_input, check_output
from zbvideo.io.stills import (
    ImageInfo,
    check_encodable,
    holds_alpha,
    output_format,
    read_image,
    with_size,
    write_image,
)
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction, apply_grid

__all__ = ["correct_still_file", "remap_still", "still_correction"]


def correct_still_file(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    correction: Correction,
    overwrite: bool = False,
    *,
    quality: int = 95,
    color: Any = None,
) -> dict[str, Any]:
    """Correct a still picture file and write the result.

    Parameters
    ----------
    src : path
        Input picture (JPEG, PNG, TIFF, WebP, BMP; 8/16-bit, grey/BGR/BGRA).
    dst : path
        Output picture; its extension chooses the format. Must differ from
        ``src`` (even with ``overwrite``).
    correction : Correction
        The settings. When neither its camera nor a lens calibration gives
        the focal length, the picture's EXIF 35 mm-equivalent focal length is
        used.
    overwrite : bool
        Replace an existing ``dst``.
    quality : int
        JPEG/WebP quality (1–100).
    color : zbvideo.color.options.ColorOptions, optional
        ``resample_in="linear"`` remaps in linear light through OCIO
        (:func:`zbvideo.color.stills.remap_image_linear`); a given OCIO config or
        colour space is checked before anything is written.

    Returns
    -------
    dict
        Summary: ``input``, ``output`` (paths), ``input_size``,
        ``output_size`` ([w, h]), ``fov_source`` (``"flag"``, ``"exif"`` or
        ``"lens"`` for a ``--lens`` calibration),
        ``focal_35mm`` (EXIF value or None), ``hfov_deg``, ``vfov_deg``,
        ``dfov_deg``, ``lambda``, ``framing``, ``interp``, ``zoom``,
        ``format``, ``bit_depth``, ``channels`` (of the output), ``alpha``
        (``"kept"``, a note when an opaque alpha was dropped for a format
        without alpha, or None), ``metadata_dropped``,
        ``grid_ms``, ``remap_ms`` (wall-clock milliseconds).

    Raises
    ------
    InputFileError, OutputFileError, GeometryError, InvalidArgumentError
        Bad input (exit status 2), all raised before any output is written.
    """
    src_p = check_input(src)
    dst_p = check_output(dst, [src_p], overwrite)
    output_format(dst_p)  # a bad extension fails before the picture is decoded
    image, info = read_image(src_p)
    alpha_note = None
    if info.channels == 4 and not holds_alpha(output_format(dst_p)):
        top = np.iinfo(image.dtype).max if image.dtype.kind == "u" else 1.0
        if np.all(image[..., 3] == top):  # opaque: dropping alpha loses nothing
            image = np.ascontiguousarray(image[..., :3])
            info = replace(info, channels=3)
            alpha_note = "opaque alpha dropped (the output format has none)"
    fmt = check_encodable(dst_p, image.dtype, info.channels)

    correction, fov_source = still_correction(correction, info, src_p)
    tf = correction.transform(info.width, info.height)
    from zbvideo.maps.smoothness import bound_warning
    from zbvideo.progress import warn

    bound_note = bound_warning(tf, [tf.lam], "--lambda-at")
    if bound_note:
        warn(bound_note)

    t0 = time.perf_counter()
    grid = build_grid(tf)
    t1 = time.perf_counter()
    out, color_summary = remap_still(image, grid, correction, color)
    t2 = time.perf_counter()
    if out.ndim == 3 and out.shape[2] == 1:
        out = out[:, :, 0]
    dropped = write_image(dst_p, out, with_size(info, out), quality=quality, replace=overwrite)

    summary: dict[str, Any] = {
        "input": str(src_p),
        "output": str(dst_p),
        "fov_source": fov_source,
        "focal_35mm": info.focal_35mm,
        "interp": str(correction.interp),
        "format": {"input": info.format, "output": fmt},
        "bit_depth": info.bit_depth,
        "channels": info.channels,
        "orientation_applied": info.orientation,
        "metadata_dropped": dropped,
        "alpha": alpha_note or ("kept" if info.channels == 4 else None),
        "color": color_summary,
        "grid_ms": round((t1 - t0) * 1e3, 3),
        "remap_ms": round((t2 - t1) * 1e3, 3),
        "warnings": [bound_note] if bound_note else [],
    }
    summary.update(tf.describe())
    summary["mu"] = correction.mu  # set when λ was chosen from μ (reported as "lambda")
    summary["input_size"] = [info.width, info.height]
    summary["output_size"] = [int(out.shape[1]), int(out.shape[0])]
    return summary


def still_correction(correction: Correction, info: ImageInfo,
                     src: str | os.PathLike[str]) -> tuple[Correction, str]:
    """The settings for one picture: its EXIF focal length when no flag or lens gives one.

    Parameters
    ----------
    correction : Correction
        The user's settings.
    info : ImageInfo
        The picture's (from :func:`~zbvideo.io.stills.read_image`).
    src : path
        The picture (named in errors).

    Returns
    -------
    correction : Correction
        With the camera resolved from EXIF where needed.
    fov_source : str
        ``"flag"``, ``"lens"`` or ``"exif"``.

    Raises
    ------
    GeometryError
        If nothing gives the field of view.
    """
    fov_source = "flag" if correction.lens is None else "lens"
    if not correction.camera.is_set and correction.lens is None:
        if info.focal_35mm is None:
            raise GeometryError(
                f"{src}: the field of view is unknown (the picture carries no EXIF 35 mm "
                "focal length): give --hfov DEG (or --vfov, --dfov, --focal-px, or --focal-mm "
                "with --sensor-mm)"
            )
        cam = correction.camera
        correction = correction.with_camera(CameraSpec(
            focal_35mm=info.focal_35mm, principal=cam.principal, pixel_aspect=cam.pixel_aspect))
        fov_source = "exif"
    return correction, fov_source


def remap_still(image: NDArray, grid: RemapGrid, correction: Correction,
                color: Any = None) -> tuple[NDArray, dict[str, Any]]:
    """Remap a picture through a grid, in signal or (``color.linear``) linear light.

    Parameters
    ----------
    image : numpy.ndarray, shape (H, W) or (H, W, C)
        The picture (uint8, uint16 or float32; OpenCV channel order).
    grid : RemapGrid
        Full-resolution grid of the output.
    correction : Correction
        For its interpolation.
    color : zbvideo.color.options.ColorOptions, optional
        Resampling mode and OCIO settings (a bad config or colour space fails here).

    Returns
    -------
    out : numpy.ndarray
        The corrected picture, same dtype and channels.
    color_summary : dict
        ``resample_in`` and, in linear light, the colour spaces used.
    """
    color_summary: dict[str, Any] = {"resample_in": "signal"}
    if color is not None and color.uses_config:
        ctx = color.context()  # a bad config or colour-space name fails here (exit 2)
        if color.linear:
            from zbvideo.color.stills import remap_image_linear

            out, color_summary = remap_image_linear(image, grid, correction.interp, ctx,
                                                    color.ocio_colorspace)
    if color_summary["resample_in"] == "signal":
        out = apply_grid(image, grid, correction.interp)
    return out, color_summary

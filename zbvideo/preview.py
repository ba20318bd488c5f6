"""Preview pictures: one frame, corrected, shown through an OCIO display/view.

:func:`preview_frame` is the one implementation behind ``zbvideo preview``
and ``zbvideo correct --preview``. It takes one frame of a video (by index,
or the frame showing at a time) or a still picture, corrects it exactly as
``zbvideo correct`` would (signal or linear light, the same warpers and
remap), and renders it for a display: video frames go through OCIO
(:func:`~zbvideo.color.display.frame_to_display`), so an HDR frame (PQ, HLG)
is tone mapped by the display's default view instead of showing its code
values as washed-out grey; so do float (EXR) stills
(:func:`~zbvideo.color.display.to_display`, scene-linear). 8- and 16-bit
stills are display-referred already and are shown as they are (16-bit scaled
to 8). Optionally the picture is the frame *before* and *after*, side by side,
with contour lines of the correction's curvature (K) or direct-view (D) error
(paper §5.2, :func:`zbvideo.analysis.output_error_maps`) and their legend drawn on
the after half (its other pixels left as they are: the overlay explains the
picture without darkening it). Captions are drawn once and outlined by dilating
that drawing (:func:`caption_masks`), so outline and text coincide. The picture
is written as 8-bit sRGB with an sRGB ICC profile. The input is never touched.

Which frame. ``at`` is a time in seconds from the stream's start (exact, a
``Fraction``): the frame shown then, the last whose ``pts × time_base`` is
at or before it. Without ``index`` or ``at`` the frame at the middle of the
clip is used when the container states its duration, else the first frame.
A time at or past the end of the last frame is an error.
"""

from __future__ import annotations

import os
import struct
from dataclasses import replace
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from zbvideo.color.display import frame_to_display, quantize_display, to_display
from zbvideo.color.images import srgb_icc_profile
from zbvideo.color.options import ColorOptions
from zbvideo.color.tags import ColorTags, is_hdr
from zbvideo.errors import DecodeError, InvalidArgumentError
from zbvideo.io.output import check_input, check_output
from zbvideo.io.probe import is_still_image
from zbvideo.settings import Correction

if TYPE_CHECKING:
    from zbvideo.keyframes import Keyframes

__all__ = ["OVERLAYS", "caption_masks", "caption_scale", "check_request", "compose",
           "decode_frame", "pick_frame", "preview_frame", "show_video", "summarize",
           "video_warper", "write_picture"]

#: Error functions an overlay can show.
OVERLAYS = ("K", "D")

#: Grey gap between the before and after halves, pixels.
_GAP = 8

#: Most samples the overlay's error functions are evaluated at (then scaled up).
_OVERLAY_SAMPLES = 1 << 18


def _frame_time(frame: Any, start: int, tb: Fraction) -> Fraction | None:
    return None if frame.pts is None else (frame.pts - start) * tb


def _middle(source: Any) -> Fraction | None:
    """Half the stated duration of the stream (or container), or None when unknown."""
    stream = source.stream
    if stream.duration and source.time_base:
        return stream.duration * source.time_base / 2
    dur = source.container.duration  # in AV_TIME_BASE units (microseconds)
    if dur:
        return Fraction(dur, 1_000_000) / 2
    return None


def pick_frame(source: Any, index: int | None = None,
               at: Fraction | None = None) -> tuple[Any, Fraction | None]:
    """Decode one frame of an open video (see the module docstring for the rule).

    Parameters
    ----------
    source : VideoSource
        From :func:`zbvideo.io.decode.open_video` (its position is consumed).
    index : int, optional
        Frame number in display order.
    at : Fraction, optional
        Time in seconds from the stream's start: the last frame at or before it.

    Returns
    -------
    frame : av.VideoFrame
        The frame.
    time : Fraction or None
        Its time from the stream's start (None without a pts).

    Raises
    ------
    InvalidArgumentError
        No such frame, or ``at`` is at or past the end of the clip (exit 2).
    DecodeError
        The stream holds no decodable frame, or decoding fails.
    """
    stream = source.stream
    tb = source.time_base
    start = stream.start_time or 0
    given = at is not None
    if index is None and at is None:
        at = _middle(source)
    seeked = False
    if at is not None and at > 0 and tb:
        target = int(at / tb) + start
        if target >= 2**63:  # past any pts a stream can hold
            raise InvalidArgumentError(
                f"time {at} s is beyond the end of the clip; give a time from 0 up to the "
                "last frame's", filename=source.path)
        # The keyframe at or before the time (then decode forwards to it).
        source.container.seek(target, stream=stream, backward=True, any_frame=False)
        seeked = True
    n = 0
    prev = None
    try:
        for frame in source.container.decode(stream):
            if index is not None:
                if n == index:
                    return frame, _frame_time(frame, start, tb)
                n += 1
                continue
            t = _frame_time(frame, start, tb)
            if at is None:
                return frame, t
            if t is not None and t > at:
                if prev is not None:
                    return prev, _frame_time(prev, start, tb)
                if not seeked:  # the time is before the first frame: show the first
                    return frame, t
                break  # the seek overshot: decode from the start instead
            prev = frame
    except Exception as exc:
        raise DecodeError(f"decoding failed while looking for the frame: "
                          f"{exc}", filename=source.path) from None
    if index is not None:
        raise InvalidArgumentError(f"no frame {index}; the clip has {n} frames",
                                   filename=source.path)
    if prev is None and seeked:
        source.container.seek(0, stream=stream, backward=True, any_frame=False)
        return _pick_from_start(source, at)
    if prev is None:
        raise DecodeError("the video stream holds no decodable frame", filename=source.path)
    t = _frame_time(prev, start, tb)
    if given and t is not None and at is not None:
        dur = getattr(prev, "duration", None)
        step = dur * tb if dur else (1 / source.rate if source.rate else Fraction(0))
        if at >= t + step:
            raise InvalidArgumentError(
                f"time {float(at):g} s is beyond the end of the clip "
                f"({float(t + step):g} s); give a time from 0 up to the last frame's",
                filename=source.path)
    return prev, t


def _pick_from_start(source: Any, at: Fraction | None) -> tuple[Any, Fraction | None]:
    """The last frame at or before ``at``, decoding from the start (after a seek overshot)."""
    start = source.stream.start_time or 0
    prev = None
    for frame in source.container.decode(source.stream):
        t = _frame_time(frame, start, source.time_base)
        if prev is not None and t is not None and at is not None and t > at:
            break
        prev = frame
    if prev is None:
        raise DecodeError("the video stream holds no decodable frame", filename=source.path)
    return prev, _frame_time(prev, start, source.time_base)


def _still_display(image: NDArray, exr: Any, ctx: Any, colorspace: str | None,
                   display: str | None, view: str | None) -> NDArray[np.uint8]:
    """A still picture (OpenCV order) → 8-bit display RGB."""
    img = image if image.ndim == 3 else image[..., None]
    rgb = img[..., :3][..., ::-1] if img.shape[2] >= 3 else np.repeat(img[..., :1], 3, axis=2)
    if rgb.dtype == np.uint8 and colorspace is None:
        return np.ascontiguousarray(rgb)
    if rgb.dtype == np.uint16 and colorspace is None:
        return quantize_display(rgb.astype(np.float32) * np.float32(1.0 / 65535.0))
    if colorspace is None:  # float (EXR): scene-linear, of its chromaticities
        from zbvideo.color.images import exr_colorspace

        colorspace = (exr_colorspace(exr, ctx) if exr is not None else None) \
            or "lin_rec709_scene"
    return to_display(np.ascontiguousarray(rgb), colorspace, context=ctx, display=display,
                      view=view, hdr=False)


#: Caption font (OpenCV's Hershey simplex) and the smallest scale it is drawn at: about
#: 9 px capitals, legible on the 150-650 px pictures of a 320-1300 px wide preview.
_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX
_MIN_SCALE = 0.4

#: Pictures narrower than this keep a caption on one line (clipped), not wrapped.
_WRAP_MIN_WIDTH = 120

#: The overlay's contour levels, as fractions of the colour scale's end.
_LEVELS = (0.2, 0.4, 0.6, 0.8)


def caption_scale(width: int, height: int) -> tuple[float, int, int]:
    """Font scale, stroke thickness and outline radius (px) of captions on a picture.

    Parameters
    ----------
    width, height : int
        The picture's size in pixels (one half of a before | after preview).

    Returns
    -------
    scale : float
        OpenCV font scale (≥ 0.4: capitals about 9 px tall; grows with the picture,
        1.2 at 1920x1080).
    thickness : int
        Stroke width of the glyphs, px.
    radius : int
        Width of the dark outline around the glyphs, px.
    """
    scale = max(_MIN_SCALE, min(width, height * 16 / 9) / 1600.0)
    th = max(1, round(scale * 1.5))
    return scale, th, max(1, round(scale * 2.0))


def caption_masks(img_shape: tuple[int, ...], text: str, org: tuple[int, int],
                  scale: float, thickness: int,
                  radius: int) -> tuple[NDArray[np.uint8], NDArray[np.uint8], int]:
    """The coverage of a caption's glyphs and of their outline (0-255, anti-aliased).

    The text is drawn once; its outline is that one drawing dilated by a disc of
    ``radius`` px, so outline and glyphs share their metrics and cannot drift apart
    (OpenCV 5 advances each glyph by the stroke thickness: two drawings at two
    thicknesses do). Long text is wrapped at spaces to the picture's width
    (pictures of :data:`_WRAP_MIN_WIDTH` px and more).

    Parameters
    ----------
    img_shape : tuple of int
        Shape of the picture, ``(H, W, ...)``.
    text : str
        The caption (ASCII).
    org : (int, int)
        Left end of the first line's baseline, px.
    scale : float
        Font scale.
    thickness, radius : int
        Stroke width and outline width, px.

    Returns
    -------
    text : numpy.ndarray of uint8, shape (H, W)
        Glyph coverage.
    outline : numpy.ndarray of uint8, shape (H, W)
        Coverage of the glyphs dilated by ``radius`` (covers ``text``).
    bottom : int
        First row below the caption and its outline.
    """
    import cv2

    h, w = img_shape[:2]
    lines = _wrap(text, w - 2 * org[0], scale, thickness) if w >= _WRAP_MIN_WIDTH else [text]
    (_, th_px), base = cv2.getTextSize("Ag", _FONT, scale, thickness)
    step = th_px + base + 2 * radius + 1
    mask = np.zeros((h, w), np.uint8)
    y = org[1]
    for line in lines:
        cv2.putText(mask, line, (org[0], y), _FONT, scale, 255, thickness, cv2.LINE_AA)
        y += step
    k = 2 * radius + 1
    outline = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    return mask, outline, min(h, y - step + base + radius + 1)


def _wrap(text: str, width: int, scale: float, thickness: int) -> list[str]:
    """Greedy wrap at spaces so that each line fits ``width`` px (a word wider stays whole)."""
    import cv2

    lines: list[str] = []
    for word in text.split(" "):
        trial = word if not lines else f"{lines[-1]} {word}"
        if lines and cv2.getTextSize(trial, _FONT, scale, thickness)[0][0] <= width:
            lines[-1] = trial
        else:
            lines.append(word)
    return lines or [""]


def _draw_caption(img: NDArray[np.uint8], text: str, org: tuple[int, int], scale: float,
                  thickness: int, radius: int) -> int:
    """Draw white text on a black outline into ``img`` (RGB uint8), in place; returns the
    first row below it."""
    mask, outline, bottom = caption_masks(img.shape, text, org, scale, thickness, radius)
    drawn = np.flatnonzero(outline.any(axis=1))
    if drawn.size:
        rows = slice(int(drawn[0]), int(drawn[-1]) + 1)
        _composite(img[rows], outline[rows], (0, 0, 0))
        _composite(img[rows], mask[rows], (255, 255, 255))
    return bottom


def _composite(img: NDArray[np.uint8], alpha: NDArray[np.uint8],
               color: tuple[int, int, int]) -> None:
    """``img = img·(1-a) + color·a`` with ``a = alpha/255`` (uint8 images), in place."""
    a = alpha.astype(np.float32)[..., None] * np.float32(1.0 / 255.0)
    if not a.any():
        return
    out = img.astype(np.float32) * (1.0 - a) + np.asarray(color, np.float32) * a
    img[...] = np.rint(out).astype(np.uint8)


def _label(img: NDArray[np.uint8], text: str) -> None:
    """Write a caption at the top left (white on a dark outline), in place."""
    scale, th, r = caption_scale(img.shape[1], img.shape[0])
    (_, th_px), _ = _text_size(scale, th)
    org = (max(3, round(6 * scale)), max(10, th_px + r + 2))
    _draw_caption(img, text, org, scale, th, r)


def _text_size(scale: float, thickness: int) -> tuple[tuple[int, int], int]:
    import cv2

    return cv2.getTextSize("Ag", _FONT, scale, thickness)  # type: ignore[return-value]


def _level_colors() -> NDArray[np.uint8]:
    """RGB colours of the scale from 0 to its end (256 entries): inferno from 30 % up, so
    that even the lowest level's line stands out on a dark picture."""
    import cv2

    ramp = np.rint(np.linspace(0.3, 1.0, 256) * 255).astype(np.uint8)[:, None]
    return cv2.applyColorMap(ramp, cv2.COLORMAP_INFERNO)[:, 0, ::-1].copy()


def _overlay(rgb: NDArray[np.uint8], tf: Any, grid: Any,
             which: str) -> tuple[NDArray, float, float]:
    """Contour lines of K or D over the after picture, and a legend (a colour bar).

    The picture's own pixels are kept (nothing is blended over it, so it is not darkened):
    only the lines at :data:`_LEVELS` of the colour scale (1 px wide, 2 px from 1080p),
    each in its level's colour, and the legend at the bottom left (the bar from 0 to the
    scale's end, tick marks at the lines' levels, the function's name and the end value)
    are drawn.

    Returns the picture, the largest value on the frame and the value at the end of the
    colour scale.
    """
    import cv2

    from zbvideo.analysis import CENTRE_EXCLUSION, output_error_maps

    h, w = rgb.shape[:2]
    step = max(1, int(np.ceil(np.sqrt(h * w / _OVERLAY_SAMPLES))))
    excl = 0.0
    if not (tf.lam.is_constant or tf.profile is not None):
        # Finite differences cost more; K is infinite at the centre (left out, as in analyze).
        step = max(step, int(np.ceil(np.sqrt(h * w / (_OVERLAY_SAMPLES // 16)))))
        excl = CENTRE_EXCLUSION * float(np.tan(tf.theta_max))
    k, d = output_error_maps(tf, grid, step, excl)
    val = k if which == "K" else d
    finite = np.isfinite(val)
    top = float(val[finite].max()) if finite.any() else 0.0
    # The colour scale ends at the largest value; with a per-direction λ, K still soars
    # near the excluded centre, so the scale ends at the 99th percentile instead.
    scale = top if excl == 0.0 or not finite.any() else float(np.percentile(val[finite], 99))
    # Below 1e-9 the error is round-off (λ = 0 has D = 0): shown as 0, not as noise.
    norm = np.where(finite, val / scale, 0.0) if scale > 1e-9 else np.zeros(val.shape)
    if step > 1:
        norm = cv2.resize(norm.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
        finite = cv2.resize(finite.astype(np.uint8), (w, h),
                            interpolation=cv2.INTER_NEAREST).astype(bool)
    colors = _level_colors()
    out = rgb.copy()
    # A pixel is on a level's line when it reaches the level and a 4-neighbour does not;
    # never beside a pixel without a value (the excluded centre, nothing shown).
    cross = np.ones((3, 3), np.uint8)
    cross[0, 0] = cross[0, 2] = cross[2, 0] = cross[2, 2] = 0
    known = cv2.erode(finite.astype(np.uint8), cross, borderType=cv2.BORDER_REPLICATE) > 0
    # 1 px up to 720p-sized pictures, 2 px at 1080p ...
    width = max(1, round(min(w, h * 16 / 9) / 1280))
    thicken = np.ones((width, width), np.uint8)
    for level in _LEVELS:
        above = (norm >= level).astype(np.uint8)
        inner = cv2.erode(above, cross, borderType=cv2.BORDER_REPLICATE)
        line = ((above > inner) & known).astype(np.uint8)
        if width > 1:
            line = cv2.dilate(line, thicken)
        out[line > 0] = colors[round(level * 255)]
    _legend(out, which, scale, colors)
    return out, top, scale


def _legend(img: NDArray[np.uint8], which: str, scale_max: float,
            colors: NDArray[np.uint8]) -> None:
    """The overlay's legend at the bottom left of ``img`` (RGB uint8), in place: a colour bar
    from 0 to ``scale_max`` with ticks at the contour levels, and its name and end value."""
    h, w = img.shape[:2]
    scale, th, r = caption_scale(w, h)
    margin = max(3, round(6 * scale))
    bar_w = int(np.clip(w // 5, 24, 320))
    bar_h = max(4, round(6 * scale))
    x0, y1 = margin, h - margin
    y0 = y1 - bar_h
    if y0 < 0 or x0 + bar_w + 2 > w:
        return  # too small a picture for a legend
    idx = np.rint(np.linspace(0, 255, bar_w)).astype(int)
    img[y0:y1, x0:x0 + bar_w] = colors[idx][None]
    for level in _LEVELS:
        x = x0 + round(level * (bar_w - 1))
        img[y0:y1, x] = 0
    _, base = _text_size(scale, th)
    text = f"{which}: 0 to {scale_max:.3g}"
    _draw_caption(img, text, (x0, y0 - 2 - base - r), scale, th, r)


def _side_by_side(before: NDArray[np.uint8], after: NDArray[np.uint8]) -> NDArray[np.uint8]:
    h = max(before.shape[0], after.shape[0])
    w = before.shape[1] + _GAP + after.shape[1]
    out = np.full((h, w, 3), 96, np.uint8)
    out[: before.shape[0], : before.shape[1]] = before
    out[: after.shape[0], before.shape[1] + _GAP:] = after
    return out


def preview_frame(src: str | os.PathLike[str], out: str | os.PathLike[str],
                  correction: Correction | None, *, index: int | None = None,
                  at: Fraction | None = None, compare: bool = False,
                  overlay: str | None = None, color: ColorOptions | None = None,
                  display: str | None = None, view: str | None = None,
                  overwrite: bool = False, quality: int = 95,
                  keyframes: Keyframes | None = None) -> dict[str, Any]:
    """Write one frame, corrected (optionally before | after, with a K/D heatmap), as sRGB.

    Parameters
    ----------
    src : path
        Input video or still picture.
    out : path
        Output picture (``.png``, ``.jpg``, ``.tif``, ``.webp``); gets an sRGB ICC profile.
    correction : Correction or None
        The geometry; None shows the frame as it is (a "before" picture).
    index : int, optional
        Frame number in display order (video).
    at : Fraction, optional
        Time in seconds from the stream's start (video; instead of ``index``).
        Default: the middle of the clip, or its first frame (module docstring).
    compare : bool
        Write the frame before (left) and after (right) the correction, side by side.
    overlay : {"K", "D"}, optional
        Draw contour lines of that error function of the output map on the
        corrected picture (at 20, 40, 60 and 80 % of the frame's largest value,
        coloured from dark to bright; a legend at the bottom left); its largest
        value is reported. The picture's other pixels are unchanged.
    color : ColorOptions, optional
        Resampling mode, OCIO config, input colour space.
    display, view : str, optional
        OCIO display and view (default: the config's default display; its
        tone-mapping default view for HDR, ``Video (colorimetric)`` for SDR).
    overwrite : bool
        Replace an existing output.
    quality : int
        JPEG/WebP quality.
    keyframes : Keyframes, optional
        λ over time (video): the frame is corrected with the λ field in effect at its
        own time, :meth:`~zbvideo.keyframes.Keyframes.field_at` (the evaluation the
        video pipeline makes for that frame), instead of ``correction``'s λ. The
        preview's grid is the exact one of that field; a ``zbvideo correct`` run
        serves frames between keys from blended or tabulated grids, within
        :data:`~zbvideo.maps.schedule.TOLERANCE_PX` (0.05 px) of it.

    Returns
    -------
    dict
        ``input``, ``output``, ``still``, ``frame_pts``, ``time``, ``size``, ``hdr``,
        ``source_colorspace``, ``display``, ``view``, ``color``, ``corrected``,
        ``compare``, ``overlay`` (``{"function", "max", "scale_max"}`` or None), ``correction``
        (with the λ in effect), ``geometry``; with ``keyframes`` also ``keyframes``
        (``source``, ``time_s``: the frame's time the field was taken at, ``lambda``:
        the field, and the track's summary).

    Raises
    ------
    InputFileError, OutputFileError, InvalidArgumentError, GeometryError, ConfigError
        Bad input, output, frame, time or settings (exit 2), before writing.
    DecodeError
        The frame cannot be decoded.
    """
    from zbvideo.io.stills import check_encodable

    check_request(correction, index=index, at=at, compare=compare, overlay=overlay)
    color = color or ColorOptions()
    src_p = check_input(src)
    out_p = check_output(out, [src_p], overwrite)
    check_encodable(out_p, np.uint8, 3)
    ctx = color.context()
    ctx.check_display(display, view)  # bad names fail before decoding
    if is_still_image(src_p):
        if index not in (None, 0) or at is not None:
            raise InvalidArgumentError("a still picture has one frame: leave out the "
                                       "frame number or time", filename=src_p)
        if keyframes is not None and correction is not None:
            # A still is one moment: only a λ that never changes applies (else refused).
            if not keyframes.is_static:
                raise InvalidArgumentError(
                    "keyframes vary λ over time and apply to video, not to a still picture; "
                    "give one λ (--lambda or --lambda-at)", filename=src_p)
            correction = replace(correction, lam=keyframes.field_at(None))
        r = _still(src_p, correction, color, ctx, display, view)
    else:
        r = _video(src_p, correction, index, at, color, ctx, display, view, keyframes)
        correction = r["correction"]
    rgb, ov = compose(r, correction, compare=compare, overlay=overlay)
    dropped = write_picture(out_p, rgb, quality=quality, overwrite=overwrite)
    summary = summarize(r, rgb, ov, correction, compare=compare, src=src_p, out=out_p,
                        dropped=dropped)
    if r.get("keyframes") is not None:
        summary["keyframes"] = r["keyframes"]
    return summary


def check_request(correction: Correction | None, *, index: int | None = None,
                  at: Fraction | None = None, compare: bool = False,
                  overlay: str | None = None) -> None:
    """Refuse an inconsistent preview request (before anything is read).

    Raises
    ------
    InvalidArgumentError
        Both a frame and a time, a negative one, an unknown overlay, or a
        before/after or heatmap without a correction.
    """
    if index is not None and at is not None:
        raise InvalidArgumentError("give a frame number or a time, not both")
    if index is not None and index < 0:
        raise InvalidArgumentError(f"frame {index} is negative")
    if at is not None and at < 0:
        raise InvalidArgumentError(f"time {float(at):g} s is negative: give seconds from 0")
    if overlay is not None and overlay not in OVERLAYS:
        raise InvalidArgumentError(f"overlay {overlay!r} is not one of {', '.join(OVERLAYS)}")
    if (compare or overlay) and correction is None:
        raise InvalidArgumentError("a before/after or K/D preview needs a correction")


def compose(r: dict[str, Any], correction: Correction | None, *, compare: bool = False,
            overlay: str | None = None) -> tuple[NDArray[np.uint8], dict[str, Any] | None]:
    """The picture a preview shows, from the before/after pictures of one frame.

    Parameters
    ----------
    r : dict
        From the still or video path (``before``, ``after``: uint8 RGB of shape
        (H, W, 3); ``tf``, ``grid``).
    correction : Correction or None
        The geometry shown (for the labels).
    compare, overlay
        As :func:`preview_frame`.

    Returns
    -------
    rgb : numpy.ndarray of uint8, shape (H, W, 3)
        The picture (RGB order).
    overlay : dict or None
        ``{"function", "max", "scale_max"}`` of the heatmap, when one is drawn.
    """
    after = r["after"]
    ov = None
    if overlay is not None:
        from zbvideo.maps.static import build_grid

        grid = r["grid"] if r["grid"] is not None else build_grid(r["tf"])
        after, top, scale = _overlay(after, r["tf"], grid, overlay)
        ov = {"function": overlay, "max": top, "scale_max": scale}
    if compare:
        before = np.ascontiguousarray(r["before"])
        after = np.ascontiguousarray(after)
        _label(before, "before")
        lam = r["tf"].lam.describe()
        prof = "" if r["tf"].profile is None else " optimal"
        mu = "" if correction is None or correction.mu is None else f", mu {correction.mu:g}"
        heat = "" if ov is None else f"; {overlay} max {ov['max']:.3g}"
        _label(after, f"after: lambda {lam}{prof}{mu}{heat}")
        return _side_by_side(before, after), ov
    return after, ov


def write_picture(out_p: Path, rgb: NDArray[np.uint8], *, quality: int = 95,
                  overwrite: bool = False) -> list[str]:
    """Write a preview picture (RGB, uint8, shape (H, W, 3)) with an sRGB ICC profile.

    Returns the metadata the format could not hold (see
    :func:`~zbvideo.io.stills.write_image`).
    """
    from zbvideo.io.stills import ImageInfo, write_image

    bgr = np.ascontiguousarray(rgb[..., ::-1])
    info = replace(ImageInfo.of_array(bgr), icc_profile=_dated_profile(srgb_icc_profile()))
    return write_image(out_p, bgr, info, quality=quality, replace=overwrite)


#: The creation date written into the sRGB profile's header (2000-01-01 00:00:00).
_PROFILE_DATE = struct.pack(">6H", 2000, 1, 1, 0, 0, 0)


def _dated_profile(profile: bytes) -> bytes:
    """The profile with a fixed creation date (ICC header bytes 24–35).

    Little CMS stamps the time of the call there, so without this two previews of
    the same frame a second apart would differ in their bytes. Its profile ID
    (bytes 84–99, an MD5 over the header) is left as it is when zero (not computed);
    otherwise the profile is returned unchanged.
    """
    if len(profile) < 128 or any(profile[84:100]):
        return profile
    return profile[:24] + _PROFILE_DATE + profile[36:]


def summarize(r: dict[str, Any], rgb: NDArray[np.uint8], ov: dict[str, Any] | None,
              correction: Correction | None, *, compare: bool, src: Path, out: Path | None,
              dropped: list[str]) -> dict[str, Any]:
    """The JSON summary of one preview (see :func:`preview_frame`'s return value)."""
    tf = r["tf"]
    return {
        "input": str(src), "output": None if out is None else str(out), "still": r["still"],
        "frame_pts": r["pts"], "time": None if r["time"] is None else float(r["time"]),
        "size": [int(rgb.shape[1]), int(rgb.shape[0])], "hdr": r["hdr"],
        "source_colorspace": r["space"], "display": r["display"], "view": r["view"],
        "color": r["color"], "corrected": correction is not None, "compare": compare,
        "overlay": ov, "metadata_dropped": dropped,
        "correction": None if correction is None else correction.describe(tf),
        "geometry": None if tf is None else tf.describe(),
    }


def _still(src_p: Path, correction: Correction | None, color: ColorOptions, ctx: Any,
           display: str | None, view: str | None) -> dict[str, Any]:
    """Before/after display pictures of a still (through the still path's correction)."""
    from zbvideo.io.stills import read_image
    from zbvideo.maps.static import build_grid
    from zbvideo.stills import remap_still, still_correction

    image, info = read_image(src_p)
    tf = grid = None
    summary_color: dict[str, Any] = {"resample_in": color.resample_in}
    corrected = image
    if correction is not None:
        correction, _ = still_correction(correction, info, src_p)
        tf = correction.transform(info.width, info.height)
        grid = build_grid(tf)
        corrected, summary_color = remap_still(image, grid, correction, color)
    cs = color.ocio_colorspace
    dsp = display or str(ctx.config.getDefaultDisplay())
    space = cs or ("8/16-bit display-referred" if image.dtype != np.float32 else "scene-linear")
    return {
        "before": _still_display(image, info.exr, ctx, cs, display, view),
        "after": _still_display(corrected, info.exr, ctx, cs, display, view),
        "tf": tf, "grid": grid, "still": True, "pts": None, "time": None, "hdr": False,
        "space": space, "display": dsp, "view": view, "color": summary_color,
    }


def _video(src_p: Path, correction: Correction | None, index: int | None,
           at: Fraction | None, color: ColorOptions, ctx: Any, display: str | None,
           view: str | None, keyframes: Keyframes | None = None) -> dict[str, Any]:
    """Before/after display pictures of one video frame (``correction``: the one used,
    with the keyframes' λ at the frame's time; ``keyframes``: their summary or None)."""
    from zbvideo.io.decode import open_video

    source = open_video(src_p)
    try:
        frame, t, tags = decode_frame(source, index, at)
        warped = None
        kf_summary = None
        if correction is not None and keyframes is not None:
            correction, kf_summary = _keyframed(correction, keyframes, source, t, src_p)
        if correction is not None:
            warper, tf, summary = video_warper(source, correction, tags, color, ctx)
            warped = (warper.warp(frame), tf, summary)
        r = show_video(source, frame, t, tags, warped, color, ctx, display, view)
        r["correction"], r["keyframes"] = correction, kf_summary
        return r
    finally:
        source.close()


def _keyframed(correction: Correction, keyframes: Keyframes, source: Any,
               t: Fraction | None, src_p: Path) -> tuple[Correction, dict[str, Any]]:
    """The correction with the keyframes' λ field at the frame's time ``t`` (seconds from the
    stream's start), and the summary of what was taken."""
    if t is None and not keyframes.is_static:
        raise InvalidArgumentError("the frame has no time stamp, so the keyframes' λ at it is "
                                   "unknown: give one λ (--lambda or --lambda-at)",
                                   filename=src_p)
    field = keyframes.field_at(t, source.rate)
    track = keyframes.track(source.rate)
    return replace(correction, lam=field), {
        "source": keyframes.source, "time_s": None if t is None else float(t),
        "lambda": field.describe(),
        "lambda_at": [[a, v] for a, v in zip(field.angles_deg, field.values, strict=True)],
        **track.describe()}


def decode_frame(source: Any, index: int | None = None,
                 at: Fraction | None = None) -> tuple[Any, Fraction | None, ColorTags]:
    """One frame of an open video (:func:`pick_frame`), with the stream's colour tags.

    Returns
    -------
    frame : av.VideoFrame
        The frame (its unspecified tags filled in from the container's).
    time : Fraction or None
        Its time from the stream's start.
    tags : ColorTags
        Its colour tags.
    """
    frame, t = pick_frame(source, index, at)
    source.fill_colors(frame)  # tags only the container states (MOV colr)
    return frame, t, ColorTags.from_av(frame)


def video_warper(source: Any, correction: Correction, tags: ColorTags, color: ColorOptions,
                 ctx: Any) -> tuple[Any, Any, dict[str, Any]]:
    """The warper of a correction for an open video, with its grids set.

    The grids are those the video pipeline makes for the correction's λ
    (:class:`~zbvideo.maps.schedule.GridSchedule`); the warper may be kept
    and reused for any frame of the same stream and tags.

    Returns
    -------
    warper : Warper
        Signal- or linear-light warper (as ``color`` says).
    transform : ViewTransform
        The correction resolved for the stream.
    summary : dict
        The colour summary of the preview (``resample_in`` ...).
    """
    from zbvideo.io.frames import FrameWarper
    from zbvideo.maps.schedule import GridSchedule
    from zbvideo.warp import Warper, use_source

    summary: dict[str, Any] = {"resample_in": color.resample_in}
    pa = float(source.pixel_aspect)
    tf = correction.transform(source.width, source.height, pa)
    sizes = (source.width, source.height), (tf.width, tf.height)
    if color.linear:
        from zbvideo.color.resample import LinearFrameWarper

        warper: Warper = LinearFrameWarper(
            source.fmt, *sizes, correction.interp, source.chroma_location, tags=tags,
            context=ctx, colorspace=color.ocio_colorspace)
        summary = warper.describe()
    else:
        warper = FrameWarper(source.fmt, *sizes, correction.interp,
                             source.chroma_location, full_range=tags.range == "pc")
    # The grids of the correction's λ, as the video pipeline makes them.
    grids = GridSchedule.for_correction(correction, None, source.width, source.height,
                                        pa, layouts=list(warper.layouts.values()))
    use_source(warper, grids)
    grids.close()
    return warper, tf, summary


def show_video(source: Any, original: Any, t: Fraction | None, tags: ColorTags,
               warped: tuple[Any, Any, dict[str, Any]] | None, color: ColorOptions, ctx: Any,
               display: str | None, view: str | None,
               before: NDArray[np.uint8] | None = None,
               with_before: bool = True) -> dict[str, Any]:
    """Before/after display pictures of a decoded frame and its corrected version.

    Parameters
    ----------
    source : VideoSource
        The open video the frame came from.
    original : av.VideoFrame
        The decoded frame.
    t : Fraction or None
        Its time.
    tags : ColorTags
        Its colour tags.
    warped : (av.VideoFrame, ViewTransform, dict) or None
        The corrected frame, its transform and the colour summary; None shows
        the frame as it is.
    before : numpy.ndarray of uint8, optional
        The original's display picture when already made (a cache); it is the
        same whatever the correction.
    with_before : bool
        False leaves the original's display picture out (``before`` is then None
        unless given): a picture without ``compare`` does not show it.

    Returns
    -------
    dict
        ``before``, ``after`` (uint8 RGB, shape (H, W, 3)), ``tf``, ``grid``, ``still``,
        ``pts``, ``time``, ``hdr``, ``space``, ``display``, ``view``, ``color``.
    """
    frame, tf, summary_color = warped if warped is not None else (
        original, None, {"resample_in": color.resample_in})
    resolved = tags.resolved(frame.width, frame.height, rgb=source.fmt.is_rgb,
                             full_range=source.fmt.full_range, warn=False)
    hdr = is_hdr(resolved) and color.ocio_colorspace is None
    src_space = ctx.source_for(resolved, color.ocio_colorspace)
    dsp = display or str(ctx.config.getDefaultDisplay())
    vw = view or ctx.default_view(src_space, dsp, hdr=hdr)

    def show(f: Any) -> NDArray[np.uint8]:
        return frame_to_display(f, chroma_location=source.chroma_location, context=ctx,
                                colorspace=color.ocio_colorspace, display=dsp, view=vw)

    after = show(frame)
    if warped is None:
        before = after
    elif before is None and with_before:
        before = show(original)
    return {"before": before, "after": after, "tf": tf, "grid": None, "still": False,
            "pts": original.pts, "time": t, "hdr": hdr, "space": src_space, "display": dsp,
            "view": vw, "color": summary_color}

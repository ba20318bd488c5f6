"""``zbvideo demo``: make a wide-angle picture, correct it, show before and after.

Everything is made here, nothing is downloaded: :mod:`zbvideo.synth` renders
spheres in front of a tiled wall through a 120° rectilinear lens (the spheres
near the margins come out as ellipses, as in the paper's Fig. 1), the picture
is corrected with λ = 0 (stereographic, Equation 1) and corner framing, and
the sphere shapes are measured before and after from the renderer's exact
per-sphere coverage.

:func:`run_demo` is the entry point of the command; :func:`render_demo_still`
makes the pictures. A video part belongs beside it as another
``render_demo_*`` function returning its files the same way, called from
:func:`run_demo` when ``video`` is true.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from zbvideo.errors import InvalidArgumentError, OutputFileError
from zbvideo.geometry import Camera, LambdaField, ViewTransform
from zbvideo.io.stills import write_image
from zbvideo.maps.static import build_grid
from zbvideo.synth import default_scene
from zbvideo.warp import Interp, remap_plane

__all__ = ["DEMO_HFOV", "DEMO_SIZE", "render_demo_still", "render_demo_video", "run_demo"]

#: Size and horizontal field of view of the demo picture.
DEMO_SIZE = (1280, 720)
DEMO_HFOV = 120.0
#: The demo's correction: λ = 0 keeps every sphere round.
DEMO_LAMBDA = 0.0
#: The demo clip: size, frame rate, length and the pan (yaw, degrees) it sweeps.
DEMO_CLIP_SIZE = (640, 360)
DEMO_CLIP_RATE = 24
DEMO_CLIP_FRAMES = 48
DEMO_CLIP_PAN = (-25.0, 25.0)


def _prepare_dir(out_dir: str | os.PathLike[str]) -> Path:
    d = Path(out_dir)
    if d.exists() and not d.is_dir():
        raise OutputFileError(f"{d}: exists and is not a directory; give a directory with -o")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(f"{d}: cannot create the directory ({exc.strerror or exc})") from None
    return d


def _aspect(weights: NDArray) -> float:
    """sqrt(λ_max/λ_min) of the second moments of a weight map (1 for a disc)."""
    m = weights.astype(np.float64)
    ys, xs = np.nonzero(m > 0)
    w = m[ys, xs]
    c = np.cov(np.stack([xs, ys]).astype(np.float64), aweights=w, bias=True)
    ev = np.linalg.eigvalsh(c)
    return float(math.sqrt(ev[1] / ev[0]))


def _label(img: NDArray, text: str) -> NDArray:
    """The picture with a caption strip above it (BGR uint8)."""
    w = img.shape[1]
    scale = max(0.5, w / 1400)
    strip = np.full((int(48 * scale), w, 3), 32, np.uint8)
    cv2.putText(strip, text, (int(12 * scale), int(33 * scale)), cv2.FONT_HERSHEY_SIMPLEX,
                0.9 * scale, (240, 240, 240), max(1, round(2 * scale)), cv2.LINE_AA)
    return np.vstack([strip, img])


def render_demo_still(
    out_dir: str | os.PathLike[str],
    size: tuple[int, int] = DEMO_SIZE,
    hfov_deg: float = DEMO_HFOV,
    ss: int = 2,
) -> dict[str, Any]:
    """Render the wide-angle test picture, correct it, write before/after/compare.

    Parameters
    ----------
    out_dir : path
        Directory for ``before.png``, ``after.png`` and ``compare.png``
        (created if missing; files of those names in it are replaced).
    size : tuple of int
        Picture ``(width, height)`` in pixels.
    hfov_deg : float
        Horizontal field of view of the rendered picture, degrees.
    ss : int
        Supersampling of the renderer (``ss × ss`` rays per pixel).

    Returns
    -------
    dict
        ``files`` (name → path), ``size``, ``hfov_deg``, ``lambda``, and the
        largest sphere aspect ratio before and after
        (``sphere_aspect_before``/``_after``; 1 is round).
    """
    w, h = size
    if w < 64 or h < 36:
        raise InvalidArgumentError(f"demo size {w}x{h} is too small to show anything; "
                                   "give at least 64x36")
    d = _prepare_dir(out_dir)
    scene = default_scene(shaded=True)
    r = scene.render(w, h, hfov_deg, ss=ss, coverage=True)
    assert r.coverage is not None
    before = np.ascontiguousarray(r.image[..., ::-1])  # RGB → OpenCV's BGR
    tf = ViewTransform(Camera.from_hfov(w, h, hfov_deg), LambdaField.constant(DEMO_LAMBDA))
    grid = build_grid(tf)
    after = remap_plane(before, grid, Interp.CUBIC)
    asp_before = [_aspect(c) for c in r.coverage]
    asp_after = [_aspect(remap_plane(np.ascontiguousarray(c), grid, Interp.LINEAR))
                 for c in r.coverage]

    left = _label(before, f"before: rectilinear {hfov_deg:g} deg, spheres up to "
                          f"{max(asp_before):.2f}:1")
    right = _label(after, f"after: lambda = {DEMO_LAMBDA:g}, spheres "
                          f"{max(asp_after):.3f}:1 (round)")
    gap = np.full((left.shape[0], max(8, w // 80), 3), 255, np.uint8)
    compare = np.hstack([left, gap, right])
    files = {"before": d / "before.png", "after": d / "after.png", "compare": d / "compare.png"}
    write_image(files["before"], before)
    write_image(files["after"], after)
    write_image(files["compare"], compare)
    return {
        "files": {k: str(v) for k, v in files.items()},
        "size": [w, h],
        "hfov_deg": hfov_deg,
        "lambda": DEMO_LAMBDA,
        "sphere_aspect_before": max(asp_before),
        "sphere_aspect_after": max(asp_after),
    }


def render_demo_video(
    out_dir: str | os.PathLike[str],
    size: tuple[int, int] = DEMO_CLIP_SIZE,
    frames: int = DEMO_CLIP_FRAMES,
    hfov_deg: float = DEMO_HFOV,
) -> dict[str, Any]:
    """Render a wide-angle pan, encode it, and correct it with the video pipeline.

    The camera pans across the sphere scene (:data:`DEMO_CLIP_PAN`), so each
    sphere is drawn round near the centre and stretched near the margins:
    rigid bodies visibly change shape as they cross the frame. The clip is
    written as H.264 (``wide.mp4``, BT.709 tags, 8-bit 4:2:0) and corrected
    by :func:`zbvideo.pipeline.correct_video` exactly as ``zbvideo correct
    wide.mp4 -o corrected.mp4 --hfov 120 --lambda 0`` would.

    Parameters
    ----------
    out_dir : path
        Directory for ``wide.mp4`` and ``corrected.mp4`` (replaced if present).
    size : tuple of int
        Clip ``(width, height)``; even numbers (4:2:0).
    frames : int
        Number of frames (at :data:`DEMO_CLIP_RATE` fps).
    hfov_deg : float
        Horizontal field of view of the rendered clip, degrees.

    Returns
    -------
    dict
        ``files`` (``wide``, ``corrected``) and the pipeline's summary under ``job``.
    """
    import av

    from zbvideo.geometry.camera import CameraSpec
    from zbvideo.io.output import atomic_output
    from zbvideo.pipeline import VideoOptions, correct_video
    from zbvideo.settings import Correction

    w, h = size
    if w < 64 or h < 36 or w % 2 or h % 2 or frames < 1:
        raise InvalidArgumentError(f"demo clip {w}x{h} × {frames} frames: give even sizes "
                                   "of at least 64x36 and at least one frame")
    d = _prepare_dir(out_dir)
    wide, corrected = d / "wide.mp4", d / "corrected.mp4"
    scene = default_scene(shaded=True)
    y0, y1 = DEMO_CLIP_PAN
    with atomic_output(wide) as tmp:
        with av.open(str(tmp), "w", format="mp4") as out:
            st = out.add_stream("libx264", rate=DEMO_CLIP_RATE)
            st.width, st.height, st.pix_fmt = w, h, "yuv420p"
            st.options = {"crf": "16", "preset": "veryfast"}
            st.codec_context.color_primaries = 1  # BT.709
            st.codec_context.color_trc = 1
            st.codec_context.colorspace = 1
            for i in range(frames):
                yaw = y0 + (y1 - y0) * i / max(frames - 1, 1)
                rgb = scene.render(w, h, hfov_deg, yaw_deg=yaw, ss=1).image
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
                frame = frame.reformat(format="yuv420p", dst_colorspace="ITU709")
                frame.pts = i
                for pkt in st.encode(frame):
                    out.mux(pkt)
            for pkt in st.encode(None):
                out.mux(pkt)
    correction = Correction(camera=CameraSpec(hfov=hfov_deg),
                            lam=LambdaField.constant(DEMO_LAMBDA))
    job = correct_video(wide, corrected, correction, VideoOptions(quiet=True, overwrite=True))
    return {"files": {"wide": str(wide), "corrected": str(corrected)}, "job": job}


def run_demo(out_dir: str | os.PathLike[str], *, video: bool = True,
             size: tuple[int, int] = DEMO_SIZE) -> dict[str, Any]:
    """Run the demo: the still pictures, and the video part when asked.

    Parameters
    ----------
    out_dir : path
        Output directory (created if missing).
    video : bool
        Also render, encode and correct the panning clip (:func:`render_demo_video`).
    size : tuple of int
        Size of the still picture, ``(width, height)``.

    Returns
    -------
    dict
        The summary of :func:`render_demo_still`; ``files`` lists every file
        written, and with ``video`` the pipeline's summary is under ``video_job``.
    """
    summary = render_demo_still(out_dir, size=size)
    if video:
        clip = render_demo_video(out_dir)
        summary["files"].update(clip["files"])
        summary["video_job"] = clip["job"]
    return summary

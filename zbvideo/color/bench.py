"""Per-frame cost of ``--resample-in linear`` against ``signal`` (for ``zbvideo bench``).

:func:`bench_resample_modes` times both warpers on the same in-memory frame
(no decode, no encode: the remap stage alone), a synthetic picture in the
given pixel format and colour tags, and reports milliseconds per frame
(median of the interleaved runs, wall and CPU time), frames per second and the
slowdown of linear mode (with its transfer tables, and through OCIO's processors
alone), plus the split of linear mode's time between its steps.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from zbvideo.color.convert import planes_to_rgb, rgb_to_planes
from zbvideo.color.processors import apply_rgb
from zbvideo.color.resample import LinearFrameWarper
from zbvideo.color.tags import ColorTags
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.io.frames import FrameWarper, frame_format, plane_view
from zbvideo.maps.static import build_grid
from zbvideo.warp import Interp, remap_into

__all__ = ["bench_resample_modes"]

#: Tags of the default benchmark clip: HDR10 (BT.2020, PQ, limited range).
HDR10 = ColorTags("bt2020", "smpte2084", "bt2020nc", "tv")


def _frame(width: int, height: int, pix_fmt: str, tags: ColorTags) -> Any:
    import av

    f = av.VideoFrame(width, height, pix_fmt)
    tags.apply_to(f)
    fmt = frame_format(pix_fmt)
    rng = np.random.default_rng(0)
    for p in fmt.planes:
        v = plane_view(f, p, width, height)
        top = (1 << fmt.bits) - 1
        v[...] = rng.integers(top // 8, top - top // 8, v.shape, endpoint=True).astype(v.dtype)
    return f


def _median_ms(fn: Any, runs: int) -> float:
    fn()  # warm-up (first-use allocations, OpenCV/OCIO thread pools)
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(ts)


def bench_resample_modes(size: tuple[int, int] = (1920, 1080), pix_fmt: str = "yuv420p10le",
                         tags: ColorTags = HDR10, interp: Interp = Interp.CUBIC,
                         hfov: float = 120.0, lam: float = 0.5,
                         runs: int = 5) -> dict[str, Any]:
    """Time the signal and linear warpers on one frame.

    Parameters
    ----------
    size : (int, int)
        Frame size ``(width, height)``.
    pix_fmt : str
        Planar pixel format (``yuv420p10le`` ...).
    tags : ColorTags
        Colour tags of the frame (default HDR10).
    interp : Interp
        Interpolation kernel.
    hfov, lam : float
        Correction: horizontal field of view (degrees) and λ.
    runs : int
        Timed runs per mode (after one warm-up).

    Returns
    -------
    dict
        ``signal_ms``, ``linear_ms`` (median wall ms per frame), ``signal_fps``,
        ``linear_fps``, ``slowdown`` (linear / signal), ``steps_ms`` (linear
        mode's steps: ``to_rgb``, ``to_linear``, ``remap``, ``from_linear``,
        ``to_planes``), ``transfer`` (``tables`` or ``ocio``), ``cpu_ms`` (median CPU
        ms per frame of ``signal``, ``linear`` and ``linear_ocio``: linear mode through
        OCIO's processors, no tables), ``slowdown_cpu`` and ``slowdown_cpu_ocio``
        (their CPU ratios to signal) and the setup (size, format, colour spaces).
    """
    w, h = size
    frame = _frame(w, h, pix_fmt, tags)
    fmt = frame_format(pix_fmt)
    tf = ViewTransform(Camera.from_hfov(w, h, hfov), LambdaField.constant(lam), Framing.CORNERS)
    sizes = (w, h), (tf.width, tf.height)
    sig = FrameWarper(fmt, *sizes, interp, "left")
    lin = LinearFrameWarper(fmt, *sizes, interp, "left", tags=tags)
    for warper in (sig, lin):  # the warpers take their grids from outside
        warper.set_grids({k: build_grid(tf, lay) for k, lay in warper.layouts.items()})
    ocio = LinearFrameWarper(fmt, *sizes, interp, "left", tags=tags, tables=False)
    ocio.set_grids({k: build_grid(tf, lay) for k, lay in ocio.layouts.items()})
    # Interleaved, so a change of machine load hits every mode alike; wall and CPU time.
    modes = {"signal": sig, "linear": lin, "linear_ocio": ocio}
    wall: dict[str, list[float]] = {k: [] for k in modes}
    cpu: dict[str, list[float]] = {k: [] for k in modes}
    for warper in modes.values():
        warper.warp(frame)  # warm-up (first-use allocations, OpenCV/OCIO thread pools)
    for _ in range(runs):
        for name, warper in modes.items():
            t0, c0 = time.perf_counter(), time.process_time()
            warper.warp(frame)
            wall[name].append(1000.0 * (time.perf_counter() - t0))
            cpu[name].append(1000.0 * (time.process_time() - c0))
    med = {k: statistics.median(v) for k, v in wall.items()}
    med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    signal_ms, linear_ms = med["signal"], med["linear"]

    # The steps of linear mode, timed one by one on the same data.
    planes = [plane_view(frame, p, w, h) for p in fmt.planes]
    state: dict[str, Any] = {}

    def to_rgb() -> None:
        state["rgb"] = planes_to_rgb(planes, lin.spec, lin._chroma_in)

    def to_linear() -> None:
        x = state["rgb"].copy()
        if lin.tables is not None:
            lin.tables.to_linear(x)
        else:
            if lin.compander is not None:
                lin.compander.compress(x)
            apply_rgb(lin._to_lin, x)
        state["lin"] = x

    def remap() -> None:
        assert lin._grids is not None
        state["out"] = remap_into(state["lin"], lin._grids.maps)

    def from_linear() -> None:
        x = np.ascontiguousarray(state["out"].reshape(tf.height, tf.width, 3))
        if lin.tables is not None:
            lin.tables.from_linear(x)
        else:
            apply_rgb(lin._from_lin, x)
            if lin.compander is not None:
                lin.compander.expand(x)
        state["back"] = x

    def to_planes() -> None:
        rgb_to_planes(state["back"], lin.spec, lin._chroma_out)

    steps = {name: round(_median_ms(fn, max(1, runs // 2)), 2) for name, fn in
             (("to_rgb", to_rgb), ("to_linear", to_linear), ("remap", remap),
              ("from_linear", from_linear), ("to_planes", to_planes))}
    return {
        "width": w, "height": h, "pix_fmt": pix_fmt, "interp": str(interp),
        "source_colorspace": lin.source_space, "working_colorspace": lin.working_space,
        "signal_ms": round(signal_ms, 2), "linear_ms": round(linear_ms, 2),
        "signal_fps": round(1000.0 / signal_ms, 2), "linear_fps": round(1000.0 / linear_ms, 2),
        "slowdown": round(linear_ms / signal_ms, 2), "steps_ms": steps,
        "transfer": "tables" if lin.tables is not None else "ocio",
        "cpu_ms": {k: round(v, 2) for k, v in med_cpu.items()},
        "slowdown_cpu": round(med_cpu["linear"] / med_cpu["signal"], 2),
        "slowdown_cpu_ocio": round(med_cpu["linear_ocio"] / med_cpu["signal"], 2),
    }

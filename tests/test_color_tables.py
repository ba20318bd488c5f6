"""Transfer-function lookup tables of ``--resample-in linear`` (zbvideo.color.tables).

The tables must give what OCIO's processors (with the compander) give, to well under a
code value, keep the identity round trip and the mean luminance of linear light, stay
deterministic, and step aside where a colour pair is not one curve per channel.
"""

from __future__ import annotations

import av
import numpy as np
import pytest

from zbvideo.color.processors import apply_rgb, color_context
from zbvideo.color.resample import TABLE_MIN_PIXELS, LinearFrameWarper
from zbvideo.color.tables import FORWARD_SIZE, SPAN
from zbvideo.color.tags import ColorTags
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.io.frames import FrameWarper, frame_format, plane_view
from zbvideo.maps.static import build_grid
from zbvideo.warp import Interp

PQ = ColorTags("bt2020", "smpte2084", "bt2020nc", "tv")
HLG = ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv")
SDR = ColorTags("bt709", "bt709", "bt709", "tv")


def _frame(w: int, h: int, tags: ColorTags, seed: int = 5, pix_fmt: str = "yuv420p10le"
           ) -> av.VideoFrame:
    """Random legal 10-bit codes (extremes included) with some smooth structure."""
    rng = np.random.default_rng(seed)
    f = av.VideoFrame(w, h, pix_fmt)
    tags.apply_to(f)
    for p in frame_format(pix_fmt).planes:
        v = plane_view(f, p, w, h)
        lo, hi = (64, 940) if p.kind == "luma" else (64, 960)
        codes = rng.integers(lo, hi + 1, v.shape)
        codes.ravel()[::7] = rng.choice(np.array([lo, hi]), codes.size)[::7]
        v[...] = codes
    return f


def _warper(tags: ColorTags, w: int, h: int, lam: float, tables: bool,
            interp: Interp = Interp.LINEAR, out: tuple[int, int] | None = None,
            pix_fmt: str = "yuv420p10le") -> LinearFrameWarper:
    tf = ViewTransform(Camera.from_hfov(w, h, 100.0), LambdaField.constant(lam),
                       Framing.CORNERS, out)
    warper = LinearFrameWarper(frame_format(pix_fmt), (w, h), (tf.width, tf.height), interp,
                               "left", tags=tags, tables=tables)
    warper.set_grids({k: build_grid(tf, lay) for k, lay in warper.layouts.items()})
    return warper


def _moves(a: av.VideoFrame, b: av.VideoFrame) -> int:
    fmt = frame_format(a.format.name)
    return max(int(np.abs(plane_view(a, p, a.width, a.height).astype(np.int64)
                          - plane_view(b, p, b.width, b.height).astype(np.int64)).max())
               for p in fmt.planes)


@pytest.mark.parametrize("tags", [PQ, SDR], ids=["pq", "bt709"])
def test_tables_agree_with_ocio_on_each_entry_they_hold(tags: ColorTags) -> None:
    # Entries are OCIO's own values (compander included) at the entries' signals.
    ctx = color_context()
    w = _warper(tags, 16, 8, 0.5, tables=True)
    t = w.tables
    assert t is not None and t.compander is w.compander
    assert t.forward.shape == (1, FORWARD_SIZE)  # one curve for R, G and B
    idx = np.array([0, 1, FORWARD_SIZE // 3, FORWARD_SIZE // 2, FORWARD_SIZE - 1])
    x = (-SPAN + idx * (2 * SPAN / (FORWARD_SIZE - 1))).astype(np.float32)
    want = np.repeat(x[:, None], 3, axis=1)
    if w.compander is not None:
        w.compander.compress(want)
    apply_rgb(ctx.processor(w.source_space, w.working_space), want)
    np.testing.assert_array_equal(t.forward[0, idx], want[:, 0])


@pytest.mark.parametrize("tags", [PQ, SDR], ids=["pq", "bt709"])
@pytest.mark.parametrize("interp", [Interp.LINEAR, Interp.CUBIC])
def test_tables_frames_within_one_code_of_the_ocio_path(tags: ColorTags,
                                                        interp: Interp) -> None:
    w, h = 96, 64
    src = _frame(w, h, tags)
    fast = _warper(tags, w, h, 0.3, tables=True, interp=interp)
    exact = _warper(tags, w, h, 0.3, tables=False, interp=interp)
    assert fast.tables is not None and exact.tables is None
    assert fast.describe()["transfer"] == "tables" and exact.describe()["transfer"] == "ocio"
    a, b = fast.warp(src), exact.warp(src)
    assert _moves(a, b) <= 1
    # Most samples are the very same code.
    y = [plane_view(f, frame_format(f.format.name).planes[0], f.width, f.height)
         for f in (a, b)]
    assert np.mean(y[0] == y[1]) > 0.95


def test_tables_identity_round_trip_moves_no_code_by_more_than_one() -> None:
    # λ = 1 with corner framing: the identity map, remapped (not copied) in linear light.
    w, h = 64, 48
    src = _frame(w, h, PQ, seed=34)
    warper = _warper(PQ, w, h, 1.0, tables=True)
    assert warper.tables is not None and warper.compander is not None
    assert _moves(src, warper.warp(src)) <= 1


def test_tables_keep_mean_luminance_of_a_fine_grating() -> None:
    # Bright 1-px PQ lines every 3 px on a dark ground, halved (λ = 0): linear light keeps
    # the mean luminance far better than the signal-domain average.
    w, h = 192, 108
    f = av.VideoFrame(w, h, "yuv420p10le")
    PQ.apply_to(f)
    fmt = frame_format("yuv420p10le")
    yy, xx = np.mgrid[0:h, 0:w]
    sig = np.where((xx % 3 == 0) | (yy % 3 == 0), 0.75, 0.10)
    plane_view(f, fmt.planes[0], w, h)[...] = np.rint(64 + 876 * sig).astype(np.uint16)
    for p in fmt.planes[1:]:
        plane_view(f, p, w, h)[...] = 512

    def light(frame: av.VideoFrame) -> float:
        y = plane_view(frame, fmt.planes[0], frame.width, frame.height).astype(np.float64)
        e = np.clip((y - 64) / 876, 0, 1)
        m1, m2 = 2610 / 16384, 2523 / 4096 * 128
        c1, c2, c3 = 3424 / 4096, 2413 / 4096 * 32, 2392 / 4096 * 32
        p = e ** (1 / m2)
        return float(np.mean(10000 * (np.maximum(p - c1, 0) / (c2 - c3 * p)) ** (1 / m1)))

    tf = ViewTransform(Camera.from_hfov(w, h, 100.0), LambdaField.constant(0.0),
                       Framing.CORNERS, (w // 2, h // 2))
    sizes = (w, h), (tf.width, tf.height)
    lin = LinearFrameWarper(fmt, *sizes, Interp.LINEAR, "left", tags=PQ, tables=True)
    sig = FrameWarper(fmt, *sizes, Interp.LINEAR, "left")
    for warper in (lin, sig):
        warper.set_grids({k: build_grid(tf, lay) for k, lay in warper.layouts.items()})
    assert lin.tables is not None
    m0 = light(f)
    err_lin = abs(light(lin.warp(f)) - m0) / m0
    err_sig = abs(light(sig.warp(f)) - m0) / m0
    assert err_lin < 0.5 * err_sig


def test_tables_are_deterministic() -> None:
    w, h = 64, 40
    src = _frame(w, h, PQ, seed=9)
    a = _warper(PQ, w, h, 0.4, tables=True, interp=Interp.CUBIC).warp(src)
    b = _warper(PQ, w, h, 0.4, tables=True, interp=Interp.CUBIC).warp(src)
    for p in frame_format("yuv420p10le").planes:
        np.testing.assert_array_equal(plane_view(a, p, w, h), plane_view(b, p, w, h))


def test_tables_serve_only_the_compander_they_hold() -> None:
    # Taking the compander away (as the reliability test of the exact path does) sends the
    # warper back to OCIO's processors, where PQ's out-of-range signals then break.
    w, h = 48, 32
    src = _frame(w, h, PQ, seed=2, pix_fmt="yuv444p10le")
    warper = _warper(PQ, w, h, 1.0, tables=True, pix_fmt="yuv444p10le")
    with_tables = warper.warp(src)
    warper.compander = None
    without = warper.warp(src)
    assert _moves(src, with_tables) <= 1
    assert _moves(with_tables, without) > 0


def test_pairs_that_are_not_per_channel_get_no_tables() -> None:
    # HLG's display-referred linear light applies the OOTF, which mixes the channels
    # (luminance): one table per channel cannot serve it, so OCIO's processors stay.
    w, h = 32, 24
    warper = _warper(HLG, w, h, 0.5, tables=True)
    assert warper.tables is None and warper.describe()["transfer"] == "ocio"
    src = _frame(w, h, HLG)
    assert _moves(src, _warper(HLG, w, h, 1.0, tables=True).warp(src)) <= 1


def test_no_tables_above_12_bits_nor_for_small_frames_by_default() -> None:
    assert _warper(PQ, 32, 24, 0.5, tables=True, pix_fmt="yuv420p16le").tables is None
    small = _warper(PQ, 32, 24, 0.5, tables=None)  # auto: 768 px is below the threshold
    assert 32 * 24 < TABLE_MIN_PIXELS and small.tables is None


def test_tables_refuse_arrays_they_cannot_take() -> None:
    w = _warper(PQ, 16, 8, 0.5, tables=True)
    assert w.tables is not None
    with pytest.raises(TypeError, match="float32"):
        w.tables.to_linear(np.zeros((4, 3), np.float64))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="float32"):
        w.tables.from_linear(np.zeros((4, 4), np.float32))

"""Pixel formats ↔ planes, native-plane remapping, chroma siting, encoder choices."""

from __future__ import annotations

import struct

import av
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.grid import FULL
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.io.encode import choose_pix_fmt, encoder_settings
from zbvideo.io.frames import FrameFormat, FrameWarper, frame_format, plane_view
from zbvideo.io.hdr import HdrMetadata
from zbvideo.maps.schedule import GridSchedule
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction
from zbvideo.warp import Interp


def _transform(w: int, h: int, lam: float, framing: Framing = Framing.CORNERS,
               hfov: float = 100.0):
    return Correction(camera=CameraSpec(hfov=hfov), lam=LambdaField.constant(lam),
                      framing=framing).transform(w, h)


def _warper(fmt: FrameFormat, tf: ViewTransform, interp: Interp, chroma_location: str = "left",
            **kwargs: object) -> FrameWarper:
    """A FrameWarper given the static grids of ``tf`` (a constant λ's, as the pipeline's
    grid source makes them)."""
    w = FrameWarper(fmt, (tf.camera.width, tf.camera.height), (tf.width, tf.height), interp,
                    chroma_location, **kwargs)
    w.set_grids({key: build_grid(tf, lay) for key, lay in w.layouts.items()})
    return w


def _random_frame(fmt_name: str, w: int, h: int, seed: int = 0) -> av.VideoFrame:
    rng = np.random.default_rng(seed)
    fmt = frame_format(fmt_name)
    fr = av.VideoFrame(w, h, fmt_name)
    for spec in fmt.planes:
        v = plane_view(fr, spec, w, h)
        v[...] = rng.integers(0, 1 << fmt.bits, size=v.shape, dtype=v.dtype)
    return fr


def _planes(fr: av.VideoFrame) -> list[np.ndarray]:
    fmt = frame_format(fr.format.name)
    return [plane_view(fr, s, fr.width, fr.height).copy() for s in fmt.planes]


def test_plane_structure_of_common_formats() -> None:
    f = frame_format("yuv420p10le")
    assert f.bits == 10 and (f.sub_x, f.sub_y) == (2, 2)
    assert [p.kind for p in f.planes] == ["luma", "chroma", "chroma"]
    assert f.planes[1].fill == (512.0,)  # neutral chroma = 1 << (10 - 1)
    assert f.planes[0].dtype == np.dtype("<u2")
    f = frame_format("yuv444p")  # unsubsampled chroma still gets neutral fill
    assert [p.fill for p in f.planes] == [(0.0,), (128.0,), (128.0,)]
    f = frame_format("yuva420p")
    assert f.has_alpha and f.planes[3].kind == "alpha" and f.planes[3].sub_x == 1
    f = frame_format("rgba")
    assert len(f.planes) == 1 and f.planes[0].channels == 4 and f.has_alpha
    f = frame_format("gbrp12le")
    assert f.is_rgb and f.bits == 12 and len(f.planes) == 3
    assert frame_format("yuv422p").sub_y == 1 and frame_format("yuv440p").sub_x == 1
    assert frame_format("gray10le").is_gray
    with pytest.raises(InvalidArgumentError, match="nv12"):
        frame_format("nv12")


@settings(max_examples=25, deadline=None)
@given(w=st.integers(2, 41), h=st.integers(2, 23),
       name=st.sampled_from(["yuv420p", "yuv422p10le", "rgb24", "gray", "yuva420p"]))
def test_plane_view_shares_memory_with_odd_sizes(w: int, h: int, name: str) -> None:
    fmt = frame_format(name)
    fr = av.VideoFrame(w, h, name)
    for spec in fmt.planes:
        v = plane_view(fr, spec, w, h)
        # Plane sizes round up (FFmpeg's AV_CEIL_RSHIFT), views are strided, not copies.
        assert v.shape[:2] == (-(-h // spec.sub_y), -(-w // spec.sub_x))
        assert v.strides[0] == fr.planes[spec.index].line_size
        v[...] = 7
        raw = np.frombuffer(fr.planes[spec.index], np.uint8)
        assert raw[0] == 7


@pytest.mark.parametrize("name", ["yuv420p", "yuv422p10le", "yuv444p12le", "gray10le",
                                  "gbrp", "rgb24", "rgba", "yuva420p"])
@pytest.mark.parametrize("interp", list(Interp))
@pytest.mark.parametrize("float_maps", [False, True])
def test_identity_transform_is_exact(name: str, interp: Interp, float_maps: bool) -> None:
    # λ = 1 with corners framing is the identity map (transform.py), and every
    # grid position is an integer: any kernel returns the samples unchanged. The
    # warper sees it in the fixed-point maps and copies the planes; cv2.remap through
    # the very same maps gives the same samples, so the copy changes no frame of any
    # kernel. (Float maps carry float rounding, e.g. 3.6e-15 for x = 0: they may be
    # remapped, still exactly.)
    import cv2

    w, h = 38, 26
    src = _random_frame(name, w, h, seed=3)
    fmt = frame_format(name)
    warper = _warper(fmt, _transform(w, h, 1.0), interp, float_maps=float_maps)
    if not float_maps:
        assert warper.copied_planes == len(fmt.planes)
    out = warper.warp(src)
    assert out.format.name == name and (out.width, out.height) == (w, h)
    for a, b in zip(_planes(src), _planes(out), strict=True):
        np.testing.assert_array_equal(a, b)
    for job in warper._jobs:
        sv = plane_view(src, job.spec, w, h)
        remapped = cv2.remap(np.ascontiguousarray(sv), job.maps.map1, job.maps.map2,
                             job.maps.flag, borderMode=cv2.BORDER_REPLICATE)
        np.testing.assert_array_equal(remapped.reshape(sv.shape), sv)


@pytest.mark.parametrize("lam, size", [(0.9, None), (0.0, None), (1.0, (40, 26))])
def test_only_identity_maps_are_copied(lam: float, size: tuple[int, int] | None) -> None:
    # Near the identity (λ = 0.9 moves samples near the margins by up to 0.27 px here),
    # or the identity picture at another size: remapped, not copied. (A map within
    # 1/64 px of the identity everywhere rounds to it in fixed point, and is copied:
    # the remap would return the same samples.)
    w, h = 38, 26
    tf = Correction(camera=CameraSpec(hfov=100.0), lam=LambdaField.constant(lam),
                    out_size=size).transform(w, h)
    warper = _warper(frame_format("yuv420p"), tf, Interp.CUBIC)
    assert warper.copied_planes == 0


def test_grids_built_once_per_layout() -> None:
    # The warper takes one grid per distinct plane layout; its grid source (a constant λ)
    # builds each once.
    tf = _transform(64, 48, 0.3)

    def built(name: str) -> int:
        layouts = FrameWarper.plane_layouts(frame_format(name))
        source = GridSchedule(tf.lam, lambda field: tf, list(layouts.values()))
        for n in range(3):
            source.grids_at(n / 25)
        return source.grids_built

    assert built("yuv420p") == 2
    assert built("yuva420p") == 2
    assert built("yuv444p10le") == 1
    assert built("rgb24") == 1
    assert FrameWarper.plane_layouts(frame_format("rgb24")) == {(1, 1): FULL}


def test_a_warper_builds_no_grids() -> None:
    # Warpers take their grids from a grid source: without any, a frame is refused.
    fmt = frame_format("yuv420p")
    warper = FrameWarper(fmt, (64, 48), (64, 48), Interp.LINEAR)
    with pytest.raises(InvalidArgumentError, match="no grids"):
        warper.warp(_random_frame("yuv420p", 64, 48))


def _ramp_420(w: int, h: int, siting_offsets: tuple[float, float], gx: float, gy: float,
              c0: float) -> av.VideoFrame:
    """yuv420p10le frame whose luma and Cb are the same linear ramp g(x, y) = c0 + gx·x + gy·y.

    Cb sample (i, j) holds g at its sited luma position (2i + ox, 2j + oy).
    """
    fr = av.VideoFrame(w, h, "yuv420p10le")
    fmt = frame_format("yuv420p10le")
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    plane_view(fr, fmt.planes[0], w, h)[...] = np.rint(c0 + gx * xs + gy * ys)
    ox, oy = siting_offsets
    cy, cx = np.mgrid[0:h // 2, 0:w // 2].astype(np.float64)
    cb = np.rint(c0 + gx * (2 * cx + ox) + gy * (2 * cy + oy))
    plane_view(fr, fmt.planes[1], w, h)[...] = cb
    plane_view(fr, fmt.planes[2], w, h)[...] = 512
    return fr


def _chroma_vs_luma_error(warper_loc: str, true_offsets: tuple[float, float]) -> float:
    """Largest |Cb_out − luma_out at the chroma sites| after a strong correction."""
    w, h = 96, 64
    gx, gy = 6.0, 4.0  # code values per luma pixel
    src = _ramp_420(w, h, true_offsets, gx, gy, 200.0)
    tf = _transform(w, h, 0.0, hfov=120.0)
    out = _warper(frame_format("yuv420p10le"), tf, Interp.LINEAR, warper_loc).warp(src)
    fmt = frame_format("yuv420p10le")
    y = plane_view(out, fmt.planes[0], w, h).astype(np.float64)
    cb = plane_view(out, fmt.planes[1], w, h).astype(np.float64)
    ox, oy = true_offsets
    # Luma output linearly interpolated at each chroma sample's luma position.
    cy, cx = np.mgrid[0:h // 2, 0:w // 2].astype(np.float64)
    px, py = 2 * cx + ox, 2 * cy + oy
    x0, y0 = np.floor(px).astype(int), np.floor(py).astype(int)
    fx, fy = px - x0, py - y0
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    lum = ((1 - fy) * ((1 - fx) * y[y0, x0] + fx * y[y0, x1])
           + fy * ((1 - fx) * y[y1, x0] + fx * y[y1, x1]))
    inner = (slice(2, -2), slice(2, -2))  # away from the replicated border
    return float(np.abs(cb[inner] - lum[inner]).max())


def test_chroma_stays_on_luma_with_its_siting() -> None:
    # Luma and chroma carry the same ramp, so after the warp they must agree at
    # every chroma site. Tolerance: 1/32-px map quantisation × 6 levels/px,
    # sample rounding, and the map's curvature across one chroma cell.
    assert _chroma_vs_luma_error("left", (0.0, 0.5)) <= 1.5
    assert _chroma_vs_luma_error("center", (0.5, 0.5)) <= 1.5
    assert _chroma_vs_luma_error("topleft", (0.0, 0.0)) <= 1.5
    # Treating left-sited chroma as centred shifts it by half a luma pixel
    # (≈ 3 code values at 6 levels/px): the check above would catch such a fringe.
    assert _chroma_vs_luma_error("center", (0.0, 0.5)) >= 2.5


def test_fill_values_with_fit_framing() -> None:
    # fit framing with λ = 0 leaves the output corners empty.
    w, h = 64, 48
    tf = _transform(w, h, 0.0, Framing.FIT, hfov=130.0)
    src = _random_frame("yuva420p", w, h, seed=1)
    plane_view(src, frame_format("yuva420p").planes[3], w, h)[...] = 200  # opaque-ish
    out = _warper(frame_format("yuva420p"), tf, Interp.LINEAR).warp(src)
    fmt = frame_format("yuva420p")
    y, u, v, a = (plane_view(out, s, w, h) for s in fmt.planes)
    assert y[0, 0] == 16 and u[0, 0] == 128 and v[0, 0] == 128 and a[0, 0] == 0  # TV black
    full = _warper(frame_format("yuv420p10le"), tf, Interp.LINEAR, full_range=True)
    out10 = full.warp(_random_frame("yuv420p10le", w, h))
    f10 = frame_format("yuv420p10le")
    assert plane_view(out10, f10.planes[0], w, h)[0, 0] == 0
    assert plane_view(out10, f10.planes[1], w, h)[0, 0] == 512
    # The picture itself is not filled: its alpha is the input's.
    assert a[h // 2, w // 2] == 200 and (a == 0).mean() > 0.02


def test_pix_fmt_choice_keeps_depth_and_alpha() -> None:
    x264 = ["yuv420p", "yuvj420p", "yuv422p", "yuv444p", "yuv420p10le", "yuv422p10le",
            "yuv444p10le", "gray", "gray10le"]
    assert choose_pix_fmt(x264, frame_format("yuv420p10le")) == ("yuv420p10le", [])
    name, loss = choose_pix_fmt(x264, frame_format("yuv420p12le"))
    assert name == "yuv420p10le" and loss == ["bit depth 12 → 10"]
    name, loss = choose_pix_fmt(["yuv420p", "yuv420p10le"], frame_format("yuv444p"))
    assert name == "yuv420p" and loss == ["chroma resolution"]
    ffv1_rgb = ["bgr0", "bgra", "gbrp10le", "yuv444p"]
    assert choose_pix_fmt(ffv1_rgb, frame_format("rgb24")) == ("bgr0", [])
    assert choose_pix_fmt(ffv1_rgb, frame_format("rgba")) == ("bgra", [])
    with pytest.raises(InvalidArgumentError, match="alpha"):
        encoder_settings("libx264", frame_format("yuva420p"))
    s = encoder_settings("libx264", frame_format("yuv420p10le"))
    assert s.pix_fmt == "yuv420p10le" and s.options["crf"] == "18" and not s.warnings
    with pytest.raises(InvalidArgumentError, match="crf"):
        encoder_settings("ffv1", frame_format("yuv420p"), crf=10)
    with pytest.raises(InvalidArgumentError, match="not available"):
        encoder_settings("no-such-encoder", frame_format("yuv420p"))


def test_hdr_metadata_to_encoder_params() -> None:
    # AVMasteringDisplayMetadata as FFmpeg's hevc decoder exports the SEI
    # G(13250,34500)B(7500,3000)R(34000,16000)WP(15635,16450)L(10000000,1):
    # chromaticities over 50000, luminance over 10000.
    vals = [34000, 50000, 16000, 50000, 13250, 50000, 34500, 50000, 7500, 50000, 3000, 50000,
            15635, 50000, 16450, 50000, 1, 10000, 10000000, 10000, 1, 1]
    md = struct.pack("<20i2i", *vals)
    hdr = HdrMetadata.from_side_data(md, struct.pack("<2I", 1000, 400))
    assert hdr.max_luminance == 1000 and hdr.min_luminance == pytest.approx(0.0001)
    assert hdr.x265_params() == [
        "master-display=G(13250,34500)B(7500,3000)R(34000,16000)WP(15635,16450)L(10000000,1)",
        "max-cll=1000,400"]
    assert hdr.svtav1_params()[1] == "content-light=1000,400"
    assert hdr.svtav1_params()[0].startswith("mastering-display=G(0.26500,0.69000)")
    s = encoder_settings("libx265", frame_format("yuv420p10le"), hdr=hdr)
    assert "master-display=G(13250,34500)" in s.options["x265-params"]
    s = encoder_settings("ffv1", frame_format("yuv420p10le"), hdr=hdr)
    assert any("mastering display" in w for w in s.warnings)


@pytest.mark.parametrize("name", ["yuv420p", "yuv422p10le", "rgba"])
def test_float_maps_agree_with_fixed_point_maps(name: str) -> None:
    # Same grid sampled through float32 maps or 1/32-px fixed-point maps: on a
    # smooth picture the two differ by at most the fixed-point rounding
    # (1/64 px per axis × a gradient of 2 code values/px) plus rounding: ≤ 1.
    w, h = 64, 48
    fmt = frame_format(name)
    src = av.VideoFrame(w, h, name)
    for spec in fmt.planes:
        v = plane_view(src, spec, w, h)
        ys, xs = np.mgrid[0:v.shape[0], 0:v.shape[1]]
        ramp = 10 + 2 * xs + ys  # ≤ 183: no uint8 wrap-around
        v[...] = ramp[..., None] if v.ndim == 3 else ramp
    tf = _transform(w, h, 0.0, hfov=120.0)
    a = _warper(fmt, tf, Interp.LINEAR).warp(src)
    b = _warper(fmt, tf, Interp.LINEAR, float_maps=True).warp(src)
    for pa, pb in zip(_planes(a), _planes(b), strict=True):
        assert np.abs(pa.astype(int) - pb.astype(int)).max() <= 1
    # Float maps reproduce the identity exactly too.
    ident = _warper(fmt, _transform(w, h, 1.0), Interp.CUBIC, float_maps=True).warp(src)
    for pa, pb in zip(_planes(src), _planes(ident), strict=True):
        np.testing.assert_array_equal(pa, pb)


def test_remap_is_independent_of_the_thread_count() -> None:
    # Determinism: OpenCV splits the remap into row stripes per thread; each
    # output sample depends only on its own map entry, so any split is identical.
    import cv2

    w, h = 96, 64
    src = _random_frame("yuv420p10le", w, h, seed=5)
    warper = _warper(frame_format("yuv420p10le"), _transform(w, h, 0.2), Interp.LANCZOS)
    before = cv2.getNumThreads()
    try:
        outs = []
        for n in (1, 2, 4):
            cv2.setNumThreads(n)
            outs.append(_planes(warper.warp(src)))
    finally:
        cv2.setNumThreads(before)
    for other in outs[1:]:
        for a, b in zip(outs[0], other, strict=True):
            np.testing.assert_array_equal(a, b)

"""The remap kernel (remap_plane, plane_maps, remap_into): dtypes, channels, fill, fixed-point
maps, nearest rounding, identity copies; the Warper protocol."""

from __future__ import annotations

import numpy as np
import pytest

from zbvideo.errors import InvalidArgumentError
from zbvideo.geometry.camera import Camera
from zbvideo.geometry.grid import RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.maps.static import build_grid
from zbvideo.warp import (
    Interp,
    Warper,
    fill_image,
    plane_maps,
    remap_into,
    remap_plane,
    to_fixed,
    use_source,
)


def _grid(framing: Framing = Framing.CORNERS, w: int = 64, h: int = 40) -> RemapGrid:
    tf = ViewTransform(Camera.from_hfov(w, h, 150.0), LambdaField.constant(0.0), framing)
    return build_grid(tf)


def _image(dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    rng = np.random.default_rng(7)
    if np.dtype(dtype) == np.float32:
        return rng.random(shape, dtype=np.float32)
    return rng.integers(0, np.iinfo(dtype).max, size=shape, dtype=dtype, endpoint=True)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("channels", [None, 1, 2, 3, 4])
@pytest.mark.parametrize("interp", list(Interp))
def test_dtype_channels_fill(dtype: np.dtype, channels: int | None, interp: Interp) -> None:
    g = _grid(Framing.FIT)
    assert g.valid is not None and not g.valid.all()
    shape = (40, 64) if channels is None else (40, 64, channels)
    img = _image(dtype, shape)
    fill = 7 if channels is None else tuple(range(3, 3 + channels))
    out = remap_plane(img, g, interp, fill=fill)
    assert out.dtype == img.dtype and out.shape == (40, 64, *shape[2:])
    bad = ~g.valid
    want_fill = np.asarray(fill, dtype=img.dtype)
    assert np.all(out[bad] == want_fill)
    # Valid pixels really are resampled (not filled): some differ from the fill.
    assert np.any(out[g.valid] != want_fill)
    # Fixed-point maps serve the same dtypes and channels.
    fx = to_fixed(g, nearest=interp is Interp.NEAREST)
    out2 = remap_plane(img, fx, interp, fill=fill)
    assert out2.dtype == img.dtype and out2.shape == out.shape
    assert np.all(out2[bad] == want_fill)


def test_interpolation_channels_are_independent() -> None:
    # Each channel of an interleaved picture resamples like the plane alone.
    g = _grid()
    img = _image(np.uint16, (40, 64, 3))
    out = remap_plane(img, g, Interp.CUBIC)
    for c in range(3):
        alone = remap_plane(np.ascontiguousarray(img[:, :, c]), g, Interp.CUBIC)
        np.testing.assert_array_equal(out[:, :, c], alone)


def test_identity_grid_reproduces_input() -> None:
    tf = ViewTransform(Camera.from_hfov(64, 40, 120.0), LambdaField.constant(1.0))
    g = build_grid(tf)
    img = _image(np.uint8, (40, 64, 3))
    for interp in Interp:
        np.testing.assert_array_equal(remap_plane(img, g, interp), img)
        fx = to_fixed(g, nearest=interp is Interp.NEAREST)
        np.testing.assert_array_equal(remap_plane(img, fx, interp), img)


def test_fixed_point_maps_within_1_32_px() -> None:
    # A float32 ramp I(x, y) = x + 1000 y is reproduced exactly by bilinear interpolation, so
    # remapping it reads back the sampled position. OpenCV fixed-point maps hold 1/32-px
    # positions (INTER_BITS = 5): each coordinate within 1/64 px of the float map.
    g = _grid(w=96, h=60)
    yy, xx = np.mgrid[0:60, 0:96].astype(np.float32)
    ramp_x = xx.copy()
    ramp_y = yy.copy()
    ok = np.ones(g.shape, bool) if g.valid is None else g.valid
    # Keep off the border (BORDER_REPLICATE clamps there).
    ok &= (g.map_x > 0) & (g.map_x < 95) & (g.map_y > 0) & (g.map_y < 59)
    fx = to_fixed(g)
    for ramp, m in ((ramp_x, g.map_x), (ramp_y, g.map_y)):
        flt = remap_plane(ramp, g, Interp.LINEAR)
        fix = remap_plane(ramp, fx, Interp.LINEAR)
        assert np.max(np.abs(flt - m)[ok]) <= 1e-4  # float maps: exact up to float32
        err = np.abs(fix - m)[ok]
        assert err.max() <= 1 / 64 + 1e-4
        assert err.max() > 1 / 256  # the quantisation is real (a check with teeth)
    # The decoded integer + fraction representation itself.
    ix = fx.map1[..., 0].astype(np.float64)
    frac = (fx.map2.astype(np.int64) & 31) / 32.0
    assert np.max(np.abs(ix + frac - g.map_x)[ok]) <= 1 / 64 + 1e-6


def test_nearest_rounds_not_floors() -> None:
    # Source positions just above a half-integer must take the next pixel: 2.6 → 3, 2.4 → 2,
    # 7.51 → 8, 0.49 → 0; also rows (1.6 → 2). Both float and fixed-point maps.
    # I(x, y) = 10 x + 100 y, so the value names the pixel taken.
    img = (10 * np.arange(10) + 100 * np.arange(4)[:, None]).astype(np.uint16)
    mx = np.array([[2.6, 2.4, 7.51, 0.49, 8.9]], np.float32)
    my = np.array([[1.0, 1.6, 0.4, 2.51, 3.2]], np.float32)
    g = RemapGrid(mx, my, None)
    want = np.array([[130, 220, 80, 300, 390]], np.uint16)
    np.testing.assert_array_equal(remap_plane(img, g, Interp.NEAREST), want)
    np.testing.assert_array_equal(remap_plane(img, to_fixed(g, nearest=True), Interp.NEAREST),
                                  want)


def test_fixed_maps_kind_must_match() -> None:
    g = _grid()
    img = _image(np.uint8, (40, 64))
    with pytest.raises(InvalidArgumentError, match="to_fixed"):
        remap_plane(img, to_fixed(g, nearest=True), Interp.LINEAR)
    with pytest.raises(InvalidArgumentError, match="to_fixed"):
        remap_plane(img, to_fixed(g), Interp.NEAREST)
    with pytest.raises(InvalidArgumentError, match="5 channels"):
        remap_plane(np.zeros((40, 64, 5), np.uint8), g, Interp.LINEAR)
    with pytest.raises(InvalidArgumentError, match="not one of"):
        Interp.parse("bicubic")
    assert Interp.parse("lanczos") is Interp.LANCZOS


def test_out_buffer_and_determinism() -> None:
    g = _grid()
    img = _image(np.uint16, (40, 64, 3))
    out = np.empty((40, 64, 3), np.uint16)
    res = remap_plane(img, g, Interp.LANCZOS, out=out)
    assert res is out or np.shares_memory(res, out)
    np.testing.assert_array_equal(res, remap_plane(img, g, Interp.LANCZOS))


def test_float_maps_sample_at_their_values_for_16_bit_and_float32_planes() -> None:
    # A ramp whose value is 64·x: bilinear interpolation reproduces 64·(sampled x), so a
    # 1/32-px quantisation of the position would show as errors up to 1 level (64/64).
    # With float32 maps OpenCV 5 samples 16-bit and float32 planes at the map's own value;
    # only the output's integer rounding (±0.5 level = 1/128 px) remains.
    from zbvideo.geometry.grid import RemapGrid

    xs = np.linspace(3.0, 9.0, 193, dtype=np.float32)[None, :].repeat(4, 0)
    ys = np.full_like(xs, 2.0)
    grid = RemapGrid(xs, ys, None)
    ramp = (np.arange(16, dtype=np.float64) * 64.0)[None, :].repeat(8, 0)
    out16 = remap_plane(ramp.astype(np.uint16), grid, Interp.LINEAR)
    assert np.abs(out16[0].astype(np.float64) - 64.0 * xs[0]).max() <= 0.5 + 1e-9
    out32 = remap_plane(ramp.astype(np.float32), grid, Interp.LINEAR)
    assert np.abs(out32[0].astype(np.float64) - 64.0 * xs[0]).max() <= 1e-3


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("interp", list(Interp))
def test_identity_maps_copy_exactly_what_the_remap_gives(dtype: np.dtype, interp: Interp
                                                         ) -> None:
    # λ = 1 with corner framing is the identity: plane_maps finds it (fixed point), and
    # remap_into then copies, bit-identical to cv2.remap through the same maps.
    w, h = 38, 26
    tf = ViewTransform(Camera.from_hfov(w, h, 100.0), LambdaField.constant(1.0),
                       Framing.CORNERS)
    img = _image(dtype, (h, w, 3))
    maps = plane_maps(build_grid(tf), interp, identity_for=(h, w))
    assert maps.identity
    remapped = remap_into(img, plane_maps(build_grid(tf), interp))  # no check: remapped
    copied = remap_into(img, maps)
    np.testing.assert_array_equal(copied, remapped)
    np.testing.assert_array_equal(copied, img)
    assert not plane_maps(build_grid(tf), interp, identity_for=(h + 1, w)).identity


def test_remap_into_fills_into_a_strided_destination() -> None:
    # The kernel writes into views of a frame's planes (rows padded to the line size).
    g = _grid(Framing.FIT)
    img = _image(np.uint16, (40, 64))
    buf = np.zeros((40, 80), np.uint16)
    dst = buf[:, :64]
    maps = plane_maps(g, Interp.CUBIC)
    res = remap_into(img, maps, dst, fill_image((40, 64), np.uint16, 512))
    assert res is dst
    np.testing.assert_array_equal(dst, remap_plane(img, to_fixed(g), Interp.CUBIC, fill=512))
    assert (dst[~g.valid] == 512).all() and not buf[:, 64:].any()


def test_both_warpers_are_warpers_and_take_grids_from_a_source() -> None:
    from zbvideo.color.resample import LinearFrameWarper
    from zbvideo.color.tags import ColorTags
    from zbvideo.io.frames import FrameWarper, frame_format
    from zbvideo.maps.schedule import GridSchedule

    w, h = 64, 40
    tf = ViewTransform(Camera.from_hfov(w, h, 120.0), LambdaField.constant(0.3),
                       Framing.CORNERS)
    fmt = frame_format("yuv420p")
    sig = FrameWarper(fmt, (w, h), (tf.width, tf.height), Interp.LINEAR)
    lin = LinearFrameWarper(fmt, (w, h), (tf.width, tf.height), Interp.LINEAR,
                            tags=ColorTags("bt709", "bt709", "bt709", "tv"))
    for warper in (sig, lin):
        assert isinstance(warper, Warper)
        source = GridSchedule(tf.lam, lambda field: tf, list(warper.layouts.values()))
        use_source(warper, source)
        assert source.grids_built == len(warper.layouts) and source.prepare is not None
    with pytest.raises(InvalidArgumentError, match="layouts"):
        use_source(lin, GridSchedule(tf.lam, lambda field: tf, list(sig.layouts.values())))

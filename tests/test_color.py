"""Colour management: tags ↔ OCIO colour spaces, processors, Y'CbCr conversion."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from zbvideo.color.convert import ChromaResampler, YuvSpec, planes_to_rgb, rgb_to_planes
from zbvideo.color.processors import (
    ColorContext,
    apply_rgb,
    color_context,
    load_config,
)
from zbvideo.color.tags import ColorTags, is_hdr, source_colorspace
from zbvideo.errors import ConfigError, InvalidArgumentError
from zbvideo.geometry.grid import PlaneLayout

SITINGS = ["left", "center", "topleft", "top", "bottomleft", "bottom"]


@pytest.fixture(scope="module")
def ctx() -> ColorContext:
    return color_context()


# ----------------------------------------------------------------------------- tags


def test_tags_from_pyav_ints_and_back() -> None:
    # HDR10 as FFmpeg numbers it: primaries 9 (bt2020), trc 16 (smpte2084),
    # colorspace 9 (bt2020nc), range 1 (tv).
    t = ColorTags.of(9, 16, 9, 1)
    assert t == ColorTags("bt2020", "smpte2084", "bt2020nc", "tv")
    assert t.av_values() == {"color_primaries": 9, "color_trc": 16, "colorspace": 9,
                             "color_range": 1}
    assert is_hdr(t)
    assert ColorTags.of("bt2020", "hlg", "bt2020nc", "limited").trc == "arib-std-b67"


def test_tags_from_av_frame() -> None:
    import av

    f = av.VideoFrame(16, 16, "yuv420p10le")
    ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv").apply_to(f)
    assert ColorTags.from_av(f) == ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv")


def test_unknown_tag_name_is_a_clear_error() -> None:
    with pytest.raises(InvalidArgumentError, match="unknown trc tag 'gamma9'"):
        ColorTags.of(trc="gamma9")


@pytest.mark.parametrize(("w", "h", "prim", "matrix"), [
    (1920, 1080, "bt709", "bt709"),      # HD → BT.709
    (1280, 720, "bt709", "bt709"),
    (720, 576, "bt470bg", "smpte170m"),  # PAL SD → BT.601 matrix, EBU primaries
    (720, 480, "smpte170m", "smpte170m"),  # NTSC SD
])
def test_unspecified_tags_follow_the_documented_assumption(w: int, h: int, prim: str,
                                                           matrix: str) -> None:
    t = ColorTags().resolved(w, h, warn=False)
    assert (t.primaries, t.matrix, t.trc, t.range) == (prim, matrix, "bt709", "tv")


def test_unspecified_matrix_of_bt2020_primaries_is_bt2020nc() -> None:
    t = ColorTags(primaries="bt2020", trc="smpte2084").resolved(640, 360, warn=False)
    assert t.matrix == "bt2020nc" and t.range == "tv"
    t = ColorTags(matrix="bt2020nc").resolved(640, 360, warn=False)
    assert t.primaries == "bt2020"


def test_rgb_and_full_range_defaults() -> None:
    t = ColorTags().resolved(64, 64, rgb=True, warn=False)
    assert (t.matrix, t.trc, t.range) == ("gbr", "iec61966-2-1", "pc")
    assert ColorTags().resolved(64, 64, full_range=True, warn=False).range == "pc"


def test_assumptions_are_warned_once(caplog: pytest.LogCaptureFixture) -> None:
    # A size no other test uses, so the once-per-process set starts empty for it.
    with caplog.at_level(logging.WARNING, logger="zbvideo.color"):
        ColorTags().resolved(1234, 1000)
        ColorTags().resolved(1234, 1000)
    msgs = [r.getMessage() for r in caplog.records if "1234x1000" in r.getMessage()]
    assert len(msgs) == 1  # one line, once
    assert ("assuming colorspace=bt709, color_primaries=bt709, color_trc=bt709, "
            "color_range=tv") in msgs[0]
    notes: list[str] = []
    ColorTags(primaries="bt709", trc="bt709").resolved(1234, 1000, notes=notes)
    assert len(notes) == 1 and "colorspace=bt709, color_range=tv" in notes[0]


def test_tags_map_to_studio_config_spaces(ctx: ColorContext) -> None:
    cfg = ctx.config
    assert source_colorspace(ColorTags("bt2020", "smpte2084", "bt2020nc", "tv"),
                             cfg) == "Rec.2100-PQ - Display"
    assert source_colorspace(ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv"),
                             cfg) == "Rec.2100-HLG - Display"
    assert source_colorspace(ColorTags("bt709", "bt709", "bt709", "tv"), cfg) == "Camera Rec.709"
    assert source_colorspace(ColorTags("bt709", "iec61966-2-1", "gbr", "pc"),
                             cfg) == "sRGB Encoded Rec.709 (sRGB)"


# ------------------------------------------------------------------------ processors


def _pq_eotf(e: np.ndarray) -> np.ndarray:
    """SMPTE ST 2084 EOTF in cd/m² (constants of the standard)."""
    m1, m2 = 2610 / 16384, 2523 / 4096 * 128
    c1, c2, c3 = 3424 / 4096, 2413 / 4096 * 32, 2392 / 4096 * 32
    p = np.power(e, 1 / m2)
    return 10000 * np.power(np.maximum(p - c1, 0) / (c2 - c3 * p), 1 / m1)


def test_pq_to_linear_matches_st2084(ctx: ColorContext) -> None:
    src = ctx.source_for(ColorTags("bt2020", "smpte2084", "bt2020nc", "tv"))
    work = ctx.working_for(src, "bt2020")
    assert work == "zbvideo: Linear bt2020 - Display-referred"
    e = np.array([0.1, 0.3, 0.5081, 0.58, 0.75, 0.9], dtype=np.float64)
    px = np.repeat(e[:, None], 3, axis=1).astype(np.float32)[None]
    apply_rgb(ctx.processor(src, work), px)
    # OCIO's display-linear unit is 100 cd/m²; PQ 0.5081 is ≈ 100 cd/m² (1.0).
    np.testing.assert_allclose(px[0, :, 0], _pq_eotf(e) / 100.0, rtol=2e-4)
    # Same primaries: a pure-channel pixel stays pure (no gamut matrix on the way).
    one = np.array([[[0.6, 0.0, 0.0]]], np.float32)
    apply_rgb(ctx.processor(src, work), one)
    assert one[0, 0, 1] == pytest.approx(0.0, abs=1e-6) and one[0, 0, 0] > 1.0


def test_bt709_oetf_inverse_reference(ctx: ColorContext) -> None:
    src = ctx.source_for(ColorTags("bt709", "bt709", "bt709", "tv"))
    work = ctx.working_for(src, "bt709")
    assert work == "Linear Rec.709 (sRGB)"
    px = np.array([[[0.5, 0.5, 0.5], [0.04, 0.04, 0.04]]], np.float32)
    apply_rgb(ctx.processor(src, work), px)
    # BT.709: V = 1.099 L^0.45 - 0.099 above L = 0.018, V = 4.5 L below.
    assert px[0, 0, 0] == pytest.approx(((0.5 + 0.099) / 1.099) ** (1 / 0.45), rel=1e-4)
    # OCIO's toe is the continuous "moncurve" segment: slope 4.514 rather than the rounded
    # 4.5 of the standard (0.3 % in the deep shadows).
    assert px[0, 1, 0] == pytest.approx(0.04 / 4.5, rel=5e-3)


def test_sdr_bt2020_space_is_defined_from_the_config(ctx: ColorContext) -> None:
    # The studio config has no "Camera Rec.2020": zbvideo adds one (in memory).
    src = ctx.source_for(ColorTags("bt2020", "bt2020-10", "bt2020nc", "tv"))
    assert src == "zbvideo: bt2020-10 bt2020"
    work = ctx.working_for(src, "bt2020")
    assert work == "Linear Rec.2020"
    px = np.array([[[0.5, 0.5, 0.5]]], np.float32)
    apply_rgb(ctx.processor(src, work), px)
    assert px[0, 0, 0] == pytest.approx(((0.5 + 0.099) / 1.099) ** (1 / 0.45), rel=1e-4)


@pytest.mark.parametrize("tags", [
    ColorTags("bt2020", "smpte2084", "bt2020nc", "tv"),
    ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv"),
    ColorTags("bt709", "bt709", "bt709", "tv"),
    ColorTags("bt709", "iec61966-2-1", "gbr", "pc"),
])
def test_processors_round_trip(ctx: ColorContext, tags: ColorTags) -> None:
    src = ctx.source_for(tags)
    work = ctx.working_for(src, tags.primaries)
    rng = np.random.default_rng(1)
    # Includes saturated and out-of-range signals (limited-range super-whites, negatives).
    x = rng.uniform(-0.05, 1.05, (64, 64, 3)).astype(np.float32)
    y = x.copy()
    apply_rgb(ctx.processor(src, work), y)
    apply_rgb(ctx.processor(work, src), y)
    # Negative signals come back negative (odd extension of the curves), not clamped.
    neg = x < -0.01
    assert np.all(y[neg] < 0)
    assert np.abs(y - x).max() < 1e-4  # < 0.1 code value at 10 bits


def test_processors_are_built_once(ctx: ColorContext) -> None:
    src = ctx.source_for(ColorTags("bt2020", "smpte2084", "bt2020nc", "tv"))
    work = ctx.working_for(src, "bt2020")
    a = ctx.processor(src, work)
    n = ctx.processors_built
    assert ctx.processor(src, work) is a
    assert ctx.processors_built == n
    assert color_context() is color_context()


def test_apply_rgb_threaded_equals_single(ctx: ColorContext) -> None:
    proc = ctx.processor("Camera Rec.709", "Linear Rec.709 (sRGB)")
    x = np.random.default_rng(2).random((700, 500, 3), dtype=np.float32)
    a, b = x.copy(), x.copy()
    apply_rgb(proc, a, threads=1)
    apply_rgb(proc, b, threads=4)
    assert np.array_equal(a, b)
    with pytest.raises(TypeError):
        apply_rgb(proc, x.astype(np.float64))


def test_missing_config_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.ocio"
    with pytest.raises(ConfigError, match=r"nope\.ocio: no such OCIO config file") as ei:
        load_config(missing)
    assert ei.value.exit_code == 2


def test_broken_config_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ocio"
    bad.write_text("ocio_profile_version: 2\ncolorspaces: [this is not a config\n")
    with pytest.raises(ConfigError, match=r"bad\.ocio: not a usable OCIO config"):
        load_config(bad)


def test_ocio_env_is_used(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OCIO", str(tmp_path / "env.ocio"))
    with pytest.raises(ConfigError, match=r"env.ocio: no such OCIO config file \(from \$OCIO\)"):
        load_config()
    # An explicit path wins over $OCIO.
    cfg, name = load_config("ocio://studio-config-latest")
    assert name == "ocio://studio-config-latest" and cfg.getColorSpace("ACEScg") is not None


def test_unknown_colorspace_name(ctx: ColorContext) -> None:
    with pytest.raises(ConfigError, match="colour space 'Nope' is not in OCIO config"):
        ctx.source_for(ColorTags("bt709", "bt709", "bt709", "tv"), override="Nope")
    # Aliases resolve to the canonical name.
    assert ctx.colorspace("lin_rec2020") == "Linear Rec.2020"


def test_unmappable_tags_ask_for_a_name(ctx: ColorContext) -> None:
    with pytest.raises(ConfigError, match="--ocio-colorspace"):
        ctx.source_for(ColorTags("film", "log100", "bt709", "tv"))


def test_a_user_config_file(tmp_path: Path) -> None:
    # A minimal OCIO v2 config with one scene-linear space and one sRGB-encoded space.
    cfg = tmp_path / "mini.ocio"
    cfg.write_text("""ocio_profile_version: 2
roles:
  default: lin
  scene_linear: lin
displays:
  sRGB:
    - !<View> {name: Raw, colorspace: lin}
colorspaces:
  - !<ColorSpace>
    name: lin
  - !<ColorSpace>
    name: srgb_enc
    from_scene_reference: !<ExponentWithLinearTransform>
      {gamma: 2.4, offset: 0.055, direction: inverse}
""")
    c = ColorContext(*load_config(cfg))
    src = c.source_for(ColorTags("bt709", "bt709", "bt709", "tv"), override="srgb_enc")
    assert c.working_for(src) == "lin"
    px = np.array([[[0.5, 0.5, 0.5]]], np.float32)
    apply_rgb(c.processor(src, "lin"), px)
    assert px[0, 0, 0] == pytest.approx(((0.5 + 0.055) / 1.055) ** 2.4, rel=1e-4)
    with pytest.raises(ConfigError, match="no colour space for primaries=bt709"):
        c.source_for(ColorTags("bt709", "bt709", "bt709", "tv"))


# --------------------------------------------------------------------------- convert


def test_bt709_red_reference_codes() -> None:
    # BT.709 limited 8-bit: R'G'B' = (1, 0, 0) → Y' = 0.2126 → 16 + 219·0.2126 = 62.6 → 63;
    # Cb = -0.2126 / 1.8556 = -0.1146 → 128 - 224·0.1146 = 102.3 → 102; Cr = 0.5 → 240.
    spec = YuvSpec(8, matrix="bt709")
    rgb = np.zeros((2, 2, 3), np.float32)
    rgb[..., 0] = 1.0
    y, cb, cr = rgb_to_planes(rgb, spec)
    assert (y[0, 0], cb[0, 0], cr[0, 0]) == (63, 102, 240)
    # White and black, 10-bit: Y 940 / 64, chroma 512.
    spec10 = YuvSpec(10, matrix="bt2020nc")
    w = planes_to_rgb([np.full((2, 2), 940, np.uint16), np.full((2, 2), 512, np.uint16),
                       np.full((2, 2), 512, np.uint16)], spec10)
    np.testing.assert_allclose(w, 1.0, atol=1e-6)
    b = planes_to_rgb([np.full((2, 2), 64, np.uint16)] + [np.full((2, 2), 512, np.uint16)] * 2,
                      spec10)
    np.testing.assert_allclose(b, 0.0, atol=1e-6)


def test_full_range_reference_codes() -> None:
    # Full range 8-bit: Y' = 1 → 255, chroma 0 → 128, Cr = 0.5 → 128 + 255·0.5 = 255.5 → 255.
    spec = YuvSpec(8, full_range=True, matrix="smpte170m")
    rgb = np.ones((2, 2, 3), np.float32)
    y, cb, cr = rgb_to_planes(rgb, spec)
    assert (y[0, 0], cb[0, 0], cr[0, 0]) == (255, 128, 128)


def test_gbr_and_gray() -> None:
    spec = YuvSpec(12, matrix="gbr")
    g, b, r = (np.full((3, 4), v, np.uint16) for v in (4095, 0, 2048))
    rgb = planes_to_rgb([g, b, r], spec)
    np.testing.assert_allclose(rgb[0, 0], [2048 / 4095, 1.0, 0.0], atol=1e-7)
    back = rgb_to_planes(rgb, spec)
    assert all(np.array_equal(p, q) for p, q in zip(back, [g, b, r], strict=True))
    gspec = YuvSpec(10, matrix="gray")
    yy = np.arange(64, 940, 73, dtype=np.uint16).reshape(3, 4)
    assert np.array_equal(rgb_to_planes(planes_to_rgb([yy], gspec), gspec)[0], yy)


def test_unsupported_matrix() -> None:
    with pytest.raises(InvalidArgumentError, match=r"bt2020c.*--resample-in signal"):
        YuvSpec(10, matrix="bt2020c")


def test_upsampling_keeps_co_sited_samples() -> None:
    # 'left' siting: chroma column i sits on luma column 2i; 'topleft' also row 2j.
    c = np.arange(12, dtype=np.float32).reshape(3, 4) ** 2
    up = ChromaResampler(8, 6, 2, 2, "topleft").up(c)
    assert np.array_equal(up[::2, ::2], c)
    # Halfway between co-sited samples: the mean of the two.
    assert up[0, 1] == pytest.approx((c[0, 0] + c[0, 1]) / 2)
    # 'left' (vertically centred): luma row 0 is 1/4 of the way from chroma row 0 to... the
    # edge is replicated above row 0, so row 0 = c[0]; row 1 = 3/4 c[0] + 1/4 c[1].
    up = ChromaResampler(8, 6, 2, 2, "left").up(c)
    np.testing.assert_allclose(up[1, ::2], 0.75 * c[0] + 0.25 * c[1], rtol=1e-6)


def test_upsampling_a_ramp_is_exact() -> None:
    # Linear interpolation reproduces a linear function of position away from the edges.
    w, h = 16, 12
    for siting in SITINGS:
        cr = ChromaResampler(w, h, 2, 2, siting)
        lay = PlaneLayout.chroma(2, 2, siting)
        xs = 2 * np.arange(cr.plane_width) + lay.offset_x
        c = np.repeat((3.0 * xs)[None, :], cr.plane_height, axis=0).astype(np.float32)
        up = cr.up(c)
        inner = slice(2, w - 2)
        want = np.broadcast_to(3.0 * np.arange(w)[inner], (h, w - 4))
        np.testing.assert_allclose(up[:, inner], want, atol=1e-5)


@settings(max_examples=40, deadline=None)
@given(w=st.integers(1, 23), h=st.integers(1, 17), sub=st.sampled_from([(2, 2), (2, 1), (4, 1)]),
       siting=st.sampled_from(SITINGS), seed=st.integers(0, 2**16))
def test_down_inverts_up(w: int, h: int, sub: tuple[int, int], siting: str, seed: int) -> None:
    cr = ChromaResampler(w, h, sub[0], sub[1], siting)
    c = np.random.default_rng(seed).uniform(-1, 1, (cr.plane_height, cr.plane_width))
    c = c.astype(np.float32)
    np.testing.assert_allclose(cr.down(cr.up(c)), c, atol=2e-5)


_MATRICES = ["bt709", "smpte170m", "bt2020nc", "bt470bg"]
_FMTS = [(1, 1), (2, 1), (2, 2)]


@settings(max_examples=40, deadline=None)
@given(bits=st.sampled_from([8, 10, 12, 16]), sub=st.sampled_from(_FMTS),
       siting=st.sampled_from(SITINGS), full=st.booleans(), matrix=st.sampled_from(_MATRICES),
       w=st.integers(2, 20), h=st.integers(2, 14), seed=st.integers(0, 2**16))
def test_planes_rgb_round_trip_is_exact(bits: int, sub: tuple[int, int], siting: str,
                                        full: bool, matrix: str, w: int, h: int,
                                        seed: int) -> None:
    spec = YuvSpec(bits, sub[0], sub[1], siting, full, matrix)
    rng = np.random.default_rng(seed)
    cw, ch = -(-w // sub[0]), -(-h // sub[1])
    top = spec.max_code
    # Any code values at all, out-of-gamut combinations included: nothing is clipped.
    y = rng.integers(0, top + 1, (h, w)).astype(spec.dtype)
    cb = rng.integers(0, top + 1, (ch, cw)).astype(spec.dtype)
    cr = rng.integers(0, top + 1, (ch, cw)).astype(spec.dtype)
    back = rgb_to_planes(planes_to_rgb([y, cb, cr], spec), spec)
    for a, b in zip(back, (y, cb, cr), strict=True):
        assert a.dtype == spec.dtype
        assert np.abs(a.astype(np.int64) - b).max() <= (1 if bits == 16 else 0)


@pytest.mark.parametrize("tags", [
    ColorTags("bt2020", "smpte2084", "bt2020nc", "tv"),
    ColorTags("bt2020", "arib-std-b67", "bt2020nc", "tv"),
    ColorTags("bt709", "bt709", "bt709", "tv"),
])
def test_ten_bit_linear_round_trip_moves_no_code_by_more_than_one(
        ctx: ColorContext, tags: ColorTags) -> None:
    spec = YuvSpec(10, 2, 2, "left", False, tags.matrix)
    src = ctx.source_for(tags)
    work = ctx.working_for(src, tags.primaries)
    rng = np.random.default_rng(3)
    h, w = 32, 48
    # Decoded-like content: R'G'B' a little beyond the gamut on both sides (what 4:2:0
    # chroma and compression make of saturated edges), encoded to 4:2:0 codes. Random
    # Y'CbCr triples are no test: many decode to R'G'B' near 2, past PQ's pole (≈ 1.98).
    src_rgb = rng.uniform(-0.1, 1.1, (h, w, 3)).astype(np.float32)
    y, cb, cr = rgb_to_planes(src_rgb, spec)
    rgb = planes_to_rgb([y, cb, cr], spec)
    apply_rgb(ctx.processor(src, work), rgb)
    apply_rgb(ctx.processor(work, src), rgb)
    back = rgb_to_planes(rgb, spec)
    for a, b in zip(back, (y, cb, cr), strict=True):
        assert np.abs(a.astype(np.int64) - b).max() <= 1


# --------------------------------------------------------------------------- display


def test_sdr_frame_to_srgb_display_reference() -> None:
    import av

    from zbvideo.color.display import frame_to_display
    from zbvideo.io.frames import frame_format, plane_view

    # BT.709 limited 8-bit grey Y' = 0.5 (code 16 + 219/2 = 125.5 → 126: Y' = 110/219).
    # Inverse OETF → L = ((Y' + 0.099) / 1.099)^(1/0.45); sRGB encode 1.055·L^(1/2.4) - 0.055.
    f = av.VideoFrame(8, 4, "yuv420p")
    ColorTags("bt709", "bt709", "bt709", "tv").apply_to(f)
    fmt = frame_format("yuv420p")
    plane_view(f, fmt.planes[0], 8, 4)[...] = 126
    for p in fmt.planes[1:]:
        plane_view(f, p, 8, 4)[...] = 128
    out = frame_to_display(f)
    v = 110 / 219
    lin = ((v + 0.099) / 1.099) ** (1 / 0.45)
    want = round(255 * (1.055 * lin ** (1 / 2.4) - 0.055))
    assert out.shape == (4, 8, 3) and out.dtype == np.uint8
    assert np.abs(out.astype(int) - want).max() <= 1


def test_hdr_frames_are_tone_mapped_for_srgb() -> None:
    import av

    from zbvideo.color.display import frame_to_display
    from zbvideo.io.frames import frame_format, plane_view

    # PQ greys from 0.1 (0.3 cd/m²) to 0.9 (≈ 4000 cd/m²): the display view maps them
    # monotonically into 0–255 without clipping the whole top half to white, which the raw
    # code values or an un-tone-mapped view would do.
    w, h = 16, 2
    f = av.VideoFrame(w, h, "yuv420p10le")
    ColorTags("bt2020", "smpte2084", "bt2020nc", "tv").apply_to(f)
    fmt = frame_format("yuv420p10le")
    sig = np.linspace(0.1, 0.9, w)
    plane_view(f, fmt.planes[0], w, h)[...] = np.rint(64 + 876 * sig).astype(np.uint16)
    for p in fmt.planes[1:]:
        plane_view(f, p, w, h)[...] = 512
    out = frame_to_display(f)[0, :, 1].astype(int)
    assert np.all(np.diff(out) >= 0)
    assert out[0] < 30 and out[-1] >= 240
    assert np.count_nonzero(out >= 254) <= 3  # highlights keep gradation
    ctx = color_context()
    view = ctx.default_view("Rec.2100-PQ - Display", hdr=True)
    assert view == "ACES 2.0 - SDR 100 nits (Rec.709)"


def test_to_display_bad_names(ctx: ColorContext) -> None:
    from zbvideo.color.display import to_display

    px = np.zeros((2, 2, 3), np.float32)
    with pytest.raises(ConfigError, match="display 'Nope' is not in OCIO config"):
        to_display(px, "ACEScg", context=ctx, display="Nope")
    with pytest.raises(ConfigError, match="view 'Nope' is not a view"):
        to_display(px, "ACEScg", context=ctx, view="Nope")
    with pytest.raises(ConfigError, match="colour space 'Nope'"):
        to_display(px, "Nope", context=ctx)
    # uint16 input is scaled to 0–1; linear 0.18 grey → sRGB ≈ 118 (1.055·0.18^(1/2.4) - 0.055).
    grey = np.full((1, 1, 3), 0.18, np.float32)
    v = to_display(grey, "Linear Rec.709 (sRGB)", context=ctx, view="Video (colorimetric)")
    assert abs(int(v[0, 0, 0]) - round(255 * (1.055 * 0.18 ** (1 / 2.4) - 0.055))) <= 1


# ----------------------------------------------------------------------------- bench


def test_bench_resample_modes_small() -> None:
    from zbvideo.color.bench import bench_resample_modes

    r = bench_resample_modes(size=(64, 36), runs=1)
    assert r["source_colorspace"] == "Rec.2100-PQ - Display"
    assert r["signal_ms"] > 0 and r["linear_ms"] > 0
    assert set(r["steps_ms"]) == {"to_rgb", "to_linear", "remap", "from_linear", "to_planes"}


def test_zbvideo_bench_reports_linear_mode(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from zbvideo.cli.main import main

    assert main(["bench", "--quick", "--size", "48x32", "--repeats", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    modes = doc["resample_modes"]
    assert (modes["width"], modes["height"]) == (48, 32)
    assert modes["linear_ms"] > 0 and modes["slowdown"] > 0


def test_bench_resample_modes_reports_cpu_of_each_mode() -> None:
    from zbvideo.color.bench import bench_resample_modes

    r = bench_resample_modes(size=(64, 36), runs=2)
    assert set(r["cpu_ms"]) == {"signal", "linear", "linear_ocio"}
    assert all(v >= 0 for v in r["cpu_ms"].values())
    assert r["transfer"] == "ocio"  # 64x36 is below the tables' size threshold
    assert r["cpu_ms"]["signal"] > 0 and r["slowdown_cpu"] > 0 and r["slowdown_cpu_ocio"] > 0

"""λ keyframes: the file format, the curve over time and direction, and the grids that follow it."""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from media import make_clip

from zbvideo.errors import ConfigError
from zbvideo.geometry.camera import CameraSpec
from zbvideo.geometry.grid import FULL, PlaneLayout, RemapGrid
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing, ViewTransform
from zbvideo.io.checksum import frame_checksums
from zbvideo.keyframes import Keyframes, LambdaTrack
from zbvideo.maps.schedule import TOLERANCE_PX, GridSchedule
from zbvideo.maps.static import build_grid, radial_function
from zbvideo.settings import Correction

RAMP = "[[key]]\ntime = 0.0\nlambda = 0.0\n[[key]]\ntime = 1.96\nlambda = 1.0\n"
CHROMA = PlaneLayout.chroma(2, 2, "left")


def track_of(text: str, rate: Fraction | None = None) -> LambdaTrack:
    return Keyframes.parse(text, "k.toml").track(rate)


# -- the file ----------------------------------------------------------------------------------
def grid_distance(g: RemapGrid, exact: RemapGrid) -> float:
    """Largest distance (px) between two grids' maps over the samples both show."""
    both = np.ones(g.shape, bool)
    for v in (g.valid, exact.valid):
        if v is not None:
            both &= v
    d = np.hypot(g.map_x - exact.map_x.astype(np.float64), g.map_y - exact.map_y)
    return float(d[both].max())


def test_times_are_exact_fractions_from_the_decimal_text() -> None:
    kf = Keyframes.parse(RAMP, "k.toml")
    # 1.96 s is 49/25 exactly (the float 1.96 is not); frame 49 at 25 fps lands on it.
    assert kf.keys[1].time == Fraction(49, 25)
    tr = kf.track()
    assert tr.values_at(Fraction(49, 25))[0] == 1.0
    assert tr.values_at(Fraction(0))[0] == 0.0


def test_frame_keys_use_the_frame_rate() -> None:
    tr = track_of("[[key]]\nframe = 0\nlambda = 0.2\n[[key]]\nframe = 50\nlambda = 0.8\n",
                  Fraction(25))
    assert tr.times == (Fraction(0), Fraction(2))
    with pytest.raises(ConfigError, match=r"k.toml: \[\[key\]\] #1: 'frame' needs"):
        track_of("[[key]]\nframe = 0\nlambda = 0.2\n")


@pytest.mark.parametrize(("text", "pattern"), [
    ("[[key]]\ntime = 0\nlamda = 0.5\n",
     r"k.toml: \[\[key\]\] #1: unknown key 'lamda'; did you mean 'lambda'\?"),
    ("[[key]]\ntime = 0\nlambda = 0.5\n[[key]]\ntime = 1\nlambda = 1.5\n",
     r"k.toml: \[\[key\]\] #2: 'lambda' = 1.5 is outside \[0, 1\]"),
    ("[[key]]\ntime = 0\nlambda = \"high\"\n",
     r"#1: 'lambda' must be a number in \[0, 1\], not a string"),
    ("[[key]]\ntime = 0\nframe = 3\nlambda = 0.5\n", r"#1: give exactly one of 'time'"),
    ("[[key]]\nlambda = 0.5\n", r"#1: give exactly one of 'time'"),
    ("[[key]]\ntime = -1\nlambda = 0.5\n", r"#1: 'time' = -1 is negative"),
    ("[[key]]\ntime = 0\n", r"#1: missing 'lambda'"),
    ("[[key]]\ntime = 1\nlambda = 0\n[[key]]\ntime = 1.0\nlambda = 1\n",
     r"#1 and #2 are both at 1 s"),
    ("[[key]]\ntime = 0\nlambda = 0\ndirections = { 45.5 = 0.3 }\n",
     r"'directions': quote fractional angles"),
    ("[[key]]\ntime = 0\nlambda = 0\ndirections = { east = 0.3 }\n",
     r"'directions': 'east' is not an angle"),
    ("[[key]]\ntime = 0\nlambda = 0\ndirections = { 0 = 0.3, 360 = 0.4 }\n",
     r"'0' and '360' are the same direction"),
    ("[[key]]\ntime = 0\ndirections = { 0 = 0.3 }\n[[key]]\ntime = 1\nlambda = 0\n"
     "directions = { 90 = 0.3 }\n", r"#1: no 'lambda' and no λ for direction 90°"),
    ("smoothing = -1\n[[key]]\ntime = 0\nlambda = 0\n", r"smoothing = -1 must be"),
    ("smoothin = 1\n[[key]]\ntime = 0\nlambda = 0\n", r"unknown key 'smoothin'; did you mean"),
    ("", r"no keys"),
    ("[[key]\n", r"not valid TOML"),
])
def test_validation_names_file_key_and_field(text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        Keyframes.parse(text, "k.toml").track(Fraction(25))


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="keyframe file not found"):
        Keyframes.load(tmp_path / "none.toml")


# -- the curve ----------------------------------------------------------------------------------
keys_strategy = st.lists(
    st.tuples(st.integers(1, 200), st.floats(0.0, 1.0, allow_nan=False)),
    min_size=1, max_size=6,
)


@settings(max_examples=60, deadline=None)
@given(keys_strategy)
def test_curve_passes_keys_stays_between_neighbours_and_holds(items: list[tuple[int, float]]
                                                               ) -> None:
    times, t = [], 0
    for dt, _ in items:
        t += dt
        times.append(Fraction(t, 25))
    vals = [v for _, v in items]
    tr = LambdaTrack(tuple(times), (), np.array(vals)[:, None])
    for tk, vk in zip(times, vals, strict=True):
        assert tr.values_at(tk)[0] == vk
    assert tr.values_at(times[0] - 1)[0] == vals[0]
    assert tr.values_at(times[-1] + 7)[0] == vals[-1]
    for i in range(len(times) - 1):
        lo, hi = sorted((vals[i], vals[i + 1]))
        ts = [times[i] + (times[i + 1] - times[i]) * Fraction(j, 22) for j in range(23)]
        got = np.array([tr.values_at(x)[0] for x in ts])
        assert np.all(got >= lo) and np.all(got <= hi)  # no overshoot
        if vals[i + 1] >= vals[i]:
            assert np.all(np.diff(got) >= -1e-15)  # monotone where the keys are


def test_curve_is_c1_at_interior_keys_and_flat_at_the_ends() -> None:
    tr = track_of("[[key]]\ntime = 0\nlambda = 0\n[[key]]\ntime = 1\nlambda = 0.4\n"
                  "[[key]]\ntime = 3\nlambda = 1\n")
    h = 1e-6

    def slope(t: float, side: int) -> float:
        a, b = (t, t + h) if side > 0 else (t - h, t)
        return (tr.values_at(b)[0] - tr.values_at(a)[0]) / h

    # Interior key at 1 s: left and right slopes agree (C¹); Fritsch–Carlson slope there is
    # the weighted harmonic mean of the secants 0.4 and 0.3: (w1+w2)/(w1/0.4+w2/0.3) with
    # w1 = 2·2+1 = 5, w2 = 2+2·1 = 4: 9/(12.5+13.333) = 0.34839.
    assert slope(1.0, -1) == pytest.approx(slope(1.0, +1), abs=1e-5)
    assert slope(1.0, +1) == pytest.approx(9 / (5 / 0.4 + 4 / 0.3), abs=1e-5)
    # Zero slope where λ starts and stops moving (no kink into the holds).
    assert abs(slope(0.0, +1)) < 1e-5 and abs(slope(3.0, -1)) < 1e-5


def test_smoothing_is_bounded_monotone_zero_phase_and_exact_on_long_holds() -> None:
    tr = track_of("smoothing = 0.2\n" + RAMP)
    ts = np.linspace(-2.0, 4.0, 301)
    v = np.array([tr.values_at(t)[0] for t in ts])
    assert np.all(v >= 0.0) and np.all(v <= 1.0)
    assert np.all(np.diff(v) >= -1e-15)
    # Zero phase: the ramp is point-symmetric about (0.98 s, 0.5), so is its smoothing.
    for d in (0.1, 0.5, 0.9, 1.5):
        assert tr.values_at(0.98 + d)[0] + tr.values_at(0.98 - d)[0] == pytest.approx(1.0,
                                                                                        abs=1e-9)
    # Away from the ramp by more than the kernel's reach (12 τ) the hold is exact.
    assert tr.values_at(Fraction(-3))[0] == 0.0
    assert tr.values_at(Fraction(5))[0] == 1.0
    # Smoothing lags the key values at the keys themselves (it averages the hold in).
    assert 0.0 < tr.values_at(Fraction(0))[0] < 0.1


def test_per_direction_keys_use_the_global_lambda_where_a_key_lacks_a_direction() -> None:
    tr = track_of("[[key]]\ntime = 0\nlambda = 0.2\ndirections = { 0 = 0.0, 180 = 1.0 }\n"
                  "[[key]]\ntime = 2\nlambda = 0.6\ndirections = { 90 = 0.0 }\n")
    assert tr.directions == (0.0, 90.0, 180.0)
    assert tr.field_at(0) == LambdaField((0.0, 90.0, 180.0), (0.0, 0.2, 1.0))
    assert tr.field_at(2) == LambdaField((0.0, 90.0, 180.0), (0.6, 0.0, 0.6))
    mid = tr.field_at(1).values
    assert 0.0 < mid[0] < 0.6 and 0.0 < mid[1] < 0.2 and 0.6 < mid[2] < 1.0
    # The same λ in every direction is a direction-independent track.
    same = track_of("[[key]]\ntime = 0\nlambda = 0.3\ndirections = { 0 = 0.3 }\n")
    assert same.is_direction_independent and same.is_static


# -- grids ----------------------------------------------------------------------------------
SIZE = (160, 90)


def _transform_for(framing: Framing, hfov: float = 120.0) -> Callable[[LambdaField],
                                                                      ViewTransform]:
    corr = Correction(camera=CameraSpec(hfov=hfov), framing=framing)
    return lambda field: replace(corr, lam=field).transform(*SIZE)


def _unmasked_source(tf: ViewTransform, layout: PlaneLayout) -> tuple[np.ndarray, np.ndarray]:
    """Exact float64 source of every sample of a constant-λ radial map, outside the picture
    too (NaN only where the ray is at or past 90°), in the plane's pixels."""
    W, H = layout.plane_size(tf.width, tf.height)
    xs = layout.sub_x * np.arange(W) + layout.offset_x
    ys = layout.sub_y * np.arange(H) + layout.offset_y
    cam = tf.camera
    p, q = tf.canvas_coords(xs, ys)
    dx, dy = (p - cam.cx)[None, :], (q - cam.cy)[:, None]
    s = (tf.zoom / tf.R) ** 2 * ((dx / cam.fx) ** 2 + (dy / cam.fy) ** 2)
    m = radial_function(tf)(s)
    u = (cam.cx + dx * m - layout.offset_x) / layout.sub_x
    v = (cam.cy + dy * m - layout.offset_y) / layout.sub_y
    return u, v


def test_static_lambda_builds_one_grid_set_for_the_whole_clip() -> None:
    s = GridSchedule(LambdaField.constant(0.3), _transform_for(Framing.CORNERS), (FULL, CHROMA))
    first, changed = s.grids_at(0)
    assert changed
    for i in range(1, 30):
        g, changed = s.grids_at(Fraction(i, 25))
        assert g is first and not changed
    assert s.grids_built == 2 and s.mode == "static"  # luma + chroma, once


@pytest.mark.parametrize(("framing", "hfov"), [(Framing.CORNERS, 120.0), (Framing.FIT, 120.0),
                                              (Framing.FIT, 150.0), (Framing.HFOV, 150.0)])
def test_blended_grids_stay_within_tolerance_of_the_exact_map(framing: Framing,
                                                              hfov: float) -> None:
    tf_for = _transform_for(framing, hfov)
    track = track_of(RAMP)
    s = GridSchedule(track, tf_for, (FULL, CHROMA))
    assert s.mode == "blend" and len(s.nodes) >= 2
    means = []
    for n in range(50):
        t = Fraction(n, 25)
        grids, _ = s.grids_at(t)
        field = track.field_at(t)
        tf = tf_for(field)
        for layout, g in zip((FULL, CHROMA), grids, strict=True):
            exact = build_grid(tf, layout)
            assert grid_distance(g, exact) <= TOLERANCE_PX
            if n in (0, 49):  # key values: the static correction's very grid
                assert np.array_equal(g.map_x, exact.map_x)
                assert np.array_equal(g.map_y, exact.map_y)
            # Masks may differ only where the exact source (outside the picture too) is within
            # the tolerance of the picture's edge: a sample that shows nothing in the exact map
            # never shows something from elsewhere (samples beyond ρ = 1 included).
            gv = np.ones(g.shape, bool) if g.valid is None else g.valid
            ev = np.ones(g.shape, bool) if exact.valid is None else exact.valid
            diff = gv != ev
            if np.any(diff):
                u, v = _unmasked_source(tf, layout)
                cam = tf.camera
                U = u * layout.sub_x + layout.offset_x  # full-resolution source position
                V = v * layout.sub_y + layout.offset_y
                edge = np.minimum.reduce([U + 0.5, cam.width - 0.5 - U, V + 0.5,
                                          cam.height - 0.5 - V])
                assert np.all(np.abs(edge[diff]) <= TOLERANCE_PX * max(layout.sub_x,
                                                                       layout.sub_y))
        g0 = grids[0]
        ok = np.ones(g0.shape, bool) if g0.valid is None else g0.valid
        yy, xx = np.mgrid[0:g0.shape[0], 0:g0.shape[1]]
        means.append(float(np.mean(np.hypot(g0.map_x - xx, g0.map_y - yy)[ok])))
    # λ 0 → 1 with corners framing moves every map towards the identity: mean displacement
    # falls monotonically (fit framing changes the zoom too; then only the ends are checked).
    if framing is Framing.CORNERS:
        assert all(b < a for a, b in itertools.pairwise(means))
        assert means[-1] < 1e-3  # λ = 1, corners framing: the identity map
    # Node maps are built lazily, each once; key frames are exact builds: 2 planes each.
    assert s.grids_built <= 2 * (len(s.nodes) + 2) and s.grids_blended == 48


@pytest.mark.parametrize("principal", [None, (70.3, 50.0)])
def test_odd_sized_chroma_sited_past_the_luma_rim_matches_build_grid(
        principal: tuple[float, float] | None) -> None:
    # 4:2:0 "bottom" siting of a 161x91 frame puts the last chroma row at luma y = 90.5,
    # past the luma rim: its samples must be tabulated (or masked) like build_grid does.
    # The centred principal point makes the luma maps mirror-symmetric (half of each axis
    # is computed, the rest mirrored); an off-centre one takes the general path.
    size = (161, 91)
    bottom = PlaneLayout.chroma(2, 2, "bottom")
    corr = Correction(camera=CameraSpec(hfov=120.0, principal=principal))

    def tf_for(field: LambdaField) -> ViewTransform:
        return replace(corr, lam=field).transform(*size)

    s = GridSchedule(track_of(RAMP), tf_for, (FULL, bottom))
    assert len(s.nodes) >= 2  # waits for the node set-up (done on the worker thread)
    assert s._blend is not None
    lat = s._blend.lattices[0].plane
    assert (lat.mirror_x, lat.mirror_y) == ((True, True) if principal is None else (False, False))
    for n in (7, 24):
        t = Fraction(n, 25)
        grids, _ = s.grids_at(t)
        tf = tf_for(s.track.field_at(t))
        for layout, g in zip((FULL, bottom), grids, strict=True):
            exact = build_grid(tf, layout)
            assert (g.valid is None) == (exact.valid is None)
            ok = np.ones(g.shape, bool) if exact.valid is None else exact.valid
            if g.valid is not None:
                assert np.array_equal(g.valid, exact.valid)
            d = np.hypot(g.map_x - exact.map_x.astype(np.float64), g.map_y - exact.map_y)
            assert d[ok].max() <= TOLERANCE_PX


def test_hermite_nodes_are_few_and_their_bound_holds() -> None:
    # Cubic Hermite interpolation in λ (values and λ-derivatives at the nodes): the error
    # falls as spacing⁴, so a full 0 → 1 sweep at 120° needs a handful of nodes (linear
    # blending needed 21 with corners framing, 57 with fit, at 1280x720).
    for framing, most in ((Framing.CORNERS, 5), (Framing.FIT, 10)):
        s = GridSchedule(track_of(RAMP), _transform_for(framing), (FULL,))
        assert 2 <= len(s.nodes) <= most
        assert s.nodes[0] == 0.0 and s.nodes[-1] == 1.0
        for a, b in itertools.pairwise(s.nodes):
            assert s.blend_error(a, b) <= 0.95 * TOLERANCE_PX
    # Halving an interval divides the bound by about 16 (fourth order), not 4 (linear).
    s = GridSchedule(track_of(RAMP), _transform_for(Framing.CORNERS), (FULL,))
    e1, e2 = s.blend_error(0.0, 0.5), s.blend_error(0.0, 0.25)
    assert e1 / e2 > 8.0


@pytest.mark.parametrize(("framing", "hfov"), [(Framing.CORNERS, 120.0), (Framing.FIT, 120.0),
                                              (Framing.FIT, 150.0), (Framing.HFOV, 150.0)])
def test_interpolated_zoom_matches_the_exact_transform(framing: Framing, hfov: float) -> None:
    # Blended frames take k² = (zoom/R)² (the mask beyond ρ = 1) from a cubic Hermite table
    # at the nodes instead of an exact transform (a boundary search under fit framing):
    # within 1e-9 relative of the exact value at λ between the nodes (not the check
    # points), or computed exactly; corners framing has k² = 1/R² at every λ, bit for bit.
    tf_for = _transform_for(framing, hfov)
    s = GridSchedule(track_of(RAMP), tf_for, (FULL,), prefetch=False)
    nodes = s._blend
    assert nodes is not None
    for lam in np.linspace(0.0, 1.0, 41)[1:-1] + 0.003:
        i = nodes.interval(float(lam))
        tf = tf_for(LambdaField.constant(float(lam)))
        want = (tf.zoom / tf.R) ** 2
        got = nodes.k2_frame(float(lam), i)
        if framing is Framing.CORNERS:
            assert got == want
        else:
            assert abs(got - want) <= 1e-9 * want
    if framing is not Framing.CORNERS:
        assert nodes.k2_const is None  # the zoom does change with λ here


def test_prefetching_gives_the_same_grids_as_computing_on_demand() -> None:
    # Irregular frame times: the worker's guess (same spacing as the last two frames) is
    # right for some frames and wrong for others; the grids must not depend on it.
    times = [Fraction(n, 25) for n in (0, 1, 2, 3, 5, 6, 7, 11, 12, 13, 30, 31, 49, 50)]
    runs = []
    for prefetch in (True, False):
        s = GridSchedule(track_of(RAMP), _transform_for(Framing.FIT), (FULL, CHROMA),
                         prefetch=prefetch)
        runs.append([s.grids_at(t) for t in times])
        counts = (s.grids_blended, s.mode)
        s.close()
        runs[-1].append(counts)  # type: ignore[arg-type]
    (*a, ca), (*b, cb) = runs
    assert ca == cb
    for (ga, cha), (gb, chb) in zip(a, b, strict=True):
        assert cha == chb
        for x, y in zip(ga, gb, strict=True):
            assert np.array_equal(x.map_x, y.map_x) and np.array_equal(x.map_y, y.map_y)
            assert (x.valid is None) == (y.valid is None)
            if x.valid is not None:
                assert np.array_equal(x.valid, y.valid)


def test_prepared_grids_follow_their_grids_and_are_made_once_each() -> None:
    # The pipeline's prepare (fixed-point maps) runs on the worker for frames computed
    # ahead; whichever thread made it, each frame gets prepare() of its very grids, once.
    calls: list[tuple] = []

    def prepare(grids: tuple) -> tuple:
        calls.append(grids)
        return ("prepared", grids)

    s = GridSchedule(track_of(RAMP), _transform_for(Framing.FIT), (FULL, CHROMA))
    s.prepare = prepare
    seen = []
    for n in (0, 1, 2, 3, 3, 5, 6, 7):
        grids, prepared, changed = s.frame_at(Fraction(n, 25))
        assert prepared == ("prepared", grids)
        if changed:
            seen.append(grids)
    s.close()
    assert len(seen) == 7  # frame 3 twice: the same grids, not prepared again
    assert all(any(c is g for c in calls) for g in seen)


def test_warper_takes_prepared_and_fixed_point_grids_like_float_grids() -> None:
    # The keyframe worker hands the warper grids it prepared (fixed-point maps and fill
    # masks): the frames must equal those of set_grids with the float grids; grids
    # prepared by another warper (other settings) are refused.
    import av

    from zbvideo.errors import InvalidArgumentError
    from zbvideo.io.frames import FrameWarper, frame_format
    from zbvideo.warp import Interp, to_fixed

    fmt = frame_format("yuv420p")
    tf = _transform_for(Framing.FIT)(LambdaField.constant(0.3))
    src = av.VideoFrame(*SIZE, "yuv420p")
    rng = np.random.default_rng(3)
    for plane in src.planes:
        plane.update(rng.integers(0, 256, plane.buffer_size, dtype=np.uint8).tobytes())
    sizes = SIZE, (tf.width, tf.height)
    w = FrameWarper(fmt, *sizes, Interp.LINEAR)
    grids = {key: build_grid(tf, lay) for key, lay in w.layouts.items()}
    w.set_grids(grids)
    assert any(g.valid is not None for g in grids.values())  # fit framing: fill masks too
    want = [bytes(p) for p in w.warp(src).planes]
    other = FrameWarper(fmt, *sizes, Interp.LINEAR, grids=grids)
    prepared = w.prepare_grids(grids)
    with pytest.raises(InvalidArgumentError, match="another warper"):
        other.set_grids(prepared)
    w.set_grids(prepared)
    assert [bytes(p) for p in w.warp(src).planes] == want
    other.set_grids({k: to_fixed(g) for k, g in grids.items()})  # ready-made fixed point
    assert [bytes(p) for p in other.warp(src).planes] == want
    nearest = FrameWarper(fmt, *sizes, Interp.NEAREST)
    with pytest.raises(InvalidArgumentError, match="interpolating"):
        nearest.set_grids({k: to_fixed(g) for k, g in grids.items()})


def test_held_stretches_reuse_the_grids() -> None:
    track = track_of("[[key]]\ntime = 0\nlambda = 0.2\n[[key]]\ntime = 1\nlambda = 0.2\n"
                     "[[key]]\ntime = 2\nlambda = 0.6\n")
    s = GridSchedule(track, _transform_for(Framing.CORNERS), (FULL,))
    g0, _ = s.grids_at(0)
    built = s.grids_built
    for n in range(1, 26):
        g, changed = s.grids_at(Fraction(n, 25))
        assert g is g0 and not changed
    g, changed = s.grids_at(Fraction(27, 25))
    assert changed and g is not g0 and s.grids_blended == 1 and s.grids_built > built


def test_per_direction_keyframes_read_one_table() -> None:
    # λ per direction over time: every frame, key frames and holds included, comes from
    # the S(ρ, λ) table (zbvideo.maps.table) within the tolerance of its exact grid;
    # no exact grid is solved, and a held field reuses its grids.
    track = track_of("[[key]]\ntime = 0\nlambda = 0\ndirections = { 0 = 0.0, 180 = 1.0 }\n"
                     "[[key]]\ntime = 1\nlambda = 0.5\n")
    tf_for = _transform_for(Framing.FIT)
    s = GridSchedule(track, tf_for, (FULL, PlaneLayout.chroma(2, 2, "left")))
    assert s.mode == "table"
    for n in (0, 5, 12, 24, 25, 40):
        t = Fraction(n, 25)
        grids, _ = s.grids_at(t)
        tf = tf_for(track.field_at(t))
        for g, lay in zip(grids, s.layouts, strict=True):
            assert grid_distance(g, build_grid(tf, lay)) <= TOLERANCE_PX
    held, changed = s.grids_at(Fraction(41, 25))
    assert not changed and held is grids  # after the last key λ holds: same grids
    assert s.grids_tabulated == 5 and s.grids_built == 0 and s.describe()["mode"] == "table"


def test_per_direction_keyframes_with_lenses() -> None:
    # A radial lens (the shipped GoPro profile, Kannala-Brandt) keeps the table: the
    # source's offset is rd(θ(ρ, λ)) along the sample's ray. A lens with tangential terms
    # does not map rays radially: an exact grid per frame.
    from zbvideo.geometry.lens import Calibration, Lens
    from zbvideo.io.calibration import load_calibration
    from zbvideo.presets import shipped_dir

    track = track_of("[[key]]\ntime = 0\nlambda = 0\ndirections = { 0 = 0.0, 180 = 1.0 }\n"
                     "[[key]]\ntime = 1\nlambda = 0.5\n")
    gopro = load_calibration(shipped_dir() / "lenses" / "GoPro_HERO9_Black_Wide_16by9.json")
    tangential = Lens("radtan", 64, 36, 40.0, 40.0, 31.5, 17.5,
                      (-0.1, 0.01, 0.002, -0.001))
    for lens, mode in ((gopro, "table"), (Calibration(tangential), "exact")):
        corr = Correction(lens=lens)
        s = GridSchedule.for_correction(corr, track, 64, 36)
        assert s.mode == mode
        for n in (0, 12, 25):
            t = Fraction(n, 25)
            (g,), _ = s.grids_at(t)
            exact = build_grid(replace(corr, lam=track.field_at(t)).transform(64, 36))
            if mode == "exact":
                assert np.array_equal(g.map_x, exact.map_x)
                assert np.array_equal(g.map_y, exact.map_y)
            else:
                assert grid_distance(g, exact) <= TOLERANCE_PX


# -- end to end ----------------------------------------------------------------------------------
def test_keyframed_clip_ends_equal_the_static_corrections(tmp_path: Path, run_cli) -> None:
    clip = tmp_path / "in.mkv"
    make_clip(clip, codec="ffv1", size=(96, 64), n_frames=50, rate=25, start_pts=7)
    kf = tmp_path / "ramp.toml"
    kf.write_text(RAMP)
    geo = ["--hfov", "120", "--codec", "ffv1", "--quiet"]
    r = run_cli("correct", clip, "-o", tmp_path / "k.mkv", "--keyframes", kf, *geo, "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["frames"] == 50 and summary["keyframes"]["mode"] == "blend"
    assert summary["grids_built"] == summary["keyframes"]["grids_built"] > 2
    for lam in ("0", "1"):
        r = run_cli("correct", clip, "-o", tmp_path / f"s{lam}.mkv", "--lambda", lam, *geo)
        assert r.returncode == 0, r.stderr
    k = frame_checksums(tmp_path / "k.mkv").md5s()
    s0 = frame_checksums(tmp_path / "s0.mkv").md5s()
    s1 = frame_checksums(tmp_path / "s1.mkv").md5s()
    assert k[0] == s0[0] and k[-1] == s1[-1]
    assert k[25] not in (s0[25], s1[25])


def test_bad_keyframe_file_exits_2_with_one_line_and_writes_nothing(tmp_path: Path,
                                                                     run_cli) -> None:
    clip = tmp_path / "in.mkv"
    make_clip(clip, codec="ffv1", size=(32, 24), n_frames=2)
    kf = tmp_path / "bad.toml"
    kf.write_text("[[key]]\ntime = 0\nlambada = 0.5\n")
    out = tmp_path / "out.mkv"
    r = run_cli("correct", clip, "-o", out, "--hfov", "100", "--keyframes", kf)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "bad.toml: [[key]] #1: unknown key 'lambada'; did you mean 'lambda'?" in r.stderr
    assert sorted(tmp_path.iterdir()) == sorted([clip, kf])  # no output, no temporary file


def test_blending_also_serves_a_radial_lens() -> None:
    from zbvideo.io.calibration import load_calibration
    from zbvideo.presets import shipped_dir

    lens = load_calibration(shipped_dir() / "lenses" / "GoPro_HERO9_Black_Wide_16by9.json")
    corr = Correction(lens=lens)
    track = track_of(RAMP)
    s = GridSchedule.for_correction(corr, track, *SIZE)
    assert s.mode == "blend"
    for n in (3, 17, 31):
        t = Fraction(n, 25)
        (g,), _ = s.grids_at(t)
        exact = build_grid(replace(corr, lam=track.field_at(t)).transform(*SIZE))
        assert grid_distance(g, exact) <= TOLERANCE_PX


def test_a_static_schedule_releases_its_float_grids_once_prepared() -> None:
    # The pipeline's warper keeps only the prepared form (fixed-point maps); the schedule
    # then lets go of the float32 grids, so their memory can be freed.
    import gc
    import weakref

    s = GridSchedule(LambdaField.constant(0.3), _transform_for(Framing.CORNERS), (FULL, CHROMA))
    assert not s.release_grids()  # nothing prepared yet
    s.prepare = lambda grids: ("maps", grids[0].shape)
    grids, prepared, changed = s.frame_at(Fraction(0))
    assert grids is not None and changed and prepared == ("maps", grids[0].shape)
    ref = weakref.ref(grids[0].map_x)
    del grids
    assert s.release_grids()
    gc.collect()
    assert ref() is None  # nothing else held the float maps
    again, prepared2, changed2 = s.frame_at(Fraction(3, 25))
    assert again is None and prepared2 == prepared and not changed2
    assert s.describe()["grids_built"] == 2  # luma and chroma, built once, not again
    # Schedules whose grids change over time keep them.
    moving = GridSchedule(track_of(RAMP), _transform_for(Framing.FIT), (FULL, CHROMA))
    moving.prepare = lambda grids: "maps"
    moving.frame_at(Fraction(0))
    assert not moving.release_grids()
    moving.close()

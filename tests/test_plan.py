"""``zbvideo plan`` and ``--lambda auto`` (issue 15) on scenes of known content.

Scenes come from :mod:`zbvideo.synth`: a floor and a ceiling striped with straight lines
that cross the top and bottom margins of the picture, and spheres at its left and right.
The errors after correction are measured on the exact geometry of the rendered scene,
mapped by the correction's own forward map (:meth:`ViewTransform.forward`): a sphere's
outline (its tangent cone) and each stripe's straight image in the rectilinear picture.
"""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest

from zbvideo.geometry.camera import Camera, CameraSpec
from zbvideo.geometry.distortion import direct_view_error, plane_map
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.plan import plan_clip, plan_image
from zbvideo.plan.score import Problem, _field_values
from zbvideo.settings import Correction
from zbvideo.synth import Plank, Scene, Sphere, Wall

W, H = 960, 540

#: (hfov, sphere directions (azimuth, elevation), ceiling stripes z, floor stripes z)
LAYOUTS = [
    (130.0, ((-48.0, 0.0), (50.0, 2.0)), (1.2, 1.6, 2.2), (1.3, 1.8, 2.6)),
    (120.0, ((-45.0, -3.0), (44.0, 0.0)), (1.1, 1.5, 2.0), (1.2, 1.7)),
    (140.0, ((-52.0, 2.0), (55.0, -2.0)), (1.3, 1.9, 2.8), (1.4, 2.0, 3.0)),
]


def _scene(layout: tuple) -> Scene:
    _, dirs, top, bottom = layout
    cols = ((0.9, 0.15, 0.15), (0.15, 0.3, 0.9))
    spheres = tuple(Sphere.at_direction(az, el, 3.0, 0.35, cols[i]) for i, (az, el) in
                    enumerate(dirs))
    return Scene(spheres, wall=None, planks=(Plank(1.0, top), Plank(-1.0, bottom)))


def _outline(sphere: Sphere, cam: Camera, n: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Rectilinear pixels of the sphere's silhouette (its tangent cone), exactly."""
    c = np.asarray(sphere.centre)
    d = np.linalg.norm(c)
    axis = c / d
    alpha = math.asin(sphere.radius / d)
    e1 = np.cross(axis, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)[:, None]
    rays = math.cos(alpha) * axis + math.sin(alpha) * (np.cos(t) * e1 + np.sin(t) * e2)
    return cam.cx + cam.fx * rays[:, 0] / rays[:, 2], cam.cy - cam.fy * rays[:, 1] / rays[:, 2]


def _aspect(x: np.ndarray, y: np.ndarray) -> float:
    """Largest over smallest caliper width of a closed outline."""
    a = np.radians(np.arange(0.0, 180.0, 0.25))[:, None]
    proj = x[None] * np.cos(a) + y[None] * np.sin(a)
    w = proj.max(axis=1) - proj.min(axis=1)
    return float(w.max() / w.min())


def _stripes(layout: tuple, cam: Camera) -> list[tuple[np.ndarray, np.ndarray]]:
    _, _, top, bottom = layout
    u = np.linspace(0.0, W - 1.0, 400)
    out = []
    for h, zs in ((1.0, top), (-1.0, bottom)):
        for z in zs:
            v = cam.cy - cam.fy * h / z
            if 0 <= v <= H - 1:
                out.append((u, np.full_like(u, v)))
    return out


def _errors(layout: tuple, lam: LambdaField) -> tuple[float, float]:
    """Worst sphere aspect and largest stripe deviation from its chord (output px)."""
    cam = Camera.from_hfov(W, H, layout[0])
    tf = ViewTransform(cam, lam)
    sc = _scene(layout)
    aspect = max((_aspect(*tf.forward(*_outline(s, cam))) for s in sc.spheres), default=1.0)
    dev = 0.0
    for u, v in _stripes(layout, cam):
        i, j = tf.forward(u, v)
        d = np.array([i[-1] - i[0], j[-1] - j[0]])
        dist = np.abs((i - i[0]) * d[1] - (j - j[0]) * d[0]) / np.hypot(*d)
        dev = max(dev, float(dist.max()))
    return aspect, dev


def _combined(layout: tuple, lam: LambdaField) -> float:
    """Sphere aspect − 1 over its λ = 1 value plus line bend over its λ = 0 value (a scene
    without spheres or without lines has 0 for that term)."""
    a, d = _errors(layout, lam)
    a1, _ = _errors(layout, LambdaField.constant(1.0))
    _, d0 = _errors(layout, LambdaField.constant(0.0))
    return ((a - 1.0) / (a1 - 1.0) if a1 > 1.0 else 0.0) + (d / d0 if d0 > 0 else 0.0)


@pytest.fixture(scope="module")
def plans() -> list:
    out = []
    for lay in LAYOUTS:
        img = _scene(lay).render(W, H, lay[0], ss=2).image[:, :, ::-1]
        out.append(plan_image(img, Correction(camera=CameraSpec(hfov=lay[0]))))
    return out


def test_plan_lines_at_top_bottom_objects_left_right(plans: list) -> None:
    """λ higher up and down (lines) than left and right (spheres), within the smoothness
    bound: the full-size map kinks less than the two-key field ``0:0,180:1``'s and does not
    fold; the corrected spheres are rounder and the lines straighter than at the best
    constant λ's compromise (λ = 0.5)."""
    from zbvideo.maps.smoothness import field_check

    for lay, res in zip(LAYOUTS, plans, strict=True):
        f = res.static_field
        assert f is not None and not f.is_constant
        at = {a: float(f(math.radians(a))) for a in (0, 90, 180, 270)}
        assert min(at[90], at[270]) >= max(at[0], at[180]) + 0.2, at
        ratio, fold = field_check(ViewTransform(Camera.from_hfov(W, H, lay[0]), f), width=W)
        assert ratio < 1.0 and not fold, ratio
        aspect, dev = _errors(lay, f)
        aspect_half, dev_half = _errors(lay, LambdaField.constant(0.5))
        assert aspect < aspect_half and dev < dev_half
        kinds = [o.kind for fr in res.evidence.frames for o in fr.objects]
        assert kinds.count("blob") == 2
        assert len(res.evidence.frames[0].segments) >= 4


def test_plan_beats_every_global_lambda(plans: list) -> None:
    """Every constant λ of a sweep scores about 1 or more; the plan, within the smoothness
    bound, at least 0.2 less (measured: 0.59-0.62 against 0.90-0.93)."""
    for lay, res in zip(LAYOUTS, plans, strict=True):
        planned = _combined(lay, res.static_field)
        sweep = [_combined(lay, LambdaField.constant(v)) for v in np.linspace(0, 1, 11)]
        # "About 1": the two normalised errors trade almost linearly under one global λ
        # (measured minimum over these layouts: 0.90 at λ = 0.5).
        assert min(sweep) >= 0.85, sweep
        assert planned <= min(sweep) - 0.2


@pytest.mark.xfail(strict=True, reason="issue 20's combined error <= 0.6 is not reached on "
                   "these layouts within the smoothness bound: objects left and right, lines "
                   "up and down need λ's second harmonic, and within the bound the best such "
                   "field found by a search over 8 keys scores 0.52-0.60; the plan 0.59, "
                   "0.59 and 0.62 (140°)")
def test_plan_combined_error_at_most_0_6_with_a_second_harmonic(plans: list) -> None:
    assert all(_combined(lay, res.static_field) <= 0.6
               for lay, res in zip(LAYOUTS, plans, strict=True))


def test_plan_evidence_is_plain_json(plans: list) -> None:
    doc = plans[0].evidence.to_json()
    assert json.loads(json.dumps(doc)) == doc
    seg = doc["frames"][0]["segments"][0]
    assert len(seg["points"]) == 2 and all(0 <= p[0] <= W for p in seg["points"])
    obj = doc["frames"][0]["objects"][0]
    assert {"kind", "centre", "radius", "phi_deg", "plane"} <= set(obj)


def test_keyframe_text_round_trips(plans: list, tmp_path: Path) -> None:
    """The written file is what --keyframes reads, with a reason per key."""
    from zbvideo.keyframes import Keyframes

    res = plans[0]
    p = tmp_path / "k.toml"
    p.write_text(res.toml())
    kf = Keyframes.load(p)
    assert "round object" in res.toml() and "long line" in res.toml()
    f = kf.track().field_at(0)
    for a in (0.0, 90.0, 200.0):
        assert f(math.radians(a)) == pytest.approx(res.static_field(math.radians(a)), abs=1e-3)


def test_scene_without_evidence_is_constant() -> None:
    img = np.full((270, 480, 3), 128, np.uint8)
    res = plan_image(img, Correction(camera=CameraSpec(hfov=120)))
    assert res.static_field is not None and res.static_field.is_constant
    assert len(res.keyframes.keys) == 1


def test_full_map_measures() -> None:
    """The fast forms equal the general ones: D by finite differences of the plane map,
    and the line map of the correction itself."""
    f = LambdaField((0, 60, 120, 200, 300), (0.0, 1.0, 0.3, 0.8, 0.1))
    d = np.linspace(0, 359.9, 500)
    assert np.allclose(_field_values(f, d)[0], f(np.radians(d)), atol=1e-12)
    obj = np.array([[0.9, -0.3, 0.0], [-1.2, 0.5, 0.0], [0.2, 0.1, 0.0]])
    P = Problem(2.0, np.zeros((0, 2, 2)), np.zeros(0), obj, np.ones(3), 0.5, 0.0)
    P._set(P._pts, obj)
    ref = direct_view_error(plane_map(f, 2.0), obj[:, 0], obj[:, 1])
    assert np.allclose(P.object_aspect(f) ** 2 - 1.0, ref, rtol=1e-7)
    # A segment crossing directions of different λ: deviation from the correction's map.
    cam = Camera.from_hfov(W, H, 130)
    seg = np.array([[[-1.8, -0.6], [1.8, -0.6]]])
    P2 = Problem(cam.corner_radius(), seg, np.ones(1), np.zeros((0, 3)), np.zeros(0), 0.5, 0)
    tf = ViewTransform(cam, f)
    s = np.linspace(0, 1, 24)
    x = -1.8 + 3.6 * s
    i, j = tf.forward(cam.cx + cam.fx * x, cam.cy + cam.fy * np.full_like(x, -0.6))
    dvec = np.array([i[-1] - i[0], j[-1] - j[0]])
    dev_px = np.max(np.abs((i - i[0]) * dvec[1] - (j - j[0]) * dvec[0])) / np.hypot(*dvec)
    scale = cam.fx * cam.corner_radius()  # ρ = 1 is R focal lengths from the centre
    assert P2.line_deviation(f)[0] * scale == pytest.approx(dev_px, rel=1e-9)


# -- video ----------------------------------------------------------------------------------
def _write(path: Path, frames: list[np.ndarray], fps: int = 10) -> Path:
    from media import write_frames

    return write_frames(path, frames, fps)


def test_cut_between_two_layouts(tmp_path: Path) -> None:
    """Keys switch within one frame of the cut; within each shot λ is held."""
    lay_a = LAYOUTS[0]
    a = _scene(lay_a).render(480, 270, 130, ss=1).image
    sb = Scene((Sphere.at_direction(-10, 20, 3, 0.4, (0.9, 0.8, 0.1)),), wall=None,
               sky=(0.2, 0.25, 0.3))
    b = sb.render(480, 270, 130, ss=1).image
    clip = _write(tmp_path / "cut.mkv", [a] * 12 + [b] * 8)
    res = plan_clip(clip, Correction(camera=CameraSpec(hfov=130)))
    assert res.evidence.cuts == [12]
    track = res.keyframes.track()
    dt = Fraction(1, 10)
    before = track.values_at(11 * dt)
    after = track.values_at(12 * dt)
    assert not np.allclose(before, after)
    for k in range(11):  # held within shot 1
        assert np.array_equal(track.values_at(k * dt), track.values_at((k + 1) * dt))
    for k in range(12, 19):
        assert np.array_equal(track.values_at(k * dt), track.values_at((k + 1) * dt))


def test_correct_lambda_auto_static_grids(tmp_path: Path, run_cli) -> None:
    """No evidence: one constant λ, so the correction builds one luma and one chroma grid."""
    img = np.full((128, 192, 3), 100, np.uint8)
    clip = _write(tmp_path / "flat.mkv", [img] * 4)
    r = run_cli("correct", str(clip), "-o", str(tmp_path / "out.mkv"), "--hfov", "120",
                "--lambda", "auto", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["grids_built"] == 2
    assert "keyframes" not in summary


def test_plan_cli_and_bad_input(tmp_path: Path, run_cli) -> None:
    img = np.full((64, 96, 3), 90, np.uint8)
    clip = _write(tmp_path / "c.mkv", [img] * 3)
    out = tmp_path / "k.toml"
    report = tmp_path / "r.png"
    r = run_cli("plan", str(clip), "-o", str(out), "--hfov", "120", "--json",
                "--report", str(report))
    assert r.returncode == 0, r.stderr
    assert out.exists() and json.loads(r.stdout)["static"] is True
    assert report.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run_cli("correct", str(clip), "-o", str(tmp_path / "k.mkv"), "--hfov", "120",
                "--keyframes", str(out))
    assert r.returncode == 0, r.stderr  # the written file is what --keyframes reads
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all" * 10)
    for args in (("plan", str(bad), "-o", str(tmp_path / "x.toml"), "--hfov", "120"),
                 ("correct", str(clip), "-o", str(tmp_path / "o.mkv"), "--hfov", "120",
                  "--lambda", "auto", "--lambda-at", "0:0,180:1")):
        r = run_cli(*args)
        assert r.returncode == 2
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "x.toml").exists()


def test_face_detector_fires_on_a_real_face() -> None:
    """The Haar cascades find the face of scikit-image's astronaut (a real photograph)
    in a 640×360 analysis picture, where it is about 75 px wide."""
    import cv2
    from skimage import data

    from zbvideo.plan.detect import faces

    photo = cv2.resize(cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2GRAY), (400, 400),
                       interpolation=cv2.INTER_AREA)
    gray = np.full((360, 640), 128, np.uint8)
    gray[:, 120:520] = photo[:360]
    found = faces(gray)
    assert len(found) == 1
    x, y, w, h = found[0].box
    # Her face: at (177..272, 66..161) of the 512 px photograph, scaled by 400/512.
    assert 120 + 138 < x + w / 2 < 120 + 212 and 52 < y + h / 2 < 126


def test_grid_cost_equals_field_cost() -> None:
    """The fixed-key fast path scores exactly what the general field path scores."""
    rng = np.random.default_rng(3)
    seg = rng.uniform(-1.5, 1.5, (6, 2, 2))
    obj = np.column_stack([rng.uniform(-1.2, 1.2, (4, 2)), np.full(4, 0.05)])
    P = Problem(2.0, seg, np.ones(6), obj, np.ones(4), 0.5, 0.3)
    from zbvideo.plan.score import KEY_STEP_DEG

    grid = tuple(np.arange(0.0, 360.0, KEY_STEP_DEG))
    for _ in range(5):
        vals = np.round(rng.uniform(0, 1, len(grid)), 2)
        assert P._grid_cost(vals) == pytest.approx(P.cost(LambdaField(grid, tuple(vals))),
                                                   rel=1e-12)


def test_batch_job_and_preset_accept_lambda_auto(tmp_path: Path, run_cli) -> None:
    """``lambda = "auto"`` in a batch job and in a preset: planned per input, then corrected."""
    from zbvideo.presets import check_settings

    assert check_settings({"lambda": "auto"}, "job")["lambda"] == "auto"
    img = _scene(LAYOUTS[0]).render(320, 180, 130, ss=1).image
    _write(tmp_path / "a.mkv", [img] * 3)
    (tmp_path / "jobs.toml").write_text(
        'output_dir = "out"\n[[job]]\ninput = "a.mkv"\nhfov = 130\nlambda = "auto"\n')
    r = run_cli("batch", "jobs.toml", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "a.mkv").exists()
    preset = tmp_path / "p.toml"
    preset.write_text('schema_version = 1\n[camera]\nhfov = 130\n[correction]\nlambda = "auto"\n')
    r = run_cli("correct", str(tmp_path / "a.mkv"), "-o", str(tmp_path / "b.mkv"),
                "--preset", str(preset), "--json")
    assert r.returncode == 0, r.stderr
    lam = json.loads(r.stdout)["correction"]["lambda"]
    assert ":" in lam  # a per-direction field, planned from the scene
    (tmp_path / "bad.toml").write_text(
        'output_dir = "out2"\n[[job]]\ninput = "a.mkv"\nhfov = 130\nlambda = "auto"\n'
        'lambda_at = "0:0,180:1"\n')
    r = run_cli("batch", "bad.toml", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def lens_picture() -> tuple[np.ndarray, Correction]:
    """The first layout seen through the GoPro HERO9 Wide lens (640×360): rendered
    rectilinear, then mapped through the lens (the inverse of the rectilinear remap the
    plan makes); and the correction with that lens."""
    import cv2

    from zbvideo.io.calibration import load_calibration
    from zbvideo.plan.views import make_views

    cal = load_calibration(Path(__file__).parent / "fixtures" / "lenses"
                           / "GoPro_HERO9_Black_Wide_16by9.json")
    lens = cal.lens_for(640, 360)
    corr = Correction(lens=cal)
    plane = make_views(corr, 640, 360, 640, 360).plane
    hfov = 2 * math.degrees(math.atan(plane.cam.width / 2 / plane.cam.fx))
    rect = _scene(LAYOUTS[0]).render(640, 360, min(hfov, 170.0), ss=1).image[:, :, ::-1]
    u = np.arange(640.0)[None, :].repeat(360, 0)
    v = np.arange(360.0)[:, None].repeat(640, 1)
    theta, c, s = lens.unproject(u, v)
    r = np.tan(theta)
    mx = (plane.cam.cx + plane.cam.fx * r * c).astype(np.float32)
    my = (plane.cam.cy + plane.cam.fy * r * s).astype(np.float32)
    return cv2.remap(np.ascontiguousarray(rect), mx, my, cv2.INTER_LINEAR), corr


def test_plan_through_a_lens() -> None:
    """With a lens the frames are analysed in the rectilinear picture; evidence points are
    given in the lens's own (source) pixels."""
    img, corr = lens_picture()
    res = plan_image(img, corr)
    ev = res.evidence.frames[0]
    assert len(ev.segments) >= 4 and len(ev.objects) >= 1
    assert all(len(sg.points) == 9 for sg in ev.segments)
    f = res.static_field
    assert f is not None and float(f(math.radians(90))) > float(f(0.0))


def test_content_change_within_a_shot_ramps_slowly(tmp_path: Path) -> None:
    """A dissolve from one layout to another (no cut): λ changes at most 0.5 per second and
    monotonically in every direction (never oscillates)."""
    a = _scene(LAYOUTS[0]).render(480, 270, 130, ss=1).image.astype(np.float64)
    # B: the spheres up and down, straight vertical lines at the left and right.
    sb = Scene((Sphere.at_direction(-5, 22, 2.5, 0.3, (0.9, 0.8, 0.1)),
                Sphere.at_direction(6, -22, 2.5, 0.3, (0.1, 0.7, 0.2))),
               wall=Wall(z=4.0, spacing=3.0, line_width=0.08, horizontal=False, checker=False))
    b = sb.render(480, 270, 130, ss=1).image.astype(np.float64)
    frames = []
    for i in range(80):  # 10 fps: 3.5 s of A, a 1 s dissolve, 3.5 s of B
        w = min(1.0, max(0.0, (i - 35) / 10))
        frames.append(np.round((1 - w) * a + w * b).astype(np.uint8))
    clip = _write(tmp_path / "dissolve.mkv", frames)
    res = plan_clip(clip, Correction(camera=CameraSpec(hfov=130)))
    assert res.evidence.cuts == []
    assert [s.starts_at for s in res.evidence.shots] == ["start", "content"]
    track = res.keyframes.track()
    t = np.linspace(0, 7.9, 791)
    vals = np.array([track.values_at(float(x)) for x in t])
    rate = np.abs(np.diff(vals, axis=0)).max() / (t[1] - t[0])
    assert rate <= 0.5 + 1e-6
    d = np.diff(vals, axis=0)
    assert np.all((d >= -1e-12).all(axis=0) | (d <= 1e-12).all(axis=0))  # monotone
    assert not np.allclose(vals[0], vals[-1])


def test_still_auto_with_mu_and_empty_clip(tmp_path: Path, run_cli) -> None:
    """A still with ``--lambda auto --mu``: the planned field is applied; a clip with no
    frame to analyse (shorter than one sample) is refused in one line, exit 2."""
    import cv2

    img = _scene(LAYOUTS[0]).render(480, 270, 130, ss=1).image[:, :, ::-1]
    src = tmp_path / "s.png"
    cv2.imwrite(str(src), img)
    r = run_cli("correct", str(src), "-o", str(tmp_path / "o.png"), "--hfov", "130",
                "--lambda", "auto", "--mu", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    assert ":" in json.loads(r.stdout)["lambda"]  # a still's summary: λ at the top level
    empty = tmp_path / "empty.mkv"  # a header and a video stream, no frame at all
    c = av.open(str(empty), "w")
    st = c.add_stream("ffv1", rate=10)
    st.width, st.height, st.pix_fmt = 64, 48, "yuv420p"
    c.start_encoding()
    c.close()
    assert empty.stat().st_size > 0
    out = tmp_path / "k.toml"
    r = run_cli("plan", str(empty), "-o", str(out), "--hfov", "120")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert str(empty) in r.stderr
    assert not out.exists()


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4),
       st.lists(st.floats(-1.2, 1.2), min_size=2, max_size=2),
       st.floats(0.5, 3.0))
def test_perspective_keeps_lines_stereographic_keeps_shapes(seg: list, obj: list,
                                                            R: float) -> None:
    """λ = 1 maps every segment straight; λ = 0 (conformal) leaves every object's aspect 1."""
    s = np.array(seg).reshape(1, 2, 2)
    o = np.array([[*obj, 0.0]])
    P = Problem(R, s, np.ones(1), o, np.ones(1), 0.5, 0.0)
    P._set(np.linspace(s[:, :1], s[:, 1:], 24, axis=2).reshape(1, 24, 2), o)
    assert P.line_deviation(LambdaField.constant(1.0))[0] <= 1e-12 * (1 + np.abs(s).max())
    assert P.object_aspect(LambdaField.constant(0.0))[0] == pytest.approx(1.0, abs=1e-9)


def test_plank_stripes_are_straight_rows() -> None:
    """A plank's stripe at depth z is drawn as the image row v = cy - f·height/z
    (the rectilinear projection of the line y = height, z = z), across the whole width."""
    sc = Scene((), wall=None, planks=(Plank(1.0, (2.0,), line_width=0.1),))
    img = sc.render(320, 180, 120, ss=1).image.astype(int).sum(axis=2)
    cam = Camera.from_hfov(320, 180, 120)
    v = cam.cy - cam.fy * 1.0 / 2.0
    dark = img < 150
    rows = np.flatnonzero(dark.all(axis=1))
    assert rows.size >= 1 and np.all(np.abs(rows - v) <= 1.5)
    assert not dark[int(cam.cy) + 5:].any()  # below the horizon: sky, no stripe


def test_face_in_a_wide_scene_keeps_its_shape() -> None:
    """A real face (scikit-image's astronaut) at the left margin of the striped room, as a
    wide perspective picture shows it: stretched. It is pasted, undistorted, into the
    stereographic picture (where a small object keeps its shape) and that picture mapped
    back to perspective; the plan finds it on its stereographic view and keeps λ lower in
    its direction than up and down."""
    import cv2
    from skimage import data

    from zbvideo.plan.views import make_views

    lay = LAYOUTS[0]
    img = _scene((lay[0], ((50.0, 2.0),), lay[2], lay[3])).render(W, H, lay[0], ss=1).image
    corr = Correction(camera=CameraSpec(hfov=lay[0]))
    views = make_views(corr, W, H, W, H)
    stereo = views.shapes.picture(np.ascontiguousarray(img))
    face = cv2.resize(data.astronaut()[40:190, 150:300], (150, 150),
                      interpolation=cv2.INTER_AREA)
    mask = np.zeros(stereo.shape[:2], np.uint8)
    y0, x0 = 195, 150
    stereo[y0:y0 + 150, x0:x0 + 150] = face
    mask[y0:y0 + 150, x0:x0 + 150] = 255
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    sx, sy = views.shapes.from_plane(*views.lines.to_plane(u, v))
    sx, sy = sx.astype(np.float32), sy.astype(np.float32)
    back = cv2.remap(stereo, sx, sy, cv2.INTER_LINEAR)
    inside = cv2.remap(mask, sx, sy, cv2.INTER_NEAREST) > 0
    img = img.copy()
    img[inside] = back[inside]
    res = plan_image(img[:, :, ::-1], corr)
    found = [o for o in res.evidence.frames[0].objects if o.kind == "face"]
    assert len(found) == 1
    phi = found[0].phi_deg
    assert 165 < phi < 195  # left of centre, near the horizontal
    f = res.static_field
    assert f is not None
    assert float(f(math.radians(phi))) <= float(f(math.radians(90))) - 0.2


#: Scenes the planner was not tuned on: one sphere with lines (left, right), lines only,
#: spheres only.
HELD_OUT = [(125.0, ((-50.0, 0.0),), (1.2, 1.7), (1.3, 1.9)),
            (135.0, ((47.0, -2.0),), (1.1, 1.6, 2.3), (1.4, 2.1)),
            (130.0, (), (1.2, 1.6), (1.3, 1.8)),
            (130.0, ((-48.0, 0.0), (50.0, 2.0)), (), ())]


@pytest.fixture(scope="module")
def held_out_plans() -> list:
    out = []
    for lay in HELD_OUT:
        img = _scene(lay).render(W, H, lay[0], ss=2).image[:, :, ::-1]
        out.append(plan_image(img, Correction(camera=CameraSpec(hfov=lay[0]))).static_field)
    return out


def test_held_out_scenes(held_out_plans: list) -> None:
    """Held-out scenes: with lines and objects the plan beats every constant λ by at least
    0.2 (measured: 0.61 and 0.63 against 0.93 and 0.89); with one kind it is within 0.05 of
    the best constant λ (the issue's bound for such scenes)."""
    for lay, f in zip(HELD_OUT, held_out_plans, strict=True):
        planned = _combined(lay, f)
        best = min(_combined(lay, LambdaField.constant(v)) for v in np.linspace(0, 1, 11))
        if lay[1] and (lay[2] or lay[3]):
            assert planned <= best - 0.2, (lay, planned, best)
        else:
            assert planned <= best + 0.05, (lay, planned, best)


@pytest.mark.xfail(strict=True, reason="issue 20's combined error <= 0.6 is not reached on the "
                   "held-out scenes with one sphere and lines crossing the whole picture: "
                   "0.61 and 0.63 (lowering λ towards the sphere bends every line's end "
                   "there)")
def test_held_out_combined_error_at_most_0_6(held_out_plans: list) -> None:
    assert all(_combined(lay, f) <= 0.6 for lay, f in zip(HELD_OUT, held_out_plans, strict=True)
               if lay[1] and (lay[2] or lay[3]))


def test_plans_in_parallel_threads_are_identical() -> None:
    """Two plans of one picture in parallel threads find what one alone finds (the
    detectors are per thread: shared OpenCV detector objects gave different evidence)."""
    import threading

    lay = LAYOUTS[0]
    img = _scene(lay).render(640, 360, lay[0], ss=1).image[:, :, ::-1]
    corr = Correction(camera=CameraSpec(hfov=lay[0]))
    alone = plan_image(img, corr).evidence.frames
    out: list = [None] * 4

    def run(i: int) -> None:
        out[i] = plan_image(img, corr).evidence.frames

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(o == alone for o in out)

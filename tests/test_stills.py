"""Still pictures: the paper's claims on a rendered scene, and faithful file I/O.

The scene (tests/conftest.py) is rendered rectilinear at 120° horizontal field of
view: spheres are drawn as ellipses elongated away from the centre (about 1.3 at the
margins); λ = 0 (the stereographic map, conformal) must draw every sphere round; λ = 1
with corner framing is the identity; straight lines stay straight at λ = 1 and bend
at λ = 0 (the trade-off of the paper's §5).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from PIL import Image, ImageCms, ImageOps, JpegImagePlugin

from zbvideo.errors import GeometryError, InputFileError, OutputFileError
from zbvideo.geometry import Camera, Crop, Framing, LambdaField, ViewTransform
from zbvideo.geometry.camera import CameraSpec
from zbvideo.io.stills import ImageInfo, check_encodable, read_image, write_image
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction, correct_image
from zbvideo.stills import correct_still_file
from zbvideo.synth import Render, Scene, Sphere, Wall
from zbvideo.warp import Interp, remap_plane

ALL_INTERPS = list(Interp)
#: TIFF is written with tifffile when it is installed (alpha tagged, ICC kept).
try:
    import tifffile  # noqa: F401

    HAVE_TIFFFILE = True
except ImportError:
    HAVE_TIFFFILE = False
#: As in conftest.py (the rendered scene fixtures).
SCENE_SIZE = (640, 360)
SCENE_HFOV = 120.0


# -- measuring shapes -----------------------------------------------------------------------
def moment_aspect(m: np.ndarray) -> float:
    """sqrt(λ_max/λ_min) of the second moments of a weight map (exact for an elliptic disc)."""
    m = m.astype(np.float64)
    ys, xs = np.mgrid[: m.shape[0], : m.shape[1]]
    s = m.sum()
    mx, my = (m * xs).sum() / s, (m * ys).sum() / s
    c = np.cov(np.stack([xs.ravel(), ys.ravel()]), aweights=m.ravel(), bias=True)
    ev = np.linalg.eigvalsh(c)
    assert abs(mx) + abs(my) > 0
    return float(math.sqrt(ev[1] / ev[0]))


def fitted_ellipse_aspect(mask: np.ndarray) -> float:
    """Major/minor axis of cv2.fitEllipse on the outer contour of a binary mask."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=len)
    (_, _), (a, b), _ = cv2.fitEllipse(c)
    return max(a, b) / min(a, b)


def sphere_alpha(bgr: np.ndarray, colour: tuple[float, float, float],
                 wall: tuple[float, float, float]) -> np.ndarray:
    """Per-pixel coverage of a flat sphere colour over a plain wall, from colour alone.

    Anti-aliased and resampled pixels are mixes a·sphere + (1-a)·wall; projecting the
    pixel onto the segment wall→sphere in RGB gives a.
    """
    rgb = bgr[..., ::-1].astype(np.float64)
    s = np.asarray(colour) * 255
    w = np.asarray(wall) * 255
    d = s - w
    return np.clip((rgb - w) @ d / (d @ d), 0.0, 1.0)


def sphere_aspects(image_bgr: np.ndarray, scene: Scene, coverage: np.ndarray,
                   grid_of_output: object | None) -> list[tuple[float, float]]:
    """(moment aspect, fitted-ellipse aspect) of each sphere's image.

    ``coverage`` (N, H, W) locates each sphere in the input; when the picture was
    corrected, the coverage is carried through the same grid only to find where to
    look, and the shape itself is measured from the picture's colours.
    """
    assert scene.wall is not None
    out = []
    h, w = image_bgr.shape[:2]
    for n, s in enumerate(scene.spheres):
        where = coverage[n]
        if grid_of_output is not None:
            where = remap_plane(np.ascontiguousarray(where), grid_of_output, Interp.LINEAR)
        ys, xs = np.nonzero(where > 0.01)
        y0, y1 = max(0, ys.min() - 6), min(h, ys.max() + 7)
        x0, x1 = max(0, xs.min() - 6), min(w, xs.max() + 7)
        # The whole sphere must be inside the picture for its shape to be measured.
        assert y0 > 0 and x0 > 0 and y1 < h and x1 < w, f"sphere {n} touches the border"
        a = np.zeros((h, w))
        a[y0:y1, x0:x1] = sphere_alpha(image_bgr[y0:y1, x0:x1], s.colour, scene.wall.colour)
        out.append((moment_aspect(a), fitted_ellipse_aspect(a > 0.5)))
    return out


def line_residuals(image_bgr: np.ndarray, wall: Wall) -> list[tuple[float, float]]:
    """(mean row, max deviation from the best straight line) of each dark wall line.

    Each line is a connected component of dark pixels; in every column its sub-pixel
    centre is the darkness-weighted mean row; a least-squares straight line is fitted.
    """
    level = float(np.mean(wall.colour)) * 255
    dark = np.clip(level - image_bgr.astype(np.float64).mean(axis=2), 0, None)
    n, labels = cv2.connectedComponents((dark > 0.3 * dark.max()).astype(np.uint8), 8)
    h = image_bgr.shape[0]
    out = []
    for k in range(1, n):
        ys, xs = np.nonzero(labels == k)
        if xs.max() - xs.min() < 100:
            continue
        cols, centres = [], []
        for x in range(xs.min() + 2, xs.max() - 1):
            rows = ys[xs == x]
            if rows.size == 0:
                continue
            y0, y1 = rows.min() - 3, rows.max() + 4
            if y0 <= 0 or y1 >= h:
                continue
            wgt = dark[y0:y1, x]
            cols.append(x)
            centres.append(float((wgt * np.arange(y0, y1)).sum() / wgt.sum()))
        if len(cols) < 50:
            continue
        cx, cy = np.asarray(cols, float), np.asarray(centres)
        fit = np.polyfit(cx, cy, 1)
        out.append((float(cy.mean()), float(np.abs(np.polyval(fit, cx) - cy).max())))
    return out


def correct(image: np.ndarray, lam: float, **kw: object) -> tuple[np.ndarray, object]:
    """Correct a 640×360 120° picture; returns (output, grid)."""
    w, h = image.shape[1], image.shape[0]
    tf = ViewTransform(Camera.from_hfov(w, h, SCENE_HFOV), LambdaField.constant(lam),
                       **kw)  # type: ignore[arg-type]
    grid = build_grid(tf)
    return remap_plane(np.ascontiguousarray(image), grid, Interp.CUBIC), grid


# -- the paper's claims on the rendered scene -----------------------------------------------
def test_lambda_0_draws_every_sphere_round(sphere_scene: Scene, sphere_render: Render) -> None:
    assert sphere_render.coverage is not None
    before_img = np.ascontiguousarray(sphere_render.image[..., ::-1])
    before = sphere_aspects(before_img, sphere_scene, sphere_render.coverage, None)
    after_img, grid = correct(before_img, 0.0)
    after = sphere_aspects(after_img, sphere_scene, sphere_render.coverage, grid)
    off_axis = [s.off_axis_deg() for s in sphere_scene.spheres]
    for n, ((mb, fb), (ma, fa)) in enumerate(zip(before, after, strict=True)):
        # After: round within 1 %, by both measures.
        assert ma < 1.01 and fa < 1.01, (n, ma, fa)
        if off_axis[n] > 35.0:
            # Before: the marginal spheres (37°–43° off axis) are clearly elongated,
            # cosβ/sqrt(cos²θ - sin²β) ≈ 1.26–1.37.
            assert mb > 1.22 and fb > 1.22, (n, mb, fb)
    assert max(mb for mb, _ in before) > 1.3


@pytest.mark.parametrize("interp", ALL_INTERPS)
def test_lambda_1_corner_framing_is_the_identity(sphere_render: Render, interp: Interp) -> None:
    img = np.ascontiguousarray(sphere_render.image[..., ::-1])
    alpha = np.full((*img.shape[:2], 1), 200, np.uint8)
    cases = [img, img[..., 1].copy(), (img.astype(np.uint16) * 257),
             np.ascontiguousarray(np.concatenate([img, alpha], axis=2))]
    for pic in cases:
        out = correct_image(pic, hfov=SCENE_HFOV, lam=1.0, interp=interp.value)
        assert out.dtype == pic.dtype and out.shape == pic.shape
        assert np.array_equal(out, pic)


def test_lambda_1_keeps_lines_straight_lambda_0_bends_them() -> None:
    # Horizontal wall lines seen with the camera panned 20°: oblique, converging lines.
    wall = Wall(spacing=2.0, line_width=0.08, vertical=False, checker=False)
    w, h = SCENE_SIZE
    img = np.ascontiguousarray(Scene((), wall).render(w, h, SCENE_HFOV, yaw_deg=20.0,
                                                      ss=3).image[..., ::-1])
    straight_in = line_residuals(img, wall)
    assert len(straight_in) >= 7
    assert max(r for _, r in straight_in) < 0.25  # the renderer draws them straight
    # λ = 1 through a real resampling: the top-right quadrant magnified 2×.
    zoomed, _ = correct(img, 1.0, crop=Crop(w / 2, 0, w / 2, h / 2), out_size=(w, h))
    res = line_residuals(zoomed, wall)
    assert len(res) >= 3
    assert max(r for _, r in res) < 0.5  # px of the 2× output, i.e. < 0.25 input px
    # λ = 0: every line off the centre becomes a visible arc.
    bent, _ = correct(img, 0.0)
    res0 = line_residuals(bent, wall)
    off_centre = [r for y, r in res0 if abs(y - (h - 1) / 2) > 40]
    assert len(off_centre) >= 4
    assert min(off_centre) > 3.0
    assert max(off_centre) > 10.0


# -- file I/O -----------------------------------------------------------------------------
def _corr(**kw: object) -> Correction:
    cam = CameraSpec(hfov=kw.pop("hfov", SCENE_HFOV))  # type: ignore[arg-type]
    lam = LambdaField.constant(float(kw.pop("lam", 0.0)))  # type: ignore[arg-type]
    return Correction(camera=cam, lam=lam, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("ext", [".png", ".tif"])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_16_bit_files_keep_depth_channels_and_alpha(tmp_path: Path, sphere_render: Render,
                                                     ext: str, channels: int) -> None:
    bgr = sphere_render.image[::4, ::4, ::-1].astype(np.uint16) * 257 + 3
    alpha = np.linspace(1000, 65000, bgr.shape[1]).astype(np.uint16)[None, :].repeat(
        bgr.shape[0], 0)[..., None]
    pic = {1: bgr[..., 0], 3: bgr, 4: np.concatenate([bgr, alpha], axis=2)}[channels]
    pic = np.ascontiguousarray(pic)
    src = tmp_path / f"in{ext}"
    write_image(src, pic)
    back, info = read_image(src)
    assert back.dtype == np.uint16 and np.array_equal(back, pic)
    assert (info.bit_depth, info.channels, info.has_alpha) == (16, channels, channels == 4)
    # λ = 1 corners: the file round trip is exact.
    summary = correct_still_file(src, tmp_path / f"id{ext}", _corr(lam=1.0))
    out, _ = read_image(tmp_path / f"id{ext}")
    assert np.array_equal(out, pic)
    assert (summary["bit_depth"], summary["channels"]) == (16, channels)
    # λ = 0, fit framing: same depth and channels, and empty pixels are transparent.
    correct_still_file(src, tmp_path / f"fit{ext}", _corr(lam=0.0, framing=Framing.FIT))
    fit, finfo = read_image(tmp_path / f"fit{ext}")
    assert fit.dtype == np.uint16 and finfo.channels == channels
    tf = _corr(lam=0.0, framing=Framing.FIT).transform(pic.shape[1], pic.shape[0])
    grid = build_grid(tf)
    assert grid.valid is not None and not grid.valid.all()
    if channels == 4:
        assert np.all(fit[~grid.valid][:, 3] == 0)
        assert fit[grid.valid][:, 3].min() > 0
    else:
        assert np.all(fit[~grid.valid] == 0)


def test_float_tiff_and_8_bit_formats(tmp_path: Path, textured_bgr: np.ndarray) -> None:
    f = textured_bgr.astype(np.float32) / 255
    write_image(tmp_path / "f.tif", f)
    back, info = read_image(tmp_path / "f.tif")
    assert back.dtype == np.float32 and info.bit_depth == 32 and np.array_equal(back, f)
    for ext in (".png", ".bmp", ".webp", ".tiff"):
        write_image(tmp_path / f"p{ext}", textured_bgr, quality=100)
        back, info = read_image(tmp_path / f"p{ext}")
        assert back.dtype == np.uint8 and info.channels == 3
        if ext != ".webp":  # WebP at quality 100 is still lossy
            assert np.array_equal(back, textured_bgr)


def test_jpeg_is_written_at_high_quality(tmp_path: Path, textured_bgr: np.ndarray) -> None:
    write_image(tmp_path / "a.jpg", textured_bgr)
    back, info = read_image(tmp_path / "a.jpg")
    assert info.format == "jpeg" and back.shape == textured_bgr.shape
    err = np.abs(back.astype(int) - textured_bgr.astype(int))
    assert err.mean() < 2.5  # an aliased, hard-edged test picture at quality 95
    with Image.open(tmp_path / "a.jpg") as im:
        # Full-resolution chroma (4:4:4): Pillow reports sampling 0.
        assert JpegImagePlugin.get_sampling(im) == 0
        assert im.quantization[0][0] <= 2  # quality 95: DC step of the luma table


@pytest.mark.parametrize(
    ("name", "dtype", "channels", "hint"),
    [("o.jpg", np.uint16, 3, ".png or .tif"), ("o.jpeg", np.uint8, 4, ".png, .tif or .webp"),
     ("o.jpg", np.uint16, 4, ".png or .tif"), ("o.png", np.float32, 3, ".tif"),
     ("o.bmp", np.uint8, 4, ".png"), ("o.webp", np.uint16, 1, ".png or .tif"),
     ("o.mp4", np.uint8, 3, ".png"), ("o", np.uint8, 3, ".png")],
)
def test_lossy_combinations_are_refused(tmp_path: Path, name: str, dtype: type, channels: int,
                                        hint: str) -> None:
    with pytest.raises(OutputFileError, match=r"instead|one of") as exc:
        check_encodable(tmp_path / name, dtype, channels)
    assert hint in str(exc.value)
    shape = (4, 4) if channels == 1 else (4, 4, channels)
    with pytest.raises(OutputFileError):
        write_image(tmp_path / name, np.zeros(shape, dtype))
    assert list(tmp_path.iterdir()) == []


def _exif_bytes(focal_35mm: int | None = None, orientation: int | None = None) -> bytes:
    ex = Image.Exif()
    ex[0x010F] = "ZbCam"  # Make
    if orientation is not None:
        ex[0x0112] = orientation
    if focal_35mm is not None:
        ex.get_ifd(0x8769)[0xA405] = focal_35mm
    return ex.tobytes()


def test_exif_focal_length_sets_the_field_of_view(tmp_path: Path,
                                                  textured_bgr: np.ndarray) -> None:
    src = tmp_path / "phone.jpg"
    Image.fromarray(textured_bgr[..., ::-1]).save(src, exif=_exif_bytes(16), quality=95)
    _, info = read_image(src)
    assert info.focal_35mm == 16.0 and info.exif is not None
    summary = correct_still_file(src, tmp_path / "out.jpg", Correction())
    assert summary["fov_source"] == "exif" and summary["focal_35mm"] == 16.0
    # Diagonal equivalence: dfov = 2·atan(43.267/2 / 16) = 107.0°.
    assert summary["dfov_deg"] == pytest.approx(
        math.degrees(2 * math.atan(math.hypot(36, 24) / 2 / 16)), rel=1e-12)
    # A flag wins over the EXIF value.
    summary = correct_still_file(src, tmp_path / "out2.jpg", _corr(hfov=100.0))
    assert summary["fov_source"] == "flag" and summary["hfov_deg"] == pytest.approx(100.0)
    # The output keeps the EXIF block (Make and focal length survive).
    with Image.open(tmp_path / "out.jpg") as im:
        ex = im.getexif()
        assert ex[0x010F] == "ZbCam" and ex.get_ifd(0x8769)[0xA405] == 16


def test_no_exif_and_no_flag_names_the_flag(tmp_path: Path, picture_file: Path) -> None:
    with pytest.raises(GeometryError, match="--hfov") as exc:
        correct_still_file(picture_file, tmp_path / "out.png", Correction())
    assert str(picture_file) in str(exc.value)
    assert not (tmp_path / "out.png").exists()


@pytest.mark.parametrize("orientation", range(1, 9))
def test_exif_orientation_is_applied_like_pillow(tmp_path: Path, orientation: int) -> None:
    rng = np.random.default_rng(orientation)
    rgb = rng.integers(0, 256, (5, 8, 3), dtype=np.uint8)
    src = tmp_path / "o.png"
    Image.fromarray(rgb).save(src, exif=_exif_bytes(orientation=orientation))
    img, info = read_image(src)
    with Image.open(src) as im:
        want = np.asarray(ImageOps.exif_transpose(im))
    assert np.array_equal(img[..., ::-1], want)
    assert info.orientation == orientation and (info.width, info.height) == want.shape[1::-1]
    # The carried EXIF says "upright" so viewers do not turn the output again.
    write_image(tmp_path / "out.png", img, info)
    with Image.open(tmp_path / "out.png") as im:
        assert im.getexif().get(0x0112, 1) == 1
        assert im.getexif()[0x010F] == "ZbCam"


def test_icc_profile_is_carried(tmp_path: Path, textured_bgr: np.ndarray) -> None:
    icc = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    src = tmp_path / "icc.png"
    Image.fromarray(textured_bgr[..., ::-1]).save(src, icc_profile=icc)
    _, info = read_image(src)
    assert info.icc_profile == icc
    for ext in (".png", ".jpg"):
        s = correct_still_file(src, tmp_path / f"out{ext}", _corr())
        assert s["metadata_dropped"] == []
        assert read_image(tmp_path / f"out{ext}")[1].icc_profile == icc
    s = correct_still_file(src, tmp_path / "out.bmp", _corr())
    assert s["metadata_dropped"] == ["icc_profile"]
    # TIFF carries it when tifffile is installed; without it the summary says it was dropped.
    s = correct_still_file(src, tmp_path / "out.tif", _corr())
    kept = read_image(tmp_path / "out.tif")[1].icc_profile
    if HAVE_TIFFFILE:
        assert s["metadata_dropped"] == [] and kept == icc
    else:
        assert s["metadata_dropped"] == ["icc_profile"] and kept is None


def test_damaged_and_foreign_files_are_input_errors(tmp_path: Path,
                                                    textured_bgr: np.ndarray) -> None:
    for ext in (".png", ".jpg", ".tif"):
        good = tmp_path / f"good{ext}"
        assert cv2.imwrite(str(good), textured_bgr)
        bad = tmp_path / f"cut{ext}"
        bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
        with pytest.raises(InputFileError, match=str(bad.name)):
            read_image(bad)
    txt = tmp_path / "notes.txt"
    txt.write_text("not a picture\n")
    with pytest.raises(InputFileError, match="not a picture"):
        read_image(txt)
    with pytest.raises(InputFileError, match="no such file"):
        read_image(tmp_path / "missing.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(InputFileError, match="empty"):
        read_image(tmp_path / "empty.png")
    # CMYK separations would otherwise pass for BGRA.
    Image.fromarray(textured_bgr[..., ::-1]).convert("CMYK").save(tmp_path / "print.tif")
    with pytest.raises(InputFileError, match="CMYK"):
        read_image(tmp_path / "print.tif")


def test_output_checks_come_first(tmp_path: Path, picture_file: Path) -> None:
    before = picture_file.read_bytes()
    with pytest.raises(OutputFileError, match="is the input"):
        correct_still_file(picture_file, picture_file, _corr(), overwrite=True)
    (tmp_path / "exists.png").write_bytes(b"keep")
    with pytest.raises(OutputFileError, match="--overwrite"):
        correct_still_file(picture_file, tmp_path / "exists.png", _corr())
    assert (tmp_path / "exists.png").read_bytes() == b"keep"
    correct_still_file(picture_file, tmp_path / "exists.png", _corr(), overwrite=True)
    assert read_image(tmp_path / "exists.png")[1].format == "png"
    assert picture_file.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists.png", "wide.png"]


def test_image_info_of_array() -> None:
    info = ImageInfo.of_array(np.zeros((3, 5, 4), np.uint16))
    assert (info.width, info.height, info.channels, info.bit_depth) == (5, 3, 4, 16)
    assert info.has_alpha and info.describe()["exif"] is False


# -- properties -------------------------------------------------------------------------------
@settings(max_examples=20, deadline=None, derandomize=True)
@given(az=st.floats(-40, 40), el=st.floats(-18, 18), hfov=st.floats(70, 130),
       radius=st.floats(0.2, 0.45))
def test_any_sphere_comes_out_round_at_lambda_0(az: float, el: float, hfov: float,
                                                radius: float) -> None:
    # Stereographic projection maps circles of the viewing sphere to circles, and a
    # sphere's outline is such a circle: wherever the sphere is, λ = 0 draws it round.
    w, h = 320, 180
    s = Sphere.at_direction(az, el, 3.0, radius, (1.0, 0.0, 0.0))
    r = Scene((s,), wall=None).render(w, h, hfov, ss=3, coverage=True)
    assert r.coverage is not None
    cov = r.coverage[0]
    assume(cov.sum() > 50 and max(cov[0].max(), cov[-1].max(), cov[:, 0].max(),
                                  cov[:, -1].max()) == 0)
    tf = ViewTransform(Camera.from_hfov(w, h, hfov), LambdaField.constant(0.0))
    out = remap_plane(np.ascontiguousarray(cov), build_grid(tf), Interp.LINEAR)
    assume(max(out[0].max(), out[-1].max(), out[:, 0].max(), out[:, -1].max()) == 0)
    assert moment_aspect(out) < 1.01


@settings(max_examples=30, deadline=None, derandomize=True)
@given(ext=st.sampled_from([".png", ".tif"]), dtype=st.sampled_from([np.uint8, np.uint16]),
       channels=st.sampled_from([1, 3, 4]), w=st.integers(1, 17), h=st.integers(1, 13),
       seed=st.integers(0, 2**32 - 1))
def test_lossless_formats_round_trip_any_picture(tmp_path_factory: pytest.TempPathFactory,
                                                 ext: str, dtype: type, channels: int,
                                                 w: int, h: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = (h, w) if channels == 1 else (h, w, channels)
    pic = rng.integers(0, np.iinfo(dtype).max, shape, dtype=dtype, endpoint=True)
    p = tmp_path_factory.mktemp("rt") / f"x{ext}"
    write_image(p, pic)
    back, info = read_image(p)
    assert back.dtype == pic.dtype and np.array_equal(back, pic)
    assert (info.width, info.height, info.channels) == (w, h, channels)


def test_rgba_tiffs_from_other_programs_keep_their_colour(tmp_path: Path) -> None:
    # Pillow (like Photoshop) tags TIFF alpha as unassociated. libtiff's RGBA reader,
    # which OpenCV uses for 8-bit files, would premultiply the colour by alpha.
    rgba = np.zeros((4, 6, 4), np.uint8)
    rgba[..., :3] = (200, 100, 50)
    rgba[..., 3] = np.arange(6) * 40 + 10
    bound = 255 / (2 * rgba[..., 3:4].astype(float)) + 0.5

    def close(back: np.ndarray) -> bool:
        # OpenCV's reading with the premultiplication undone: exact up to the 8-bit
        # rounding of c·a/255 (at most 255/(2a) + 0.5), alpha exact.
        err = np.abs(back[..., [2, 1, 0]].astype(int) - rgba[..., :3].astype(int))
        return bool(np.all(err <= bound) and np.array_equal(back[..., 3], rgba[..., 3]))

    Image.fromarray(rgba, "RGBA").save(tmp_path / "plain.tif")
    back, info = read_image(tmp_path / "plain.tif")
    assert info.channels == 4
    if HAVE_TIFFFILE:  # tifffile returns the stored samples: exact
        assert np.array_equal(back[..., [2, 1, 0, 3]], rgba)
    else:
        assert close(back)
    # LZW needs a codec tifffile lacks (imagecodecs): OpenCV's path either way.
    Image.fromarray(rgba, "RGBA").save(tmp_path / "lzw.tif", compression="tiff_lzw")
    back, _ = read_image(tmp_path / "lzw.tif")
    assert close(back)
    assert np.array_equal(back[:, -1, [2, 1, 0]], rgba[:, -1, :3])  # alpha 210: exact


def test_opaque_alpha_may_go_to_jpeg_transparency_may_not(tmp_path: Path,
                                                         textured_bgr: np.ndarray) -> None:
    opaque = np.concatenate([textured_bgr, np.full((*textured_bgr.shape[:2], 1), 255,
                                                   np.uint8)], axis=2)
    write_image(tmp_path / "opaque.png", opaque)
    s = correct_still_file(tmp_path / "opaque.png", tmp_path / "o.jpg", _corr())
    assert s["channels"] == 3 and "opaque alpha dropped" in s["alpha"]
    assert read_image(tmp_path / "o.jpg")[1].channels == 3
    s = correct_still_file(tmp_path / "opaque.png", tmp_path / "o.png", _corr())
    assert s["channels"] == 4 and s["alpha"] == "kept"
    clear = opaque.copy()
    clear[0, 0, 3] = 254  # one pixel not quite opaque is information a JPEG would lose
    write_image(tmp_path / "clear.png", clear)
    with pytest.raises(OutputFileError, match="alpha"):
        correct_still_file(tmp_path / "clear.png", tmp_path / "c.jpg", _corr())
    assert not (tmp_path / "c.jpg").exists()

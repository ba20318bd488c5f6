"""export-map: Nuke STMaps and ffmpeg remap maps reproduce zbvideo's own output."""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import Framing
from zbvideo.io.calibration import load_calibration
from zbvideo.io.exr import write_exr_channels
from zbvideo.io.maps import ffmpeg_remap_paths, stmap_array
from zbvideo.maps.static import build_grid
from zbvideo.settings import Correction

FIX = Path(__file__).parent / "fixtures" / "lenses"
HERO9 = FIX / "GoPro_HERO9_Black_Wide_16by9.json"
W, H = 240, 135  # 16:9, the HERO9 profile scaled down 16x


def zbvideo(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def picture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A grey picture with edges in every direction and smooth ramps."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    img = 128 + 60 * np.sin(xx / 5.0) * np.cos(yy / 7.0) + 0.2 * (xx - W / 2)
    img[((xx // 16 + yy // 16) % 2) == 0] += 25
    path = tmp_path_factory.mktemp("pic") / "in.png"
    cv2.imwrite(str(path), np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return path


def read_exr(path: Path) -> np.ndarray:
    """Decode with FFmpeg's EXR decoder (independent of zbvideo's writer): RGBA float32."""
    with av.open(str(path)) as c:
        frame = next(c.decode(video=0))
        assert frame.format.name == "gbrapf32le"
        return frame.to_ndarray()


def exr_channels(path: Path) -> dict[str, int]:
    """Channel name → pixel type (2 = FLOAT) from the EXR header, and the compression."""
    data = path.read_bytes()
    assert data[:4] == b"v/1\x01"
    pos = 8
    attrs: dict[str, bytes] = {}
    while data[pos] != 0:
        name_end = data.index(b"\0", pos)
        type_end = data.index(b"\0", name_end + 1)
        size = struct.unpack_from("<i", data, type_end + 1)[0]
        attrs[data[pos:name_end].decode()] = data[type_end + 5:type_end + 5 + size]
        pos = type_end + 5 + size
    for required in ("channels", "compression", "dataWindow", "displayWindow", "lineOrder",
                     "pixelAspectRatio", "screenWindowCenter", "screenWindowWidth"):
        assert required in attrs
    out, ch, i = {}, attrs["channels"], 0
    while ch[i] != 0:
        end = ch.index(b"\0", i)
        out[ch[i:end].decode()] = struct.unpack_from("<i", ch, end + 1)[0]
        i = end + 17
    out["compression"] = attrs["compression"][0]
    return out


def test_exr_writer_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(37, 29, 4)).astype(np.float32)
    a[5:20] = 0.5  # compressible rows take the ZIP path, noisy ones stay raw
    write_exr_channels(tmp_path / "a.exr", {n: a[..., i] for i, n in enumerate("RGBA")})
    assert np.array_equal(read_exr(tmp_path / "a.exr"), a)
    assert exr_channels(tmp_path / "a.exr") == {"A": 2, "B": 2, "G": 2, "R": 2,
                                                "compression": 3}


def test_stmap_reproduces_zbvideo_output(picture: Path, tmp_path: Path) -> None:
    # corners framing, which leaves some pixels empty (the default with a lens, fill, none).
    flags = ["--lens", str(HERO9), "--lambda", "0.5", "--framing", "corners"]
    out = tmp_path / "out.png"
    r = zbvideo("correct", str(picture), "-o", str(out), "--interp", "linear", *flags)
    assert r.returncode == 0, r.stderr
    stmap = tmp_path / "map.exr"
    r = zbvideo("export-map", *flags, "--like", str(picture), "--format", "stmap",
                "-o", str(stmap), "--json")
    assert r.returncode == 0, r.stderr
    assert '"map_size": [240, 135]' in r.stdout
    m = read_exr(stmap)
    assert m.shape == (H, W, 4)
    # Nuke convention: red = (x + 0.5)/W, green = 1 - (y + 0.5)/H, origin bottom left.
    x = (m[..., 0].astype(np.float64) * W - 0.5).astype(np.float32)
    y = ((1.0 - m[..., 1].astype(np.float64)) * H - 0.5).astype(np.float32)
    src = cv2.imread(str(picture), cv2.IMREAD_GRAYSCALE)
    applied = cv2.remap(src, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    applied[m[..., 3] == 0] = 0
    ours = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    diff = np.abs(applied.astype(int) - ours.astype(int))
    assert diff.max() <= 1  # float32 normalised coordinates: ≤ 3e-5 px apart
    assert (diff > 0).mean() < 0.01
    # Alpha marks exactly the pixels that show nothing (λ = 0.5 on a fisheye leaves some).
    tf = Correction(lens=load_calibration(HERO9), lam=LambdaField.constant(0.5),
                    framing=Framing.CORNERS).transform(W, H)
    grid = build_grid(tf)
    assert grid.valid is not None and not grid.valid.all()
    assert np.array_equal(m[..., 3] == 1, grid.valid)
    assert np.array_equal(m, stmap_array(grid, (W, H)))
    # Orientation: red grows to the right, green shrinks downwards (origin bottom left).
    row, col = m[H // 2, :, :], m[:, W // 2, :]
    assert np.all(np.diff(row[row[:, 3] == 1, 0]) > 0)
    assert np.all(np.diff(col[col[:, 3] == 1, 1]) < 0)
    assert row[row[:, 3] == 1, 0].min() < 0.05 and col[col[:, 3] == 1, 1].max() > 0.95


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg command not installed")
def test_ffmpeg_remap_reproduces_nearest_output(picture: Path, tmp_path: Path) -> None:
    flags = ["--lens", str(HERO9), "--lambda", "0.3", "--zoom", "1.2"]
    out = tmp_path / "near.png"
    r = zbvideo("correct", str(picture), "-o", str(out), "--interp", "nearest", *flags)
    assert r.returncode == 0, r.stderr
    r = zbvideo("export-map", *flags, "--size", f"{W}x{H}", "--format", "ffmpeg-remap",
                "-o", str(tmp_path / "maps.pgm"))
    assert r.returncode == 0, r.stderr
    px, py = ffmpeg_remap_paths(tmp_path / "maps.pgm")
    assert (px.name, py.name) == ("maps_x.pgm", "maps_y.pgm")
    assert px.read_bytes().startswith(f"P5\n{W} {H}\n65535\n".encode())
    ff = tmp_path / "ff.png"
    res = subprocess.run(
        ["ffmpeg", "-v", "error", "-nostdin", "-i", str(picture), "-i", str(px), "-i", str(py),
         "-lavfi", "[0:v][1:v][2:v]remap=fill=black,format=gray", "-frames:v", "1",
         str(ff)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    theirs = cv2.imread(str(ff), cv2.IMREAD_GRAYSCALE)
    ours = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert theirs.shape == ours.shape
    # Same nearest-neighbour rounding (half to even, as OpenCV) and the same empty pixels.
    assert np.array_equal(theirs, ours)


def test_output_size_and_maps_sizes(tmp_path: Path) -> None:
    r = zbvideo("export-map", "--hfov", "120", "--lambda", "0", "--size", "320x240",
                "--output-size", "160x90", "-o", str(tmp_path / "m.exr"))
    assert r.returncode == 0, r.stderr
    m = read_exr(tmp_path / "m.exr")
    assert m.shape == (90, 160, 4)
    # Normalised by the *source* size: the centre of the output looks at the source centre.
    cx = m[44:46, 79:81, 0].mean() * 320 - 0.5
    cy = (1 - m[44:46, 79:81, 1].mean()) * 240 - 0.5
    assert (cx, cy) == pytest.approx((159.5, 119.5), abs=1e-3)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--hfov", "100", "--size", "64x48", "-o", "{d}/m.png"], "*.exr"),
        (["--hfov", "100", "--size", "64x48", "-o", "{d}/exists.exr"], "already exists"),
        (["--hfov", "100", "--size", "64x", "-o", "{d}/m.exr"], "not WxH"),
        (["--size", "64x48", "-o", "{d}/m.exr"], "field of view is unknown"),
        (["--hfov", "100", "--like", "{d}/missing.mp4", "-o", "{d}/m.exr"], "no such file"),
        (["--hfov", "100", "--size", "64x48", "--format", "ffmpeg-remap",
          "-o", "{d}/exists"], "already exists"),
    ],
)
def test_bad_export_map_arguments(tmp_path: Path, args: list[str], message: str) -> None:
    (tmp_path / "exists.exr").write_bytes(b"keep")
    (tmp_path / "exists_y.pgm").write_bytes(b"keep")
    before = sorted(p.name for p in tmp_path.iterdir())
    r = zbvideo("export-map", *[a.format(d=tmp_path) for a in args])
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "exists.exr").read_bytes() == b"keep"


def test_identity_stmap_is_the_normalised_pixel_grid(tmp_path: Path) -> None:
    # λ = 1 with corner framing is the identity: red = (x+0.5)/W, green = 1-(y+0.5)/H.
    r = zbvideo("export-map", "--hfov", "90", "--lambda", "1", "--size", "64x48",
                "-o", str(tmp_path / "id.exr"))
    assert r.returncode == 0, r.stderr
    m = read_exr(tmp_path / "id.exr")
    yy, xx = np.mgrid[0:48, 0:64]
    assert np.abs(m[..., 0] - (xx + 0.5) / 64).max() < 1e-6
    assert np.abs(m[..., 1] - (1 - (yy + 0.5) / 48)).max() < 1e-6
    assert (m[..., 2] == 0).all() and (m[..., 3] == 1).all()

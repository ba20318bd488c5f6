"""OpenEXR stills (sample type, chromaticities, attributes kept) and ICC helpers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zbvideo.color.images import (
    chromaticities_for,
    exr_colorspace,
    icc_description,
    srgb_icc_profile,
)
from zbvideo.errors import InputFileError
from zbvideo.io.exr import ExrInfo, read_exr, write_exr

OpenEXR = pytest.importorskip("OpenEXR", reason="OpenEXR pictures need the OpenEXR package")


def _zbvideo(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def _picture(h: int = 24, w: int = 32, c: int = 4) -> np.ndarray:
    # HDR values (above 1) that half floats hold exactly.
    rng = np.random.default_rng(5)
    return (rng.random((h, w, c)) * 8).astype(np.float16).astype(np.float32)


@pytest.mark.parametrize("half", [True, False])
def test_exr_round_trip_keeps_type_chromaticities_attributes(tmp_path: Path, half: bool) -> None:
    img = _picture()
    p = tmp_path / "a.exr"
    info = ExrInfo(half=half, chromaticities=chromaticities_for("bt2020"),
                   compression="PIZ_COMPRESSION", attributes={"owner": "zbvideo test"})
    write_exr(p, img, info)
    back, got = read_exr(p)
    assert back.dtype == np.float32 and np.array_equal(back, img)
    assert got.half is half and got.compression == "PIZ_COMPRESSION"
    assert got.attributes["owner"] == "zbvideo test"
    # BT.2020: R (0.708, 0.292), G (0.170, 0.797), B (0.131, 0.046), D65 (0.3127, 0.3290).
    np.testing.assert_allclose(got.chromaticities, [0.708, 0.292, 0.170, 0.797, 0.131, 0.046,
                                                    0.3127, 0.3290], atol=1e-6)
    assert exr_colorspace(got) == "Linear Rec.2020"


def test_exr_channel_order_is_bgr_in_memory(tmp_path: Path) -> None:
    img = np.zeros((2, 3, 3), np.float32)
    img[..., 2] = 1.0  # red in OpenCV's BGR order
    p = tmp_path / "red.exr"
    write_exr(p, img)
    with OpenEXR.File(str(p)) as f:
        rgb = next(iter(f.channels().values())).pixels
    assert np.array_equal(rgb[..., 0], np.ones((2, 3))) and not rgb[..., 1:].any()
    assert exr_colorspace(read_exr(p)[1]) == "Linear Rec.709 (sRGB)"  # no chromaticities


def test_exr_grey(tmp_path: Path) -> None:
    img = _picture(c=1)[..., 0]
    p = tmp_path / "y.exr"
    write_exr(p, img, ExrInfo(half=True))
    back, info = read_exr(p)
    assert back.shape == img.shape and np.array_equal(back, img) and info.half


def test_exr_bad_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"v/1\x01" + b"\x00" * 40)
    with pytest.raises(InputFileError, match=r"bad\.exr: cannot be read as OpenEXR"):
        read_exr(bad)
    extra = tmp_path / "extra.exr"
    z = np.zeros((2, 2), np.float32)
    with OpenEXR.File({"type": OpenEXR.scanlineimage},
                      {"R": z, "G": z, "B": z, "Z": z}) as f:
        f.write(str(extra))
    with pytest.raises(InputFileError, match=r"extra channels \['Z'\]"):
        read_exr(extra)


def test_correct_exr_end_to_end_keeps_depth_and_chromaticities(tmp_path: Path) -> None:
    src = tmp_path / "in.exr"
    img = _picture(48, 64, 4)
    write_exr(src, img, ExrInfo(half=True, chromaticities=chromaticities_for("smpte432"),
                                attributes={"owner": "studio"}))
    out = tmp_path / "out.exr"
    # λ = 1 with corner framing is the identity map: every sample comes back exactly.
    r = _zbvideo("correct", src, "-o", out, "--hfov", "100", "--lambda", "1",
                 "--interp", "linear", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["format"] == {"input": "exr", "output": "exr"}
    back, info = read_exr(out)
    assert info.half and info.attributes["owner"] == "studio"
    assert info.chromaticities == pytest.approx(chromaticities_for("smpte432"), abs=1e-6)
    assert np.array_equal(back, img)
    # A real correction changes the picture but keeps the file's kind.
    out2 = tmp_path / "out2.exr"
    assert _zbvideo("correct", src, "-o", out2, "--hfov", "100", "--lambda", "0").returncode == 0
    b2, i2 = read_exr(out2)
    assert i2.half and b2.shape == img.shape and not np.array_equal(b2, img)


def test_correct_damaged_exr_exit_2_nothing_written(tmp_path: Path) -> None:
    src = tmp_path / "bad.exr"
    src.write_bytes(b"v/1\x01" + b"\x01" * 64)
    out = tmp_path / "out.exr"
    r = _zbvideo("correct", src, "-o", out, "--hfov", "100")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "bad.exr" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.exr"]


def test_icc_helpers() -> None:
    icc = srgb_icc_profile()
    assert icc[36:40] == b"acsp"  # the ICC signature at byte 36
    assert icc_description(icc) == "sRGB built-in"
    assert icc_description(b"not a profile") is None

"""The baselines the benchmarks compare zbvideo with do the same work.

``benchmarks/video_bench.py`` times v360 against ``zbvideo correct --lambda 0``. A
comparison only counts when both make the same pictures: same output size and frame
count, same geometry, same kernel family. Without ``w``/``h`` v360 sized its ``sg``
output by its own rule (a 16:9 input gave a picture twice zbvideo's pixels), so these
tests run the benchmark's own filter string through the ffmpeg CLI and compare.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import types
from pathlib import Path

import av
import numpy as np
import pytest
from conftest import ZBVIDEO
from media import make_clip

pytestmark = pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="needs the ffmpeg CLI")

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "video_bench.py"


def _video_bench() -> types.ModuleType:
    spec = importlib.util.spec_from_file_location("video_bench", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["video_bench"] = mod
    spec.loader.exec_module(mod)
    return mod


def _luma(path: Path) -> np.ndarray:
    with av.open(str(path)) as c:
        return np.stack([f.to_ndarray(format="gray").astype(np.float64)
                         for f in c.decode(c.streams.video[0])])


@pytest.mark.parametrize(("size", "interp", "zb_interp"), [
    ((320, 180), "line", "linear"), ((192, 144), "cubic", "cubic")])
def test_v360_baseline_makes_zbvideos_picture(tmp_path: Path, size: tuple[int, int],
                                              interp: str, zb_interp: str) -> None:
    vb = _video_bench()
    w, h = size
    src = make_clip(tmp_path / "in.mkv", codec="ffv1", size=size, n_frames=3,
                    pattern="edges").path
    filt = vb.v360_filter(w, h, vb.HFOV, interp)
    assert f":w={w}:h={h}:" in filt and filt.endswith(f"interp={interp}")
    ff = tmp_path / "v360.mkv"
    subprocess.run(["ffmpeg", "-nostdin", "-v", "error", "-y", "-i", str(src), "-vf", filt,
                    "-c:v", "ffv1", str(ff)], check=True, timeout=120)
    outs = {}
    for lam in ("0", "1"):
        outs[lam] = tmp_path / f"zb{lam}.mkv"
        r = subprocess.run([*ZBVIDEO, "correct", str(src), "-o", str(outs[lam]), "--hfov",
                            str(vb.HFOV), "--lambda", lam, "--interp", zb_interp, "--quiet"],
                           capture_output=True, text=True, timeout=120, check=False)
        assert r.returncode == 0, r.stderr
    a, b, control = _luma(ff), _luma(outs["0"]), _luma(outs["1"])
    # Same frame count and size as zbvideo's output.
    assert a.shape == b.shape == (3, h, w)
    # Same geometry: the pictures agree to a couple of code values away from the border
    # (the kernels differ in detail), while another λ is far off.
    inner = (slice(None), slice(8, -8), slice(8, -8))
    same = float(np.abs(a - b)[inner].mean())
    other = float(np.abs(a - control)[inner].mean())
    assert same < 4.0, same
    assert other > 10 * same, (same, other)


def test_v360_without_size_would_not_be_the_same_work(tmp_path: Path) -> None:
    # The drift this file guards against: the old filter (no w/h) on a 16:9 picture.
    vb = _video_bench()
    src = make_clip(tmp_path / "in.mkv", codec="ffv1", size=(320, 180), n_frames=1).path
    old = vb.v360_filter(320, 180, vb.HFOV, "line").replace(":w=320:h=180", "")
    out = tmp_path / "old.mkv"
    subprocess.run(["ffmpeg", "-nostdin", "-v", "error", "-y", "-i", str(src), "-vf", old,
                    "-c:v", "ffv1", str(out)], check=True, timeout=120)
    with av.open(str(out)) as c:
        st = c.streams.video[0]
        assert (st.codec_context.width, st.codec_context.height) != (320, 180)

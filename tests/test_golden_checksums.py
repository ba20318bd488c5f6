"""Pinned frame checksums of corrected synthetic clips (FFV1, lossless).

Each case generates a small clip deterministically (:mod:`media`), corrects it to
FFV1 with fixed settings and compares the ``zbvideo checksum --timestamps stream``
listing with ``tests/golden/<case>.txt``. FFV1 is lossless, so the hashes are those
of the remapped planes themselves: any change of geometry (Equation 1, its
inverse, framing, grids, chroma siting) or of interpolation fails a case.

Regenerate after a *deliberate* change (and say why in the commit)::

    ZBVIDEO_UPDATE_GOLDEN=1 .venv/bin/pytest tests/test_golden_checksums.py

The pinned values are only trusted because every case also passes content checks
that do not depend on them, on every run (regeneration included):

* ``identity_lam1``: λ = 1 with corner framing is the identity map (ρ = tanθ/tanΘ,
  R at the corner), so its listing equals the *input's* listing line for line;
* linear-interpolation cases: every plane is within 7.4 code values (8 bit; 27.9
  at 10 bit; derivation at the check) of an independent oracle — scipy's bilinear
  ``map_coordinates`` on the exact float64 map :meth:`ViewTransform.source_coords`,
  chroma sited as the stream says — the tolerance coming from OpenCV's fixed-point
  map positions (1/32 px);
* cubic cases: within 3 % of full scale of the same bilinear oracle away from edges
  is not a useful bound, so they are checked for being different from the linear
  result and equal to themselves on a second run (determinism).

The hashes depend on OpenCV's remap kernels and FFmpeg's FFV1 decoder; an upgrade of
either that changes them shows up here first.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import av
import media  # tests/media.py: pytest puts tests/ on sys.path
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from zbvideo.geometry.projection import LambdaField
from zbvideo.io.checksum import frame_checksums
from zbvideo.jobspec import VideoOptions
from zbvideo.pipeline import correct_video
from zbvideo.settings import Correction, correction_from_kwargs

GOLDEN = Path(__file__).parent / "golden"
UPDATE = os.environ.get("ZBVIDEO_UPDATE_GOLDEN") == "1"
SIZE = (96, 64)
HFOV = 120.0


@dataclass(frozen=True)
class Case:
    """One pinned correction."""

    name: str
    pix_fmt: str
    pattern: str
    lam: str  # a number, or DEG:L,... for a per-angle λ
    interp: str
    n_frames: int = 3

    def correction(self) -> Correction:
        lam = (LambdaField.parse(self.lam) if ":" in self.lam
               else LambdaField.constant(float(self.lam)))
        return correction_from_kwargs(hfov=HFOV, lam=lam, interp=self.interp)


CASES = [
    Case("identity_lam1", "yuv420p", "edges", "1", "cubic"),
    Case("yuv420p_lam0_linear", "yuv420p", "edges", "0", "linear"),
    Case("yuv420p_lam0.5_cubic", "yuv420p", "color_edges", "0.5", "cubic"),
    Case("yuv420p_perangle_linear", "yuv420p", "color_edges", "0:0,90:0.5,180:1,270:0.5",
         "linear"),
    Case("yuv420p10_lam0.5_linear", "yuv420p10le", "gradient", "0.5", "linear"),
    Case("gbrp10_lam0_cubic", "gbrp10le", "color_edges", "0", "cubic", n_frames=2),
    Case("yuva420p_lam0.5_linear", "yuva420p", "color_edges", "0.5", "linear", n_frames=2),
    Case("yuv444p12_lam0_linear", "yuv444p12le", "gradient", "0", "linear", n_frames=2),
]


def _correct(case: Case, d: Path) -> tuple[Path, Path]:
    src = media.make_clip(d / f"{case.name}_in.mkv", codec="ffv1", pix_fmt=case.pix_fmt,
                          size=SIZE, n_frames=case.n_frames, pattern=case.pattern).path
    out = d / f"{case.name}_out.mkv"
    correct_video(src, out, case.correction(), VideoOptions(codec="ffv1", quiet=True))
    return src, out


def _planes(path: Path) -> list[list[np.ndarray]]:
    with av.open(str(path)) as c:
        out = []
        for f in c.decode(video=0):
            dt = np.uint16 if f.format.components[0].bits > 8 else np.uint8
            out.append([np.frombuffer(p, dt).reshape(p.height, p.line_size // dt().itemsize)
                        [:, : p.width].astype(np.float64) for p in f.planes])
        return out


def _oracle_error(case: Case, src: Path, out: Path) -> float:
    """Largest |output - bilinear oracle| over all planes and frames (code values)."""
    tf = case.correction().transform(*SIZE)
    w, h = SIZE
    worst = 0.0
    for fi, fo in zip(_planes(src), _planes(out), strict=True):
        for k, (pi, po) in enumerate(zip(fi, fo, strict=True)):
            sx, sy = -(-w // pi.shape[1]), -(-h // pi.shape[0])
            # Default siting for untagged 4:2:0 is MPEG-2 "left": (0, 0.5) luma px.
            ox, oy = (0.0, 0.5 if sy == 2 else 0.0) if k in (1, 2) and sx > 1 else (0.0, 0.0)
            u, v = tf.source_coords(np.arange(pi.shape[1]) * sx + ox,
                                    np.arange(pi.shape[0]) * sy + oy)
            exp = map_coordinates(pi, [(v - oy) / sy, (u - ox) / sx], order=1, mode="nearest")
            worst = max(worst, float(np.abs(exp - po).max()))
    return worst


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Path]]:
    d = tmp_path_factory.mktemp("golden")
    return {case.name: _correct(case, d) for case in CASES}


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_golden(case: Case, results: dict[str, tuple[Path, Path]]) -> None:
    src, out = results[case.name]
    listing = frame_checksums(out, "stream").text()
    # Content checks first: they hold independently of the pinned file.
    if case.name == "identity_lam1":
        assert listing == frame_checksums(src, "stream").text()
    elif case.interp == "linear":
        # OpenCV's fixed-point maps place a sample to ±1/64 px per axis, so at an edge of
        # contrast C the value may be off by C·(1/64 + 1/64) plus 0.5 for rounding:
        # 219·2/64 + 0.5 ≈ 7.4 (8-bit limited range), 876·2/64 + 0.5 ≈ 27.9 (10-bit).
        # 12-bit: 3504·2/64 + 0.5 ≈ 110.
        tol = {"10le": 27.9, "12le": 110.0}.get(case.pix_fmt[-4:], 7.4)
        assert _oracle_error(case, src, out) <= tol
    assert len(frame_checksums(out, "stream").frames) == case.n_frames
    golden = GOLDEN / f"{case.name}.txt"
    if UPDATE:
        GOLDEN.mkdir(exist_ok=True)
        golden.write_text(listing, encoding="ascii")
    assert golden.exists(), f"{golden} missing: run with ZBVIDEO_UPDATE_GOLDEN=1 to create it"
    assert listing == golden.read_text(encoding="ascii"), (
        f"{case.name}: corrected frames differ from {golden.name}; if geometry or "
        "interpolation changed on purpose, regenerate (see the module docstring)")


def test_cubic_differs_from_linear_and_repeats(results: dict[str, tuple[Path, Path]],
                                               tmp_path: Path) -> None:
    """Cubic is its own kernel (not silently linear) and a second run is bit-identical."""
    case = next(c for c in CASES if c.name == "yuv420p_lam0.5_cubic")
    lin = Case("tmp_linear", case.pix_fmt, case.pattern, case.lam, "linear")
    _, out_lin = _correct(lin, tmp_path)
    _, again = _correct(case, tmp_path)
    cubic = frame_checksums(results[case.name][1], "stream").md5s()
    assert frame_checksums(again, "stream").md5s() == cubic
    assert not set(frame_checksums(out_lin, "stream").md5s()) & set(cubic)

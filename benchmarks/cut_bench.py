"""Cut detectors on the same clips: zbvideo's (``zbvideo.plan.cuts``), the detector it
replaced (fixed thresholds on grey thumbnails), and PySceneDetect's adaptive and content
detectors when ``scenedetect`` is installed (it is not a dependency of zbvideo; without it
those columns are skipped).

Clips: the real-photograph clips of ``tests/cut_clips.py`` (hard cuts between similar and
different photographs, dissolves, a fast pan, a flash and an exposure step, shake), written
with libx264 at ``--size``; the real GoPro clip in ``shared/footage`` (no cuts); and, when
Debian's ``opencv-doc`` is installed, its ``vtest.avi`` (a fixed camera over a street, no
cuts), ``tree.avi`` (a hand waved in front of the lens, no cuts) and ``Megamind.avi`` (an
animated film excerpt; cuts at frames 1, 98, 154 and 200, labelled by hand).

Prints per clip and detector: true cuts, found, missed, false, and milliseconds per frame
(decoding included; for zbvideo also the detector alone, thumbnails included). A cut
counts as found when a detector puts it within one frame.

    python benchmarks/cut_bench.py [--size 1920x1080] [--keep DIR]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import av
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

import cut_clips  # noqa: E402  (tests/cut_clips.py)

from zbvideo.plan import cuts  # noqa: E402

OPENCV_DATA = Path("/usr/share/doc/opencv-doc/examples/data")


def zbvideo_cuts(path: Path) -> tuple[list[int], int, float]:
    """zbvideo's detector: (cuts, frames, seconds spent in thumbnails and detector)."""
    det = cuts.CutDetector()
    spent, n = 0.0, 0
    with av.open(str(path)) as c:
        for frame in c.decode(video=0):
            t0 = time.perf_counter()
            det.push(cuts.thumbnail(frame))
            spent += time.perf_counter() - t0
            n += 1
    det.finish()
    return det.cuts, n, spent


def old_cuts(path: Path) -> list[int]:
    """The detector ``plan_clip`` had before (64×36 grey, Bhattacharyya > 0.3 with a mean
    absolute change ≥ 4%, or a mean absolute change > 12%, and 2.5 times both neighbours)."""
    import cv2

    out, prev, pending, last = [], None, None, 0.0
    with av.open(str(path)) as c:
        for i, frame in enumerate(c.decode(video=0)):
            thumb = frame.reformat(width=64, height=36, format="gray",
                                   interpolation="FAST_BILINEAR").to_ndarray()
            hist = cv2.calcHist([thumb], [0], None, [32], [0, 256])
            cv2.normalize(hist, hist)
            score = 0.0
            if prev is not None:
                d_hist = cv2.compareHist(prev[1], hist, cv2.HISTCMP_BHATTACHARYYA)
                mad = float(np.mean(np.abs(thumb.astype(np.int16) - prev[0]))) / 255.0
                score = max(d_hist / 0.3, mad / 0.12) if mad >= 0.04 else 0.0
            prev = (thumb.astype(np.int16), hist)
            if pending is not None:
                if pending[1] > 2.5 * score:
                    out.append(pending[0])
                pending = None
            if score > 1.0 and score > 2.5 * last:
                pending = (i, score)
            last = score
    if pending is not None:
        out.append(pending[0])
    return out


def scenedetect_cuts(kind: str) -> Callable[[Path], list[int]] | None:
    """PySceneDetect's ``AdaptiveDetector`` or ``ContentDetector`` (defaults, PyAV
    backend), or None when it is not installed."""
    try:
        import scenedetect
    except ImportError:
        return None

    def run(path: Path) -> list[int]:
        det = (scenedetect.AdaptiveDetector() if kind == "adaptive"
               else scenedetect.ContentDetector())
        scenes = scenedetect.detect(str(path), det, backend="pyav")
        return [s[0].frame_num for s in scenes[1:]]

    return run


def score(truth: list[int], found: list[int]) -> tuple[int, int, int]:
    """(found, missed, false): true cuts with a detection within one frame, true cuts
    without, detections near no true cut."""
    hit = sum(any(abs(f - t) <= 1 for f in found) for t in truth)
    false = sum(not any(abs(f - t) <= 1 for t in truth) for f in found)
    return hit, len(truth) - hit, false


def frame_count(path: Path) -> int:
    with av.open(str(path)) as c:
        return sum(1 for _ in c.decode(video=0))


def decode_seconds(path: Path) -> float:
    t0 = time.perf_counter()
    with av.open(str(path)) as c:
        for _ in c.decode(video=0):
            pass
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1920x1080", help="size of the rendered clips, WxH")
    ap.add_argument("--keep", type=Path, help="write the rendered clips here and keep them")
    args = ap.parse_args()
    size = tuple(int(x) for x in args.size.split("x"))
    tmp = tempfile.TemporaryDirectory()
    where = args.keep or Path(tmp.name)
    where.mkdir(parents=True, exist_ok=True)
    clips: list[tuple[str, list[int], Path]] = []
    for clip in cut_clips.all_clips():
        p = where / f"{clip.name}_{size[0]}x{size[1]}.mp4"
        if not p.exists():
            clip.write(p, size)  # type: ignore[arg-type]
        clips.append((f"{clip.name} {size[0]}x{size[1]}", clip.cuts, p))
    gopro = REPO.parent / "shared" / "footage" / "gopro-hero5-karma.mp4"
    for p in (gopro, Path("/work/shared/footage/gopro-hero5-karma.mp4")):
        if p.exists():
            clips.append(("gopro-hero5-karma 854x480", [], p))
            break
    if OPENCV_DATA.is_dir():
        clips += [("opencv vtest.avi 768x576", [], OPENCV_DATA / "vtest.avi"),
                  ("opencv tree.avi", [], OPENCV_DATA / "tree.avi"),
                  ("opencv Megamind.avi 720x528", [1, 98, 154, 200],
                   OPENCV_DATA / "Megamind.avi")]
    others: dict[str, Callable[[Path], list[int]] | None] = {
        "old": old_cuts, "scenedetect-adaptive": scenedetect_cuts("adaptive"),
        "scenedetect-content": scenedetect_cuts("content")}
    if others["scenedetect-adaptive"] is None:
        print("scenedetect is not installed: its columns are skipped")
    totals: dict[str, list[int]] = {}
    print(f"{'clip':32s} {'detector':22s} {'true':>4s} {'found':>5s} {'missed':>6s} "
          f"{'false':>5s} {'ms/frame':>9s}  cuts")
    for name, truth, path in clips:
        n = frame_count(path)
        dec = decode_seconds(path)
        found, _, spent = zbvideo_cuts(path)
        rows = [("zbvideo", found, (dec + spent) / n * 1e3, spent / n * 1e3)]
        for label, fn in others.items():
            if fn is None:
                continue
            t0 = time.perf_counter()
            f = fn(path)
            rows.append((label, f, (time.perf_counter() - t0) / n * 1e3, None))
        for label, f, ms, own in rows:
            hit, miss, false = score(truth, f)
            tot = totals.setdefault(label, [0, 0, 0, 0])
            tot[0] += len(truth)
            tot[1] += hit
            tot[2] += miss
            tot[3] += false
            extra = f" ({own:.2f} detector)" if own is not None else ""
            print(f"{name:32s} {label:22s} {len(truth):4d} {hit:5d} {miss:6d} {false:5d} "
                  f"{ms:9.2f}  {f}{extra}")
    print()
    for label, (t, hit, miss, false) in totals.items():
        print(f"total {label:22s} true {t:3d} found {hit:3d} missed {miss:3d} false {false:3d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

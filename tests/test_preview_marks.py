"""What a preview draws on the picture: captions and the K/D overlay (issue 20).

* Captions are drawn once; their outline is that drawing dilated, so the outline and the
  text coincide (OpenCV 5 advances glyphs by the stroke thickness: drawing the outline
  with a thicker stroke made it drift away from the text, doubling the glyphs).
* The K/D overlay explains the picture without darkening it: contour lines and a legend,
  every other pixel left as it is.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from zbvideo.preview import caption_masks, caption_scale

GAP = 8
GREY = 128

#: Largest change of the picture's mean brightness an overlay may make (levels of 255);
#: the old blended heatmap darkened a 204-level picture to 122.
MEAN_LEVELS = 4.0

#: Largest share of the picture's pixels the overlay's lines and legend may change.
MARKED_SHARE = 0.05

#: Largest distance between the bounding-box centres of the text and of its outline, px.
#: (Not the centroids: a dilated outline's centroid lies 1-3 px from its glyphs' even when
#: the two coincide exactly, since short glyphs and punctuation gain relatively more.)
CENTRE_PX = 0.5


def zbvideo(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "zbvideo", *map(str, args)],
                          capture_output=True, text=True, timeout=120, check=False)


def _still(path: Path, w: int, h: int, flat: bool) -> Path:
    """A 16:9 grey picture: flat mid-grey, or bright (mean 204) with a soft texture."""
    if flat:
        img = np.full((h, w), GREY, np.uint8)
    else:
        yy, xx = np.mgrid[0:h, 0:w]
        img = np.rint(204 + 30 * np.sin(xx / 7.0) * np.cos(yy / 5.0)).astype(np.uint8)
    assert cv2.imwrite(str(path), np.repeat(img[..., None], 3, axis=2))
    return path


def _centre(mask: np.ndarray) -> np.ndarray:
    """Centre (x, y) of the bounding box of a mask's pixels."""
    ys, xs = np.nonzero(mask)
    assert xs.size, "nothing drawn"
    return np.array([(xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2])


@pytest.mark.parametrize("out_width", [320, 640])
def test_captions_are_not_doubled(out_width: int, tmp_path: Path) -> None:
    """correct --preview at output widths 320 and 640 (halves of 156 and 316 px) on a flat
    grey picture (λ per direction: a long caption, wrapped at 156 px): in each half the
    white text and its dark outline have the same bounding-box centre, and every dark
    outline pixel lies within the outline's radius (+1 px of anti-aliasing) of the text
    (the old drawing's outline drifted up to 14 px away from its glyphs)."""
    w = (out_width - GAP) // 2
    h = round(w * 9 / 16)
    src = _still(tmp_path / "flat.png", w, h, flat=True)
    out = tmp_path / "p.png"
    r = zbvideo("correct", src, "--preview", out, "--hfov", "120",
                "--lambda-at", "0:0.15625,180:0.0390625")
    assert r.returncode == 0, r.stderr
    px = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE).astype(int)
    assert px.shape[1] == out_width
    for half in (px[:, :w], px[:, w + GAP:]):
        text = half > 200  # the glyphs' white cores
        drawn = np.abs(half - GREY) > 20  # the glyphs with their outline
        assert (half < 60).any(), "the outline is dark"
        box_t, box_o = _centre(text), _centre(drawn)
        assert np.abs(box_t - box_o).max() <= CENTRE_PX, (box_t, box_o)
        _, _, radius = caption_scale(w, h)
        k = 2 * (radius + 1) + 1
        near = cv2.dilate((half > 150).astype(np.uint8), np.ones((k, k), np.uint8)) > 0
        assert not ((half < 60) & ~near).any(), "an outline away from its glyphs"
        assert (~drawn[h // 2:]).all()  # only the caption is drawn, at the top


@pytest.mark.parametrize("width", [156, 320, 640, 1920])
def test_caption_outline_is_the_text_dilated(width: int) -> None:
    """The outline mask is the text mask dilated by the outline radius: it covers the text,
    reaches exactly ``radius`` px beyond it on every side, and captions grow legibly."""
    height = round(width * 9 / 16)
    scale, th, radius = caption_scale(width, height)
    assert scale >= 0.4 and th >= 1 and radius >= 1
    (_, cap), _ = cv2.getTextSize("Ag", cv2.FONT_HERSHEY_SIMPLEX, scale, th)
    text, outline, bottom = caption_masks((height, width), "after: lambda 0.3; D max 0.864",
                                          (6, cap + radius + 2), scale, th, radius)
    assert (outline >= text).all() and bottom <= height
    ys, xs = np.nonzero(text)
    yo, xo = np.nonzero(outline)
    assert (xo.min(), yo.min()) == (xs.min() - radius, ys.min() - radius)
    assert (xo.max(), yo.max()) == (xs.max() + radius, ys.max() + radius)
    # Capitals at least 8 px tall on every picture (legible), larger on large ones.
    (_, cap), _ = cv2.getTextSize("H", cv2.FONT_HERSHEY_SIMPLEX, scale, th)
    assert cap >= 8 and (width < 1920 or cap >= 20)


@pytest.mark.parametrize("which", ["K", "D"])
@pytest.mark.parametrize("width", [320, 640])
def test_overlay_does_not_darken_the_picture(which: str, width: int, tmp_path: Path) -> None:
    """zbvideo preview --overlay K|D on a bright picture: the mean brightness stays within
    MEAN_LEVELS of the picture without the overlay, at most MARKED_SHARE of the pixels
    change (the lines and the legend), and the rest are the very same pixels."""
    h = round(width * 9 / 16)
    src = _still(tmp_path / "bright.png", width, h, flat=False)
    plain, marked = tmp_path / "plain.png", tmp_path / "marked.png"
    assert zbvideo("preview", src, "-o", plain, "--hfov", "120", "--lambda", "0.3"
                   ).returncode == 0
    r = zbvideo("preview", src, "-o", marked, "--hfov", "120", "--lambda", "0.3",
                "--overlay", which, "--json")
    assert r.returncode == 0, r.stderr
    ov = json.loads(r.stdout)["overlay"]
    assert ov["function"] == which and ov["max"] > 0
    a = cv2.imread(str(plain)).astype(int)
    b = cv2.imread(str(marked)).astype(int)
    assert a.mean() > 195
    assert abs(b.mean() - a.mean()) <= MEAN_LEVELS, (a.mean(), b.mean())
    changed = (a != b).any(axis=2)
    assert 0 < changed.mean() <= MARKED_SHARE
    # The lines are thin: no changed pixel has more than 2 changed 4-neighbours in a row
    # of 3 along both axes (a band would), outside the legend at the bottom left.
    legend = np.zeros_like(changed)
    legend[h - h // 4:, : width // 3] = True
    lines = changed & ~legend
    assert lines.any()
    thick = lines[1:-1, 1:-1] & lines[:-2, 1:-1] & lines[2:, 1:-1] \
        & lines[1:-1, :-2] & lines[1:-1, 2:]
    assert thick.mean() < 0.001


def test_compare_overlay_leaves_the_before_half_and_the_after_pixels(tmp_path: Path) -> None:
    """correct --preview --preview-overlay D: the after half is the plain after half except
    the marks (the K overlay is drawn the same way)."""
    w, h = 316, 178
    src = _still(tmp_path / "bright.png", w, h, flat=False)
    out = {}
    for ov in ("none", "D", "K"):
        out[ov] = tmp_path / f"{ov}.png"
        r = zbvideo("correct", src, "--preview", out[ov], "--hfov", "120", "--lambda", "0.3",
                    "--preview-overlay", ov)
        assert r.returncode == 0, r.stderr
    base = cv2.imread(str(out["none"])).astype(int)
    for ov in ("D", "K"):
        px = cv2.imread(str(out[ov])).astype(int)
        rows = slice(30, h)  # below the captions (the after caption names the overlay)
        assert np.array_equal(px[rows, :w], base[rows, :w])
        after, plain = px[rows, w + GAP:], base[rows, w + GAP:]
        assert abs(after.mean() - plain.mean()) <= MEAN_LEVELS
        assert (after != plain).any(axis=2).mean() <= MARKED_SHARE

"""Clips of real photographs for the cut detector: hard cuts, dissolves, pans, flashes, shake.

Every clip is built from photographs that scikit-image ships (``skimage.data``: the
rocket, the coffee cup, the cat, the astronaut ...): each shot is a window onto one
photograph that pans slowly (sub-pixel, bilinear), with fresh Gaussian noise on every
frame, so no two frames are equal. Effects are applied per frame: a dissolve blends two
shots, a flash multiplies and lifts the brightness of a few frames, an exposure step does
so from a frame on, shake jolts the window by a few pixels. Pixel content depends only on
the arguments (a fixed seed).

The clips are written with libx264 (CRF 18, ``ultrafast``, yuv420p), so the detector sees
real coding artefacts. Used by ``tests/test_cuts.py`` and ``benchmarks/cut_bench.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from media import write_frames
from numpy.typing import NDArray

RGB = NDArray[np.uint8]


def photo(name: str) -> RGB:
    """A scikit-image photograph by name (RGB uint8, shape (H, W, 3))."""
    from skimage import data

    img = getattr(data, name)()
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    return np.ascontiguousarray(img[:, :, :3])


@dataclass(frozen=True)
class Shot:
    """A window onto one photograph, panning at a constant speed.

    Attributes
    ----------
    picture : numpy.ndarray, shape (H, W, 3), uint8
        The photograph (RGB).
    seconds : float
        Length of the shot.
    centre : tuple of float
        Window centre at the shot's start, as fractions of the photograph's width and height.
    width : float
        Window width as a fraction of the photograph's width (its height follows the clip's
        aspect ratio).
    speed : tuple of float
        Pan speed in window widths per second (x, y).
    motion : callable, optional
        ``motion(t) -> (dx, dy)``: the window's displacement in window widths at ``t``
        seconds (instead of ``speed``).
    """

    picture: RGB
    seconds: float
    centre: tuple[float, float] = (0.5, 0.5)
    width: float = 0.7
    speed: tuple[float, float] = (0.02, 0.0)
    motion: Callable[[float], tuple[float, float]] | None = None

    def frame(self, t: float, size: tuple[int, int], shift: tuple[float, float] = (0.0, 0.0)
              ) -> RGB:
        """The window at ``t`` seconds into the shot, resampled to ``size`` (w, h) pixels,
        moved by ``shift`` output pixels; RGB uint8, shape (h, w, 3)."""
        ph, pw = self.picture.shape[:2]
        w, h = size
        s = self.width * pw / w  # photograph pixels per output pixel
        dx, dy = (self.motion(t) if self.motion is not None
                  else (self.speed[0] * t, self.speed[1] * t))
        cx = self.centre[0] * pw + dx * self.width * pw + shift[0] * s
        cy = self.centre[1] * ph + dy * self.width * pw + shift[1] * s
        m = np.array([[s, 0.0, cx - s * (w - 1) / 2], [0.0, s, cy - s * (h - 1) / 2]])
        return cv2.warpAffine(self.picture, m, (w, h), flags=cv2.INTER_LINEAR
                              | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT)


@dataclass(frozen=True)
class Clip:
    """A clip's recipe: shots in order, each joined to the one before by a cut or a dissolve.

    Attributes
    ----------
    shots : sequence of Shot
        The shots; the clip lasts the sum of their lengths.
    dissolves : sequence of float
        For each join (one fewer than shots): 0 for a hard cut, else the dissolve's length in
        seconds, centred on the join.
    fps : int
        Frames per second.
    noise : float
        Standard deviation of the per-frame Gaussian noise (0..255 scale).
    gain : callable, optional
        ``gain(t) -> (multiplier, offset)`` of the brightness at ``t`` seconds (flash,
        exposure).
    shake : float
        Camera shake: each frame's window jolts by up to this fraction of the clip's width
        (uniform, fresh every frame).
    seed : int
        Seed of the noise and the shake.
    name : str
        Name for the benchmark's table and file names.
    """

    shots: Sequence[Shot]
    dissolves: Sequence[float] = ()
    fps: int = 25
    noise: float = 3.0
    gain: Callable[[float], tuple[float, float]] | None = None
    shake: float = 0.0
    seed: int = 0
    name: str = field(default="clip")

    @property
    def frame_count(self) -> int:
        return round(sum(s.seconds for s in self.shots) * self.fps)

    @property
    def cuts(self) -> list[int]:
        """The frame indices of the hard cuts (each cut's first frame of the new shot)."""
        out, t = [], 0.0
        for shot, d in zip(self.shots[:-1], self.dissolves or [0.0] * len(self.shots),
                           strict=False):
            t += shot.seconds
            if d == 0:  # the first frame whose time is at or after the join
                out.append(math.ceil(t * self.fps - 1e-9))
        return out

    def frames(self, size: tuple[int, int]) -> list[RGB]:
        """Every frame, RGB uint8 of shape (h, w, 3)."""
        rng = np.random.default_rng(self.seed)
        starts = np.cumsum([0.0, *[s.seconds for s in self.shots]])
        diss = list(self.dissolves) or [0.0] * (len(self.shots) - 1)
        # Noise: each frame takes a window, at a random offset, of one field a little
        # larger than the picture (a fresh field per frame costs 40 ms at 1080p).
        w, h = size
        bank = np.empty((h + 64, w + 64, 3), np.int16)
        cv2.setRNGSeed(self.seed)
        cv2.randn(bank, 0.0, self.noise)
        out = []
        for i in range(self.frame_count):
            t = i / self.fps
            k = int(np.searchsorted(starts, t, side="right") - 1)
            k = min(k, len(self.shots) - 1)
            j = self.shake * size[0]
            shift = ((rng.uniform(-1, 1) * j, rng.uniform(-1, 1) * j)
                     if self.shake else (0.0, 0.0))
            img = self.shots[k].frame(t - starts[k], size, shift)
            # A dissolve centred on a join blends the two shots around it (each shot's
            # picture extended past its end at the same pan speed).
            for j, d in enumerate(diss):
                if d > 0 and abs(t - starts[j + 1]) < d / 2:
                    a = self.shots[j].frame(t - starts[j], size, shift).astype(np.float32)
                    b = self.shots[j + 1].frame(t - starts[j + 1], size, shift)
                    wb = (t - starts[j + 1] + d / 2) / d
                    img = np.clip((1 - wb) * a + wb * b + 0.5, 0, 255).astype(np.uint8)
            if self.gain is not None:
                mul, add = self.gain(t)
                img = cv2.convertScaleAbs(img, alpha=mul, beta=add)
            if self.noise:
                dy, dx = rng.integers(0, 64, 2)
                img = cv2.add(img, bank[dy:dy + h, dx:dx + w], dtype=cv2.CV_8U)
            out.append(img)
        return out

    def write(self, path: Path, size: tuple[int, int]) -> Path:
        """Encode the clip with libx264 (CRF 18, ultrafast, yuv420p) to ``path``."""
        return write_h264(path, self.frames(size), self.fps)


def write_h264(path: Path, frames: Sequence[RGB], fps: int) -> Path:
    """Write RGB frames as an H.264 file (CRF 18, ultrafast, one thread)."""
    return write_frames(path, frames, fps, "libx264", {"crf": "18", "preset": "ultrafast"},
                        threads=1)


# -- the clips ---------------------------------------------------------------------------------
def similar_cut(seconds: float = 4.0, fps: int = 25) -> Clip:
    """The issue's case: a hard cut at exactly 3.0 s between two framings of the same
    real scene (the rocket on its pad, a closer and a wider window), both panning slowly:
    at 64×36 the grey thumbnail changes by about 6–7% of full scale across the cut and the
    grey histograms' Bhattacharyya distance is about 0.2."""
    rocket = photo("rocket")
    return Clip([Shot(rocket, 3.0, (0.3, 0.5), 0.6, (0.02, 0.0)),
                 Shot(rocket, seconds - 3.0, (0.55, 0.5), 0.72, (-0.02, 0.0))],
                fps=fps, name="similar_cut")


def photo_cuts(fps: int = 25) -> Clip:
    """Four shots of different photographs of similar tone joined by hard cuts
    (at 1.5, 3.0 and 4.5 s): the coffee cup, the cat, the astronaut, the rocket."""
    return Clip([Shot(photo("coffee"), 1.5, (0.5, 0.5), 0.8, (0.03, 0.0)),
                 Shot(photo("chelsea"), 1.5, (0.5, 0.5), 0.8, (-0.03, 0.01)),
                 Shot(photo("astronaut"), 1.5, (0.5, 0.45), 0.7, (0.0, 0.03)),
                 Shot(photo("rocket"), 1.5, (0.5, 0.5), 0.7, (0.03, 0.0))],
                fps=fps, name="photo_cuts")


def dissolve(fps: int = 25) -> Clip:
    """A 1 s dissolve (centred on 2.0 s) from the coffee cup to the cat; no cut."""
    return Clip([Shot(photo("coffee"), 2.0, (0.5, 0.5), 0.8, (0.03, 0.0)),
                 Shot(photo("chelsea"), 2.0, (0.5, 0.5), 0.8, (-0.03, 0.0))],
                dissolves=[1.0], fps=fps, name="dissolve")


def similar_dissolve(fps: int = 25) -> Clip:
    """A 0.5 s dissolve between the two framings of :func:`similar_cut`; no cut."""
    rocket = photo("rocket")
    return Clip([Shot(rocket, 2.0, (0.3, 0.5), 0.6, (0.02, 0.0)),
                 Shot(rocket, 2.0, (0.5, 0.5), 0.8, (-0.02, 0.0))],
                dissolves=[0.5], fps=fps, name="similar_dissolve")


def fast_pan(fps: int = 25) -> Clip:
    """A fast pan over the astronaut (a third of the window's width per second, starting
    from rest after 1 s and stopping again at 3 s); no cut."""
    def motion(t: float) -> tuple[float, float]:
        u = min(max(t - 1.0, 0.0), 2.0)
        return 0.33 * u, 0.03 * u

    return Clip([Shot(photo("astronaut"), 4.0, (0.3, 0.5), 0.5, motion=motion)], fps=fps,
                name="fast_pan")


def flash(fps: int = 25) -> Clip:
    """A flash (three frames at 1.0 s brightened ×1.8 + 40) and, at 2.5 s, an exposure
    step (×1.4 from then on) in one shot of the coffee cup; no cut."""
    def gain(t: float) -> tuple[float, float]:
        if 1.0 <= t < 1.0 + 3 / fps:
            return 1.8, 40.0
        return (1.4, 0.0) if t >= 2.5 else (1.0, 0.0)

    return Clip([Shot(photo("coffee"), 4.0, (0.5, 0.5), 0.7, (0.02, 0.0))], fps=fps,
                gain=gain, name="flash")


def shake(fps: int = 25) -> Clip:
    """Hand-held shake: the cat's window jolts by up to 2% of the width every frame; no cut."""
    return Clip([Shot(photo("chelsea"), 4.0, (0.5, 0.5), 0.7, (0.02, 0.0))], fps=fps,
                shake=0.02, name="shake", seed=3)


def all_clips(fps: int = 25) -> list[Clip]:
    """Every clip above."""
    return [similar_cut(fps=fps), photo_cuts(fps), dissolve(fps), similar_dissolve(fps),
            fast_pan(fps), flash(fps), shake(fps)]


def thumbnail_change(a: RGB, b: RGB) -> tuple[float, float]:
    """The old detector's two measures between two RGB frames: the mean absolute change of
    64×36 grey thumbnails (fraction of full scale) and the Bhattacharyya distance of their
    32-bin grey histograms."""
    def th(img: RGB) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        g = cv2.cvtColor(cv2.resize(img, (64, 36), interpolation=cv2.INTER_AREA),
                         cv2.COLOR_RGB2GRAY)
        h = cv2.calcHist([g], [0], None, [32], [0, 256])
        cv2.normalize(h, h)
        return g, h

    (ga, ha), (gb, hb) = th(a), th(b)
    mad = float(np.mean(np.abs(ga.astype(np.int16) - gb))) / 255.0
    return mad, float(cv2.compareHist(ha, hb, cv2.HISTCMP_BHATTACHARYYA))

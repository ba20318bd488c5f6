"""The detectors' evaluation set (issue 20): pictures with known boxes, and the scoring.

Two parts:

- **Synthetic, generated here** (fixed seed, numpy + OpenCV, nothing downloaded):
  real face crops (the 100 faces of scikit-image's ``lfw_subset`` and the astronaut's
  face) pasted as *planar billboards* facing the camera into a wide (130°) perspective
  picture, anywhere up to its margins, where perspective stretches them up to about
  2× radially; then the picture is converted to the stereographic picture (λ = 0) with
  the library's own grid, which is what the plan analyses for compact objects. Each face
  is 3–15 % of the analysis picture's width (log-uniform) *there*. The true box is the
  billboard's outline mapped exactly (:meth:`ViewTransform.forward`). Backgrounds: a
  rendered room (:mod:`zbvideo.synth`) and three real photographs (scikit-image's coffee,
  rocket and cat). :func:`sphere_scene` is the 150° scene with three spheres (two
  touching, one at the margin).
- **Real pictures with hand-marked boxes**: ``tests/fixtures/eval/boxes.json`` (the
  pictures beside it and scikit-image's; licences in the README there).

Matching: a detection matches a true box of its kind when their IoU is at least
:data:`IOU` (0.3), one to one, greedily by IoU; an unmatched detection inside an
``ignore`` box counts neither way, any other is a false positive.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from zbvideo.geometry.camera import Camera
from zbvideo.geometry.projection import LambdaField
from zbvideo.geometry.transform import ViewTransform
from zbvideo.maps.static import build_grid
from zbvideo.settings import apply_grid
from zbvideo.synth import Plank, Scene, Sphere, Wall
from zbvideo.warp import Interp

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "eval"
#: Least IoU of a match.
IOU = 0.3

Box = tuple[float, float, float, float]


@dataclass
class EvalPicture:
    """One picture of the set.

    Attributes
    ----------
    name : str
    image : numpy.ndarray of uint8, shape (H, W, 3)
        BGR.
    valid : numpy.ndarray of uint8, shape (H, W)
        Nonzero where the picture shows the scene.
    truth : dict of str to list of Box
        True boxes ``(x, y, w, h)`` in pixels by kind (``face``, ``blob``, ``person``).
    kinds : tuple of str
        The detectors scored on it.
    ignore : list of Box
        Where an unmatched detection counts neither way.
    """

    name: str
    image: NDArray[np.uint8]
    valid: NDArray[np.uint8]
    truth: dict[str, list[Box]]
    kinds: tuple[str, ...]
    ignore: list[Box] = field(default_factory=list)


# -- geometry --------------------------------------------------------------------------------
@functools.lru_cache(maxsize=4)
def _stereo(width: int, height: int, hfov: float) -> tuple[Camera, ViewTransform, object]:
    cam = Camera.from_hfov(width, height, hfov)
    tf = ViewTransform(cam, LambdaField.constant(0.0))
    return cam, tf, build_grid(tf)


def to_stereographic(persp: NDArray[np.uint8], hfov: float) -> NDArray[np.uint8]:
    """A perspective picture of ``hfov`` degrees as its stereographic picture (λ = 0,
    corner framing, same size)."""
    h, w = persp.shape[:2]
    _, _, grid = _stereo(w, h, hfov)
    return apply_grid(persp, grid, Interp.LINEAR)


def _outline_box(tf: ViewTransform, u: NDArray[np.float64], v: NDArray[np.float64]) -> Box:
    i, j = tf.forward(u, v)
    return (float(i.min()), float(j.min()), float(i.max() - i.min()), float(j.max() - j.min()))


def _billboard(cam: Camera, d: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    """Perspective pixels of the corners (tl, tr, br, bl) of a square billboard of
    half-side ``s`` at unit distance along ``d``, facing the camera."""
    e1 = np.array([d[2], 0.0, -d[0]])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    e2 /= np.linalg.norm(e2)
    pts = [d + s * (a * e1 + b * e2) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return np.array([[cam.cx + cam.fx * p[0] / p[2], cam.cy + cam.fy * p[1] / p[2]]
                     for p in pts])


def _edge_points(quad: NDArray[np.float64], n: int = 24) -> tuple[NDArray, NDArray]:
    t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
    pts = np.concatenate([quad[k] + (quad[(k + 1) % 4] - quad[k]) * t for k in range(4)])
    return pts[:, 0], pts[:, 1]


# -- sources ---------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def face_crops() -> tuple[NDArray[np.uint8], ...]:
    """The face crops (BGR uint8, square, the face filling it): scikit-image's 100
    ``lfw_subset`` faces (25 px, grey) and the astronaut's face (95 px, colour)."""
    from skimage import data

    lfw = data.lfw_subset()[:100]
    crops = [cv2.cvtColor((f * 255).round().astype(np.uint8), cv2.COLOR_GRAY2BGR)
             for f in lfw]
    crops.append(np.ascontiguousarray(data.astronaut()[66:161, 177:272, ::-1]))
    return tuple(crops)


@functools.lru_cache(maxsize=2)
def room(width: int = 640, height: int = 360, hfov: float = 130.0) -> NDArray[np.uint8]:
    """The rendered room of the face pictures' backgrounds (checker wall with grid lines,
    striped floor and ceiling), perspective, BGR uint8, no object in it."""
    scene = Scene((), wall=Wall(z=4.0), planks=(Plank(1.2, (1.5, 2.2, 3.5)),
                                               Plank(-1.0, (1.4, 2.0, 3.2))))
    return np.ascontiguousarray(scene.render(width, height, hfov, ss=1).image[:, :, ::-1])


def _background(index: int, rng: np.random.Generator, width: int, height: int,
                hfov: float) -> NDArray[np.uint8]:
    """The rendered room (every fourth picture) or a random crop (half to all of each
    side, flipped at random) of one of three real photographs."""
    from skimage import data

    if index % 4 == 0:
        return room(width, height, hfov).copy()
    photo = (data.coffee, data.rocket, data.chelsea)[index % 4 - 1]()[:, :, ::-1]
    h, w = photo.shape[:2]
    cw, ch = int(w * rng.uniform(0.5, 1.0)), int(h * rng.uniform(0.5, 1.0))
    x0, y0 = int(rng.integers(0, w - cw + 1)), int(rng.integers(0, h - ch + 1))
    crop = photo[y0:y0 + ch, x0:x0 + cw]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    return cv2.resize(np.ascontiguousarray(crop), (width, height),
                      interpolation=cv2.INTER_AREA)


def _overlaps(b: Box, boxes: list[Box], pad: float) -> bool:
    return any(b[0] - pad < o[0] + o[2] and o[0] - pad < b[0] + b[2]
               and b[1] - pad < o[1] + o[3] and o[1] - pad < b[1] + b[3] for o in boxes)


def face_pictures(count: int = 30, seed: int = 20, width: int = 640, height: int = 360,
                  hfov: float = 130.0, per_picture: int = 2,
                  fractions: tuple[float, float] = (0.03, 0.15)) -> list[EvalPicture]:
    """Stereographic pictures (λ = 0) of ``hfov``° perspective scenes with real faces
    pasted as billboards (see the module's docstring).

    Parameters
    ----------
    count : int
        Pictures.
    seed : int
        Of the generator (fixed: the same set every run).
    width, height : int
        Picture size in pixels.
    hfov : float
        Horizontal field of view of the perspective picture, degrees.
    per_picture : int
        Faces per picture (fewer where they do not fit without overlapping).
    fractions : (float, float)
        Face widths in the stereographic picture, as fractions of its width.

    Returns
    -------
    list of EvalPicture
    """
    rng = np.random.default_rng(seed)
    cam, tf, _ = _stereo(width, height, hfov)
    crops = face_crops()
    out = []
    for n in range(count):
        persp = _background(n, rng, width, height, hfov)
        boxes: list[Box] = []
        for _ in range(per_picture):
            frac = math.exp(rng.uniform(math.log(fractions[0]), math.log(fractions[1])))
            target = frac * width
            crop = crops[int(rng.integers(len(crops)))]
            for _try in range(20):
                p = rng.uniform(target / 2 + 4, width - target / 2 - 4)
                q = rng.uniform(target / 2 + 4, height - target / 2 - 4)
                u, v = tf.source_coords(np.array([p]), np.array([q]))
                d = np.array([(u[0, 0] - cam.cx) / cam.fx, (v[0, 0] - cam.cy) / cam.fy, 1.0])
                d /= np.linalg.norm(d)
                s = 0.5 * target / cam.fx
                for _fit in range(3):  # the box's width in the stereographic picture
                    quad = _billboard(cam, d, s)
                    box = _outline_box(tf, *_edge_points(quad))
                    s *= target / box[2]
                quad = _billboard(cam, d, s)
                box = _outline_box(tf, *_edge_points(quad))
                inside = (box[0] >= 4 and box[1] >= 4 and box[0] + box[2] <= width - 5
                          and box[1] + box[3] <= height - 5)
                if inside and not _overlaps(box, boxes, 4.0):
                    break
            else:
                continue
            big = cv2.resize(crop, (math.ceil(box[2] * 2),) * 2,
                             interpolation=cv2.INTER_CUBIC)
            k = big.shape[0]
            src = np.float32([[-0.5, -0.5], [k - 0.5, -0.5], [k - 0.5, k - 0.5], [-0.5, k - 0.5]])
            m = cv2.getPerspectiveTransform(src, quad.astype(np.float32))
            warped = cv2.warpPerspective(big, m, (width, height), flags=cv2.INTER_AREA)
            mask = cv2.warpPerspective(np.full(big.shape[:2], 255, np.uint8), m,
                                       (width, height), flags=cv2.INTER_LINEAR)
            a = (mask.astype(np.float32) / 255.0)[:, :, None]
            persp = (persp * (1 - a) + warped * a).round().astype(np.uint8)
            boxes.append(box)
        img = to_stereographic(persp, hfov)
        out.append(EvalPicture(f"faces-{n:02d}", img, np.full((height, width), 255, np.uint8),
                               {"face": boxes}, ("face",)))
    return out


def sphere_scene(width: int = 640, height: int = 360, hfov: float = 150.0,
                 stereographic: bool = True) -> EvalPicture:
    """Three spheres and no lines in a ``hfov``° picture: two of one colour touching
    (one region), one near the right margin (elongated about 2.2× in the perspective
    picture). ``stereographic``: the λ = 0 picture the plan analyses; else the
    perspective picture."""
    col = (0.85, 0.2, 0.15)
    a = Sphere.at_direction(-25.0, 0.0, 3.0, 0.45, col)
    # Touching: angular radii add up to the angle between the centres.
    ra = math.degrees(math.asin(0.45 / 3.0))
    rb = math.degrees(math.asin(0.4 / 3.2))
    b = Sphere.at_direction(-25.0 + ra + rb - 0.5, 0.0, 3.2, 0.4, col)
    c = Sphere.at_direction(60.0, -5.0, 3.0, 0.4, (0.15, 0.35, 0.85))
    scene = Scene((a, b, c), wall=Wall(z=5.0, line_width=0.0, checker=False,
                                      colour=(0.7, 0.7, 0.68)), shaded=True)
    r = scene.render(width, height, hfov, ss=2, coverage=True)
    img = np.ascontiguousarray(r.image[:, :, ::-1])
    cov = r.coverage
    assert cov is not None
    if stereographic:
        img = to_stereographic(img, hfov)
        _, _, grid = _stereo(width, height, hfov)
        cov = np.stack([apply_grid(np.ascontiguousarray(c_), grid, Interp.LINEAR)
                        for c_ in cov])
    boxes = []
    for c_ in cov:
        ys, xs = np.nonzero(c_ > 0.5)
        boxes.append((float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1),
                      float(ys.max() - ys.min() + 1)))
    return EvalPicture("spheres-150" + ("-stereo" if stereographic else "-persp"), img,
                       np.full((height, width), 255, np.uint8), {"blob": boxes}, ("blob",))


def real_pictures() -> list[EvalPicture]:
    """The hand-marked real pictures (``fixtures/eval/boxes.json``)."""
    from skimage import data

    spec = json.loads((FIXTURES / "boxes.json").read_text())
    out = []
    for p in spec["pictures"]:
        if p["source"] == "file":
            img = cv2.imread(str(FIXTURES / p["name"]), cv2.IMREAD_COLOR)
        else:
            img = np.ascontiguousarray(getattr(data, p["name"])()[:, :, ::-1])
        truth = {"face": [tuple(b) for b in p.get("faces", [])],
                 "blob": [tuple(b) for b in p.get("objects", [])],
                 "person": [tuple(b) for b in p.get("people", [])]}
        out.append(EvalPicture(p["name"], img, np.full(img.shape[:2], 255, np.uint8),
                               truth, tuple(p["kinds"]), [tuple(b) for b in p["ignore"]]))
    return out


# -- scoring ---------------------------------------------------------------------------------
def iou(a: Box, b: Box) -> float:
    """Intersection over union of two ``(x, y, w, h)`` boxes."""
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def match(found: list[Box], truth: list[Box], ignore: list[Box] = ()
          ) -> tuple[int, int, int]:
    """True positives, false positives and misses of ``found`` against ``truth``."""
    pairs = sorted(((iou(f, t), i, j) for i, f in enumerate(found)
                    for j, t in enumerate(truth)), reverse=True)
    used_f: set[int] = set()
    used_t: set[int] = set()
    for v, i, j in pairs:
        if v < IOU:
            break
        if i not in used_f and j not in used_t:
            used_f.add(i)
            used_t.add(j)
    fp = 0
    for i, f in enumerate(found):
        if i in used_f:
            continue
        cx, cy = f[0] + f[2] / 2, f[1] + f[3] / 2
        if not any(g[0] <= cx <= g[0] + g[2] and g[1] <= cy <= g[1] + g[3] for g in ignore):
            fp += 1
    tp = len(used_f)
    return tp, fp, len(truth) - tp


@dataclass
class Score:
    """Counts of one detector over a set, and its time."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    pictures: int = 0

    @property
    def recall(self) -> float:
        return self.tp / max(1, self.tp + self.fn)

    @property
    def precision(self) -> float:
        return self.tp / max(1, self.tp + self.fp)

    @property
    def ms(self) -> float:
        """Wall-clock milliseconds per picture."""
        return 1000.0 * self.seconds / max(1, self.pictures)

    @property
    def cpu_ms(self) -> float:
        """CPU milliseconds per picture (all threads; a loaded machine's wall clock
        says little)."""
        return 1000.0 * self.cpu_seconds / max(1, self.pictures)


def evaluate(pictures: list[EvalPicture], kind: str) -> Score:
    """Run the ``kind`` detector (``face``, ``blob`` or ``person``) on the pictures
    scored for it and count its matches."""
    import time

    from zbvideo.plan import detect

    fn = {"face": detect.faces, "blob": detect.blobs, "person": detect.people}[kind]
    s = Score()
    for p in pictures:
        if kind not in p.kinds:
            continue
        t, c = time.perf_counter(), time.process_time()
        found = fn(p.image, p.valid)
        s.seconds += time.perf_counter() - t
        s.cpu_seconds += time.process_time() - c
        s.pictures += 1
        tp, fp, fn_ = match([d.box for d in found], p.truth.get(kind, []), p.ignore)
        s.tp, s.fp, s.fn = s.tp + tp, s.fp + fp, s.fn + fn_
    return s

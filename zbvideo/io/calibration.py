"""Read lens calibrations people already have: Gyroflow, OpenCV/ROS, Kalibr, OCamCalib.

Files are recognised by their content, never by their extension:

* a **Kalibr camchain** (YAML with ``cam0``, ``cam1`` ... each holding
  ``camera_model``, ``intrinsics``, ``distortion_model``, ``distortion_coeffs``
  and ``resolution``): ``pinhole-radtan``, ``pinhole-equidistant``,
  ``pinhole-none``, ``ds-none``, ``eucm-none`` and ``omni-none`` (the unified
  model, read as EUCM with β = 1). ``cam0`` is used unless the path ends in
  ``#camN`` (``camchain.yaml#cam1``);
* an **OCamCalib** ``calib_results.txt`` (direct polynomial, inverse
  polynomial, centre row and column, affine ``c d e``, height and width):
  Scaramuzza's model (``ocam``);
* a **ROS camera_info** YAML is an OpenCV-style file (below), parsed with PyYAML;

* a JSON object with ``fisheye_params`` or ``calib_dimension`` is a
  **Gyroflow lens profile**: ``calib_dimension {w, h}``, and
  ``fisheye_params {camera_matrix, distortion_coeffs}`` (OpenCV fisheye,
  Kannala–Brandt), or ``calib_params`` when ``use_opencv_standard`` is true
  (OpenCV's standard radial-tangential model). ``compatible_settings[].crop``
  factors are kept per size (see :meth:`Calibration.crop_for`);
* anything else is read with OpenCV's ``cv2.FileStorage`` (YAML, JSON or XML):
  ``camera_matrix`` (3×3), ``distortion_coefficients`` (4, 5 or 8 values;
  ``dist_coeffs`` and ``distortion_coeffs`` are accepted too), ``image_width``
  and ``image_height`` (the size the calibration was made at), and
  ``distortion_model``: a registered lens model's name or alias (ROS's
  ``equidistant``, ``plumb_bob`` and ``rational_polynomial`` are understood).
  Without ``distortion_model`` the model is the one that takes that many
  coefficients; a count several models take (four: fisheye k1..k4 or radtan
  k1,k2,p1,p2) is refused unless ``model`` is given.
  Matrices may be ``!!opencv-matrix`` nodes, ROS-style ``{rows, cols, data}``
  maps or plain sequences.

A file that names a model (``distortion_model``, Kalibr's ``camera_model``) is read
with that model; ``model`` (``--lens-model``) may only choose one for a file
that names none. A model zbvideo lacks is refused, naming it and the ones it has.

Every problem (missing key, wrong matrix size, NaN, a model that folds back
inside the frame ...) raises :class:`~zbvideo.errors.InputFileError` or
:class:`~zbvideo.errors.GeometryError` naming the file and the key.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from zbvideo.configfile import MAX_CONFIG_INT, parse_json, read_config_text
from zbvideo.errors import ConfigError, GeometryError, InputFileError, ZbVideoError
from zbvideo.geometry.lens import (
    Calibration,
    Lens,
    LensModel,
    file_model,
    file_model_names,
    model_class,
    model_names,
)
from zbvideo.io.output import check_input

__all__ = ["MAX_COEFFICIENT", "MAX_FOCAL_SIDES", "MAX_LENS_BYTES", "MAX_LENS_NUMBERS",
           "MAX_OCAM_TERMS", "calibration_file", "load_calibration"]

_DIST_KEYS = ("distortion_coefficients", "dist_coeffs", "distortion_coeffs")

#: Largest lens file read, bytes: a calibration is a few kilobytes (Gyroflow's profiles, the
#: largest, about 20 KB); YAML and OCamCalib text are parsed in Python, whose work grows with
#: the size (a 12 MB camchain of 3 million coefficients took two minutes and 2.4 GB).
MAX_LENS_BYTES = 1 << 20

#: Most numbers a lens file may hold (the largest Gyroflow profile has about 1100), counted
#: before the file is parsed.
MAX_LENS_NUMBERS = 20_000
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")

#: Largest magnitude of a distortion coefficient or polynomial term (real ones are below
#: 1e3; OCamCalib's a0 is minus the focal length in pixels).
MAX_COEFFICIENT = 1e8

#: Most terms of an OCamCalib polynomial (OCamCalib fits up to degree 12 or so).
MAX_OCAM_TERMS = 32

#: Largest focal length a calibration may state, in multiples of its picture's larger side
#: (1e4: a field of view of 0.006°, far narrower than any lens).
MAX_FOCAL_SIDES = 1e4


def load_calibration(path: str | os.PathLike[str], model: str | None = None) -> Calibration:
    """Read a lens calibration file.

    Parameters
    ----------
    path : path
        A Gyroflow lens profile (JSON), an OpenCV FileStorage or ROS camera_info
        file (YAML/JSON/XML), a Kalibr camchain (YAML; ``FILE#camN`` picks a
        camera other than ``cam0``) or an OCamCalib ``calib_results.txt``.
    model : str, optional
        A lens model's name or alias (``fisheye``, ``radtan``, ...; see
        :func:`~zbvideo.geometry.lens.model_names`) for a file that names
        none (``--lens-model``); refused if the file names another.

    Returns
    -------
    Calibration
        The lens at its calibration size, plus any per-size crop factors.

    Raises
    ------
    InputFileError
        If the file is missing, unreadable, or not a calibration.
    GeometryError
        If the values are unusable (wrong sizes, NaN, non-increasing model).
    """
    path, camera = _split_camera(path)
    p = check_input(path)
    override = model_class(model) if model is not None else None
    # Regular files only, bounded in size, UTF-8 (a BOM is fine): ConfigError naming the file.
    text = read_config_text(p, "lens file", MAX_LENS_BYTES).removeprefix("\ufeff")
    numbers = sum(1 for _ in _NUMBER.finditer(text))  # before any parser's work
    if numbers > MAX_LENS_NUMBERS:
        raise InputFileError(f"holds {numbers} numbers; a lens calibration holds a few "
                             f"hundred (at most {MAX_LENS_NUMBERS} are read): is it the right "
                             "file?", filename=p)
    head = text.lstrip()[:1]
    doc = _plain_yaml(p, text) if head not in ("{", "<", "%") else None
    if isinstance(doc, dict) and _is_kalibr(doc):
        return _kalibr(p, doc, camera or "cam0", override)
    if camera is not None:
        raise InputFileError(f"'#{camera}' picks a camera of a Kalibr camchain, but this is "
                             "not one: drop the suffix", filename=p)
    if _OCAM_MARK.search(text):
        return _ocam(p, text, override)
    if isinstance(doc, dict) and "camera_matrix" in doc:  # ROS camera_info, plain YAML
        return _opencv(p, _JsonNode(doc), override)
    if head == "{":
        doc = _parse_json(p, text)
        if isinstance(doc, dict) and ("fisheye_params" in doc or "calib_dimension" in doc):
            return _gyroflow(p, doc, override)
        if isinstance(doc, dict) and "camera_matrix" in doc:
            return _opencv(p, _JsonNode(doc), override)
        raise InputFileError(
            "JSON without 'fisheye_params'/'calib_dimension' (Gyroflow) or "
            "'camera_matrix' (OpenCV): not a lens calibration", filename=p)
    return _opencv(p, _read_filestorage(p, text), override)


#: A JSON key followed by an integer of more digits than a float holds exactly.
_HUGE_INT = re.compile(r'"([^"\\]{1,64})"\s*:\s*\[?\s*-?\d{17,}')
#: A NaN or infinity outside a string (JSON has none; Python's json module writes them).
_CONSTANT = re.compile(r'[:\[,]\s*(NaN|-?Infinity)\b')
#: A JSON object key.
_KEY = re.compile(r'"([^"\\]{1,64})"\s*:')


def _key_path(text: str, pos: int, key: str) -> str:
    """The dotted path of ``key`` at ``pos`` in JSON text (``calib_dimension.w``)."""
    stack: list[str | None] = []
    last: str | None = None
    for m in re.finditer(r'"((?:[^"\\]|\\.)*)"\s*:|[{}\[\]]', text[:pos]):
        tok = m.group(0)
        if tok in "{[":
            stack.append(last)
            last = None
        elif tok in "}]":
            last = stack.pop() if stack else None
        else:
            last = m.group(1)
    return ".".join([k for k in stack if k] + [key])


def _parse_json(p: Path, text: str) -> Any:
    """The JSON document (:func:`~zbvideo.configfile.parse_json`: no NaN, no huge integers).

    Raises
    ------
    InputFileError
        Not valid JSON, naming the file (and the key of an integer too large).
    """
    try:
        return parse_json(text, str(p), "lens file")
    except ConfigError as exc:
        huge = _HUGE_INT.search(text)
        if huge is not None:
            key = _key_path(text, huge.start(), huge.group(1))
            raise InputFileError(f"'{key}' is an integer too large (more than "
                                 f"{MAX_CONFIG_INT}); give a sensible number", filename=p,
                                 key=key) from None
        const = _CONSTANT.search(text)
        if const is not None:  # Python's json writes NaN: a value problem, named as such
            keys = _KEY.findall(text, 0, const.start())
            key = keys[-1] if keys else None
            where = f"'{key}' holds" if key else "the file holds"
            raise GeometryError(f"{where} {const.group(1)}: NaN or infinite values are not "
                                "usable; fix the calibration", filename=p, key=key) from None
        why = exc.__context__ if isinstance(exc.__context__, ValueError) else exc.message
        raise InputFileError(f"not valid JSON ({why})", filename=p) from None


# -- Gyroflow -----------------------------------------------------------------------------
def _gyroflow(p: Path, doc: dict[str, Any], override: type[LensModel] | None) -> Calibration:
    dim = doc.get("calib_dimension")
    if not isinstance(dim, dict) or "w" not in dim or "h" not in dim:
        raise InputFileError("Gyroflow profile without 'calib_dimension' {w, h}: the "
                             "size the calibration was made at is needed", filename=p)
    width = _int(p, "calib_dimension.w", dim["w"])
    height = _int(p, "calib_dimension.h", dim["h"])
    for key in ("input_horizontal_stretch", "input_vertical_stretch"):
        val = doc.get(key, 1.0)
        if val is not None and _num(p, key, val) != 1.0:
            raise InputFileError(f"'{key}' = {val}: stretched (anamorphic) Gyroflow "
                                 "profiles are not supported", filename=p, key=key)
    name = str(doc.get("distortion_model") or "").lower()
    mid = doc.get("distortion_model_id", 0)
    # Gyroflow's flag for OpenCV's standard model, whose values are under calib_params.
    standard = bool(doc.get("use_opencv_standard")) or name == "opencv_standard"
    found = file_model("gyroflow", "opencv_standard" if standard else name or "opencv_fisheye")
    if found is None or (not standard and mid not in (0, None)):
        raise InputFileError(
            f"Gyroflow distortion model {name or mid!r} is not supported (only "
            f"{' and '.join(file_model_names('gyroflow'))} are)", filename=p)
    if override is not None:
        _agree(p, "Gyroflow profile", name or found.name, found, override)
    key = "calib_params" if standard else "fisheye_params"
    params = doc.get(key)
    if not isinstance(params, dict):
        raise InputFileError(f"Gyroflow profile without '{key}'", filename=p, key=key)
    for k in ("camera_matrix", "distortion_coeffs"):
        if k not in params or params[k] in (None, []):
            raise InputFileError(f"Gyroflow profile without '{key}.{k}'", filename=p)
    kmat = _matrix(p, f"{key}.camera_matrix", params["camera_matrix"], (3, 3))
    dist = _vector(p, f"{key}.distortion_coeffs", params["distortion_coeffs"])
    lens = _lens(p, override or found, width, height, kmat, dist,
                 f"{key}.distortion_coeffs", f"{key}.camera_matrix")
    crops: list[tuple[int, int, float]] = []
    settings = doc.get("compatible_settings") or []
    if not isinstance(settings, list):
        raise InputFileError(f"'compatible_settings' = {settings!r} is not a list of "
                             "{width, height, crop} entries: fix it or remove the key",
                             filename=p, key="compatible_settings")
    for item in settings:
        if isinstance(item, dict) and "width" in item and "height" in item:
            crop = item.get("crop", 1.0)
            crop = 1.0 if crop is None else _num(p, "compatible_settings[].crop", crop)
            crops.append((_int(p, "compatible_settings[].width", item["width"]),
                          _int(p, "compatible_settings[].height", item["height"]), crop))
    return Calibration(lens, tuple(crops))


# -- OpenCV FileStorage ------------------------------------------------------------------------
class _JsonNode:
    """The few FileNode operations used below, over a parsed JSON document."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def get(self, key: str) -> _JsonNode | None:
        if isinstance(self.value, dict) and key in self.value:
            return _JsonNode(self.value[key])
        return None

    def to_python(self) -> Any:
        return self.value


class _CvNode:
    """Wrap ``cv2.FileNode`` with conversion to plain Python values.

    Each node keeps its ``cv2.FileStorage`` alive (nodes of a released storage dangle).
    """

    def __init__(self, node: Any, storage: Any) -> None:
        self.node = node
        self.storage = storage

    def get(self, key: str) -> _CvNode | None:
        if not self.node.isMap():
            return None
        sub = self.node.getNode(key)
        return None if sub.empty() or sub.isNone() else _CvNode(sub, self.storage)

    def to_python(self) -> Any:
        n = self.node
        if n.isMap():
            mat = None
            try:
                mat = n.mat()
            except Exception:  # not an opencv-matrix node
                mat = None
            if mat is not None:
                return {"rows": mat.shape[0], "cols": mat.shape[1] if mat.ndim > 1 else 1,
                        "data": mat.ravel().tolist()}
            return {k: _CvNode(n.getNode(k), self.storage).to_python() for k in n.keys()}
        if n.isSeq():
            return [_CvNode(n.at(i), self.storage).to_python() for i in range(n.size())]
        if n.isString():
            return n.string()
        if n.isInt() or n.isReal():
            return n.real()
        return None


def _read_filestorage(p: Path, text: str) -> _CvNode:
    import cv2

    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        ok = fs.isOpened()
    except (cv2.error, SystemError) as exc:  # SystemError: cv2's parser on arbitrary text
        text_ = str(exc.__cause__ or exc).strip()
        msg = text_.splitlines()[-1].split("error: ", 1)[-1] if text_ else "parse error"
        raise InputFileError(f"not a readable OpenCV YAML/JSON/XML file ({msg})",
                             filename=p) from None
    if not ok:
        raise InputFileError("not a readable OpenCV YAML/JSON/XML file", filename=p)
    return _CvNode(fs.root(), fs)


def _opencv(p: Path, root: _JsonNode | _CvNode, override: type[LensModel] | None) -> Calibration:
    node = root.get("camera_matrix")
    if node is None:
        raise InputFileError("no 'camera_matrix' key: not an OpenCV camera calibration",
                             filename=p)
    kmat = _matrix(p, "camera_matrix", node.to_python(), (3, 3))
    dist_node, dist_key = None, _DIST_KEYS[0]
    for k in _DIST_KEYS:
        dist_node = root.get(k)
        if dist_node is not None:
            dist_key = k
            break
    if dist_node is None:
        raise InputFileError("no 'distortion_coefficients' key (the lens's distortion)",
                             filename=p)
    dist = _vector(p, dist_key, dist_node.to_python())
    size = []
    for k in ("image_width", "image_height"):
        n = root.get(k)
        if n is None:
            raise InputFileError(f"no '{k}' key: the size the calibration was made at is "
                                 "needed to scale it to the footage", filename=p)
        size.append(_int(p, k, n.to_python()))
    m = root.get("distortion_model")
    name = m.to_python() if m is not None else None
    if name is not None and override is not None:
        _agree(p, "distortion_model", name, _opencv_model(p, name, dist.size), override)
    model = override or _opencv_model(p, name, dist.size)
    return Calibration(_lens(p, model, size[0], size[1], kmat, dist, dist_key))


def _opencv_model(p: Path, name: Any, count: int) -> type[LensModel]:
    """The model an OpenCV/ROS file's ``distortion_model`` names, or the one ``count`` fits."""
    known = ", ".join(model_names(parametric=True))
    if name is not None:
        if not isinstance(name, str):
            raise InputFileError(f"'distortion_model' must be a name (one of {known})", filename=p)
        found = file_model("opencv", name, general=True)
        if found is None:
            raise InputFileError(f"'distortion_model' {name!r} is not one of {known}: "
                                 "zbvideo lacks that model; convert the calibration to one "
                                 "of these", filename=p)
        return found
    fits = [c for c in map(model_class, model_names(parametric=True))
            if c.by_count and c.accepts(count)]
    if len(fits) == 1:
        return fits[0]
    if not fits:
        raise InputFileError(f"{count} distortion coefficients fit none of the lens "
                             f"models ({known}): add 'distortion_model' to the file", filename=p)
    which = " or ".join(f"{c.name} ({', '.join(c.param_names[:count])})" for c in fits)
    raise InputFileError(
        f"{count} distortion coefficients could be {which}: add 'distortion_model: "
        f"{fits[0].name}' (or {' or '.join(c.name for c in fits[1:])}) to the file, or pass "
        "--lens-model", filename=p)


# -- value checks --------------------------------------------------------------------------------
def _num(p: Path, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise GeometryError(f"'{key}' = {value!r} is not a number", filename=p, key=key)
    v = float(value)
    if not math.isfinite(v):
        raise GeometryError(f"'{key}' = {value!r} is not a finite number", filename=p, key=key)
    return v


#: Largest picture side, pixels, a calibration may state (far beyond any sensor).
_MAX_SIDE = 1 << 20


def _int(p: Path, key: str, value: Any) -> int:
    v = _num(p, key, value)
    if v != int(v) or not 1 <= v <= _MAX_SIDE:
        raise GeometryError(f"'{key}' = {value!r} must be a positive whole number of pixels "
                            f"(at most {_MAX_SIDE})", filename=p, key=key)
    return int(v)


def _array(p: Path, key: str, value: Any) -> np.ndarray:
    """A ROS/opencv-matrix map ``{rows, cols, data}`` or a (nested) list → float array."""
    if isinstance(value, dict):
        if "data" not in value:
            raise GeometryError(f"'{key}' has no 'data'", filename=p, key=key)
        data = _array(p, key, value["data"]).ravel()
        rows, cols = value.get("rows"), value.get("cols")
        if rows is not None and cols is not None:
            r, c = _int(p, f"{key}.rows", rows), _int(p, f"{key}.cols", cols)
            if r * c != data.size:
                raise GeometryError(f"'{key}' says {r}x{c} but holds {data.size} values",
                                    filename=p, key=key)
            return data.reshape(r, c)
        return data
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise GeometryError(f"'{key}' is not a matrix of numbers", filename=p, key=key) from None
    if arr.dtype != np.float64 or arr.size == 0:
        raise GeometryError(f"'{key}' is empty or not numeric", filename=p, key=key)
    return arr


def _matrix(p: Path, key: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    arr = _array(p, key, value)
    if arr.size == shape[0] * shape[1] and arr.ndim == 1:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise GeometryError(f"'{key}' must be {shape[0]}x{shape[1]}, got "
                            f"{'x'.join(str(s) for s in arr.shape)}", filename=p, key=key)
    if not np.all(np.isfinite(arr)):
        raise GeometryError(f"'{key}' holds NaN or infinite values", filename=p, key=key)
    if arr[0, 1] != 0.0 or arr[1, 0] != 0.0 or arr[2, 0] != 0.0 or arr[2, 1] != 0.0 \
            or arr[2, 2] != 1.0:
        raise GeometryError(f"'{key}' is not a camera matrix [[fx, 0, cx], [0, fy, cy], "
                            "[0, 0, 1]] (skew is not supported)", filename=p, key=key)
    return arr


def _vector(p: Path, key: str, value: Any) -> np.ndarray:
    arr = _array(p, key, value)
    if arr.ndim > 2 or (arr.ndim == 2 and min(arr.shape) != 1):
        raise GeometryError(f"'{key}' must be one row or column of coefficients, got "
                            f"{'x'.join(str(s) for s in arr.shape)}", filename=p, key=key)
    arr = arr.ravel()
    if not np.all(np.isfinite(arr)):
        raise GeometryError(f"'{key}' holds NaN or infinite values", filename=p, key=key)
    return arr


def _coefficients(p: Path, key: str, values: np.ndarray) -> None:
    """Refuse coefficients beyond :data:`MAX_COEFFICIENT` (no real lens has them)."""
    big = np.flatnonzero(np.abs(values) > MAX_COEFFICIENT)
    if big.size:
        raise GeometryError(f"'{key}'[{big[0]}] = {values[big[0]]:g} is beyond ±"
                            f"{MAX_COEFFICIENT:g}: no lens has such a coefficient; fix the "
                            "calibration", filename=p, key=key)


def _parse_model(p: Path, model: type[LensModel], values: list[float], key: str) -> LensModel:
    """``model.parse(values)``, a numerical failure of its checks named as the file's."""
    try:
        return model.parse(values, str(p))
    except ZbVideoError:
        raise
    except (ValueError, ArithmeticError, RuntimeError) as exc:  # scipy's solvers, overflow
        raise GeometryError(f"the {model.name} model of '{key}' cannot be evaluated ("
                            f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}); "
                            "fix the calibration", filename=p, key=key) from None


def _lens(p: Path, model: type[LensModel], width: int, height: int, kmat: np.ndarray,
          dist: np.ndarray, key: str = "distortion_coefficients",
          kkey: str = "camera_matrix") -> Lens:
    _coefficients(p, key, dist)
    top = MAX_FOCAL_SIDES * max(width, height)
    for name, v in (("fx", kmat[0, 0]), ("fy", kmat[1, 1])):
        if not 0 < v <= top:
            raise GeometryError(f"'{kkey}' {name} = {v:g} must be a focal length in pixels "
                                f"above 0 and at most {top:g} ({MAX_FOCAL_SIDES:g} times the "
                                f"{max(width, height)} px side the calibration was made at); "
                                "fix the calibration", filename=p, key=kkey)
    for name, v, side in (("cx", kmat[0, 2], width), ("cy", kmat[1, 2], height)):
        if abs(v) > MAX_FOCAL_SIDES * side:
            raise GeometryError(f"'{kkey}' {name} = {v:g} is far outside the {width}x{height} "
                                "picture the calibration was made at; fix the calibration",
                                filename=p, key=kkey)
    lens_model = _parse_model(p, model, [float(c) for c in dist], key)
    f0 = getattr(lens_model, "f0", None)  # the ocam model fixes its focal length: -a0
    if f0 is not None and not (math.isclose(kmat[0, 0], f0, rel_tol=1e-9)
                               and math.isclose(kmat[1, 1], f0, rel_tol=1e-9)):
        raise GeometryError(f"the ocam model's camera matrix must have fx = fy = -a0 = {f0}, "
                            f"got fx={kmat[0, 0]}, fy={kmat[1, 1]}", filename=p)
    return Lens(lens_model, width, height, float(kmat[0, 0]), float(kmat[1, 1]),
                float(kmat[0, 2]), float(kmat[1, 2]), source=str(p))


# -- the model a file names and --lens-model ---------------------------------------------------
def _agree(p: Path, key: str, named: Any, found: type[LensModel],
           override: type[LensModel]) -> None:
    """Refuse a ``--lens-model`` that contradicts the model the file names."""
    if found is not override:
        raise InputFileError(
            f"{key} {named!r} names the {found.name} model, but --lens-model asks for "
            f"{override.name}: drop --lens-model (it is only for files that name no model) "
            "or use a calibration of that model", filename=p)


# -- plain YAML (Kalibr, ROS) ---------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, also reading ``1e-5`` (no dot: a string in YAML 1.1) as a number.

    Aliases are refused (no calibration writes them; nested ones could expand a small
    file into a huge matrix).
    """

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            err = _AliasError("YAML aliases are not accepted in a lens file")
            err.problem_mark = self.peek_event().start_mark  # type: ignore[attr-defined]
            raise err
        return super().compose_node(parent, index)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


class _AliasError(yaml.YAMLError):
    """A YAML alias (``*name``) in a lens file."""


def _plain_yaml(p: Path, text: str) -> Any:
    """The document of plain YAML text, or None if it is not (OpenCV's dialect, XML ...).

    Raises
    ------
    InputFileError
        The YAML holds an alias (refused, not read another way), naming the line.
    """
    try:
        return yaml.load(text, Loader=_Loader)  # a SafeLoader: plain data only
    except _AliasError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" (line {mark.line + 1})" if mark is not None else ""
        raise InputFileError(f"YAML aliases (*name) are not accepted in a lens file{line}: "
                             "write the values out in full", filename=p) from None
    except (yaml.YAMLError, ValueError, RecursionError):
        return None


_CAMERA = re.compile(r"^cam\d+$")


def _split_camera(path: str | os.PathLike[str]) -> tuple[str | os.PathLike[str], str | None]:
    """``camchain.yaml#cam1`` → (``camchain.yaml``, ``cam1``); other paths as they are."""
    text = os.fspath(path)
    if isinstance(text, str) and "#" in text and not os.path.exists(text):
        base, _, cam = text.rpartition("#")
        if _CAMERA.match(cam):
            return base, cam
    return path, None


def calibration_file(path: str | os.PathLike[str]) -> str:
    """The file a ``--lens`` value reads: ``camchain.yaml#cam1`` → ``camchain.yaml``."""
    return os.fspath(_split_camera(path)[0])


#: Keys of a Kalibr camera entry (a camchain holds them under ``cam0``, ``cam1`` ...).
_KALIBR_CAMERA_KEYS = ("camera_model", "intrinsics", "distortion_model", "distortion_coeffs",
                       "resolution")
#: Keys of a Kalibr camchain besides its cameras.
_KALIBR_CHAIN_KEYS = ("T_cn_cnm1", "T_cam_imu", "cam_overlaps", "rostopic", "timeshift_cam_imu")


def _is_kalibr(doc: dict[Any, Any]) -> bool:
    """A camchain: a ``camN`` key (whatever it holds), or Kalibr's own keys."""
    return any(isinstance(k, str) and (_CAMERA.match(k) or k in _KALIBR_CHAIN_KEYS
                                       or k in _KALIBR_CAMERA_KEYS) for k in doc) \
        and "camera_matrix" not in doc


#: Kalibr's (camera_model, distortion_model) pairs zbvideo reads: model name, intrinsics count.
_KALIBR = {
    ("pinhole", "radtan"): ("radtan", 4),
    ("pinhole", "equidistant"): ("fisheye", 4),
    ("pinhole", "equi"): ("fisheye", 4),
    ("pinhole", "none"): ("pinhole", 4),
    ("ds", "none"): ("ds", 6),
    ("eucm", "none"): ("eucm", 6),
    ("omni", "none"): ("eucm", 5),
}


def _kalibr(p: Path, doc: dict[Any, Any], camera: str,
            override: type[LensModel] | None) -> Calibration:
    """One camera of a Kalibr camchain."""
    cams = sorted(k for k in doc if isinstance(k, str) and _CAMERA.match(k))
    if not cams:
        top = [k for k in _KALIBR_CAMERA_KEYS if k in doc]
        if top:
            raise InputFileError(f"Kalibr camera keys ({', '.join(top)}) at the top level: a "
                                 "camchain holds each camera under cam0:, cam1: ...; indent "
                                 "them under cam0:", filename=p)
        raise InputFileError("Kalibr camchain without a camera (no cam0:, cam1: ...): give "
                             "the camchain that Kalibr wrote with the cameras", filename=p)
    cam = doc.get(camera)
    if camera in doc and not isinstance(cam, dict):
        what = "empty (null)" if cam is None else f"{type(cam).__name__}, not a table"
        raise InputFileError(f"Kalibr camchain's '{camera}' is {what}: it must hold "
                             "camera_model, intrinsics, resolution ...", filename=p, key=camera)
    if not isinstance(cam, dict):
        raise InputFileError(f"Kalibr camchain has no camera {camera!r} (it has "
                             f"{', '.join(cams)}): pick one with FILE#camN", filename=p)
    where = f"{camera}."
    cmodel = str(cam.get("camera_model", "pinhole")).strip().lower()
    dmodel = str(cam.get("distortion_model", "none")).strip().lower()
    supported = ", ".join(sorted({f"{c}-{'equi' if d == 'equidistant' else d}"
                                  for c, d in _KALIBR if d != "equi"}))
    entry = _KALIBR.get((cmodel, dmodel))
    if entry is None:
        raise InputFileError(
            f"{camera}: Kalibr camera model '{cmodel}-{dmodel}' is not supported (zbvideo "
            f"reads {supported}); recalibrate with one of those (e.g. kalibr --models ds-none)",
            filename=p)
    found = model_class(entry[0])
    if override is not None:
        _agree(p, f"{camera} camera model", f"{cmodel}-{dmodel}", found, override)
    for k in ("intrinsics", "resolution"):
        if k not in cam:
            raise InputFileError(f"Kalibr camchain without '{where}{k}'", filename=p,
                                 key=where + k)
    intr = _vector(p, where + "intrinsics", cam["intrinsics"])
    if intr.size != entry[1]:
        raise GeometryError(f"'{where}intrinsics' of a {cmodel} camera must hold {entry[1]} "
                            f"values, got {intr.size}", filename=p, key=where + "intrinsics")
    res = cam["resolution"]
    if not isinstance(res, list) or len(res) != 2:
        raise GeometryError(f"'{where}resolution' must be [width, height]", filename=p,
                            key=where + "resolution")
    width = _int(p, where + "resolution[0]", res[0])
    height = _int(p, where + "resolution[1]", res[1])
    dist_raw = cam.get("distortion_coeffs") or []
    dist = _vector(p, where + "distortion_coeffs", dist_raw) if dist_raw else np.zeros(0)
    fx, fy, cx, cy = (float(v) for v in intr[-4:])
    if cmodel == "ds" or cmodel == "eucm":
        dist = intr[:2]
    elif cmodel == "omni":  # unified model = EUCM with alpha = xi/(1+xi), beta = 1
        xi = float(intr[0])
        if not xi > -1.0:
            raise GeometryError(f"'{where}intrinsics' xi = {xi} must be > -1", filename=p,
                                key=where + "intrinsics")
        dist = np.array([xi / (1.0 + xi), 1.0])
        fx, fy = fx / (1.0 + xi), fy / (1.0 + xi)
    kmat = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    dkey = where + ("distortion_coeffs" if cmodel == "pinhole" else "intrinsics")
    return Calibration(_lens(p, found, width, height, kmat, dist, dkey, where + "intrinsics"))


# -- OCamCalib ------------------------------------------------------------------------------------
_OCAM_MARK = re.compile(r"^\s*#\s*polynomial coefficients for the DIRECT mapping",
                        re.IGNORECASE | re.MULTILINE)


def _ocam(p: Path, text: str, override: type[LensModel] | None) -> Calibration:
    """OCamCalib's ``calib_results.txt``: pol, invpol, centre (row, col), c d e, height width."""
    found = model_class("ocam")
    if override is not None:
        _agree(p, "OCamCalib file", "ocam", found, override)
    rows: list[list[float]] = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            rows.append([float(v) for v in line.split()])
        except ValueError:
            raise InputFileError(f"OCamCalib file line {line[:40]!r} is not a list of "
                                 "numbers", filename=p) from None
    names = ("direct polynomial", "inverse polynomial", "centre", "affine parameters",
             "image size")
    if len(rows) < 5:
        raise InputFileError(f"OCamCalib file without its {names[len(rows)]} (it needs five "
                             "lines of numbers: pol, invpol, centre, c d e, height width)",
                             filename=p)
    pol_line, inv_line, centre, affine, size = rows[:5]
    for key, line in (("direct polynomial", pol_line), ("inverse polynomial", inv_line)):
        if not line:
            raise InputFileError(f"OCamCalib {key}: the line is empty", filename=p)
        count = line[0]
        if not (math.isfinite(count) and 0 <= count <= MAX_OCAM_TERMS and count == int(count)):
            raise InputFileError(f"OCamCalib {key}: the count {count:g} is not a whole number "
                                 f"of terms from 0 to {MAX_OCAM_TERMS}", filename=p, key=key)
        if int(count) != len(line) - 1:
            raise InputFileError(f"OCamCalib {key}: the count {count:g} does not match the "
                                 f"{len(line) - 1} coefficients that follow", filename=p)
    for key, line, n in (("centre", centre, 2), ("affine parameters", affine, 3),
                         ("image size", size, 2)):
        if len(line) != n:
            raise InputFileError(f"OCamCalib {key} must be {n} numbers, got {len(line)}",
                                 filename=p)
    pol = pol_line[1:]
    if not all(math.isfinite(v) for v in (*pol, *centre, *affine)):
        raise GeometryError("OCamCalib file holds NaN or infinite values", filename=p)
    _coefficients(p, "direct polynomial", np.asarray(pol))
    _coefficients(p, "affine parameters", np.asarray(affine))
    height = _int(p, "image size (height)", size[0])
    width = _int(p, "image size (width)", size[1])
    model = _parse_model(p, found, [*affine, *pol], "direct polynomial")
    f0 = float(model.f0)  # type: ignore[attr-defined]
    # Row and column of the centre (0-based, OCamCalib's C convention) → x = column, y = row.
    return Calibration(Lens(model, width, height, f0, f0, float(centre[1]), float(centre[0]),
                            source=str(p)))

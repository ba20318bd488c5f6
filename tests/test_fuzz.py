"""Fuzzing the guarantees (issue 12): hostile config files, flag values and damaged media.

Generated input, checked against what zbvideo promises (README, "Guarantees and exit
statuses"):

* config readers (keyframes, presets, batch job files, lens calibrations) either accept a
  document or raise a zbvideo error naming the file, never another exception;
* ``zbvideo correct`` on hostile flag values (in process, :func:`zbvideo.cli.main.main`)
  returns 0, 1 or 2, never raises; when not 0, nothing exists under the output name and no
  temporary file is left;
* damaged media (byte flips, zeroed spans, truncation of a small FFV1/MKV or H.264/MP4
  clip) under ``--on-corrupt abort`` and ``skip``: the same, and the input file unchanged.

A failure prints one ``zbvideo: error:`` line; other stderr lines may only be zbvideo's
warnings (damage the decoder concealed before the frame that stopped the job).

Sizes are tiny (32x24 pictures, a few frames) and example counts bounded so the module
stays within about a minute on two cores. Values that failed when this module was written
(flag ranges, picture sizes, "--FLAG=--") are fuzzed in their own tests below.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import CliResult
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from media import make_clip

from zbvideo.batch import load_jobs
from zbvideo.errors import ConfigError, GeometryError, InputFileError, ZbVideoError
from zbvideo.io.calibration import load_calibration
from zbvideo.jobspec import OPTIONS
from zbvideo.keyframes import Keyframes
from zbvideo.presets import SECTIONS, SETTINGS, parse_preset


def fuzz(examples: int) -> settings:
    """Bounded examples, no deadline (a first call decodes and encodes), fixtures allowed."""
    return settings(max_examples=examples, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

LENSES = Path(__file__).parent / "fixtures" / "lenses"


# -- generated TOML documents -----------------------------------------------------------------
def _toml_value(v: object) -> str:
    """TOML text of a value (tables and arrays inline; ``nan``/``inf`` as TOML writes them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, _Raw):
        return v.text
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(map(_toml_value, v)) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k), ensure_ascii=False)} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    raise TypeError(type(v))


class _Raw:
    """A TOML literal written as is (dates and times, which have no JSON form)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


def _toml(doc: dict[str, object]) -> str:
    return "".join(f"{json.dumps(str(k), ensure_ascii=False)} = {_toml_value(v)}\n"
                   for k, v in doc.items())


_DATES = [_Raw(t) for t in ("1979-05-27T07:32:00Z", "1979-05-27", "07:32:00",
                            "1979-05-27T00:32:00.999999-07:00")]
_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-5, 400),
    st.integers(min_value=-(10 ** 40), max_value=10 ** 40),
    st.sampled_from([0, -0.0, 1e-300, 5e-324, 1e308, 2 ** 53, 2 ** 53 + 1, 2 ** 63, -1]),
)
_scalars = st.one_of(_numbers, st.booleans(), st.text(max_size=12), st.sampled_from(_DATES))
_values = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)


def _table(keys: tuple[str, ...], value: st.SearchStrategy[object] = _values
           ) -> st.SearchStrategy[dict[str, object]]:
    """Some of ``keys`` (and now and then an unknown one) with hostile values."""
    return st.dictionaries(st.one_of(st.sampled_from(keys), st.text(max_size=8)), value,
                           max_size=len(keys) + 1)


def _damaged_text(docs: st.SearchStrategy[dict[str, object]]) -> st.SearchStrategy[str]:
    """Generated documents, sometimes with random text spliced in (parse errors)."""
    def splice(text: str, junk: str, at: float) -> str:
        i = int(at * len(text))
        return text[:i] + junk + text[i:]

    return st.one_of(
        docs.map(_toml),
        st.builds(splice, docs.map(_toml), st.text(max_size=8), st.floats(0, 1)),
        st.text(max_size=40),
    )


def _only_config_error(call: Callable[[], object], source: str,
                       allowed: tuple[type[ZbVideoError], ...] = (ConfigError,)) -> None:
    try:
        call()
    except allowed as exc:
        assert source in str(exc), f"the message does not name {source}: {exc}"
        assert "\n" not in str(exc).strip(), f"not one line: {exc!r}"


_kf_key = st.one_of(_table(("time", "frame", "lambda", "directions")),
                    st.fixed_dictionaries({"time": _numbers, "lambda": _numbers},
                                          optional={"directions": st.dictionaries(
                                              st.sampled_from(["0", "90", "45.5", "x", "360",
                                                               "1e400", "-90"]), _numbers)}))
_kf_docs = st.fixed_dictionaries({}, optional={
    "schema_version": st.one_of(st.just(1), _values), "smoothing": _numbers,
    "key": st.one_of(st.lists(_kf_key, max_size=4), _values)}) | _table(
        ("schema_version", "smoothing", "key"))


@fuzz(150)
@given(text=_damaged_text(_kf_docs))
def test_keyframe_documents_parse_or_raise_config_error(text: str) -> None:
    _only_config_error(lambda: Keyframes.parse(text, "fuzz-keyframes.toml"),
                       "fuzz-keyframes.toml")


_preset_docs = st.fixed_dictionaries({"schema_version": st.one_of(st.just(1), _values)},
                                     optional={
    "description": _values,
    **{s: st.one_of(_table(keys), _values) for s, keys in SECTIONS.items()},
    "lens": st.one_of(_table(("file", "model", "notes"), st.one_of(st.text(max_size=8),
                                                                   _values)), _values),
})


@fuzz(150)
@given(text=_damaged_text(_preset_docs))
# Found by a local (random) run: a key holding a newline put a line break in the message.
@example(text='"schema_version" = 1\n"camera" = {"\\n" = 9007199254740993}\n')
def test_preset_documents_parse_or_raise_config_error(text: str) -> None:
    _only_config_error(lambda: parse_preset(text, Path("/nonexistent/fuzz-preset.toml")),
                       "fuzz-preset.toml")


@pytest.fixture(scope="module")
def job_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A directory with one tiny clip, a good keyframe file and a lens file."""
    d = tmp_path_factory.mktemp("fuzz_jobs")
    make_clip(d / "a.mkv", codec="ffv1", size=(32, 24), n_frames=2)
    (d / "kf.toml").write_text("[[key]]\ntime = 0\nlambda = 0.3\n")
    (d / "lens.json").write_bytes((LENSES / "GoPro_HERO9_Black_Wide_16by9.json").read_bytes())
    with pytest.MonkeyPatch.context() as mp:  # no user presets
        mp.delenv("ZBVIDEO_PRESETS", raising=False)
        mp.setenv("XDG_CONFIG_HOME", str(d / "xdg"))
        yield d


_paths = st.one_of(st.sampled_from(["a.mkv", "*.mkv", "**/*.mkv", "nope.mkv", ".", "kf.toml",
                                    "lens.json", "/", "out/*", "a.mkv/x", "~nobody/x"]),
                   st.text(max_size=10))
_job_value = st.one_of(_paths, _values)
_job_keys = ("input", "output", "preset", *SETTINGS, *OPTIONS)
_job_table = st.one_of(
    st.fixed_dictionaries({"input": _paths}, optional={
        "output": _paths, "preset": st.one_of(st.sampled_from(
            ["gopro-hero9-wide", "nope", "kf.toml", "a.mkv"]), _paths),
        "keyframes": _paths, "lens": _paths, "hfov": _numbers, "lambda": _numbers,
        "codec": st.sampled_from(["ffv1", "libx264", "nope", ""]), "crf": _numbers,
        "size": st.text(max_size=10), "on_corrupt": _values}),
    _table(_job_keys, _job_value))
_job_docs = st.fixed_dictionaries({"output_dir": st.one_of(st.just("out"), _paths, _values)},
                                  optional={"workers": _numbers,
                                            "job": st.one_of(st.lists(_job_table, max_size=3),
                                                             _values)})


@fuzz(120)
@given(text=_damaged_text(_job_docs))
def test_job_files_plan_or_raise_config_error(job_dir: Path, text: str) -> None:
    path = job_dir / "fuzz-jobs.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _only_config_error(lambda: load_jobs(path), "fuzz-jobs.toml")
    assert not (job_dir / "out").exists()  # planning creates nothing


# -- lens JSON ----------------------------------------------------------------------------------
_lens_numbers = st.one_of(_numbers, st.text(max_size=4), st.none())
_matrixish = st.one_of(
    st.lists(st.lists(_lens_numbers, max_size=4), max_size=4),
    st.lists(_lens_numbers, max_size=10),
    st.fixed_dictionaries({"rows": _lens_numbers, "cols": _lens_numbers,
                           "data": st.lists(_lens_numbers, max_size=10)},
                          optional={"dt": st.sampled_from(["d", "f", "x"])}),
    _values)
_gyroflow = st.fixed_dictionaries({}, optional={
    "calib_dimension": st.one_of(st.fixed_dictionaries({"w": _lens_numbers,
                                                        "h": _lens_numbers}), _values),
    "fisheye_params": st.one_of(st.fixed_dictionaries(
        {}, optional={"camera_matrix": _matrixish, "distortion_coeffs": _matrixish}), _values),
    "calib_params": st.one_of(st.fixed_dictionaries(
        {}, optional={"camera_matrix": _matrixish, "distortion_coeffs": _matrixish}), _values),
    "use_opencv_standard": _values, "distortion_model": _values,
    "distortion_model_id": _values, "input_horizontal_stretch": _lens_numbers,
    "input_vertical_stretch": _lens_numbers,
    # A list (or nothing); any other type is test_lens_compatible_settings_not_a_list.
    "compatible_settings": st.one_of(st.lists(st.one_of(_table(("width", "height", "crop")),
                                                        _values), max_size=3), st.none()),
})
_opencv = st.fixed_dictionaries({"camera_matrix": _matrixish}, optional={
    "distortion_coefficients": _matrixish, "image_width": _lens_numbers,
    "image_height": _lens_numbers, "distortion_model": _values})


def _json(doc: object) -> str:
    return json.dumps(doc, default=str)  # NaN and Infinity as JavaScript writes them


def _lens_text() -> st.SearchStrategy[str]:
    docs = st.one_of(_gyroflow, _opencv)
    good = json.loads((LENSES / "GoPro_HERO9_Black_Wide_16by9.json").read_text())

    def mutate(key: str, value: object) -> str:
        doc = dict(good)
        doc[key] = value
        return _json(doc)

    keys = sorted(k for k in good if k != "compatible_settings")
    return st.one_of(docs.map(_json), st.builds(mutate, st.sampled_from(keys), _values),
                     st.text(max_size=30).map(lambda t: "{" + t))


@fuzz(150)
@given(text=_lens_text())
def test_lens_files_load_or_raise_a_zbvideo_error(tmp_path: Path, text: str) -> None:
    path = tmp_path / "fuzz-lens.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _only_config_error(lambda: load_calibration(path), "fuzz-lens.json",
                       (InputFileError, ConfigError, GeometryError))


@pytest.mark.parametrize("value", [5, 1.0, True])
def test_lens_compatible_settings_not_a_list(tmp_path: Path, value: object) -> None:
    doc = json.loads((LENSES / "GoPro_HERO9_Black_Wide_16by9.json").read_text())
    doc["compatible_settings"] = value
    path = tmp_path / "fuzz-lens.json"
    path.write_text(json.dumps(doc))
    _only_config_error(lambda: load_calibration(path), "fuzz-lens.json",
                       (InputFileError, ConfigError, GeometryError))


# -- correct's flags ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def media(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 32x24 PNG, FFV1/MKV and H.264/MP4 clip (3 frames)."""
    d = tmp_path_factory.mktemp("fuzz_media")
    rng = np.random.default_rng(12)
    cv2.imwrite(str(d / "s.png"), (rng.random((24, 32, 3)) * 255).astype(np.uint8))
    make_clip(d / "c.mkv", codec="ffv1", size=(32, 24), n_frames=3)
    make_clip(d / "c.mp4", size=(32, 24), n_frames=3)
    return {"png": d / "s.png", "mkv": d / "c.mkv", "mp4": d / "c.mp4"}


def _num_text(values: st.SearchStrategy[float | int]) -> st.SearchStrategy[str]:
    return st.one_of(values.map(str), st.sampled_from(["", "x", "1,2", "-", "0x10", "1_0"]),
                     st.text(max_size=6))


_floats = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10 ** 6, 10 ** 6)
_small = st.integers(-3, 200)


def _pair(a: st.SearchStrategy[object], b: st.SearchStrategy[object], sep: str
          ) -> st.SearchStrategy[str]:
    return st.builds(lambda x, y: f"{x}{sep}{y}", a, b)


#: Flag values for the main fuzz test (magnitudes bounded so each example stays fast: huge
#: sizes and crops are tried by the explicit tests further down).
_FLAGS: dict[str, st.SearchStrategy[str]] = {
    "--hfov": _num_text(_floats),
    "--lambda": _num_text(_floats),
    "--lambda-at": st.lists(_pair(st.floats(-720, 720) | st.sampled_from(["x", "nan", "inf"]),
                                  _floats, ":"), max_size=4).map(",".join) | st.text(max_size=8),
    "--zoom": _num_text(st.floats(1e-2, 1e300) | st.sampled_from(
        [0, -1, float("nan"), float("inf"), -1e-300])),
    "--size": _pair(_small, _small, "x") | st.text(max_size=8),
    "--crop": st.builds(lambda x, y, w, h: f"{x},{y},{w},{h}", st.integers(-100, 100),
                        st.integers(-100, 100), _small, _small) | st.text(max_size=8),
    "--crf": _num_text(st.integers(-100, 100)),
    "--interp": st.sampled_from(["nearest", "linear", "cubic", "lanczos", "bogus", ""]),
    "--framing": st.sampled_from(["corners", "fit", "hfov", "fill", "bogus"]),
    "--principal": _pair(st.floats(-64, 96), st.floats(-64, 96), ",")
                   | st.sampled_from(["nan,nan", "inf,0", "1", "a,b", "1,2,3"]),
    "--pixel-aspect": _num_text(st.floats(0.05, 20) | st.sampled_from(
        [0, -1, float("nan"), float("inf")])),
}


def _flags(table: dict[str, st.SearchStrategy[str]]) -> st.SearchStrategy[list[str]]:
    return st.dictionaries(st.sampled_from(sorted(table)), st.just(None), max_size=5).flatmap(
        lambda chosen: st.fixed_dictionaries({k: table[k].filter(lambda v: v != "--")
                                              for k in chosen})).map(
        lambda d: [f"{k}={v}" for k, v in d.items()])


def _leftovers(d: Path) -> list[str]:
    return [p.name for p in d.iterdir() if "zbvideo-part" in p.name]


_run_count = iter(range(10 ** 9))


def _one_error_line(stderr: str, args: object) -> None:
    """A failure says one ``zbvideo: error:`` line; any other line is a warning of ours
    (e.g. damage the decoder concealed before the frame that stopped the job)."""
    lines = stderr.strip().splitlines()
    assert sum(ln.startswith("zbvideo: error: ") for ln in lines) == 1, (args, stderr)
    assert all(ln.startswith(("zbvideo: error: ", "zbvideo: warning: ")) for ln in lines), (
        args, stderr)


def _correct(run_main: Callable[..., CliResult], src: Path, out_dir: Path, ext: str,
             args: list[str]) -> CliResult:
    """Run ``correct`` and check the exit-status and output guarantees."""
    out = out_dir / f"o{next(_run_count)}{ext}"
    r = run_main("correct", src, "-o", out, "--quiet", *args)
    assert r.returncode in (0, 1, 2), (r.returncode, args, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    assert not _leftovers(out_dir), (args, _leftovers(out_dir))
    if r.returncode == 0:
        assert out.is_file(), args
        out.unlink()
    else:
        assert not os.path.lexists(out), (r.returncode, args, r.stderr)
        _one_error_line(r.stderr, args)
    return r


@fuzz(60)
@given(kind=st.sampled_from(["png", "png", "mkv", "mp4"]), args=_flags(_FLAGS))
def test_correct_flags_exit_0_1_or_2_and_leave_nothing_on_failure(
        media: dict[str, Path], tmp_path: Path, run_main: Callable[..., CliResult], kind: str,
        args: list[str]) -> None:
    if not any(a.startswith(("--hfov", "--focal", "--lens")) for a in args):
        args = ["--hfov=120", *args]
    _correct(run_main, media[kind], tmp_path, "." + kind, args)


#: Values found failing today (tracebacks: IndexError, MemoryError, cv2.error, ValueError);
#: other parts of issue 12 fix them. Explicit values, not generated ranges: a size between
#: these extremes (``--crop 0,0,1e9,1e9``: 7.5 GiB per coordinate array) can make a
#: machine swap before anything refuses it, so no such value is generated here.
_OPEN = [
    pytest.param(["--zoom=1e-300"], id="zoom-1e-300"),  # 16: IndexError
    pytest.param(["--size=99999999999999999999x1"], id="size-huge"),  # 9: ValueError
    pytest.param(["--size=32767x2"], id="size-32767"),  # 8: cv2.error (remap limit)
    pytest.param(["--crop=5,5,32767,1"], id="crop-32767"),  # 8: cv2.error
    pytest.param([f"--crop=0,0,{10 ** 25},{10 ** 25}"], id="crop-1e25"),  # 9
]


@pytest.mark.parametrize("args", _OPEN)
def test_correct_flag_values_at_the_limits(media: dict[str, Path], tmp_path: Path,
                                        run_main: Callable[..., CliResult],
                                        args: list[str]) -> None:
    _correct(run_main, media["png"], tmp_path, ".png", ["--hfov=120", *args])


@pytest.mark.parametrize("principal", ["40,12", "-5,12", "16,24", "16,23.9"])
def test_fit_framing_with_the_principal_point_on_or_beyond_an_edge_is_one_line(
        media: dict[str, Path], tmp_path: Path, run_main: Callable[..., CliResult],
        principal: str) -> None:
    """Found by the flags fuzz test: ``fit`` framing raised ValueError (an empty side)."""
    r = _correct(run_main, media["png"], tmp_path, ".png",
                 ["--hfov=120", f"--principal={principal}", "--framing=fit"])
    assert r.returncode == 2 and "principal point" in r.stderr, r.stderr


@pytest.mark.parametrize("flag", ["--hfov", "--zoom", "--lambda", "--interp", "--principal",
                                  "--lambda-at"])
def test_correct_flag_given_a_double_dash(media: dict[str, Path], tmp_path: Path,
                                          run_main: Callable[..., CliResult],
                                          flag: str) -> None:
    r = _correct(run_main, media["png"], tmp_path, ".png", ["--hfov=120", f"{flag}=--"])
    assert r.returncode == 2 and "expected a value, not '--'" in r.stderr, r.stderr


# -- damaged media ------------------------------------------------------------------------------
def _damage(data: bytes, ops: list[tuple[str, float, int]]) -> bytes:
    """Apply byte flips, zeroed spans and a truncation at fractional offsets."""
    buf = bytearray(data)
    for op, at, n in ops:
        if not buf:
            break
        i = min(int(at * len(buf)), len(buf) - 1)
        if op == "flip":
            buf[i] ^= 1 + n % 255
        elif op == "zero":
            buf[i:i + n] = bytes(len(buf[i:i + n]))
        else:  # truncate
            del buf[i:]
    return bytes(buf)


_ops = st.lists(st.tuples(st.sampled_from(["flip", "flip", "zero", "truncate"]),
                          st.floats(0, 1), st.integers(1, 400)), min_size=1, max_size=6)


@fuzz(40)
@given(kind=st.sampled_from(["mkv", "mp4"]), ops=_ops,
       policy=st.sampled_from(["abort", "skip"]))
def test_damaged_media_exit_0_1_or_2_and_never_touch_the_input(
        media: dict[str, Path], tmp_path: Path, run_main: Callable[..., CliResult], kind: str,
        ops: list[tuple[str, float, int]], policy: str) -> None:
    damaged = _damage(media[kind].read_bytes(), ops)
    src = tmp_path / f"in{next(_run_count)}.{kind}"
    src.write_bytes(damaged)
    before = hashlib.sha256(damaged).hexdigest()
    _correct(run_main, src, tmp_path, "." + kind, ["--hfov=120", f"--on-corrupt={policy}"])
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before
    src.unlink()


@pytest.mark.parametrize("kind", ["mkv", "mp4"])
@pytest.mark.parametrize("where", ["container", "stream"])
def test_tags_that_are_not_utf8_are_read_not_a_traceback(
        tmp_path: Path, run_main: Callable[..., CliResult], kind: str, where: str) -> None:
    """Found by the damaged-media fuzz test: one flipped byte in a title tag made PyAV's
    ``av.open`` raise UnicodeDecodeError."""
    clip = tmp_path / f"t.{kind}"
    make_clip(clip, codec="ffv1" if kind == "mkv" else "libx264", size=(32, 24), n_frames=3,
              metadata={"title": "abcdefgh"}, stream_metadata={"title": "ijklmnop"})
    tag = b"abcdefgh" if where == "container" else b"ijklmnop"
    data = clip.read_bytes()
    assert data.count(tag) == 1
    clip.write_bytes(data.replace(tag, tag[:2] + b"\xb0" + tag[3:]))
    before = hashlib.sha256(clip.read_bytes()).hexdigest()
    r = _correct(run_main, clip, tmp_path, f".{kind}", ["--hfov=120"])
    assert r.returncode == 0, r.stderr
    r = run_main("checksum", clip)
    assert r.returncode == 0, r.stderr
    assert hashlib.sha256(clip.read_bytes()).hexdigest() == before

"""Batch job files: parsing, planning outputs, and the resumable manifest.

A job file (TOML)::

    output_dir = "out"            # relative to the job file
    workers = 2                   # optional: local executor processes

    [[job]]
    input = "shoot/*.mp4"         # a path or a glob, relative to the job file
    preset = "gopro-hero9-wide"   # optional; any setting below overrides it
    lambda = 0.2                  # and hfov, keyframes, codec, crf ... (presets.SETTINGS)
    on_corrupt = "skip"           # and correct's other flags, as the job options of
                                  # zbvideo.jobspec.OPTIONS: size, crop, pix_fmt ...

Each input's output is ``output_dir/<input stem><ext>`` (or the job's
``output``, a path inside ``output_dir``, for a single input), with the input's
extension unless the codec cannot live in that container (FFV1 in MP4 gets
``.mkv``, ProRes gets ``.mov``, H.264/H.265 in WebM get ``.mp4``). Outputs
never leave ``output_dir`` and two inputs never share an output name (both
are errors before any work).

The manifest ``output_dir/.zbvideo-batch.json`` records each finished output:
its input's identity (size, modification time), a fingerprint of the settings
(and of the keyframe and lens files they name), the output's size, SHA-256
and frame checksums. A rerun skips an output whose record, input and file all
still match, and redoes every other one.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zbvideo
from zbvideo.batch.manifest import LOCK_NAME, MANIFEST_NAME, file_digest
from zbvideo.color.options import check_job_colors
from zbvideo.configfile import parse_toml, read_config_text, unknown_key
from zbvideo.errors import ConfigError, ZbVideoError
from zbvideo.io.output import TEMP_MARKER
from zbvideo.jobspec import OPTIONS
from zbvideo.presets import check_settings, load_preset, merge_settings

__all__ = [
    "MANIFEST_NAME",
    "BatchPlan",
    "Task",
    "load_jobs",
    "output_name",
]


_TOP = ("output_dir", "workers", "job")
_JOB = ("input", "output", "preset")
_PATH_SETTINGS = ("keyframes", "lens")


_STILL_EXT = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp", ".exr"}
#: codec → (extensions that can hold it, the extension to use otherwise).
_CONTAINERS: dict[str, tuple[frozenset[str], str]] = {
    "ffv1": (frozenset({".mkv", ".nut", ".avi"}), ".mkv"),
    "prores_ks": (frozenset({".mov", ".mkv"}), ".mov"),
    "libx264": (frozenset({".mp4", ".mov", ".mkv", ".ts", ".m2ts", ".nut", ".avi", ".flv"}),
                ".mp4"),
    "libx265": (frozenset({".mp4", ".mov", ".mkv", ".ts", ".m2ts", ".nut"}), ".mp4"),
}


@dataclass(frozen=True)
class Task:
    """One input → one output (picklable: it travels to worker processes).

    Parameters
    ----------
    job : int
        1-based index of the ``[[job]]`` table it comes from.
    input, output : str
        Absolute paths.
    settings : dict
        Typed flat settings (preset merged, paths absolute).
    fingerprint : str
        SHA-256 of the settings, the files they name and the zbvideo version.
    name : str
        The output's path relative to ``output_dir`` (its key in the manifest).
    """

    job: int
    input: str
    output: str
    settings: dict[str, Any] = field(hash=False)
    fingerprint: str = ""
    name: str = ""


@dataclass(frozen=True)
class BatchPlan:
    """A validated job file.

    Attributes
    ----------
    source : Path
        The job file.
    output_dir : Path
        Absolute output directory.
    tasks : tuple of Task
        Every input, in job order then sorted by path.
    workers : int or None
        Processes for the local executor (None: the default).
    """

    source: Path
    output_dir: Path
    tasks: tuple[Task, ...]
    workers: int | None = None


def output_name(src: Path, codec: str | None) -> str:
    """The output file name of an input for a codec (see the module docstring)."""
    ext = src.suffix.lower()
    if ext in _STILL_EXT:
        return src.stem + src.suffix
    if codec in _CONTAINERS:
        ok, fallback = _CONTAINERS[codec]
        if ext not in ok:
            return src.stem + fallback
    return src.stem + src.suffix


def _fingerprint(settings: dict[str, Any]) -> str:
    doc = {k: (v if isinstance(v, int | float | str | None) else repr(v))
           for k, v in sorted(settings.items())}
    from zbvideo.io.calibration import calibration_file  # FILE#cam1: the camchain's digest

    doc["_files"] = {k: file_digest(calibration_file(settings[k]) if k == "lens"
                                    else settings[k])
                     for k in (*_PATH_SETTINGS, "ocio_config")
                     if k in settings and not settings[k].startswith("ocio://")}
    doc["_zbvideo"] = zbvideo.__version__
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def load_jobs(path: str | Path) -> BatchPlan:
    """Read, validate and plan a job file.

    Raises
    ------
    ConfigError
        Naming the file, the ``[[job]]`` index and key, and what is allowed: an
        unknown key, a bad value or preset, an input matching no file, two
        inputs with one output name, an output outside ``output_dir``.
    """
    src = Path(path)
    data = parse_toml(read_config_text(src, "job file"), str(src))
    for k in data:
        if k not in _TOP:
            raise unknown_key(k, _TOP, str(src))
    base = src.resolve().parent
    out_dir = data.get("output_dir")
    if not isinstance(out_dir, str) or not out_dir.strip():
        raise ConfigError("output_dir must be given, a directory name "
                          "(relative to the job file), e.g. output_dir = \"out\"", filename=src)
    if "\0" in out_dir:  # no file system takes it (pathlib raises ValueError)
        raise ConfigError(f"output_dir {out_dir!r} holds a NUL character: give a directory "
                          "name, e.g. output_dir = \"out\"", filename=src)
    out = (base / Path(os.path.expanduser(out_dir))).resolve()
    workers = data.get("workers")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ConfigError(f"workers = {workers!r} must be a whole number ≥ 1", filename=src)
    jobs = data.get("job")
    if not isinstance(jobs, list) or not jobs or not all(isinstance(j, dict) for j in jobs):
        raise ConfigError("no jobs: add [[job]] tables with an input", filename=src)
    tasks: list[Task] = []
    owner: dict[str, tuple[int, str]] = {}
    checked: dict[tuple[str, ...], ZbVideoError | None] = {}
    for n, job in enumerate(jobs, start=1):
        where = f"{src}: [[job]] #{n}"
        settings = _job_settings(job, where, base)
        pattern = job["input"]
        matches = _inputs(pattern, base, out, src.resolve(), where)
        _check_files(job, settings, matches, src, n, checked)
        fp = _fingerprint(settings)
        given = job.get("output")
        if given is not None:
            if not isinstance(given, str) or not given.strip():
                raise ConfigError(f"{where}: 'output' must be a file name inside output_dir")
            if len(matches) > 1:
                raise ConfigError(f"{where}: 'output' names one file but input {pattern!r} "
                                  f"matches {len(matches)}: drop 'output' (outputs are named "
                                  "after their inputs) or give one input")
            gp = Path(given)
            if gp.is_absolute() or ".." in gp.parts:
                raise ConfigError(f"{where}: 'output' = {given!r} must stay inside output_dir "
                                  "(no absolute path, no '..')")
        for inp in matches:
            name = given if given is not None else output_name(inp, settings.get("codec"))
            target = (out / name).resolve()
            if not target.is_relative_to(out) or target == out or Path(name).name.startswith("."):
                raise ConfigError(f"{where}: output {name!r} for {inp} would not be a file "
                                  f"inside output_dir {out}: rename the input or give 'output'")
            name = target.relative_to(out).as_posix()
            if name in owner:
                j0, other = owner[name]
                raise ConfigError(f"{where}: {inp} and {other} (job #{j0}) would both be "
                                  f"written as {out / name}: rename one or split the batch")
            if target == inp:
                raise ConfigError(f"{where}: output {target} is the input itself: give another "
                                  "output_dir")
            owner[name] = (n, str(inp))
            tasks.append(Task(n, str(inp), str(target), settings, fp, name))
    return BatchPlan(src, out, tuple(tasks), workers)


def _inputs(pattern: str, base: Path, out: Path, job_file: Path, where: str) -> list[Path]:
    """The input files a job's ``input`` names: resolved, distinct, sorted.

    An existing path is taken literally even if it looks like a glob (``clip[1].mp4``).
    A glob's matches leave out everything that is the batch's own: files under
    ``output_dir`` (also through symlinks), temporary files of unfinished outputs, the
    manifest and lock, and the job file; two matches that are one file (a symlink to it)
    count once.

    Raises
    ------
    ConfigError
        If nothing is left, the path is a directory, or a literal path lies inside
        ``output_dir``.
    """
    full = base / Path(os.path.expanduser(pattern))
    if os.path.exists(full):
        if os.path.isdir(full):
            raise ConfigError(f"{where}: input {pattern!r} is a directory ({full}); give its "
                              f"files, e.g. input = \"{Path(pattern).as_posix()}/*.mp4\"")
        inp = full.resolve()
        if inp.is_relative_to(out):
            raise ConfigError(f"{where}: input {pattern!r} ({inp}) is inside output_dir "
                              f"{out}, where this batch writes: give an output_dir outside "
                              "the inputs, or move the file")
        if not inp.is_file():
            raise ConfigError(f"{where}: input {pattern!r} ({inp}) is not a regular file")
        return [inp]
    if not glob.has_magic(pattern):
        raise ConfigError(f"{where}: input {pattern!r} matches no file (paths are relative "
                          f"to {base})")
    found: set[Path] = set()
    own = 0
    for m in glob.glob(str(full), recursive=True):
        if not os.path.isfile(m):
            continue
        inp = Path(m).resolve()
        at = Path(os.path.realpath(os.path.dirname(m) or ".")) / os.path.basename(m)
        if _is_own(inp, out, job_file) or _is_own(at, out, job_file):  # target or link
            own += 1
            continue
        found.add(inp)
    if not found:
        why = f" but files of this batch ({own}: under output_dir {out}, temporary files, " \
              "the manifest or the job file)" if own else ""
        raise ConfigError(f"{where}: input {pattern!r} matches no file{why} (paths are "
                          f"relative to {base})")
    return sorted(found)


def _is_own(path: Path, out: Path, job_file: Path) -> bool:
    """Whether a matched file belongs to the batch itself rather than to its inputs."""
    return (path.is_relative_to(out) or path == job_file or TEMP_MARKER in path.name
            or path.name in (MANIFEST_NAME, LOCK_NAME)
            or path.name.startswith(f"{MANIFEST_NAME}."))


def _check_files(job: dict[str, Any], settings: dict[str, Any], inputs: list[Path], src: Path,
                 n: int, checked: dict[tuple[str, ...], ZbVideoError | None]) -> None:
    """Read the keyframe and lens files a job names, once per distinct file, at plan time.

    ``checked`` caches each file's outcome across jobs. A keyframe file with a still
    input is refused too (keyframes vary λ over time).

    Raises
    ------
    ConfigError
        Naming the job file, the ``[[job]]`` index, the key and the file's own error.
    """
    from zbvideo.io.calibration import load_calibration
    from zbvideo.io.probe import is_still_image
    from zbvideo.keyframes import Keyframes

    loaders: dict[str, tuple[tuple[str, ...], Any]] = {}
    if settings.get("keyframes"):
        kf = settings["keyframes"]
        loaders["keyframes"] = (("keyframes", kf), lambda: Keyframes.load(kf))
    if settings.get("lens"):
        lens, model = settings["lens"], settings.get("lens_model")
        loaders["lens"] = (("lens", lens, str(model)), lambda: load_calibration(lens, model))
    if settings.get("lensfun"):  # the database lookup (names, focal length) at plan time
        from zbvideo.jobspec import correction_from_settings

        lf = {k: settings[k] for k in ("lensfun", "lensfun_camera", "focal_mm") if k in settings}
        loaders["lensfun"] = (("lensfun", repr(sorted(lf.items()))),
                              lambda: correction_from_settings(lf))
    for key, (ident, load) in loaders.items():
        if ident not in checked:
            try:
                load()
                checked[ident] = None
            except ZbVideoError as exc:
                checked[ident] = exc
            except Exception as exc:  # a reader's unexpected error: one line, as run_task does
                checked[ident] = ConfigError(f"cannot be read ({type(exc).__name__}: {exc})",
                                             filename=ident[1])
        exc = checked[ident]
        if exc is not None:
            origin = "" if key in job else f" (from preset {job.get('preset')!r})"
            raise ConfigError(f"[[job]] #{n}: {key!r}{origin}: {exc}", filename=src,
                              key=key) from None
    if "keyframes" in loaders:
        for inp in inputs:
            try:
                still = is_still_image(inp)
            except OSError:  # unreadable: that input fails with its own line at run time
                continue
            if still:
                raise ConfigError(f"[[job]] #{n}: 'keyframes' vary λ over time and apply to "
                                  f"video, but input {inp} is a still picture: give one "
                                  "lambda for stills (a job of their own)", filename=src,
                                  key="keyframes")


def _job_settings(job: dict[str, Any], where: str, base: Path) -> dict[str, Any]:
    from zbvideo.presets import SETTINGS

    allowed = (*_JOB, *SETTINGS, *OPTIONS)
    for k in job:
        if k not in allowed:
            raise unknown_key(k, allowed, where)
    inp = job.get("input")
    if not isinstance(inp, str) or not inp.strip():
        raise ConfigError(f"{where}: 'input' must be given: a file path or a glob such as "
                          "\"shoot/*.mp4\"")
    explicit = check_settings({k: v for k, v in job.items() if k in SETTINGS}, where)
    for k in _PATH_SETTINGS:
        if k in explicit:
            p = Path(os.path.expanduser(explicit[k]))
            explicit[k] = str(p if p.is_absolute() else base / p)
    preset = None
    if "preset" in job:
        name = job["preset"]
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{where}: 'preset' must be a preset name or file")
        if name.endswith(".toml") or os.sep in name:
            name = str(base / Path(os.path.expanduser(name)))
        try:
            preset = load_preset(name).settings
        except ZbVideoError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    options = {k: OPTIONS[k].check(v, f"{where}: {k!r}") for k, v in job.items() if k in OPTIONS}
    cfg = options.get("ocio_config")
    if cfg is not None and not cfg.startswith("ocio://"):
        p = Path(os.path.expanduser(cfg))
        p = p if p.is_absolute() else base / p
        if not p.is_file():
            raise ConfigError(f"{where}: 'ocio_config' {cfg!r} is not a file ({p}); give an "
                              "OCIO config file or an ocio:// name")
        options["ocio_config"] = str(p)
    check_job_colors(options, where)  # the config loads, the colour space is in it
    return {**merge_settings(explicit, preset), **options}

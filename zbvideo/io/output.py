"""Safe output: checked target paths and atomic writes.

Everything zbvideo writes goes first to a temporary file beside the target (same
directory, so the final rename is atomic on one filesystem) and is renamed onto
the target only once complete. Any exception, Ctrl-C included, removes the
temporary file, so nothing partial ever appears under the target name.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

from zbvideo.errors import InputFileError, InvalidArgumentError, OutputFileError

__all__ = [
    "NAME_MAX",
    "TEMP_MARKER",
    "atomic_output",
    "check_container",
    "check_input",
    "check_name_length",
    "check_output",
    "display_name",
    "fsync_dir",
    "is_input",
    "output_format",
    "remove_stale_parts",
    "temp_pattern",
]

#: Longest file name (one path component) most filesystems take, in bytes.
NAME_MAX = 255


def display_name(path: str | os.PathLike[str]) -> str:
    """``path`` as text that any writer takes: bytes that are not UTF-8 as ``\\xNN``.

    A name read from the command line that is not UTF-8 holds lone surrogates
    (``surrogateescape``), which UTF-8 writers, fonts and OpenCV refuse.
    """
    return os.fsencode(path).decode("utf-8", "backslashreplace")


def check_name_length(path: str | os.PathLike[str], what: str = "the output") -> Path:
    """Refuse a path with a component over :data:`NAME_MAX` bytes (``ENAMETOOLONG``).

    The length is counted in the file system's encoding (:func:`os.fsencode`), so a
    name that is not UTF-8 (read with ``surrogateescape``) is measured as the bytes it is.

    Parameters
    ----------
    path : path
        The name to check.
    what : str
        What the path is, for the message (``"the output"``, ``"--save"`` ...).

    Raises
    ------
    OutputFileError
        Naming the component's length and what to do.
    """
    p = Path(path)
    for part in p.parts:
        n = len(os.fsencode(part))
        if n > NAME_MAX:
            raise OutputFileError(
                f"{what}'s name has a component of {n} bytes; file systems take at most "
                f"{NAME_MAX} bytes per name: give a shorter name", filename=p)
    return p


def _is_dir_or_file(p: Path, test: str) -> bool:
    """``p.exists()`` / ``p.is_file()`` ..., refusing with one line where the path cannot
    be looked at (a directory on the way that the user may not enter)."""
    try:
        return bool(getattr(p, test)())
    except PermissionError:
        raise InputFileError("cannot be reached: a directory on its path is not accessible "
                             "to this user (check the directories' permissions)",
                             filename=p) from None
    except OSError as exc:
        raise InputFileError(f"cannot be looked at ({exc.strerror or exc})", filename=p
                             ) from None


def check_input(path: str | os.PathLike[str]) -> Path:
    """Return ``path`` as a Path if it is an existing, readable, non-empty regular file.

    Raises
    ------
    InputFileError
        Naming the file and what is wrong with it.
    """
    p = Path(path)
    if not _is_dir_or_file(p, "exists"):
        raise InputFileError("no such file", filename=p)
    if not _is_dir_or_file(p, "is_file"):
        raise InputFileError("not a regular file", filename=p)
    if not os.access(p, os.R_OK):
        raise InputFileError("not readable (check its permissions)", filename=p)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise InputFileError(f"cannot be looked at ({exc.strerror or exc})", filename=p
                             ) from None
    if size == 0:
        raise InputFileError("the file is empty (0 bytes)", filename=p)
    return p


def is_input(path: Path, inputs: list[Path] | tuple[Path, ...]) -> bool:
    """True when ``path`` is one of ``inputs``: the same path, a symbolic link to it or a
    hard link of it."""
    for inp in inputs:
        same = path.resolve() == inp.resolve()
        if not same and path.exists():
            with contextlib.suppress(OSError):
                same = os.path.samefile(path, inp)
        if same:
            return True
    return False


def check_output(
    output: str | os.PathLike[str],
    inputs: list[Path] | tuple[Path, ...] = (),
    overwrite: bool = False,
) -> Path:
    """Validate an output path before any work is done.

    Parameters
    ----------
    output : path
        The target.
    inputs : sequence of Path
        Inputs of the job; the output may never be one of them (even with
        ``overwrite``), so an input is never modified.
    overwrite : bool
        Allow replacing an existing file that is not an input.

    Raises
    ------
    OutputFileError
        If the output is an input, exists without ``overwrite``, is a
        directory, its directory does not exist, or a name on its path is over
        :data:`NAME_MAX` bytes.
    """
    out = check_name_length(output)
    if is_input(out, inputs):
        raise OutputFileError("the output is the input file; give another output path "
                              "(zbvideo never overwrites its input)", filename=out)
    if out.is_dir():
        raise OutputFileError("is a directory; give a file name", filename=out)
    if out.exists() and not overwrite:
        raise OutputFileError("already exists; pass --overwrite to replace it", filename=out)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise OutputFileError(f"directory {parent} does not exist", filename=out)
    return out


def _umask() -> int:
    """The process's umask, read without changing it where the OS allows."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)  # elsewhere: set and restore (momentarily process-wide)
    os.umask(mask)
    return mask


#: Marker in every temporary name, so clean-up never touches a file a user made.
TEMP_MARKER = ".zbvideo-part"

#: Digits kept for a process id in a temporary name (Linux's pid_max is at most 2**22).
_PID_DIGITS = 10


def temp_pattern(target: str | os.PathLike[str]) -> str:
    """Glob pattern (in the target's directory) of :func:`atomic_output`'s temporary names."""
    target = Path(target)
    return f".{glob.escape(_temp_stem(target))}.*{TEMP_MARKER}{glob.escape(target.suffix)}"


def _temp_stem(target: Path) -> str:
    """The target's stem, shortened so that the temporary name fits in ``NAME_MAX`` bytes.

    Lengths are counted in the file system's encoding (:func:`os.fsencode`: a name that
    is not UTF-8 holds lone surrogates, which ``str.encode`` refuses).
    """
    room = NAME_MAX - len(os.fsencode(
        f"..p{'9' * _PID_DIGITS}.XXXXXXXX{TEMP_MARKER}{target.suffix}"))
    stem = target.stem
    while len(os.fsencode(stem)) > room:
        stem = stem[:-1]
    return stem


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (one of another user counts)."""
    if pid <= 0:
        return True  # not a process id: never taken as dead
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it exists, it is another user's
        return True
    return True


def _unlocked(path: Path) -> bool:
    """Whether no process holds ``path``'s ``flock`` (the writer holds it while writing)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    finally:
        os.close(fd)  # releases the lock taken
    return True


def remove_stale_parts(target: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files of ``target`` left by a run that was killed (``kill -9``).

    A temporary name carries its writer's process id (``.STEM.pPID.XXXXXXXX.zbvideo-part
    .EXT``) and the writer holds an exclusive ``flock`` on it while it writes. A file of
    the same target is removed only when that process no longer exists and the lock is
    free, so a run still writing the same target (here or on another machine sharing the
    directory, whose locks are seen here) is never disturbed. Names without a process id
    (older versions) are left as they are.

    Returns
    -------
    list of Path
        The files removed.
    """
    target = Path(target)
    parent = target.parent if str(target.parent) else Path(".")
    removed: list[Path] = []
    try:
        found = list(parent.glob(temp_pattern(target)))
    except OSError:
        return removed
    name = re.compile(rf"\.{re.escape(_temp_stem(target))}\.p([0-9]{{1,{_PID_DIGITS}}})\."
                      rf"[a-z0-9_]{{8}}{re.escape(TEMP_MARKER + target.suffix)}")
    for tmp in found:
        m = name.fullmatch(tmp.name)
        if m is None or _pid_alive(int(m.group(1))):
            continue
        with contextlib.suppress(OSError):
            if tmp.is_file() and not tmp.is_symlink() and _unlocked(tmp):
                tmp.unlink()
                removed.append(tmp)
    return removed


def _place(tmp: Path, target: Path, replace: bool) -> None:
    """Move a finished temporary file to ``target``.

    With ``replace`` False, a file that appeared under the target name since the job
    started (another run, a user) is kept: the temporary file is hard-linked under the
    target name, which fails if the name exists, then unlinked. Filesystems without hard
    links fall back to an existence check followed by the rename.
    """
    if replace:
        os.replace(tmp, target)
        return
    taken = ("appeared while the job ran (another run or program wrote it); it was kept and "
             "this run's output discarded; pass --overwrite to replace it")
    try:
        os.link(tmp, target, follow_symlinks=False)
    except FileExistsError:
        raise OutputFileError(taken, filename=target) from None
    except OSError:  # no hard links here (some network and FAT filesystems)
        if os.path.lexists(target):
            raise OutputFileError(taken, filename=target) from None
        os.replace(tmp, target)
        return
    tmp.unlink()


def fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (no-op where directories cannot be opened)."""
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_output(target: str | os.PathLike[str], replace: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; move it onto ``target`` on success.

    The temporary name (``.STEM.pPID.XXXXXXXX.zbvideo-partEXT``, the stem shortened
    where the name would pass 255 bytes) keeps the target's extension (muxers and image
    writers choose the format from it) and carries this process's id; the file is held
    under an exclusive ``flock`` while it is written. On any exception the temporary file
    is removed and the exception propagates. Temporary files of the same target left by
    a killed run (their process gone, their lock free) are removed first
    (:func:`remove_stale_parts`).

    Parameters
    ----------
    target : path
        The final name.
    replace : bool
        Replace a file that exists under ``target`` once the output is complete (the
        caller checked beforehand that this is allowed: ``--overwrite``). False keeps
        anything found there then and raises :class:`OutputFileError`.

    Raises
    ------
    OutputFileError
        If the directory is not writable, nothing was written, (``replace`` False)
        the target name was taken meanwhile, or a name is over :data:`NAME_MAX` bytes.
    """
    target = check_name_length(target)
    parent = target.parent if str(target.parent) else Path(".")
    remove_stale_parts(target)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{_temp_stem(target)}.p{os.getpid()}.",
                                   suffix=f"{TEMP_MARKER}{target.suffix}", dir=parent)
    except OSError as exc:
        raise OutputFileError(
            f"cannot create a file in {parent} ({exc.strerror or exc}); check that the "
            "directory exists and is writable", filename=target) from None
    with contextlib.suppress(OSError):  # some network file systems have no flock
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if not tmp_path.exists() or tmp_path.stat().st_size == 0:
            raise OutputFileError("nothing was written", filename=target)
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        os.chmod(tmp_path, 0o666 & ~_umask())
        _place(tmp_path, target, replace)
        fsync_dir(parent)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise
    finally:
        os.close(fd)  # and its lock


#: Containers that take FFV1 (FFmpeg's muxers with an FFV1 tag).
_FFV1_CONTAINERS = ("matroska", "nut", "avi")


def output_format(out: Path) -> str:
    """The FFmpeg muxer for a file name (by extension; the extension itself when none knows it)."""
    import av

    ext = out.suffix.lower().lstrip(".")
    for name in ("matroska", "mp4", "mov", "webm", "nut", "avi", "mpegts", "ivf"):
        try:
            f = av.format.ContainerFormat(name, "w")
        except (ValueError, av.error.FFmpegError):  # pragma: no cover
            continue
        if ext in f.extensions:
            return name
    return ext


def check_container(out: Path, codec: str | None) -> None:
    """Fail early for an encoder the output container cannot hold (e.g. ffv1 in .mp4).

    Raises
    ------
    InvalidArgumentError
        No muxer for the extension, or FFV1 in a container without an FFV1 tag.
    """
    import av

    try:
        fmt = av.format.ContainerFormat(output_format(out), "w")
    except (ValueError, KeyError, av.error.FFmpegError):
        raise InvalidArgumentError(
            f"no container format for the extension {out.suffix!r}; "
            "use .mkv, .mp4, .mov, .webm ...", filename=out) from None
    if codec == "ffv1" and not any(n in fmt.name for n in _FFV1_CONTAINERS):
        raise InvalidArgumentError(
            f"the {fmt.name} container cannot hold FFV1; write .mkv instead", filename=out)

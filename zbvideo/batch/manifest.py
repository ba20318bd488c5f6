"""The record of a batch's finished outputs, and the lock that keeps one batch per directory.

The manifest (``output_dir/.zbvideo-batch.json``) is rewritten whole after each finished
output: to a fresh temporary file beside it (created exclusively, so a planted symlink or
a second writer's file is never written through), flushed to disk, then renamed over the
old one. A crash at any moment leaves either the old or the new manifest, never a mix.

:class:`OutputLock` holds an exclusive lock on ``output_dir/.zbvideo-batch.lock`` for the
whole run, so two batches never share an output directory; the second one is told which
process holds it.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zbvideo.errors import OutputFileError
from zbvideo.io.output import fsync_dir

if TYPE_CHECKING:
    from zbvideo.batch.jobs import Task

__all__ = ["LOCK_NAME", "MANIFEST_NAME", "Manifest", "OutputLock", "file_digest", "sha256_of"]

#: The manifest's name inside the output directory.
MANIFEST_NAME = ".zbvideo-batch.json"

#: The lock file's name inside the output directory.
LOCK_NAME = ".zbvideo-batch.lock"

#: Largest manifest read (bytes); a bigger file is not ours and everything is redone.
_MAX_MANIFEST = 256 << 20

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def sha256_of(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes; OSError when it cannot be read."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_digest(path: str | os.PathLike[str]) -> str:
    """:func:`sha256_of`, or ``"missing"`` if the file cannot be read."""
    try:
        return sha256_of(path)
    except OSError:
        return "missing"


def write_file_atomically(path: Path, data: bytes) -> None:
    """Replace ``path`` by a file holding ``data``, durably and atomically.

    Raises
    ------
    OutputFileError
        If the directory is not writable or the disk is full (the temporary file is
        removed; the old file, if any, is kept).
    """
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OutputFileError(f"cannot write ({exc.strerror or exc}); check that "
                              f"{path.parent} is writable", filename=path) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise OutputFileError(f"cannot write ({exc.strerror or exc}); free some disk "
                              "space or check the directory, then rerun the batch",
                              filename=path) from None
    fsync_dir(path.parent)


def _read_manifest(path: Path) -> tuple[dict[str, Any], str | None]:
    """The manifest's outputs, or {} when missing, unreadable, not ours or malformed.

    Returns
    -------
    (dict, str or None)
        The records, and why a file present under the manifest's name was not read
        (None when there is none, or it was read).
    """
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    except FileNotFoundError:
        return {}, None
    except OSError as exc:
        return {}, f"cannot be opened: {exc.strerror or exc}"
    try:
        with os.fdopen(fd, "rb") as fh:
            if not os.path.isfile(path):
                return {}, "not a regular file"
            if os.fstat(fh.fileno()).st_size > _MAX_MANIFEST:
                return {}, f"over {_MAX_MANIFEST >> 20} MiB"
            doc = json.loads(fh.read().decode("utf-8"))
    except (OSError, ValueError):
        return {}, "not valid JSON: damaged, or not a zbvideo manifest"
    if not isinstance(doc, dict) or doc.get("version") != Manifest.VERSION:
        return {}, f"not a version {Manifest.VERSION} zbvideo manifest"
    outputs = doc.get("outputs")
    if not isinstance(outputs, dict):
        return {}, "no 'outputs' table"
    # An entry that is not an object is not a record: its output is redone.
    return {k: v for k, v in outputs.items() if isinstance(k, str) and isinstance(v, dict)
            }, None


class Manifest:
    """The record of finished outputs in one output directory (JSON, written atomically).

    Parameters
    ----------
    output_dir : Path
        The batch's output directory (the manifest lives in it).
    """

    VERSION = 1

    def __init__(self, output_dir: Path) -> None:
        self.path = output_dir / MANIFEST_NAME
        #: Why the file under the manifest's name could not be read (None: read, or none).
        self.unreadable: str | None
        self.entries: dict[str, dict[str, Any]]
        self.entries, self.unreadable = _read_manifest(self.path)

    @staticmethod
    def input_identity(path: str) -> dict[str, int]:
        """Size and modification time (ns) of an input."""
        st = os.stat(path)
        return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}

    def is_complete(self, task: Task) -> bool:
        """True when the task's output is recorded, unchanged and verified on disk."""
        e = self.entries.get(task.name)
        if not e or e.get("input") != task.input or e.get("fingerprint") != task.fingerprint:
            return False
        try:
            if e.get("input_identity") != self.input_identity(task.input):
                return False
            if not os.path.isfile(task.output) or os.path.getsize(task.output) != e.get("size"):
                return False
        except OSError:
            return False
        return file_digest(task.output) == e.get("sha256")

    def owns(self, task: Task) -> bool:
        """True when this batch wrote the task's output name before (a manifest record), so
        redoing it (stale, damaged) replaces nothing a user made."""
        e = self.entries.get(task.name)
        return bool(e) and e.get("output", task.output) == task.output

    def start(self, tasks: list[Task]) -> None:
        """Note, before they run, the outputs about to be written, and write the manifest.

        A run killed before it records a finished output leaves a file this batch wrote
        but never recorded; the note makes it the batch's own (:meth:`owns`), so the rerun
        redoes it instead of keeping it as a user's file. A task already recorded keeps
        its record until it is replaced.
        """
        for task in tasks:
            self.entries.setdefault(task.name, {"input": task.input, "output": task.output,
                                                "started": True})
        if tasks:
            self.save()

    def settle(self) -> None:
        """Drop the notes of :meth:`start` whose output never appeared (queued tasks an
        interrupt stopped, failed tasks), and write the manifest if that changed it."""
        stale = [k for k, e in self.entries.items()
                 if e.get("started") and not os.path.lexists(e.get("output", ""))]
        for k in stale:
            del self.entries[k]
        if stale:
            self.save()

    def record(self, task: Task, result: dict[str, Any]) -> None:
        """Record a finished output and write the manifest."""
        self.entries[task.name] = {
            "input": task.input,
            "output": task.output,
            "input_identity": self.input_identity(task.input),
            "fingerprint": task.fingerprint,
            "size": result["size"],
            "sha256": result["sha256"],
            "frames": result.get("frames"),
            "frame_md5": result.get("frame_md5", []),
        }
        self.save()

    def save(self) -> None:
        """Write the manifest (see the module's docstring)."""
        doc = {"version": self.VERSION, "outputs": self.entries}
        write_file_atomically(self.path, json.dumps(doc, indent=1, sort_keys=True).encode())


class OutputLock:
    """An exclusive lock on an output directory for the life of one batch run.

    Parameters
    ----------
    output_dir : Path
        The directory (must exist).

    Raises
    ------
    OutputFileError
        If another batch holds the lock (its pid, host and start time are named), or the
        lock file cannot be made.
    """

    def __init__(self, output_dir: Path) -> None:
        self.path = output_dir / LOCK_NAME
        try:
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | _NOFOLLOW, 0o644)
        except OSError as exc:
            raise OutputFileError(f"cannot make the batch lock "
                                  f"({exc.strerror or exc}); check {output_dir}",
                                  filename=self.path) from None
        try:
            _lock(self._fd)
        except BlockingIOError:
            os.lseek(self._fd, 0, os.SEEK_SET)
            holder = os.read(self._fd, 4096).decode("utf-8", "replace").strip()
            os.close(self._fd)
            raise OutputFileError(
                f"{output_dir}: another zbvideo batch is running with this output directory "
                f"({holder or 'holder unknown'}); wait for it to finish or use another "
                "output_dir") from None
        info = (f"pid {os.getpid()} on {socket.gethostname()} since "
                f"{time.strftime('%Y-%m-%d %H:%M:%S')}")
        os.ftruncate(self._fd, 0)
        os.lseek(self._fd, 0, os.SEEK_SET)
        os.write(self._fd, info.encode())

    def release(self) -> None:
        """Give the lock up (the file stays: removing it would race with a new holder)."""
        if self._fd >= 0:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> OutputLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _lock(fd: int) -> None:
    """Take an exclusive, non-blocking lock on ``fd`` (BlockingIOError when held)."""
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)  # type: ignore[attr-defined]
        except OSError:
            raise BlockingIOError from None
        return
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

"""Running batch tasks: the worker function, a local process pool and a Dask cluster.

:func:`run_task` corrects one input into its output (atomically, through the
same library calls as ``zbvideo correct``) and returns a JSON-friendly result;
it never raises for a bad input, so one failure cannot stop the others.
Executors map it over tasks and yield ``(task, result)`` as tasks finish.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Protocol

from zbvideo.batch.jobs import Task
from zbvideo.errors import InvalidArgumentError, ZbVideoError

__all__ = ["DaskExecutor", "Executor", "InlineExecutor", "LocalExecutor", "run_task"]


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def run_task(task: Task) -> dict[str, Any]:
    """Correct one input (runs in a worker process).

    Returns
    -------
    dict
        ``status`` ("ok" or "failed"); when ok also ``frames``, ``size``,
        ``sha256``, ``frame_md5`` (framemd5 hashes of the output), ``seconds``;
        when failed, ``error`` (one line naming the file and the reason).
    """
    t0 = time.perf_counter()
    try:
        from zbvideo.io.checksum import frame_checksums
        from zbvideo.io.probe import is_still_image
        from zbvideo.jobspec import job_from_settings

        src = Path(task.input)
        job = job_from_settings(task.settings, input=src, quiet=True, overwrite=True)
        if is_still_image(src):
            from zbvideo.stills import correct_still_file

            correct_still_file(src, task.output, job.correction, overwrite=True, color=job.color)
            frames = 1
        else:
            from zbvideo.pipeline import correct_video

            frames = correct_video(src, task.output, job.correction, job.options)["frames"]
        try:
            md5 = frame_checksums(task.output).md5s()
        except ZbVideoError:
            md5 = []  # a still format FFmpeg cannot demux: the SHA-256 still verifies it
        return {"status": "ok", "frames": frames, "size": os.path.getsize(task.output),
                "sha256": _sha256(task.output), "frame_md5": md5,
                "seconds": round(time.perf_counter() - t0, 3)}
    except ZbVideoError as exc:  # named after the input unless the error names it already
        names_input = exc.filename is not None and os.path.abspath(exc.filename) == task.input
        return {"status": "failed", "error": str(exc) if names_input else f"{task.input}: {exc}",
                "seconds": round(time.perf_counter() - t0, 3)}
    except Exception as exc:  # a bug or an unexpected library error: report, do not stop
        return {"status": "failed", "error": f"{task.input}: {type(exc).__name__}: {exc}",
                "seconds": round(time.perf_counter() - t0, 3)}


class Executor(Protocol):
    """Runs tasks; yields each task with its result as it finishes."""

    name: str

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, dict[str, Any]]]:
        """Run every task."""
        ...


class InlineExecutor:
    """Runs tasks one after another in this process (``--workers 0``: for debugging)."""

    name = "inline"

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, dict[str, Any]]]:
        """Run every task here."""
        for t in tasks:
            yield t, run_task(t)


class LocalExecutor:
    """A pool of worker processes on this machine.

    Parameters
    ----------
    workers : int, optional
        Number of processes (default: half the CPU cores, at least 1, at most 4;
        each correction runs its own decode and encode threads).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        cpus = os.cpu_count() or 1
        self.workers = workers or max(1, min(4, cpus // 2))

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, dict[str, Any]]]:
        """Run tasks in fresh (spawned) processes; a dead worker fails its tasks only."""
        if not tasks:
            return
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)),
                                 mp_context=ctx) as pool:
            futures = {pool.submit(run_task, t): t for t in tasks}
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    yield task, fut.result()
                except BrokenProcessPool:
                    yield task, {"status": "failed", "error": (
                        f"{task.input}: the worker process died (killed?) before finishing; "
                        "rerun the batch to redo it")}


class DaskExecutor:
    """Tasks on a Dask distributed cluster (``pip install zbvideo[dask]``).

    Workers must see the same paths (shared storage) and have zbvideo
    installed. A task whose worker dies is rescheduled by the scheduler on
    another worker (up to its ``allowed-failures``); outputs are written
    atomically, so a killed task leaves nothing under the output name.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://10.0.0.5:8786``.
    """

    name = "dask"

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise InvalidArgumentError(
                "--scheduler needs dask.distributed: pip install 'zbvideo[dask]'") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InvalidArgumentError(
                f"cannot reach the Dask scheduler at {address} ({exc}); start one with "
                "'dask scheduler' and workers with 'dask worker ADDRESS'") from None
        self.address = address

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, dict[str, Any]]]:
        """Submit every task; yield results as they complete."""
        from distributed import as_completed as dask_completed

        try:
            futures = [self.client.submit(run_task, t, key=f"zbvideo-{t.name}-{t.fingerprint[:12]}"
                                          f"-{os.getpid()}-{i}", pure=False)
                       for i, t in enumerate(tasks)]
            by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
            for fut in dask_completed(futures):
                task = by_key[fut.key]
                try:
                    yield task, fut.result()
                except Exception as exc:  # KilledWorker after the retries, lost data ...
                    yield task, {"status": "failed", "error": (
                        f"{task.input}: the Dask task failed ({type(exc).__name__}: {exc}); "
                        "rerun the batch to redo it")}
        finally:
            self.client.close()

"""Preset-driven batch jobs: plan a job file, skip what is done, run the rest.

:func:`run_batch` plans a job file (:mod:`zbvideo.batch.jobs`), takes the output
directory's lock (one batch per directory), skips outputs the manifest shows complete
and verified, removes temporary files that a killed earlier run left beside the outputs
it redoes, runs the remaining tasks on an executor (:mod:`zbvideo.batch.executors`: local
processes or Dask) and records each finished output in the manifest as soon as it
arrives. One failing input does not stop the others. Ctrl-C or SIGTERM stops the run:
queued inputs never start, running ones are stopped (their temporary files removed), and
:class:`BatchInterrupted` says which outputs were finished and recorded.
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path
from typing import Any

from zbvideo.batch.executors import (
    DaskExecutor,
    Executor,
    InlineExecutor,
    LocalExecutor,
    run_task,
)
from zbvideo.batch.jobs import BatchPlan, Task, load_jobs, output_name
from zbvideo.batch.manifest import MANIFEST_NAME, Manifest, OutputLock
from zbvideo.errors import OutputFileError, Terminated
from zbvideo.io.output import temp_pattern

__all__ = [
    "MANIFEST_NAME",
    "REMEDIES",
    "BatchInterrupted",
    "BatchPlan",
    "DaskExecutor",
    "Executor",
    "InlineExecutor",
    "LocalExecutor",
    "Manifest",
    "Task",
    "load_jobs",
    "output_name",
    "run_batch",
    "run_task",
]


#: What a failure that a plain rerun cannot help needs (an entry's ``remedy``).
REMEDIES = {"overwrite": "pass --overwrite to replace the files kept under their output names",
            "rename": "change their output names ('output', 'output_dir')"}


class BatchInterrupted(KeyboardInterrupt):
    """A batch stopped by Ctrl-C or SIGTERM.

    Attributes
    ----------
    message : str
        One line for the user: what was finished and recorded, what was not written.
    terminated : bool
        True for SIGTERM (exit status 143), False for Ctrl-C (130).
    summary : dict
        :func:`run_batch`'s summary of the outputs so far.
    """

    def __init__(self, message: str, terminated: bool, summary: dict[str, Any]) -> None:
        super().__init__(message)
        self.message = message
        self.terminated = terminated
        self.summary = summary


def _clean_leftovers(task: Task) -> None:
    """Remove temporary files of this output left by a killed run (atomic_output names)."""
    out = Path(task.output)
    for tmp in out.parent.glob(temp_pattern(out)):
        with contextlib.suppress(OSError):
            tmp.unlink()


def _summary(plan: BatchPlan, executor: Executor, manifest: Manifest,
             report: dict[str, dict[str, Any]], t0: float) -> dict[str, Any]:
    outputs = [report[t.output] for t in plan.tasks]
    count = {k: sum(1 for e in outputs if e["status"] == k)
             for k in ("done", "skipped", "failed", "pending")}
    return {"executor": executor.name, "job_file": str(plan.source),
            "output_dir": str(plan.output_dir), "manifest": str(manifest.path), **count,
            "seconds": round(time.perf_counter() - t0, 3), "outputs": outputs}


def _prepare(task: Task, manifest: Manifest, overwrite: bool) -> tuple[str, str] | None:
    """Make the output's directory and check its name is free.

    Returns
    -------
    (str, str) or None
        The failure's text and its remedy (:data:`REMEDIES`), or None when the task may run.
    """
    out = Path(task.output)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return (f"{task.input}: cannot make the directory {out.parent} for its output "
                f"({exc.strerror or exc}); remove the file in the way or change 'output'",
                "rename")
    if not os.path.lexists(out):
        return None
    with contextlib.suppress(OSError):
        if os.path.samefile(out, task.input):
            return (f"{task.input}: its output name {out} is the input itself (a hard or "
                    "symbolic link to it); zbvideo never overwrites an input, even with "
                    "--overwrite: remove the link or change 'output'", "rename")
    if not overwrite and not manifest.owns(task):
        if manifest.unreadable is not None:
            return (f"{task.input}: {out} exists and the manifest {manifest.path} is "
                    f"unreadable ({manifest.unreadable}), so this batch cannot tell whether "
                    "it wrote it; it is kept: pass --overwrite to replace it", "overwrite")
        return (f"{task.input}: {out} exists and was not written by this batch; it is kept: "
                "move it away or pass --overwrite to replace it", "overwrite")
    return None


def run_batch(plan: BatchPlan, executor: Executor, dry_run: bool = False,
              overwrite: bool = False) -> dict[str, Any]:
    """Run a planned batch.

    Parameters
    ----------
    plan : BatchPlan
        From :func:`~zbvideo.batch.jobs.load_jobs`.
    executor : Executor
        Where the tasks run.
    dry_run : bool
        Only report what would be done (nothing is created or written).
    overwrite : bool
        Replace files found under output names that this batch did not write (by
        default such an input fails and the file is kept).

    Returns
    -------
    dict
        ``executor``, ``output_dir``, ``done``/``skipped``/``failed`` counts and
        ``outputs``: one entry per input with ``input``, ``output``, ``status``
        (``done``, ``skipped``, ``failed``, ``pending`` for a dry run) and, for
        failures, ``error``; a failure that a plain rerun cannot help also has
        ``remedy`` (:data:`REMEDIES`: ``overwrite`` for a file kept under the output
        name, ``rename`` for an output name that cannot be used).

    Raises
    ------
    OutputFileError
        If the output directory cannot be created, another batch holds it, or the
        manifest cannot be written (disk full).
    BatchInterrupted
        On Ctrl-C or SIGTERM, after every worker has stopped.
    """
    t0 = time.perf_counter()
    manifest = Manifest(plan.output_dir)
    report: dict[str, dict[str, Any]] = {}
    for task in plan.tasks:
        entry = {"input": task.input, "output": task.output, "job": task.job}
        entry["status"] = "skipped" if manifest.is_complete(task) else "pending"
        report[task.output] = entry
    if dry_run:
        return _summary(plan, executor, manifest, report, t0)
    try:
        plan.output_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(f"cannot create the output directory "
                              f"({exc.strerror or exc})", filename=plan.output_dir) from None
    with OutputLock(plan.output_dir):
        manifest = Manifest(plan.output_dir)  # as of now, under the lock
        todo: list[Task] = []
        for task in plan.tasks:
            entry = report[task.output]
            if manifest.is_complete(task):
                entry["status"] = "skipped"
                continue
            entry["status"] = "pending"
            problem = _prepare(task, manifest, overwrite)
            if problem is not None:
                entry.update(status="failed", error=problem[0], remedy=problem[1])
                continue
            _clean_leftovers(task)
            todo.append(task)
        manifest.start(todo)
        try:
            _run(todo, executor, manifest, report)
        except KeyboardInterrupt as exc:
            raise _interrupted(exc, plan, executor, manifest, report, todo, t0) from None
        finally:
            # Nothing runs any more (the executor stopped its workers): temporary files of
            # killed attempts are stale.
            for task in todo:
                _clean_leftovers(task)
            manifest.settle()
    return _summary(plan, executor, manifest, report, t0)


def _run(todo: list[Task], executor: Executor, manifest: Manifest,
         report: dict[str, dict[str, Any]]) -> None:
    """Run the tasks, recording each finished output as it arrives."""
    results = executor.run(todo)
    try:
        for task, result in results:
            entry = report[task.output]
            entry["seconds"] = result.get("seconds")
            if result["status"] == "ok":
                manifest.record(task, result)
                entry.update(status="done", frames=result["frames"])
            else:
                entry.update(status="failed", error=result["error"])
    finally:
        close = getattr(results, "close", None)
        if close is not None:
            close()  # stops the executor's workers (generator clean-up)


def _interrupted(exc: KeyboardInterrupt, plan: BatchPlan, executor: Executor,
                 manifest: Manifest, report: dict[str, dict[str, Any]], todo: list[Task],
                 t0: float) -> BatchInterrupted:
    """The :class:`BatchInterrupted` that tells what a stopped run did and did not write."""
    done = sum(1 for t in todo if report[t.output]["status"] == "done")
    left = [t for t in todo if report[t.output]["status"] == "pending"]
    for t in left:
        report[t.output]["status"] = "failed"
        report[t.output]["error"] = f"{t.input}: not done (the batch was interrupted)"
    terminated = isinstance(exc, Terminated)
    msg = (f"batch interrupted: {done} output(s) finished and recorded in {manifest.path}; "
           f"{len(left)} not written")
    if executor.name == "dask" and left:
        msg += (" (tasks already running on the cluster may still finish their files; the "
                "manifest does not record them, so a rerun checks and redoes them)")
    msg += "; rerun the same command to do the rest"
    return BatchInterrupted(msg, terminated, _summary(plan, executor, manifest, report, t0))


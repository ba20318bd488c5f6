"""Preset-driven batch jobs: plan a job file, skip what is done, run the rest.

:func:`run_batch` plans a job file (:mod:`zbvideo.batch.jobs`), skips outputs
the manifest shows complete and verified, removes temporary files that a killed
earlier run left beside the outputs it redoes, runs the remaining tasks on an
executor (:mod:`zbvideo.batch.executors`: local processes or Dask) and records
each finished output in the manifest as soon as it arrives. One failing input
does not stop the others.
"""

from __future__ import annotations

import contextlib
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
from zbvideo.batch.jobs import MANIFEST_NAME, BatchPlan, Manifest, Task, load_jobs, output_name
from zbvideo.errors import OutputFileError

__all__ = [
    "MANIFEST_NAME",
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


def _clean_leftovers(task: Task) -> None:
    """Remove temporary files of this output left by a killed run (atomic_output names)."""
    out = Path(task.output)
    for tmp in out.parent.glob(f".{out.stem}.*.part{out.suffix}"):
        with contextlib.suppress(OSError):
            tmp.unlink()


def run_batch(plan: BatchPlan, executor: Executor, dry_run: bool = False) -> dict[str, Any]:
    """Run a planned batch.

    Parameters
    ----------
    plan : BatchPlan
        From :func:`~zbvideo.batch.jobs.load_jobs`.
    executor : Executor
        Where the tasks run.
    dry_run : bool
        Only report what would be done.

    Returns
    -------
    dict
        ``executor``, ``output_dir``, ``done``/``skipped``/``failed`` counts and
        ``outputs``: one entry per input with ``input``, ``output``, ``status``
        (``done``, ``skipped``, ``failed``, ``pending`` for a dry run) and, for
        failures, ``error``.

    Raises
    ------
    OutputFileError
        If the output directory cannot be created.
    """
    t0 = time.perf_counter()
    try:
        plan.output_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(f"cannot create the output directory "
                              f"({exc})", filename=plan.output_dir) from None
    manifest = Manifest(plan.output_dir)
    report: dict[str, dict[str, Any]] = {}
    todo: list[Task] = []
    for task in plan.tasks:
        Path(task.output).parent.mkdir(parents=True, exist_ok=True)
        entry = {"input": task.input, "output": task.output, "job": task.job}
        if manifest.is_complete(task):
            entry["status"] = "skipped"
        else:
            entry["status"] = "pending"
            todo.append(task)
        report[task.output] = entry
    if not dry_run:
        for task in todo:
            manifest.forget(task)
            _clean_leftovers(task)
        for task, result in executor.run(todo):
            entry = report[task.output]
            entry["seconds"] = result.get("seconds")
            if result["status"] == "ok":
                manifest.record(task, result)
                entry.update(status="done", frames=result["frames"])
            else:
                entry.update(status="failed", error=result["error"])
        # Nothing runs any more: temporary files of killed attempts (a worker the scheduler
        # replaced) are stale.
        for task in todo:
            _clean_leftovers(task)
    outputs = [report[t.output] for t in plan.tasks]
    count = {k: sum(1 for e in outputs if e["status"] == k)
             for k in ("done", "skipped", "failed", "pending")}
    return {"executor": executor.name, "job_file": str(plan.source),
            "output_dir": str(plan.output_dir), "manifest": str(manifest.path), **count,
            "seconds": round(time.perf_counter() - t0, 3), "outputs": outputs}

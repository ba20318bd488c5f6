"""Running batch tasks: the worker function, a local process pool and a Dask cluster.

:func:`run_task` corrects one input into its output (atomically, through the
same library calls as ``zbvideo correct``) and returns a JSON-friendly result;
it never raises for a bad input, so one failure cannot stop the others.
Executors map it over tasks and yield ``(task, result)`` as tasks finish.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from multiprocessing import connection as mp_connection
from pathlib import Path
from typing import Any, Protocol

from zbvideo.batch.jobs import Task
from zbvideo.batch.manifest import sha256_of
from zbvideo.errors import InvalidArgumentError, ZbVideoError

__all__ = ["DaskExecutor", "Executor", "InlineExecutor", "LocalExecutor", "dask_security",
           "run_task", "scheduler_warning"]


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
                "sha256": sha256_of(task.output), "frame_md5": md5,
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
    """Worker processes on this machine, one fresh (spawned) process per task.

    A process per task isolates the tasks: a worker that dies (killed, out of memory)
    fails only its own task, and each correction starts with clean memory. Workers watch
    their parent and stop (removing their temporary output) when it dies, even by
    ``kill -9``. When the run is interrupted (Ctrl-C, SIGTERM, or the caller closing the
    iterator) queued tasks never start and running workers are stopped the same way.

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
        """Run tasks, at most :attr:`workers` at once; yield each with its result."""
        ctx = multiprocessing.get_context("spawn")
        queued = list(reversed(tasks))
        running: dict[Any, _Worker] = {}  # by the result pipe's receiving end
        try:
            while queued or running:
                while queued and len(running) < self.workers:
                    w = _Worker.start(ctx, queued.pop())
                    running[w.conn] = w
                ready = mp_connection.wait([*running, *(w.proc.sentinel for w in running.values())])
                for w in list(running.values()):
                    if w.conn not in ready and w.proc.sentinel not in ready:
                        continue
                    if w.result is None:
                        with contextlib.suppress(EOFError, OSError):
                            if w.conn.poll():
                                w.result = w.conn.recv()
                    if w.result is None and w.proc.is_alive():
                        continue  # its pipe closed first; the exit follows
                    w.proc.join()
                    del running[w.conn]
                    w.conn.close()
                    yield w.task, w.outcome()
        finally:
            _stop_workers(list(running.values()))


#: Seconds a stopped worker has to remove its temporary output before it is killed.
_STOP_GRACE_S = 10.0


@dataclass
class _Worker:
    """One task's worker process and the pipe its result comes back on."""

    task: Task
    proc: Any
    conn: Any
    result: dict[str, Any] | None = None

    @classmethod
    def start(cls, ctx: Any, task: Task) -> _Worker:
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_worker_main, args=(task, send, os.getpid()),
                           name=f"zbvideo-{task.name}")
        proc.start()
        send.close()
        return cls(task, proc, recv)

    def outcome(self) -> dict[str, Any]:
        """The task's result, or a failure naming how its worker ended."""
        if self.result is not None:
            return self.result
        code = self.proc.exitcode
        how = (f"was killed by signal {-code}" if code is not None and code < 0
               else f"exited with status {code}")
        return {"status": "failed", "error": (
            f"{self.task.input}: the worker process {how} before finishing; rerun the batch "
            "to redo it")}


def _stop_workers(workers: list[_Worker]) -> None:
    """SIGTERM each running worker, give it time to clean up, then kill what is left."""
    for w in workers:
        with contextlib.suppress(OSError, ValueError):
            w.proc.terminate()
    deadline = time.monotonic() + _STOP_GRACE_S
    for w in workers:
        w.proc.join(max(0.0, deadline - time.monotonic()))
        if w.proc.is_alive():
            w.proc.kill()
            w.proc.join()
        w.conn.close()


class _Stopped(KeyboardInterrupt):
    """SIGTERM (or the parent's death) in a worker, unwound so its temporary file goes."""


def _raise_stopped(signum: int, frame: object) -> None:
    raise _Stopped


def _watch_parent(parent: int) -> None:
    """Stop this worker when its parent process is gone (reparented: ``kill -9``)."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os.kill(os.getpid(), signal.SIGTERM)


def _die_with_parent() -> None:
    """Linux: have the kernel send SIGTERM the moment the parent dies (no polling window in
    which a worker could finish an output its dead parent will never record)."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG


def _worker_main(task: Task, conn: Any, parent: int) -> None:
    """Body of a worker process: run one task and send its result to the parent."""
    signal.signal(signal.SIGTERM, _raise_stopped)
    _die_with_parent()
    # Elsewhere (and should the parent have died before prctl): poll for reparenting.
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    try:
        result = run_task(task)
    except KeyboardInterrupt:
        sys.exit(130)  # Ctrl-C or stopped: the temporary output is already removed
    with contextlib.suppress(OSError):
        conn.send(result)
    conn.close()


def scheduler_warning(address: str) -> str | None:
    """A warning for a scheduler reached in the clear from beyond this machine, or None.

    A Dask scheduler runs whatever its clients submit on its workers, so a plain
    ``tcp://`` scheduler on a non-loopback address lets anyone who reaches that port run
    code there; ``tls://`` with certificates (:class:`DaskExecutor`) does not.
    """
    scheme, _, rest = address.partition("://")
    if not rest:
        scheme, rest = "tcp", address
    if scheme != "tcp":
        return None
    host = rest.rsplit(":", 1)[0].strip("[]") if ":" in rest else rest
    if host in ("localhost", "") or host.startswith("127.") or host == "::1":
        return None
    return (f"the Dask scheduler {address} is reached over plain TCP: anyone who can reach that "
            "port can run code on its workers; use tls:// with certificates (--tls-ca-file, "
            "--tls-cert, --tls-key) across hosts, or keep it on a private network")


def dask_security(address: str, ca_file: str | None = None, cert: str | None = None,
                  key: str | None = None) -> Any:
    """The ``distributed.Security`` for a scheduler address, or None for plain TCP.

    Certificates come from the arguments, else from Dask's own configuration
    (``distributed.comm.tls.ca-file``, ``.client.cert``, ``.client.key``, e.g. set by
    ``DASK_DISTRIBUTED__COMM__TLS__CA_FILE``).

    Raises
    ------
    InvalidArgumentError
        If certificates are given for a non-TLS address, a file is missing, or a
        ``tls://`` address has no CA file and client certificate.
    """
    given = {"--tls-ca-file": ca_file, "--tls-cert": cert, "--tls-key": key}
    if not address.startswith("tls://"):
        named = [k for k, v in given.items() if v]
        if named:
            raise InvalidArgumentError(f"{', '.join(named)} need a tls:// scheduler address, "
                                       f"not {address}")
        return None
    for flag, path in given.items():
        if path and not os.path.isfile(path):
            raise InvalidArgumentError(f"{flag} {path}: no such file")
    from distributed.security import Security

    sec = Security(tls_ca_file=ca_file, tls_client_cert=cert, tls_client_key=key,
                   require_encryption=True) if any(given.values()) else Security()
    if not sec.tls_ca_file or not sec.tls_client_cert:
        raise InvalidArgumentError(
            f"{address} needs certificates: pass --tls-ca-file CA.pem and --tls-cert CERT.pem "
            "(and --tls-key KEY.pem unless the key is in the certificate file), or set them "
            "in Dask's configuration (distributed.comm.tls)")
    return sec


#: Loggers of Dask and the event loop it runs on: while a batch talks to a cluster they are
#: kept quiet, so that a cluster dying mid-batch shows only zbvideo's own lines (the failed
#: inputs and the summary), not ``distributed``'s tracebacks (CommClosedError, CancelledError).
_DASK_LOGGERS = ("distributed", "tornado", "asyncio", "bokeh")


@contextlib.contextmanager
def quiet_dask_loggers() -> Iterator[None]:
    """Silence :data:`_DASK_LOGGERS` (levels and propagation restored afterwards)."""
    import logging

    saved = []
    names = set(_DASK_LOGGERS) | {n for n in logging.root.manager.loggerDict
                                  if n.split(".", 1)[0] in _DASK_LOGGERS}
    for name in sorted(names):  # children too: distributed sets some children's levels
        log = logging.getLogger(name)
        saved.append((log, log.level, log.propagate, log.disabled))
        log.setLevel(logging.CRITICAL + 1)
        log.propagate = False
        log.disabled = True
    try:
        yield
    finally:
        for log, level, propagate, disabled in saved:
            log.setLevel(level)
            log.propagate = propagate
            log.disabled = disabled


class DaskExecutor:
    """Tasks on a Dask distributed cluster (``pip install zbvideo[dask]``).

    Workers must see the same paths (shared storage) and have zbvideo
    installed. A task whose worker dies is rescheduled by the scheduler on
    another worker (up to its ``allowed-failures``); outputs are written
    atomically, so a killed task leaves nothing under the output name.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://127.0.0.1:8786`` or ``tls://10.0.0.5:8786``.
    security : distributed.Security, optional
        TLS certificates for a ``tls://`` address (see :func:`dask_security`).
    """

    name = "dask"

    def __init__(self, address: str, security: Any = None) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise InvalidArgumentError(
                "--scheduler needs dask.distributed: pip install 'zbvideo[dask]'") from None
        self._quiet = contextlib.ExitStack()
        # For the executor's life (the command's, for zbvideo batch): the client's own
        # clean-up at exit logs too. See _DASK_LOGGERS.
        self._quiet.enter_context(quiet_dask_loggers())
        try:
            self.client = Client(address, timeout="10s", security=security)
        except (OSError, TimeoutError, ValueError) as exc:
            self._quiet.close()
            raise InvalidArgumentError(
                f"cannot reach the Dask scheduler at {address} ({exc}); start one with "
                "'dask scheduler' and workers with 'dask worker ADDRESS'") from None
        except BaseException:
            self._quiet.close()
            raise
        self.address = address

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[Task, dict[str, Any]]]:
        """Submit every task; yield results as they complete."""
        from distributed import as_completed as dask_completed

        futures: list[Any] = []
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
            # Interrupted: queued tasks must not start (a running one cannot be stopped
            # from here; see run_batch's report).
            with contextlib.suppress(Exception):
                self.client.cancel([f for f in futures if not f.done()])
            with contextlib.suppress(Exception):  # a dead cluster: nothing left to close
                self.client.close()

"""``zbvideo batch JOBS.toml [--scheduler tcp://HOST:PORT]``: correct many inputs."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from zbvideo.cli.common import print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``batch`` subcommand."""
    p = sub.add_parser(
        "batch", help="correct every input of a job file (resumable)",
        description="Run a TOML job file: output_dir and [[job]] tables with an input (path "
                    "or glob), an optional preset and any setting of correct. Finished "
                    "outputs are recorded in output_dir/.zbvideo-batch.json; a rerun skips "
                    "those still complete and redoes the rest.")
    p.add_argument("jobs", metavar="JOBS.toml", help="the job file")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed cluster (tls://HOST:PORT with certificates, "
                        "or tcp://127.0.0.1:PORT) instead of local processes")
    p.add_argument("--tls-ca-file", metavar="CA.pem",
                   help="with a tls:// scheduler: the certificate authority that signed the "
                        "scheduler's certificate")
    p.add_argument("--tls-cert", metavar="CERT.pem",
                   help="with a tls:// scheduler: this client's certificate")
    p.add_argument("--tls-key", metavar="KEY.pem",
                   help="with a tls:// scheduler: this client's private key (if not in CERT)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: the job file's, or half the cores; "
                        "0 runs every input in this process)")
    p.add_argument("--dry-run", action="store_true",
                   help="show what would be done (creates and writes nothing)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace files found under output names that this batch did not write "
                        "(by default such an input fails and the file is kept)")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``batch``; returns 0 when every input is done, 1 when some failed."""
    from zbvideo.batch import (
        DaskExecutor,
        Executor,
        InlineExecutor,
        LocalExecutor,
        load_jobs,
        run_batch,
    )
    from zbvideo.batch.executors import dask_security, scheduler_warning
    from zbvideo.errors import InvalidArgumentError

    if args.workers is not None and args.workers < 0:
        raise InvalidArgumentError(f"--workers {args.workers} must be 0 or more")
    plan = load_jobs(args.jobs)
    executor: Executor
    if args.scheduler:
        security = dask_security(args.scheduler, args.tls_ca_file, args.tls_cert, args.tls_key)
        warning = scheduler_warning(args.scheduler)
        if warning:
            sys.stderr.write(f"zbvideo: warning: {warning}\n")
        executor = DaskExecutor(args.scheduler, security)
    elif args.tls_ca_file or args.tls_cert or args.tls_key:
        raise InvalidArgumentError("--tls-ca-file, --tls-cert and --tls-key go with "
                                   "--scheduler tls://HOST:PORT")
    elif args.workers == 0:
        executor = InlineExecutor()
    else:
        executor = LocalExecutor(args.workers or plan.workers)
    summary = run_batch(plan, executor, dry_run=args.dry_run, overwrite=args.overwrite)
    if args.json:
        print_json(summary)
    else:
        for e in summary["outputs"]:
            if e["status"] == "failed":
                sys.stdout.write(f"FAILED   {e['error']}\n")
            else:
                sys.stdout.write(f"{e['status']:<8} {e['output']}\n")
        sys.stdout.write(f"{len(summary['outputs'])} inputs: {summary['done']} done, "
                         f"{summary['skipped']} skipped, {summary['failed']} failed"
                         f"{', ' + str(summary['pending']) + ' to do' if args.dry_run else ''}"
                         f" ({summary['executor']})\n")
    if summary["failed"]:
        sys.stderr.write(f"zbvideo: error: {summary['failed']} of {len(summary['outputs'])} "
                         f"inputs failed (listed above); {_remedy(summary)}\n")
        return 1
    return 0


def _remedy(summary: dict[str, Any]) -> str:
    """What to do about the failures: a rerun retries only those a rerun can help."""
    from zbvideo.batch import REMEDIES

    failed = [e for e in summary["outputs"] if e["status"] == "failed"]
    needs = {r: sum(1 for e in failed if e.get("remedy") == r) for r in REMEDIES}
    retry = len(failed) - sum(needs.values())
    parts = [f"{n} of them: {REMEDIES[r]} (a rerun alone fails the same way)"
             if n != len(failed) else f"{REMEDIES[r]} (a rerun alone fails the same way)"
             for r, n in needs.items() if n]
    if retry:
        parts.append("rerun to retry them" if retry == len(failed)
                     else f"rerun to retry the other {retry}")
    return "; ".join(parts)

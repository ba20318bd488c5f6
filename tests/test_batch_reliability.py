"""Batch under signals, kill -9, a second batch, planted symlinks, user files and full disks.

Each test checks the guarantees the README states: one line naming what is wrong, the
documented exit status, nothing under an output name that is not complete, no temporary
file left, nothing written outside ``output_dir``, and a rerun that finishes the rest
without redoing what was complete.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import ZBVIDEO, worker_pids
from media import make_clip

from zbvideo.batch import MANIFEST_NAME, InlineExecutor, load_jobs, run_batch
from zbvideo.batch.manifest import LOCK_NAME, Manifest, OutputLock
from zbvideo.errors import OutputFileError
from zbvideo.io.checksum import frame_checksums

LINUX = Path("/proc/self/stat").exists()


@pytest.fixture(autouse=True)
def _no_user_presets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ZBVIDEO_PRESETS", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))


def _shoot(tmp_path: Path, n: int, frames: int, workers: int = 1,
           size: tuple[int, int] = (320, 240)) -> Path:
    """``n`` FFV1 clips under in/ and a job file writing FFV1 into out/."""
    (tmp_path / "in").mkdir()
    for i in range(n):
        make_clip(tmp_path / "in" / f"c{i}.mkv", codec="ffv1", size=size, n_frames=frames)
    (tmp_path / "jobs.toml").write_text(
        f'output_dir = "out"\nworkers = {workers}\n[[job]]\ninput = "in/*.mkv"\n'
        'hfov = 120\ncodec = "ffv1"\n')
    return tmp_path


def _start(cwd: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*ZBVIDEO, "batch", "jobs.toml", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(cond: object, proc: subprocess.Popen[str] | None, limit: float = 120) -> None:
    deadline = time.monotonic() + limit
    while not cond():  # type: ignore[operator]
        if proc is not None:
            assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _temps(out: Path) -> list[Path]:
    return [p for p in out.rglob("*") if "zbvideo-part" in p.name or p.name.endswith(".tmp")]


def _recorded(out: Path) -> dict[str, dict]:
    """The manifest's records of finished outputs (not the notes of outputs started)."""
    outputs = json.loads((out / MANIFEST_NAME).read_text())["outputs"]
    return {k: v for k, v in outputs.items() if "sha256" in v}


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not LINUX, reason="needs Linux /proc")
@pytest.mark.parametrize(("sig", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_stops_queued_work_and_says_what_was_written(tmp_path: Path, sig: int,
                                                            status: int) -> None:
    d = _shoot(tmp_path, n=4, frames=40)
    out = d / "out"
    proc = _start(d)
    # Let the first output finish, then signal while the second is being written.
    _wait_for(lambda: (out / MANIFEST_NAME).exists() and _temps(out), proc)
    os.kill(proc.pid, sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == status, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr
    recorded = _recorded(out)
    written = sorted(p.name for p in out.glob("*.mkv"))
    assert written == sorted(recorded)  # every output present is complete and recorded
    # No note is left for the outputs that were never written.
    assert sorted(json.loads((out / MANIFEST_NAME).read_text())["outputs"]) == written
    assert len(written) < 4  # the queued inputs never started
    assert f"{len(written)} output(s) finished and recorded" in lines[0]
    assert f"{4 - len(written)} not written" in lines[0]
    assert not _temps(out)
    for name, entry in recorded.items():
        assert len(frame_checksums(out / name).md5s()) == 40 == entry["frames"]
    before = {n: (out / n).stat().st_mtime_ns for n in written}
    r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", "--json"], cwd=d, capture_output=True,
                       text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["skipped"] == len(written) and s["done"] == 4 - len(written)
    assert {n: (out / n).stat().st_mtime_ns for n in written} == before  # none redone
    assert not _temps(out)


@pytest.mark.skipif(not LINUX, reason="needs Linux /proc")
def test_kill_9_of_batch_stops_its_workers_and_the_rerun_completes(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=2, frames=60)
    out = d / "out"
    proc = _start(d)
    workers: list[int] = []

    def working() -> bool:
        # A worker is running and writing its part file (the manifest's own ".tmp" comes
        # from the parent before any worker starts: waiting for any temp file raced).
        workers[:] = worker_pids(proc.pid)
        return bool(workers) and any("zbvideo-part" in p.name for p in _temps(out))

    _wait_for(working, proc)
    assert workers
    proc.kill()
    proc.communicate(timeout=30)
    # Orphaned workers notice and stop, removing their temporary files.
    _wait_for(lambda: not any(_alive(p) for p in workers) and not _temps(out), None, limit=30)
    # Whatever is under an output name is complete (a worker may have placed its file in the
    # instant before the kill); the dead parent never recorded it.
    for done in out.glob("*.mkv"):
        assert len(frame_checksums(done).md5s()) == 60
    # The rerun, without --overwrite, takes such a file as its own (noted as started in
    # the manifest before the run) and finishes everything.
    r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", "--json"], cwd=d, capture_output=True,
                       text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["done"] == 2
    for name in ("c0.mkv", "c1.mkv"):
        assert len(frame_checksums(out / name).md5s()) == 60


@pytest.mark.skipif(not LINUX, reason="needs Linux /proc")
def test_killing_one_worker_fails_only_its_own_input(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=3, frames=40, workers=2)
    out = d / "out"
    proc = _start(d, "--json")
    _wait_for(lambda: len(worker_pids(proc.pid)) == 2 and _temps(out), proc)
    os.kill(worker_pids(proc.pid)[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stderr
    s = json.loads(stdout)
    assert s["failed"] == 1 and s["done"] == 2
    failed = [e for e in s["outputs"] if e["status"] == "failed"]
    assert "was killed by signal 9" in failed[0]["error"]
    assert not _temps(out)


def test_outputs_are_noted_as_started_before_they_run(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    out = d / "out"
    out.mkdir()
    plan = load_jobs(d / "jobs.toml")
    m = Manifest(out)
    m.start(list(plan.tasks))
    again = Manifest(out)
    task = plan.tasks[0]
    assert again.owns(task) and not again.is_complete(task)
    # A file under that name (a killed run's finished output) is redone without --overwrite.
    (out / "c0.mkv").write_bytes(b"finished by a run killed before it recorded it")
    s = run_batch(plan, InlineExecutor())
    assert s["done"] == 1 and len(frame_checksums(out / "c0.mkv").md5s()) == 2


def test_a_second_batch_on_the_same_output_dir_is_refused(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    (d / "out").mkdir()
    with OutputLock(d / "out"):
        r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml"], cwd=d, capture_output=True,
                           text=True, timeout=120, check=False)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "another zbvideo batch is running" in r.stderr and f"pid {os.getpid()}" in r.stderr
    assert not list((d / "out").glob("*.mkv"))
    # Released: the same batch now runs.
    r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml"], cwd=d, capture_output=True,
                       text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    assert (d / "out" / LOCK_NAME).exists() and (d / "out" / "c0.mkv").exists()


def test_manifest_temp_symlinks_are_never_followed(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    out = d / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    for name in (f"{MANIFEST_NAME}.tmp", f"{MANIFEST_NAME}.XXXX.tmp"):
        (out / name).symlink_to(victim)
    s = run_batch(load_jobs(d / "jobs.toml"), InlineExecutor())
    assert s["done"] == 1
    assert victim.read_text() == "keep me"
    assert (out / MANIFEST_NAME).is_file() and not (out / MANIFEST_NAME).is_symlink()


def test_manifest_that_is_a_symlink_outside_is_replaced_not_written_through(
        tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    out = d / "out"
    out.mkdir()
    victim = tmp_path / "victim.json"
    victim.write_text("{}")
    (out / MANIFEST_NAME).symlink_to(victim)
    run_batch(load_jobs(d / "jobs.toml"), InlineExecutor())
    assert victim.read_text() == "{}"
    assert not (out / MANIFEST_NAME).is_symlink()


@pytest.mark.parametrize("entry", ["[1, 2]", "\"done\"", "null", "42"])
def test_manifest_entries_that_are_not_objects_are_redone(tmp_path: Path, entry: str) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    out = d / "out"
    out.mkdir()
    (out / MANIFEST_NAME).write_text(f'{{"version": 1, "outputs": {{"c0.mkv": {entry}}}}}')
    s = run_batch(load_jobs(d / "jobs.toml"), InlineExecutor(), overwrite=True)
    assert s["done"] == 1
    assert isinstance(_recorded(out)["c0.mkv"], dict)


def test_a_file_a_user_put_at_an_output_name_is_kept_unless_overwrite(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=2, frames=2, size=(32, 24))
    out = d / "out"
    out.mkdir()
    (out / "c0.mkv").write_bytes(b"my own file")
    mine = out / ".c0.notes.part.mkv"  # looks like an old temporary name: a user's file
    mine.write_text("notes")
    r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", "--json"], cwd=d, capture_output=True,
                       text=True, timeout=120, check=False)
    assert r.returncode == 1
    s = json.loads(r.stdout)
    bad = [e for e in s["outputs"] if e["status"] == "failed"]
    assert len(bad) == 1 and "was not written by this batch" in bad[0]["error"]
    assert "--overwrite" in bad[0]["error"]
    assert (out / "c0.mkv").read_bytes() == b"my own file"
    assert mine.read_text() == "notes"
    r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", "--overwrite", "--json"], cwd=d,
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    assert len(frame_checksums(out / "c0.mkv").md5s()) == 2
    assert mine.read_text() == "notes"


def test_dry_run_creates_nothing(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", "--dry-run"], cwd=d,
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 0, r.stderr
    assert "pending" in r.stdout
    assert not (d / "out").exists()


def test_job_output_under_a_file_fails_that_input_with_one_line(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    (d / "out").mkdir()
    (d / "out" / "sub").write_text("a file, not a directory")
    (d / "jobs.toml").write_text('output_dir = "out"\n[[job]]\ninput = "in/c0.mkv"\n'
                                 'output = "sub/x.mkv"\nhfov = 120\ncodec = "ffv1"\n')
    r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", "--json"], cwd=d, capture_output=True,
                       text=True, timeout=60, check=False)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    err = json.loads(r.stdout)["outputs"][0]["error"]
    assert "cannot make the directory" in err and "sub" in err


def _mount_tmpfs(path: Path, opts: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)],
                       capture_output=True, check=False)
    return r.returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True, check=False)


def test_full_disk_while_writing_the_manifest_is_one_line_and_leaves_no_temp(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    out.mkdir()
    m = Manifest(out)
    m.entries = {"x": {"input": "x"}}

    def full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OutputFileError, match=r"cannot write \(No space left on device\)"):
        m.save()
    assert not list(out.iterdir())


def test_full_disk_tmpfs_fails_the_input_with_one_line_and_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    if not _mount_tmpfs(out, "size=256k"):
        pytest.skip("needs root and tmpfs mounts")
    try:
        (tmp_path / "in").mkdir()
        # Noise compresses badly: 12 FFV1 frames of 320x240 need far more than 256 kB.
        make_clip(tmp_path / "in" / "big.mkv", codec="ffv1", size=(320, 240), n_frames=12,
                  pattern="noise")
        (tmp_path / "jobs.toml").write_text(
            'output_dir = "out"\nworkers = 1\n[[job]]\ninput = "in/*.mkv"\n'
            'hfov = 120\ncodec = "ffv1"\n')
        r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", "--json"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=120, check=False)
        assert r.returncode in (1, 2) and "Traceback" not in r.stderr
        s = json.loads(r.stdout)
        assert s["failed"] == 1
        assert "space" in s["outputs"][0]["error"].lower()
        assert not (out / "big.mkv").exists()
        assert not _temps(out)
    finally:
        _umount(out)


def test_read_only_output_dir_is_one_line_exit_2(tmp_path: Path) -> None:
    out = tmp_path / "ro"
    if not _mount_tmpfs(out, "ro,size=64k"):
        pytest.skip("needs root and tmpfs mounts")
    try:
        make_clip(tmp_path / "in.mkv", codec="ffv1", size=(32, 24), n_frames=2)
        r = subprocess.run([*ZBVIDEO, "correct", str(tmp_path / "in.mkv"), "-o",
                            str(out / "x.mkv"), "--hfov", "120"], capture_output=True,
                           text=True, timeout=60, check=False)
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
        assert "cannot create a file" in r.stderr and "writable" in r.stderr
    finally:
        _umount(out)


@pytest.mark.parametrize(("address", "warns"), [
    ("tcp://10.0.0.5:8786", True), ("tcp://example.org:8786", True), ("10.1.2.3:8786", True),
    ("tcp://127.0.0.1:8786", False), ("tcp://localhost:8786", False),
    ("tcp://[::1]:8786", False), ("tls://10.0.0.5:8786", False),
])
def test_plain_tcp_scheduler_beyond_loopback_warns(address: str, warns: bool) -> None:
    from zbvideo.batch.executors import scheduler_warning

    w = scheduler_warning(address)
    assert (w is not None) == warns
    if warns:
        assert "run code on its workers" in w and "tls://" in w


def test_tls_flags_are_checked_before_anything_runs(tmp_path: Path) -> None:
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    for args, needle in [
        (["--scheduler", "tls://127.0.0.1:1"], "needs certificates"),
        (["--scheduler", "tcp://127.0.0.1:1", "--tls-cert", "c.pem"], "need a tls:// scheduler"),
        (["--tls-ca-file", "ca.pem"], "go with --scheduler tls://"),
        (["--scheduler", "tls://127.0.0.1:1", "--tls-ca-file", "nope.pem",
          "--tls-cert", "nope.pem"], "--tls-ca-file nope.pem: no such file"),
    ]:
        r = subprocess.run([*ZBVIDEO, "batch", "jobs.toml", *args], cwd=d, capture_output=True,
                           text=True, timeout=60, check=False)
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1 and needle in r.stderr, r.stderr
    assert not (d / "out").exists()


def _certificates(d: Path) -> dict[str, Path]:
    """A CA and one certificate it signed (for scheduler, workers and client alike)."""
    def ssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "2", "-subj", "/CN=zbvideo test CA")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "node.key", "-out", "node.csr",
        "-subj", "/CN=localhost")
    ssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "node.pem", "-days", "2")
    return {"ca": d / "ca.pem", "cert": d / "node.pem", "key": d / "node.key"}


def test_batch_runs_on_a_tls_scheduler_with_certificates(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    import shutil

    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command to make test certificates")
    from distributed.security import Security

    from zbvideo.batch import DaskExecutor
    from zbvideo.batch.executors import dask_security

    c = _certificates(tmp_path)
    sec = Security(tls_ca_file=str(c["ca"]), tls_client_cert=str(c["cert"]),
                   tls_client_key=str(c["key"]), tls_scheduler_cert=str(c["cert"]),
                   tls_scheduler_key=str(c["key"]), tls_worker_cert=str(c["cert"]),
                   tls_worker_key=str(c["key"]), require_encryption=True)
    d = _shoot(tmp_path, n=1, frames=2, size=(32, 24))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  protocol="tls://", security=sec,
                                  dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        client_sec = dask_security(address, str(c["ca"]), str(c["cert"]), str(c["key"]))
        s = run_batch(load_jobs(d / "jobs.toml"), DaskExecutor(address, client_sec))
    assert s["executor"] == "dask" and s["done"] == 1
    assert len(frame_checksums(d / "out" / "c0.mkv").md5s()) == 2

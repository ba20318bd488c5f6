"""Batch jobs: planning, local and Dask executors, resuming, killed workers, job errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import ZBVIDEO, worker_pids
from media import make_clip, make_corrupt_middle

from zbvideo.batch import MANIFEST_NAME, InlineExecutor, load_jobs, output_name, run_batch
from zbvideo.errors import ConfigError
from zbvideo.io.checksum import frame_checksums

JOBS = """output_dir = "out"
workers = 2
[[job]]
input = "shoot/*.mp4"
hfov = 120
lambda = 0.3
codec = "ffv1"
[[job]]
input = "shoot/still.mkv"
preset = "gopro-hero9-wide"
codec = "ffv1"
"""


@pytest.fixture(autouse=True)
def _no_user_presets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ZBVIDEO_PRESETS", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))


@pytest.fixture
def shoot(tmp_path: Path) -> Path:
    """A job directory: three good H.264 clips, one corrupt clip, one FFV1 clip."""
    d = tmp_path / "shoot"
    d.mkdir()
    for i in range(3):
        make_clip(d / f"c{i}.mp4", size=(48, 32), n_frames=6, pattern="edges")
    make_corrupt_middle(d / "c0.mp4", d / "broken.mp4")
    make_clip(d / "still.mkv", codec="ffv1", size=(64, 36), n_frames=4)
    (tmp_path / "jobs.toml").write_text(JOBS)
    return tmp_path


def batch(*args: object, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*ZBVIDEO, "batch", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, check=False)


GOOD = ["c0.mkv", "c1.mkv", "c2.mkv", "still.mkv"]


def _md5s(out: Path) -> dict[str, list[str]]:
    return {n: frame_checksums(out / n).md5s() for n in GOOD}


def test_plan_names_outputs_after_inputs_in_output_dir(shoot: Path) -> None:
    plan = load_jobs(shoot / "jobs.toml")
    assert plan.output_dir == (shoot / "out").resolve() and plan.workers == 2
    names = [t.name for t in plan.tasks]
    # FFV1 cannot live in MP4: those outputs get .mkv (the usual FFV1 container).
    assert names == ["broken.mkv", "c0.mkv", "c1.mkv", "c2.mkv", "still.mkv"]
    assert all(Path(t.output).parent == plan.output_dir for t in plan.tasks)
    still = plan.tasks[-1].settings
    assert still["lambda"] == 0.25 and still["lens"].endswith("GoPro_HERO9_Black_Wide_16by9.json")
    assert output_name(Path("a/c1.mp4"), None) == "c1.mp4"
    assert output_name(Path("c1.mov"), "ffv1") == "c1.mkv"
    assert output_name(Path("c1.mp4"), "prores_ks") == "c1.mov"


def test_local_then_dask_same_outputs_corrupt_reported_rerun_touches_nothing(shoot: Path
                                                                             ) -> None:
    r = batch("jobs.toml", "--json", cwd=shoot)
    assert r.returncode == 1, r.stderr  # one input failed
    s = json.loads(r.stdout)
    assert (s["done"], s["failed"], s["skipped"]) == (4, 1, 0)
    failed = [e for e in s["outputs"] if e["status"] == "failed"]
    assert failed[0]["input"].endswith("broken.mp4") and "damaged" in failed[0]["error"]
    assert "1 of 5 inputs failed" in r.stderr
    out = shoot / "out"
    assert not (out / "broken.mkv").exists()
    local = _md5s(out)
    assert all(len(v) == (4 if n == "still.mkv" else 6) for n, v in local.items())
    manifest = json.loads((out / MANIFEST_NAME).read_text())["outputs"]
    assert {n: manifest[n]["frame_md5"] for n in GOOD} == local
    stamps = {n: (out / n).stat().st_mtime_ns for n in GOOD}
    # Rerun: every finished output is verified and skipped, untouched.
    r = batch("jobs.toml", "--json", cwd=shoot)
    s = json.loads(r.stdout)
    assert (s["done"], s["skipped"], s["failed"]) == (0, 4, 1)
    assert {n: (out / n).stat().st_mtime_ns for n in GOOD} == stamps
    # A damaged output (same size, other bytes) is not "complete": it is redone.
    data = bytearray((out / "c1.mkv").read_bytes())
    data[-20] ^= 0xFF
    (out / "c1.mkv").write_bytes(bytes(data))
    s = run_batch(load_jobs(shoot / "jobs.toml"), InlineExecutor())
    assert [e["output"] for e in s["outputs"] if e["status"] == "done"] == [str(out / "c1.mkv")]
    assert _md5s(out) == local
    # The same batch on a Dask scheduler and workers (loopback) gives the same frames.
    distributed = pytest.importorskip("distributed", reason="dask.distributed not installed "
                                                            "(pip install 'zbvideo[dask]')")
    (shoot / "jobs2.toml").write_text(JOBS.replace('"out"', '"out_dask"'))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        r = batch("jobs2.toml", "--scheduler", cluster.scheduler_address, "--json", cwd=shoot)
    assert r.returncode == 1, r.stderr
    s = json.loads(r.stdout)
    assert s["executor"] == "dask" and (s["done"], s["failed"]) == (4, 1)
    assert _md5s(shoot / "out_dask") == local


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_killed_worker_leaves_no_output_and_the_rerun_completes_it(tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    make_clip(tmp_path / "in" / "long.mkv", codec="ffv1", size=(320, 240), n_frames=60)
    (tmp_path / "jobs.toml").write_text('output_dir = "out"\nworkers = 1\n[[job]]\n'
                                        'input = "in/long.mkv"\nhfov = 120\ncodec = "ffv1"\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([*ZBVIDEO, "batch", "jobs.toml", "--json"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob(".long.*.zbvideo-part.mkv")):  # the worker is writing
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        workers = worker_pids(proc.pid)
        assert workers
        for p in workers:
            os.kill(p, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr
    s = json.loads(stdout)
    assert s["failed"] == 1 and "worker process was killed by signal 9" in s["outputs"][0]["error"]
    assert not (out / "long.mkv").exists()  # nothing under the output name
    r = batch("jobs.toml", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["done"] == 1
    assert len(frame_checksums(out / "long.mkv").md5s()) == 60
    assert not list(out.glob(".long.*"))  # the killed run's temporary file is gone


@pytest.mark.parametrize(("extra", "pattern"), [
    ('[[job]]\ninput = "shoot/c0.mp4"\nlambada = 0.2\n',
     r"bad.toml: \[\[job\]\] #1: unknown key 'lambada'; did you mean 'lambda'\?"),
    ('[[job]]\ninput = "shoot/c0.mp4"\nlambda = 2\n', r"#1: 'lambda' = 2 is out of range"),
    ('[[job]]\ninput = "shoot/c0.mp4"\npreset = "nope"\n', r"#1: unknown preset 'nope'"),
    ('[[job]]\ninput = "shoot/*.avi"\n', r"#1: input 'shoot/\*.avi' matches no file"),
    ('[[job]]\ninput = "shoot/c0.mp4"\n[[job]]\ninput = "shoot/c0.mp4"\nlambda = 1\n',
     r"#2: .*c0.mp4 and .*c0.mp4 \(job #1\) would both be written as"),
    ('[[job]]\ninput = "shoot/c0.mp4"\noutput = "../x.mp4"\n', r"must stay inside output_dir"),
    ('[[job]]\ninput = "shoot/c0.mp4"\noutput = "/tmp/x.mp4"\n', r"must stay inside output_dir"),
    ('[[job]]\ninput = "shoot/c*.mp4"\noutput = "x.mp4"\n', r"'output' names one file"),
    ('[[job]]\nhfov = 100\n', r"#1: 'input' must be given"),
    ('workers = 0\n[[job]]\ninput = "shoot/c0.mp4"\n', r"workers = 0 must be"),
    ('[[job]]\ninput = "shoot/c0.mp4"\non_corrupt = "ignore"\n',
     r"#1: 'on_corrupt' = 'ignore' is not one of abort, skip"),
    ('[[job]]\ninput = "shoot/c0.mp4"\nsize = "big"\n',
     r"#1: 'size': size 'big' is not WxH in pixels .*e\.g\. size = \"1920x1080\""),
    ('[[job]]\ninput = "shoot/c0.mp4"\ncrop = "0,0,-4,4"\n', r"#1: 'crop': crop .* W,H > 0"),
    ('[[job]]\ninput = "shoot/c0.mp4"\nfloat_maps = "yes"\n',
     r"#1: 'float_maps' must be true or false"),
    ('[[job]]\ninput = "shoot/c0.mp4"\nocio_config = "none.ocio"\n',
     r"#1: 'ocio_config' 'none.ocio' is not a file"),
    ('[[job]]\ninput = "shoot/c0.mp4"\non_corupt = "skip"\n',
     r"unknown key 'on_corupt'; did you mean 'on_corrupt'"),
])
def test_job_errors_name_file_job_and_key(shoot: Path, extra: str, pattern: str) -> None:
    (shoot / "bad.toml").write_text('output_dir = "out"\n' + extra)
    with pytest.raises(ConfigError, match=pattern):
        load_jobs(shoot / "bad.toml")


@pytest.mark.parametrize("extra", ['[[job]]\ninput = "shoot/c0.mp4"\nlambada = 0.2\n',
                                   '[[job]]\ninput = "shoot/c0.mp4"\noutput = "../x.mp4"\n'])
def test_job_errors_exit_2_one_line_nothing_written(shoot: Path, extra: str) -> None:
    (shoot / "bad.toml").write_text('output_dir = "out"\n' + extra)
    r = batch("bad.toml", cwd=shoot)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith("zbvideo: error: ") and "bad.toml: [[job]] #1: " in r.stderr
    assert not (shoot / "out").exists() and not (shoot / "x.mp4").exists()


def test_job_options_do_what_the_correct_flags_do(shoot: Path) -> None:
    """The rest of ``correct``'s flags as job keys: a batch job and ``zbvideo correct`` with
    the same settings write the same frames (framemd5), the corrupt input included when
    the job drops its damaged frame (``on_corrupt = "skip"``)."""
    (shoot / "opts.toml").write_text(
        'output_dir = "opts"\n[[job]]\ninput = "shoot/broken.mp4"\nhfov = 110\n'
        'lambda = 0.5\ncodec = "ffv1"\nsize = "40x24"\npix_fmt = "yuv444p"\n'
        'on_corrupt = "skip"\nchroma_location = "center"\ncopy_streams = false\n')
    r = batch("opts.toml", "--json", cwd=shoot)
    assert r.returncode == 0, r.stderr
    out = shoot / "opts" / "broken.mkv"
    cli = subprocess.run(
        [*ZBVIDEO, "correct", "shoot/broken.mp4", "-o", "cli.mkv", "--hfov", "110",
         "--lambda", "0.5", "--codec", "ffv1", "--size", "40x24", "--pix-fmt", "yuv444p",
         "--on-corrupt", "skip", "--chroma-location", "center", "--no-copy-streams",
         "--json"], cwd=shoot, capture_output=True, text=True, timeout=120, check=False)
    assert cli.returncode == 0, cli.stderr
    assert json.loads(cli.stdout)["frames_skipped"] >= 1  # the damaged frame was dropped
    batch_md5 = frame_checksums(out).md5s()
    assert batch_md5 == frame_checksums(shoot / "cli.mkv").md5s() and len(batch_md5) >= 4
    # The options are part of the settings' fingerprint: another option, another output.
    plan = load_jobs(shoot / "opts.toml")
    (shoot / "opts2.toml").write_text((shoot / "opts.toml").read_text()
                                      .replace('"center"', '"left"'))
    assert load_jobs(shoot / "opts2.toml").tasks[0].fingerprint != plan.tasks[0].fingerprint
    assert plan.tasks[0].settings["size"] == "40x24"


def test_output_dir_is_required_and_unknown_top_keys_are_named(shoot: Path) -> None:
    (shoot / "bad.toml").write_text('outptu_dir = "out"\n[[job]]\ninput = "shoot/c0.mp4"\n')
    with pytest.raises(ConfigError, match=r"unknown key 'outptu_dir'; did you mean 'output_dir'"):
        load_jobs(shoot / "bad.toml")
    (shoot / "bad.toml").write_text('[[job]]\ninput = "shoot/c0.mp4"\n')
    with pytest.raises(ConfigError, match="output_dir must be given"):
        load_jobs(shoot / "bad.toml")


def test_dask_worker_killed_mid_job_is_replaced_and_the_output_completes(tmp_path: Path
                                                                        ) -> None:
    distributed = pytest.importorskip("distributed", reason="dask.distributed not installed "
                                                            "(pip install 'zbvideo[dask]')")
    (tmp_path / "in").mkdir()
    make_clip(tmp_path / "in" / "long.mkv", codec="ffv1", size=(320, 240), n_frames=60)
    (tmp_path / "jobs.toml").write_text('output_dir = "out"\n[[job]]\ninput = "in/long.mkv"\n'
                                        'hfov = 120\ncodec = "ffv1"\n')
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        proc = subprocess.Popen([*ZBVIDEO, "batch", "jobs.toml", "--json", "--scheduler",
                                 cluster.scheduler_address], cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 120
            busy: list[str] = []
            while not busy:  # the task is on a worker and writing its temporary file
                assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
                if list(out.glob(".long.*.zbvideo-part.mkv")):
                    busy = [w for w, keys in client.processing().items() if keys]
                time.sleep(0.05)
            pid = client.run(os.getpid, workers=busy)[busy[0]]
            os.kill(pid, signal.SIGKILL)
            stdout, stderr = proc.communicate(timeout=180)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, stderr
    s = json.loads(stdout)
    assert s["done"] == 1 and s["failed"] == 0
    assert len(frame_checksums(out / "long.mkv").md5s()) == 60
    assert not list(out.glob(".long.*"))  # the killed attempt's temporary file is gone

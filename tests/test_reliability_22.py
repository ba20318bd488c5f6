"""Issue 22: bad names, paths, numbers and files found on a quiet machine.

Each refusal runs the installed command (``python -m zbvideo``) and must end with one
line on stderr naming what is wrong and what to do, exit status 2, no traceback,
nothing under the target name and the input untouched.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import ZBVIDEO
from media import make_clip

from zbvideo.errors import InputFileError, OutputFileError
from zbvideo.io import output as output_mod
from zbvideo.io.output import atomic_output, check_input, remove_stale_parts


def _run(*args: object, cwd: Path, timeout: float = 120,
         **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*ZBVIDEO, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, check=False, **kw)  # type: ignore[call-overload]


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _one_line(r: subprocess.CompletedProcess[str], *needles: str, status: int = 2) -> None:
    assert r.returncode == status, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("zbvideo: error: "), r.stderr
    for n in needles:
        assert n in r.stderr, r.stderr


def _parts(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if output_mod.TEMP_MARKER in p.name)


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    """A 64x48 H.264 clip of 6 frames."""
    return make_clip(tmp_path / "clip.mp4", n_frames=6).path


@pytest.fixture
def still(tmp_path: Path) -> Path:
    """A 96x64 PNG with some texture."""
    p = tmp_path / "still.png"
    rng = np.random.default_rng(1)
    cv2.imwrite(str(p), rng.integers(0, 255, (64, 96, 3), dtype=np.uint8))
    return p


# -- 1: names that are not UTF-8 --------------------------------------------------------------
def test_a_still_output_name_that_is_not_utf8_is_written(still: Path) -> None:
    name = os.fsdecode(b"\xfe.png")
    r = _run("correct", still.name, "-o", name, "--hfov", "100", "--quiet", cwd=still.parent)
    assert r.returncode == 0, r.stderr
    assert (still.parent / name).stat().st_size > 0
    assert _parts(still.parent) == []


def test_a_still_input_name_that_is_not_utf8_is_read(still: Path) -> None:
    src = still.parent / os.fsdecode(b"\xfd.png")
    shutil.copy(still, src)
    r = _run("correct", src.name, "-o", "out.png", "--hfov", "100", "--quiet",
             cwd=still.parent)
    assert r.returncode == 0, r.stderr
    assert (still.parent / "out.png").stat().st_size > 0


def test_batch_on_an_input_name_that_is_not_utf8(clip: Path, tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    name = os.fsdecode(b"\xff.mp4")
    shutil.copy(clip, tmp_path / "in" / name)
    (tmp_path / "jobs.toml").write_text('output_dir = "out"\n[[job]]\ninput = "in/*.mp4"\n'
                                        "hfov = 100\n")
    env = {**os.environ, "PYTHONIOENCODING": "utf-8:strict"}  # a UTF-8 locale's stdout
    r = _run("batch", "jobs.toml", cwd=tmp_path, env=env, errors="surrogateescape")
    assert r.returncode == 0, r.stderr
    assert os.fsdecode(b"out/\xff.mp4") in r.stdout  # the name's own bytes
    assert "Traceback" not in r.stderr
    assert (tmp_path / "out" / name).stat().st_size > 0
    r = _run("batch", "jobs.toml", cwd=tmp_path, env=env,  # the manifest
             errors="surrogateescape")  # reads it back
    assert r.returncode == 0 and "1 skipped" in r.stdout, (r.stdout, r.stderr)


def test_plan_names_that_are_not_utf8(still: Path) -> None:
    keys, report = os.fsdecode(b"\xfb.toml"), os.fsdecode(b"\xfa.png")
    src = still.parent / os.fsdecode(b"\xf9.png")
    shutil.copy(still, src)
    r = _run("plan", src.name, "-o", keys, "--report", report, "--hfov", "100",
             cwd=still.parent)
    assert r.returncode == 0, r.stderr
    assert (still.parent / keys).read_text(encoding="utf-8").startswith("# zbvideo plan of")
    assert (still.parent / report).stat().st_size > 0


# -- 2: an input behind a directory the user cannot enter ---------------------------------------
def test_check_input_on_a_path_that_cannot_be_reached(monkeypatch: pytest.MonkeyPatch,
                                                      tmp_path: Path) -> None:
    def denied(self: Path, *a: object, **k: object) -> bool:
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "exists", denied)
    with pytest.raises(InputFileError, match=r"clip\.mp4: cannot be reached: a directory on its "
                                             "path is not accessible"):
        check_input(tmp_path / "locked" / "clip.mp4")


def _as_nobody() -> list[str] | None:
    """A command prefix running as user nobody, if this is root and nobody can run Python."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        return None
    prefix = ["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups"]
    try:
        ok = subprocess.run([*prefix, sys.executable, "-c", "import zbvideo"], timeout=60,
                            capture_output=True, env={**os.environ}, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return prefix if ok.returncode == 0 else None


def test_an_input_in_a_directory_the_user_cannot_enter(clip: Path, tmp_path: Path) -> None:
    prefix = _as_nobody()
    if prefix is None:
        pytest.skip("needs root and a Python that user nobody may run")
    locked = tmp_path / "d" / "locked"
    locked.mkdir(parents=True)
    shutil.copy(clip, locked / "clip.mp4")
    locked.chmod(0o700)
    tmp_path.chmod(0o777)
    (tmp_path / "d").chmod(0o777)
    r = subprocess.run([*prefix, *ZBVIDEO, "correct", "d/locked/clip.mp4", "-o", "out.mp4",
                        "--hfov", "100"], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, check=False)
    _one_line(r, "d/locked/clip.mp4", "not accessible")
    assert not (tmp_path / "out.mp4").exists()


# -- 3: names over 255 bytes ---------------------------------------------------------------------
@pytest.mark.parametrize("cmd", ["correct", "plan", "plan-report", "studio"])
def test_names_over_255_bytes_are_refused_up_front(cmd: str, clip: Path) -> None:
    long = "é" * 130  # 260 bytes in UTF-8, 130 characters
    before = _digest(clip)
    args = {"correct": ["correct", clip.name, "-o", f"{long}.mp4"],
            "plan": ["plan", clip.name, "-o", f"{long}.toml"],
            "plan-report": ["plan", clip.name, "-o", "k.toml", "--report", f"{long}.png"],
            "studio": ["studio", clip.name, "--save", f"{long}.toml", "--port", "0"]}[cmd]
    r = _run(*args, "--hfov", "100", cwd=clip.parent, timeout=60)
    _one_line(r, "bytes", "255", "shorter name")
    assert sorted(p.name for p in clip.parent.iterdir()) == [clip.name]
    assert _digest(clip) == before


# -- 9: part files of a killed run ----------------------------------------------------------------
def test_a_part_file_of_a_dead_process_is_removed(tmp_path: Path) -> None:
    target = tmp_path / "out.png"
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()  # a process id that is gone (not reused this soon)
    dead = tmp_path / f".out.p{child.pid}.abcd1234{output_mod.TEMP_MARKER}.png"
    dead.write_bytes(b"partial")
    live = tmp_path / f".out.p{os.getpid()}.abcd1234{output_mod.TEMP_MARKER}.png"
    live.write_bytes(b"mine")  # this very process: alive
    old = tmp_path / f".out.abcd1234{output_mod.TEMP_MARKER}.png"  # no process id: kept
    old.write_bytes(b"old")
    other = tmp_path / f".other.p{child.pid}.abcd1234{output_mod.TEMP_MARKER}.png"
    other.write_bytes(b"another target")
    assert remove_stale_parts(target) == [dead]
    assert live.exists() and old.exists() and other.exists()


def test_a_part_file_locked_by_its_writer_is_kept(tmp_path: Path) -> None:
    """Another machine's (or PID namespace's) writer: its id is unknown here, its lock not."""
    target = tmp_path / "out.png"
    with atomic_output(target) as tmp:
        tmp.write_bytes(b"data")
        foreign = tmp.with_name(tmp.name.replace(f".p{os.getpid()}.", ".p999999999."))
        os.link(tmp, foreign)  # the same file, so the same (held) lock
        assert remove_stale_parts(target) == []
        assert foreign.exists()
        foreign.unlink()
    assert target.read_bytes() == b"data"


def test_kill_9_of_correct_leaves_a_part_file_that_the_next_run_removes(clip: Path) -> None:
    big = make_clip(clip.parent / "long.mp4", n_frames=240, size=(320, 240)).path
    before = _digest(big)
    proc = subprocess.Popen([*ZBVIDEO, "correct", big.name, "-o", "out.mkv", "--hfov", "100",
                             "--codec", "ffv1", "--quiet"], cwd=clip.parent,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not any(p.stat().st_size > 0 for p in clip.parent.iterdir()
                      if output_mod.TEMP_MARKER in p.name):
            assert proc.poll() is None, "the run ended before it was killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert len(_parts(clip.parent)) == 1 and not (clip.parent / "out.mkv").exists()
    r = _run("correct", clip.name, "-o", "out.mkv", "--hfov", "100", "--codec", "ffv1",
             "--quiet", cwd=clip.parent)
    assert r.returncode == 0, r.stderr
    assert _parts(clip.parent) == []
    assert (clip.parent / "out.mkv").stat().st_size > 0
    assert _digest(big) == before


def test_check_output_refuses_a_long_component() -> None:
    with pytest.raises(OutputFileError, match="300 bytes"):
        output_mod.check_output(Path("a" * 300 + ".mp4").with_suffix(""))


# -- 4: pictures too small to analyse, sampling numbers out of range ------------------------------
@pytest.mark.parametrize(("size", "flags", "words"), [
    ((1, 1), [], ["tiny.png", "1x1 px", "16 px a side", "--lambda"]),
    ((2, 2), [], ["tiny.png", "2x2 px", "16 px a side"]),
    ((640, 8), [], ["tiny.png", "640x8 px", "16 px a side"]),
    ((96, 64), ["--analysis-width", "1"], ["--analysis-width 1", "16 to 8192"]),
    ((96, 64), ["--analysis-width", "0"], ["--analysis-width 0"]),
])
def test_plan_refuses_pictures_too_small_to_analyse(tmp_path: Path, size: tuple[int, int],
                                                    flags: list[str], words: list[str]) -> None:
    src = tmp_path / "tiny.png"
    cv2.imwrite(str(src), np.full((size[1], size[0], 3), 90, np.uint8))
    r = _run("plan", src.name, "-o", "k.toml", "--hfov", "100", *flags, cwd=tmp_path)
    _one_line(r, *words)
    assert not (tmp_path / "k.toml").exists()


def test_correct_lambda_auto_refuses_a_tiny_picture(tmp_path: Path) -> None:
    src = tmp_path / "tiny.png"
    cv2.imwrite(str(src), np.full((2, 2, 3), 90, np.uint8))
    r = _run("correct", src.name, "-o", "out.png", "--hfov", "100", "--lambda", "auto",
             cwd=tmp_path)
    _one_line(r, "tiny.png", "2x2 px", "--lambda")
    assert not (tmp_path / "out.png").exists()


@pytest.mark.parametrize("rate", ["1e-300", "1e-4", "1e300", "5000"])
def test_plan_refuses_a_rate_out_of_range(clip: Path, rate: str) -> None:
    r = _run("plan", clip.name, "-o", "k.toml", "--hfov", "100", "--rate", rate,
             cwd=clip.parent)
    _one_line(r, "--rate", "0.001 to 1000")


# -- 5: --report never replaces the input ---------------------------------------------------------
@pytest.mark.parametrize("how", ["same", "hardlink", "symlink"])
def test_plan_report_may_not_be_the_input(still: Path, how: str) -> None:
    before = _digest(still)
    report = {"same": still.name, "hardlink": "hl.png", "symlink": "sl.png"}[how]
    if how == "hardlink":
        os.link(still, still.parent / report)
    elif how == "symlink":
        (still.parent / report).symlink_to(still.name)
    r = _run("plan", still.name, "-o", "k.toml", "--report", report, "--overwrite",
             "--hfov", "100", cwd=still.parent)
    _one_line(r, report, "is the input")
    assert _digest(still) == before
    assert not (still.parent / "k.toml").exists()


def test_plan_report_may_not_be_the_keyframe_file(still: Path) -> None:
    r = _run("plan", still.name, "-o", "k.png", "--report", "k.png", "--hfov", "100",
             cwd=still.parent)
    _one_line(r, "k.png", "--report names the keyframe file")
    assert not (still.parent / "k.png").exists()


# -- 16: what a batch says when a rerun cannot help -----------------------------------------------
def _batch_dir(tmp_path: Path, clip: Path) -> Path:
    (tmp_path / "in").mkdir()
    shutil.copy(clip, tmp_path / "in" / "a.mp4")
    (tmp_path / "jobs.toml").write_text('output_dir = "out"\n[[job]]\ninput = "in/*.mp4"\n'
                                        "hfov = 100\n")
    return tmp_path


def test_batch_with_a_corrupt_manifest_says_so_and_names_overwrite(clip: Path,
                                                                     tmp_path: Path) -> None:
    d = _batch_dir(tmp_path, clip)
    assert _run("batch", "jobs.toml", cwd=d).returncode == 0
    (d / "out" / ".zbvideo-batch.json").write_text("{not json")
    before = _digest(d / "out" / "a.mp4")
    r = _run("batch", "jobs.toml", cwd=d)
    assert r.returncode == 1
    assert "manifest" in r.stdout and "unreadable" in r.stdout and "not valid JSON" in r.stdout
    assert "--overwrite" in r.stdout
    _one_line(r, "pass --overwrite", "a rerun alone fails the same way", status=1)
    assert "rerun to retry" not in r.stderr
    assert _digest(d / "out" / "a.mp4") == before  # kept
    assert _run("batch", "jobs.toml", "--overwrite", cwd=d).returncode == 0


def test_batch_keeping_a_user_file_does_not_say_rerun(clip: Path, tmp_path: Path) -> None:
    d = _batch_dir(tmp_path, clip)
    (d / "out").mkdir()
    (d / "out" / "a.mp4").write_bytes(b"mine")
    r = _run("batch", "jobs.toml", cwd=d)
    _one_line(r, "pass --overwrite", status=1)
    assert "rerun to retry" not in r.stderr
    assert (d / "out" / "a.mp4").read_bytes() == b"mine"


def test_batch_output_that_is_a_hard_link_of_the_input_says_it_is_the_input(
        clip: Path, tmp_path: Path) -> None:
    d = _batch_dir(tmp_path, clip)
    (d / "out").mkdir()
    os.link(d / "in" / "a.mp4", d / "out" / "a.mp4")
    before = _digest(d / "in" / "a.mp4")
    for extra in ((), ("--overwrite",)):
        r = _run("batch", "jobs.toml", *extra, cwd=d)
        assert "is the input itself" in r.stdout, r.stdout
        assert "--overwrite to replace" not in r.stdout
        _one_line(r, "change their output names", status=1)
        assert _digest(d / "in" / "a.mp4") == before


# -- 6: numbers bounded before exact arithmetic ---------------------------------------------------
@pytest.mark.parametrize(("flag", "value", "words"), [
    ("--time", "1e400", ["is too large", "1e+12"]),
    ("--time", "1e309", ["is too large"]),
    ("--time", "99999999999999999999999", ["is too large"]),
    ("--time", "1e100000000", ["is too large"]),
    ("--time", "-1e100000000", ["is negative"]),
    ("--time", "1e-100000000", ["decimal places"]),
    ("--time", "1" * 90, ["significant digits"]),
    ("--time", "1/0", ["divides by zero"]),
    ("--preview-at", "1e400", ["is too large"]),
    ("--preview-at", "1e100000000", ["is too large"]),
])
def test_huge_times_are_refused_at_once(clip: Path, flag: str, value: str,
                                        words: list[str]) -> None:
    if flag == "--time":
        args = ["preview", clip.name, "-o", "p.png", f"--time={value}"]
    else:
        args = ["correct", clip.name, "--preview", "p.png", f"--preview-at={value}"]
    t0 = time.monotonic()
    r = _run(*args, "--hfov", "100", cwd=clip.parent, timeout=60)
    assert time.monotonic() - t0 < 30  # 1e100000000 used to run for minutes
    _one_line(r, flag, *words)
    assert not (clip.parent / "p.png").exists()


@pytest.mark.parametrize(("text", "words"), [
    ("time = 1e300", ["'time' = 1e+300 is too large", "1e+12"]),
    ("time = 1e-300", ["decimal places"]),
    ("time = -0.5", ["is negative"]),
])
def test_keyframe_times_are_bounded(clip: Path, text: str, words: list[str]) -> None:
    kf = clip.parent / "kf.toml"
    kf.write_text(f"schema_version = 1\n[[key]]\ntime = 0\nlambda = 0.2\n[[key]]\n{text}\n"
                  "lambda = 0.8\n")
    r = _run("correct", clip.name, "-o", "out.mp4", "--hfov", "100", "--keyframes", kf.name,
             cwd=clip.parent)
    _one_line(r, "kf.toml", *words)
    assert not (clip.parent / "out.mp4").exists()


def test_bounded_fraction_reads_exact_numbers() -> None:
    from fractions import Fraction

    from zbvideo.errors import ConfigError
    from zbvideo.numbers import bounded_fraction, bounded_seconds, bounded_value

    assert bounded_seconds("2.5", "--time") == Fraction(5, 2)
    assert bounded_seconds("1001/30000", "--time") == Fraction(1001, 30000)
    assert bounded_seconds(" 0.000 ", "--time") == 0
    assert bounded_seconds("1e12", "--time") == 10**12
    assert bounded_fraction("-3e2", "x", lo=-1000, hi=1000) == -300
    assert bounded_value(1.96, "t", lo=0, hi=10) == Fraction(49, 25)
    with pytest.raises(ConfigError, match=r"t = an integer of 16610 bits is too large: give "
                                          r"a number of at most 10"):
        bounded_value(10**5000, "t", hi=10, error=ConfigError)
    for bad in ("1.0000000000001e12", "1e13", "nan", "", "1e", "e5", ".", "--1"):
        with pytest.raises(ValueError, match="--time"):
            bounded_seconds(bad, "--time")


# -- 7, 15: lens files ----------------------------------------------------------------------------
_KALIBR = ("cam0:\n  camera_model: pinhole\n  distortion_model: radtan\n"
           "  intrinsics: [300, 300, 32, 24]\n  resolution: [64, 48]\n"
           "  distortion_coeffs: [{k}]\n")
_OCAM = ("#polynomial coefficients for the DIRECT mapping function\n{count} -100 0 0.001\n"
         "#polynomial coefficients for the inverse mapping function\n3 100 10 1\n"
         "#center\n24 32\n#affine\n1 0 0\n#image size\n48 64\n")


@pytest.mark.parametrize(("name", "text", "words"), [
    ("k1.yaml", _KALIBR.format(k="1e300, 0, 0, 0"),
     ["'cam0.distortion_coeffs'[0] = 1e+300", "beyond"]),
    ("ocam.txt", _OCAM.format(count="1e400"), ["direct polynomial", "count inf", "0 to 32"]),
    ("ocam2.txt", _OCAM.format(count="99999"), ["direct polynomial", "count 99999"]),
    ("alias.yaml", "a: &x [1, 2]\ncamera_matrix: *x\n",
     ["YAML aliases (*name) are not accepted", "line 2"]),
    ("null.yaml", "cam0: null\n", ["'cam0' is empty (null)"]),
    ("nocam.yaml", "T_cn_cnm1: [1, 2]\ncam_overlaps: []\n", ["camchain without a camera"]),
    ("top.yaml", "intrinsics: [300, 300, 32, 24]\nresolution: [64, 48]\n",
     ["at the top level", "cam0"]),
    ("fx.yaml", "camera_matrix: [" + "1" + "0" * 100 + ", 0, 32, 0, 300, 24, 0, 0, 1]\n"
     "distortion_coefficients: [0, 0, 0, 0, 0]\nimage_width: 64\nimage_height: 48\n",
     ["'camera_matrix' fx = 1e+100", "focal length"]),
])
def test_bad_lens_files_name_file_key_and_cause(clip: Path, name: str, text: str,
                                                words: list[str]) -> None:
    (clip.parent / name).write_text(text)
    r = _run("correct", clip.name, "-o", "out.mp4", "--lens", name, cwd=clip.parent)
    _one_line(r, name, *words)
    assert not (clip.parent / "out.mp4").exists()


def test_a_lens_file_of_many_coefficients_is_refused_at_once(clip: Path) -> None:
    """3 million coefficients took 122 s and 2.4 GB; 200 000 (1 MB) still 11 s."""
    lens = clip.parent / "big.yaml"
    lens.write_text(_KALIBR.format(k=", ".join(["0.1"] * 200_000)))
    t0 = time.monotonic()
    r = _run("correct", clip.name, "-o", "out.mp4", "--lens", lens.name, cwd=clip.parent)
    assert time.monotonic() - t0 < 8
    _one_line(r, "big.yaml", "200", "numbers", "right file")
    lens.write_text(_KALIBR.format(k=", ".join(["0.1"] * 3_000_000)))  # 15 MB
    t0 = time.monotonic()
    r = _run("correct", clip.name, "-o", "out.mp4", "--lens", lens.name, cwd=clip.parent)
    assert time.monotonic() - t0 < 8
    _one_line(r, "big.yaml", "bytes", "right file")


# -- 8: a Dask cluster dying mid-batch ------------------------------------------------------------
def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_dask_cluster_dying_mid_batch_leaves_only_zbvideo_lines(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    py = [sys.executable, "-m"]
    sched = subprocess.Popen([*py, "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    worker = subprocess.Popen([*py, "distributed.cli.dask_worker", address, "--nworkers", "1",
                               "--nthreads", "1", "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        (tmp_path / "in").mkdir()
        for i in range(3):
            make_clip(tmp_path / "in" / f"c{i}.mp4", n_frames=150, size=(320, 240))
        (tmp_path / "jobs.toml").write_text('output_dir = "out"\n[[job]]\ninput = "in/*.mp4"\n'
                                            'hfov = 100\ncodec = "ffv1"\n')
        batch = subprocess.Popen([*ZBVIDEO, "batch", "jobs.toml", "--scheduler", address],
                                 cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True)
        deadline = time.monotonic() + 90
        out = tmp_path / "out"
        while not (out.is_dir() and any(output_mod.TEMP_MARKER in p.name
                                        for p in out.iterdir())):
            assert batch.poll() is None, batch.communicate()
            assert time.monotonic() < deadline, "no task started on the cluster"
            time.sleep(0.05)
        os.killpg(sched.pid, signal.SIGKILL)
        os.killpg(worker.pid, signal.SIGKILL)
        stdout, stderr = batch.communicate(timeout=120)
    finally:
        for proc in (sched, worker):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert batch.returncode in (1, 2), (batch.returncode, stdout, stderr)
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert lines and all(line.startswith("zbvideo: ") for line in lines), stderr


# -- 16: the negative-start warning says what is true of each container --------------------------
def test_the_negative_start_reason_is_true_of_each_container() -> None:
    from zbvideo.io.encode import _negative_start_reason

    mkv = _negative_start_reason("matroska")
    assert "cannot show" not in mkv  # a Matroska input showing -0.5 s contradicted that
    assert "unsigned" in mkv and "muxer" in mkv
    assert "edit list" in _negative_start_reason("mov,mp4,m4a,3gp,3g2,mj2")
    assert "from 0 s" in _negative_start_reason("nut")


def test_a_matroska_input_before_0_warns_with_the_true_reason(tmp_path: Path) -> None:
    from test_start_and_aspect import _negative_clip

    src = tmp_path / "neg.mkv"
    _negative_clip(src, audio_ms=None)
    r = _run("correct", src.name, "-o", "out.mkv", "--hfov", "100", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    warned = [line for line in r.stderr.splitlines() if "starts at -0.500 s" in line]
    assert len(warned) == 1, r.stderr
    assert "Matroska cluster times are unsigned" in warned[0]
    assert "cannot show anything before 0 s" not in warned[0]
    assert "moved 0.500 s later" in warned[0]

"""``zbvideo studio``: the server's refusals, its pictures and curves, the saved file, the CLI.

Plain ``http.client`` against an in-process server on a free loopback port (the
browser test is tests/test_studio_browser.py). What the page shows must be the
library's: a corrected frame is byte for byte ``zbvideo preview``'s with the same
flags, the λ(φ) ring is :class:`LambdaField`'s and the λ(t) curve
:class:`LambdaTrack`'s.
"""

from __future__ import annotations

import http.client
import io
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path
from urllib.parse import urlencode

import numpy as np
import pytest
from conftest import ZBVIDEO
from hypothesis import given
from hypothesis import strategies as st
from studio_support import small_clip, studio_with_save

from zbvideo.geometry.projection import LambdaField
from zbvideo.keyframes import Keyframes
from zbvideo.studio import open_studio
from zbvideo.studio.plan import check_detections, plan_detections
from zbvideo.studio.server import MAX_BODY, StudioServer
from zbvideo.studio.session import (
    CURVE_SAMPLES,
    RING_SAMPLES,
    Key,
    keyframes_toml,
    parse_keys,
)

HFOV = "120"


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The studio tests' 1 s 160x120 clip."""
    return small_clip(tmp_path_factory.mktemp("studio"))


@pytest.fixture()
def studio(clip: Path, tmp_path: Path) -> Iterator[tuple[StudioServer, io.StringIO, Path]]:
    """A running server (its refusal log, its --save path)."""
    with studio_with_save(clip, HFOV, tmp_path) as running:
        yield running


def request(server: StudioServer, method: str, path: str, *, token: bool | str = True,
            host: str | None = None, body: bytes | None = None,
            headers: dict[str, str] | None = None) -> tuple[int, bytes]:
    """One request on a new connection; returns (status, body)."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
    h = dict(headers or {})
    if token is True:
        h["X-Studio-Token"] = server.token
    elif token:
        h["X-Studio-Token"] = token
    if method != "GET" and "Origin" not in h:  # as the page's own fetch sends it
        h["Origin"] = f"http://127.0.0.1:{server.port}"
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    conn.putheader("Host", host if host is not None else f"127.0.0.1:{server.port}")
    for k, v in h.items():
        conn.putheader(k, v)
    if body is not None:
        conn.putheader("Content-Length", str(len(body)))
    conn.endheaders(body)
    r = conn.getresponse()
    data = r.read()
    conn.close()
    return r.status, data


def refusals(log: io.StringIO) -> list[str]:
    return [ln for ln in log.getvalue().splitlines() if " refused " in ln]


# -- security -------------------------------------------------------------------------------
def test_no_token_is_refused_and_logged_and_the_server_keeps_serving(studio) -> None:
    server, log, _ = studio
    assert request(server, "GET", "/api/info", token=False)[0] == 403
    assert request(server, "GET", "/", token=False)[0] == 403
    assert request(server, "GET", "/api/info", token="x" * 32)[0] == 403
    lines = refusals(log)
    assert len(lines) == 3 and all("403" in ln for ln in lines)
    assert server.token not in log.getvalue()  # the log never holds the secret
    status, body = request(server, "GET", "/api/info")
    assert status == 200 and json.loads(body)["width"] == 160


def test_token_by_query_and_cookie(studio) -> None:
    server, _, _ = studio
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    conn.request("GET", f"/?token={server.token}")
    r = conn.getresponse()
    page = r.read()
    assert r.status == 200 and b"zbvideo studio" in page
    cookie = r.getheader("Set-Cookie").split(";")[0]
    assert cookie == f"zbvideo_studio_{server.port}={server.token}"
    assert "HttpOnly" in r.getheader("Set-Cookie")
    status, _ = request(server, "GET", "/app.js", token=False, headers={"Cookie": cookie})
    assert status == 200


@pytest.mark.parametrize("host", ["evil.example:{port}", "127.0.0.1:1", "localhost.evil:{port}",
                                  "", "127.0.0.2:{port}"])
def test_foreign_host_header_is_refused(studio, host: str) -> None:
    server, log, _ = studio
    status, body = request(server, "GET", "/api/info", host=host.format(port=server.port))
    assert status == 403 and b"Host" in body
    assert len(refusals(log)) == 1
    assert request(server, "GET", "/api/info", host=f"localhost:{server.port}")[0] == 200


@pytest.mark.parametrize("path", ["/api/frame?file=/etc/passwd", "/api/info?path=x",
                                  "/../etc/passwd", "/%2e%2e/etc/passwd", "/app.js/..%2fx",
                                  "/api/frame?t=0&input=/etc/hosts"])
def test_a_request_naming_a_path_is_refused(studio, path: str) -> None:
    server, log, _ = studio
    status, _ = request(server, "GET", path)
    assert status == 400
    assert len(refusals(log)) == 1 and "400" in refusals(log)[0]
    assert request(server, "GET", "/api/info")[0] == 200


def test_a_body_naming_a_file_is_refused_and_nothing_written(studio, tmp_path: Path) -> None:
    server, log, save = studio
    other = tmp_path / "other.toml"
    body = json.dumps({"keys": [{"time": 0, "lambda": 0.5}], "path": str(other)}).encode()
    assert request(server, "POST", "/api/save", body=body)[0] == 400
    assert not other.exists() and not save.exists()
    assert "unknown field 'path'" in refusals(log)[0]


def test_bodies_are_size_limited_and_checked(studio) -> None:
    server, log, _ = studio
    assert request(server, "POST", "/api/curves", body=b"x" * (MAX_BODY + 1))[0] == 413
    assert request(server, "POST", "/api/curves", body=b"{not json")[0] == 400
    assert request(server, "POST", "/api/curves", body=b"[1, 2]")[0] == 400
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    conn.putrequest("POST", "/api/curves", skip_host=True)
    conn.putheader("Host", f"127.0.0.1:{server.port}")
    conn.putheader("X-Studio-Token", server.token)
    conn.putheader("Origin", f"http://127.0.0.1:{server.port}")
    conn.endheaders()
    assert conn.getresponse().status == 411  # no Content-Length
    assert len(refusals(log)) == 4
    assert request(server, "GET", "/api/info")[0] == 200


def test_bad_values_are_one_line_400s(studio) -> None:
    server, log, _ = studio
    for q in ("t=abc", "t=-1", "t=99", "lambda=2", "lambda_at=0:x", "framing=zz",
              "overlay=Q", "size=0x5", "keys=%5B1%5D", "t=1/0"):
        status, body = request(server, "GET", f"/api/frame?{q}")
        assert status == 400, q
        assert "\n" not in json.loads(body)["error"]
    assert len(refusals(log)) == 10
    assert request(server, "GET", "/api/info")[0] == 200


def test_other_methods_and_pages(studio) -> None:
    server, _, _ = studio
    assert request(server, "DELETE", "/api/info")[0] == 405
    assert request(server, "GET", "/api/save")[0] == 405
    assert request(server, "GET", "/index.html")[0] == 404


# -- what the page shows -------------------------------------------------------------------
def frame_query(**kw: str) -> str:
    return "/api/frame?" + urlencode(kw)


@pytest.mark.parametrize("flags", [
    {"t": "12/24", "lambda": "0.7", "size": "120x90"},
    {"t": "0/24", "lambda_at": "0:0.2,90:0.9,200:0.5"},
    {"t": "7/24", "mu": "0.4", "framing": "fit", "interp": "linear", "overlay": "K"},
])
def test_frame_is_byte_identical_to_zbvideo_preview(studio, clip: Path, tmp_path: Path,
                                                    run_cli, flags: dict[str, str]) -> None:
    server, _, _ = studio
    status, png = request(server, "GET", frame_query(**flags))
    assert status == 200 and png[:8] == b"\x89PNG\r\n\x1a\n"
    out = tmp_path / "preview.png"
    args = ["preview", clip, "-o", out, "--hfov", HFOV, "--time", flags["t"]]
    names = {"lambda": "--lambda", "lambda_at": "--lambda-at", "mu": "--mu", "size": "--size",
             "framing": "--framing", "interp": "--interp", "overlay": "--overlay"}
    for k, v in flags.items():
        if k in names:
            args += [names[k], v]
    r = run_cli(*args)
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == png
    # The same again (the grids and the frame now come from the caches).
    assert request(server, "GET", frame_query(**flags))[1] == png


def test_quick_jpeg_is_the_same_picture(studio) -> None:
    """fmt=jpeg encodes the picture the PNG holds (to JPEG's rounding), then the PNG is kept."""
    import cv2

    server, _, _ = studio
    q = {"t": "9/24", "lambda": "0.35", "size": "160x120"}
    status, jpg = request(server, "GET", frame_query(**q, fmt="jpeg"))
    assert status == 200 and jpg[:2] == b"\xff\xd8"
    status, png = request(server, "GET", frame_query(**q))
    a = cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR).astype(int)
    b = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR).astype(int)
    assert a.shape == b.shape == (120, 160, 3)
    assert np.abs(a - b).mean() < 3.0  # quality 90: a few code values at edges
    assert request(server, "GET", frame_query(**q, fmt="gif"))[0] == 400


def test_original_is_preview_original(studio, clip: Path, tmp_path: Path, run_cli) -> None:
    server, _, _ = studio
    status, png = request(server, "GET", frame_query(t="5/24", original="1"))
    assert status == 200
    out = tmp_path / "orig.png"
    r = run_cli("preview", clip, "-o", out, "--original", "--time", "5/24")
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == png


def test_keyed_frame_uses_the_tracks_lambda_at_its_time(studio, clip, tmp_path, run_cli) -> None:
    """With keys 0 s → λ 0.2 and 0.5 s → λ 0.8 (flat ends), frame 18 (0.75 s) is held at 0.8."""
    server, _, _ = studio
    keys = [{"time": 0, "lambda": 0.2, "directions": []},
            {"time": 0.5, "lambda": 0.8, "directions": []}]
    status, png = request(server, "GET", frame_query(t="18/24", keys=json.dumps(keys)))
    assert status == 200
    out = tmp_path / "k.png"
    assert run_cli("preview", clip, "-o", out, "--hfov", HFOV, "--lambda", "0.8",
                   "--time", "18/24").returncode == 0
    assert out.read_bytes() == png


def test_curves_are_the_librarys(studio) -> None:
    server, _, _ = studio
    body = {"t": "1/4", "lambda_at": "0:0.1,90:0.9,180:0.4"}
    status, data = request(server, "POST", "/api/curves", body=json.dumps(body).encode())
    assert status == 200
    c = json.loads(data)
    phi = np.radians(np.arange(RING_SAMPLES) * (360.0 / RING_SAMPLES))
    want = LambdaField((0.0, 90.0, 180.0), (0.1, 0.9, 0.4))(phi)
    np.testing.assert_allclose(c["ring"], want, atol=1e-6)
    assert c["ring"][0] == pytest.approx(0.1) and c["ring"][90] == pytest.approx(0.9)
    assert c["curve"] is None
    assert "--lambda-at 0:0.1,90:0.9,180:0.4" in c["command"] and "--hfov 120" in c["command"]

    keys = [{"time": 0, "lambda": 0.0, "directions": [[0, 0.5], [180, 0.1]]},
            {"time": 0.5, "lambda": 1.0, "directions": []}]
    body = {"t": "1/2", "keys": keys, "smoothing": 0.1}
    c = json.loads(request(server, "POST", "/api/curves", body=json.dumps(body).encode())[1])
    kf = Keyframes.from_mapping({"smoothing": 0.1, "key": [
        {"time": 0, "lambda": 0.0, "directions": {"0": 0.5, "180": 0.1}},
        {"time": 0.5, "lambda": 1.0}]})
    track = kf.track()
    assert c["curve"]["directions"] == [0.0, 180.0] and len(c["curve"]["times"]) == CURVE_SAMPLES
    for t, v in zip(c["curve"]["times"][::37], c["curve"]["values"][::37], strict=True):
        np.testing.assert_allclose(v, track.values_at(Fraction(t)), atol=1e-12)
    assert "--keyframes" in c["command"] and c["command"].endswith("keys.toml")


def test_save_writes_the_keys_and_correct_accepts_them(studio, clip, tmp_path, run_cli) -> None:
    server, log, save = studio
    keys = [{"time": 0.5, "lambda": 0.8, "directions": [[22.5, 0.3], [180, 1.0]]},
            {"time": 0.125, "lambda": 0.25, "directions": []}]
    body = json.dumps({"keys": keys, "smoothing": 0.05}).encode()
    status, data = request(server, "POST", "/api/save", body=body)
    assert status == 200 and json.loads(data)["keys"] == 2
    kf = Keyframes.load(save)
    assert kf.smoothing == 0.05
    assert [(k.time, k.lam, k.directions) for k in kf.keys] == [
        (Fraction(1, 8), 0.25, ()), (Fraction(1, 2), 0.8, ((22.5, 0.3), (180.0, 1.0)))]
    assert not list(save.parent.glob(".*zbvideo-part*"))  # atomic: no temporary left
    r = run_cli("correct", clip, "--null", "--quiet", "--hfov", HFOV, "--keyframes", save)
    assert r.returncode == 0, r.stderr
    assert "saved 2 keys" in log.getvalue()


def test_save_refuses_no_keys_and_keys_at_one_time(studio) -> None:
    server, _, save = studio
    assert request(server, "POST", "/api/save", body=b'{"keys": []}')[0] == 400
    same = [{"time": 0.2, "lambda": 0.1}, {"time": 0.2, "lambda": 0.3}]
    assert request(server, "POST", "/api/save", body=json.dumps({"keys": same}).encode())[0] \
        == 400
    assert not save.exists()


def test_plan_overlay_says_when_unavailable(studio) -> None:
    server, _, _ = studio
    data = json.loads(request(server, "GET", "/api/plan?t=0")[1])
    assert data["available"] is False and "--plan" in data["message"]
    server.plan = True
    data = json.loads(request(server, "GET", "/api/plan?t=1/2")[1])
    try:
        import zbvideo.plan as plan  # noqa: F401
    except ImportError:
        assert data == {"available": False, "items": [],
                        "message": "plan not available: this zbvideo has no zbvideo.plan "
                                   "module"}
    else:  # pragma: no cover - once the plan exists, whatever it answers is checked
        assert set(data) == {"available", "items", "message"}


def test_plan_function_and_detection_checks(tmp_path: Path) -> None:
    out = plan_detections(tmp_path / "x.mp4", Fraction(0))
    assert set(out) == {"available", "items", "message"}
    items = check_detections([{"kind": "segment", "points": [[0, 1], [2, 3]], "label": "a"},
                              {"kind": "box", "points": [(1, 1), (5, 6)]}])
    assert items[1] == {"kind": "box", "points": [[1.0, 1.0], [5.0, 6.0]], "label": ""}
    for bad in ([{"kind": "blob", "points": [[0, 0]]}], [{"kind": "point", "points": []}],
                [{"kind": "point", "points": [[0, math.nan]]}], {"kind": "point"}):
        with pytest.raises(ValueError):
            check_detections(bad)


def test_keyframes_flag_gives_the_starting_keys(clip: Path, tmp_path: Path) -> None:
    kf = tmp_path / "start.toml"
    kf.write_text("smoothing = 0.1\n[[key]]\nframe = 6\nlambda = 0.3\n"
                  "[[key]]\ntime = 0.5\nlambda = 0.9\ndirections = { 0 = 0.2, 180 = 1.0 }\n")
    session = open_studio(clip, {"hfov": 120.0, "keyframes": str(kf)})
    try:
        info = session.info()
    finally:
        session.close()
    assert info["smoothing"] == 0.1
    assert info["keys"] == [{"time": 0.25, "lambda": 0.3, "directions": []},
                            {"time": 0.5, "lambda": 0.9, "directions": [[0.0, 0.2], [180.0, 1.0]]}]


# -- the keyframe text ----------------------------------------------------------------------
lam_st = st.floats(0, 1, allow_nan=False)


@given(st.lists(st.tuples(st.integers(0, 10**7), lam_st,
                          st.dictionaries(st.floats(0, 359.9, allow_nan=False).map(
                              lambda d: round(d, 3)), lam_st, max_size=4)),
                min_size=1, max_size=6, unique_by=lambda k: k[0]),
       st.sampled_from([0.0, 0.25]))
def test_keyframes_toml_reads_back_as_written(raw, smoothing: float) -> None:
    """Whatever keys the page holds, the file says exactly them (times to the microsecond)."""
    keys = [Key(t / 1e6, lam, tuple(sorted(d.items()))) for t, lam, d in raw]
    kf = Keyframes.parse(keyframes_toml(keys, smoothing))
    assert kf.smoothing == smoothing
    got = [(float(k.time), k.lam, k.directions) for k in kf.keys]
    assert got == sorted((k.time, k.lam, k.directions) for k in keys)
    kf.track()


def test_parse_keys_refusals() -> None:
    for bad in ("x", [1], [{"time": "a", "lambda": 0}], [{"time": 0, "lambda": 2}],
                [{"time": -1, "lambda": 0}], [{"time": 0, "lambda": 0, "file": "x"}],
                [{"time": 0, "lambda": 0, "directions": [[0, 1.5]]}]):
        with pytest.raises(Exception) as e:
            parse_keys(bad)
        assert "\n" not in str(e.value)


# -- the command ----------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cli_refuses_before_serving(run_main, clip: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all" * 10)
    r = run_main("studio", bad, "--hfov", HFOV, "--port", "0")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "open http" not in r.stdout
    r = run_main("studio", tmp_path / "missing.mp4", "--port", "0")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = run_main("studio", clip, "--hfov", HFOV, "--port", "0",
                 "--save", tmp_path / "no" / "such" / "keys.toml")
    assert r.returncode == 2 and "does not exist" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "open http" not in r.stdout
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        r = run_main("studio", clip, "--hfov", HFOV, "--port", str(port))
    assert r.returncode == 2 and "in use" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "open http" not in r.stdout
    r = run_main("studio", clip, "--hfov", HFOV, "--bind", "example.com")
    assert r.returncode == 2 and "not an IP address" in r.stderr
    r = run_main("studio", clip, "--lambda", "3", "--hfov", HFOV, "--port", "0")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def _start(args: list[str]) -> tuple[subprocess.Popen[str], str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([*ZBVIDEO, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    assert p.stdout is not None
    line = p.stdout.readline()
    assert "open http://" in line, (line, p.stderr.read() if p.poll() is not None else "")
    return p, line.split("open ", 1)[1].strip()


@pytest.mark.parametrize("bind", ["127.0.0.1", "0.0.0.0"])
def test_ctrl_c_stops_cleanly(clip: Path, bind: str) -> None:
    port = free_port()
    p, url = _start(["studio", str(clip), "--hfov", HFOV, "--port", str(port), "--bind", bind])
    try:
        assert url.startswith(f"http://127.0.0.1:{port}/?token=")
        token = url.split("token=")[1]
        assert len(token) >= 32
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        conn.request("GET", "/api/info", headers={"X-Studio-Token": token})
        assert conn.getresponse().status == 200
        conn.close()
        time.sleep(0.2)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert lines[-1] == "zbvideo: studio stopped"
    warned = [ln for ln in lines if "warning" in ln]
    assert len(warned) == (1 if bind != "127.0.0.1" else 0)
    if warned:
        assert "0.0.0.0" in warned[0]


def test_studio_help_lists_its_flags() -> None:
    r = subprocess.run([*ZBVIDEO, "studio", "-h"], capture_output=True, text=True, check=False,
                       timeout=60)
    assert r.returncode == 0
    for flag in ("--save", "--save-preset", "--port", "--bind", "--plan", "--keyframes",
                 "--lambda"):
        assert flag in r.stdout
    assert sys.executable

"""``zbvideo studio`` under hostile requests (issue 22, items 10-14).

Cross-site writes (a cookie never authorises one), idle and slow connections, numbers
and JSON built to cost the server time or a traceback, ``--save`` names and nodes, and
a temporary directory removed under the server. Loopback only; every load test is
bounded in count and time. The browser's side of the cross-site case is in
tests/test_studio_browser.py.
"""

from __future__ import annotations

import http.client
import io
import json
import os
import resource
import shutil
import signal
import socket
import stat
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import ZBVIDEO
from studio_support import running_studio, small_clip, studio_with_save

import zbvideo.studio.server as server_mod
from zbvideo.studio import open_studio
from zbvideo.studio.server import MAX_DEPTH, StudioServer, json_limited
from zbvideo.studio.session import parse_keys, parse_number, parse_view

HFOV = "120"
KEYS = [{"time": 0, "lambda": 0.5}]


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The studio tests' 1 s 160x120 clip."""
    return small_clip(tmp_path_factory.mktemp("studio_sec"))


@pytest.fixture()
def studio(clip: Path, tmp_path: Path) -> Iterator[tuple[StudioServer, io.StringIO, Path]]:
    """A running server (its refusal log, its --save path)."""
    with studio_with_save(clip, HFOV, tmp_path) as running:
        yield running


def ask(server: StudioServer, method: str, path: str, headers: dict[str, str],
        body: bytes | None = None, timeout: float = 30) -> tuple[int, bytes]:
    """One request with exactly these headers (and Host); returns (status, body)."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=timeout)
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    conn.putheader("Host", f"127.0.0.1:{server.port}")
    for k, v in headers.items():
        conn.putheader(k, v)
    if body is not None:
        conn.putheader("Content-Length", str(len(body)))
    conn.endheaders(body)
    r = conn.getresponse()
    data = r.read()
    conn.close()
    return r.status, data


def own(server: StudioServer) -> dict[str, str]:
    """The headers of the page's own POST (its origin, the token header)."""
    return {"Origin": f"http://127.0.0.1:{server.port}", "X-Studio-Token": server.token,
            "Sec-Fetch-Site": "same-origin", "Content-Type": "application/json"}


def refusals(log: io.StringIO) -> list[str]:
    return [ln for ln in log.getvalue().splitlines() if " refused " in ln]


def one_line_error(body: bytes) -> str:
    msg = json.loads(body)["error"]
    assert "\n" not in msg and "Traceback" not in msg
    return msg


# -- item 10: cross-site writes -------------------------------------------------------------
def test_a_cookie_alone_never_writes(studio) -> None:
    server, log, save = studio
    cookie = f"zbvideo_studio_{server.port}={server.token}"
    body = json.dumps({"keys": KEYS}).encode()
    evil = f"http://127.0.0.1:{server.port + 1 if server.port < 65535 else 1}"
    for headers in (
        {"Cookie": cookie, "Origin": f"http://127.0.0.1:{server.port}"},   # cookie, no header
        {"Cookie": cookie, "Origin": evil, "Sec-Fetch-Site": "same-site"},  # the other port
        {"Cookie": cookie},                                                 # no Origin at all
        {**own(server), "Origin": "http://evil.example"},
        {**own(server), "Origin": "null"},
        {**own(server), "Origin": evil},
        {k: v for k, v in own(server).items() if k != "Origin"}
        | {"Referer": "http://evil.example/page"},
        {**own(server), "Sec-Fetch-Site": "same-site"},
        {**own(server), "Sec-Fetch-Site": "cross-site"},
        {**own(server), "X-Studio-Token": "x" * 32},
    ):
        status, answer = ask(server, "POST", "/api/save", headers, body)
        assert status == 403, headers
        one_line_error(answer)
        assert not save.exists()
    # Nor through the query's token.
    status, _ = ask(server, "POST", f"/api/save?token={server.token}",
                    {"Origin": f"http://127.0.0.1:{server.port}"}, body)
    assert status == 403 and not save.exists()
    assert len(refusals(log)) == 11
    assert server.token not in log.getvalue()
    # The page's own request writes.
    status, answer = ask(server, "POST", "/api/save", own(server), body)
    assert status == 200, answer
    assert save.exists()
    # localhost is the studio too (its Host and Origin agree).
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    conn.request("POST", "/api/curves", body=b"{}", headers={
        "Host": f"localhost:{server.port}", "Origin": f"http://localhost:{server.port}",
        "X-Studio-Token": server.token})
    assert conn.getresponse().status == 200


def test_cross_site_reads_are_refused_and_the_page_carries_the_token(studio) -> None:
    server, _, _ = studio
    cookie = {"Cookie": f"zbvideo_studio_{server.port}={server.token}"}
    for site in ("same-site", "cross-site"):
        status, _ = ask(server, "GET", "/api/frame?t=0", {**cookie, "Sec-Fetch-Site": site})
        assert status == 403
        assert ask(server, "GET", "/api/info", {**cookie, "Sec-Fetch-Site": site})[0] == 403
    for site in ("same-origin", "none"):
        assert ask(server, "GET", "/api/info", {**cookie, "Sec-Fetch-Site": site})[0] == 200
    status, page = ask(server, "GET", f"/?token={server.token}", {})
    assert status == 200
    assert f'<meta name="zbvideo-token" content="{server.token}">'.encode() in page
    assert ask(server, "GET", "/", cookie)[0] == 200


# -- item 11: connections -------------------------------------------------------------------
def _raise_nofile(want: int) -> int:
    """Raise this process's soft RLIMIT_NOFILE towards ``want``; returns the soft limit."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = want if hard == resource.RLIM_INFINITY else min(want, hard)
    if soft < target:
        resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    return resource.getrlimit(resource.RLIMIT_NOFILE)[0]


def _start_1024(clip: Path) -> tuple[subprocess.Popen[str], int, str]:
    """``zbvideo studio`` in a process limited to 1024 file descriptors."""
    def limit() -> None:
        hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(1024, hard), hard))

    p = subprocess.Popen([*ZBVIDEO, "studio", str(clip), "--hfov", HFOV, "--port", "0"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"}, preexec_fn=limit)
    assert p.stdout is not None
    line = p.stdout.readline()
    assert "open http://" in line, line
    url = line.split("open ", 1)[1].strip()
    port = int(url.split(":")[2].split("/")[0])
    return p, port, url.split("token=")[1]


def _timed_get(port: int, token: str) -> tuple[int, float]:
    t0 = time.perf_counter()
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", "/api/info", headers={"X-Studio-Token": token})
    status = conn.getresponse().status
    conn.close()
    return status, time.perf_counter() - t0


def test_idle_and_slow_connections_leave_a_client_answered(clip: Path) -> None:
    n_idle = 2000
    have = _raise_nofile(n_idle + 200)
    if have < n_idle + 200:  # pragma: no cover - a hard limit below what the test needs
        n_idle = max(200, have - 200)
    p, port, token = _start_1024(clip)
    idle: list[socket.socket] = []
    stop = threading.Event()

    def slow_loris() -> None:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            for b in f"GET /api/info HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-A: ".encode() + \
                    b"b" * 10_000:
                if stop.wait(0.05):
                    return
                try:
                    s.send(bytes([b]))
                except OSError:
                    return  # closed by the server (its deadline): as it should be

    loris = threading.Thread(target=slow_loris, daemon=True)
    try:
        assert _timed_get(port, token)[0] == 200
        loris.start()
        t0 = time.perf_counter()
        for _ in range(n_idle):
            idle.append(socket.create_connection(("127.0.0.1", port), timeout=10))
        opened = time.perf_counter() - t0
        assert opened < 60
        times = []
        for _ in range(5):
            status, took = _timed_get(port, token)
            assert status == 200
            times.append(took)
        assert max(times) < 1.0, times
        # A connection that sends nothing is closed after REQUEST_TIMEOUT (and then the
        # oldest idle ones are long gone: the server holds at most MAX_WAITING).
        s = idle[-1]
        s.settimeout(server_mod.REQUEST_TIMEOUT + 10)
        assert s.recv(1) == b""
        assert _timed_get(port, token)[0] == 200
    finally:
        stop.set()
        for s in idle:
            s.close()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
    assert "Traceback" not in err, err[-2000:]
    print(f"{n_idle} idle connections opened in {opened:.2f} s; a client answered in "
          f"{max(times) * 1000:.0f} ms at most (5 tries)")


def test_a_slow_request_is_cut_off_at_its_deadline(studio, monkeypatch) -> None:
    server, _, _ = studio
    monkeypatch.setattr(server_mod, "REQUEST_TIMEOUT", 0.5)
    with socket.create_connection(("127.0.0.1", server.port), timeout=5) as s:
        s.sendall(b"GET /api/info HTTP/1.1\r\n")
        t0 = time.perf_counter()
        assert s.recv(1) == b""
        assert time.perf_counter() - t0 < 3
    with socket.create_connection(("127.0.0.1", server.port), timeout=5) as s:
        s.sendall(f"POST /api/curves HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n"
                  "Content-Length: 100\r\n\r\n{".encode())  # the body never comes
        assert s.recv(1) == b""


def test_200_concurrent_frame_requests(studio) -> None:
    server, log, _ = studio
    results: list[int] = []
    lock = threading.Lock()

    def one(i: int) -> None:
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=120)
        conn.request("GET", f"/api/frame?t={i % 24}/24&lambda=0.{i % 10}&size=80x60"
                     f"&fmt={'png' if i % 2 else 'jpeg'}",
                     headers={"X-Studio-Token": server.token})
        r = conn.getresponse()
        r.read()
        with lock:
            results.append(r.status)
        conn.close()

    threads = [threading.Thread(target=one, args=(i,)) for i in range(200)]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join(180)
    took = time.perf_counter() - t0
    assert results == [200] * 200, sorted(set(results))
    assert refusals(log) == []
    print(f"200 concurrent frame requests in {took:.1f} s")


def test_past_the_queue_a_request_gets_503_at_once(clip: Path, tmp_path: Path,
                                                   monkeypatch) -> None:
    monkeypatch.setattr(server_mod, "_limits", lambda: (16, 2))
    with running_studio(clip, HFOV) as (server, _):
        held = server.session.lock
        held.acquire()  # every render waits: the workers are all busy
        got: list[int] = []
        try:
            threads = [threading.Thread(target=lambda: got.append(ask(
                server, "GET", "/api/frame?t=0&size=80x60",
                {"X-Studio-Token": server.token}, timeout=60)[0]))
                for _ in range(server_mod.WORKERS + 2)]
            for th in threads:  # one by one: each worker takes one, then two wait
                th.start()
                time.sleep(0.1)
            deadline = time.monotonic() + 10
            while server._ready.qsize() < 2 and time.monotonic() < deadline:
                time.sleep(0.02)
            t0 = time.perf_counter()
            status, body = ask(server, "GET", "/api/info", {"X-Studio-Token": server.token})
            assert status == 503 and time.perf_counter() - t0 < 1
            one_line_error(body)
        finally:
            held.release()
        for th in threads:
            th.join(60)
        assert got == [200] * (server_mod.WORKERS + 2)


# -- item 12: values built to cost time -----------------------------------------------------
def test_huge_numbers_and_deep_json_are_quick_400s(studio) -> None:
    server, log, _ = studio
    tok = {"X-Studio-Token": server.token}
    deep_keys = "%5B" * 9000 + "%5D" * 9000
    for q in ("t=1e100000000", "t=1e309", "t=" + "9" * 400, "t=1/" + "7" * 400,
              "lambda=1e100000000", "smoothing=" + "9" * 400, f"keys={deep_keys}",
              "keys=" + "%5B%7B%22time%22%3A" + "9" * 400 + "%2C%22lambda%22%3A0%7D%5D"):
        t0 = time.perf_counter()
        status, body = ask(server, "GET", f"/api/frame?{q}", tok)
        assert status == 400, (q[:40], body)
        assert time.perf_counter() - t0 < 2, q[:40]
        one_line_error(body)
    big = 10 ** 400
    for path, obj in (("/api/save", {"keys": [{"time": big, "lambda": 0.5}]}),
                      ("/api/save", {"keys": KEYS, "smoothing": big}),
                      ("/api/save", {"keys": [{"time": 0, "lambda": 0.5,
                                               "directions": [[big, 0.5]]}]}),
                      ("/api/curves", {"t": big}), ("/api/curves", {"smoothing": big}),
                      ("/api/curves", {"keys": [{"time": big, "lambda": 0}]})):
        status, body = ask(server, "POST", path, own(server), json.dumps(obj).encode())
        assert status == 400, (path, body)
        one_line_error(body)
    deep = b"[" * 100_000 + b"]" * 100_000
    status, body = ask(server, "POST", "/api/curves", own(server), deep)
    assert status == 400 and "nested" in one_line_error(body)
    status, body = ask(server, "POST", "/api/curves", own(server),
                       b'{"keys": ' + b"[" * 9000 + b"]" * 9000 + b"}")
    assert status == 400
    # Content-Length: a digit that is not ASCII (str.isdigit() takes it).
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        head = (f"POST /api/curves HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n"
                f"Origin: http://127.0.0.1:{server.port}\r\nX-Studio-Token: {server.token}"
                "\r\nContent-Length: \u00b2\r\n\r\n{}")
        s.sendall(head.encode("latin-1"))  # as http.server decodes header fields
        answer = b""
        while chunk := s.recv(65536):
            answer += chunk
    assert answer.startswith(b"HTTP/1.0 400"), answer[:200]
    assert "internal error" not in log.getvalue() and " 500 " not in log.getvalue()
    assert ask(server, "GET", "/api/info", tok)[0] == 200


def test_number_and_json_parsers() -> None:
    assert parse_number("1001/30000", "t", 0, 10, exact=True) == pytest.approx(1001 / 30000)
    assert parse_number("2.5", "t", 0, 10, exact=True) == 2.5
    assert parse_number(".5", "x", 0, 1) == 0.5
    for bad in ("1e100000000", "1e309", "nan", "inf", "1_0", "", "1/0", "0x10", "--1",
                "9" * 40):
        with pytest.raises(Exception) as e:
            parse_number(bad, "t", 0, 1e7, exact=True)
        assert "\n" not in str(e.value)
    assert parse_view({"t": "1e-3"}).at == parse_number("1e-3", "t", 0, 1, exact=True)
    assert json_limited('{"a": [[1, "[[[[[[[[[[[[[[[[[[[[[["]]}') == {"a": [[1, "[" * 22]]}
    with pytest.raises(server_mod.Refused):
        json_limited("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))


# -- item 13: --save ------------------------------------------------------------------------
def test_save_refuses_an_existing_file_a_node_and_odd_names(run_main, clip: Path,
                                                             tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    link = tmp_path / "link.toml"
    link.symlink_to(notes)
    for save, words in ((notes, "--overwrite"), (fifo, "regular file"),
                        ("/dev/null", "regular file"), (link, "symbolic link"),
                        (str(tmp_path / "a\nb.toml"), "control character"),
                        (os.fsdecode(os.fsencode(str(tmp_path)) + b"/a\xffb.toml"), "UTF-8")):
        r = run_main("studio", clip, "--hfov", HFOV, "--port", "0", "--save", save)
        assert r.returncode == 2, (save, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], (save, r.stderr)
        assert "open http" not in r.stdout and "Traceback" not in r.stderr
    assert notes.read_text() == "my notes\n"
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and link.is_symlink()
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["link.toml", "notes.txt",
                                                           "pipe.toml"]
    r = run_main("studio", clip, "--hfov", HFOV, "--overwrite")
    assert r.returncode == 2 and "--save" in r.stderr


def test_overwrite_and_a_file_that_appears_after_the_start(clip: Path, tmp_path: Path) -> None:
    notes = tmp_path / "notes.toml"
    notes.write_text("old\n")
    keys = parse_keys(KEYS)
    s = open_studio(clip, {"hfov": 120.0}, save=notes, overwrite=True)
    try:
        s.save_keys(keys)
        assert "[[key]]" in notes.read_text()
    finally:
        s.close()
    later = tmp_path / "later.toml"
    s = open_studio(clip, {"hfov": 120.0}, save=later)
    try:
        later.write_text("someone else's\n")
        with pytest.raises(Exception, match="already exists"):
            s.save_keys(keys)
        assert later.read_text() == "someone else's\n"
        later.unlink()
        s.save_keys(keys)
        s.save_keys(keys)  # its own file: replaced without --overwrite
        assert "[[key]]" in later.read_text()
    finally:
        s.close()


# -- item 14: the temporary directory -------------------------------------------------------
def test_frames_survive_the_temporary_directory_vanishing(studio) -> None:
    server, log, _ = studio
    tok = {"X-Studio-Token": server.token}
    assert ask(server, "GET", "/api/frame?t=0&size=80x60", tok)[0] == 200
    first = Path(server.session._tmp.name)
    shutil.rmtree(first)
    for fmt in ("png", "jpeg"):
        status, body = ask(server, "GET", f"/api/frame?t=1/24&size=80x60&fmt={fmt}", tok)
        assert status == 200, body[:200]
    now = Path(server.session._tmp.name)
    assert now.is_dir() and stat.S_IMODE(now.stat().st_mode) == 0o700
    assert refusals(log) == []

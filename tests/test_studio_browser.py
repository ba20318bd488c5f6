"""The studio page in a real browser: Debian's headless Chromium driven by Selenium.

Loads the page through the printed URL, drags the λ slider with real pointer
actions, fetches the image the page then shows and compares it byte for byte with
``zbvideo preview`` of the same settings; then sets two keys and a direction
through the page (scrubber, slider, dial), saves, and checks the file reads back
as those keys and ``zbvideo correct --keyframes`` accepts it.

Needs ``chromium`` and ``chromium-driver`` (``apt-get install chromium
chromium-driver``, as .ci/run does) and the ``selenium`` package; the driver is
given explicitly, so Selenium downloads nothing (tests/browser.py). tests/studio_shot.py
uses the same set-up for the README's screenshot.
"""

from __future__ import annotations

import http.client
import io
import os
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import pytest
from browser import chrome, have_browser
from media import make_clip
from studio_support import running_studio

from zbvideo.keyframes import Keyframes
from zbvideo.presets import load_preset_file

if not have_browser():
    if os.environ.get("ZBVIDEO_REQUIRE_BROWSER"):  # set by .ci/run, which installs them
        raise RuntimeError("the studio's browser test needs Debian's chromium and "
                           "chromium-driver and selenium, and they are missing")
    pytest.skip("needs Debian's chromium and chromium-driver and selenium (see .ci/run)",
                allow_module_level=True)

from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.ui import WebDriverWait

HFOV = "120"


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("studio_browser") / "clip.mp4"
    make_clip(p, size=(320, 180), n_frames=24, rate=24, gop=6, pattern="color_edges")
    return p


@pytest.fixture()
def page(clip: Path, tmp_path: Path) -> Iterator[tuple[object, object, Path, io.StringIO]]:
    save = tmp_path / "keys.toml"
    with running_studio(clip, HFOV, save, preset=tmp_path / "camera.toml") as (server, log):
        driver = chrome(tmp_path / "chrome")
        try:
            driver.get(server.url)
            WebDriverWait(driver, 60).until(
                lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
            shown(driver)
            yield driver, server, save, log
        finally:
            driver.quit()


def shown(driver: object) -> str:
    """Wait until the corrected picture shows the exact PNG of the latest settings.

    Returns its URL (while a control moves the page shows a quick JPEG first).
    """
    def done(d: object) -> str | bool:
        img = d.find_element(By.ID, "corrected")
        src = img.get_attribute("src")
        ok = d.execute_script("const i = arguments[0]; return i.complete && "
                              "i.naturalWidth > 0 && i.dataset.loaded === i.src;", img)
        return src if ok and "fmt=jpeg" not in src else False
    return WebDriverWait(driver, 60, poll_frequency=0.1).until(done)


def fetch(server: object, url: str) -> bytes:
    """The bytes behind a URL of the page (same server, the page's token)."""
    parts = urlsplit(url)
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
    conn.request("GET", f"{parts.path}?{parts.query}", headers={"X-Studio-Token": server.token})
    r = conn.getresponse()
    assert r.status == 200
    return r.read()


def drag_slider(driver: object, elem_id: str, fraction: float) -> None:
    """Press on the slider's left end and drag to ``fraction`` of its width (real pointer)."""
    el = driver.find_element(By.ID, elem_id)
    w = el.size["width"]
    ActionChains(driver).move_to_element_with_offset(el, -w // 2 + 2, 0).click_and_hold() \
        .move_by_offset(int((w - 4) * fraction * 0.5), 0) \
        .move_by_offset(int((w - 4) * fraction * 0.5), 0).release().perform()


def test_dragged_lambda_frame_is_zbvideo_preview(page, clip: Path, tmp_path: Path,
                                                 run_cli) -> None:
    driver, server, _, log = page
    before = driver.find_element(By.ID, "corrected").get_attribute("src")
    drag_slider(driver, "lambda", 0.8)
    lam = driver.find_element(By.ID, "lambda").get_attribute("value")
    assert 0.6 <= float(lam) <= 0.95  # the drag moved it from the start (0)
    src = shown(driver)
    assert src != before
    q = {k: v[0] for k, v in parse_qs(urlsplit(src).query).items()}
    assert float(q["lambda"]) == float(lam)
    png = fetch(server, src)
    out = tmp_path / "preview.png"
    r = run_cli("preview", clip, "-o", out, "--hfov", HFOV, "--lambda", q["lambda"],
                "--time", q["t"], "--size", q["size"], "--framing", q["framing"],
                "--interp", q["interp"])
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == png
    # And the page really displays that picture (its decoded size is the request's).
    w, h = driver.execute_script("const i = document.getElementById('corrected');"
                                 "return [i.naturalWidth, i.naturalHeight];")
    assert f"{w}x{h}" == q["size"]
    assert "refused" not in log.getvalue()


def test_two_keys_and_a_direction_saved(page, clip: Path, run_cli) -> None:
    driver, _, save, log = page
    frame_num = driver.find_element(By.ID, "frameNum")

    def go_to(n: int) -> None:
        frame_num.clear()
        frame_num.send_keys(str(n))
        driver.execute_script("arguments[0].dispatchEvent(new Event('change'))", frame_num)

    go_to(3)
    drag_slider(driver, "lambda", 0.25)
    lam1 = float(driver.find_element(By.ID, "lambda").get_attribute("value"))
    driver.find_element(By.ID, "addKey").click()
    go_to(18)
    drag_slider(driver, "lambda", 0.9)
    lam2 = float(driver.find_element(By.ID, "lambda").get_attribute("value"))
    # A direction: double-click on the dial, straight up (90°) from the centre at λ = 0.5.
    dial = driver.find_element(By.ID, "dial")
    r0, r1 = driver.execute_script("return [DIAL.r0, DIAL.r1]")
    ActionChains(driver).move_to_element_with_offset(dial, 0, -(r0 + (r1 - r0) * 0.5)) \
        .double_click().perform()
    dirs = driver.execute_script("return S.dirs")
    assert len(dirs) == 1
    deg, dlam = dirs[0]
    assert abs(deg - 90) <= 2 and abs(dlam - 0.5) <= 0.03
    driver.find_element(By.ID, "addKey").click()
    keys = driver.execute_script("return S.keys")
    assert len(keys) == 2
    shown(driver)
    driver.find_element(By.ID, "save").click()
    WebDriverWait(driver, 30).until(
        lambda d: d.find_element(By.ID, "save").get_attribute("data-saved"))
    kf = Keyframes.load(save)
    got = [(k.time, k.lam, k.directions) for k in kf.keys]
    assert got == [(Fraction(str(round(3 / 24, 6))), lam1, ()),
                   (Fraction(str(round(18 / 24, 6))), lam2, ((float(deg), float(dlam)),))]
    cmd = driver.find_element(By.ID, "command").text
    assert "--keyframes" in cmd and str(save) in cmd
    r = run_cli("correct", clip, "--null", "--quiet", "--hfov", HFOV, "--keyframes", save)
    assert r.returncode == 0, r.stderr
    assert "refused" not in log.getvalue()


def test_a_page_on_another_local_port_cannot_save(page, tmp_path: Path) -> None:
    """The cookie reaches any page on 127.0.0.1 (cookies ignore ports): a second local
    server's page posts to /api/save as a cross-site attack would (``no-cors``, with
    credentials, and as a plain form); nothing is written and each try is a 403."""
    import threading
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    driver, server, save, log = page
    target = f"http://127.0.0.1:{server.port}/api/save"
    evil = (
        "<!doctype html><html><body><form id=f method=POST enctype=text/plain "
        f"action='{target}' target=sink><input name='{{\"keys\":[{{\"time\":0,\"lambda\":0.5,"
        "\"x\":\"' value='\"}]}'></form><iframe name=sink></iframe><script>"
        f"fetch('{target}', {{method: 'POST', mode: 'no-cors', credentials: 'include',"
        " headers: {'Content-Type': 'text/plain'},"
        " body: JSON.stringify({keys: [{time: 0, lambda: 0.5}]})})"
        ".then(() => { document.title = 'sent'; document.getElementById('f').submit(); },"
        " (e) => { document.title = 'failed ' + e; });"
        "</script></body></html>").encode()

    class Evil(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(evil)))
            self.end_headers()
            self.wfile.write(evil)

        def log_message(self, *args: object) -> None:
            pass

    other = ThreadingHTTPServer(("127.0.0.1", 0), Evil)
    th = threading.Thread(target=other.serve_forever, daemon=True)
    th.start()
    try:
        cookies = {c["name"]: c["value"] for c in driver.get_cookies()}
        assert cookies.get(f"zbvideo_studio_{server.port}") == server.token  # the page's
        driver.get(f"http://127.0.0.1:{other.server_address[1]}/")
        WebDriverWait(driver, 30).until(lambda d: d.title == "sent")
        WebDriverWait(driver, 30).until(lambda d: save.exists() or len(
            [ln for ln in log.getvalue().splitlines() if "/api/save" in ln]) >= 2)
    finally:
        other.shutdown()
        other.server_close()
    assert not save.exists(), "a page of another origin wrote the keyframe file"
    lines = [ln for ln in log.getvalue().splitlines() if "/api/save" in ln]
    assert len(lines) == 2 and all(" refused 403 POST " in ln for ln in lines), lines
    assert all(f"http://127.0.0.1:{other.server_address[1]}" in ln for ln in lines), lines
    assert not save.exists()


def test_the_page_fits_1280x800_with_legible_text(clip: Path, tmp_path: Path) -> None:
    with running_studio(clip, HFOV, tmp_path / "keys.toml") as (server, _):
        driver = chrome(tmp_path / "chrome", 1280, 800)
        try:
            inner = driver.execute_script("return [innerWidth, innerHeight]")
            driver.set_window_size(2 * 1280 - inner[0], 2 * 800 - inner[1])
            driver.get(server.url)
            WebDriverWait(driver, 60).until(
                lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
            shown(driver)
            sw, sh, iw, ih = driver.execute_script(
                "const e = document.documentElement; return [e.scrollWidth, e.scrollHeight, "
                "innerWidth, innerHeight];")
            assert (iw, ih) == (1280, 800)
            assert sw <= iw and sh <= ih, (sw, sh)
            small = driver.execute_script(
                "return [...document.querySelectorAll('body *')].filter((e) => e.offsetParent "
                "&& [...e.childNodes].some((n) => n.nodeType === 3 && n.textContent.trim()) "
                "&& parseFloat(getComputedStyle(e).fontSize) < 12).map((e) => e.id || "
                "e.tagName);")
            assert small == []
        finally:
            driver.quit()


def test_the_view_is_progressive(page) -> None:
    """A λ change shows a half-size JPEG first, then the exact PNG at the display size."""
    driver, _, _, log = page
    driver.execute_script("performance.clearResourceTimings()")
    drag_slider(driver, "lambda", 0.6)
    src = shown(driver)
    exact = parse_qs(urlsplit(src).query)
    names = driver.execute_script(
        "return performance.getEntriesByType('resource').map((e) => e.name)"
        ".filter((n) => n.includes('/api/frame') && !n.includes('original=1'))")
    first = {k: v[0] for k, v in parse_qs(urlsplit(names[0]).query).items()}
    w, h = (int(x) for x in exact["size"][0].split("x"))
    assert first["fmt"] == "jpeg" and first["size"] == f"{round(w / 2)}x{round(h / 2)}"
    assert "fmt" not in exact
    assert "refused" not in log.getvalue()


def go_to(driver: object, n: int) -> None:
    """Type frame ``n`` into the frame box (as a user would, then Enter's change)."""
    frame_num = driver.find_element(By.ID, "frameNum")
    frame_num.clear()
    frame_num.send_keys(str(n))
    driver.execute_script("arguments[0].dispatchEvent(new Event('change'))", frame_num)


def ctrl(driver: object, key: str, shift: bool = False) -> None:
    """Press Ctrl+KEY (Ctrl+Shift+KEY) on the page's body (real key events)."""
    driver.find_element(By.TAG_NAME, "header").click()  # focus out of any input
    a = ActionChains(driver).key_down(Keys.CONTROL)
    if shift:
        a = a.key_down(Keys.SHIFT)
    a = a.send_keys(key)
    if shift:
        a = a.key_up(Keys.SHIFT)
    a.key_up(Keys.CONTROL).perform()


def test_play_steps_to_the_end_showing_the_rate(page) -> None:
    """Play asks for each next frame when the last one arrived, shows the rate, stops at
    the last frame (and then the exact PNG of it)."""
    driver, _, _, log = page
    go_to(driver, 16)
    shown(driver)
    driver.execute_script("performance.clearResourceTimings()")
    driver.find_element(By.ID, "play").click()
    assert driver.find_element(By.TAG_NAME, "body").get_attribute("data-playing") == "1"
    assert "pause" in driver.find_element(By.ID, "play").text
    WebDriverWait(driver, 60, poll_frequency=0.05).until(
        lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-playing") == "")
    assert driver.execute_script("return S.frame") == 23
    assert driver.find_element(By.ID, "frameNum").get_attribute("value") == "23"
    assert driver.find_element(By.ID, "fps").get_attribute("data-shown") == "8"  # 16..23
    fps = driver.find_element(By.ID, "fps").text
    assert fps.endswith(" fps") and float(fps.split()[0]) > 0
    assert "play" in driver.find_element(By.ID, "play").text
    src = shown(driver)
    assert f"t={23}%2F24" in src or "t=23/24" in src
    names = driver.execute_script(
        "return performance.getEntriesByType('resource').map((e) => e.name)"
        ".filter((n) => n.includes('/api/frame') && !n.includes('original=1'))")
    times = [parse_qs(urlsplit(n).query)["t"][0] for n in names]
    played = [t for t, n in zip(times, names, strict=True) if "fmt=jpeg" in n]
    assert played == [f"{i}/24" for i in range(16, 24)]  # each frame once, in order
    # Pause in the middle: play from frame 2, pause at once; it stops where it is.
    go_to(driver, 2)
    driver.find_element(By.ID, "play").click()
    driver.find_element(By.ID, "play").click()
    WebDriverWait(driver, 30).until(
        lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-playing") == "")
    assert 2 <= driver.execute_script("return S.frame") < 23
    assert "refused" not in log.getvalue()


def test_undo_and_redo_key_edits(page) -> None:
    driver, _, _, log = page
    keys = lambda: driver.execute_script("return S.keys")  # noqa: E731
    history = lambda: driver.find_element(By.TAG_NAME, "body").get_attribute(  # noqa: E731
        "data-history")
    assert history() == "0/0"
    assert driver.find_element(By.ID, "undo").get_attribute("disabled")
    go_to(driver, 3)
    drag_slider(driver, "lambda", 0.25)
    driver.find_element(By.ID, "addKey").click()
    go_to(driver, 18)
    drag_slider(driver, "lambda", 0.9)
    driver.find_element(By.ID, "addKey").click()
    two = keys()
    assert len(two) == 2 and history() == "2/0"
    ctrl(driver, "z")
    assert keys() == two[:1] and history() == "1/1"
    ctrl(driver, "z", shift=True)
    assert keys() == two and history() == "2/0"
    # λ of the selected key, changed with the slider: one edit, undone as one.
    driver.execute_script("select(1); refresh();")
    drag_slider(driver, "lambda", 0.4)
    moved = keys()
    assert moved[1]["lambda"] != two[1]["lambda"] and history() == "3/0"
    driver.find_element(By.ID, "undo").click()
    assert keys() == two
    driver.find_element(By.ID, "redo").click()
    assert keys() == moved
    # A direction on the dial (the global directions are undoable too), then delete a key.
    dial = driver.find_element(By.ID, "dial")
    driver.execute_script("select(-1)")
    ActionChains(driver).move_to_element_with_offset(dial, 0, -60).double_click().perform()
    assert len(driver.execute_script("return S.dirs")) == 1
    ctrl(driver, "z")
    assert driver.execute_script("return S.dirs") == []
    driver.execute_script("select(0)")
    driver.find_element(By.ID, "delKey").click()
    assert keys() == moved[1:]
    ctrl(driver, "z")
    assert keys() == moved
    ctrl(driver, "y")
    assert keys() == moved[1:]
    assert not driver.find_element(By.ID, "redo").is_enabled()
    shown(driver)
    assert "refused" not in log.getvalue()


def test_save_as_preset_from_the_page(page, tmp_path: Path) -> None:
    driver, _, _, log = page
    preset = tmp_path / "camera.toml"
    assert driver.find_element(By.ID, "presetTarget").text == "→ camera.toml"
    drag_slider(driver, "lambda", 0.7)
    lam = float(driver.find_element(By.ID, "lambda").get_attribute("value"))
    shown(driver)
    driver.find_element(By.ID, "savePreset").click()
    WebDriverWait(driver, 30).until(
        lambda d: d.find_element(By.ID, "savePreset").get_attribute("data-saved"))
    p = load_preset_file(preset)
    assert p.settings["lambda"] == lam and p.settings["hfov"] == float(HFOV)
    assert "saved the preset" in driver.find_element(By.ID, "status").text
    # Keys that vary over time: refused, said on the page, the file kept.
    before = preset.read_bytes()
    go_to(driver, 3)
    driver.find_element(By.ID, "addKey").click()
    go_to(driver, 18)
    drag_slider(driver, "lambda", 0.1)
    driver.find_element(By.ID, "addKey").click()
    driver.find_element(By.ID, "savePreset").click()
    WebDriverWait(driver, 30).until(
        lambda d: "vary over time" in d.find_element(By.ID, "status").text)
    assert driver.find_element(By.ID, "status").get_attribute("class") == "error"
    assert preset.read_bytes() == before
    assert len([ln for ln in log.getvalue().splitlines() if " refused 400 " in ln]) == 1


def test_use_the_plan_and_its_shots_on_the_timeline(tmp_path: Path) -> None:
    from test_studio_plan import HFOV as PLAN_HFOV
    from test_studio_plan import two_shot_clip

    clip = two_shot_clip(tmp_path / "scene.mkv")
    with running_studio(clip, PLAN_HFOV, plan=True) as (server, log):
        driver = chrome(tmp_path / "chrome")
        try:
            driver.get(server.url)
            WebDriverWait(driver, 120).until(
                lambda d: d.find_element(By.ID, "usePlan").is_enabled())
            line = driver.execute_script("return planLine")
            assert [s["number"] for s in line["shots"]] == [1, 2]
            assert line["cuts"] == [0.6]
            # The cut is drawn: an orange mark at its x on the timeline (the frame shown,
            # whose red mark would be there too, moved to the start).
            go_to(driver, 0)
            x, y = driver.execute_script("const [x] = tlXY(0.6, 0); return [Math.round(x), "
                                         "Math.round(TL.top + 30)];")
            rgba = driver.execute_script(
                "return [...document.getElementById('timeline').getContext('2d')"
                ".getImageData(arguments[0] - 1, arguments[1], 3, 16).data];", x, y)
            assert any(rgba[i] > 200 and 100 < rgba[i + 1] < 180 and rgba[i + 2] < 60
                       and rgba[i + 3] > 200 for i in range(0, len(rgba), 4)), rgba
            driver.find_element(By.ID, "usePlan").click()
            assert driver.execute_script("return S.keys") == line["keys"]
            assert driver.find_element(By.TAG_NAME, "body").get_attribute("data-history") \
                == "1/0"
            shown(driver)
            ctrl(driver, "z")
            assert driver.execute_script("return S.keys") == []
            assert "refused" not in log.getvalue()
        finally:
            driver.quit()

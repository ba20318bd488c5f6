"""Take the README's screenshot of the studio (docs/studio.png), headless.

Renders the demo's wide-angle pan (:func:`zbvideo.demo.render_demo_video`, small),
opens it in the studio (with ``--plan``, so the timeline shows the plan's shots) with
two keys and a direction, turns the straight-line grid on, and saves the browser's
screenshot reduced to a 256-colour PNG (kept under 300 KB). Needs what the browser
test needs (tests/browser.py). Run from the repository root::

    .venv/bin/python tests/studio_shot.py docs/studio.png
"""

from __future__ import annotations

import io
import sys
import tempfile
import threading
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from browser import chrome

from zbvideo.demo import render_demo_video
from zbvideo.studio import make_server, open_studio
from zbvideo.studio.session import Key


def main(out: str, width: int = 1280, height: int = 800, heat: str = "") -> int:
    """Write the screenshot of a ``width`` × ``height`` window to ``out``; returns the exit
    status (1 when the page does not fit the window without scrolling)."""
    from PIL import Image
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    with tempfile.TemporaryDirectory() as tmp:
        files = render_demo_video(Path(tmp) / "demo", size=(640, 360), frames=24)["files"]
        session = open_studio(files["wide"], {"hfov": 120.0}, save=Path(tmp) / "keys.toml",
                              preset=Path(tmp) / "camera.toml", flags=["--hfov", "120"])
        session.keys = (Key(0.2, 0.0), Key(0.7, 0.6, ((0.0, 0.9), (180.0, 0.3))))
        server = make_server(session, "127.0.0.1", 0, plan=True, log=io.StringIO())
        th = threading.Thread(target=server.serve_forever, daemon=True)
        th.start()
        driver = chrome(Path(tmp) / "chrome", width, height)
        try:
            driver.get(server.url)
            WebDriverWait(driver, 60).until(
                lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-ready"))
            driver.set_window_size(width, height)
            inner = driver.execute_script("return [innerWidth, innerHeight]")
            driver.set_window_size(2 * width - inner[0], 2 * height - inner[1])
            driver.find_element(By.ID, "gridLines").click()
            if heat:
                driver.execute_script("const h = document.getElementById('heat'); "
                                      f"h.value = '{heat}'; h.dispatchEvent(new Event('change'));")

            def settled(d: object) -> bool:
                return bool(d.execute_script(
                    "return ['corrected', 'original'].every((id) => { const i = "
                    "document.getElementById(id); return i.complete && i.naturalWidth > 0 "
                    "&& i.dataset.loaded === i.src; }) && S.curve !== null && planLine !== null;"))

            WebDriverWait(driver, 60).until(settled)
            fits = driver.execute_script(
                "const e = document.documentElement; return [e.scrollWidth, e.scrollHeight, "
                "innerWidth, innerHeight];")
            png = driver.get_screenshot_as_png()
        finally:
            driver.quit()
            server.shutdown()
            server.server_close()
            session.close()
    img = Image.open(io.BytesIO(png)).convert("RGB")
    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    print(f"{out}: {img.width}x{img.height}, {Path(out).stat().st_size // 1024} KB; page "
          f"{fits[0]}x{fits[1]} in a {fits[2]}x{fits[3]} window")
    return 0 if fits[0] <= fits[2] and fits[1] <= fits[3] else 1


if __name__ == "__main__":
    a = sys.argv[1:]
    raise SystemExit(main(a[0] if a else "docs/studio.png",
                          *(int(x) for x in (a[1].split("x") if len(a) > 1 else (1280, 800))),
                          heat=a[2] if len(a) > 2 else ""))

"""Take the README's screenshot of the studio (docs/studio.png), headless.

Renders the demo's wide-angle pan (:func:`zbvideo.demo.render_demo_video`, small),
opens it in the studio with two keys and a direction, turns the straight-line grid
on, and saves the browser's screenshot reduced to a 256-colour PNG (kept under
300 KB). Needs what the browser test needs (tests/browser.py). Run from the
repository root::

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


def main(out: str) -> int:
    """Write the screenshot to ``out``; returns the exit status."""
    from PIL import Image
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    with tempfile.TemporaryDirectory() as tmp:
        files = render_demo_video(Path(tmp) / "demo", size=(640, 360), frames=24)["files"]
        session = open_studio(files["wide"], {"hfov": 120.0}, save=Path(tmp) / "keys.toml",
                              flags=["--hfov", "120"])
        session.keys = (Key(0.2, 0.0), Key(0.7, 0.6, ((0.0, 0.9), (180.0, 0.3))))
        server = make_server(session, "127.0.0.1", 0, log=io.StringIO())
        th = threading.Thread(target=server.serve_forever, daemon=True)
        th.start()
        driver = chrome(Path(tmp) / "chrome", 1280, 860)
        try:
            driver.get(server.url)
            WebDriverWait(driver, 60).until(
                lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-ready"))
            driver.find_element(By.ID, "gridLines").click()

            def settled(d: object) -> bool:
                return bool(d.execute_script(
                    "return ['corrected', 'original'].every((id) => { const i = "
                    "document.getElementById(id); return i.complete && i.naturalWidth > 0 "
                    "&& i.dataset.loaded === i.src; }) && S.curve !== null;"))

            WebDriverWait(driver, 60).until(settled)
            png = driver.get_screenshot_as_png()
        finally:
            driver.quit()
            server.shutdown()
            server.server_close()
            session.close()
    img = Image.open(io.BytesIO(png)).convert("RGB")
    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    print(f"{out}: {img.width}x{img.height}, {Path(out).stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1] if len(sys.argv) > 1 else "docs/studio.png"))

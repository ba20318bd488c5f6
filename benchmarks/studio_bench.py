"""Studio responsiveness: time from a settings change to the new frame's PNG, over HTTP.

Writes a synthetic 1080p H.264 clip (keyframe every 12 frames, like the
camera files the studio targets), starts the studio's server in this process on
a free loopback port and, as the page does, asks for corrected frames at the
page's display size:

* λ change: the same frame, a new λ every request (a new grid each time, the
  frame itself from the cache), as while dragging the slider;
* scrub: a new time every request at a fixed λ (a seek and decode each time,
  the grid from the cache), as while dragging the scrubber.

The page's view is progressive: while a control moves it asks for a quick JPEG at
half the display size (a quarter of the pixels), then, once the settings rest, the
exact PNG at the display size. The budget is checked on the quick frame.

Each change is timed as the page shows it: the new frame as a quick JPEG (what the
page displays while a control moves), then the exact PNG of the same settings (from
the picture the server kept), and, separately, a PNG for new settings with nothing
kept (the cost when the JPEG step is skipped).

Prints the median, 90th percentile and largest wall time of each, for each
display size, the median CPU time of the process per new frame (all threads; less
sensitive to other work on the machine, but the work runs partly in parallel, so
it can exceed the wall time), and the machine's load average (the wall times rise
with other work on the CPUs).
The issue's budgets (for the new frame): λ change ≤ 150 ms, scrub ≤ 250 ms. The
browser's decode and paint (a few ms at these sizes) are not included. Run from the
repository root::

    .venv/bin/python benchmarks/studio_bench.py
    .venv/bin/python benchmarks/studio_bench.py --sizes 960x540,1280x720,1920x1080 --repeat 15
"""

from __future__ import annotations

import argparse
import http.client
import io
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from urllib.parse import urlencode

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from media import make_clip

from zbvideo.studio import make_server, open_studio


def _get(port: int, token: str, query: dict[str, str], cpu: list[float] | None = None) -> float:
    """One frame request on a new connection (as the page's image loads); seconds.

    ``cpu`` receives the process's CPU time for it (server and client threads).
    """
    c0 = time.process_time()
    t0 = time.perf_counter()
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
    conn.request("GET", "/api/frame?" + urlencode(query), headers={"X-Studio-Token": token})
    r = conn.getresponse()
    body = r.read()
    conn.close()
    dt = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(time.process_time() - c0)
    if r.status != 200:
        raise SystemExit(f"request failed: {r.status} {body[:200]!r}")
    return dt


def _stats(xs: list[float]) -> str:
    xs = sorted(x * 1000 for x in xs)
    p90 = xs[min(len(xs) - 1, round(0.9 * (len(xs) - 1)))]
    return f"median {statistics.median(xs):6.1f} ms  p90 {p90:6.1f} ms  max {xs[-1]:6.1f} ms"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns the exit status (1 when a budget is missed)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="960x540,1280x720",
                    help="display sizes the page asks for (comma-separated WxH)")
    ap.add_argument("--repeat", type=int, default=12, help="requests per measurement")
    ap.add_argument("--hfov", type=float, default=120.0)
    ap.add_argument("--frames", type=int, default=96, help="frames in the clip (24 fps)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        clip = Path(tmp) / "clip1080.mp4"
        make_clip(clip, size=(1920, 1080), n_frames=args.frames, rate=24, gop=12,
                  pattern="edges")
        session = open_studio(clip, {"hfov": args.hfov})
        server = make_server(session, "127.0.0.1", 0, log=io.StringIO())
        th = threading.Thread(target=server.serve_forever, daemon=True)
        th.start()
        try:
            print(f"clip 1920x1080 H.264, {args.frames} frames at 24 fps, gop 12; hfov "
                  f"{args.hfov:g}; {os.cpu_count()} CPUs; load average before "
                  f"{os.getloadavg()[0]:.2f}")
            ok = True
            for size in args.sizes.split(","):
                w, h = (int(x) for x in size.split("x"))
                half = f"{max(16, round(w / 2))}x{max(16, round(h / 2))}"
                base = {"size": size, "t": "1"}
                _get(server.port, server.token, {**base, "lambda": "0.5"})  # warm up
                res: dict[str, dict[str, list[float]]] = {}
                for kind in ("λ change", "scrub"):
                    r = res[kind] = {"quick": [], "jpeg": [], "png": [], "cpu": [],
                                     "fresh png": []}
                    for i in range(args.repeat):
                        if kind == "λ change":
                            lam = 0.2 + 0.6 * i / max(1, args.repeat - 1)
                            q = {**base, "lambda": f"{lam:.3f}"}
                            q2 = {**base, "lambda": f"{lam + 0.01:.3f}"}
                        else:
                            n = (7 + 29 * i) % args.frames  # a new frame, forward and back
                            m = (n + 13) % args.frames
                            q = {"size": size, "lambda": "0.5", "t": f"{n}/24"}
                            q2 = {"size": size, "lambda": "0.5", "t": f"{m}/24"}
                        # As the page: the quick half-size JPEG while moving, then the
                        # exact PNG (and, for comparison, a full-size JPEG first).
                        r["quick"].append(_get(server.port, server.token,
                                               {**q, "size": half, "fmt": "jpeg"}))
                        r["jpeg"].append(_get(server.port, server.token, {**q, "fmt": "jpeg"},
                                              r["cpu"]))
                        r["png"].append(_get(server.port, server.token, q))
                        # A PNG with nothing kept (a settings change straight to the PNG).
                        r["fresh png"].append(_get(server.port, server.token, q2))
                budget = {"λ change": 0.150, "scrub": 0.250}
                for kind, r in res.items():
                    ok &= statistics.median(r["quick"]) <= budget[kind]
                    label = f"{size:>10}" if kind == "λ change" else " " * 10
                    print(f"{label}  {kind:<9} quick ({half} JPEG): {_stats(r['quick'])}")
                    print(f"{'':>10}  {'':<9} new frame (JPEG): {_stats(r['jpeg'])}   CPU "
                          f"median {statistics.median(r['cpu']) * 1000:6.1f} ms")
                    print(f"{'':>10}  {'':<9} then its PNG:      {_stats(r['png'])}")
                    print(f"{'':>10}  {'':<9} PNG from scratch:  {_stats(r['fresh png'])}")
            print(f"load average after {os.getloadavg()[0]:.2f}")
        finally:
            server.shutdown()
            server.server_close()
            session.close()
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

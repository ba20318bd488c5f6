"""The Python floor of issue 3's goal (a): a PyAV decode → encode loop with no remap.

Decodes IN with frame threads and encodes it with libx264 crf 20 veryfast (the goal's
settings), serially in one Python thread, as a user of PyAV would write it. Timing it
next to ``ffmpeg -i IN -c:v libx264 -crf 20 -preset veryfast OUT`` shows what Python
and PyAV cost by themselves (measured in docs/video-bench.md), so zbvideo's gap to
ffmpeg is the correction and what it does to the picture, not the loop around it.

Usage::

    /usr/bin/time .venv/bin/python benchmarks/pyav_transcode.py IN.mp4 OUT.mp4
    /usr/bin/time ffmpeg -v error -y -i IN.mp4 -c:v libx264 -crf 20 -preset veryfast OUT.mp4

A benchmark, not a test: nothing asserts a speed.
"""

from __future__ import annotations

import sys

import av


def transcode(src: str, dst: str) -> int:
    """Decode ``src``'s first video stream and encode it to ``dst``; the frame count."""
    n = 0
    with av.open(src) as inp, av.open(dst, "w") as out:
        vin = inp.streams.video[0]
        vin.thread_type = "AUTO"
        vout = out.add_stream("libx264", rate=vin.average_rate,
                              options={"crf": "20", "preset": "veryfast"})
        vout.width, vout.height, vout.pix_fmt = vin.width, vin.height, "yuv420p"
        for frame in inp.decode(vin):
            frame.pict_type = av.video.frame.PictureType.NONE  # let x264 choose
            out.mux(vout.encode(frame))
            n += 1
        out.mux(vout.encode())
    return n


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__.split("\n\n")[-2])
    print(f"{transcode(sys.argv[1], sys.argv[2])} frames", file=sys.stderr)

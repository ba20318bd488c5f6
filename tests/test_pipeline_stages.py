"""Per-stage time accounting of the video pipeline (the summary's ``stages``).

Each thread (decode, remap, encode) reports the wall seconds it spent working and
waiting on its queues; the stage that waits least limits the job. The checks hold
whatever the machine's speed: they are bounds from the job's own structure, not
timings.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import media  # tests/media.py
import pytest

from zbvideo.io.frames import FrameWarper
from zbvideo.jobspec import VideoOptions
from zbvideo.pipeline import correct_video
from zbvideo.settings import correction_from_kwargs

N_FRAMES = 6
DELAY = 0.02  # seconds added to every remap below


def _check_shape(stages: dict[str, Any], seconds: float, names: set[str]) -> None:
    assert set(stages) == names
    for name, st in stages.items():
        assert set(st) == {"busy_s", "wait_input_s", "wait_output_s"}, name
        assert all(v >= 0 for v in st.values()), (name, st)
        # Every thread runs inside the job, so its accounted time fits in the job's wall time
        # (+ 1 ms for the rounding of four numbers to 3 decimals).
        assert sum(st.values()) <= seconds + 1e-3, (name, st, seconds)


def test_slow_remap_is_accounted_to_the_remap_stage(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    src = media.make_clip(tmp_path / "in.mkv", codec="ffv1", n_frames=N_FRAMES).path
    warp = FrameWarper.warp

    def slow_warp(self: FrameWarper, *args: Any, **kwargs: Any) -> Any:
        time.sleep(DELAY)  # sleep never returns early: a lower bound on the remap's time
        return warp(self, *args, **kwargs)

    monkeypatch.setattr(FrameWarper, "warp", slow_warp)
    corr = correction_from_kwargs(hfov=110, lam=0.5)
    summary = correct_video(src, tmp_path / "out.mkv", corr,
                            VideoOptions(codec="ffv1", quiet=True))
    assert summary["frames"] == N_FRAMES
    stages = summary["stages"]
    _check_shape(stages, summary["seconds"], {"decode", "remap", "encode"})
    assert stages["remap"]["busy_s"] >= N_FRAMES * DELAY - 1e-3
    # The encoder cannot finish before the last remapped frame reaches it: its working
    # plus waiting time covers at least the remap's N sleeps.
    enc = stages["encode"]
    assert enc["busy_s"] + enc["wait_input_s"] >= N_FRAMES * DELAY - 1e-3


def test_null_run_reports_decode_and_remap_from_the_cli(tmp_path: Path) -> None:
    src = media.make_clip(tmp_path / "in.mp4", n_frames=N_FRAMES).path
    res = subprocess.run(
        [sys.executable, "-m", "zbvideo", "correct", str(src), "--null", "--hfov", "110",
         "--lambda", "0.2", "--json", "--quiet"],
        capture_output=True, text=True, check=False, timeout=120)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["frames"] == N_FRAMES
    _check_shape(summary["stages"], summary["seconds"], {"decode", "remap"})

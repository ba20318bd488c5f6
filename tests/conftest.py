"""Shared fixtures: running the installed command, and rendered test scenes."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from zbvideo.synth import Render, Scene, Wall, default_scene

# CI runs the property tests on a fixed sequence of examples (the same every run, so a
# submission's result does not depend on luck); local runs keep exploring at random,
# which is how new edge cases are found (then fixed and kept as explicit tests).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

#: The command as users run it (``python -m zbvideo`` of the installed package).
ZBVIDEO = [sys.executable, "-m", "zbvideo"]

#: Size and field of view of the rendered wide-angle test pictures.
SCENE_SIZE = (640, 360)
SCENE_HFOV = 120.0

RunCli = Callable[..., subprocess.CompletedProcess[str]]


def worker_pids(pid: int) -> list[int]:
    """Linux: the child processes of ``pid`` that multiprocessing spawned (batch workers)."""
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
                cmd = (d / "cmdline").read_bytes()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"spawn_main" in cmd:
                kids.append(int(d.name))
    return kids


@pytest.fixture(scope="session")
def run_cli() -> RunCli:
    """Run ``zbvideo ARGS...`` in a subprocess; returns the CompletedProcess (text)."""

    def run(*args: str | os.PathLike[str], cwd: str | os.PathLike[str] | None = None,
            timeout: float = 120) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*ZBVIDEO, *map(str, args)], cwd=cwd, capture_output=True,
                              text=True, timeout=timeout, check=False)

    return run


@dataclass(frozen=True)
class CliResult:
    """What :func:`run_main` returns (the fields of a CompletedProcess the tests use)."""

    returncode: int
    stdout: str
    stderr: str


@pytest.fixture()
def run_main(capfd: pytest.CaptureFixture[str],
             monkeypatch: pytest.MonkeyPatch) -> Callable[..., CliResult]:
    """Run ``zbvideo.cli.main.main(ARGS)`` in this process, capturing file descriptors 1 and 2.

    The same code path as the installed command without a new interpreter's start-up
    (C libraries writing to fd 2 are captured too); for the many bad-input cases.
    """

    def run(*args: str | os.PathLike[str],
            cwd: str | os.PathLike[str] | None = None) -> CliResult:
        from zbvideo.cli.main import main

        if cwd is not None:
            monkeypatch.chdir(cwd)
        capfd.readouterr()
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:  # argparse errors
            rc = exc.code if isinstance(exc.code, int) else 1
        out, err = capfd.readouterr()
        return CliResult(rc, out, err)

    return run


@pytest.fixture(scope="session")
def sphere_scene() -> Scene:
    """The default spheres in front of a plain wall (flat colours: trivial segmentation)."""
    return default_scene(wall=Wall(line_width=0.0, checker=False))


@pytest.fixture(scope="session")
def sphere_render(sphere_scene: Scene) -> Render:
    """``sphere_scene`` at 640×360, 120° hfov, 2×2 supersampling, with coverage maps."""
    w, h = SCENE_SIZE
    return sphere_scene.render(w, h, SCENE_HFOV, ss=2, coverage=True)


@pytest.fixture(scope="session")
def textured_bgr() -> np.ndarray:
    """A small textured wide-angle picture (BGR uint8, 160×90, 120° hfov) for file tests."""
    r = default_scene().render(160, 90, SCENE_HFOV, ss=1)
    return np.ascontiguousarray(r.image[..., ::-1])


@pytest.fixture()
def picture_file(tmp_path: Path, textured_bgr: np.ndarray) -> Path:
    """``textured_bgr`` written as a PNG in a fresh directory."""
    import cv2

    p = tmp_path / "wide.png"
    assert cv2.imwrite(str(p), textured_bgr)
    return p

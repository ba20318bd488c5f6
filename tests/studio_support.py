"""A studio server running on a free loopback port in a thread (the studio's tests)."""

from __future__ import annotations

import io
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from zbvideo.studio import StudioServer, make_server, open_studio


@contextmanager
def running_studio(clip: Path, hfov: float | str, save: Path | None = None,
                   plan: bool = False, preset: Path | None = None,
                   settings: dict[str, Any] | None = None, overwrite: bool = False,
                   ) -> Iterator[tuple[StudioServer, io.StringIO]]:
    """Open ``clip`` at ``--hfov hfov`` (with ``--save save``, ``--plan``,
    ``--save-preset preset``, ``--overwrite`` and further ``settings``) and serve it until
    the block ends; yields the server and its refusal log."""
    session = open_studio(clip, {"hfov": float(hfov), **(settings or {})}, save=save,
                          preset=preset, overwrite=overwrite, flags=["--hfov", str(hfov)])
    log = io.StringIO()
    server = make_server(session, "127.0.0.1", 0, plan=plan, log=log)
    th = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05},
                          daemon=True)
    th.start()
    try:
        yield server, log
    finally:
        server.shutdown()
        server.server_close()
        session.close()
        th.join(5)


def small_clip(directory: Path) -> Path:
    """The studio tests' clip: 1 s, 24 fps, 160x120 H.264, a keyframe every 6 frames."""
    from media import make_clip

    p = directory / "clip.mp4"
    make_clip(p, size=(160, 120), n_frames=24, rate=24, gop=6)
    return p


@contextmanager
def studio_with_save(clip: Path, hfov: float | str, tmp_path: Path
                     ) -> Iterator[tuple[StudioServer, io.StringIO, Path]]:
    """A running server for ``clip``, its refusal log and its --save path."""
    save = tmp_path / "keys.toml"
    with running_studio(clip, hfov, save) as (server, log):
        yield server, log, save

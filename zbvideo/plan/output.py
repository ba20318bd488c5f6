"""Writing a plan: the keyframe file (atomically) and the report picture."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from zbvideo.io.output import atomic_output, check_input, check_output, display_name
from zbvideo.plan import PlanResult, plan_clip
from zbvideo.settings import Correction

__all__ = ["run_plan", "write_report"]


def run_plan(src: str | Path, out: str | Path, correction: Correction, *,
             prefer: str = "balanced", mu: float | None = None, rate: float = 2.0,
             analysis_width: int = 640, report: str | Path | None = None,
             overwrite: bool = False) -> dict[str, Any]:
    """Plan ``src`` and write the keyframe file ``out`` (and the ``report`` picture).

    Both outputs are checked before any work and written atomically; neither may be
    the input (even with ``overwrite``) nor the other output.

    Returns
    -------
    dict
        :meth:`PlanResult.to_json` plus ``output`` and ``report``.
    """
    inp = check_input(src)
    target = check_output(out, [inp], overwrite)
    if report is not None:
        from zbvideo.analysis import check_plot_path
        from zbvideo.errors import OutputFileError

        rep = check_plot_path(report, overwrite, [inp])  # never the input, even --overwrite
        if rep.resolve() == target.resolve():
            raise OutputFileError("--report names the keyframe file -o writes: give the "
                                  "report another name", filename=rep)
    res = plan_clip(inp, correction, prefer=prefer, mu=mu, rate=rate,
                    analysis_width=analysis_width)
    from zbvideo.progress import warn

    for note in res.evidence.warnings:  # e.g. a missing lens: one line each
        warn(note)
    with atomic_output(target, replace=overwrite) as tmp:
        # A file name that is not UTF-8 (in the header comment) is written escaped.
        tmp.write_text(res.toml(), encoding="utf-8", errors="backslashreplace")
    if report is not None:
        write_report(res, report, overwrite)
    return {"output": str(target), "report": None if report is None else str(report),
            **res.to_json()}


def write_report(res: PlanResult, path: str | Path, overwrite: bool = False) -> Path:
    """A PNG/SVG/PDF: λ(φ, t) as a heatmap and the sampled frames' detections."""
    from zbvideo.analysis import _figure, _save

    ev = res.evidence
    track = res.keyframes.track()
    t_end = max(1e-3, max(f.time_s for f in ev.frames) if ev.frames else 0.0)
    ts = np.linspace(0.0, t_end, 200)
    phis = np.arange(0.0, 360.0, 2.0)
    img = np.array([track.field_at(float(t))(np.radians(phis)) for t in ts]).T
    show = [f for f in ev.frames if f.index in res.pictures][:3]
    fig = _figure(12.0, 3.2 + 2.8 * len(show))
    grid = fig.add_gridspec(1 + len(show), 2)
    ax = fig.add_subplot(grid[0, :])
    im = ax.imshow(img, aspect="auto", origin="lower", vmin=0, vmax=1, cmap="viridis",
                   extent=(0.0, t_end, 0.0, 360.0))
    for c in ev.cuts:
        ax.axvline(_time_of(ev, c), color="w", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("direction φ (°)")
    ax.set_title(f"λ(φ, t) planned for {display_name(Path(ev.source).name)}")
    fig.colorbar(im, ax=ax, label="λ")
    for row, fe in enumerate(show, start=1):
        a = fig.add_subplot(grid[row, 0])
        after = fig.add_subplot(grid[row, 1])
        after.imshow(res.corrected(fe.index)[:, :, ::-1])
        after.set_title("after: corrected with the planned λ", fontsize=9)
        after.set_axis_off()
        pic = res.pictures[fe.index]
        k = res.plane.scale  # source pixels per analysis pixel; drawn on the reduced source
        a.imshow(pic[:, :, ::-1])
        a.set_axis_off()
        for sg in fe.segments:
            p = (np.asarray(sg.points) - (k - 1) / 2) / k
            a.plot(p[:, 0], p[:, 1], color="tab:orange", lw=1.0)
        for o in fe.objects:
            u, v = (o.centre[0] - (k - 1) / 2) / k, (o.centre[1] - (k - 1) / 2) / k
            a.add_patch(_circle([u, v], o.radius / k))
            a.text(u, v, o.kind, color="tab:red", fontsize=7)
        a.set_title(f"before: frame {fe.index} ({fe.time_s:.2f} s, shot {fe.shot}): "
                    f"{len(fe.segments)} lines, {len(fe.objects)} objects", fontsize=9)
    return _save(fig, path, overwrite)


def _time_of(ev: Any, index: int) -> float:
    later = [f.time_s for f in ev.frames if f.index >= index]
    return later[0] if later else 0.0


def _circle(centre: list[float], radius: float) -> Any:
    from matplotlib.patches import Circle

    return Circle((centre[0], centre[1]), radius, fill=False, color="tab:red", lw=1.2)

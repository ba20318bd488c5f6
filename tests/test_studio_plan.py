"""``zbvideo studio --plan``: the plan's detections on the page, from :func:`plan_clip`.

A synthetic two-shot clip (floor and ceiling stripes, two spheres; a cut to another
layout) is planned by the studio in-process; ``/api/plan`` must answer the detections
of the analysed frame nearest the asked time in the same shot, each point the
evidence's source-pixel point plus half a pixel (the page's origin is the picture's
top-left corner, the evidence's pixel centres are at integers).
"""

from __future__ import annotations

import io
import json
import threading
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest
from studio_support import running_studio
from test_studio import request

from zbvideo.plan import plan_clip
from zbvideo.plan.evidence import Evidence, FrameEvidence, SceneObject, Segment, Shot
from zbvideo.settings import CameraSpec, Correction
from zbvideo.studio.plan import PlanOverlay, frame_items, nearest_frame
from zbvideo.studio.server import StudioServer
from zbvideo.synth import Plank, Scene, Sphere

W, H, FPS, HFOV = 480, 270, 10, 130.0


def _scene(dirs: tuple, top: tuple, bottom: tuple) -> Scene:
    cols = ((0.9, 0.15, 0.15), (0.15, 0.3, 0.9))
    spheres = tuple(Sphere.at_direction(az, el, 3.0, 0.35, cols[i])
                    for i, (az, el) in enumerate(dirs))
    return Scene(spheres, wall=None, planks=(Plank(1.0, top), Plank(-1.0, bottom)))


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """12 frames at 10 fps, FFV1: 6 of two spheres between striped floor and ceiling,
    then a cut to 6 of one sphere over a striped floor under a dark sky."""
    return two_shot_clip(tmp_path_factory.mktemp("studio_plan") / "scene.mkv")


def two_shot_clip(path: Path) -> Path:
    """Write the two-shot clip (see :func:`clip`) to ``path`` (``.mkv``)."""
    a = _scene(((-48.0, 0.0), (50.0, 2.0)), (1.2, 1.6, 2.2), (1.3, 1.8, 2.6)) \
        .render(W, H, HFOV, ss=1).image
    b = Scene((Sphere.at_direction(-10, 20, 3, 0.4, (0.9, 0.8, 0.1)),), wall=None,
              sky=(0.2, 0.25, 0.3), planks=(Plank(-1.0, (1.2, 1.7)),)) \
        .render(W, H, HFOV, ss=1).image
    with av.open(str(path), "w") as c:
        st = c.add_stream("ffv1", rate=FPS)
        st.width, st.height, st.pix_fmt = W, H, "yuv420p"
        for img in [a] * 6 + [b] * 6:
            for pkt in st.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(pkt)
        for pkt in st.encode():
            c.mux(pkt)
    return path


@pytest.fixture(scope="module")
def evidence(clip: Path) -> Evidence:
    """The plan's own evidence for the clip (planned outside the studio)."""
    return plan_clip(clip, Correction(camera=CameraSpec(hfov=HFOV))).evidence


def _serve(clip: Path, plan: bool) -> Iterator[tuple[StudioServer, io.StringIO]]:
    with running_studio(clip, HFOV, plan=plan) as served:
        yield served


@pytest.fixture(scope="module")
def planned(clip: Path) -> Iterator[tuple[StudioServer, io.StringIO]]:
    yield from _serve(clip, True)


@pytest.fixture()
def unplanned(clip: Path) -> Iterator[tuple[StudioServer, io.StringIO]]:
    yield from _serve(clip, False)


def _ask(server: StudioServer, t: str) -> dict:
    status, body = request(server, "GET", f"/api/plan?t={t}")
    assert status == 200
    return json.loads(body)


def test_the_clip_has_two_shots_with_lines_and_spheres(evidence: Evidence) -> None:
    assert evidence.cuts == [6]
    assert [f.time_s for f in evidence.frames if f.shot == 1] == [0.0, 0.5]
    assert evidence.frames[2].index == 6 and evidence.frames[2].shot == 2
    for f in evidence.frames:
        assert f.segments and f.objects


@pytest.mark.parametrize(("t", "index"), [("0", 0), ("0.2", 0), ("0.3", 5),
                                          # 0.58: frame 6 (0.6 s) is nearer, but after the cut
                                          ("0.58", 5), ("0.6", 6), ("11/10", 11)])
def test_detections_are_the_plans_for_the_nearest_frame_of_the_shot(
        planned, evidence: Evidence, t: str, index: int) -> None:
    server, log = planned
    data = _ask(server, t)
    assert data["available"] is True, data
    frame = next(f for f in evidence.frames if f.index == index)
    items = data["items"]
    assert len(items) == len(frame.segments) + len(frame.objects)
    assert f"frame {index} " in data["message"]
    # The studio's plan is the plan's own (same input, same camera: deterministic).
    assert server.overlay().result.evidence.frames == evidence.frames
    boxes = [it for it in items if it["kind"] == "box"]
    segs = [it for it in items if it["kind"] == "segment"]
    assert len(boxes) == len(frame.objects) and len(segs) == len(frame.segments)
    for it in items:
        for x, y in it["points"]:
            assert 0.0 <= x <= W and 0.0 <= y <= H
    want_boxes = sorted(
        (o.kind, float(np.clip(o.centre[0] + 0.5 - o.radius, 0, W)),
         float(np.clip(o.centre[1] + 0.5 - o.radius, 0, H)),
         float(np.clip(o.centre[0] + 0.5 + o.radius, 0, W)),
         float(np.clip(o.centre[1] + 0.5 + o.radius, 0, H))) for o in frame.objects)
    got_boxes = sorted((b["label"].split()[0], *b["points"][0], *b["points"][1])
                       for b in boxes)
    assert got_boxes == want_boxes
    assert sorted(map(str, (s["points"] for s in segs))) == sorted(
        str([[x + 0.5, y + 0.5] for x, y in sg.points]) for sg in frame.segments)
    assert all(b["label"].endswith("°") for b in boxes)
    assert "plan: 4 frames analysed, 2 shot(s)" in log.getvalue()


def test_without_plan_the_endpoint_says_not_available(unplanned) -> None:
    server, _ = unplanned
    data = _ask(server, "0")
    assert data == {"available": False, "items": [],
                    "message": "start the studio with --plan to see the plan's detections"}
    assert server._overlay is None  # no plan was run


def test_a_failing_plan_is_a_message_and_the_server_keeps_serving(unplanned) -> None:
    server, log = unplanned
    server.plan = True

    def boom(*_: object, **__: object) -> None:
        raise RuntimeError("detector exploded")

    server._overlay = PlanOverlay(server.session.src, None, planner=boom, note=server.note)
    for _ in range(2):
        data = _ask(server, "0")
        assert data == {"available": False, "items": [],
                        "message": "the plan failed (RuntimeError: detector exploded)"}
    assert request(server, "GET", "/api/info")[0] == 200
    assert log.getvalue().count("the plan failed") == 1  # run once, kept


def test_the_plan_runs_once_for_concurrent_requests(clip: Path, evidence: Evidence) -> None:
    calls: list[object] = []
    gate = threading.Event()

    class Result:
        def __init__(self) -> None:
            self.evidence = evidence

    def planner(src: Path, corr: object, **kw: object) -> Result:
        calls.append(corr)
        gate.wait(10)
        return Result()

    ov = PlanOverlay(clip, lambda: "the correction", planner=planner)
    pending = ov.detections(Fraction(0), wait=0.0)
    assert pending["pending"] is True and pending["available"] is False
    out: list[dict] = []
    threads = [threading.Thread(target=lambda: out.append(ov.detections(Fraction(1, 2))))
               for _ in range(6)]
    for th in threads:
        th.start()
    gate.set()
    for th in threads:
        th.join(10)
    assert calls == ["the correction"]
    assert len(out) == 6 and all(o == out[0] and o["available"] for o in out)


def test_frame_items_conversion_and_the_shot_rule() -> None:
    """A lens segment (9 points) is a polyline; a tiny object a point; boxes clipped."""
    seg = Segment([[float(i), 2.0 * i] for i in range(9)], [[0, 0], [1, 1]], 10.0, [0, 45])
    fr = FrameEvidence(3, 0.25, 2, [seg], [SceneObject("face", [5.0, 6.0], 20.0, [0, 0], 170.0),
                                          SceneObject("blob", [50.0, 40.0], 0.5, [0, 0], 9.6)])
    items = frame_items(fr, 100, 80)
    assert items[0] == {"kind": "box", "label": "face 170°",
                        "points": [[0.0, 0.0], [25.5, 26.5]]}
    assert items[1] == {"kind": "point", "label": "blob 10°", "points": [[50.5, 40.5]]}
    assert items[2]["kind"] == "polyline" and items[2]["points"][8] == [8.5, 16.5]
    shots = [Shot(1, 0, 2, 0.0, 0.2, {"all": 0.5}, "", 0.0),
             Shot(2, 3, 9, 0.25, 0.9, {"all": 0.2}, "", 0.0, "cut")]
    frames = [FrameEvidence(0, 0.0, 1), fr, FrameEvidence(8, 0.75, 2)]
    ev = Evidence("x", 100, 80, [100, 80], 10, frames, shots, [3])
    assert nearest_frame(ev, 0.24) is frames[0]   # still shot 1, though 0.25 s is nearer
    assert nearest_frame(ev, 0.5) is fr           # a tie goes to the earlier frame
    assert nearest_frame(ev, 5.0) is frames[2]
    assert nearest_frame(Evidence("x", 1, 1, [1, 1], 0), 0.0) is None


def test_the_timeline_gets_the_plans_keys_shots_and_cuts(planned, clip: Path) -> None:
    """``/api/plan/timeline``: the plan's Keyframes as the page's keys (what *use the plan*
    loads), its shots with their start and end, and the cuts (the times of the shots a
    cut starts)."""
    server, _ = planned
    status, body = request(server, "GET", "/api/plan/timeline")
    assert status == 200
    data = json.loads(body)
    assert data["available"] is True, data
    result = server.overlay().result
    kf = result.keyframes
    assert [k["time"] for k in data["keys"]] == [round(float(k.time), 6) for k in kf.keys]
    assert [k["lambda"] for k in data["keys"]] == [k.lam for k in kf.keys]
    assert [[tuple(d) for d in k["directions"]] for k in data["keys"]] == \
        [list(k.directions) for k in kf.keys]
    ev = result.evidence
    assert [(s["number"], s["start"], s["end"], s["starts_at"]) for s in data["shots"]] == \
        [(s.number, s.start_s, s.end_s, s.starts_at) for s in ev.shots]
    assert data["cuts"] == [0.6]  # the cut at frame 6 of 10 fps
    assert all(s["label"].startswith(f"shot {s['number']} (λ ") for s in data["shots"])
    assert "2 shots, 1 cut" in data["message"]
    # The page's keys, as sent back, are valid keys of the studio (they make a track).
    status, _ = request(server, "POST", "/api/curves",
                        body=json.dumps({"t": "0", "keys": data["keys"]}).encode(),
                        headers={"Content-Type": "application/json"})
    assert status == 200


def test_without_plan_the_timeline_says_not_available(unplanned) -> None:
    server, _ = unplanned
    status, body = request(server, "GET", "/api/plan/timeline")
    assert status == 200
    assert json.loads(body) == {"available": False, "message": "start the studio with --plan "
                                                               "to use the plan's keys"}
    assert server._overlay is None
    status, _ = request(server, "GET", "/api/plan/timeline?t=0")
    assert status == 400

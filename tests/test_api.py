"""The Python API shown in the README works as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import zbvideo
from zbvideo.errors import GeometryError, InvalidArgumentError
from zbvideo.synth import Render

README = Path(__file__).resolve().parent.parent / "README.md"


def readme_python_blocks() -> list[str]:
    """The ```python blocks of the README."""
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_readme_example_runs_as_written(tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from media import make_clip  # tests/media.py

    blocks = readme_python_blocks()
    assert len(blocks) >= 2, "README.md shows no Python example for pictures and footage"
    monkeypatch.chdir(tmp_path)
    make_clip(tmp_path / "in.mp4", size=(64, 48), n_frames=4)
    for code in blocks:
        ns: dict[str, object] = {}
        exec(compile(code, str(README), "exec"), ns)  # the documented lines, verbatim
        if "summary" in ns:  # the footage example
            summary = ns["summary"]
            assert isinstance(summary, dict) and summary["frames"] == 4
            assert (tmp_path / "out.mp4").stat().st_size > 0
            continue
        image, fixed = ns["image"], ns["fixed"]
        assert isinstance(image, np.ndarray) and isinstance(fixed, np.ndarray)
        assert fixed.shape == image.shape and fixed.dtype == image.dtype


def test_correct_image_matches_the_grid_path(sphere_render: Render) -> None:
    from zbvideo.geometry import Camera, LambdaField, ViewTransform
    from zbvideo.maps.static import build_grid
    from zbvideo.warp import Interp, remap_plane

    img = np.ascontiguousarray(sphere_render.image)
    h, w = img.shape[:2]
    fixed = zbvideo.correct_image(img, hfov=120, lam=0.0, framing="corners", interp="cubic")
    grid = build_grid(ViewTransform(Camera.from_hfov(w, h, 120), LambdaField.constant(0.0)))
    assert np.array_equal(fixed, remap_plane(img, grid, Interp.CUBIC))
    assert not np.array_equal(fixed, img)
    # The same through a Correction object.
    corr = zbvideo.Correction(camera=zbvideo.CameraSpec(hfov=120))
    assert np.array_equal(zbvideo.correct_image(img, corr), fixed)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("channels", [0, 1, 3, 4])
def test_correct_image_keeps_dtype_and_channels(dtype: type, channels: int) -> None:
    rng = np.random.default_rng(7)
    shape = (36, 64) if channels == 0 else (36, 64, channels)
    img = (rng.random(shape) * 200).astype(dtype)
    out = zbvideo.correct_image(img, hfov=110, lam=0.3, framing="fit", interp="linear")
    assert out.dtype == img.dtype and out.shape == img.shape
    # λ = 1, corner framing: the identity.
    assert np.array_equal(zbvideo.correct_image(img, hfov=110, lam=1.0), img)


def test_api_errors_are_clear() -> None:
    img = np.zeros((10, 20, 3), np.uint8)
    with pytest.raises(GeometryError, match="--hfov"):
        zbvideo.correct_image(img)
    with pytest.raises(InvalidArgumentError, match=r"\[0, 1\]"):
        zbvideo.correct_image(img, hfov=100, lam=1.2)
    with pytest.raises(InvalidArgumentError, match="unknown"):
        zbvideo.correct_image(img, hfov=100, colour="red")
    with pytest.raises(InvalidArgumentError, match="framing"):
        zbvideo.correct_image(img, hfov=100, framing="stretch")
    with pytest.raises(InvalidArgumentError, match="180"):
        zbvideo.correct_image(img, hfov=180)
    with pytest.raises(InvalidArgumentError):
        zbvideo.correct_image(np.zeros((0, 5), np.uint8), hfov=100)

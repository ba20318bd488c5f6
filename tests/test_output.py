"""Safe output: checked targets and atomic writes (zbvideo.io.output)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from zbvideo.errors import InputFileError, OutputFileError
from zbvideo.io.output import atomic_output, check_input, check_output


def test_atomic_output_renames_complete_file_with_usual_mode(tmp_path: Path) -> None:
    target = tmp_path / "out.mp4"
    with atomic_output(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4" and tmp != target
        tmp.write_bytes(b"data")
        assert not target.exists()  # nothing under the target name until complete
    assert target.read_bytes() == b"data"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mp4"]


@pytest.mark.parametrize("exc", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_atomic_output_leaves_nothing_on_failure(tmp_path: Path, exc: BaseException) -> None:
    target = tmp_path / "out.png"
    with pytest.raises(type(exc)), atomic_output(target) as tmp:
        tmp.write_bytes(b"partial")
        raise exc
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_refuses_empty_result(tmp_path: Path) -> None:
    target = tmp_path / "out.png"
    with pytest.raises(OutputFileError, match="nothing was written"), atomic_output(target):
        pass
    assert list(tmp_path.iterdir()) == []


def test_check_output_refuses_the_input_even_with_overwrite(tmp_path: Path) -> None:
    src = tmp_path / "in.png"
    src.write_bytes(b"x")
    link = tmp_path / "link.png"
    link.symlink_to(src)
    hard = tmp_path / "hard.png"
    os.link(src, hard)
    for out in (src, tmp_path / "." / "in.png", link, hard):
        with pytest.raises(OutputFileError, match="is the input"):
            check_output(out, [src], overwrite=True)


def test_check_output_existing_directory_and_missing_parent(tmp_path: Path) -> None:
    existing = tmp_path / "o.png"
    existing.write_bytes(b"x")
    with pytest.raises(OutputFileError, match="--overwrite"):
        check_output(existing)
    assert check_output(existing, overwrite=True) == existing
    with pytest.raises(OutputFileError, match="directory"):
        check_output(tmp_path)
    with pytest.raises(OutputFileError, match="does not exist"):
        check_output(tmp_path / "nope" / "o.png")


def test_check_input_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="no such file"):
        check_input(tmp_path / "missing.mp4")
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    with pytest.raises(InputFileError, match=r"empty\.mp4.*0 bytes"):
        check_input(empty)
    with pytest.raises(InputFileError, match="not a regular file"):
        check_input(tmp_path)


def test_errors_carry_the_file_and_frame_as_attributes(tmp_path: Path) -> None:
    import pickle

    from zbvideo.errors import DecodeError

    missing = tmp_path / "nope.mp4"
    with pytest.raises(InputFileError) as info:
        check_input(missing)
    assert info.value.filename == str(missing) and info.value.message == "no such file"
    assert str(info.value) == f"{missing}: no such file"
    err = DecodeError("damaged", filename="a.mp4", frame=3, pts=120)
    assert str(err) == "a.mp4: frame 3 (pts 120): damaged"
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.filename, back.frame, back.pts) == (str(err), "a.mp4", 3, 120)

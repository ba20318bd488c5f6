"""Batch planning (issue 12): literal names that look like globs, keyframe and lens files
checked before any work, and inputs that are the batch's own files.

* #26: an input literally named ``clip[1].mp4`` is that file, not a glob.
* #27: an invalid keyframe file, or a missing or invalid lens file, is refused at plan
  time (exit 2, one line naming the job file, ``[[job]] #n``, the key and the file's own
  error), each distinct file read once.
* #29: a recursive glob whose tree holds ``output_dir`` leaves out the batch's outputs
  (and temporary, manifest and lock files, the job file, symlinks into ``output_dir``), so
  a rerun skips what is done instead of refusing a name conflict.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import CliResult
from media import make_clip

from zbvideo.batch import MANIFEST_NAME, InlineExecutor, load_jobs, output_name, run_batch
from zbvideo.errors import ConfigError

LENSES = Path(__file__).parent / "fixtures" / "lenses"
KEYFRAMES = "[[key]]\ntime = 0\nlambda = 0.2\n[[key]]\ntime = 1\nlambda = 0.6\n"


@pytest.fixture(autouse=True)
def _no_user_presets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ZBVIDEO_PRESETS", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg"))


def _clip(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    make_clip(path, codec="ffv1", size=(32, 24), n_frames=2)
    return path


def _jobs(d: Path, body: str, output_dir: str = "out") -> Path:
    (d / "jobs.toml").write_text(f'output_dir = "{output_dir}"\n{body}')
    return d / "jobs.toml"


def _job(inp: str, extra: str = "") -> str:
    hfov = "" if "lens =" in extra else "hfov = 120\n"  # a lens gives the focal length
    return f'[[job]]\ninput = "{inp}"\n{hfov}codec = "ffv1"\n{extra}'


# -- #26: literal names that look like globs --------------------------------------------------
@pytest.mark.parametrize("name", ["clip[1].mkv", "take*2.mkv", "what?.mkv", "[ab].mkv"])
def test_an_existing_path_is_taken_literally_even_if_it_looks_like_a_glob(
        tmp_path: Path, name: str) -> None:
    _clip(tmp_path / "in" / name)
    for other in ("clip1.mkv", "take-x-2.mkv", "whatX.mkv", "a.mkv"):
        _clip(tmp_path / "in" / other)  # what the glob reading would (also) match
    plan = load_jobs(_jobs(tmp_path, _job(f"in/{name}")))
    assert [Path(t.input).name for t in plan.tasks] == [name]
    assert [t.name for t in plan.tasks] == [name]
    mp4 = Path(name).with_suffix(".mp4")
    assert output_name(mp4, "prores_ks") == Path(name).stem + ".mov"
    assert output_name(mp4, None) == mp4.name
    # A leftover temporary file of this output (a killed run) is found and removed, and a
    # look-alike of another output is not touched.
    out = tmp_path / "out"
    out.mkdir()
    stale = out / f".{Path(name).stem}.abcd1234.zbvideo-part.mkv"
    other = out / ".clip1.abcd1234.zbvideo-part.mkv"
    stale.write_bytes(b"x")
    other.write_bytes(b"y")
    s = run_batch(plan, InlineExecutor())
    assert (s["done"], s["failed"]) == (1, 0), s
    assert (out / name).is_file()
    assert not stale.exists() and other.read_bytes() == b"y"
    assert run_batch(load_jobs(tmp_path / "jobs.toml"), InlineExecutor())["skipped"] == 1


def test_a_glob_still_globs_and_bracket_names_get_their_own_outputs(tmp_path: Path) -> None:
    for n in ("clip[1].mkv", "clip1.mkv"):
        _clip(tmp_path / "in" / n)
    plan = load_jobs(_jobs(tmp_path, _job("in/clip*.mkv")))
    assert sorted(t.name for t in plan.tasks) == ["clip1.mkv", "clip[1].mkv"]
    s = run_batch(plan, InlineExecutor())
    assert (s["done"], s["failed"]) == (2, 0), s
    assert sorted(p.name for p in (tmp_path / "out").glob("clip*")) == [
        "clip1.mkv", "clip[1].mkv"]


def test_input_that_is_a_directory_says_so(tmp_path: Path) -> None:
    _clip(tmp_path / "in" / "a.mkv")
    with pytest.raises(ConfigError, match=r"#1: input 'in' is a directory .*in/\*\.mp4"):
        load_jobs(_jobs(tmp_path, _job("in")))


def test_a_dangling_symlink_input_matches_no_file(tmp_path: Path) -> None:
    (tmp_path / "gone.mkv").symlink_to(tmp_path / "nowhere.mkv")
    with pytest.raises(ConfigError, match=r"#1: input 'gone.mkv' matches no file"):
        load_jobs(_jobs(tmp_path, _job("gone.mkv")))


# -- #27: keyframe and lens files read while planning -----------------------------------------
@pytest.mark.parametrize(("key", "content", "error"), [
    ("keyframes", "this is = = not toml", r"kf\.toml: not valid TOML"),
    ("keyframes", "[[key]]\ntime = 0\nlambda = 7\n", r"kf\.toml: \[\[key\]\] #1.*outside"),
    ("keyframes", None, r"kf\.toml: keyframe file not found"),
    ("lens", None, r"lens\.json: no such file"),
    ("lens", "{ not json", r"lens\.json: not valid JSON"),
    ("lens", '{"calib_dimension": {"w": 0, "h": 0}}', r"lens\.json: "),
])
def test_bad_keyframe_or_lens_file_is_refused_while_planning(
        tmp_path: Path, run_main: Callable[..., CliResult], key: str, content: str | None,
        error: str) -> None:
    _clip(tmp_path / "in" / "a.mkv")
    name = "kf.toml" if key == "keyframes" else "lens.json"
    if content is not None:
        (tmp_path / name).write_text(content)
    jobs = _jobs(tmp_path, _job("in/a.mkv") + _job("in/*.mkv", f'{key} = "{name}"\n')
                 .replace('codec = "ffv1"', 'codec = "ffv1"\noutput = "b.mkv"'))
    with pytest.raises(ConfigError, match=rf"jobs\.toml: \[\[job\]\] #2: '{key}': .*{error}"
                       ) as info:
        load_jobs(jobs)
    assert info.value.key == key and info.value.filename == str(jobs)
    r = run_main("batch", jobs, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "[[job]] #2" in lines[0] and f"'{key}'" in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()  # nothing was started


def test_each_keyframe_and_lens_file_is_read_once_per_plan(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import zbvideo.io.calibration
    import zbvideo.keyframes

    for i in range(3):
        _clip(tmp_path / "in" / f"c{i}.mkv")
    (tmp_path / "kf.toml").write_text(KEYFRAMES)
    shutil.copy(LENSES / "GoPro_HERO9_Black_Wide_16by9.json", tmp_path / "lens.json")
    calls: list[str] = []
    real_kf, real_lens = zbvideo.keyframes.Keyframes.load, zbvideo.io.calibration.load_calibration

    def kf_load(path: str | Path) -> object:
        calls.append(f"kf {path}")
        return real_kf(path)

    def lens_load(path: str | Path, model: str | None = None) -> object:
        calls.append(f"lens {path}")
        return real_lens(path, model)

    monkeypatch.setattr(zbvideo.keyframes.Keyframes, "load", staticmethod(kf_load))
    monkeypatch.setattr(zbvideo.io.calibration, "load_calibration", lens_load)
    body = "".join(_job(f"in/c{i}.mkv", 'keyframes = "kf.toml"\nlens = "lens.json"\n'
                        f'output = "o{i}.mkv"\n') for i in range(3))
    plan = load_jobs(_jobs(tmp_path, body))
    assert len(plan.tasks) == 3
    assert sorted(calls) == [f"kf {tmp_path / 'kf.toml'}", f"lens {tmp_path / 'lens.json'}"]


def test_keyframes_with_a_still_input_are_refused_while_planning(tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    cv2.imwrite(str(tmp_path / "in" / "p.png"), np.zeros((24, 32, 3), np.uint8))
    (tmp_path / "kf.toml").write_text(KEYFRAMES)
    with pytest.raises(ConfigError, match=r"#1: 'keyframes' .*p\.png is a still picture"):
        load_jobs(_jobs(tmp_path, '[[job]]\ninput = "in/*.png"\nkeyframes = "kf.toml"\n'))


def test_a_good_keyframe_and_lens_file_plan_and_run(tmp_path: Path) -> None:
    _clip(tmp_path / "in" / "a.mkv")
    (tmp_path / "kf.toml").write_text(KEYFRAMES)
    shutil.copy(LENSES / "GoPro_HERO9_Black_Wide_16by9.json", tmp_path / "lens.json")
    plan = load_jobs(_jobs(tmp_path, '[[job]]\ninput = "in/a.mkv"\ncodec = "ffv1"\n'
                           'keyframes = "kf.toml"\nlens = "lens.json"\n'))
    s = run_batch(plan, InlineExecutor())
    assert (s["done"], s["failed"]) == (1, 0), s


# -- #29: the batch's own files are never its inputs ------------------------------------------
def test_recursive_glob_with_output_dir_inside_the_tree_reruns_cleanly(tmp_path: Path) -> None:
    _clip(tmp_path / "shoot" / "a.mkv")
    _clip(tmp_path / "shoot" / "day2" / "b.mkv")
    jobs = _jobs(tmp_path, _job("shoot/**/*.mkv"), output_dir="shoot/out")
    plan = load_jobs(jobs)
    assert [t.name for t in plan.tasks] == ["a.mkv", "b.mkv"]
    s = run_batch(plan, InlineExecutor())
    assert (s["done"], s["failed"]) == (2, 0), s
    # The outputs (and the manifest, the lock) now lie in the tree the glob walks.
    assert (tmp_path / "shoot" / "out" / "a.mkv").is_file()
    plan = load_jobs(jobs)
    assert [Path(t.input) for t in plan.tasks] == [
        (tmp_path / "shoot" / "a.mkv").resolve(), (tmp_path / "shoot" / "day2" / "b.mkv").resolve()]
    s = run_batch(plan, InlineExecutor())
    assert (s["done"], s["skipped"], s["failed"]) == (0, 2, 0), s


def test_glob_leaves_out_job_file_manifest_temps_and_links_into_output_dir(
        tmp_path: Path) -> None:
    _clip(tmp_path / "a.mkv")
    out = tmp_path / "out"
    out.mkdir()
    _clip(out / "a.mkv")
    (out / MANIFEST_NAME).write_text("{}")
    (tmp_path / ".a.abcd1234.zbvideo-part.mkv").write_bytes(b"partial")
    (tmp_path / "into_out.mkv").symlink_to(out / "a.mkv")  # a link to an output
    (tmp_path / "same.mkv").symlink_to(tmp_path / "a.mkv")  # the same input twice
    (out / "link_back.mkv").symlink_to(tmp_path / "a.mkv")  # a link inside output_dir
    for pattern in ("**/*", "*"):
        plan = load_jobs(_jobs(tmp_path, _job(pattern)))
        assert [Path(t.input) for t in plan.tasks] == [(tmp_path / "a.mkv").resolve()], pattern


def test_a_glob_matching_only_the_batch_s_own_files_says_so(tmp_path: Path) -> None:
    _clip(tmp_path / "out" / "a.mkv")
    (tmp_path / ".a.abcd1234.zbvideo-part.mkv").write_bytes(b"partial")
    for pattern, count in (("out/*.mkv", 1), (".*", 1), ("**/.*", 1)):
        with pytest.raises(ConfigError, match=rf"matches no file but files of this batch "
                                              rf"\({count}: under output_dir"):
            load_jobs(_jobs(tmp_path, _job(pattern)))


def test_a_literal_input_inside_output_dir_is_refused(tmp_path: Path) -> None:
    _clip(tmp_path / "out" / "a.mkv")
    with pytest.raises(ConfigError, match=r"#1: input 'out/a.mkv' .* is inside output_dir"):
        load_jobs(_jobs(tmp_path, _job("out/a.mkv", 'output = "b.mkv"\n')))


def test_a_preset_s_missing_lens_file_is_refused_while_planning_naming_the_preset(
        tmp_path: Path) -> None:
    _clip(tmp_path / "in" / "a.mkv")
    (tmp_path / "mine.toml").write_text('schema_version = 1\n[lens]\nfile = "missing.json"\n')
    with pytest.raises(ConfigError, match=r"#1: 'lens' \(from preset '.*mine.toml'\): "
                                          r".*missing\.json: no such file"):
        load_jobs(_jobs(tmp_path, '[[job]]\ninput = "in/a.mkv"\npreset = "mine.toml"\n'))


def test_tilde_of_an_unknown_user_is_a_literal_name(tmp_path: Path) -> None:
    # Found by tests/test_fuzz.py: pathlib raised RuntimeError for "~0". Like a shell,
    # zbvideo leaves "~user" of an unknown user as it is.
    from zbvideo.batch import load_jobs

    (tmp_path / "a.mkv").write_bytes(b"x")
    (tmp_path / "jobs.toml").write_text('output_dir = "~no_such_user_0"\n[[job]]\n'
                                        'input = "a.mkv"\nhfov = 120\n')
    plan = load_jobs(tmp_path / "jobs.toml")
    assert plan.output_dir == (tmp_path / "~no_such_user_0").resolve()


def test_an_output_dir_with_a_nul_character_is_a_config_error(tmp_path: Path) -> None:
    """Found by tests/test_fuzz.py: pathlib raised ValueError ("embedded null byte")."""
    jobs = tmp_path / "jobs.toml"
    jobs.write_text('output_dir = "a\\u0000b"\n[[job]]\ninput = "x.png"\n')
    with pytest.raises(ConfigError, match="NUL character"):
        load_jobs(jobs)

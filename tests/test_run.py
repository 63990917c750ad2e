"""`rpose run` on every input kind, its outputs, and its bad-input errors.

The pipeline is the shipped one (the frames are synthetic people the shipped
models find), so these tests check what a user sees: people found, tracks,
and the files written.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2
from rposelib.cli import main
from rposelib.datasets.sources import list_depth_files, open_source, parse_camera
from rposelib.errors import ConfigError, DataFormatError, ValueRangeError
from rposelib.pipeline import Pipeline
from rposelib.runner import run_source, why_no_people
from rposelib.skeleton import JOINT_NAMES
from rposelib.synth import generate
from rposelib.testing.layouts import (
    write_depth_mat,
    write_depth_npy,
    write_depth_png,
    write_itop,
    write_panoptic_sequence,
)


@pytest.fixture(scope="module")
def itop_frames():
    return generate("itop", 4, seed=7)


@pytest.fixture(scope="module")
def pipe():
    return Pipeline.from_pretrained()


def _mm(depth):
    return np.round(depth * 1000).astype(np.uint16)


def test_a_folder_of_pngs_runs_in_natural_order_and_writes_every_output(
    tmp_path, itop_frames, pipe
):
    src = tmp_path / "frames"
    src.mkdir()
    for i, f in enumerate(itop_frames):  # frame10 after frame2: natural order
        write_depth_png(src / f"frame{[2, 10, 11, 30][i]}.png", f.depth)
    (src / "notes.txt").write_text("not depth")
    files = list_depth_files(src)
    assert [p.stem for p in files] == ["frame2", "frame10", "frame11", "frame30"]
    source = open_source(src)
    assert source.count == 4 and source.kind == "files"
    out = tmp_path / "out"
    summary = run_source(pipe, source, out, progress=False, html_frames=3)
    assert summary.frames == 4
    assert summary.people_total >= 3  # one synthetic person per frame, the CNN finds them
    lines = [json.loads(x) for x in (out / "people.jsonl").read_text().splitlines()]
    assert [r["frame_id"] for r in lines] == ["frame2", "frame10", "frame11", "frame30"]
    assert [r["time_s"] for r in lines] == pytest.approx([0, 1 / 30, 2 / 30, 3 / 30], abs=1e-6)
    person = next(p for r in lines for p in r["people"])
    assert np.asarray(person["joints3d"]).shape == (15, 3)
    assert np.asarray(person["joints2d"]).shape == (15, 2)
    assert len(person["scores"]) == 15 and len(person["recovered"]) == 15
    # a person 1-5 m in front of the camera, in metres
    assert 1.0 < np.mean(np.asarray(person["joints3d"])[:, 2]) < 5.0
    rows = list(csv.reader((out / "people.csv").open()))
    assert rows[0][:4] == ["frame", "frame_id", "time_s", "track_id"]
    assert len(rows[0]) == 4 + 7 * len(JOINT_NAMES) and len(rows) - 1 == summary.people_total
    assert (out / "overlay.mp4").stat().st_size > 1000
    html = (out / "browser.html").read_text()
    assert "plotly" in html.lower() and '<script src="http' not in html
    saved = json.loads((out / "run.json").read_text())
    assert saved["frames"] == 4 and set(saved["stage_ms"]) >= {"cnn", "grouping", "tracking"}
    assert saved["units"] == {"auto: integer dtype -> millimetres": 4}
    with pytest.raises(ConfigError, match="overwrite"):
        run_source(pipe, open_source(src), out, progress=False)


def test_glob_npy_stack_mat_and_four_number_camera(tmp_path, itop_frames, pipe):
    stack = np.stack([_mm(f.depth) for f in itop_frames[:3]])
    p = write_depth_npy(tmp_path / "stack.npy", itop_frames[0].depth)
    np.save(p, stack)  # a (T, H, W) stack of millimetres
    source = open_source(p, camera="285.71,285.71,160,120")
    assert source.count == 3
    frames = list(source)
    assert [f.meta["frame_id"] for f in frames] == ["stack:0", "stack:1", "stack:2"]
    assert frames[0].camera.fx == pytest.approx(285.71) and frames[0].camera.shape == (240, 320)
    write_depth_mat(tmp_path / "a1.mat", itop_frames[0].depth)
    write_depth_mat(tmp_path / "a2.mat", itop_frames[1].depth)
    got = list(open_source(str(tmp_path / "a*.mat"), camera="itop"))
    assert len(got) == 2 and got[0].meta["units"] == "m"
    np.testing.assert_array_equal(got[1].depth, itop_frames[1].depth)
    summary = run_source(pipe, open_source(p), tmp_path / "o", outputs=("jsonl",), progress=False)
    assert summary.frames == 3 and not (tmp_path / "o" / "overlay.mp4").exists()


def test_units_that_fit_no_sensor_are_errors_naming_the_range_and_the_flag(tmp_path, itop_frames):
    d = itop_frames[0].depth
    mm_float = tmp_path / "mm_float.npy"
    np.save(mm_float, (d * 1000).astype(np.float32))
    with pytest.raises(
        DataFormatError, match=r"look like millimetres: pass units='mm' \(rpose run --units mm\)"
    ):
        list(open_source(mm_float, units="m"))
    with pytest.raises(DataFormatError, match="ambiguous"):
        list(open_source(mm_float))
    metres_int = tmp_path / "m_int.npy"
    np.save(metres_int, np.round(d).astype(np.uint16))  # whole metres stored as integers
    with pytest.raises(
        DataFormatError, match=r"spans .* m, nearer than any depth sensor.*--units m"
    ):
        list(open_source(metres_int))
    metres = tmp_path / "m.npy"
    np.save(metres, d)
    with pytest.raises(DataFormatError, match="nearer than any depth sensor"):
        list(open_source(metres, units="mm"))
    assert next(iter(open_source(metres))).meta["units"] == "m"


def test_pipeline_refuses_millimetres_passed_as_metres(itop_frames, pipe):
    with pytest.raises(ValueRangeError, match=r"looks like millimetres"):
        pipe(itop_frames[0].depth * 1000, ITOP_XTION)


def test_wrong_size_and_bad_camera_say_what_fits(tmp_path, itop_frames):
    p = tmp_path / "f.npy"
    np.save(p, _mm(itop_frames[0].depth))
    with pytest.raises(DataFormatError, match=r"expects \(H, W\) = \(424, 512\)"):
        list(open_source(p, camera="panoptic"))
    odd = tmp_path / "odd.npy"
    np.save(odd, np.full((100, 90), 1500, np.uint16))
    with pytest.raises(DataFormatError, match=r"shape \(100, 90\) and no camera"):
        list(open_source(odd))
    assert next(iter(open_source(odd, camera="80,80,45,50"))).camera.shape == (100, 90)
    with pytest.raises(ConfigError, match="fx,fy,cx,cy"):
        parse_camera("fast")
    assert parse_camera("1,2,3,4,64,48").shape == (48, 64)


def test_empty_folder_missing_path_and_unknown_kind(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataFormatError, match=r"no depth files \(\.npy, \.npz, \.mat, \.png\)"):
        open_source(tmp_path / "empty")
    with pytest.raises(DataFormatError, match="no such file or folder"):
        open_source(tmp_path / "nope.npy")
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(DataFormatError, match="no reader for it"):
        open_source(tmp_path / "x.txt")
    with pytest.raises(DataFormatError, match="no depth files"):
        open_source(str(tmp_path / "*.png"))
    with pytest.raises(ValueRangeError, match="units"):
        open_source(tmp_path / "x.txt", units="cm")


def test_frames_without_people_say_why(tmp_path, pipe):
    empty = np.zeros((240, 320), np.float32)
    far = np.full((240, 320), 15.0, np.float32)
    res = pipe.run([empty, far], ITOP_XTION)
    assert why_no_people(empty, res[0]).startswith("empty depth")
    assert why_no_people(far, res[1]).startswith("depth out of range")
    wall = np.full((240, 320), 3.0, np.float32)
    assert why_no_people(wall, pipe.run(wall, ITOP_XTION)[0]).startswith(
        ("no detection", "every detection rejected")
    )
    np.save(tmp_path / "e.npy", np.zeros((240, 320), np.uint16))
    out = tmp_path / "out"
    summary = run_source(
        pipe, open_source(tmp_path / "e.npy"), out, outputs=("jsonl",), progress=False
    )
    assert summary.frames_without_people == 1 and summary.no_people_reasons == {"empty depth": 1}
    rec = json.loads((out / "people.jsonl").read_text())
    assert rec["people"] == [] and rec["no_people"].startswith("empty depth")


def test_itop_h5_pair_and_panoptic_sequence(tmp_path, itop_frames, pipe):
    d, _ = write_itop(itop_frames[:3], tmp_path / "itop")
    source = open_source(d)
    assert source.kind == "itop" and source.count == 3 and source.camera == ITOP_XTION
    assert open_source(tmp_path / "itop").count == 3  # the folder works too
    s = run_source(pipe, source, tmp_path / "o1", outputs=("jsonl",), progress=False)
    assert s.frames == 3 and s.people_total >= 2
    pan = generate("panoptic", 2, seed=5)
    seq = write_panoptic_sequence(pan, tmp_path / "pan")
    source = open_source(seq)
    assert source.kind == "panoptic" and source.camera.shape == PANOPTIC_KINECT2.shape
    frames = list(source)
    assert len(frames) == 2 and frames[1].meta["time_s"] > frames[0].meta["time_s"]


def test_realsense_recording_reads_every_frame_with_its_intrinsics(tmp_path, itop_frames, pipe):
    pytest.importorskip("pyrealsense2")
    from rposelib.testing.realsense import write_realsense_recording  # needs pyrealsense2

    rec = write_realsense_recording(itop_frames, tmp_path / "rec.db3", fps=30)
    source = open_source(rec, camera="panoptic")  # the recording's own camera wins
    assert source.kind == "realsense" and source.camera.fx == pytest.approx(ITOP_XTION.fx)
    s = run_source(pipe, source, tmp_path / "o", outputs=("jsonl",), progress=False)
    assert s.frames == len(itop_frames) and s.people_total >= len(itop_frames) - 1
    lines = [json.loads(x) for x in (tmp_path / "o" / "people.jsonl").read_text().splitlines()]
    assert [r["time_s"] for r in lines] == pytest.approx(
        [i / 30 for i in range(len(itop_frames))], abs=1e-3
    )
    bad = tmp_path / "bad.db3"
    bad.write_bytes(rec.read_bytes()[: rec.stat().st_size // 3])
    with pytest.raises(DataFormatError):
        src = open_source(bad)
        list(src)


def test_live_without_a_camera_says_so():
    pytest.importorskip("pyrealsense2")
    with pytest.raises(ConfigError, match="[Nn]o RealSense"):
        src = open_source(None, live=True)
        next(iter(src))


def test_cli_run_prints_a_summary_and_errors_in_one_line(tmp_path, itop_frames, capsys):
    p = tmp_path / "f.npy"
    np.save(p, np.stack([_mm(f.depth) for f in itop_frames[:2]]))
    assert (
        main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet", "--no-video", "--no-html"])
        == 0
    )
    out = capsys.readouterr().out
    assert "frames: 2" in out and "people per frame" in out and "frames/s" in out
    assert main(["run", str(p), "--units", "m", "--out", str(tmp_path / "o2"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("rpose run: error:") and "integer dtype" in err
    with pytest.raises(SystemExit) as e:  # a usage error, caught when parsed
        main(["run", str(tmp_path / "missing"), "--out", str(tmp_path / "o3")])
    assert e.value.code == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "o3").exists()


def test_utd_mhad_sequences_depth_alone_and_mapped_npz(tmp_path, itop_frames, pipe):
    from support.real import write_utd_npz  # a tests/ helper

    from rposelib.testing.layouts import write_utd_sequence

    d, s = write_utd_sequence(itop_frames[:3], tmp_path / "utd")
    source = open_source(d)
    assert source.kind == "utd" and source.count == 3 and source.camera == ITOP_XTION
    frames = list(source)
    # column 0 of the flipped image is always empty (see rposelib.datasets.utd)
    np.testing.assert_allclose(frames[0].depth[:, 1:], itop_frames[0].depth[:, 1:], atol=6e-4)
    assert frames[0].meta["frame_id"] == "a1_s1_t1:1" and frames[0].num_people == 1
    assert open_source(tmp_path / "utd").count == 3  # the folder too
    s.unlink()  # the depth file alone: the same depth, no labels
    alone = list(open_source(d))
    assert len(alone) == 4 and alone[1].num_people == 0  # T = n + 1 depth frames
    np.testing.assert_array_equal(alone[1].depth, frames[0].depth)
    npz = write_utd_npz(tmp_path, itop_frames[:2])
    mapped = open_source(npz)
    assert mapped.kind == "utd" and mapped.count == 2
    s = run_source(pipe, mapped, tmp_path / "o", outputs=("jsonl",), progress=False)
    assert s.frames == 2 and s.people_total >= 1


def test_default_setting_follows_the_frames_size(tmp_path, itop_frames):
    from rposelib.runner import default_setting  # the function the command calls

    np.save(tmp_path / "wide.npy", np.full((424, 512), 2500, np.uint16))
    np.save(tmp_path / "small.npy", _mm(itop_frames[0].depth))
    assert default_setting(open_source(tmp_path / "wide.npy")) == "panoptic"
    assert default_setting(open_source(tmp_path / "small.npy")) == "itop"
    assert default_setting(open_source(str(tmp_path / "*.npy"))) in ("itop", "panoptic")

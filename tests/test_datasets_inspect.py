"""``rpose inspect`` on every supported layout (through rposelib.cli.main)."""

import h5py
import numpy as np
import pytest

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2
from rposelib.cli import main
from rposelib.datasets.inspect import inspect_path
from rposelib.testing.layouts import (
    simple_frames,
    write_depth_mat,
    write_depth_npy,
    write_depth_png,
    write_itop,
    write_panoptic_sequence,
)


def _run(capsys, *argv):
    rc = main(["inspect", *map(str, argv)])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def itop_pair(tmp_path_factory):
    frames = simple_frames(3, ITOP_XTION, 1, seed=31)
    return write_itop(frames, tmp_path_factory.mktemp("itop"), "test", "side", is_valid=[1, 0, 1])


@pytest.fixture(scope="module")
def panoptic_seq(tmp_path_factory):
    frames = simple_frames(2, PANOPTIC_KINECT2, 2, seed=32)
    return write_panoptic_sequence(frames, tmp_path_factory.mktemp("pan"), nodes=(1, 3))


def test_inspect_itop_pair(capsys, itop_pair):
    rc, out, _ = _run(capsys, itop_pair[1])
    assert rc == 0
    assert "ITOP (side/test)" in out and "frames:        2" in out
    assert "valid joints:  30 of 30 (100.0%)" in out
    assert "reprojection:  max" in out and "depth range:" in out
    assert "1  frames with is_valid == 0 (noisy labels)" in out
    rc, out2, _ = _run(capsys, itop_pair[0].parent)
    assert rc == 0 and "ITOP (side/test)" in out2


def test_inspect_panoptic_sequence_and_dat(capsys, panoptic_seq):
    rc, out, _ = _run(capsys, panoptic_seq)
    assert rc == 0
    assert "CMU Panoptic Kinect (nodes [1, 3])" in out and "frames:        4" in out
    assert "people:        8" in out and "skipped:       nothing" in out
    rc, out, _ = _run(capsys, panoptic_seq, "--nodes", "3")
    assert rc == 0 and "nodes [3]" in out and "frames:        2" in out
    dat = panoptic_seq / "kinect_shared_depth" / "KINECTNODE1" / "depthdata.dat"
    rc, out, _ = _run(capsys, dat)
    assert rc == 0 and "depthdata.dat (no labels)" in out and "frames:        2" in out


def test_inspect_single_files(capsys, tmp_path):
    d = simple_frames(1, ITOP_XTION, 1, seed=33)[0].depth
    npy = write_depth_npy(tmp_path / "a.npy", d)
    rc, out, _ = _run(capsys, npy)
    assert rc == 0 and "integer dtype -> millimetres" in out and "itop_xtion 320x240" in out
    lo, hi = d[d > 0].min(), d.max()
    assert f"depth range:   {lo:.3f} .. {hi:.3f} m" in out
    png = write_depth_png(tmp_path / "a.png", d)
    rc, out, _ = _run(capsys, png, "--camera", "itop", "--units", "mm")
    assert rc == 0 and "single depth file, mm (given)" in out
    mat = write_depth_mat(
        tmp_path / "b.mat", simple_frames(1, PANOPTIC_KINECT2, 1, seed=1)[0].depth
    )
    rc, out, _ = _run(capsys, mat)
    assert rc == 0 and "panoptic_kinect2 512x424" in out and "-> metres" in out
    mm_float = tmp_path / "mm.npy"
    np.save(mm_float, (d * 1000).astype(np.float32))
    rc, _, err = _run(capsys, mm_float)
    assert rc == 1 and "ambiguous" in err
    rc, out, _ = _run(capsys, mm_float, "--units", "mm")
    assert rc == 0 and "frames:        1" in out


def test_inspect_shards(capsys, tmp_path):
    shards = pytest.importorskip("rposelib.datasets.shards")
    frames = simple_frames(3, ITOP_XTION, 1, seed=34)
    for f in frames:  # shard masks must not overlap; one person each here
        f.depth = np.rint(f.depth * 1000) / 1000
    shards.write_shards(frames, tmp_path / "sh", shard_size=2)
    rc, out, _ = _run(capsys, tmp_path / "sh")
    assert rc == 0 and "synthetic shards" in out and "frames:        3" in out
    assert "people:        3" in out


def test_inspect_errors(capsys, tmp_path, itop_pair):
    for missing in (tmp_path / "missing", tmp_path / "sub.dat"):  # usage errors: exit 2
        with pytest.raises(SystemExit) as e:
            _run(capsys, missing)
        assert e.value.code == 2 and "does not exist" in capsys.readouterr().err
    bad = tmp_path / "x.txt"
    bad.write_text("hi")
    rc, _, err = _run(capsys, bad)
    assert rc == 1 and "unknown file type" in err
    lonely = tmp_path / "ITOP_top_train_labels.h5"
    with h5py.File(lonely, "w") as f:
        f.create_dataset("id", data=np.array([b"00_00000"]))
    rc, _, err = _run(capsys, lonely)
    assert rc == 1 and "needs both ITOP_top_train_depth_map.h5" in err


def test_inspect_path_returns_a_dict(itop_pair):
    s = inspect_path(itop_pair[0], max_frames=1)
    assert s["frames"] == 2 and s["depth"]["frames_read"] == 1 and s["dropped_invalid"] == 1

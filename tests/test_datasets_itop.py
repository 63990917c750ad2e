"""ITOP h5 pair: real layout round trip, lazy reading, id matching, invalid frames, bad files."""

import h5py
import numpy as np
import pytest
import torch

from rposelib.camera import ITOP_XTION
from rposelib.datasets.itop import (
    LABEL_KEYS,
    ITOPDataset,
    camera_to_world,
    itop_paths,
    world_to_camera,
)
from rposelib.errors import DataFormatError
from rposelib.skeleton import HEAD, L_FOOT
from rposelib.testing.layouts import simple_frames, write_itop


@pytest.fixture(scope="module")
def truth():
    return simple_frames(4, ITOP_XTION, 1, seed=11)


@pytest.fixture()
def pair(tmp_path, truth):
    return write_itop(truth, tmp_path, "test", "side")


def _rewrite(path, key, value):
    with h5py.File(path, "a") as f:
        del f[key]
        f.create_dataset(key, data=value)


def test_written_layout_is_itops(pair):
    d, l = pair
    assert d.name == "ITOP_side_test_depth_map.h5" and l.name == "ITOP_side_test_labels.h5"
    with h5py.File(d) as f:
        assert sorted(f.keys()) == ["data", "id"]
        assert f["data"].dtype == np.float16 and f["data"].shape == (4, 240, 320)
        assert f["id"][0] == b"00_00000" and f["id"].dtype.kind == "S"
    with h5py.File(l) as f:
        assert sorted(f.keys()) == sorted(LABEL_KEYS)
        assert f["real_world_coordinates"].shape == (4, 15, 3)
        assert f["image_coordinates"].shape == (4, 15, 2)
        assert f["image_coordinates"].dtype.kind == "i"
        assert f["segmentation"].dtype == np.int8 and f["segmentation"][0].min() == -1
        assert set(np.unique(f["is_valid"][()])) == {1}


def test_round_trip_gives_back_the_truth(pair, truth):
    ds = ITOPDataset(*pair)
    assert len(ds) == 4 and ds.num_dropped_invalid == 0
    for got, want in zip(ds, truth, strict=True):
        gp, wp = got.people[0], want.people[0]
        assert np.abs(gp.joints3d - wp.joints3d).max() < 1e-3  # within 1 mm
        np.testing.assert_array_equal(got.depth, want.depth.astype(np.float16).astype(np.float32))
        np.testing.assert_array_equal(gp.visible, wp.visible)
        np.testing.assert_array_equal(gp.mask, wp.mask)
        np.testing.assert_allclose(gp.joints2d, wp.joints2d, atol=1e-3)
        assert gp.valid.all() and got.camera == ITOP_XTION and got.depth.dtype == np.float32
    assert ds.reprojection_error_px["max"] <= np.sqrt(0.5) + 1e-3  # rounding to pixels only
    assert ds.report["reprojection_error_px"]["joints"] == 60
    f = ds[2]
    assert f.meta["id"] == "00_00002" and f.meta["frame_number"] == 2
    assert f.meta["view"] == "side" and f.meta["split"] == "test"


def test_world_is_y_up_camera_is_y_down(pair, truth):
    with h5py.File(pair[1]) as f:
        world = f["real_world_coordinates"][0]
    assert world[HEAD, 1] > world[L_FOOT, 1]  # ITOP: y up
    cam = truth[0].people[0].joints3d
    assert cam[HEAD, 1] < cam[L_FOOT, 1]  # library: y down
    np.testing.assert_array_equal(world_to_camera(camera_to_world(cam)), cam)


def test_from_folder_len_index_slice_iter(pair, truth):
    ds = ITOPDataset.from_folder(pair[0].parent, split="test", view="side")
    assert len(ds) == 4
    assert ds[-1].meta["id"] == "00_00003"
    sub = ds[1:3]
    assert isinstance(sub, ITOPDataset) and len(sub) == 2 and sub[0].meta["id"] == "00_00001"
    assert [f.meta["id"] for f in ds[[3, 0]]] == ["00_00003", "00_00000"]
    assert len(list(iter(ds))) == 4
    with pytest.raises(IndexError):
        ds[4]
    assert ds.joints3d().shape == (4, 15, 3) and ds.valid().all()
    loader = torch.utils.data.DataLoader(ds, batch_size=2, collate_fn=list)
    batches = list(loader)
    assert len(batches) == 2 and batches[1][1].meta["id"] == "00_00003"
    with pytest.raises(DataFormatError, match="split must be one of"):
        itop_paths(pair[0].parent, "val", "side")


def test_reading_is_lazy(pair, monkeypatch):
    reads = []
    orig = h5py.Dataset.__getitem__

    def spy(self, key):
        reads.append((self.name, key))
        return orig(self, key)

    monkeypatch.setattr(h5py.Dataset, "__getitem__", spy)
    ds = ITOPDataset(*pair)
    assert not [r for r in reads if r[0] in ("/data", "/segmentation")]
    reads.clear()
    ds[2]
    big = [r for r in reads if r[0] in ("/data", "/segmentation")]
    assert big == [("/data", 2), ("/segmentation", 2)]


def test_invalid_frames_dropped_and_counted(tmp_path, truth, caplog):
    pair = write_itop(truth, tmp_path, "train", "top", is_valid=[1, 0, 1, 0])
    with caplog.at_level("INFO"):
        ds = ITOPDataset(*pair)
    assert len(ds) == 2 and ds.num_dropped_invalid == 2
    assert [f.meta["id"] for f in ds] == ["00_00000", "00_00002"]
    reason = "frames with is_valid == 0 (noisy labels)"
    assert ds.report["skipped"][reason] == 2
    assert ds.report["skipped_examples"][reason] == ["00_00001", "00_00003"]
    assert "2 dropped" in caplog.text
    everything = ITOPDataset(*pair, valid_only=False)
    assert len(everything) == 4 and everything.num_dropped_invalid == 0
    f = everything[1]
    assert not f.people[0].valid.any() and f.meta["is_valid"] is False
    assert everything[0].people[0].valid.all()


def test_ids_are_matched_between_files(pair, truth):
    d, l = pair
    perm = np.array([2, 0, 3, 1])
    with h5py.File(l) as f:
        arrays = {k: f[k][()] for k in LABEL_KEYS}
    for k, v in arrays.items():
        _rewrite(l, k, v[perm])
    ds = ITOPDataset(d, l)
    assert ds.report["ids_reordered"] is True
    for f in ds:
        k = int(f.meta["id"].split("_")[1])
        assert np.abs(f.people[0].joints3d - truth[k].people[0].joints3d).max() < 1e-6
        np.testing.assert_array_equal(f.depth, truth[k].depth.astype(np.float16).astype(np.float32))


def test_mismatched_and_duplicated_ids_raise(pair):
    d, l = pair
    _rewrite(l, "id", np.array([b"00_00000", b"00_00001", b"00_00002", b"07_00009"]))
    with pytest.raises(DataFormatError, match=r"ids do not match.*07_00009"):
        ITOPDataset(d, l)
    _rewrite(l, "id", np.array([b"00_00000", b"00_00001", b"00_00001", b"00_00003"]))
    with pytest.raises(DataFormatError, match=r"duplicated frame ids \['00_00001'\]"):
        ITOPDataset(d, l)


def test_missing_key_raises(pair):
    d, l = pair
    with h5py.File(l, "a") as f:
        del f["visible_joints"]
    with pytest.raises(DataFormatError, match=r"labels.h5: missing key\(s\) \['visible_joints'\]"):
        ITOPDataset(d, l)


def test_missing_file_raises(pair, tmp_path):
    with pytest.raises(DataFormatError, match="no such file"):
        ITOPDataset(pair[0], tmp_path / "ITOP_side_test_labels_missing.h5")
    bad = tmp_path / "junk.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(DataFormatError, match="not a readable HDF5"):
        ITOPDataset(pair[0], bad)


def test_wrong_shapes_and_dtypes_raise(pair):
    d, l = pair
    with h5py.File(d) as f:
        data = f["data"][()]
    _rewrite(d, "data", data[:, :, :300])
    with pytest.raises(DataFormatError, match=r"\[data\]: has shape \(4, 240, 300\)"):
        ITOPDataset(d, l)
    _rewrite(d, "data", (data * 1000).astype(np.uint16))
    with pytest.raises(DataFormatError, match=r"\[data\]: has dtype uint16, expected float16"):
        ITOPDataset(d, l)
    _rewrite(d, "data", data)
    with h5py.File(l) as f:
        world = f["real_world_coordinates"][()]
    _rewrite(l, "real_world_coordinates", world[:, :14])
    with pytest.raises(DataFormatError, match=r"real_world_coordinates\]: has shape \(4, 14, 3\)"):
        ITOPDataset(d, l)
    _rewrite(l, "real_world_coordinates", world[:3])
    with pytest.raises(DataFormatError, match=r"expected shape \(4, 15, 3\)"):
        ITOPDataset(d, l)
    _rewrite(l, "real_world_coordinates", world)
    _rewrite(d, "id", np.array([b"00_00000", b"00_00001", b"00_00002"]))
    with pytest.raises(DataFormatError, match="3 ids but"):
        ITOPDataset(d, l)


def test_nan_coordinates_raise_in_kept_frames(pair):
    d, l = pair
    with h5py.File(l) as f:
        world = f["real_world_coordinates"][()]
    world[1, 4, 0] = np.nan
    _rewrite(l, "real_world_coordinates", world)
    with pytest.raises(DataFormatError, match=r"NaN or inf coordinates \(first: id '00_00001'"):
        ITOPDataset(d, l)
    _rewrite(l, "is_valid", np.array([1, 0, 1, 1], np.int32))
    assert len(ITOPDataset(d, l)) == 3  # a dropped frame's NaN does not matter


def test_round_trip_of_synthetic_generator_frames(tmp_path):
    synth = pytest.importorskip("rposelib.synth")
    frames = synth.generate("itop", 2, seed=5)
    ds = ITOPDataset(*write_itop(frames, tmp_path))
    assert len(ds) == 2
    for got, want in zip(ds, frames, strict=True):
        assert np.abs(got.joints3d() - want.joints3d()).max() < 1e-3
        np.testing.assert_array_equal(got.depth, want.depth.astype(np.float16).astype(np.float32))
        np.testing.assert_array_equal(got.visible(), want.visible())
        np.testing.assert_array_equal(got.people[0].mask, want.people[0].mask)


def test_empty_or_all_invalid_raises(pair, tmp_path, truth):
    d, l = write_itop(truth[:2], tmp_path / "inv", is_valid=[0, 0])
    with pytest.raises(DataFormatError, match=r"all 2 frames are invalid"):
        ITOPDataset(d, l)
    assert len(ITOPDataset(d, l, valid_only=False)) == 2
    d, l = pair
    with h5py.File(d) as f:
        data = f["data"][()]
    _rewrite(d, "data", data[:0])
    _rewrite(d, "id", np.zeros(0, "S8"))
    with pytest.raises(DataFormatError, match=r"empty \(0 depth frames, 4 labels\)"):
        ITOPDataset(d, l)

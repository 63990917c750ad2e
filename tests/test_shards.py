"""Tests of rposelib.datasets.shards: round trips, the Dataset, bad files, tiny datasets."""

from __future__ import annotations

import json
import os
import re
import shutil
import zipfile

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib import skeleton as sk
from rposelib.camera import ITOP_XTION, Camera
from rposelib.datasets import shards as shards_mod
from rposelib.datasets.shards import (  # noqa: E402
    FORMAT,
    TINY_DATASETS,
    ShardDataset,
    frame_fingerprints,
    list_shards,
    load_frames,
    load_tiny,
    make_tiny,
    read_shard,
    shard_progress,
    tiny_path,
    tiny_recipe,
    write_shard,
    write_shards,
)
from rposelib.errors import DataFormatError, ShapeError, ValueRangeError
from rposelib.frames import Frame, Person
from rposelib.synth.sensor import quantize_mm

CAM = Camera(100.0, 100.0, 15.5, 11.5, 32, 24, "tiny")


def _frame(rng: np.random.Generator, k: int, n_people: int, mm: bool = True, mask=True) -> Frame:
    depth = rng.uniform(0.5, 6.0, CAM.shape).astype(np.float32)
    depth[rng.random(CAM.shape) < 0.1] = 0.0
    if mm:
        depth = quantize_mm(depth)
    people = []
    inst = rng.integers(0, n_people + 1, CAM.shape)
    for i in range(n_people):
        j3 = rng.normal(0, 0.3, (sk.NUM_JOINTS, 3)).astype(np.float32)
        j3[:, 2] += 3.0
        uv, _ = CAM.project(j3)
        people.append(
            Person(
                joints3d=j3,
                joints2d=uv,
                visible=rng.random(sk.NUM_JOINTS) < 0.8,
                mask=(inst == i + 1) if mask else None,
                valid=rng.random(sk.NUM_JOINTS) < 0.9,
                person_id=10 * k + i,
            )
        )
    return Frame(depth=depth, camera=CAM, people=people, meta={"index": k, "note": "t"})


def _equal(a: Frame, b: Frame) -> None:
    assert a.depth.dtype == b.depth.dtype == np.float32
    np.testing.assert_array_equal(a.depth, b.depth)
    assert a.camera == b.camera and a.meta == b.meta and a.num_people == b.num_people
    for p, q in zip(a.people, b.people, strict=True):
        np.testing.assert_array_equal(p.joints3d, q.joints3d)
        np.testing.assert_array_equal(p.joints2d, q.joints2d)
        np.testing.assert_array_equal(p.visible, q.visible)
        np.testing.assert_array_equal(p.valid, q.valid)
        assert p.person_id == q.person_id
        if p.mask is None:
            assert q.mask is None
        else:
            np.testing.assert_array_equal(p.mask, q.mask)


@pytest.fixture()
def frames():
    rng = np.random.default_rng(0)
    return [_frame(rng, k, n) for k, n in enumerate([1, 0, 3, 2, 1])]


def test_round_trip_mm(tmp_path, frames):
    paths = write_shards(frames, tmp_path / "s", shard_size=2, meta={"seed": 3})
    assert [p.name for p in paths] == ["shard-00000.npz", "shard-00001.npz", "shard-00002.npz"]
    with np.load(paths[0]) as z:
        assert str(z["format"]) == FORMAT and str(z["depth_encoding"]) == "uint16_mm_dx_lzma"
        assert json.loads(str(z["shard_json"])) == {"seed": 3}
    loaded = load_frames(tmp_path / "s")
    assert len(loaded) == 5
    for a, b in zip(frames, loaded, strict=True):
        _equal(a, b)
    assert len(read_shard(paths[1])) == 2


def test_round_trip_float_depth_and_no_masks(tmp_path):
    rng = np.random.default_rng(1)
    frames = [_frame(rng, k, 2, mm=False, mask=False) for k in range(3)]
    (p,) = write_shards(frames, tmp_path, shard_size=10)
    with np.load(p) as z:
        assert str(z["depth_encoding"]) == "float32_m"
    for a, b in zip(frames, load_frames(p), strict=True):
        _equal(a, b)


def test_synthetic_round_trip(tmp_path):
    from rposelib.synth import generate

    frames = generate("itop", 2, seed=4)
    write_shards(frames, tmp_path, shard_size=1)
    for a, b in zip(frames, load_frames(tmp_path), strict=True):
        _equal(a, b)
        assert b.camera == ITOP_XTION


def test_dataset(tmp_path, frames):
    write_shards(frames, tmp_path, shard_size=2)
    ds = ShardDataset(tmp_path, cache_size=1)
    assert len(ds) == 5 and isinstance(ds, torch.utils.data.Dataset)
    _equal(ds[3], frames[3])
    _equal(ds[-1], frames[4])
    _equal(ds[0], frames[0])  # evicted and decoded again
    assert [f.meta["index"] for f in ds] == [0, 1, 2, 3, 4]
    with pytest.raises(IndexError):
        ds[5]
    loader = torch.utils.data.DataLoader(ds, batch_size=2, collate_fn=lambda b: b)
    assert [len(b) for b in loader] == [2, 2, 1]


def test_writer_errors(tmp_path, frames):
    with pytest.raises(ValueRangeError, match="no frames"):
        write_shards([], tmp_path / "e")
    with pytest.raises(ValueRangeError, match="shard_size"):
        write_shards(frames, tmp_path / "e", shard_size=0)
    write_shards(frames, tmp_path / "d")
    with pytest.raises(ValueRangeError, match="overwrite"):
        write_shards(frames, tmp_path / "d")
    write_shards(frames[:2], tmp_path / "d", overwrite=True)
    assert len(load_frames(tmp_path / "d")) == 2
    big = Camera(100.0, 100.0, 20, 20, 40, 40)
    odd = Frame(depth=np.ones((40, 40), np.float32), camera=big)
    with pytest.raises(ShapeError, match="frame 1"):
        write_shard([frames[0], odd], tmp_path / "x.npz")
    overlap = _frame(np.random.default_rng(2), 0, 2)
    overlap.people[1].mask = overlap.people[0].mask.copy()
    with pytest.raises(ShapeError, match="overlap"):
        write_shard([overlap], tmp_path / "y.npz")
    with pytest.raises(ValueRangeError, match="compression"):
        write_shard(frames, tmp_path / "z.npz", compression=12)


def _rewrite(src, dst, **changes):
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    np.savez(dst, **arrays)
    return dst


def test_bad_files(tmp_path, frames):
    (good,) = write_shards(frames, tmp_path / "g", shard_size=10)
    data = good.read_bytes()
    cases = {
        "truncated.npz": data[: len(data) // 2],
        "garbage.npz": b"not a zip file at all",
    }
    for name, content in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        with pytest.raises(DataFormatError, match=name):
            read_shard(p)
    bad = {
        "nokey.npz": ({"joints3d": None}, "joints3d"),
        "format.npz": ({"format": np.array("other-v9")}, "format"),
        "blob.npz": ({"depth": np.frombuffer(b"xx" * 50, np.uint8)}, "depth"),
        "shape.npz": ({"depth_shape": np.array([5, 24, 31])}, "depth"),
        "joints.npz": ({"joints2d": np.zeros((6, sk.NUM_JOINTS, 2), np.float32)}, "joints2d"),
        "count.npz": ({"num_people": np.array([1, 0, 3, 2, 9], np.int32)}, "joints3d"),
        "json.npz": ({"frames_json": np.array("{not json")}, "frames_json"),
        "cams.npz": (
            {"frames_json": np.array(json.dumps({"cameras": [], "meta": []}))},
            "frames_json",
        ),
    }
    for name, (changes, key) in bad.items():
        p = _rewrite(good, tmp_path / name, **changes)
        with pytest.raises(DataFormatError, match=key) as info:
            read_shard(p)
        assert name in str(info.value)
    # a zip whose member is damaged
    zpath = tmp_path / "member.npz"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(zpath, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "instance.npy":
                raw = raw[:100]
            zout.writestr(item, raw)
    with pytest.raises(DataFormatError, match="instance"):
        read_shard(zpath)
    with pytest.raises(DataFormatError, match="does not exist"):
        load_frames(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataFormatError, match="no .npz"):
        list_shards(tmp_path / "empty")


def test_tiny_datasets():
    with pytest.raises(ValueRangeError, match="itop_train"):
        tiny_path("itop_val")
    for name in TINY_DATASETS:
        assert tiny_path(name).is_dir(), f"{name} could not be made: see data/README.md"
    ds = ShardDataset(tiny_path("itop_test"))
    assert len(ds) >= 50
    f = ds[0]
    assert f.meta["source"] == "synth" and f.meta["preset"] == "itop"
    frames = load_tiny("panoptic_test")
    assert all(f.meta["preset"] == "panoptic" and 2 <= f.num_people <= 5 for f in frames)
    # what a set holds is what its recipe records, frame by frame
    recipe = tiny_recipe("panoptic_test")
    assert [frame_fingerprints(f)[0] for f in frames] == recipe["labels"]


@pytest.mark.parametrize("name", TINY_DATASETS)
def test_tiny_recipe_matches_the_generator(name):
    """The first frames of every tiny set, generated now, carry the recorded labels: a change
    to the ``itop`` or ``panoptic`` generator shows here (refresh: ``rpose generate --tiny
    --refresh``)."""
    from rposelib.synth.generate import iter_frames

    r = tiny_recipe(name)
    got = [frame_fingerprints(f) for f in iter_frames(r["preset"], 2, r["seed"])]
    assert [a for a, _ in got] == r["labels"][:2]


def _tiny_world(tmp_path, monkeypatch, frames=2):
    """A data folder whose recipe holds one small set made from the itop generator."""
    from rposelib.synth.generate import iter_frames

    (tmp_path / "synth").mkdir()
    prints = [frame_fingerprints(f) for f in iter_frames("itop", frames, 5)]
    entry = {"preset": "itop", "frames": frames, "seed": 5, "shard_size": 1}
    entry.update(labels=[a for a, _ in prints], depth=[b for _, b in prints])
    doc = {"format": shards_mod.TINY_RECIPE_FORMAT, "sets": {"itop_test": entry}}
    (tmp_path / "synth" / "tiny.json").write_text(json.dumps(doc))
    monkeypatch.setattr(shards_mod, "DATA_DIR", tmp_path)
    return tmp_path / "synth" / "tiny.json", doc


def test_tiny_set_is_made_on_first_use_and_remade_for_a_new_recipe(tmp_path, monkeypatch):
    path, doc = _tiny_world(tmp_path, monkeypatch)
    folder = tmp_path / "synth" / "itop_test"
    assert not folder.exists()
    frames = load_tiny("itop_test")
    assert len(frames) == 2 and len(list_shards(folder)) == 2
    assert [frame_fingerprints(f) for f in frames] == list(
        zip(doc["sets"]["itop_test"]["labels"], doc["sets"]["itop_test"]["depth"], strict=True)
    )
    assert not list((tmp_path / "synth").glob(".*making*")), "temporary folder left behind"
    stamp = sorted(p.stat().st_mtime_ns for p in folder.iterdir())
    load_tiny("itop_test")  # current: not made again
    assert sorted(p.stat().st_mtime_ns for p in folder.iterdir()) == stamp
    doc["sets"]["itop_test"]["shard_size"] = 2  # a new recipe: the set is remade
    path.write_text(json.dumps(doc))
    assert len(load_tiny("itop_test")) == 2 and len(list_shards(folder)) == 1


def test_tiny_set_refuses_changed_labels_and_warns_on_changed_depth(tmp_path, monkeypatch):
    path, doc = _tiny_world(tmp_path, monkeypatch)
    entry = doc["sets"]["itop_test"]
    good = entry["labels"][1]
    entry["labels"][1] = "0" * 16
    path.write_text(json.dumps(doc))
    with pytest.raises(DataFormatError, match=r"itop_test: frame 1 .*--refresh"):
        load_tiny("itop_test")
    assert not (tmp_path / "synth" / "itop_test").exists()
    assert not list((tmp_path / "synth").glob(".*making*"))
    entry["labels"][1] = good
    entry["depth"][0] = "f" * 16
    path.write_text(json.dumps(doc))
    with pytest.warns(UserWarning, match=r"depth of 1 of 2 frames \(first: \[0\]\)"):
        frames = make_tiny("itop_test")
    assert frames.is_dir()


def test_tiny_recipe_errors_name_the_file_and_key(tmp_path, monkeypatch):
    path, doc = _tiny_world(tmp_path, monkeypatch)
    with pytest.raises(DataFormatError, match="no entry sets.itop_train"):
        tiny_recipe("itop_train")
    del doc["sets"]["itop_test"]["seed"]
    path.write_text(json.dumps(doc))
    with pytest.raises(DataFormatError, match=r"tiny.json: sets.itop_test.seed"):
        tiny_recipe("itop_test")
    doc["sets"]["itop_test"]["seed"] = 5
    doc["sets"]["itop_test"]["depth"] = ["x"]
    path.write_text(json.dumps(doc))
    with pytest.raises(DataFormatError, match=r"sets.itop_test.depth must list 2"):
        tiny_recipe("itop_test")
    path.write_text("{")
    with pytest.raises(DataFormatError, match="tiny.json is not readable JSON"):
        tiny_recipe("itop_test")
    path.unlink()
    with pytest.raises(DataFormatError, match="tiny.json"):
        load_tiny("itop_test")


@settings(max_examples=12, deadline=None)
@given(
    counts=st.lists(st.integers(0, 4), min_size=1, max_size=5),
    mm=st.booleans(),
    shard_size=st.integers(1, 3),
    seed=st.integers(0, 2**31 - 1),
)
def test_round_trip_property(tmp_path_factory, counts, mm, shard_size, seed):
    rng = np.random.default_rng(seed)
    frames = [_frame(rng, k, n, mm=mm, mask=bool(k % 2)) for k, n in enumerate(counts)]
    out = tmp_path_factory.mktemp("prop")
    paths = write_shards(frames, out, shard_size=shard_size)
    assert len(paths) == -(-len(frames) // shard_size)
    ds = ShardDataset(out, cache_size=1)
    assert len(ds) == len(frames)
    for a, b in zip(frames, ds, strict=True):
        _equal(a, b)


def test_manifest_marks_incomplete_sets_and_resume(tmp_path, frames):
    out = tmp_path / "m"

    def stopped():
        yield from frames[:3]
        raise KeyboardInterrupt  # the writer is stopped after 3 frames

    with pytest.raises(KeyboardInterrupt):
        write_shards(stopped(), out, shard_size=2, meta={"seed": 1})
    (out / "shard-00001.npz.tmp").write_bytes(b"partial")  # as a kill mid-write leaves it
    with pytest.raises(DataFormatError, match="incomplete"):
        load_frames(out)
    with pytest.raises(DataFormatError, match="incomplete"):
        ShardDataset(out)
    prog = shard_progress(out)
    assert prog.exists and not prog.complete and prog.frames_done == 2
    with pytest.raises(ValueRangeError, match="resume"):
        write_shards(frames[2:], out, shard_size=2, meta={"seed": 2}, resume=True)
    paths = write_shards(frames[prog.frames_done :], out, shard_size=2, meta={"seed": 1},
                         resume=True)  # fmt: skip
    assert [p.name for p in paths] == ["shard-00000.npz", "shard-00001.npz", "shard-00002.npz"]
    assert not list(out.glob("*.tmp"))
    back = load_frames(out)
    assert len(back) == len(frames)
    for a, b in zip(frames, back, strict=True):
        np.testing.assert_array_equal(a.depth, b.depth)
    assert shard_progress(out).complete
    # a truncated or stray shard in a complete set is refused
    (out / "extra.npz").write_bytes(paths[0].read_bytes())
    with pytest.raises(DataFormatError, match="not listed"):
        load_frames(out)
    (out / "extra.npz").unlink()
    paths[1].write_bytes(paths[1].read_bytes()[:-10])
    with pytest.raises(DataFormatError, match="bytes"):
        load_frames(out)


def test_write_shards_with_a_pool_writes_the_same_files(tmp_path) -> None:
    """A pool encodes the shards: same bytes, same manifest, in order; worker errors raise."""
    import multiprocessing  # the pool of write_shards(pool=...)

    from rposelib.synth import generate  # rendering: only this test and one above

    frames = generate("itop", 7, seed=9)
    write_shards(frames, tmp_path / "one", shard_size=3, meta={"m": 1})
    ctx = multiprocessing.get_context(
        "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    )
    with ctx.Pool(2) as pool:
        paths = write_shards(iter(frames), tmp_path / "two", shard_size=3, meta={"m": 1}, pool=pool)
        assert [p.name for p in paths] == ["shard-00000.npz", "shard-00001.npz", "shard-00002.npz"]
        for name in [p.name for p in paths] + ["shard-manifest.json"]:
            assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
        bad = list(frames[:2]) + [generate("panoptic", 1, seed=1)[0]]  # a size change in a shard
        with pytest.raises(ShapeError, match="frame 2"):
            write_shards(bad, tmp_path / "bad", shard_size=3, pool=pool)
    assert not shard_progress(tmp_path / "bad").complete


def test_rpose_generate_tiny(tmp_path, monkeypatch, capsys):
    from rposelib.cli import main

    path, doc = _tiny_world(tmp_path, monkeypatch)
    assert main(["generate", "--tiny", "itop_test"]) == 0
    assert "made tiny set(s) itop_test" in capsys.readouterr().out
    assert len(load_frames(tmp_path / "synth" / "itop_test")) == 2
    for argv in (["--tiny", "itop_test", "--preset", "itop"], ["--refresh"], ["--preset", "itop"]):
        with pytest.raises(SystemExit) as e:
            main(["generate", *argv])
        assert e.value.code == 2
    # --refresh records what the generator gives now
    doc["sets"]["itop_test"]["labels"] = ["0" * 16] * 2
    path.write_text(json.dumps(doc))
    assert main(["generate", "--tiny", "itop_test", "--refresh"]) == 0
    assert json.loads(path.read_text())["sets"]["itop_test"]["labels"][0] != "0" * 16
    assert len(load_tiny("itop_test")) == 2


def test_make_tiny_remakes_a_damaged_set_and_refuses_a_foreign_folder(tmp_path, monkeypatch):
    _tiny_world(tmp_path, monkeypatch)
    folder = tiny_path("itop_test")
    (folder / "shard-00001.npz").unlink()  # damaged: the manifest lists it
    assert len(load_tiny("itop_test")) == 2  # made again instead of an error
    (folder / "notes.txt").write_text("mine")
    (folder / "shard-manifest.json").unlink()  # no longer current
    with pytest.raises(DataFormatError, match="holds more than a shard set"):
        load_tiny("itop_test")
    assert (folder / "notes.txt").read_text() == "mine"  # nothing of the user's deleted
    left = tmp_path / "synth" / ".itop_test.making-1"
    left.mkdir()
    (folder / "notes.txt").unlink()
    os.utime(left, (0, 0))  # a killed run's temporary folder, long ago
    load_tiny("itop_test")
    assert not left.exists()


def test_a_tiny_sets_folder_path_makes_the_set(tmp_path, monkeypatch, capsys):
    from rposelib.cli import main
    from rposelib.datasets.shards import frames_from_spec, missing_tiny_folder

    _tiny_world(tmp_path, monkeypatch)
    folder = tmp_path / "synth" / "itop_test"
    assert missing_tiny_folder(folder) == "itop_test" and missing_tiny_folder(tmp_path) is None
    assert len(frames_from_spec(str(folder))) == 2 and missing_tiny_folder(folder) is None
    shutil.rmtree(folder)
    assert main(["inspect", str(folder)]) == 0  # rpose inspect data/synth/itop_test, fresh
    out = capsys.readouterr().out
    assert "synthetic shards" in out and re.search(r"frames: +2\n", out) and folder.is_dir()

"""Fuzz the readers with malformed inputs (issue 19, classes 1, 2, 3, 5 and 6).

Every case must end in a library error naming the file, or in correct data:
no other exception, no wrong data (values 1000x off), no huge allocation. The
default size runs in well under a minute; ``RPOSE_FUZZ=big`` multiplies the
random cases for a manual run. The table (per class and per reader) is printed
(``pytest -s``) and, with ``RPOSE_FUZZ_TABLE=path``, written to that file.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import struct
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.checkpoints import load_checkpoint, save_checkpoint
from rposelib.datasets.files import read_depth_file
from rposelib.datasets.itop import ITOPDataset
from rposelib.datasets.panoptic import PanopticKinectSequence
from rposelib.datasets.shards import ShardDataset, load_frames, write_shards
from rposelib.datasets.utd import UTDDataset
from rposelib.pose3d.prior import LimbPrior
from rposelib.testing.layouts import (
    simple_frames,
    write_depth_mat,
    write_depth_npy,
    write_depth_png,
    write_itop,
    write_panoptic_sequence,
    write_utd_arrays,
    write_utd_sequence,
)
from tests.support.fuzz import Case, Table, byte_cases, plausible, run_case, write_variant

BIG = os.environ.get("RPOSE_FUZZ", "") == "big"
REPEATS = 6 if BIG else 1
SEED = 19


def _itop_cases(root: Path, rng) -> list[Case]:
    frames = simple_frames(3, ITOP_XTION, seed=1)
    d, l = write_itop(frames, root / "itop_ok")
    cases: list[Case] = []

    def reader(dp, lp, ref=frames):
        return Case(3, "ITOP h5", "", lambda: list(ITOPDataset(dp, lp)), (dp, lp),
                    lambda got: plausible(got, ref))  # fmt: skip

    for which, src in (("depth", d), ("labels", l)):
        for name, content in byte_cases(src, root, rng, repeats=2 * REPEATS):
            folder = root / f"itop_{which}_{len(cases)}"
            dp, lp = folder / d.name, folder / l.name
            folder.mkdir()
            shutil.copy(d, dp)
            shutil.copy(l, lp)
            write_variant(dp if which == "depth" else lp, content)
            c = reader(dp, lp)
            c.cls, c.name = 2, f"{which}: {name}"
            cases.append(c)

    def variant(name: str, cls: int, edit, which: str = "depth", ref=frames) -> None:
        folder = root / f"itop_v{len(cases)}"
        folder.mkdir()
        dp, lp = folder / d.name, folder / l.name
        shutil.copy(d, dp)
        shutil.copy(l, lp)
        with h5py.File(dp if which == "depth" else lp, "r+") as f:
            edit(f, folder)
        c = reader(dp, lp, ref)
        c.cls, c.name = cls, name
        cases.append(c)

    def as_group(f, _):
        del f["data"]
        f.create_group("data")

    def dangling(f, _):
        del f["data"]
        f["data"] = h5py.SoftLink("/nowhere")

    def external(f, folder):
        with h5py.File(folder / "other.h5", "w") as g:
            g["data"] = np.zeros((3, 240, 320), np.float16)
        del f["data"]
        f["data"] = h5py.ExternalLink("other.h5", "/data")

    def non_ascii(f, _):
        del f["id"]
        f["id"] = np.asarray([b"00_0000\xe9", b"00_00001", b"00_00002"], dtype="S8")

    def int_ids(f, _):
        del f["id"]
        f["id"] = np.arange(3)

    def gzip_corrupt(f, folder):
        data = f["data"][()]
        del f["data"]
        f.create_dataset("data", data=data, chunks=(1, 240, 320), compression="gzip")

    def str_data(f, _):
        del f["data"]
        f["data"] = np.zeros((3, 240, 320), dtype="S1")

    def wrong_shape(f, _):
        del f["data"]
        f["data"] = np.zeros((3, 320, 240), np.float16)

    def depth_mm(f, _):
        f["data"][...] = (f["data"][()].astype(np.float32) * 1000).astype(np.float16)

    def labels_mm(f, _):
        f["real_world_coordinates"][...] = f["real_world_coordinates"][()] * 1000

    def labels_cm(f, _):
        f["real_world_coordinates"][...] = f["real_world_coordinates"][()] * 100

    for name, edit in (
        ("data stored as a group", as_group),
        ("data a dangling soft link", dangling),
        ("data an external link", external),
        ("non-ASCII id", non_ascii),
        ("integer ids", int_ids),
        ("data as bytes", str_data),
        ("data (N, W, H)", wrong_shape),
    ):
        variant(name, 2, edit)
    variant("segmentation as a group", 2, lambda f, _: (f.__delitem__("segmentation"),
            f.create_group("segmentation")), "labels")  # fmt: skip
    variant("float16 depth in millimetres", 3, depth_mm)
    variant("labels in millimetres", 3, labels_mm, "labels")
    variant("labels in centimetres", 3, labels_cm, "labels")
    # a corrupt gzip chunk: rewrite compressed, then damage the middle of the file
    folder = root / "itop_gzip"
    folder.mkdir()
    dp, lp = folder / d.name, folder / l.name
    shutil.copy(l, lp)
    with h5py.File(dp, "w") as f:
        f["id"] = np.asarray([b"00_00000", b"00_00001", b"00_00002"], dtype="S8")
        f.create_dataset("data", data=np.stack([fr.depth for fr in frames]).astype(np.float16),
                         chunks=(1, 240, 320), compression="gzip")  # fmt: skip
    raw = bytearray(dp.read_bytes())
    mid = len(raw) // 2
    raw[mid : mid + 64] = bytes(64)
    dp.write_bytes(bytes(raw))
    c = reader(dp, lp)
    c.cls, c.name = 2, "corrupt gzip chunk"
    cases.append(c)
    return cases


def _panoptic_cases(root: Path, rng) -> list[Case]:
    frames = simple_frames(2, PANOPTIC_KINECT2, people=2, seed=2)
    seq = write_panoptic_sequence(frames, root / "pan_ok")
    name = seq.name
    cases: list[Case] = []

    def copy() -> Path:
        dst = root / f"pan_{len(cases)}" / name
        shutil.copytree(seq, dst)
        return dst

    def add(cls: int, label: str, dst: Path, files) -> None:
        cases.append(Case(cls, "Panoptic", label, lambda: list(PanopticKinectSequence(dst)),
                          files, lambda got: plausible(got, frames)))  # fmt: skip

    jsons = {
        "kcalibration": f"kcalibration_{name}.json",
        "calibration": f"calibration_{name}.json",
        "ksynctables": f"ksynctables_{name}.json",
        "synctables": f"synctables_{name}.json",
        "body": "hdPose3d_stage1_coco19/body3DScene_00000000.json",
    }
    bad_values = [7, "abc", 1.7, None, [], {}, True, [[1, 2], [3]], -1e308]
    paths = {
        "kcalibration": [["sensors"], ["sensors", 0], ["sensors", 0, "K_depth"],
                         ["sensors", 0, "K_depth", 0, 0], ["sensors", 0, "distCoeffs_depth"],
                         ["sensors", 0, "M_depth"]],
        "calibration": [["cameras"], ["cameras", 1], ["cameras", 1, "R"], ["cameras", 1, "t"],
                        ["cameras", 1, "name"]],
        "ksynctables": [["kinect"], ["kinect", "depth", "KINECTNODE1", "univ_time"],
                        ["kinect", "depth", "KINECTNODE1", "univ_time", 0]],
        "synctables": [["hd"], ["hd", "univ_time"], ["hd", "univ_time", 1]],
        "body": [["bodies"], ["bodies", 0], ["bodies", 0, "id"], ["bodies", 0, "joints19"],
                 ["bodies", 0, "joints19", 2]],
    }  # fmt: skip
    for key, rel in jsons.items():
        doc = json.loads((seq / rel).read_text())
        for path in paths[key]:
            for value in bad_values[: 3 + 2 * REPEATS]:
                dst = copy()
                d2 = json.loads(json.dumps(doc))
                cur = d2
                for k in path[:-1]:
                    cur = cur[k]
                cur[path[-1]] = value
                (dst / rel).write_text(json.dumps(d2))
                add(2, f"{key}{path} = {value!r}", dst, [dst / rel])
        # deep nesting, truncation, not JSON
        for label, text in (
            ("nested 100000 deep", "[" * 100000 + "]" * 100000),
            ("truncated", (seq / rel).read_text()[:50]),
            ("binary", "\x00\xff garbage"),
            ("a huge integer", "1" + "0" * 5000),
        ):
            dst = copy()
            (dst / rel).write_text(text, encoding="latin-1")
            add(2, f"{key}: {label}", dst, [dst / rel])
    # body joints in millimetres (x10 of Panoptic's centimetres) and metres (/100)
    for label, factor in (("body in millimetres", 10.0), ("body in metres", 0.01)):
        dst = copy()
        for bp in sorted((dst / "hdPose3d_stage1_coco19").glob("*.json")):
            doc = json.loads(bp.read_text())
            for b in doc["bodies"]:
                j = np.asarray(b["joints19"]).reshape(19, 4)
                j[:, :3] *= factor
                b["joints19"] = j.ravel().tolist()
            bp.write_text(json.dumps(doc))
        add(3, label, dst, list((dst / "hdPose3d_stage1_coco19").glob("*.json")))
    dat = seq / "kinect_shared_depth" / "KINECTNODE1" / "depthdata.dat"
    for label, content in byte_cases(dat, root, rng, fractions=(0.0, 0.5, 0.999),
                                     flips=(64,), repeats=REPEATS):  # fmt: skip
        dst = copy()
        write_variant(dst / dat.relative_to(seq), content)
        add(2, f"depthdata.dat {label}", dst, [dst / dat.relative_to(seq)])
    return cases


def _utd_cases(root: Path, rng) -> list[Case]:
    frames = simple_frames(2, ITOP_XTION, seed=3)
    dp, sp = write_utd_sequence(frames, root / "utd_ok")
    cases: list[Case] = []

    def add(cls, label, folder, files) -> None:
        p = folder / dp.name
        cases.append(Case(cls, "UTD-MHAD .mat", label, lambda: list(UTDDataset.from_file(p)),
                          files, lambda got: plausible(got, frames)))  # fmt: skip

    for src in (dp, sp):
        for label, content in byte_cases(src, root, rng, repeats=REPEATS):
            folder = root / f"utd_{len(cases)}"
            folder.mkdir()
            for f in (dp, sp):
                shutil.copy(f, folder / f.name)
            write_variant(folder / src.name, content)
            add(2, f"{src.name}: {label}", folder, [folder / src.name])
    depth = np.zeros((240, 320, 3), np.uint16) + 3000
    skel = np.zeros((20, 3, 3)) + 0.5
    skel[:, 2] = 3.0
    for label, dd, ss, cls in (
        ("float depth", depth.astype(np.float64) / 1000, skel, 2),
        ("integer skeleton", depth, skel.astype(np.int32), 2),
        ("depth (320, 240, T)", np.zeros((320, 240, 3), np.uint16), skel, 2),
        ("skeleton (15, 3, T)", depth, skel[:15], 2),
        ("one frame", depth[:, :, :1], skel[:, :, :1], 2),
        ("skeleton in millimetres", depth, skel * 1000, 3),
    ):
        folder = root / f"utd_{len(cases)}"
        d2, s2 = write_utd_arrays(folder, dd, ss)
        cases.append(Case(cls, "UTD-MHAD .mat", label, lambda d2=d2: list(UTDDataset.from_file(d2)),
                          [d2, s2]))  # fmt: skip
    return cases


def _file_cases(root: Path, rng) -> list[Case]:
    f0 = simple_frames(1, ITOP_XTION, seed=4)[0]
    cases: list[Case] = []
    srcs = {
        "npy": write_depth_npy(root / "ok.npy", f0.depth),
        "npy_m": write_depth_npy(root / "ok_m.npy", f0.depth, units="m"),
        "png": write_depth_png(root / "ok.png", f0.depth),
        "mat": write_depth_mat(root / "ok.mat", f0.depth),
    }

    def add(cls, label, p, units="auto"):
        cases.append(Case(cls, ".npy / .mat / .png", label,
                          lambda: read_depth_file(p, units=units), [p],
                          lambda got: plausible(got, [f0])))  # fmt: skip

    for key, src in srcs.items():
        for label, content in byte_cases(src, root, rng, repeats=2 * REPEATS):
            p = write_variant(root / f"v{len(cases)}{src.suffix}", content)
            add(2, f"{key}: {label}", p)
    # wrong dtypes and shapes, wrong units
    for label, arr, units, cls in (
        ("complex", f0.depth.astype(np.complex64), "auto", 2),
        ("3D (H, W, 2)", np.stack([f0.depth] * 2, -1), "auto", 2),
        ("strings", np.full((240, 320), "a"), "auto", 2),
        ("float millimetres as m", f0.depth * 1000, "m", 3),
        ("float millimetres, auto", f0.depth * 1000, "auto", 3),
        ("uint16 metres, auto", np.rint(f0.depth).astype(np.uint16), "auto", 3),
        ("float metres as mm", f0.depth, "mm", 3),
    ):
        p = root / f"u{len(cases)}.npy"
        np.save(p, arr)
        add(cls, label, p, units)
    # headers claiming huge arrays (resource bombs)
    p = root / "huge.npy"
    header = "{'descr': '<u2', 'fortran_order': False, 'shape': (100000, 100000), }"
    header = header.ljust(118) + "\n"
    p.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode())
    add(1, ".npy header claims 100000x100000", p)
    png = srcs["png"].read_bytes()
    ihdr = struct.pack(">IIBBBBB", 100000, 100000, 16, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    big = png[:8] + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk)) + png[33:]
    add(1, "PNG header claims 100000x100000", write_variant(root / "huge.png", big))
    p = root / "huge.npz"
    np.savez_compressed(p, depth=np.zeros((1, 1), np.uint16))
    raw = bytearray(p.read_bytes())
    add(1, ".npz member header edited (claims more than it holds)", write_variant(p, bytes(raw)))
    p = root / "bomb.npz"
    np.savez_compressed(p, depth=np.zeros((20000, 20000), np.uint8))
    add(1, ".npz zip bomb 400 MB of zeros", p)
    return cases


def _shard_prior_cases(root: Path, rng) -> list[Case]:
    frames = simple_frames(4, ITOP_XTION, seed=5)
    (good,) = write_shards(frames, root / "sh_ok", shard_size=10)
    cases: list[Case] = []
    for label, content in byte_cases(good, root, rng, repeats=2 * REPEATS):
        p = write_variant(root / f"sh{len(cases)}" / "shard-00000.npz", content)
        cases.append(Case(2, "shards, prior", f"shard: {label}", lambda p=p: load_frames(p), [p],
                          lambda got: plausible(got, frames)))  # fmt: skip
    prior_src = LimbPrior.default().save(root / "prior_ok.npz")
    for label, content in byte_cases(prior_src, root, rng, repeats=2 * REPEATS):
        p = write_variant(root / f"prior{len(cases)}.npz", content)
        cases.append(Case(2, "shards, prior", f"prior: {label}", lambda p=p: LimbPrior.load(p),
                          [p], lambda got: isinstance(got, LimbPrior)))  # fmt: skip
    with np.load(prior_src) as z:
        arrays = {k: z[k] for k in z.files}
    for label, change, cls in (
        ("provenance '{bad'", {"provenance": np.array("{bad")}, 2),
        ("provenance a list", {"provenance": np.array("[1, 2]")}, 2),
        ("limb_mean strings", {"limb_mean": arrays["limb_mean"].astype(str)}, 2),
        ("lengths in mm", {"limb_mean": arrays["limb_mean"] * [1, 1, 1, 1000]}, 3),
    ):
        p = root / f"prior{len(cases)}.npz"
        np.savez(p, **(arrays | change))
        cases.append(Case(cls, "shards, prior", label, lambda p=p: LimbPrior.load(p), [p]))

    # class 6: a stopped writer, stray and changed shards
    def stopped(n):
        yield from frames[:n]
        raise KeyboardInterrupt

    for n in (0, 1, 2, 3):
        out = root / f"stop{n}"
        try:
            write_shards(stopped(n), out, shard_size=2, meta={"frames": 4})
        except KeyboardInterrupt:
            pass
        (out / "shard-00009.npz.tmp").write_bytes(b"half")
        for what, fn in (("load_frames", load_frames), ("ShardDataset", ShardDataset)):
            cases.append(Case(6, "shards, prior", f"writer stopped after {n} frames ({what})",
                              lambda fn=fn, out=out: list(fn(out)), [out]))  # fmt: skip
    legacy = root / "legacy"
    shutil.copytree(root / "stop3", legacy)
    (legacy / "shard-manifest.json").unlink()
    for p in legacy.glob("*.npz"):
        with np.load(p) as z:
            a = {k: z[k] for k in z.files}
        a["shard_json"] = np.array(json.dumps({"command": "rpose generate", "frames": 4}))
        np.savez(p, **a)
    cases.append(Case(6, "shards, prior", "pre-manifest set, 2 of 4 generated frames",
                      lambda: load_frames(legacy), [legacy]))  # fmt: skip
    done = root / "done"
    paths = write_shards(frames, done, shard_size=2)
    shutil.copy(paths[0], done / "shard-00007.npz")
    cases.append(Case(6, "shards, prior", "stray shard beside a complete set",
                      lambda: load_frames(done), [done]))  # fmt: skip
    changed = root / "changed"
    paths = write_shards(frames, changed, shard_size=2)
    paths[1].write_bytes(paths[1].read_bytes()[:-100])
    cases.append(Case(6, "shards, prior", "listed shard truncated",
                      lambda: load_frames(changed), [paths[1]]))  # fmt: skip
    return cases


def _camera_checkpoint_cases(root: Path, rng) -> list[Case]:
    cases: list[Case] = []
    good = dict(fx=285.71, fy=285.71, cx=160.0, cy=120.0, width=320, height=240)
    for change in (
        {"fx": 1e-30}, {"fy": 1e9}, {"cx": -1e9}, {"cy": 1e9}, {"width": 100000},
        {"height": 0}, {"fx": "abc"}, {"width": 2.5}, {"fx": float("nan")}, {"width": True},
    ):  # fmt: skip
        kw = good | change
        cases.append(Case(5, "cameras", f"Camera({change})", lambda kw=kw: Camera(**kw)))
        cases.append(Case(5, "cameras", f"from_dict({change})",
                          lambda kw=kw: Camera.from_dict(kw)))  # fmt: skip
    cases.append(Case(5, "cameras", "from_dict(list)", lambda: Camera.from_dict([1, 2])))

    class Evil:
        def __reduce__(self):
            return (os.system, ("true",))

    p = root / "evil.pt"
    with open(p, "wb") as fh:
        pickle.dump({"format": "rposelib-checkpoint-v1", "x": Evil()}, fh)
    cases.append(Case(5, "checkpoints", "pickled os.system", lambda: load_checkpoint(p), [p]))
    ok = save_checkpoint(root / "ok.pt", "lin", {}, torch.nn.Linear(2, 2).state_dict())
    for label, content in byte_cases(ok, root, rng, flips=(8,), repeats=REPEATS):
        q = write_variant(root / f"ck{len(cases)}.pt", content)
        cases.append(Case(2, "checkpoints", label, lambda q=q: load_checkpoint(q), [q],
                          lambda got: isinstance(got, dict)))  # fmt: skip
    q = root / "types.pt"
    torch.save(
        {
            "format": "rposelib-checkpoint-v1",
            "kind": 1,
            "model": [],
            "config": [],
            "state_dict": {"w": 1},
            "stats": None,
            "trained_on": None,
            "extra": None,
        },
        q,
    )
    cases.append(Case(5, "checkpoints", "top-level values of the wrong type",
                      lambda: load_checkpoint(q), [q]))  # fmt: skip
    return cases


@pytest.fixture(scope="module")
def table(tmp_path_factory) -> Table:
    root = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(SEED)
    cases = []
    for make in (_itop_cases, _panoptic_cases, _utd_cases, _file_cases, _shard_prior_cases,
                 _camera_checkpoint_cases):  # fmt: skip
        sub = root / make.__name__.strip("_")
        sub.mkdir()
        cases += make(sub, rng)
    t = Table([run_case(c) for c in cases])
    text = t.markdown()
    print("\n" + text)
    if os.environ.get("RPOSE_FUZZ_TABLE"):
        Path(os.environ["RPOSE_FUZZ_TABLE"]).write_text(text + "\n")
    return t


@pytest.mark.parametrize("cls", [1, 2, 3, 5, 6])
def test_every_case_is_a_clear_error_or_correct_data(table, cls):
    bad = [r for r in table.failures() if r.case.cls == cls]
    assert not bad, "\n".join(
        f"[{r.outcome}] {r.case.where}: {r.case.name}: {r.detail}" for r in bad[:20]
    )
    assert any(r.case.cls == cls for r in table.results)


def test_units_cases_are_refused(table):
    """Class 3: every wrong-units input is refused, none returns data."""
    units = [r for r in table.results if r.case.cls == 3]
    assert units and all(r.outcome == "clear" for r in units), [
        (r.case.name, r.outcome, r.detail) for r in units if r.outcome != "clear"
    ]

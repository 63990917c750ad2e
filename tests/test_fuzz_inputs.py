"""Fuzz the readers, checkpoints, the pipeline API and the CLI with malformed inputs (issue 19).

All seven classes of the issue: every case must end in a library error naming
the file (and the key or frame where it says so), or in correct data: no other
exception, no wrong data (values 1000x off), no huge allocation. CLI cases run
``rposelib.cli.main`` in-process: exit 2 for usage errors and 1 for library
errors, one error line, no traceback, within 2 s (else they count as late). The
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

from rposelib.benchmarks import lifting_guard
from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.checkpoints import FORMAT, load_checkpoint, save_checkpoint
from rposelib.config import DATA_DIR, REPO_ROOT
from rposelib.datasets.files import read_depth_file
from rposelib.datasets.itop import ITOPDataset
from rposelib.datasets.panoptic import PanopticKinectSequence
from rposelib.datasets.shards import ShardDataset, load_frames, write_shards
from rposelib.datasets.utd import UTDDataset
from rposelib.pipeline import FrameResult, Pipeline
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.models import build_model
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.pairs import LiftedSet, cached_lifted_set
from rposelib.pose3d.person_score import PersonScore
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import build_regressor, load_regressor, save_regressor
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
from tests.support.fuzz import (
    Case,
    Table,
    bit_flipped,
    byte_cases,
    cli_run,
    plausible,
    run_case,
    truncated,
    write_variant,
)

REPO = REPO_ROOT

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


# -- class 1 and 5: checkpoint configs, the pipeline API -------------------------------------
def _tiny_detector() -> Detector:
    m = build_model("mpm", num_stages=1, width=8, stem_channels=8, stage_depth=1, seed=0)
    return Detector(m)


def _detector_cases(root: Path, rng) -> list[Case]:
    det = _tiny_detector()
    good = det.config()
    sd = det.model.state_dict()
    frame = np.full((240, 320), 2.0, np.float32)
    cases: list[Case] = []

    def add(cls: int, label: str, cfg, state=sd) -> None:
        p = root / f"det{len(cases)}.pt"
        torch.save(
            {
                "format": FORMAT,
                "kind": "pose2d",
                "model": "mpm",
                "config": cfg,
                "state_dict": state,
                "stats": None,
                "trained_on": None,
                "extra": None,
            },
            p,
        )
        # loading must refuse it; what loads runs one frame (where a bomb would go off)
        cases.append(Case(cls, "detector checkpoints", label,
                          lambda p=p: Detector.from_checkpoint(p, backend="eager")(frame), [p],
                          lambda got: isinstance(got, list) and len(got) == 1))  # fmt: skip

    def model(**kw):
        return good | {"model": good["model"] | kw}

    add(5, "valid tiny detector", good)
    for v in (100, 1e6):
        add(1, f"input_scale {v}", good | {"input_scale": v})
    for v in (0, 1e-9, "x", float("nan"), True):
        add(5, f"input_scale {v!r}", good | {"input_scale": v})
    for key, v, cls in (("width", 10**7, 1), ("stem_channels", 10**6, 1), ("num_stages", 10**4, 1),
                        ("stage_depth", 10**5, 1), ("num_joints", 10**6, 1), ("width", -1, 5),
                        ("width", "abc", 5), ("width", 8.5, 5), ("num_stages", 0, 5),
                        ("num_limbs", True, 5), ("foo", 1, 5), ("arch", "bogus", 5),
                        ("arch", 7, 5)):  # fmt: skip
        add(cls, f"model {key}: {v!r}", model(**{key: v}))
    add(5, "model a list", good | {"model": [1, 2]})
    add(5, "model without arch", good | {"model": {k: v for k, v in good["model"].items()
                                                   if k != "arch"}})  # fmt: skip
    g = good["grouping"]
    for change in ({"foo": 1}, {"peak_threshold": "x"}, {"peak_threshold": 2.0},
                   {"nms_size": 10**6}, {"nms_size": 0}, {"paf_samples": 10**8},
                   {"min_parts": -1}, {"min_sample_fraction": float("nan")},
                   {"subpixel": "yes"}, {"min_person_score": None}):  # fmt: skip
        cls = 1 if any(isinstance(v, int) and v > 10**5 for v in change.values()) else 5
        add(cls, f"grouping {change}", good | {"grouping": g | change})
    add(5, "grouping a list", good | {"grouping": [1]})
    add(5, "flip_test 'yes'", good | {"flip_test": "yes"})
    other = build_model("mpm", num_stages=1, width=16, stem_channels=8, stage_depth=1).state_dict()
    add(5, "weights of another width", good, other)
    return cases


def _regressor_cases(root: Path, rng) -> list[Case]:
    m = build_regressor("rpose", width=8, num_blocks=1, seed=0)
    p0 = save_regressor(root / "ok.pt", m)
    ck = torch.load(p0, weights_only=True)
    cases: list[Case] = []

    def add(cls: int, label: str, cfg, state=None) -> None:
        p = root / f"reg{len(cases)}.pt"
        torch.save(ck | {"config": cfg, "state_dict": state or ck["state_dict"]}, p)
        cases.append(Case(cls, "regressor checkpoints", label, lambda p=p: load_regressor(p), [p],
                          lambda got: isinstance(got, torch.nn.Module)))  # fmt: skip

    good = ck["config"]
    add(5, "valid tiny regressor", good)
    for key, v, cls in (("width", 10**7, 1), ("num_blocks", 10**6, 1), ("num_joints", 10**7, 1),
                        ("width", "abc", 5), ("width", 0, 5), ("width", 2.5, 5),
                        ("num_joints", -1, 5), ("num_blocks", -1, 5), ("dropout", 2.0, 5),
                        ("dropout", "x", 5), ("variant", "bogus", 5), ("variant", "creg", 5),
                        ("zero_init", "no", 5), ("bogus", 1, 5), ("width", 16, 5)):  # fmt: skip
        add(cls, f"config {key}: {v!r}", good | {key: v})
    add(5, "config a list", [1, 2])
    state = dict(ck["state_dict"])
    state["in_std"] = torch.zeros_like(state["in_std"])
    add(5, "in_std all zero", good, state)
    state = dict(ck["state_dict"])
    state["out_mean"] = torch.full_like(state["out_mean"], float("nan"))
    add(5, "out_mean NaN", good, state)
    return cases


def _person_score_cases(root: Path, rng) -> list[Case]:
    src = DATA_DIR / "prior" / "person_score.json"
    doc = json.loads(src.read_text())
    cases: list[Case] = []

    def add(cls: int, label: str, text: str) -> None:
        p = write_variant(root / f"ps{len(cases)}.json", text.encode("latin-1"))
        cases.append(Case(cls, "person score", label, lambda p=p: PersonScore.load(p), [p],
                          lambda got: isinstance(got, PersonScore)))  # fmt: skip

    add(5, "valid", src.read_text())
    for key, v in (("weights", ["a"] * 8), ("weights", [1.0] * 7), ("weights", None),
                   ("bias", True), ("bias", "0.1"), ("threshold", 2.0), ("threshold", "0.5"),
                   ("std", [0.0] * 8), ("lengths", [-1.0] * 14), ("provenance", [[1, 2]]),
                   ("features", ["x"]), ("format", "other")):  # fmt: skip
        add(5, f"{key} = {v!r}", json.dumps(doc | {key: v}))
    add(5, "bias NaN", json.dumps(doc | {"bias": float("nan")}))
    add(2, "truncated", src.read_text()[:100])
    add(2, "a list", "[1, 2]")
    add(2, "nested 100000 deep", "[" * 100000 + "]" * 100000)
    add(2, "a huge integer", '{"bias": ' + "1" * 5000 + "}")
    add(1, "3 MB of padding", json.dumps(doc | {"provenance": {"pad": "x" * 3_000_000}}))
    return cases


def _pipeline_cases(root: Path, rng) -> list[Case]:
    f0 = simple_frames(1, ITOP_XTION, seed=6)[0].depth
    state: dict[str, Pipeline] = {}

    def pipe() -> Pipeline:
        if "p" not in state:
            state["p"] = Pipeline.from_pretrained(backend="eager")
        return state["p"]

    def ok(got) -> bool:
        return isinstance(got, list) and all(isinstance(r, FrameResult) for r in got)

    def run(frames):
        return lambda: pipe().run(frames, ITOP_XTION)

    mm = np.rint(f0 * 1000).astype(np.uint16)
    cases = [
        Case(5, "pipeline", "run([float32, float32])", run([f0, f0]), check=ok),
        Case(3, "pipeline", "run([float64 m, uint16 mm])", run([f0.astype(np.float64), mm]),
             words=["frame 1", "uint16"]),
        Case(3, "pipeline", "run([uint16 mm, float32 m])", run([mm, f0]), words=["frame 0"]),
        Case(3, "pipeline", "run([float32 m, float32 mm])", run([f0, f0 * 1000])),
        Case(3, "pipeline", "run(uint16 mm batch)", run(np.stack([mm, mm]))),
        Case(5, "pipeline", "run([float32, float64])", run([f0, f0.astype(np.float64)]),
             words=["frame 1"]),
        Case(5, "pipeline", "run([(240, 320), (120, 160)])", run([f0, f0[:120, :160]]),
             words=["frame 1"]),
        Case(5, "pipeline", "run(NaN frame)", run([np.where(f0 > 0, np.nan, 0).astype("f4")])),
        Case(5, "pipeline", "run(object array)", run(np.array([[None] * 320] * 240))),
        Case(5, "pipeline", "run(strings)", run([np.full((240, 320), "a")])),
    ]  # fmt: skip
    for label, kw, words in (
        ("device 'cuda' on a CPU build", {"device": "cuda"}, ["'cuda'"]),
        ("device 'banana'", {"device": "banana"}, ["'banana'"]),
        ("device 'cuda:7'", {"device": "cuda:7"}, ["'cuda:7'"]),
        ("lift_options {'bogus': 1}", {"lift_options": {"bogus": 1}}, ["bogus"]),
        ("lift_options {'window': True}", {"lift_options": {"window": True}}, ["window"]),
        ("lift_options window 10**9", {"lift_options": {"window": 10**9, "max_window": 10**9}},
         ["window"]),
        ("int8 'maybe'", {"int8": "maybe"}, []),
        ("variant 'bogus'", {"variant": "bogus"}, ["bogus"]),
        ("setting 'bogus'", {"setting": "bogus"}, ["bogus"]),
        ("backend 'bogus'", {"backend": "bogus"}, ["bogus"]),
        ("detector missing", {"detector": root / "missing.pt"}, ["missing.pt"]),
    ):  # fmt: skip
        if "device" in kw and torch.cuda.is_available():
            continue
        cases.append(Case(5, "pipeline", f"from_pretrained({label})",
                          lambda kw=kw: Pipeline.from_pretrained(**({"backend": "eager"} | kw)),
                          words=words, check=lambda got: False))  # fmt: skip
    for label, opts, words in (
        ("{'bogus': 1}", {"bogus": 1}, ["bogus"]),
        ("{'max_gap': -1}", {"max_gap": -1}, ["max_gap"]),
        ("{'window_metres': 'x'}", {"window_metres": "x"}, ["window_metres"]),
        ("{'max_window': 2}", {"max_window": 2}, ["max_window"]),
        ("[]", [], []),
    ):
        cases.append(Case(5, "pipeline", f"LiftOptions.coerce({label})",
                          lambda o=opts: LiftOptions.coerce(o), words=words,
                          check=lambda got: False))  # fmt: skip
    return cases


# -- class 6: the pair cache -------------------------------------------------------------------
def _pair_cache_cases(root: Path, rng) -> list[Case]:
    n, j = 3, 15
    ls = LiftedSet(
        lifted=np.ones((n, j, 3), np.float32), conf=np.ones((n, j), np.float32),
        detected=np.ones((n, j), bool), recovered=np.zeros((n, j), bool),
        frame=np.arange(n), match=np.arange(n), gt=np.ones((n, j, 3), np.float32),
        gt_valid=np.ones((n, j), bool), gt_frame=np.arange(n), n_frames=n, info={},
    )  # fmt: skip
    cases: list[Case] = []
    for label, cut in (("truncated to 0.5", 0.5), ("truncated to 0.999", 0.999),
                       ("empty", 0.0), ("bit flips", None)):  # fmt: skip
        cache = root / f"pairs{len(cases)}"
        _, path = cached_lifted_set(cache, {"k": 1}, lambda: ls)
        data = path.read_bytes()
        path.write_bytes(truncated(data, cut) if cut is not None else
                         bit_flipped(data, rng, 64, lo=len(data) // 3))  # fmt: skip
        stale = cache / ".pairs-old.tmp.npz"
        stale.write_bytes(b"half")
        os.utime(stale, (1, 1))

        def again(cache=cache, stale=stale):
            got, p = cached_lifted_set(cache, {"k": 1}, lambda: ls)
            return {"rebuilt": len(LiftedSet.load(p)) == n and len(got) == n,
                    "stale removed": not stale.exists()}  # fmt: skip

        cases.append(Case(6, "pair cache", f"cache file {label}", again,
                          check=lambda got: all(got.values())))  # fmt: skip
    return cases


# -- class 7: no pickle on the read path -------------------------------------------------------
def _pickle_cases(root: Path, rng) -> list[Case]:
    marker = root / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    cases: list[Case] = []
    p = root / "guard-kp.npz"
    p.write_bytes(pickle.dumps({"train": Evil()}))
    cases.append(Case(7, "benchmarks", "lifting_guard cache holding a pickle",
                      lambda: (lifting_guard.load_detections(p), marker.exists()),
                      check=lambda got: list(got) == [None, False]))  # fmt: skip
    kps = {"train": [[np.zeros((0, 15, 3), np.float32), np.ones((2, 15, 3), np.float32)]],
           "test": [[np.ones((1, 15, 3), np.float32)]]}  # fmt: skip
    q = lifting_guard.save_detections(root / "kp.npz", kps)

    def roundtrip():
        got = lifting_guard.load_detections(q)
        return all(np.array_equal(a, b) for s in kps for c, d in zip(kps[s], got[s], strict=True)
                   for a, b in zip(c, d, strict=True))  # fmt: skip

    cases.append(Case(7, "benchmarks", "lifting_guard cache round trip", roundtrip,
                      check=lambda got: got is True))  # fmt: skip
    q2 = write_variant(root / "kp_trunc.npz", truncated(q.read_bytes(), 0.5))
    cases.append(
        Case(
            7,
            "benchmarks",
            "lifting_guard cache truncated",
            lambda: lifting_guard.load_detections(q2),
            check=lambda got: got is None,
        )
    )

    def pickle_readers():
        found = []
        for f in sorted((REPO / "rposelib").rglob("*.py")) + sorted(
            (REPO / "benchmarks").rglob("*.py")
        ):
            text = f.read_text()
            if "pickle.load" in text and f.name != "checkpoints.py":
                found.append(str(f.relative_to(REPO)))
        return found

    cases.append(Case(7, "benchmarks", "no pickle.load(s) outside checkpoints.py",
                      pickle_readers, check=lambda got: got == []))  # fmt: skip
    return cases


# -- class 4: the CLI --------------------------------------------------------------------------
def _cli_cases(root: Path, rng) -> list[Case]:
    afile = root / "a_file"
    afile.write_text("x")
    missing = root / "missing"
    d = root / "dir"
    d.mkdir()
    depth = write_depth_npy(root / "ok.npy", simple_frames(1, ITOP_XTION, seed=7)[0].depth)
    bad_npy = write_variant(root / "bad.npy", truncated(depth.read_bytes(), 0.5))
    empty_npy = write_variant(root / "empty.npy", b"")
    det = _tiny_detector()
    bomb = save_checkpoint(root / "bomb.pt", "mpm", det.config() | {"input_scale": 100},
                           det.model.state_dict(), kind="pose2d")  # fmt: skip
    bad_group = save_checkpoint(root / "group.pt", "mpm",
                                det.config() | {"grouping": {"foo": 1}},
                                det.model.state_dict(), kind="pose2d")  # fmt: skip
    reg = build_regressor("rpose", width=8, num_blocks=1, seed=0)
    regs = root / "regs"
    save_checkpoint(regs / "compact-rpose.pt", "rpose", reg.config.to_dict() | {"width": 10**7},
                    reg.state_dict(), kind="regressor")  # fmt: skip
    ro = root / "read_only"
    ro.mkdir()
    ro.chmod(0o555)
    out = str(root / "o")
    p2d, gen = str(root / "m.pt"), str(root / "g")
    stopped = root / "other_set"  # a shard set of other arguments: --resume refuses it
    write_shards(simple_frames(1, ITOP_XTION, seed=7), stopped, 1, {"command": "other"})
    usage: list[list[str]] = [
        ["bogus"],
        ["bench", "no_such_bench"],
        ["inspect", str(missing)],
        ["inspect", str(depth), "--max-frames", "0"],
        ["inspect", str(depth), "--max-frames", "-1"],
        ["inspect", str(depth), "--nodes", "a,b"],
        ["inspect", str(depth), "--units", "km"],
        ["inspect", str(depth), "--camera", "bogus"],
        ["evaluate", "--max-frames", "0"],
        ["evaluate", "--max-frames", "-1"],
        ["evaluate", "--n-test", "0"],
        ["evaluate", "--itop", str(missing)],
        ["evaluate", "--checkpoints", str(afile)],
        ["evaluate", "--markdown", str(d)],
        ["evaluate", "--seed", "-1"],
        ["evaluate", "--cache", str(afile)],
        ["evaluate", "--detector", str(missing)],
        ["evaluate", "--setting", ""],
        ["evaluate", "--preset", "bogus"],
        ["prior", "--frames", "0"],
        ["prior", "--frames", "abc"],
        ["prior", "--preset", "bogus"],
        ["prior", "--out", ""],
        ["prior", "--out", str(d)],
        ["prior", "--out", str(afile / "x.npz")],
        ["prior", "--seed", str(2**40)],
        ["publish2d", str(missing), str(root / "p.pt")],
        ["publish2d", str(bomb), str(d)],
        ["publish2d", str(bomb), str(root / "p.pt"), "--tune-frames", "-1"],
        ["publish2d", str(bomb), str(root / "p.pt"), "--presets", "bogus"],
        ["person-score", "--recall", "0"],
        ["person-score", "--recall", "1.5"],
        ["person-score", "--recall", "nan"],
        ["person-score", "--detector", str(missing)],
        ["person-score", "--out", str(d)],
        ["ship-regressors", "--src", str(missing)],
        ["ship-regressors", "--dst", str(afile)],
        ["ship-regressors", "--setting", "a/b"],
        ["reproduce", "--device", "banana"],
        ["reproduce", "--device", "cuda:7"],
        ["reproduce", "--frames", "0", "1", "1"],
        ["reproduce", "--frames", "1", "1"],
        ["reproduce", "--train2d-minutes", "-1"],
        ["reproduce", "--max-real-frames", "0"],
        ["reproduce", "--out", str(afile)],
        ["reproduce", "--out", "/proc/rpose-out"],
        ["reproduce", "--itop", str(missing)],
        ["reproduce", "--panoptic", f"{d},{d},{d}"],
        ["reproduce", "--real", str(afile)],
        ["reproduce", "--settings", "bogus"],
        ["reproduce", "--detector", str(d)],
        ["notebooks", "--only", "99"],
        ["notebooks", "--out", str(afile)],
        ["run", str(missing), "--out", out],
        ["run", str(root / "nomatch*.npy"), "--out", out],
        ["run", str(depth), "--out", str(afile)],
        ["run", str(depth), "--out", ""],
        ["run", str(depth)],
        ["run", str(depth), "--out", out, "--fps", "0"],
        ["run", str(depth), "--out", out, "--frames", "0"],
        ["run", str(depth), "--out", out, "--frames", "-1"],
        ["run", str(depth), "--out", out, "--batch-size", "0"],
        ["run", str(depth), "--out", out, "--beta", "-1"],
        ["run", str(depth), "--out", out, "--min-cutoff", "0"],
        ["run", str(depth), "--out", out, "--max-misses", "-1"],
        ["run", str(depth), "--out", out, "--min-hits", "0"],
        ["run", str(depth), "--out", out, "--html-frames", "0"],
        ["run", str(depth), "--out", out, "--node", "0"],
        ["run", str(depth), "--out", out, "--camera", "bogus"],
        ["run", str(depth), "--out", out, "--camera", "1e-30,1,160,120,320,240"],
        ["run", str(depth), "--out", out, "--variant", "bogus"],
        ["run", str(depth), "--out", out, "--backend", "bogus"],
        ["run", str(depth), "--out", out, "--detector", str(missing)],
        ["run", str(depth), "--out", out, "--units", "km"],
        ["export", "--onnx", str(d)],
        ["export", "--onnx", str(root / "x.onnx"), "--detector", str(missing)],
        ["export"],
        # train2d: every value checked before a frame is made
        ["train2d", "--synth", "itop:2"],  # --out is required
        ["train2d", "--synth", "itop:2", "--out", ""],
        ["train2d", "--synth", "itop:2", "--out", str(d)],
        ["train2d", "--synth", "itop:2", "--out", str(afile / "m.pt")],
        ["train2d", "--synth", "itop:2", "--out", str(missing / "deep" / "m.pt"), "--cache",
         str(d)],
        ["train2d", "--synth", "bogus:2", "--out", p2d],
        ["train2d", "--synth", "itop:0", "--out", p2d],
        ["train2d", "--synth", "itop", "--out", p2d],
        ["train2d", "--val-synth", "itop:-1", "--synth", "itop:2", "--out", p2d],
        ["train2d", "--data", str(missing), "--out", p2d],
        ["train2d", "--data", "itop_train#frames=0", "--out", p2d],
        ["train2d", "--val", "itop_test#bogus=1", "--synth", "itop:2", "--out", p2d],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--arch", "bogus"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--epochs", "0"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--batch-size", "0"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--batch-size", str(10**7)],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--lr", "-1"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--lr", "nan"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--init", str(missing)],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--init", str(d)],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--seed", "-1"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--threads", "0"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--device", "banana"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--device", "cuda:7"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--max-minutes", "-1"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--steps-per-epoch", "0"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--input-scale", "100"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--input-scale", "0"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--canvas", "100000x100000"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--canvas", "4x4"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--label", "bogus"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--pos-weight", "-3"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--stop-after", "0"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--ema", "1"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--ema", "-0.5"],
        ["train2d", "--synth", "itop:2", "--out", p2d, "--cache", str(d)],
        # train3d: the same, before 90 s of pairs are made
        ["train3d", "--variant", "bogus"],
        ["train3d", "--variant", "rpose", "bogus"],
        ["train3d", "--n-train", "0"],
        ["train3d", "--n-train", "-5"],
        ["train3d", "--n-val", "0"],
        ["train3d", "--n-test", "0"],
        ["train3d", "--width", "0"],
        ["train3d", "--width", str(10**7)],
        ["train3d", "--blocks", "-1"],
        ["train3d", "--epochs", "0"],
        ["train3d", "--lr", "-1"],
        ["train3d", "--lr", "inf"],
        ["train3d", "--lr-halve-every", "0"],
        ["train3d", "--batch-size", "1"],
        ["train3d", "--dropout", "1"],
        ["train3d", "--dropout", "-0.1"],
        ["train3d", "--loss-beta", "-1"],
        ["train3d", "--max-gap", "0"],
        ["train3d", "--max-gap", "inf"],
        ["train3d", "--max-gap", "abc"],
        ["train3d", "--out", ""],
        ["train3d", "--out", str(afile)],
        ["train3d", "--out", str(afile / "sub")],
        ["train3d", "--init", str(missing), "--data", "itop_test"],
        ["train3d", "--init", str(afile), "--data", "itop_test"],
        ["train3d", "--init", "data/regressor", "--data", str(missing)],
        ["train3d", "--init", "data/regressor", "--data", "itop_test#frames=x"],
        ["train3d", "--init", "data/regressor", "--data", "itop_test", "--val", ""],
        ["train3d", "--setting", "bogus"],
        ["train3d", "--device", "banana"],
        ["train3d", "--threads", "-1"],
        ["train3d", "--keypoints", "bogus"],
        ["train3d", "--detector", str(missing)],
        ["train3d", "--preset", "bogus"],
        ["train3d", "--seed", "-1"],
        ["train3d", "--cache", str(afile)],
        # generate
        ["generate", "--preset", "itop", "--frames", "2"],  # --out is required
        ["generate", "--preset", "bogus", "--frames", "2", "--out", gen],
        ["generate", "--preset", "itop", "--frames", "0", "--out", gen],
        ["generate", "--preset", "itop", "--frames", "-1", "--out", gen],
        ["generate", "--preset", "itop", "--frames", "abc", "--out", gen],
        ["generate", "--preset", "itop", "--frames", "2", "--out", ""],
        ["generate", "--preset", "itop", "--frames", "2", "--out", str(afile)],
        ["generate", "--preset", "itop", "--frames", "2", "--out", str(afile / "g")],
        ["generate", "--preset", "itop", "--frames", "2", "--out", gen, "--seed", "-1"],
        ["generate", "--preset", "itop", "--frames", "2", "--out", gen, "--shard-size", "0"],
        ["generate", "--preset", "itop", "--frames", "2", "--out", gen, "--workers", "-1"],
        ["generate", "--preset", "itop", "--frames", "2", "--out", gen, "--compression", "10"],
        ["generate", "--preset", "itop", "--frames", "2", "--out", gen, "--compression", "-1"],
        ["generate", "--preset", "itop", "--frames", "2", "--out", gen, "--sequence", "--fps",
         "nan"],
        ["generate", "--preset", "itop", "--frames", "2", "--out", gen, "--resume",
         "--overwrite"],
    ]  # fmt: skip
    if os.geteuid() != 0:  # root writes anywhere: the permission check cannot be seen
        usage += [["prior", "--out", str(ro / "x.npz")], ["reproduce", "--out", str(ro / "b")]]
        usage += [
            ["train2d", "--synth", "itop:2", "--out", str(ro / "m.pt")],
            ["train3d", "--out", str(ro / "r")],
            ["generate", "--preset", "itop", "--frames", "2", "--out", str(ro / "g")],
        ]
    library: list[list[str]] = [
        ["inspect", str(bad_npy)],
        ["inspect", str(empty_npy)],
        ["export", "--onnx", str(root / "x.onnx"), "--detector", str(bomb)],
        ["export", "--onnx", str(root / "y.onnx"), "--detector", str(bad_group)],
        ["publish2d", str(bomb), str(root / "p.pt")],
        ["run", str(depth), "--out", str(root / "r1"), "--detector", str(bomb), "--quiet"],
        ["run", str(depth), "--out", str(root / "r2"), "--quiet", "--regressor",
         str(regs / "compact-rpose.pt")],
        # library errors that need more than the arguments, still before any work
        ["train2d", "--out", p2d],  # no --data nor --synth
        ["train3d", "--data", "itop_test"],  # --data without --init
        ["generate", "--preset", "itop_v2", "--frames", "2", "--sequence", "--out", gen],
        ["generate", "--preset", "itop", "--frames", "2", "--fps", "10", "--out", gen],
        ["generate", "--preset", "itop", "--frames", "2", "--out", str(stopped), "--resume"],
    ]  # fmt: skip
    cases = [Case(4, f"CLI {a[0]}", " ".join(a[1:])[:120] or "(nothing)", cli_run(a, 2))
             for a in usage]  # fmt: skip
    cases += [Case(4, f"CLI {a[0]}", " ".join(a[1:])[:120], cli_run(a, 1)) for a in library]
    return cases


@pytest.fixture(scope="module")
def table(tmp_path_factory) -> Table:
    root = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(SEED)
    cases = []
    for make in (_itop_cases, _panoptic_cases, _utd_cases, _file_cases, _shard_prior_cases,
                 _camera_checkpoint_cases, _detector_cases, _regressor_cases, _person_score_cases,
                 _pipeline_cases, _pair_cache_cases, _pickle_cases, _cli_cases):  # fmt: skip
        sub = root / make.__name__.strip("_")
        sub.mkdir()
        cases += make(sub, rng)
    t = Table([run_case(c) for c in cases])
    text = t.markdown()
    print("\n" + text)
    if os.environ.get("RPOSE_FUZZ_TABLE"):
        Path(os.environ["RPOSE_FUZZ_TABLE"]).write_text(text + "\n")
    return t


@pytest.mark.parametrize("cls", [1, 2, 3, 4, 5, 6, 7])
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


def test_cli_usage_errors_are_quick(table):
    """Class 4: every usage error exits 2 within 2 s, before any work."""
    cli = [r for r in table.results if r.case.cls == 4]
    assert len(cli) >= 170 and all(r.outcome == "clear" for r in cli), [
        (r.case.name, r.outcome, r.detail) for r in cli if r.outcome != "clear"
    ]

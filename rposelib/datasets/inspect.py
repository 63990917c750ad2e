"""Summarise any dataset the readers understand (what ``rpose inspect PATH`` prints).

Layouts recognised (first match wins):

* an ITOP file ``ITOP_<view>_<split>_depth_map.h5`` or ``..._labels.h5`` (its
  pair is looked up beside it), or a folder holding such pairs;
* a CMU Panoptic sequence folder (it has ``kinect_shared_depth/``), or a single
  ``depthdata.dat``;
* a UTD-MHAD file ``aA_sS_tT_depth.mat`` or ``aA_sS_tT_skeleton.mat`` (its
  partner is looked up beside it or in the sibling ``Depth/``/``Skeleton/``
  folder), or a folder holding such files (itself or one level down, e.g. the
  release's ``Depth/`` and ``Skeleton/``); files without their partner are
  skipped and listed;
* a single depth file ``.npy`` / ``.mat`` / ``.png``;
* a RealSense recording ``.db3`` (rosbag2/SQLite) or ``.bag`` (ROS 1), played
  through :mod:`rposelib.datasets.realsense` (needs the ``realsense`` extra):
  every frame is read, depth statistics come from at most ``--max-frames``
  of them;
* any other folder (or an ``.npz`` file): synthetic shards, read with
  :func:`rposelib.datasets.shards.load_frames`.

The summary gives frames, people, valid (and visible) joints, the depth range
of the frames looked at, the camera, and everything the reader skipped and why.
Depth statistics (and, for Panoptic, people) come from at most ``--max-frames``
evenly spaced frames, so inspecting the 40k-frame ITOP train split is quick.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, get_camera
from rposelib.datasets.files import DEPTH_SUFFIXES, read_depth_file
from rposelib.datasets.itop import ITOP_SPLITS, ITOP_VIEWS, ITOPDataset, itop_paths
from rposelib.datasets.panoptic import PanopticKinectSequence, open_depthdata, read_depth_frame
from rposelib.datasets.realsense import RECORDING_SUFFIXES, RealSenseRecording, is_recording_path
from rposelib.datasets.shards import load_frames
from rposelib.datasets.utd import UTDDataset, is_utd_path, parse_utd_name
from rposelib.errors import DataFormatError
from rposelib.skeleton import NUM_JOINTS

__all__ = ["inspect_path", "format_summary"]


# -- summaries ---------------------------------------------------------------------------
def _sample(n: int, k: int) -> np.ndarray:
    if n <= 0:
        return np.zeros(0, np.int64)
    return np.unique(np.linspace(0, n - 1, num=min(n, max(k, 1))).round().astype(np.int64))


def _depth_stats(depths: list[np.ndarray]) -> dict[str, Any]:
    if not depths:
        return {"frames_read": 0}
    mins, maxs, holes, total = [], [], 0, 0
    for d in depths:
        nz = d[d > 0]
        holes += int(d.size - nz.size)
        total += int(d.size)
        if nz.size:
            mins.append(float(nz.min()))
            maxs.append(float(nz.max()))
    return {
        "frames_read": len(depths),
        "min_m": min(mins) if mins else float("nan"),
        "max_m": max(maxs) if maxs else float("nan"),
        "holes_pct": 100.0 * holes / max(total, 1),
    }


def _people_stats(valid: list[np.ndarray], visible: list[np.ndarray]) -> dict[str, Any]:
    counts = np.asarray([v.shape[0] for v in valid], dtype=np.int64)
    n_people = int(counts.sum())
    v = int(sum(int(a.sum()) for a in valid))
    s = int(sum(int(a.sum()) for a in visible))
    return {
        "people": n_people,
        "people_per_frame": (
            (int(counts.min()), float(counts.mean()), int(counts.max())) if counts.size else None
        ),
        "valid_joints": v,
        "visible_joints": s,
        "joint_slots": n_people * NUM_JOINTS,
    }


def _frames_summary(frames: list, layout: str, source: str, total: int | None = None) -> dict:
    out = {
        "layout": layout,
        "source": source,
        "frames": total if total is not None else len(frames),
        "depth": _depth_stats([f.depth for f in frames]),
        "camera": frames[0].camera.to_dict() if frames else None,
    }
    out.update(_people_stats([f.valid() for f in frames], [f.visible() for f in frames]))
    out["people_from_frames_read"] = total is not None and total != len(frames)
    return out


def _itop_pairs(path: Path) -> list[tuple[Path, Path]]:

    if path.is_file():
        stem = path.name
        for suffix in ("_depth_map.h5", "_labels.h5"):
            if stem.endswith(suffix):
                base = stem[: -len(suffix)]
                d = path.with_name(base + "_depth_map.h5")
                l = path.with_name(base + "_labels.h5")
                if not (d.is_file() and l.is_file()):
                    raise DataFormatError(
                        f"{path}: ITOP needs both {d.name} and {l.name} in {path.parent}"
                    )
                return [(d, l)]
        return []
    pairs = []
    for view in ITOP_VIEWS:
        for split in ITOP_SPLITS:
            d, l = itop_paths(path, split, view)
            if d.is_file() and l.is_file():
                pairs.append((d, l))
    return pairs


def _inspect_itop(d: Path, l: Path, max_frames: int) -> dict:

    ds = ITOPDataset(d, l)
    depths = [ds[int(i)].depth for i in _sample(len(ds), max_frames)]
    out = {
        "layout": f"ITOP ({ds.view}/{ds.split})",
        "source": f"{d} + {l.name}",
        "frames": len(ds),
        "depth": _depth_stats(depths),
        "camera": ds.camera.to_dict(),
        "report": ds.report,
    }
    valid = ds.valid()
    out.update(_people_stats([valid[i : i + 1] for i in range(len(ds))], [ds.visible()]))
    out["reprojection_error_px"] = ds.reprojection_error_px
    out["dropped_invalid"] = ds.num_dropped_invalid
    return out


def _inspect_panoptic(path: Path, nodes, max_frames: int) -> dict:

    if nodes is None:
        ksd = path / "kinect_shared_depth"
        nodes = sorted(
            int(p.name[len("KINECTNODE") :])
            for p in ksd.glob("KINECTNODE*")
            if p.name[len("KINECTNODE") :].isdigit() and (p / "depthdata.dat").is_file()
        )
        if not nodes:
            raise DataFormatError(f"{ksd}: no KINECTNODE<k>/depthdata.dat found")
    seq = PanopticKinectSequence(path, nodes=nodes)
    frames = [seq[int(i)] for i in _sample(len(seq), max_frames)]
    out = _frames_summary(
        frames, f"CMU Panoptic Kinect (nodes {list(seq.nodes)})", str(path), len(seq)
    )
    out["report"] = seq.report
    return out


def _inspect_dat(path: Path, max_frames: int) -> dict:

    mm = open_depthdata(path)
    depths = [read_depth_frame(mm, int(i)) for i in _sample(mm.shape[0], max_frames)]
    out = {
        "layout": "CMU Panoptic depthdata.dat (no labels)",
        "source": str(path),
        "frames": int(mm.shape[0]),
        "depth": _depth_stats(depths),
        "camera": PANOPTIC_KINECT2.to_dict(),
    }
    out.update(_people_stats([], []))
    return out


def _inspect_utd(ds: UTDDataset, source: str, max_frames: int) -> dict:

    frames = [ds[int(i)] for i in _sample(len(ds), max_frames)]
    keys = ds.sequence_keys()
    out = _frames_summary(frames, "UTD-MHAD (Kinect v1)", source, len(ds))
    out["sequences"] = {
        "count": len(keys),
        "actions": sorted({k[0] for k in keys}),
        "subjects": sorted({k[1] for k in keys}),
        "trials": sorted({k[2] for k in keys}),
    }
    out["report"] = ds.report
    return out


def _utd_camera(camera: str | None):
    return ITOP_XTION if camera is None else get_camera(camera)


def inspect_path(
    path: str | Path,
    camera: str | None = None,
    units: str = "auto",
    nodes: tuple[int, ...] | None = None,
    max_frames: int = 50,
) -> dict[str, Any]:
    """Summary dict of the dataset at ``path`` (see the module docstring for layouts)."""

    p = Path(path)
    if not p.exists():
        raise DataFormatError(f"{p}: no such file or folder")
    if p.is_file():
        if parse_utd_name(p) is not None:
            ds = UTDDataset.from_file(p, camera=_utd_camera(camera))
            src = f"{ds.depth_paths[0]} + {ds.skeleton_paths[0].name}"
            return _inspect_utd(ds, src, max_frames)
        if p.suffix == ".h5":
            pairs = _itop_pairs(p)
            if not pairs:
                raise DataFormatError(
                    f"{p}: an .h5 file that is not ITOP_<view>_<split>_{{depth_map,labels}}.h5"
                )
            return _inspect_itop(*pairs[0], max_frames)
        if p.suffix == ".dat":
            return _inspect_dat(p, max_frames)
        if p.suffix == ".npz":
            return _inspect_shards(p, max_frames)
        if is_recording_path(p):
            return _inspect_recording(p, max_frames)
        if p.suffix.lower() in DEPTH_SUFFIXES:
            f = read_depth_file(p, units=units, camera=camera)
            out = _frames_summary(
                [f], f"single depth file, {f.meta['units']} ({f.meta['units_decision']})", str(p)
            )
            out["report"] = f.meta["report"]
            return out
        raise DataFormatError(
            f"{p}: unknown file type; expected ITOP .h5, depthdata.dat, one of {DEPTH_SUFFIXES} "
            f"or a RealSense recording {RECORDING_SUFFIXES}"
        )
    if (p / "kinect_shared_depth").is_dir():
        return _inspect_panoptic(p, nodes, max_frames)
    pairs = _itop_pairs(p)
    if pairs:
        parts = [_inspect_itop(d, l, max_frames) for d, l in pairs]
        return parts[0] if len(parts) == 1 else {"layout": "ITOP folder", "parts": parts}
    if is_utd_path(p):
        ds = UTDDataset.from_folder(p, strict=False, camera=_utd_camera(camera))
        return _inspect_utd(ds, str(p), max_frames)
    return _inspect_shards(p, max_frames)


def _inspect_recording(p: Path, max_frames: int) -> dict:
    """Play a RealSense recording through, keeping at most ``max_frames`` evenly spread depths."""
    rec = RealSenseRecording(p)
    keep = max(int(max_frames), 1)
    wanted = set(_sample(rec.frame_count, keep).tolist()) if rec.frame_count else None
    kept: list[tuple[int, np.ndarray]] = []
    stride, n, first_ms, last_ms = 1, 0, None, None
    for f in rec:
        i = f.meta["index"]
        first_ms = f.meta["timestamp_ms"] if first_ms is None else first_ms
        last_ms = f.meta["timestamp_ms"]
        n += 1
        if wanted is not None:
            if i in wanted:
                kept.append((i, f.depth))
        elif i % stride == 0:
            kept.append((i, f.depth))
            if len(kept) > 2 * keep:  # count unknown (.bag): thin out, doubling the stride
                stride *= 2
                kept = [(j, d) for j, d in kept if j % stride == 0]
    depths = [d for _, d in kept]
    if wanted is None and len(depths) > keep:
        depths = [depths[int(i)] for i in _sample(len(depths), keep)]
    out = {
        "layout": f"RealSense recording, {rec.format}",
        "source": str(p),
        "frames": n,
        "depth": _depth_stats(depths),
        "camera": rec.camera.to_dict(),
        "report": rec.report,
        "recording": {
            "fps": rec.fps,
            "depth_scale": rec.depth_scale,
            "streams": rec.streams,
            "distortion": rec.distortion,
            "timestamps_ms": (first_ms, last_ms),
        },
    }
    out.update(_people_stats([], []))
    return out


def _inspect_shards(p: Path, max_frames: int) -> dict:
    frames = list(load_frames(p))
    if not frames:
        raise DataFormatError(f"{p}: empty shard folder (no frames)")
    out = _frames_summary(frames, "synthetic shards", str(p))
    out["depth"] = _depth_stats([frames[int(i)].depth for i in _sample(len(frames), max_frames)])
    return out


def format_summary(s: dict[str, Any]) -> str:
    """The summary as the lines ``rpose inspect`` prints."""
    if "parts" in s:
        return "\n\n".join(format_summary(part) for part in s["parts"])
    lines = [f"layout:        {s['layout']}", f"source:        {s['source']}"]
    lines.append(f"frames:        {s['frames']}")
    if "sequences" in s:
        q = s["sequences"]
        lines.append(
            f"sequences:     {q['count']} (actions {_ranges(q['actions'])}, subjects "
            f"{_ranges(q['subjects'])}, trials {_ranges(q['trials'])}); skeleton frame t "
            "paired with depth frame t + 1"
        )
    ppf = s.get("people_per_frame")
    note = " (in the frames read)" if s.get("people_from_frames_read") else ""
    if ppf:
        lines.append(
            f"people:        {s['people']}{note}; per frame min {ppf[0]} / mean {ppf[1]:.2f} "
            f"/ max {ppf[2]}"
        )
    else:
        lines.append("people:        0 (no labels)")
    slots = s.get("joint_slots", 0)
    if slots:
        pct = 100.0 * s["valid_joints"] / slots
        lines.append(f"valid joints:  {s['valid_joints']} of {slots} ({pct:.1f}%)")
        lines.append(
            f"visible:       {s['visible_joints']} of {slots} "
            f"({100.0 * s['visible_joints'] / slots:.1f}%)"
        )
    d = s["depth"]
    if d.get("frames_read"):
        lines.append(
            f"depth range:   {d['min_m']:.3f} .. {d['max_m']:.3f} m over {d['frames_read']} "
            f"frame(s); {d['holes_pct']:.1f}% pixels without reading"
        )
    c = s.get("camera")
    if c:
        lines.append(
            f"camera:        {c['name']} {c['width']}x{c['height']} fx={c['fx']:.2f} "
            f"fy={c['fy']:.2f} cx={c['cx']:.2f} cy={c['cy']:.2f}"
        )
    if "recording" in s:
        r = s["recording"]
        scale = f"{r['depth_scale']:.6g} m" if r["depth_scale"] else "unknown"
        t0, t1 = r["timestamps_ms"]
        span = f"{(t1 - t0) / 1000.0:.3f} s of timestamps" if t0 is not None else "no frames"
        lines.append(
            f"recording:     {r['fps']:g} fps nominal, {span}, depth units {scale}; "
            f"streams {', '.join(r['streams'])}"
        )
        if any(r["distortion"]["coeffs"]):
            lines.append(
                f"distortion:    {r['distortion']['model']} {r['distortion']['coeffs']} "
                "(ignored by the pinhole camera)"
            )
    if "reprojection_error_px" in s:
        r = s["reprojection_error_px"]
        lines.append(
            f"reprojection:  max {r['max']:.3f} px, mean {r['mean']:.3f} px vs image_coordinates"
        )
    rep = s.get("report") or {}
    skipped = rep.get("skipped") or {}
    if skipped:
        lines.append("skipped:")
        lines.extend(f"  {n:>8d}  {reason}" for reason, n in sorted(skipped.items()))
    else:
        lines.append("skipped:       nothing")
    return "\n".join(lines)


def _ranges(values: list[int]) -> str:
    """``[1, 2, 3, 5]`` -> ``"1-3, 5"``."""
    runs: list[list[int]] = []
    for v in values:
        if runs and runs[-1][1] == v - 1:
            runs[-1][1] = v
        else:
            runs.append([v, v])
    out = [f"{a}" if a == b else f"{a}-{b}" for a, b in runs]
    return ", ".join(out) if out else "none"

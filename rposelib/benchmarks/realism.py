"""Realism of the synthetic depth world against real sensor frames (issue 15).

For every synthetic preset of :data:`rposelib.synth.PRESETS` (``N`` frames
each, ground-truth 2D joints as silhouette seeds) and for every real frame in
the reference folder (``../shared/real/`` beside the checkout, read-only; see
its README for where the frames come from), this prints:

1. the statistics of :mod:`rposelib.synth.realism` per real frame (ITOP and
   Panoptic frames one by one, the UTD-MHAD subset as one mean);
2. real sensor groups against the synthetic frames of the same sensor. A
   preset that draws several devices per frame (``itop_v2``: Xtion and Kinect
   v1) gives one column per device, from the ``device`` of each frame's meta,
   so that its Xtion frames stand against ITOP's Xtion and its Kinect v1
   frames against UTD-MHAD's Kinect v1; a preset without per-frame devices
   (the first world) counts as the sensor of its image size (``itop``: Xtion,
   ``panoptic``: Kinect v2). Each synthetic value is marked ``ok`` when it is
   within the issue's target of the real value and ``off`` when not: within a
   factor of 1.5, or within 2 percentage points where the real share is below
   3%; person widths within 10%;
3. the shipped 2D CNN's mean per-joint peak confidence (the score of each
   joint of the people it finds, 0 for a joint it misses, mean over people)
   on the real frames and on the synthetic frames.

Seeds: the real ITOP and Panoptic frames carry no labels, so their
silhouettes grow from the 2D CNN's detections (the committed
``data/pose2d/mpm_synth.pt``, one detector for both image sizes: 320x240
Xtion and 512x424 Kinect v2 frames); UTD-MHAD's 3D labels are projected with
the ITOP Xtion intrinsics. UTD-MHAD frames have their background removed, so
the statistics that describe the background
(:data:`rposelib.synth.realism.BACKGROUND_KEYS`) are not
measured on them; synthetic frames whose meta says ``background_removed`` are
treated the same way.

Usage::

    .venv/bin/python -m rposelib.benchmarks.realism [--quick] [--real DIR] [--frames N]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2, Camera
from rposelib.errors import ConfigError
from rposelib.experiments.real import KNOWN_PEOPLE
from rposelib.frames import Frame
from rposelib.pose2d.detector import Detector
from rposelib.skeleton import JOINT_NAMES, NUM_JOINTS
from rposelib.synth import PRESETS, get_preset, make_frame
from rposelib.synth.realism import (
    ReferenceFrame,
    frame_statistics,
    load_reference_frames,
    reference_dir,
    summarise,
)

#: Where the real frames are looked for by default: ``../shared/real`` beside the checkout.
DEFAULT_REAL = reference_dir()
#: Seed of the synthetic streams measured.
SEED = 0
#: Frames per synthetic preset, by image size (default run, --quick); only frontal people
#: count for widths, and a preset's frames are split by device (a quarter of ``itop_v2``'s
#: are Kinect v1), so the default run measures 160 ITOP-like frames to have enough of them.
FRAMES = {"xtion": (160, 8), "kinect_v2": (40, 4)}
#: UTD-MHAD frames (default run, --quick).
UTD_FRAMES = (40, 12)
#: A detection seeds a silhouette only with at least this many detected joints (the CNN's
#: false people on furniture and in the Kinect v2's noisy periphery have 5-7, real ones 11-15).
MIN_JOINTS = 8
# People in the unlabelled reference frames: rposelib.experiments.real.KNOWN_PEOPLE; the
# detections with the highest summed joint scores are kept, so that a false person the CNN
# finds on a panel or a chair does not enter the real statistics.
SENSOR_LABEL = {
    "xtion": "real Xtion (ITOP)",
    "kinect_v1": "real Kinect v1 (UTD-MHAD)",
    "kinect_v2": "real Kinect v2 (Panoptic)",
}
#: Statistic -> (label, kind): kind "share" prints %, "mm", "m".
ROWS: dict[str, tuple[str, str]] = {
    "band_zero": ("zeros in the 2-px band outside a person's silhouette", "share"),
    "holes_inside": ("holes (zeros) inside the silhouette", "share"),
    "body_noise_mm": ("neighbour-difference noise on the body, std", "mm"),
    "beyond_4p5": ("valid pixels beyond 4.5 m", "share"),
    "flying": ("flying pixels at jumps > 0.3 m", "share"),
    "width_chest_m": ("person width at the chest (frontal people)", "m"),
    "width_hips_m": ("person width at the hips (frontal people)", "m"),
    "bg_p5_m": ("background depth, 5th percentile", "m"),
    "bg_p95_m": ("background depth, 95th percentile", "m"),
}


def sensor_of(camera: Camera) -> str:
    """The real sensor group a synthetic preset's camera is compared with (by image size)."""
    if camera.shape == ITOP_XTION.shape:
        return "xtion"
    if camera.shape == PANOPTIC_KINECT2.shape:
        return "kinect_v2"
    raise ConfigError(
        f"camera {camera.name!r} of size {camera.width}x{camera.height} matches no real sensor "
        f"group; expected {ITOP_XTION.width}x{ITOP_XTION.height} or "
        f"{PANOPTIC_KINECT2.width}x{PANOPTIC_KINECT2.height}"
    )


def within_target(key: str, real: float, synth: float) -> bool | None:
    """The issue's target: factor 1.5 (2 points below a 3% real share); widths within 10%.

    Returns None when either value is missing (nan).
    """
    if not (math.isfinite(real) and math.isfinite(synth)):
        return None
    if key.startswith("width_"):
        return abs(synth - real) <= 0.10 * abs(real)
    if ROWS[key][1] == "share" and real < 0.03:
        return abs(synth - real) <= 0.02
    if real <= 0 or synth <= 0:
        return real == synth
    return 1 / 1.5 <= synth / real <= 1.5


def _fmt(key: str, v: float) -> str:
    if not math.isfinite(v):
        return "n/a"
    kind = ROWS[key][1]
    if kind == "share":
        return f"{100 * v:.2f}%" if v < 0.01 else f"{100 * v:.1f}%"
    if kind == "mm":
        return f"{v:.1f} mm"
    return f"{v:.3f} m" if key.startswith("width_") else f"{v:.2f} m"


# -- measuring -------------------------------------------------------------------------
def _detected(kps: np.ndarray, keep: int | None = None) -> list[np.ndarray]:
    """Detections (P, 15, 3) with >= MIN_JOINTS joints found; the ``keep`` best by summed score."""
    found = [k for k in kps if int((k[:, 2] > 0).sum()) >= MIN_JOINTS]
    found.sort(key=lambda k: -float(k[:, 2].sum()))
    return found if keep is None else found[:keep]


def _confidence(kps_per_frame: Sequence[np.ndarray]) -> dict[str, float]:
    """Mean per-joint score over every detected person (0 for missed joints)."""
    people = [k for kps in kps_per_frame for k in kps]
    out: dict[str, float] = {"people_per_frame": len(people) / max(1, len(kps_per_frame))}
    if not people:
        out.update(dict.fromkeys(JOINT_NAMES, math.nan))
        out["mean"] = math.nan
        return out
    scores = np.stack([p[:, 2] for p in people]).astype(np.float64)  # (P, 15)
    for j, name in enumerate(JOINT_NAMES):
        out[name] = float(scores[:, j].mean())
    out["mean"] = float(scores.mean())
    return out


def measure_reference(
    refs: Sequence[ReferenceFrame], detector: Detector
) -> tuple[list[dict[str, float]], list[np.ndarray]]:
    """Statistics and detections of every real frame.

    Returns:
        rows: one :func:`frame_statistics` dict per frame (plus ``seeds``:
            1.0 when labels seeded it, 0.0 when the CNN's detections did).
        keypoints: the CNN's (P, 15, 3) detections per frame.
    """
    rows: list[dict[str, float]] = []
    kps_all: list[np.ndarray] = []
    for ref in refs:
        kps = detector(ref.depth)[0]
        kps_all.append(kps)
        if ref.joints2d is not None:
            j2 = list(ref.joints2d)
            j3 = None if ref.joints3d is None else list(ref.joints3d)
            labelled = 1.0
        else:
            j2, j3, labelled = _detected(kps, KNOWN_PEOPLE.get(ref.name)), None, 0.0
        r = frame_statistics(
            ref.depth, ref.camera, j2, j3, background_removed=ref.background_removed or None
        )
        r["labelled"] = labelled
        rows.append(r)
    return rows, kps_all


def sensor_of_frame(frame: Frame) -> str:
    """The real sensor group of one synthetic frame: its meta's ``device``, else its image size.

    Raises:
        ConfigError: the device names no real sensor group, or the image size matches none.
    """
    device = frame.meta.get("device")
    if device is None:
        return sensor_of(frame.camera)
    if device not in SENSOR_LABEL:
        raise ConfigError(
            f"frame meta 'device' is {device!r}, which matches no real sensor group; "
            f"expected one of {sorted(SENSOR_LABEL)}"
        )
    return str(device)


def measure_preset(
    preset: str, n: int, detector: Detector, seed: int = SEED
) -> tuple[list[dict[str, float]], list[np.ndarray], list[str]]:
    """Statistics (ground-truth seeds), CNN detections and sensor group of ``n`` frames.

    Returns:
        rows: one :func:`frame_statistics` dict per frame.
        keypoints: the CNN's (P, 15, 3) detections per frame.
        sensors: the real sensor group of each frame (:func:`sensor_of_frame`).
    """
    rows: list[dict[str, float]] = []
    frames = []
    sensors: list[str] = []
    for i in range(n):
        f = make_frame(preset, seed, i)
        removed = f.meta.get("background_removed")
        rows.append(
            frame_statistics(
                f.depth,
                f.camera,
                list(f.joints2d()),
                list(f.joints3d()),
                background_removed=None if removed is None else bool(removed),
            )
        )
        frames.append(f)
        sensors.append(sensor_of_frame(f))
    kps = detector.detect_frames(frames)
    return rows, kps, sensors


# -- tables ----------------------------------------------------------------------------
def _short(name: str) -> str:
    stem = name.rsplit(".", 1)[0] if ":" not in name else name
    return stem.replace("_depth_", " ").replace("ITOP_", "ITOP ")


def _table(header: list[str], body: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return lines


def statistics_table(columns: dict[str, dict[str, float]], order: Sequence[str]) -> str:
    """One Markdown table of :data:`ROWS` (full labels) for the columns named in ``order``.

    Values print with their unit (``%``, ``mm``, ``m``); a value that was not
    measured (nan, e.g. the background statistics of a background-removed frame)
    prints as ``n/a``.

    Args:
        columns: column name -> :func:`rposelib.synth.realism.summarise` dict.
        order: the column names to show, left to right (each a key of ``columns``).

    Returns:
        The table as Markdown text (one line per statistic, a header line first).
    """
    missing = [c for c in order if c not in columns]
    if missing:
        raise ConfigError(f"columns {missing} are not measured; expected some of {list(columns)}")
    body = [
        [label] + [_fmt(key, columns[c].get(key, math.nan)) for c in order]
        for key, (label, _) in ROWS.items()
    ]
    return "\n".join(_table(["statistic", *order], body))


def run(
    quick: bool = False,
    real: str | os.PathLike | None = None,
    frames: int | None = None,
    detector: Detector | None = None,
) -> str:
    """Measure every preset and every real frame; return the tables as Markdown text.

    Args:
        quick: fewer frames (8 Xtion-size and 4 Kinect-size frames per preset, 12 UTD frames).
        real: the folder of real frames (default :data:`DEFAULT_REAL`).
        frames: frames per preset (overrides the defaults).
        detector: the 2D detector (default: the committed pretrained one).
    """
    t0 = time.perf_counter()
    folder = Path(real) if real is not None else DEFAULT_REAL
    q = 1 if quick else 0
    det = detector or Detector.from_checkpoint()
    refs = load_reference_frames(folder, utd_frames=UTD_FRAMES[q]) if folder.is_dir() else []
    lines: list[str] = []
    counts = {s: sum(r.sensor == s for r in refs) for s in SENSOR_LABEL}
    if refs:
        lines.append(
            f"Real frames: {folder} ({counts['xtion']} ITOP Xtion, {counts['kinect_v2']} "
            f"CMU Panoptic Kinect v2, {counts['kinect_v1']} UTD-MHAD Kinect v1 frames; "
            "sources in its README.md)."
        )
    else:
        lines.append(
            f"Real frames: none found (looked for {folder}). They come from the sample folders "
            "of the public repositories idiap/residual_pose, idiap/fast_pose_machines, "
            "oppo-us-research/PoP-Net and woo-chia-wei/kinect-sequence-classification "
            "(UTD-MHAD); put them there (or pass --real DIR) to compare; only the synthetic "
            "columns are shown."
        )
    lines.append(
        f"Synthetic: seed {SEED}, ground-truth joints as seeds; real ITOP/Panoptic frames: the "
        f"2D CNN's detections ({det.meta.get('path', 'detector')}; people with >= {MIN_JOINTS} "
        "joints, at most the README's count per frame, best summed score first) as seeds; "
        "UTD-MHAD: its labels, background removed (background statistics n/a). The CNN "
        "confidence table counts every person the CNN finds."
    )

    ref_rows, ref_kps = measure_reference(refs, det)

    # per real frame
    if refs:
        singles = [i for i, r in enumerate(refs) if r.sensor != "kinect_v1"]
        utd = [i for i, r in enumerate(refs) if r.sensor == "kinect_v1"]
        header = ["statistic"] + [_short(refs[i].name) for i in singles]
        if utd:
            header.append(f"UTD-MHAD ({len(utd)} frames, mean)")
        utd_mean = summarise([ref_rows[i] for i in utd]) if utd else {}
        body = []
        for key, (label, _) in ROWS.items():
            row = [label] + [_fmt(key, ref_rows[i][key]) for i in singles]
            if utd:
                row.append(_fmt(key, utd_mean[key]))
            body.append(row)
        body.append(
            ["people measured (seeds)"]
            + [
                f"{ref_rows[i]['people']:.0f} ({'labels' if ref_rows[i]['labelled'] else 'CNN'})"
                for i in singles
            ]
            + ([f"{utd_mean['people']:.1f} (labels)"] if utd else [])
        )
        lines += ["", "### Real frames, one by one", ""] + _table(header, body)

    # groups and presets
    group_stats: dict[str, dict[str, float]] = {}
    group_conf: dict[str, dict[str, float]] = {}
    for s in SENSOR_LABEL:
        idx = [i for i, r in enumerate(refs) if r.sensor == s]
        if idx:
            group_stats[s] = summarise([ref_rows[i] for i in idx])
            group_conf[s] = _confidence([ref_kps[i] for i in idx])
    # one synthetic column per (preset, sensor group of its frames)
    preset_stats: dict[str, dict[str, float]] = {}
    preset_conf: dict[str, dict[str, float]] = {}
    preset_sensor: dict[str, str] = {}  # column key (its label) -> sensor group
    failed: dict[str, str] = {}
    for name in PRESETS:
        try:
            n = frames if frames is not None else FRAMES[sensor_of(get_preset(name).camera)][q]
            rows, kps, sensors = measure_preset(name, n, det)
        except Exception as exc:  # noqa: BLE001 (one broken preset must not hide the others)
            failed[name] = f"{type(exc).__name__}: {exc}"
            continue
        groups = sorted(set(sensors), key=list(SENSOR_LABEL).index)
        for s in groups:
            idx = [i for i, g in enumerate(sensors) if g == s]
            key = name if len(groups) == 1 else f"{name}/{s}"
            preset_stats[key] = summarise([rows[i] for i in idx])
            preset_conf[key] = _confidence([kps[i] for i in idx])
            preset_sensor[key] = s

    columns: list[tuple[str, str, str | None]] = []  # (label, key into stats, sensor if synthetic)
    for s in SENSOR_LABEL:
        if s in group_stats:
            n_s = counts[s]
            columns.append((f"{SENSOR_LABEL[s]} ({n_s})", f"real:{s}", None))
        for key, ps in preset_sensor.items():
            if ps == s:
                columns.append((f"{key} ({preset_stats[key]['frames']:.0f})", key, s))

    def stats_of(key: str) -> dict[str, float]:
        return group_stats[key[5:]] if key.startswith("real:") else preset_stats[key]

    body = []
    hits = {c[1]: [0, 0] for c in columns if c[2]}
    for key, (label, _) in ROWS.items():
        row = [label]
        for _, ckey, sensor in columns:
            v = stats_of(ckey)[key]
            cell = _fmt(key, v)
            if sensor is not None and sensor in group_stats:
                ok = within_target(key, group_stats[sensor][key], v)
                if ok is not None:
                    cell += " ok" if ok else " off"
                    hits[ckey][1] += 1
                    hits[ckey][0] += int(ok)
            row.append(cell)
        body.append(row)
    body.append(["people per frame"] + [f"{stats_of(c[1])['people']:.1f}" for c in columns])
    body.append(
        ["within target"]
        + [(f"{hits[c[1]][0]}/{hits[c[1]][1]}" if c[2] and hits[c[1]][1] else "") for c in columns]
    )
    lines += [
        "",
        "### Real sensors vs synthetic frames of the same sensor "
        "(itop* Xtion frames vs ITOP, itop_v2's Kinect v1 frames vs UTD-MHAD, panoptic* vs "
        "Panoptic)",
        "",
        "Target (issue 15): within a factor of 1.5 of the real sensor's value, or within 2 "
        "percentage points where the real share is below 3%; person widths within 10%. "
        "`ok` / `off` mark synthetic values against the real group of their sensor.",
        "",
    ]
    lines += _table(["statistic"] + [c[0] for c in columns], body)

    # CNN confidence
    def conf_of(key: str) -> dict[str, float]:
        return group_conf[key[5:]] if key.startswith("real:") else preset_conf[key]

    cbody = [[j] + [_conf_cell(conf_of(c[1]), j) for c in columns] for j in [*JOINT_NAMES, "mean"]]
    cbody.append(
        ["people found per frame"] + [f"{conf_of(c[1])['people_per_frame']:.2f}" for c in columns]
    )
    lines += [
        "",
        f"### 2D CNN mean per-joint peak confidence ({NUM_JOINTS} joints; 0 for a missed joint; "
        "mean over the people it finds)",
        "",
    ]
    lines += _table(["joint"] + [c[0] for c in columns], cbody)
    for name, why in failed.items():
        lines.append(f"\n**preset {name!r} could not be measured** (no column): {why}")
    lines.append(f"\n({time.perf_counter() - t0:.1f} s; statistics in rposelib.synth.realism)")
    return "\n".join(lines)


def _conf_cell(conf: dict[str, float], joint: str) -> str:
    v = conf[joint]
    return f"{v:.2f}" if math.isfinite(v) else "n/a"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames (< 60 s)")
    ap.add_argument("--real", default=None, help=f"folder of real frames (default {DEFAULT_REAL})")
    ap.add_argument("--frames", type=int, default=None, help="frames per synthetic preset")
    args = ap.parse_args()
    print(run(quick=args.quick, real=args.real, frames=args.frames))


if __name__ == "__main__":
    main()

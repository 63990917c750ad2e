"""Run the pipeline over a user's depth stream and write what people use: `rpose run`.

:func:`run_source` reads a :class:`rposelib.datasets.sources.DepthSource`
frame by frame, runs :meth:`rposelib.pipeline.Pipeline.track` (people found,
tracked over time, optionally smoothed) and writes into one folder:

``people.jsonl``
    one JSON object per frame: ``frame`` (index), ``frame_id``, ``time_s``,
    ``num_detections``, ``people`` (each with ``track_id`` (-1 = not yet
    confirmed), ``joints3d`` (15 × [x, y, z] metres, camera frame: x right,
    y down, z forward), ``joints2d`` (15 × [u, v] pixels), ``scores`` (15 2D
    scores, 0 = not detected), ``recovered`` (15 flags: filled by the limb
    prior)), ``rejected`` (detections dropped and why) and, for a frame with
    no one, ``no_people`` (why: empty depth, out-of-range depth, no
    detection, or every detection rejected).
``people.csv``
    the same, one row per person and frame, joint columns named
    ``<Joint>_x/_y/_z`` (metres), ``_u/_v`` (pixels), ``_score``, ``_recovered``.
``overlay.mp4``
    the depth frames with each person's skeleton in their track's colour
    (OpenCV, ``mp4v``).
``browser.html``
    a self-contained 3D browser (Plotly) with a time slider over up to
    ``html_frames`` frames, evenly spread.
``run.json``
    the summary: input, camera, units decisions, options, frames, people per
    frame, reasons for frames without people, tracks, seconds and frames/s per stage.
"""

from __future__ import annotations

import csv
import json
import logging
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from rposelib.datasets.sources import DepthSource
from rposelib.errors import ConfigError
from rposelib.frames import Frame
from rposelib.pipeline import STAGES, FrameResult, Pipeline
from rposelib.pose3d.tracking import Tracker, TrackerConfig
from rposelib.skeleton import JOINT_NAMES
from rposelib.viz.export import export_html
from rposelib.viz.overlay import overlay_image
from rposelib.viz.sequence import sequence_figure

__all__ = ["RunSummary", "run_source", "why_no_people", "default_setting", "OUTPUTS"]

log = logging.getLogger(__name__)

#: Output files :func:`run_source` can write, by name.
OUTPUTS = ("jsonl", "csv", "video", "html")
#: Depth (metres) beyond which the shipped CNNs were never trained (the Kinect v2 far range).
FAR_LIMIT_M = 8.0
#: Depth (metres) nearer than any of the supported sensors measures.
NEAR_LIMIT_M = 0.3


def default_setting(source: DepthSource) -> str:
    """Which shipped models suit a source: ``"panoptic"`` for Kinect v2-sized frames
    (512 px wide or more) or a Panoptic sequence, else ``"itop"``.

    The camera is the source's own, or else the first frame's (plain depth files
    carry none until read; a live stream's first frame is then not lost: the
    source opens anew when iterated, except a live one, which just goes on).
    """
    cam = source.camera
    if cam is None and source.kind != "live":
        first = next(iter(source), None)
        cam = None if first is None else first.camera
    wide = cam is not None and cam.width >= 512
    return "panoptic" if wide or source.kind == "panoptic" else "itop"


def why_no_people(depth: np.ndarray, result: FrameResult) -> str:
    """Why a frame gave no person, in words (for logs and ``people.jsonl``).

    Args:
        depth: (H, W) float32 metres, the frame.
        result: its :class:`FrameResult` (with no accepted people).
    """
    valid = depth[depth > 0]
    if valid.size == 0:
        return "empty depth: no pixel has a reading"
    med = float(np.median(valid))
    if med > FAR_LIMIT_M or med < NEAR_LIMIT_M:
        return (
            f"depth out of range: median reading {med:.3g} m, outside the {NEAR_LIMIT_M:g}-"
            f"{FAR_LIMIT_M:g} m people are seen at (check --units)"
        )
    if result.num_detections == 0:
        return "no detection: the 2D CNN found no person"
    reasons = Counter(r for _, r in result.rejected)
    text = "; ".join(f"{n}x {r}" for r, n in reasons.most_common(3))
    return f"every detection rejected ({result.num_detections}): {text}"


@dataclass
class RunSummary:
    """What :func:`run_source` did.

    Attributes:
        input: the source's description.
        kind: the source's kind.
        camera: intrinsics used (fx, fy, cx, cy, width, height, name).
        frames: frames read.
        people_total: people summed over frames.
        people_per_frame: mean people per frame.
        max_people: most people in one frame.
        frames_without_people: frames with no accepted person.
        no_people_reasons: those frames' reasons (the reason's first words), counted.
        tracks: confirmed track identities seen.
        units: the units decisions met (counted).
        seconds: wall time of the whole run, reading and writing included.
        frames_per_s: ``frames / seconds``.
        stage_ms: mean milliseconds per frame of each pipeline stage and ``"tracking"``.
        pipeline_frames_per_s: frames per second of the pipeline stages alone.
        outputs: written files by name (see :data:`OUTPUTS`) plus ``"summary"``.
    """

    input: str
    kind: str
    camera: dict[str, Any] | None = None
    frames: int = 0
    people_total: int = 0
    people_per_frame: float = 0.0
    max_people: int = 0
    frames_without_people: int = 0
    no_people_reasons: dict[str, int] = field(default_factory=dict)
    tracks: int = 0
    units: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    frames_per_s: float = 0.0
    stage_ms: dict[str, float] = field(default_factory=dict)
    pipeline_frames_per_s: float = 0.0
    outputs: dict[str, str] = field(default_factory=dict)

    def lines(self) -> list[str]:
        """The summary as a few printable lines."""
        out = [
            f"input: {self.input}",
            f"frames: {self.frames}; people per frame: {self.people_per_frame:.2f} "
            f"(max {self.max_people}); tracks: {self.tracks}",
            f"speed: {self.frames_per_s:.1f} frames/s overall, {self.pipeline_frames_per_s:.1f} "
            "frames/s pipeline; ms per frame: "
            + ", ".join(f"{k} {v:.1f}" for k, v in self.stage_ms.items()),
        ]
        if self.frames_without_people:
            top = ", ".join(f"{n}x {r}" for r, n in self.no_people_reasons.items())
            out.append(f"frames without people: {self.frames_without_people} ({top})")
        if self.units:
            out.append("units: " + "; ".join(f"{k} ({n} frames)" for k, n in self.units.items()))
        for name, path in self.outputs.items():
            out.append(f"{name}: {path}")
        return out


def _person_record(p: Any) -> dict[str, Any]:
    return {
        "track_id": int(p.track_id),
        "joints3d": np.round(p.joints3d.astype(np.float64), 4).tolist(),
        "joints2d": np.round(p.joints2d.astype(np.float64), 2).tolist(),
        "scores": np.round(p.scores.astype(np.float64), 4).tolist(),
        "recovered": [bool(v) for v in p.recovered],
    }


def _csv_header() -> list[str]:
    cols = ["frame", "frame_id", "time_s", "track_id"]
    for name in JOINT_NAMES:
        cols += [f"{name}_{k}" for k in ("x", "y", "z", "u", "v", "score", "recovered")]
    return cols


def _csv_row(index: int, frame_id: str, ts: float, p: Any) -> list[Any]:
    row: list[Any] = [index, frame_id, f"{ts:.6f}", int(p.track_id)]
    for j in range(len(JOINT_NAMES)):
        x, y, z = (f"{v:.4f}" for v in p.joints3d[j])
        u, v = (f"{c:.2f}" for c in p.joints2d[j])
        row += [x, y, z, u, v, f"{p.scores[j]:.4f}", int(bool(p.recovered[j]))]
    return row


def run_source(
    pipeline: Pipeline,
    source: DepthSource,
    out_dir: str | Path,
    *,
    tracker: TrackerConfig | None = None,
    outputs: tuple[str, ...] = OUTPUTS,
    batch_size: int = 1,
    html_frames: int = 60,
    html_points: int = 2500,
    progress: bool = True,
    overwrite: bool = False,
) -> RunSummary:
    """Run the pipeline over ``source`` and write the outputs (see the module docstring).

    Args:
        pipeline: a :class:`Pipeline` (e.g. ``Pipeline.from_pretrained()``).
        source: from :func:`rposelib.datasets.sources.open_source`.
        out_dir: the output folder (created).
        tracker: tracking and smoothing options (None = the defaults, with smoothing).
        outputs: which of :data:`OUTPUTS` to write (the summary ``run.json`` always).
        batch_size: frames per CNN batch (1 = as a live stream would).
        html_frames: most frames in the 3D browser (spread evenly over the run).
        html_points: most point-cloud points per browser frame.
        progress: show a progress bar.
        overwrite: replace outputs already in ``out_dir``.

    Returns:
        A :class:`RunSummary` (also written to ``run.json``).

    Raises:
        ConfigError: an unknown output name, or outputs already there without ``overwrite``.
    """
    unknown = sorted(set(outputs) - set(OUTPUTS))
    if unknown:
        raise ConfigError(f"unknown outputs {unknown}; expected some of {OUTPUTS}")
    out = Path(out_dir)
    names = {"jsonl": "people.jsonl", "csv": "people.csv", "video": "overlay.mp4"}
    names["html"] = "browser.html"
    planned = [out / names[k] for k in outputs] + [out / "run.json"]
    clash = [p.name for p in planned if p.exists()]
    if clash and not overwrite:
        raise ConfigError(f"{out}: already holds {clash}; pass overwrite=True (--overwrite)")
    out.mkdir(parents=True, exist_ok=True)

    summary = RunSummary(input=source.description, kind=source.kind)
    reasons: Counter[str] = Counter()
    units: Counter[str] = Counter()
    tracks: set[int] = set()
    stage_s = dict.fromkeys((*STAGES, "tracking"), 0.0)
    jsonl = open(out / names["jsonl"], "w", encoding="utf-8") if "jsonl" in outputs else None
    csv_fh = (
        open(out / names["csv"], "w", newline="", encoding="utf-8") if "csv" in outputs else None
    )
    writer = csv.writer(csv_fh) if csv_fh else None
    if writer:
        writer.writerow(_csv_header())
    video: cv2.VideoWriter | None = None
    kept: list[tuple[np.ndarray, list[np.ndarray], list[int], Any]] = []
    frames_seen: dict[int, Frame] = {}
    stride = 1  # the browser keeps every stride-th frame
    t_start = time.perf_counter()

    def remember(stream):
        for f in stream:
            frames_seen[f.meta["index"]] = f
            yield f

    bar = tqdm(total=source.count, desc="rpose run", unit="frame", disable=not progress)
    try:
        results = pipeline.track(
            remember(iter(source)), fps=source.fps, tracker=Tracker(tracker), batch_size=batch_size
        )
        for res in results:
            frame = frames_seen.pop(res.index)
            if summary.camera is None:
                summary.camera = asdict(frame.camera)
            decision = frame.meta.get("units_decision")
            if decision:
                units[str(decision)] += 1
            for k, v in res.timings.items():
                stage_s[k] = stage_s.get(k, 0.0) + v
            n = len(res.people)
            summary.frames += 1
            summary.people_total += n
            summary.max_people = max(summary.max_people, n)
            tracks.update(int(p.track_id) for p in res.people if p.track_id >= 0)
            frame_id = str(frame.meta.get("frame_id", res.index))
            ts = float(res.timestamp or 0.0)
            record: dict[str, Any] = {
                "frame": res.index,
                "frame_id": frame_id,
                "time_s": round(ts, 6),
                "num_detections": res.num_detections,
                "people": [_person_record(p) for p in res.people],
                "rejected": [{"detection": i, "reason": r} for i, r in res.rejected],
            }
            if n == 0:
                why = why_no_people(frame.depth, res)
                record["no_people"] = why
                reasons[why.split(":")[0]] += 1
                summary.frames_without_people += 1
            if jsonl:
                jsonl.write(json.dumps(record) + "\n")
            if writer:
                for p in res.people:
                    writer.writerow(_csv_row(res.index, frame_id, ts, p))
            if "video" in outputs:
                ids = res.track_ids()
                j2d = (
                    np.stack([p.joints2d for p in res.people])
                    if n
                    else np.zeros((0, len(JOINT_NAMES), 2))
                )
                sc = np.stack([p.scores for p in res.people]) if n else None
                img = overlay_image(
                    frame.depth, j2d, ids, sc, text=f"{frame_id}  t={ts:.2f}s  people {n}"
                )
                if video is None:
                    h, w = img.shape[:2]
                    video = cv2.VideoWriter(
                        str(out / names["video"]),
                        cv2.VideoWriter_fourcc(*"mp4v"),
                        source.fps,
                        (w, h),
                    )
                    if not video.isOpened():
                        raise ConfigError(
                            f"{out / names['video']}: OpenCV cannot write mp4 video here; "
                            "leave the video out (--no-video)"
                        )
                video.write(img)
            if "html" in outputs and res.index % stride == 0:
                kept.append(
                    (
                        frame.depth,
                        [p.joints3d for p in res.people],
                        [int(p.track_id) for p in res.people],
                        frame.camera,
                    )
                )
                if len(kept) >= 2 * html_frames:  # keep memory bounded on long streams
                    kept = kept[::2]
                    stride *= 2
            bar.update(1)
    finally:
        bar.close()
        if jsonl:
            jsonl.close()
        if csv_fh:
            csv_fh.close()
        if video is not None:
            video.release()

    summary.seconds = time.perf_counter() - t_start
    if "html" in outputs and kept:
        pick = np.unique(
            np.linspace(0, len(kept) - 1, min(html_frames, len(kept))).round().astype(int)
        )
        sel = [kept[i] for i in pick]
        # frames shown are stride * (len(kept) / len(pick)) source frames apart
        stride_used = stride * max(len(kept) / max(len(pick), 1), 1.0)
        nj = len(JOINT_NAMES)
        fig = sequence_figure(
            [s[0] for s in sel],
            sel[0][3],
            [np.stack(s[1]) if s[1] else np.zeros((0, nj, 3)) for s in sel],
            [np.asarray(s[2], np.int64) for s in sel],
            fps=source.fps / stride_used,
            max_points=html_points,
            title=f"rpose run: {source.description}",
            progress=False,
        )
        export_html(fig, out / names["html"], title="rpose run")
    f = max(summary.frames, 1)
    summary.people_per_frame = summary.people_total / f
    summary.no_people_reasons = dict(reasons.most_common())
    summary.units = dict(units.most_common())
    summary.tracks = len(tracks)
    summary.frames_per_s = summary.frames / summary.seconds if summary.seconds > 0 else 0.0
    summary.stage_ms = {k: 1000.0 * v / f for k, v in stage_s.items()}
    pipe_s = sum(stage_s.values())
    summary.pipeline_frames_per_s = summary.frames / pipe_s if pipe_s > 0 else 0.0
    summary.outputs = {k: str(out / names[k]) for k in outputs}
    summary.outputs["summary"] = str(out / "run.json")
    if summary.frames and summary.people_total == 0:
        top = next(iter(summary.no_people_reasons), "unknown")
        log.warning(
            "no person was found in any of the %d frames; most often: %s", summary.frames, top
        )
    (out / "run.json").write_text(json.dumps(asdict(summary), indent=2) + "\n", encoding="utf-8")
    return summary

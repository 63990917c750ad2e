"""Depth frames in, people's 3D poses out: the whole method end to end, batched.

Stages, each timed (:attr:`Pipeline.last_timings`, seconds)::

    "cnn"        the 2D pose CNN on the (resized) depth frames      (batched)
    "grouping"   PAF grouping into people, keypoints2d (P, J, 3)    (per frame)
    "lifting"    lifting, acceptance rule, person score, missed-joint recovery (all frames at once)
    "regressor"  the residual (or coordinate) regressor             (one batch for all people)

:meth:`Pipeline.track` runs the same stages over a stream of frames and links
people over time with :class:`rposelib.pose3d.tracking.Tracker` (identities,
optional One-Euro smoothing); its results add a ``"tracking"`` time.

Variants (``variant=``): ``"rpose"``, ``"rpose_conf"`` (R-Pose*),
``"rpose_noprior"`` (R-Pose⁻), ``"creg"`` (C-Reg), and ``"lifted"`` (the
lifted pose with the prior's recovery and no regressor: the baseline every
regressor must beat).

Garbage in, never garbage out: a frame with no reading or no detection gives
an empty list; a rejected person is reported with its reason in
:attr:`FrameResult.rejected`; NaN depth, a wrong dtype or a shape that does
not fit the camera raise a clear :mod:`rposelib.errors` error; no output joint
is ever NaN.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from rposelib.camera import Camera
from rposelib.config import DATA_DIR, torch_device
from rposelib.errors import ConfigError, ShapeError, ValueRangeError, describe_array
from rposelib.frames import Frame
from rposelib.pose2d.detector import DEFAULT_CHECKPOINT, Detector
from rposelib.pose2d.grouping import group
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.people import LiftedPeople, lift_people
from rposelib.pose3d.person_score import PersonScore
from rposelib.pose3d.prior import SHIPPED_PRIORS, LimbPrior, shipped_prior_path
from rposelib.pose3d.regressor import fast_regressor, load_regressor
from rposelib.pose3d.tracking import Tracker, TrackerConfig
from rposelib.skeleton import NUM_JOINTS

__all__ = [
    "STAGES",
    "PIPELINE_VARIANTS",
    "PIPELINE_SETTINGS",
    "PersonPose3D",
    "FrameResult",
    "Pipeline",
    "default_paths",
    "DEFAULT_PERSON_SCORE",
    "default_person_score",
    "file_sha256",
    "INT8_SHIPPED",
]

#: The shipped person score (:mod:`rposelib.pose3d.person_score`), fitted for one detector.
DEFAULT_PERSON_SCORE = DATA_DIR / "prior" / "person_score.json"


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def default_person_score(detector: str | os.PathLike) -> PersonScore | None:
    """The shipped person score if it was fitted for this detector file, else None.

    A score is fitted on detections of given detectors (their 2D scores, their
    false people); :data:`DEFAULT_PERSON_SCORE` records those detectors' sha256, and
    it is only used with a detector file of the same bytes as one of them.
    """
    if not DEFAULT_PERSON_SCORE.is_file():
        return None
    score = PersonScore.load(DEFAULT_PERSON_SCORE)
    return score if score.fitted_for(file_sha256(detector)) else None


def _keep_people(lp: LiftedPeople, keep: np.ndarray) -> LiftedPeople:
    """The accepted people of ``lp`` where ``keep`` (K,) is True (reasons kept for all)."""
    fi = lp.frame_index
    return replace(
        lp,
        points=lp.points[keep],
        indices=lp.indices[keep],
        detected=lp.detected[keep],
        depth_recovered=lp.depth_recovered[keep],
        depth_failed=lp.depth_failed[keep],
        recovered=lp.recovered[keep],
        confidence=lp.confidence[keep],
        frame_index=None if fi is None else fi[keep],
    )


#: Everything :class:`Pipeline` can run; ``"lifted"`` skips the regressor.
PIPELINE_VARIANTS = ("rpose", "rpose_conf", "rpose_noprior", "creg", "lifted")
STAGES = ("cnn", "grouping", "lifting", "regressor")
#: Shipped regressors that run int8 by default: (setting, variant) pairs whose
#: R-Pose mAP@10cm drops by < 0.5 with int8 on the synthetic test streams, on both
#: 300 and 1000 test frames (``python -m rposelib.benchmarks.regressor
#: --shipped-accuracy N``; ``panoptic_v2``: 300 frames, at most 0.31). Panoptic C-Reg
#: lost 0.51 on 300 frames: it stays fp32.
INT8_SHIPPED = frozenset(
    {("itop", v) for v in ("rpose", "rpose_conf", "rpose_noprior", "creg")}
    | {("panoptic", v) for v in ("rpose", "rpose_conf", "rpose_noprior")}
    | {("panoptic_v2", v) for v in ("rpose", "rpose_conf", "rpose_noprior", "creg")}
)
#: Depth at or beyond this (metres) is no depth sensor's reading: millimetres passed as metres.
MAX_DEPTH_M = 20.0
#: A frame whose farthest reading is nearer than this (metres) is in the wrong units.
MIN_MAX_DEPTH_M = 0.1


#: The shipped settings (``data/regressor/<setting>_<variant>.pt``):
#:
#: - ``"itop"``: single person, Xtion, ITOP's joints;
#: - ``"panoptic"``: multi-person, Kinect v2, ITOP's anatomy (first synthetic world);
#: - ``"panoptic_v2"``: multi-person, Kinect v2, trained on the realistic world
#:   (``panoptic_v2`` preset); its joints follow CMU Panoptic's definitions
#:   (BodyCenter torso near the pelvis, ear-midpoint head), those of real Panoptic labels.
PIPELINE_SETTINGS = tuple(SHIPPED_PRIORS)


def default_paths(setting: str = "itop", variant: str = "rpose") -> dict[str, Path]:
    """Where the shipped checkpoints of a setting live in ``data/``.

    Args:
        setting: one of :data:`PIPELINE_SETTINGS`.
        variant: one of :data:`PIPELINE_VARIANTS`.

    Returns:
        ``{"detector": ..., "prior": ..., "regressor": ...}`` (regressor absent for ``"lifted"``).
    """
    if setting not in PIPELINE_SETTINGS:
        raise ConfigError(f"unknown setting {setting!r}; expected one of {PIPELINE_SETTINGS}")
    if variant not in PIPELINE_VARIANTS:
        raise ConfigError(f"unknown variant {variant!r}; expected one of {PIPELINE_VARIANTS}")
    paths = {
        "detector": DATA_DIR / DEFAULT_CHECKPOINT,
        "prior": shipped_prior_path(setting),
    }
    if variant != "lifted":
        paths["regressor"] = DATA_DIR / "regressor" / f"{setting}_{variant}.pt"
    return paths


@dataclass
class PersonPose3D:
    """One person found by the pipeline.

    Attributes:
        joints3d: (J, 3) float32 metres, camera frame: the refined pose.
        joints2d: (J, 2) float32 pixels of the full frame (the 2D detections;
            missed joints are the projection of their recovered 3D position).
        scores: (J,) float32 2D detection scores (0 = not detected).
        lifted: (J, 3) float32 metres: the regressor's input (lifted, missed joints filled).
        recovered: (J,) bool, missed joints filled by the prior (or the dummy fill).
        depth_recovered: (J,) bool, detected joints whose depth came from the neighbourhood.
        confidence: (J,) float32, the R-Pose* confidence column.
        track_id: identity over time (:meth:`Pipeline.track`; ``-1`` = not tracked
            or a tentative track).
        joints3d_raw: (J, 3) float32 metres, the pose before temporal smoothing
            (None when :meth:`Pipeline.track` did not smooth; ``joints3d`` is then raw).
    """

    joints3d: np.ndarray
    joints2d: np.ndarray
    scores: np.ndarray
    lifted: np.ndarray
    recovered: np.ndarray
    depth_recovered: np.ndarray
    confidence: np.ndarray
    track_id: int = -1
    joints3d_raw: np.ndarray | None = None


@dataclass
class FrameResult:
    """The people of one frame.

    Attributes:
        people: accepted people.
        rejected: ``(detection index, reason)`` of every detection the
            acceptance rule dropped.
        num_detections: people the 2D stage found (accepted + rejected).
        index: the frame's position in the stream (:meth:`Pipeline.track`).
        timestamp: seconds (:meth:`Pipeline.track`; None from :meth:`Pipeline.run`).
        timings: this frame's share of each stage's seconds (:meth:`Pipeline.track`).
    """

    people: list[PersonPose3D] = field(default_factory=list)
    rejected: list[tuple[int, str]] = field(default_factory=list)
    num_detections: int = 0
    index: int = 0
    timestamp: float | None = None
    timings: dict[str, float] = field(default_factory=dict)

    def track_ids(self) -> np.ndarray:
        """(P,) int64 identities of the people (-1 = untracked or tentative)."""
        return np.array([p.track_id for p in self.people], np.int64)

    def joints3d(self) -> np.ndarray:
        """(P, J, 3) float32 metres."""
        if not self.people:
            return np.zeros((0, NUM_JOINTS, 3), np.float32)
        return np.stack([p.joints3d for p in self.people])

    def lifted(self) -> np.ndarray:
        """(P, J, 3) float32 metres, the regressor inputs."""
        if not self.people:
            return np.zeros((0, NUM_JOINTS, 3), np.float32)
        return np.stack([p.lifted for p in self.people])


class Pipeline:
    """The Residual Pose method: 2D CNN + grouping, lifting + limb prior, regressor.

    Args:
        detector: a :class:`rposelib.pose2d.detector.Detector`.
        prior: a fitted :class:`rposelib.pose3d.prior.LimbPrior` (not needed by ``rpose_noprior``).
        regressor: a :class:`rposelib.pose3d.regressor.PoseRegressor` (``None`` for ``"lifted"``).
        variant: one of :data:`PIPELINE_VARIANTS`; it must agree with the regressor's.
        lift_options: how to lift (:class:`rposelib.pose3d.lifting.LiftOptions`, or a
            recorded dict); None = ``LiftOptions()``, the library's default, as
            everywhere. Lift the way the regressor's training pairs were lifted:
            :meth:`from_pretrained` reads that from the regressor checkpoint.
        person_score: a :class:`rposelib.pose3d.person_score.PersonScore`; people the
            acceptance rule keeps but who score below its threshold are rejected
            (furniture, floor and wall patches), with their score as the reason.
            None = the paper's acceptance rule alone.
    """

    def __init__(
        self,
        detector,
        prior=None,
        regressor=None,
        variant: str = "rpose",
        lift_options: LiftOptions | dict | None = None,
        person_score: PersonScore | None = None,
    ) -> None:
        if person_score is not None and not isinstance(person_score, PersonScore):
            raise ConfigError(
                f"person_score must be a PersonScore or None, got {type(person_score).__name__}"
            )
        if variant not in PIPELINE_VARIANTS:
            raise ConfigError(f"unknown variant {variant!r}; expected one of {PIPELINE_VARIANTS}")
        if variant == "lifted":
            regressor = None
        elif regressor is None:
            raise ConfigError(f"variant {variant!r} needs a regressor")
        elif regressor.config.variant != variant:
            raise ConfigError(
                f"the regressor was trained as {regressor.config.variant!r}, not {variant!r}"
            )
        self.mode = "dummy" if variant == "rpose_noprior" else "prior"
        if self.mode == "prior" and prior is None:
            raise ConfigError(f"variant {variant!r} needs a fitted LimbPrior")
        self.detector = detector
        self.prior = prior
        self.regressor = regressor.eval() if regressor is not None else None
        self.variant = variant
        self.lift_options = LiftOptions.coerce(lift_options)
        self.person_score = person_score
        self.last_timings: dict[str, float] = dict.fromkeys(STAGES, 0.0)

    @classmethod
    def from_pretrained(
        cls,
        variant: str = "rpose",
        setting: str = "itop",
        *,
        detector: str | os.PathLike | None = None,
        prior: str | os.PathLike | None = None,
        regressor: str | os.PathLike | None = None,
        device: str = "cpu",
        lift_options: LiftOptions | dict | None = None,
        person_score: str | os.PathLike | PersonScore | None = "auto",
        int8: bool | str = "auto",
        backend: str = "auto",
    ) -> Pipeline:
        """Build a pipeline from checkpoint files (default: the ones shipped in ``data/``).

        Args:
            variant: one of :data:`PIPELINE_VARIANTS`.
            setting: one of :data:`PIPELINE_SETTINGS`: which shipped prior and regressor to use.
            detector, prior, regressor: paths that replace the defaults.
            device: torch device of the 2D CNN.
            lift_options: replace the lifting options; by default those the regressor's
                training pairs were lifted with (``trained_on["lift_options"]`` of its
                checkpoint, see :meth:`LiftOptions.from_record`), and for ``"lifted"``
                ``LiftOptions()``.
            person_score: ``"auto"`` = the shipped :data:`DEFAULT_PERSON_SCORE` when
                it was fitted for this detector file (the file's sha256 is among its
                ``provenance["detector_sha256"]``; a score fitted for another detector's
                scores would reject the wrong people), else none; a path or a
                :class:`PersonScore` = that score; None = the acceptance rule alone.
            int8: run the regressor's hidden layers in int8 (3x faster on a CPU);
                ``"auto"`` = for the shipped regressors in :data:`INT8_SHIPPED` (their
                measured mAP loss is < 0.5) when this torch has a quantised engine,
                fp32 for any other regressor file.
            backend: how the 2D CNN runs (:mod:`rposelib.pose2d.backends`: ``"eager"``,
                ``"channels_last"``, ``"traced"``, ``"onnx"``); ``"auto"`` = the fastest
                one installed.
        """
        dev = torch_device(device)  # a clear ConfigError before any file is read
        given_opts = None if lift_options is None else LiftOptions.coerce(lift_options)
        if not (isinstance(int8, bool) or int8 == "auto"):
            raise ConfigError(f"int8 must be True, False or 'auto', got {int8!r}")
        paths = default_paths(setting, variant)
        det_path = Path(detector or paths["detector"])
        det = Detector.from_checkpoint(det_path, backend=backend, device=dev)
        if isinstance(person_score, str) and person_score == "auto":
            score = default_person_score(det_path)
        elif person_score is None or isinstance(person_score, PersonScore):
            score = person_score
        else:
            score = PersonScore.load(person_score)
        pri = LimbPrior.load(prior or paths["prior"]) if variant != "rpose_noprior" else None
        reg = None
        opts = LiftOptions()
        if variant != "lifted":
            reg, ck = load_regressor(
                regressor or paths["regressor"], variant=variant, return_checkpoint=True
            )
            opts = LiftOptions.from_record((ck.get("trained_on") or {}).get("lift_options"))
            if int8 == "auto":  # (int8 was checked on entry)
                shipped = regressor is None and (setting, variant) in INT8_SHIPPED
                use_int8 = shipped and _has_int8_engine()
            else:
                use_int8 = int8
            if use_int8:
                reg = fast_regressor(reg, int8=True)
        if given_opts is not None:
            opts = given_opts
        return cls(det, pri, reg, variant, lift_options=opts, person_score=score)

    def _score_people(self, lp: LiftedPeople, keypoints: np.ndarray) -> LiftedPeople:
        """Drop the accepted people whose person score is below its threshold."""
        ps = self.person_score
        assert ps is not None
        feats = ps.features(lp.points, ~lp.recovered, keypoints[lp.indices, :, 2])
        keep, score = ps.accept(feats)
        if keep.all():
            return lp
        for row, value in zip(lp.indices[~keep], score[~keep], strict=True):
            lp.reasons[int(row)] = (
                f"person score {value:.3f} < {ps.threshold:.3f} (limb lengths, landmarks "
                "and 2D scores unlike a person's)"
            )
        return _keep_people(lp, keep)

    # -- running -----------------------------------------------------------------------
    def _check(self, depth: np.ndarray | Sequence[np.ndarray], camera: Camera) -> np.ndarray:
        if not isinstance(camera, Camera):
            raise ShapeError(f"camera must be a rposelib Camera, got {type(camera).__name__}")
        if isinstance(depth, (list, tuple)):
            if not depth:
                return np.zeros((0, *camera.shape), np.float32)
            frames = [np.asarray(f) for f in depth]
            for i, f in enumerate(frames):
                # each frame on its own: numpy would promote a uint16 mm frame among floats
                if not np.issubdtype(f.dtype, np.floating) or f.shape != camera.shape:
                    raise ShapeError(
                        f"depth frame {i} has {describe_array(f)}, expected (H, W) = "
                        f"{camera.shape} float32 metres for camera {camera.name!r} (read "
                        "millimetre files with rposelib.datasets.files.read_depth_file)"
                    )
                if f.dtype != frames[0].dtype:
                    raise ShapeError(
                        f"depth frame {i} is {f.dtype} but frame 0 is {frames[0].dtype}; "
                        "expected every frame float32 metres"
                    )
            depth = np.stack(frames)
        d = np.asarray(depth)
        if d.ndim == 2:
            d = d[None]
        if d.ndim != 3 or d.shape[1:] != camera.shape:
            raise ShapeError(
                f"depth has {describe_array(d)}, expected (H, W) or (B, H, W) with "
                f"(H, W) = {camera.shape} for camera {camera.name!r}"
            )
        if not np.issubdtype(d.dtype, np.floating):
            raise ShapeError(
                f"depth has dtype {d.dtype}, expected float32 metres "
                "(read millimetre files with rposelib.datasets.files.read_depth_file)"
            )
        # two reductions see everything: NaN propagates through both, inf and negatives
        # land on an end
        lo, hi = (float(d.min()), float(d.max())) if d.size else (0.0, 0.0)
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0:
            raise ValueRangeError(
                "depth contains NaN, inf or negative values; expected metres >= 0 "
                "(0 = no reading); clean it with rposelib.frames.sanitize_depth"
            )
        if hi >= MAX_DEPTH_M or 0 < hi < MIN_MAX_DEPTH_M:
            looks = "millimetres (divide by 1000)" if hi >= MAX_DEPTH_M else "the wrong units"
            raise ValueRangeError(
                f"depth reaches {hi:.4g} m, outside what a depth sensor measures (readings up to "
                f"{MIN_MAX_DEPTH_M:g}..{MAX_DEPTH_M:g} m); it looks like {looks}: pass float32 "
                "metres, or read files with rposelib.datasets.files.read_depth_file(units=...)"
            )
        return d.astype(np.float32, copy=False)

    def __call__(self, depth: np.ndarray, camera: Camera) -> list[PersonPose3D]:
        """People in one frame.

        Args:
            depth: (H, W) float32 metres, 0 = no reading.
            camera: its intrinsics (``camera.shape == depth.shape``).

        Returns:
            The accepted people (possibly none).
        """
        if np.asarray(depth).ndim != 2:
            raise ShapeError(
                f"Pipeline(depth) takes one (H, W) frame, got {describe_array(np.asarray(depth))}; "
                "use Pipeline.run for a batch"
            )
        return self.run(depth, camera)[0].people

    def run(self, depth: np.ndarray | Sequence[np.ndarray], camera: Camera) -> list[FrameResult]:
        """People in a batch of frames of one camera.

        Args:
            depth: (B, H, W) float32 metres (or a list of (H, W) frames, or one (H, W)).
            camera: their intrinsics.

        Returns:
            One :class:`FrameResult` per frame. Per-stage times of the whole
            batch are in :attr:`last_timings`.
        """
        d = self._check(depth, camera)
        timings = dict.fromkeys(STAGES, 0.0)
        results = [FrameResult() for _ in range(len(d))]
        if len(d) == 0:
            self.last_timings = timings
            return results

        t0 = time.perf_counter()
        heat, pafs = self.detector.predict_maps(d)
        t1 = time.perf_counter()
        det = self.detector
        kps = [
            group(h, p, det.stride, det.input_scale, det.params)
            for h, p in zip(heat, pafs, strict=True)
        ]
        t2 = time.perf_counter()
        timings["cnn"], timings["grouping"] = t1 - t0, t2 - t1

        counts = [len(k) for k in kps]
        for r, n in zip(results, counts, strict=True):
            r.num_detections = n
        if sum(counts) == 0:
            self.last_timings = timings
            return results
        keypoints = np.concatenate([k for k in kps if len(k)]).astype(np.float32)
        frame_index = np.repeat(np.arange(len(d)), counts)

        t0 = time.perf_counter()
        lp = lift_people(
            keypoints,
            d,
            camera,
            self.prior,
            self.mode,
            frame_index=frame_index,
            **self.lift_options.as_kwargs(),
        )
        if self.person_score is not None and lp.num_people:
            lp = self._score_people(lp, keypoints)
        t1 = time.perf_counter()
        timings["lifting"] = t1 - t0

        lifted = lp.points.astype(np.float32)
        if self.regressor is not None and len(lifted):
            conf = lp.confidence if self.regressor.config.channels == 4 else None
            with torch.inference_mode():
                poses = self.regressor.predict(lifted, conf)
        else:
            poses = lifted.copy()
        timings["regressor"] = time.perf_counter() - t1
        if not np.all(np.isfinite(poses)):  # defensive: the contract is no NaN out
            raise ValueRangeError("the regressor produced non-finite joints; check its checkpoint")

        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        for k in range(lp.num_people):
            row = int(lp.indices[k])
            f = int(frame_index[row])
            kp = keypoints[row]
            uv = kp[:, :2].copy()
            missing = lp.recovered[k] & (lifted[k, :, 2] > 0)
            if missing.any():
                uv[missing] = camera.project(lifted[k, missing])[0]
            results[f].people.append(
                PersonPose3D(
                    joints3d=poses[k],
                    joints2d=uv,
                    scores=kp[:, 2].copy(),
                    lifted=lifted[k],
                    recovered=lp.recovered[k].copy(),
                    depth_recovered=lp.depth_recovered[k].copy(),
                    confidence=lp.confidence[k].copy(),
                )
            )
        for row, reason in lp.rejected:
            f = int(frame_index[row])
            results[f].rejected.append((int(row - starts[f]), reason))
        self.last_timings = timings
        return results

    def track(
        self,
        frames: Iterable[np.ndarray | Frame],
        camera: Camera | None = None,
        *,
        fps: float = 30.0,
        tracker: Tracker | TrackerConfig | None = None,
        batch_size: int = 1,
    ) -> Iterator[FrameResult]:
        """People in a stream of frames, with identities kept over time.

        Frames are read lazily and run ``batch_size`` at a time (1 = lowest latency;
        larger batches keep both cores busy offline); each result is yielded as soon
        as its batch is done.

        Args:
            frames: depth arrays (H, W) float32 metres, or :class:`rposelib.frames.Frame`
                records (their camera and time stamp are used: ``meta["time_s"]`` or
                ``meta["timestamp_ms"]``).
            camera: the intrinsics of depth arrays (required for them; a Frame's own
                camera must equal it when both are given).
            fps: frame rate for frames without a time stamp (frame ``i`` at ``i / fps`` s).
            tracker: a :class:`~rposelib.pose3d.tracking.Tracker` (its state carries on),
                a :class:`~rposelib.pose3d.tracking.TrackerConfig`, or None for the
                defaults (with One-Euro smoothing).
            batch_size: frames per CNN batch.

        Yields:
            One :class:`FrameResult` per frame, in order, with ``index``, ``timestamp``,
            ``timings`` (this frame's share of each stage plus ``"tracking"``) and each
            person's ``track_id`` (and ``joints3d_raw`` when smoothing is on).
        """
        if not (np.isfinite(fps) and fps > 0):
            raise ValueRangeError(f"fps must be > 0, got {fps!r}")
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueRangeError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        if tracker is None or isinstance(tracker, TrackerConfig):
            tracker = Tracker(tracker)
        if not isinstance(tracker, Tracker):
            raise ConfigError(
                f"tracker must be a Tracker, a TrackerConfig or None, got {type(tracker).__name__}"
            )
        smooth = tracker.config.smoothing is not None
        buf: list[tuple[int, np.ndarray, Camera, float]] = []

        def flush() -> Iterator[FrameResult]:
            cam = buf[0][2]
            results = self.run([b[1] for b in buf], cam)
            share = {k: v / len(buf) for k, v in self.last_timings.items()}
            for (i, _, _, ts), res in zip(buf, results, strict=True):
                t0 = time.perf_counter()
                poses = res.joints3d()
                upd = tracker.update(poses, ts)
                for k, person in enumerate(res.people):
                    person.track_id = int(upd.track_ids[k])
                    if smooth:
                        person.joints3d_raw = person.joints3d
                        person.joints3d = upd.poses[k]
                res.index, res.timestamp = i, ts
                res.timings = {**share, "tracking": time.perf_counter() - t0}
                yield res
            buf.clear()

        for i, item in enumerate(frames):
            if isinstance(item, Frame):
                cam = item.camera
                if camera is not None and _intrinsics(camera) != _intrinsics(cam):
                    raise ShapeError(
                        f"frame {i} has camera {cam.name!r} but track() was given "
                        f"{camera.name!r}; pass camera=None to use each frame's own"
                    )
                depth = item.depth
                ts = _timestamp(item.meta, i, fps)
            else:
                if camera is None:
                    raise ConfigError(
                        "track() got depth arrays without a camera; pass camera=Camera(...)"
                    )
                cam, depth, ts = camera, item, i / fps
            if buf and (cam != buf[0][2] or len(buf) >= batch_size):
                yield from flush()
            buf.append((i, depth, cam, ts))
        if buf:
            yield from flush()


def _has_int8_engine() -> bool:
    """Whether this torch build has a quantised CPU engine for int8 linear layers."""
    return any(e in torch.backends.quantized.supported_engines for e in ("x86", "fbgemm"))


def _intrinsics(cam: Camera) -> tuple[float, ...]:
    return (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height)


def _timestamp(meta: dict, index: int, fps: float) -> float:
    """A frame's time stamp, seconds: ``time_s``, else ``timestamp_ms`` / 1000, else index / fps."""
    if meta.get("time_s") is not None:
        return float(meta["time_s"])
    if meta.get("timestamp_ms") is not None:
        return float(meta["timestamp_ms"]) / 1000.0
    return index / fps

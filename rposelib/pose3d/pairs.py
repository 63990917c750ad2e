"""Training and test pairs for the 3D regressor: (lifted pose, true pose).

The paper trains the regressor on what it will see at test time: the 2D
*detections* of the pose CNN on the training frames, lifted with depth and
completed by the limb prior. This module turns frames plus a *keypoint source*
into such pairs, and caches them on disk.

A keypoint source is any object with

* ``name: str`` and ``config() -> dict`` (what identifies its output, for the cache key);
* ``__call__(frames: Sequence[Frame]) -> list[np.ndarray]``: per frame the
  ``(P_i, J, 3) float32`` keypoints ``u, v, score`` (score 0 = not detected).

Two are provided: :class:`NoisyGroundTruth2D` (projected ground-truth joints
with pixel noise, occluded joints dropped, a few random drop-outs: a stand-in
for a detector) and :class:`DetectorSource` (wraps a 2D detector such as
``rposelib.pose2d.detector.Detector``).

Lifting uses :func:`rposelib.pose3d.people.lift_people` with ``lift_options``
(:class:`rposelib.pose3d.lifting.LiftOptions`; None = ``LiftOptions()``, the
library's default, which adds one guard the paper does not have: a depth
reading more than ``max_gap`` metres from the person's median depth is treated
as a hole, so the limb prior or the window search fills that joint instead;
``LiftOptions.plain()`` is the paper's plain lifting). The options are part of
every cache key and are recorded with the regressors trained on the pairs, so
the pipeline lifts the way its regressor was trained.

:func:`make_source` picks a keypoint source (the shipped detector when there is
one, else the noisy ground truth), :func:`source_for` rebuilds the one a
regressor's record names.

Each lifted person is matched to the ground truth of its frame with
:func:`rposelib.metrics.match_people` (mean joint distance, gate 0.5 m), so a
source does not need to know which person it found. Unmatched lifted people are
kept (``match == -1``): they are false detections for evaluation and are
ignored for training.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from rposelib.config import DATA_DIR
from rposelib.errors import (
    ConfigError,
    DataFormatError,
    ShapeError,
    ValueRangeError,
    describe_array,
)
from rposelib.frames import Frame
from rposelib.metrics import match_people
from rposelib.pose2d.detector import DEFAULT_CHECKPOINT, Detector
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.people import lift_people
from rposelib.pose3d.prior import LimbPrior
from rposelib.skeleton import NUM_JOINTS, SPINE_JOINTS

log = logging.getLogger(__name__)
#: Suffix of the temporary file :meth:`LiftedSet.save` writes before renaming it.
TMP_SUFFIX = ".tmp.npz"
#: Age (seconds) after which a temporary cache file counts as left by a stopped writer.
STALE_TMP_S = 600.0

__all__ = [
    "KeypointSource",
    "NoisyGroundTruth2D",
    "DetectorSource",
    "LiftedSet",
    "build_lifted_set",
    "frames_fingerprint",
    "cached_lifted_set",
    "prior_fingerprint",
    "code_fingerprint",
    "fingerprint_files",
    "fit_prior_from_frames",
    "PAIRS_VERSION",
    "make_source",
    "source_for",
    "find_detector",
]

#: Bumped when the pair layout or the matching changes (invalidates caches).
PAIRS_VERSION = 1


class KeypointSource(Protocol):
    """Produces 2D keypoints for frames (see the module docstring)."""

    name: str

    def config(self) -> dict[str, Any]: ...

    def __call__(self, frames: Sequence[Frame]) -> list[np.ndarray]: ...


@dataclass
class NoisyGroundTruth2D:
    """Ground-truth 2D joints made detector-like.

    Per joint: Gaussian pixel noise of ``pixel_sigma`` (``occluded_sigma`` for
    occluded joints that are kept), an occluded joint is dropped with probability
    ``drop_occluded``, a visible one with ``drop_visible``, and both are multiplied
    by ``spine_drop_factor`` for the Neck and the Torso (a bottom-up CNN finds the
    spine from the whole silhouette even when an arm covers it; without this most
    rejected people would be rejected for a missed torso); joints outside the
    image are dropped. Scores of kept joints are drawn uniformly in
    ``score_range`` (lower for occluded ones). Deterministic given ``seed`` and
    the frame order.
    """

    pixel_sigma: float = 1.5
    occluded_sigma: float = 4.0
    drop_occluded: float = 0.3
    drop_visible: float = 0.02
    spine_drop_factor: float = 0.2
    score_range: tuple[float, float] = (0.5, 1.0)
    seed: int = 0
    name: str = "noisy_gt2d"

    def config(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def __call__(self, frames: Sequence[Frame]) -> list[np.ndarray]:
        # seeded by the source's seed and the frames' content: deterministic, and
        # different chunks of a generated set get different noise
        tag = int(frames_fingerprint(frames)[:8], 16) if len(frames) else 0
        rng = np.random.default_rng([int(self.seed), tag])
        out = []
        for fr in frames:
            uv = fr.joints2d().astype(np.float64)  # (P, J, 2)
            vis = fr.visible()
            P = uv.shape[0]
            sigma = np.where(vis, self.pixel_sigma, self.occluded_sigma)[..., None]
            uv = uv + rng.normal(size=uv.shape) * sigma
            drop_p = np.where(vis, self.drop_visible, self.drop_occluded).astype(np.float64)
            drop_p[:, list(SPINE_JOINTS)] *= self.spine_drop_factor
            keep = rng.random((P, NUM_JOINTS)) >= drop_p
            keep &= fr.camera.contains(uv, margin=0.5)
            lo, hi = self.score_range
            score = rng.uniform(lo, hi, (P, NUM_JOINTS))
            score = np.where(vis, score, 0.5 * score)
            kp = np.concatenate([uv, np.where(keep, score, 0.0)[..., None]], axis=-1)
            kp[~keep, :2] = 0.0
            out.append(kp.astype(np.float32))
        return out


class DetectorSource:
    """Wrap a 2D detector ``detector(depth (B, H, W)) -> list[(P_i, J, 3)]``.

    Args:
        detector: the callable (e.g. ``Detector.from_checkpoint(path)``).
        name: label used in tables and the cache key.
        identity: what identifies the detector's weights (e.g. the checkpoint's
            sha256); part of the cache key.
        batch_size: frames per call.
    """

    def __init__(
        self,
        detector: Callable[[np.ndarray], list[np.ndarray]],
        name: str = "detector",
        identity: str = "",
        batch_size: int = 16,
    ) -> None:
        self.detector = detector
        self.name = name
        self.identity = identity
        self.batch_size = int(batch_size)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, batch_size: int = 16) -> DetectorSource:
        """Load ``rposelib.pose2d.detector.Detector`` from a checkpoint file."""

        path = Path(path)
        sha = hashlib.sha256(path.read_bytes()).hexdigest()
        return cls(
            Detector.from_checkpoint(path), name=path.stem, identity=sha, batch_size=batch_size
        )

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "identity": self.identity}

    def __call__(self, frames: Sequence[Frame]) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for s in range(0, len(frames), self.batch_size):
            chunk = frames[s : s + self.batch_size]
            by_shape: dict[tuple[int, int], list[int]] = {}
            for i, f in enumerate(chunk):
                by_shape.setdefault(f.depth.shape, []).append(i)
            res: list[np.ndarray | None] = [None] * len(chunk)
            for idx in by_shape.values():
                depth = np.stack([chunk[i].depth for i in idx])
                kps = self.detector(depth)
                for i, k in zip(idx, kps, strict=True):
                    res[i] = np.asarray(k, dtype=np.float32).reshape(-1, NUM_JOINTS, 3)
            out.extend(r for r in res if r is not None)
        return out


@dataclass
class LiftedSet:
    """Lifted people of a set of frames, matched to the ground truth.

    Attributes:
        lifted: (N, J, 3) float32 metres, camera frame: lifted (and recovered) poses.
        conf: (N, J) float32, 2D score per joint (0.1 for recovered joints).
        detected: (N, J) bool, the joint was detected in 2D.
        recovered: (N, J) bool, the joint was filled by the prior (or the dummy).
        frame: (N,) int64 frame index of each lifted person.
        match: (N,) int64 index into the ground-truth arrays, -1 for a false detection.
        gt: (G, J, 3) float32 metres, every ground-truth person of the frames.
        gt_valid: (G, J) bool.
        gt_frame: (G,) int64 frame index of each ground-truth person.
        n_frames: number of frames.
        info: provenance (source config, lifting mode, counts).
    """

    lifted: np.ndarray
    conf: np.ndarray
    detected: np.ndarray
    recovered: np.ndarray
    frame: np.ndarray
    match: np.ndarray
    gt: np.ndarray
    gt_valid: np.ndarray
    gt_frame: np.ndarray
    n_frames: int
    info: dict[str, Any]

    _ARRAYS = (
        "lifted",
        "conf",
        "detected",
        "recovered",
        "frame",
        "match",
        "gt",
        "gt_valid",
        "gt_frame",
    )

    def __len__(self) -> int:
        return int(self.lifted.shape[0])

    # -- training view ------------------------------------------------------------------
    def pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Matched pairs for training: lifted (M, J, 3), conf (M, J), target (M, J, 3),
        valid (M, J) bool."""
        m = self.match >= 0
        return (self.lifted[m], self.conf[m], self.gt[self.match[m]], self.gt_valid[self.match[m]])

    # -- evaluation view ----------------------------------------------------------------
    def per_frame(self, poses: np.ndarray | None = None) -> tuple[list, list, list]:
        """Group poses by frame for :func:`rposelib.metrics.evaluate_frames`.

        Args:
            poses: (N, J, 3) predictions aligned with :attr:`lifted` (default: the lifted
                poses themselves, the lifted-only baseline).

        Returns:
            preds, gts, gt_valid: lists of length ``n_frames``.
        """
        poses = self.lifted if poses is None else np.asarray(poses)
        if poses.shape != self.lifted.shape:
            raise ShapeError(f"poses have {describe_array(poses)}, expected {self.lifted.shape}")
        order = np.argsort(self.frame, kind="stable")
        splits = np.searchsorted(self.frame[order], np.arange(1, self.n_frames))
        preds = np.split(poses[order], splits)
        gorder = np.argsort(self.gt_frame, kind="stable")
        gsplits = np.searchsorted(self.gt_frame[gorder], np.arange(1, self.n_frames))
        return preds, np.split(self.gt[gorder], gsplits), np.split(self.gt_valid[gorder], gsplits)

    # -- io ----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write an ``.npz`` (atomically)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=TMP_SUFFIX, dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez_compressed(
                    fh,
                    **{k: getattr(self, k) for k in self._ARRAYS},
                    n_frames=np.int64(self.n_frames),
                    info=np.asarray(json.dumps(self.info, sort_keys=True, default=str)),
                )
            os.chmod(tmp, 0o644)  # mkstemp makes it private; a cache is readable like data
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> LiftedSet:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in (*cls._ARRAYS, "n_frames", "info") if k not in z]
                if missing:
                    raise DataFormatError(f"{path} lacks arrays {missing}")
                d = {k: z[k] for k in cls._ARRAYS}
                return cls(**d, n_frames=int(z["n_frames"]), info=json.loads(str(z["info"])))
        except DataFormatError:
            raise
        except Exception as exc:  # noqa: BLE001 - zipfile, zlib, EOF, ...: all mean damaged
            first = (str(exc).strip().splitlines() or [""])[0][:200]
            raise DataFormatError(
                f"{path} is not a readable lifted-pairs .npz ({type(exc).__name__}: {first})"
            ) from None

    @classmethod
    def concatenate(cls, sets: Sequence[LiftedSet]) -> LiftedSet:
        """Join sets of disjoint frames (frame and ground-truth indices are offset)."""
        if not sets:
            raise ValueRangeError("cannot concatenate zero lifted sets")
        f_off = np.cumsum([0] + [s.n_frames for s in sets])[:-1]
        g_off = np.cumsum([0] + [len(s.gt) for s in sets])[:-1]
        cat = lambda k: np.concatenate([getattr(s, k) for s in sets])  # noqa: E731
        match = np.concatenate(
            [np.where(s.match >= 0, s.match + o, -1) for s, o in zip(sets, g_off, strict=True)]
        )
        info = dict(sets[0].info)
        for k in ("n_detected_people", "n_people", "n_gt", "n_matched"):
            info[k] = int(sum(int(s.info.get(k, 0)) for s in sets))
        return cls(
            lifted=cat("lifted"),
            conf=cat("conf"),
            detected=cat("detected"),
            recovered=cat("recovered"),
            frame=np.concatenate([s.frame + o for s, o in zip(sets, f_off, strict=True)]),
            match=match.astype(np.int64),
            gt=cat("gt"),
            gt_valid=cat("gt_valid"),
            gt_frame=np.concatenate([s.gt_frame + o for s, o in zip(sets, f_off, strict=True)]),
            n_frames=int(sum(s.n_frames for s in sets)),
            info=info,
        )


def _lifted_fields(lp: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(points, confidence, detected, recovered) of a ``LiftedPeople``."""
    pts = np.asarray(lp.points, dtype=np.float32).reshape(-1, NUM_JOINTS, 3)
    conf = np.asarray(lp.confidence, dtype=np.float32).reshape(-1, NUM_JOINTS)
    det = np.asarray(lp.detected, dtype=bool).reshape(-1, NUM_JOINTS)
    rec = np.asarray(lp.recovered, dtype=bool).reshape(-1, NUM_JOINTS)
    return pts, conf, det, rec


def build_lifted_set(
    frames: Sequence[Frame],
    source: KeypointSource,
    prior: Any,
    mode: str = "prior",
    gate: float = 0.5,
    progress: bool = True,
    keypoints: Sequence[np.ndarray] | None = None,
    lift_options: LiftOptions | dict[str, Any] | None = None,
) -> LiftedSet:
    """Detect, lift and match every person of ``frames``.

    Args:
        frames: the frames (with ground truth).
        source: a keypoint source (see the module docstring).
        prior: a fitted ``rposelib.pose3d.prior.LimbPrior`` (used when ``mode == "prior"``).
        mode: ``"prior"`` (missed joints from the limb prior) or ``"dummy"`` (R-Pose⁻).
        gate: matching gate, metres.
        progress: show a tqdm bar.
        keypoints: the source's output for ``frames`` if already computed (then the
            source is not called; it still names the set).
        lift_options: how to lift (:class:`rposelib.pose3d.lifting.LiftOptions`;
            None = ``LiftOptions()``, a dict = a record, see ``LiftOptions.from_record``).

    Returns:
        The :class:`LiftedSet`.
    """
    if mode not in ("prior", "dummy"):
        raise ValueRangeError(f"lifting mode must be 'prior' or 'dummy', got {mode!r}")
    opts = LiftOptions.coerce(lift_options).as_kwargs()
    if keypoints is None:
        keypoints = source(frames)
    if len(keypoints) != len(frames):
        raise ShapeError(f"keypoint source returned {len(keypoints)} frames for {len(frames)}")
    J = NUM_JOINTS
    n_in = int(sum(len(k) for k in keypoints))
    cams = {repr(f.camera.to_dict()) for f in frames}
    pts = np.zeros((0, J, 3), np.float32)
    conf = np.zeros((0, J), np.float32)
    det = rec = np.zeros((0, J), bool)
    pframe = np.zeros(0, np.int64)
    if n_in and len(cams) == 1:
        # one batched call: every person of every frame, with its frame index
        kp_all = np.concatenate([np.asarray(k, np.float32).reshape(-1, J, 3) for k in keypoints])
        fi = np.concatenate([np.full(len(k), i, np.int64) for i, k in enumerate(keypoints)])
        depth = np.stack([f.depth for f in frames])
        lp = lift_people(kp_all, depth, frames[0].camera, prior, mode=mode, frame_index=fi, **opts)
        pts, conf, det, rec = _lifted_fields(lp)
        pframe = np.asarray(lp.frame_index, np.int64)
    elif n_in:
        parts = []
        for i, (fr, kp) in enumerate(zip(frames, keypoints, strict=True)):
            if len(kp):
                lp = lift_people(kp, fr.depth, fr.camera, prior, mode=mode, **opts)
                parts.append((*_lifted_fields(lp), np.full(lp.num_people, i, np.int64)))
        if parts:
            pts, conf, det, rec, pframe = (np.concatenate(x) for x in zip(*parts, strict=True))
    order = np.argsort(pframe, kind="stable")
    pts, conf, det, rec, pframe = pts[order], conf[order], det[order], rec[order], pframe[order]
    L: dict[str, list] = {"match": []}
    G: dict[str, list] = {k: [] for k in ("gt", "valid", "frame")}
    starts = np.searchsorted(pframe, np.arange(len(frames) + 1))
    n_gt = 0
    it = tqdm(range(len(frames)), desc=f"match ({mode})", disable=not progress, leave=False)
    for i in it:
        fr = frames[i]
        gt, gv = fr.joints3d(), fr.valid()
        G["gt"].append(gt)
        G["valid"].append(gv)
        G["frame"].append(np.full(len(gt), i, np.int64))
        sl = slice(starts[i], starts[i + 1])
        p_i = pts[sl]
        match = np.full(len(p_i), -1, np.int64)
        if len(p_i) and len(gt):
            # match on the joints actually lifted (not the prior's or the dummy's fill)
            m = match_people(p_i, gt, pred_valid=~rec[sl], gt_valid=gv, gate=gate)
            match[m.pairs[:, 0]] = m.pairs[:, 1] + n_gt
        n_gt += len(gt)
        L["match"].append(match)
    cat = lambda xs, shape, dt: (  # noqa: E731
        np.concatenate(xs).astype(dt) if xs else np.zeros((0, *shape), dt)
    )
    out = LiftedSet(
        lifted=pts.astype(np.float32),
        conf=conf.astype(np.float32),
        detected=det.astype(bool),
        recovered=rec.astype(bool),
        frame=pframe.astype(np.int64),
        match=cat(L["match"], (), np.int64),
        gt=cat(G["gt"], (J, 3), np.float32),
        gt_valid=cat(G["valid"], (J,), bool),
        gt_frame=cat(G["frame"], (), np.int64),
        n_frames=len(frames),
        info={
            "source": source.name,
            "source_config": source.config(),
            "mode": mode,
            "gate": gate,
            "lift_options": opts,
        },
    )
    out.info.update(
        n_detected_people=int(n_in),
        n_people=len(out),
        n_gt=int(len(out.gt)),
        n_matched=int((out.match >= 0).sum()),
    )
    return out


# -- caching ---------------------------------------------------------------------------------


def frames_fingerprint(frames: Sequence[Frame]) -> str:
    """A content hash of frames (their ground-truth joints and a strided depth sample)."""
    h = hashlib.sha256()
    for f in frames:
        h.update(np.ascontiguousarray(f.depth[::7, ::7]).tobytes())
        h.update(np.ascontiguousarray(f.joints3d()).tobytes())
        h.update(repr(f.camera.to_dict()).encode())
    return h.hexdigest()[:16]


def prior_fingerprint(prior: Any) -> str:
    """A content hash of a prior's fitted arrays (None hashes to ``"none"``).

    For a dataclass (``LimbPrior``) only its fields count, so caches survive changes to
    private derived attributes; otherwise every numeric attribute.
    """

    if prior is None:
        return "none"
    h = hashlib.sha256(type(prior).__name__.encode())
    if dataclasses.is_dataclass(prior):
        items = [(f.name, getattr(prior, f.name)) for f in dataclasses.fields(prior)]
    else:
        items = sorted(vars(prior).items())
    for k, v in items:
        if isinstance(v, np.ndarray):
            h.update(k.encode())
            h.update(np.ascontiguousarray(v).tobytes())
        elif hasattr(v, "numpy"):
            h.update(k.encode())
            h.update(np.ascontiguousarray(v.numpy()).tobytes())
    return h.hexdigest()[:16]


def fingerprint_files() -> list[Path]:
    """The library files a lifted set depends on: the generator, lifting, people, prior, pairs."""
    pkg = Path(__file__).resolve().parent.parent  # rposelib/
    names = (
        "pose3d/lifting.py",
        "pose3d/people.py",
        "pose3d/prior.py",
        "pose3d/pairs.py",
        "frames.py",
        "camera.py",
        "skeleton.py",
    )
    return sorted((pkg / "synth").glob("*.py")) + [pkg / n for n in names]


def code_fingerprint() -> str:
    """Hash of the library code that makes a lifted set (:func:`fingerprint_files`).

    Part of every cache key, so a change to the generator or the lifting never serves
    stale pairs.
    """
    h = hashlib.sha256()
    for f in fingerprint_files():
        if f.is_file():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def remove_stale_temporaries(folder: str | os.PathLike, min_age_s: float = STALE_TMP_S) -> int:
    """Delete the ``.*.tmp.npz`` files a stopped :meth:`LiftedSet.save` left in ``folder``.

    Only files older than ``min_age_s`` go (a younger one may be another
    process's write in progress). Returns how many were removed (each is logged).
    """
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    now = time.time()
    n = 0
    for tmp in folder.glob(f".*{TMP_SUFFIX}"):
        try:
            if now - tmp.stat().st_mtime >= min_age_s:
                tmp.unlink()
                log.info("removed %s, left by a stopped cache writer", tmp)
                n += 1
        except OSError:
            continue
    return n


def cache_key(parts: dict[str, Any]) -> str:
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def cached_lifted_set(
    cache_dir: str | os.PathLike,
    key_parts: dict[str, Any],
    build: Callable[[], LiftedSet],
    label: str = "pairs",
) -> tuple[LiftedSet, Path]:
    """Load ``<cache_dir>/<label>-<hash(key_parts)>.npz`` or build and save it."""
    parts = {"version": PAIRS_VERSION, "code": code_fingerprint(), **key_parts}
    path = Path(cache_dir) / f"{label}-{cache_key(parts)}.npz"
    remove_stale_temporaries(path.parent)
    if path.is_file():
        try:
            return LiftedSet.load(path), path
        except DataFormatError as exc:
            # a cache is only a shortcut: a damaged one (a stopped writer, a full disk) is rebuilt
            log.warning("pair cache %s is unreadable (%s); rebuilding it", path, exc)
            path.unlink(missing_ok=True)
    ls = build()
    ls.info["key"] = parts
    ls.save(path)
    return ls, path


def fit_prior_from_frames(frames: Sequence[Frame]) -> Any:
    """Fit a :class:`rposelib.pose3d.prior.LimbPrior` on the ground-truth poses of ``frames``."""
    poses = np.concatenate([f.joints3d() for f in frames])
    valid = np.concatenate([f.valid() for f in frames])
    return LimbPrior.fit(poses, valid)


#: Default location of the pretrained MPM detector (issue 3b); used when it exists.
DEFAULT_DETECTOR_GLOB = "pose2d/mpm*.pt"


def find_detector(data_dir: str | os.PathLike | None = None) -> Path | None:
    """The shipped 2D detector checkpoint, or None.

    :data:`~rposelib.pose2d.detector.DEFAULT_CHECKPOINT` (the one the pipeline
    runs) when it exists (another ``mpm*.pt`` beside it, such as an
    experimental fine-tune, is never picked for it), else the first
    ``data/pose2d/mpm*.pt`` by name.
    """

    root = Path(data_dir or DATA_DIR)
    if (root / DEFAULT_CHECKPOINT).is_file():
        return root / DEFAULT_CHECKPOINT
    hits = sorted(root.glob(DEFAULT_DETECTOR_GLOB))
    return hits[0] if hits else None


def make_source(kind: str = "auto", detector: str | os.PathLike | None = None, seed: int = 0):
    """A keypoint source for :mod:`rposelib.pose3d.pairs`.

    Args:
        kind: ``"detector"`` (the pretrained 2D CNN), ``"gt"`` (noisy ground truth,
            :class:`rposelib.pose3d.pairs.NoisyGroundTruth2D`) or ``"auto"`` (the detector when
            its checkpoint exists, else noisy ground truth).
        detector: checkpoint path (default :func:`find_detector`).
        seed: seed of the noisy ground-truth source.
    """

    if kind not in ("auto", "detector", "gt"):
        raise ConfigError(f"unknown keypoint source {kind!r}; expected auto, detector or gt")
    path = Path(detector) if detector else find_detector()
    if kind == "gt" or (kind == "auto" and path is None):
        return NoisyGroundTruth2D(seed=seed)
    if path is None or not path.is_file():
        raise ConfigError(
            f"no 2D detector checkpoint found (looked for {detector or DEFAULT_DETECTOR_GLOB} "
            "under data/); train one with `rpose train2d` or use --keypoints gt"
        )
    return DetectorSource.from_checkpoint(path)


def source_for(trained_on: dict[str, Any] | None, seed: int = 0):
    """The keypoint source a regressor was trained with (its checkpoint's ``trained_on``).

    ``noisy_gt2d`` gives :class:`rposelib.pose3d.pairs.NoisyGroundTruth2D`; any other name the
    detector checkpoint ``data/pose2d/<name>.pt`` (or the default detector).
    """

    name = (trained_on or {}).get("source", "noisy_gt2d")
    if name == "noisy_gt2d":
        return make_source("gt", seed=seed)
    path = DATA_DIR / "pose2d" / f"{name}.pt"
    return make_source("detector", path if path.is_file() else None, seed=seed)

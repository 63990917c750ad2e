"""Where the lifting error comes from: the measurements of notebook 02.

Lifting (:mod:`rposelib.pose3d.lifting`) puts a 2D landmark on the body
*surface* the sensor sees; the true joint sits inside the body, behind it on
the same viewing ray. These helpers measure that error on frames with exact
ground truth, one source at a time:

* :func:`split_along_ray`: the error vector split into its part along the
  joint's viewing ray and the rest (the paper's Fig. 3c: almost all of it is
  along the ray);
* :func:`depth_offset` and :func:`mean_by_joint`: how far the surface lies in
  front of each joint;
* :func:`pixel_noise_source` and :func:`noise_sweep`: 2D noise of a given
  size, with and without the ``max_gap`` guard;
* :func:`punch_holes` and :func:`hole_sweep`: extra sensor holes and the
  missing-depth recovery;
* :func:`errors_by_depth_source`: the error by where a joint's depth came from;
* :func:`keypoints_with_progress` and :func:`matched_lift_errors`: a keypoint
  source (e.g. the 2D detector) on many frames, and the error of what it found;
* :func:`person_points` and :func:`surface_slice`: the depth pixels of one
  person, all of them or those around one joint's row (the picture of the
  surface arc and the joint inside it).

Units: metres for every array; summary rows say ``_cm`` where they hold
centimetres. Everything takes the outputs of
:func:`rposelib.pose3d.lifting.lift_ground_truth` (a
:class:`~rposelib.pose3d.lifting.GroundTruthLift`: one row per ground-truth
person, aligned with the frames' people) or a
:class:`~rposelib.pose3d.pairs.LiftedSet`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from tqdm import tqdm

from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.frames import Frame
from rposelib.pose3d.lifting import GroundTruthLift, LiftResult, lift_ground_truth
from rposelib.pose3d.pairs import KeypointSource, LiftedSet, NoisyGroundTruth2D
from rposelib.skeleton import NUM_JOINTS

__all__ = [
    "lift_errors",
    "direct_visible",
    "RaySplit",
    "split_along_ray",
    "depth_offset",
    "mean_by_joint",
    "pixel_noise_source",
    "NoiseRow",
    "noise_sweep",
    "punch_holes",
    "HoleRow",
    "hole_sweep",
    "errors_by_depth_source",
    "keypoints_with_progress",
    "matched_lift_errors",
    "person_points",
    "surface_slice",
]


def _per_joint(a: np.ndarray, name: str, dtype=None) -> np.ndarray:
    arr = np.asarray(a) if dtype is None else np.asarray(a, dtype=dtype)
    if arr.ndim != 2 or arr.shape[1] != NUM_JOINTS:
        raise ShapeError(f"{name} has {describe_array(arr)}, expected (N, {NUM_JOINTS})")
    return arr


# -- the error of a lifted joint ---------------------------------------------------------------


def lift_errors(res: GroundTruthLift) -> np.ndarray:
    """3D error of every lifted joint.

    Args:
        res: lifted ground-truth people (:func:`rposelib.pose3d.lifting.lift_ground_truth`).

    Returns:
        (N, J) float64 metres, ``|lifted - true|``; NaN where the joint was not
        lifted (not detected, or no depth found).
    """
    return np.linalg.norm(res.error, axis=-1)


def direct_visible(res: GroundTruthLift) -> np.ndarray:
    """(N, J) bool: visible joints lifted with the depth read at their own pixel.

    The clean case of the surface-versus-joint picture: no occluder in front, no
    hole filled from the neighbourhood.
    """
    return res.available & res.visible & (res.depth_source == 1)


@dataclass(frozen=True)
class RaySplit:
    """Lifting errors split along / across each joint's viewing ray.

    Attributes:
        along: (N, J) float64 metres, signed component of ``lifted - true`` along
            the unit ray from the camera centre through the true joint (negative:
            the lifted point is nearer to the camera than the joint).
        across: (N, J) float64 metres, length of the rest of the error vector.
        mask: (N, J) bool, the entries the summaries below average over.
    """

    along: np.ndarray
    across: np.ndarray
    mask: np.ndarray

    @property
    def mean_abs_along(self) -> float:
        """Mean ``|along|`` over :attr:`mask`, metres (NaN for an empty mask)."""
        return float(np.abs(self.along[self.mask]).mean()) if self.mask.any() else float("nan")

    @property
    def mean_across(self) -> float:
        """Mean ``across`` over :attr:`mask`, metres (NaN for an empty mask)."""
        return float(self.across[self.mask].mean()) if self.mask.any() else float("nan")

    @property
    def share_along(self) -> float:
        """Share of the summed squared error that lies along the ray, in [0, 1]."""
        a2 = float((self.along[self.mask] ** 2).sum())
        c2 = float((self.across[self.mask] ** 2).sum())
        return a2 / (a2 + c2) if a2 + c2 > 0 else float("nan")


def split_along_ray(res: GroundTruthLift, mask: np.ndarray | None = None) -> RaySplit:
    """Split each lifting error into its part along the joint's viewing ray and the rest.

    With exact 2D the lifted point lies on the joint's own ray, so the error is
    entirely along it; 2D noise moves the pixel and adds a lateral part.

    Args:
        res: lifted ground-truth people.
        mask: (N, J) bool entries to summarise (default :func:`direct_visible`);
            joints that were not lifted are always left out.

    Returns:
        :class:`RaySplit`.
    """
    m = direct_visible(res) if mask is None else _per_joint(mask, "mask", bool)
    if m.shape != res.available.shape:
        raise ShapeError(f"mask has shape {m.shape}, expected {res.available.shape}")
    gt = np.asarray(res.gt, np.float64)
    norm = np.linalg.norm(gt, axis=-1, keepdims=True)
    ray = gt / np.where(norm > 0, norm, 1.0)
    e = np.nan_to_num(res.error)
    along = np.einsum("njk,njk->nj", e, ray)
    across = np.linalg.norm(e - along[..., None] * ray, axis=-1)
    return RaySplit(along=along, across=across, mask=m & res.available)


def depth_offset(res: GroundTruthLift) -> np.ndarray:
    """How far the lifted point lies in front of the joint: ``true z - lifted z``.

    Returns:
        (N, J) float64 metres (positive: the surface is nearer to the camera than
        the joint); NaN where the joint was not lifted.
    """
    return -res.error[..., 2]


def mean_by_joint(values: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Mean of per-joint values over people, joint by joint.

    Args:
        values: (N, J) any unit; NaN entries are left out.
        mask: (N, J) bool, the entries to average (default all).

    Returns:
        (J,) float64, NaN for a joint with no selected finite entry.
    """
    v = _per_joint(values, "values", np.float64)
    m = np.isfinite(v)
    if mask is not None:
        sel = _per_joint(mask, "mask", bool)
        if sel.shape != v.shape:
            raise ShapeError(f"mask has shape {sel.shape}, expected {v.shape}")
        m &= sel
    n = m.sum(axis=0)
    s = np.where(m, v, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


# -- 2D noise -------------------------------------------------------------------------------------


def pixel_noise_source(pixel_sigma: float, seed: int = 1) -> NoisyGroundTruth2D:
    """The projected ground-truth joints with Gaussian noise only.

    Every joint inside the image is kept (no drop-outs, occluded joints get the
    same noise as visible ones) with score 1, so that the noise is the only
    difference from the exact projections.

    Args:
        pixel_sigma: standard deviation of the noise, pixels (0 = exact 2D).
        seed: noise seed.
    """
    if not (np.isfinite(pixel_sigma) and pixel_sigma >= 0):
        raise ValueRangeError(f"pixel_sigma must be >= 0 pixels, got {pixel_sigma!r}")
    return NoisyGroundTruth2D(
        pixel_sigma=float(pixel_sigma),
        occluded_sigma=float(pixel_sigma),
        drop_occluded=0.0,
        drop_visible=0.0,
        score_range=(1.0, 1.0),
        seed=int(seed),
    )


@dataclass(frozen=True)
class NoiseRow:
    """Lifting error with 2D noise of one size.

    Attributes:
        pixel_sigma: the 2D noise, pixels.
        max_gap: the lifting guard, metres (None = the paper's plain lifting).
        mean_cm, median_cm, p95_cm: over every lifted joint, centimetres.
        per_joint_cm: (J,) mean per joint, centimetres.
    """

    pixel_sigma: float
    max_gap: float | None
    mean_cm: float
    median_cm: float
    p95_cm: float
    per_joint_cm: np.ndarray


def noise_sweep(
    frames: Sequence[Frame],
    pixel_sigmas: Sequence[float],
    max_gaps: Sequence[float | None] = (None,),
    *,
    window: int = 5,
    seed: int = 1,
    progress: bool = True,
) -> list[NoiseRow]:
    """Lift every ground-truth person with noisy 2D, for each noise level and guard.

    Args:
        frames: frames with ground truth, one camera.
        pixel_sigmas: 2D noise levels, pixels (see :func:`pixel_noise_source`).
        max_gaps: lifting guards to try for each level, metres or None.
        window: first window of the missing-depth search, pixels.
        seed: noise seed (the same noise draws for every guard).
        progress: show a tqdm bar.

    Returns:
        One :class:`NoiseRow` per (sigma, gap), sigma-major.
    """
    rows = []
    for sigma in tqdm(pixel_sigmas, desc="2D noise", disable=not progress, leave=False):
        kps = pixel_noise_source(sigma, seed)(frames)
        for gap in max_gaps:
            e = lift_errors(lift_ground_truth(frames, kps, window=window, max_gap=gap))
            rows.append(
                NoiseRow(
                    pixel_sigma=float(sigma),
                    max_gap=gap,
                    mean_cm=float(np.nanmean(e) * 100),
                    median_cm=float(np.nanmedian(e) * 100),
                    p95_cm=float(np.nanpercentile(e, 95) * 100),
                    per_joint_cm=mean_by_joint(e) * 100,
                )
            )
    return rows


# -- sensor holes ---------------------------------------------------------------------------------


def punch_holes(
    frames: Sequence[Frame], fraction: float, *, blob: int = 7, seed: int = 0
) -> tuple[list[Frame], np.ndarray]:
    """Copies of the frames with extra sensor holes: random square blobs of no reading.

    Blob centres are drawn independently per pixel with the probability that
    makes the blobs cover ``fraction`` of the image on average
    (``1 - (1 - fraction) ** (1 / blob²)``, overlaps included); the pixels they
    cover read 0. Frame ``i`` depends only on ``(seed, i)``.

    Args:
        frames: the frames (not modified).
        fraction: share of the image to cover, in [0, 1).
        blob: side of a blob, pixels.
        seed: random seed.

    Returns:
        frames: the holed copies (same people, camera and meta).
        zero_share: (F,) float64 share of the pixels without a reading in each copy
            (old holes and new).
    """
    if not 0.0 <= fraction < 1.0:
        raise ValueRangeError(f"fraction must be in [0, 1), got {fraction!r}")
    if int(blob) < 1:
        raise ValueRangeError(f"blob must be >= 1 pixel, got {blob!r}")
    p = 1.0 - (1.0 - float(fraction)) ** (1.0 / int(blob) ** 2)
    out, zero = [], []
    for i, f in enumerate(frames):
        depth = f.depth
        if p > 0:
            centres = np.random.default_rng([int(seed), i]).random(depth.shape) < p
            holes = ndimage.maximum_filter(centres, size=int(blob), mode="constant")
            depth = np.where(holes, np.float32(0.0), depth).astype(np.float32)
        out.append(Frame(depth, f.camera, f.people, f.meta))
        zero.append(float((depth == 0).mean()))
    return out, np.asarray(zero, np.float64)


@dataclass(frozen=True)
class HoleRow:
    """Lifting with extra sensor holes.

    Attributes:
        fraction: the requested share of extra holes.
        zero_pixels: mean share of pixels without a reading (old and new holes).
        recovered_share: share of the lifted joints whose depth came from the
            window search or the person's median (not their own pixel).
        mean_cm: mean error of every lifted joint, centimetres.
        recovered_mean_cm: mean error of the depth-recovered joints, centimetres
            (NaN if none).
    """

    fraction: float
    zero_pixels: float
    recovered_share: float
    mean_cm: float
    recovered_mean_cm: float


def hole_sweep(
    frames: Sequence[Frame],
    fractions: Sequence[float],
    *,
    window: int = 5,
    blob: int = 7,
    seed: int = 0,
    progress: bool = True,
) -> list[HoleRow]:
    """Lift the exact 2D of every person after punching extra holes (:func:`punch_holes`).

    Args:
        frames: frames with ground truth, one camera.
        fractions: shares of the image to cover with extra holes.
        window: first window of the missing-depth search, pixels.
        blob: side of a hole, pixels.
        seed: hole seed.
        progress: show a tqdm bar (one step per fraction).

    Returns:
        One :class:`HoleRow` per fraction.
    """
    rows = []
    for frac in tqdm(fractions, desc="holes", disable=not progress, leave=False):
        holed, zero = punch_holes(frames, frac, blob=blob, seed=seed)
        g = lift_ground_truth(holed, window=window)
        e = lift_errors(g)
        rec = g.available & (g.depth_source >= 2)
        rows.append(
            HoleRow(
                fraction=float(frac),
                zero_pixels=float(zero.mean()) if zero.size else float("nan"),
                recovered_share=float(rec.sum() / max(int(g.available.sum()), 1)),
                mean_cm=float(np.nanmean(e) * 100),
                recovered_mean_cm=float(np.nanmean(e[rec]) * 100) if rec.any() else float("nan"),
            )
        )
    return rows


def errors_by_depth_source(res: GroundTruthLift) -> dict[str, tuple[int, float]]:
    """Lifting error by where each joint's depth came from.

    Args:
        res: lifted ground-truth people.

    Returns:
        ``{source name: (joints, mean error in cm)}`` for every source of
        :data:`rposelib.pose3d.lifting.LiftResult.DEPTH_SOURCES` (but ``"none"``)
        that lifted at least one joint, in that order.
    """
    e = lift_errors(res)
    out: dict[str, tuple[int, float]] = {}
    for code, name in enumerate(LiftResult.DEPTH_SOURCES):
        m = res.available & (res.depth_source == code)
        if code and m.any():
            out[name] = (int(m.sum()), float(np.nanmean(e[m]) * 100))
    return out


# -- a keypoint source on many frames --------------------------------------------------------------


def keypoints_with_progress(
    source: KeypointSource,
    frames: Sequence[Frame],
    *,
    chunk: int = 16,
    desc: str | None = None,
    progress: bool = True,
) -> list[np.ndarray]:
    """Call a keypoint source chunk by chunk under a progress bar.

    Meant for slow sources (the 2D detector: seconds per dozen frames on a CPU).
    A source whose output depends on the chunk (``NoisyGroundTruth2D`` seeds its
    noise with the chunk's content) gives other draws than one call on every frame.

    Args:
        source: a keypoint source (:mod:`rposelib.pose3d.pairs`).
        frames: the frames.
        chunk: frames per call.
        desc: bar label (default the source's name).
        progress: show the bar.

    Returns:
        Per frame the (P_i, J, 3) float32 keypoints ``u, v, score``.
    """
    if int(chunk) < 1:
        raise ValueRangeError(f"chunk must be >= 1 frame, got {chunk!r}")
    out: list[np.ndarray] = []
    with tqdm(total=len(frames), desc=desc or source.name, disable=not progress) as bar:
        for s in range(0, len(frames), int(chunk)):
            part = list(frames[s : s + int(chunk)])
            out += source(part)
            bar.update(len(part))
    if len(out) != len(frames):
        raise ShapeError(f"keypoint source returned {len(out)} frames for {len(frames)}")
    return out


def matched_lift_errors(ls: LiftedSet) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint errors of the lifted people that match a ground-truth person.

    Args:
        ls: a lifted set (:func:`rposelib.pose3d.pairs.build_lifted_set`).

    Returns:
        errors: (M, J) float64 metres, ``|lifted - true|`` of the M matched people.
        lifted: (M, J) bool, the joint was lifted from a 2D landmark (not filled
            by the prior or the dummy) and has a ground-truth label.
    """
    m = ls.match >= 0
    gi = ls.match[m]
    err = np.linalg.norm(ls.lifted[m].astype(np.float64) - ls.gt[gi], axis=-1)
    return err, ~ls.recovered[m] & ls.gt_valid[gi]


# -- the picture ----------------------------------------------------------------------------------


def person_points(frame: Frame, person: int) -> tuple[np.ndarray, np.ndarray]:
    """The depth pixels of one person, back-projected (its point cloud).

    Args:
        frame: a frame whose people have instance masks (synthetic frames do).
        person: index into ``frame.people``.

    Returns:
        points: (M, 3) float32 metres, camera frame.
        pixels: (M, 2) int64 ``(v, u)`` row and column of each point.
    """
    if not 0 <= int(person) < frame.num_people:
        raise ValueRangeError(f"person {person} is not in a frame of {frame.num_people} people")
    p = frame.people[int(person)]
    if p.mask is None:
        raise ValueRangeError(f"person {person} of the frame has no instance mask")
    pts, pix = frame.camera.depth_to_points(frame.depth)
    own = p.mask[pix[:, 0], pix[:, 1]]
    return pts[own], pix[own]


def surface_slice(frame: Frame, person: int, joint: int, half_rows: int = 1) -> np.ndarray:
    """The person's depth pixels in the image rows around one joint, back-projected.

    Seen from above, these points trace the body surface the sensor saw at the
    joint's height; the joint lies behind that arc.

    Args:
        frame: a frame whose people have instance masks (synthetic frames do).
        person: index into ``frame.people``.
        joint: joint index (``rposelib.skeleton``).
        half_rows: rows above and below the joint's row to include.

    Returns:
        (M, 3) float32 metres, camera frame.
    """
    pts, pix = person_points(frame, person)
    row = int(round(float(frame.people[int(person)].joints2d[joint, 1])))
    return pts[np.abs(pix[:, 0] - row) <= int(half_rows)]

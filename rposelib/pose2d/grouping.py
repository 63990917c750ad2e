"""Bottom-up grouping: from confidence maps and PAFs to people.

The four steps of OpenPose's association (Cao et al. 2017), which the paper's
2D detectors use unchanged:

1. **Peaks** (:func:`find_peaks`): local maxima of every joint's confidence map
   above ``peak_threshold`` (non-maximum suppression over a ``nms_size`` window,
   all channels at once), refined to sub-cell precision by a parabola through
   the neighbours' log-confidences.
2. **Limb candidates** (:func:`score_limbs`): for limb ``(a, b)`` every pair of
   an ``a`` peak and a ``b`` peak is scored by the line integral of the limb's
   PAF along the segment (``paf_samples`` points): the mean of
   ``PAF(p) · unit(b - a)`` plus a penalty ``min(0, 0.5 h / |b - a| - 1)`` for
   segments longer than half the grid height; a pair is kept when at least
   ``min_sample_fraction`` of the samples exceed ``paf_threshold`` and the score
   is positive.
3. **Bipartite matching** (:func:`match_limbs`): per limb, the assignment of
   ``a`` peaks to ``b`` peaks that maximises the summed score
   (:func:`scipy.optimize.linear_sum_assignment`), each peak used at most once.
4. **Assembly** (:func:`assemble`): limbs are visited along the limb tree
   (:data:`rposelib.skeleton.LIMB_ORDER`, spine first); a matched pair extends
   the person that owns one of its peaks, merges two disjoint partial people,
   or starts a new one. People with fewer than ``min_parts`` joints or a mean
   score below ``min_person_score`` are dropped.

:func:`group` runs the four steps and returns ``keypoints2d (P, J, 3) float32``:
``u, v`` in full-frame pixels and the joint's confidence in ``[0, 1]``
(0 = not detected, then ``u = v = 0``). Everything is numpy/scipy and
vectorised over pixels, channels and candidate pairs; the only Python loops
run over the 14 limbs and the matched pairs (a handful per limb).

**The readable version.** Notebook ``notebooks/01_2d_pose_training.ipynb``
(section 6, "From scratch") writes steps 2 and 3 for one limb in plain loops:
the line integral of one candidate pair (sample points between the two peaks,
dot with the unit direction, mean, length penalty, agreement test), which it
checks against :func:`score_limbs`, and a greedy one-to-one matching by
descending score (OpenPose's), which it checks gives the same pairs as
:func:`match_limbs` on a crowded frame. ``tests/test_nb01_readable.py`` checks
the same two against the library on other frames.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.ndimage import maximum_filter
from scipy.optimize import linear_sum_assignment

from rposelib.errors import ConfigError, ShapeError, ValueRangeError, describe_array
from rposelib.pose2d.targets import grid_to_canvas
from rposelib.skeleton import LIMB_ORDER, LIMBS, NUM_JOINTS, NUM_LIMBS

__all__ = [
    "GroupingParams",
    "Peaks",
    "LimbCandidates",
    "find_peaks",
    "score_limbs",
    "match_limbs",
    "assemble",
    "group",
    "steps_in_pixels",
]


@dataclass
class GroupingParams:
    """Thresholds of the association (defaults close to OpenPose's).

    Attributes:
        peak_threshold: minimum confidence of a peak.
        nms_size: side of the non-maximum-suppression window, grid cells.
        paf_samples: points sampled along a candidate limb.
        paf_threshold: a sample "agrees" when ``PAF · unit >`` this.
        min_sample_fraction: fraction of agreeing samples to keep a pair.
        min_parts: fewest joints a person must have.
        min_person_score: lowest mean (joint + limb) score per joint of a person.
        subpixel: refine peaks with a parabola through the neighbours' log-confidences.
    """

    peak_threshold: float = 0.1
    nms_size: int = 3
    paf_samples: int = 10
    paf_threshold: float = 0.05
    min_sample_fraction: float = 0.8
    min_parts: int = 4
    min_person_score: float = 0.2
    subpixel: bool = True

    def __post_init__(self) -> None:
        for name, (kind, lo, hi) in _PARAM_RANGES.items():
            v = getattr(self, name)
            if kind is bool:
                ok = isinstance(v, bool | np.bool_)
            elif kind is int:
                ok = isinstance(v, int | np.integer) and not isinstance(v, bool) and lo <= v <= hi
            else:
                ok = (
                    isinstance(v, numbers.Real)
                    and not isinstance(v, bool)
                    and math.isfinite(float(v))
                    and lo <= float(v) <= hi
                )
            if not ok:
                what = "an int" if kind is int else "a number"
                want = "True or False" if kind is bool else f"{what} in [{lo}, {hi}]"
                raise ValueRangeError(f"GroupingParams.{name} must be {want}, got {v!r}")

    @classmethod
    def from_dict(cls, values: Any, where: str = "grouping") -> GroupingParams:
        """Params from a stored dict (a checkpoint's ``config["grouping"]``).

        Args:
            values: mapping of field name to value (missing fields keep their defaults).
            where: what to name in the message (e.g. the checkpoint's path).

        Raises:
            ConfigError: ``values`` is not a mapping, has unknown keys, or a value of
                the wrong type or out of range.
        """
        if not isinstance(values, Mapping):
            raise ConfigError(
                f"{where}: grouping is a {type(values).__name__}, expected a dict of "
                f"{sorted(_PARAM_RANGES)}"
            )
        unknown = sorted(str(k) for k in set(values) - set(_PARAM_RANGES))
        if unknown:
            raise ConfigError(
                f"{where}: unknown grouping option(s) {unknown}; expected some of "
                f"{sorted(_PARAM_RANGES)}"
            )
        try:
            return cls(**values)
        except ValueRangeError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: field -> (type, lowest, highest) accepted by :class:`GroupingParams`.
_PARAM_RANGES: dict[str, tuple[type, float, float]] = {
    "peak_threshold": (float, 0.0, 1.0),
    "nms_size": (int, 1, 15),
    "paf_samples": (int, 2, 100),
    "paf_threshold": (float, -1.0, 1.0),
    "min_sample_fraction": (float, 0.0, 1.0),
    "min_parts": (int, 1, 100),  # more than J joints: nobody passes
    "min_person_score": (float, 0.0, 2.0),
    "subpixel": (bool, 0, 1),
}


@dataclass
class Peaks:
    """Joint candidates of one frame.

    Attributes:
        joint: (K,) int64 joint index of each peak (sorted by joint).
        xy: (K, 2) float64 grid coordinates.
        score: (K,) float32 confidence.
        start: (J + 1,) int64, peaks of joint ``j`` are ``start[j]:start[j+1]``.
    """

    joint: np.ndarray
    xy: np.ndarray
    score: np.ndarray
    start: np.ndarray

    def of(self, j: int) -> slice:
        """The slice of joint ``j``'s peaks."""
        return slice(int(self.start[j]), int(self.start[j + 1]))


@dataclass
class LimbCandidates:
    """Scored candidate pairs of one limb.

    Attributes:
        limb: the limb index.
        score: (nA, nB) float64 PAF score, ``-inf`` where the pair is rejected.
        matches: (M, 3) float64 rows ``(global peak a, global peak b, score)``
            after bipartite matching.
    """

    limb: int
    score: np.ndarray
    matches: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def _check_maps(heatmaps: np.ndarray, pafs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    heatmaps = np.asarray(heatmaps, dtype=np.float32)
    pafs = np.asarray(pafs, dtype=np.float32)
    if heatmaps.ndim != 3 or heatmaps.shape[0] not in (NUM_JOINTS, NUM_JOINTS + 1):
        raise ShapeError(
            f"heatmaps has {describe_array(heatmaps)}, expected (J or J+1, h, w) with "
            f"J = {NUM_JOINTS}"
        )
    if pafs.shape != (2 * NUM_LIMBS, *heatmaps.shape[1:]):
        raise ShapeError(
            f"pafs has {describe_array(pafs)}, expected (2L, h, w) = "
            f"{(2 * NUM_LIMBS, *heatmaps.shape[1:])}"
        )
    return heatmaps[:NUM_JOINTS], pafs


def find_peaks(heatmaps: np.ndarray, params: GroupingParams | None = None) -> Peaks:
    """Local maxima of every joint channel (non-maximum suppression).

    Args:
        heatmaps: (J or J+1, h, w) confidence maps (a background channel is ignored).
        params: thresholds.

    Returns:
        The :class:`Peaks`, grid coordinates.
    """
    params = params or GroupingParams()
    heat = np.asarray(heatmaps, dtype=np.float32)[:NUM_JOINTS]
    size = int(params.nms_size)
    if size < 1:
        raise ValueRangeError(f"nms_size must be >= 1, got {size}")
    h, w = heat.shape[1:]
    pad = np.pad(heat, ((0, 0), (1, 1), (1, 1)), mode="constant", constant_values=-np.inf)
    # the four neighbours before a cell in raster order (left, up-left, up, up-right) and
    # the four after it: on a plateau (exact ties) only the first cell is a peak
    earlier = np.maximum.reduce(
        [pad[:, 1 : h + 1, 0:w], pad[:, 0:h, 0:w], pad[:, 0:h, 1 : w + 1], pad[:, 0:h, 2 : w + 2]]
    )
    is_peak = heat > earlier
    is_peak &= heat > params.peak_threshold
    if size == 3:  # the 3x3 window is those eight neighbours: no separate filter needed
        later = np.maximum.reduce(
            [
                pad[:, 1 : h + 1, 2 : w + 2],
                pad[:, 2 : h + 2, 0:w],
                pad[:, 2 : h + 2, 1 : w + 1],
                pad[:, 2 : h + 2, 2 : w + 2],
            ]
        )
        is_peak &= heat >= later
    else:
        local_max = maximum_filter(heat, size=(1, size, size), mode="constant", cval=-np.inf)
        is_peak &= heat >= local_max
    joint, y, x = np.nonzero(is_peak)  # sorted by joint (C order)
    score = heat[joint, y, x]
    xy = np.stack([x, y], axis=1).astype(np.float64)
    if params.subpixel and len(joint):
        # parabola through the log-confidences of the two neighbours (exact for a
        # Gaussian peak); no refinement along an axis where a neighbour is off the grid
        yy, xx = y + 1, x + 1
        near = np.stack(
            [pad[joint, yy, xx - 1], pad[joint, yy, xx + 1], pad[joint, yy - 1, xx],
             pad[joint, yy + 1, xx], pad[joint, yy, xx]]
        )  # fmt: skip
        logs = np.log(np.maximum(near, np.float32(1e-4)))
        logs[near == -np.inf] = np.nan  # off the grid
        c = logs[4]
        for axis in (0, 1):
            lo, hi = logs[2 * axis], logs[2 * axis + 1]
            curv = lo - 2.0 * c + hi
            ok = np.isfinite(curv) & (curv < -1e-9)
            off = np.where(ok, 0.5 * (lo - hi) / np.where(ok, curv, -1.0), 0.0)
            xy[:, axis] += np.clip(off, -0.5, 0.5)
    start = np.searchsorted(joint, np.arange(NUM_JOINTS + 1)).astype(np.int64)
    return Peaks(joint.astype(np.int64), xy, score.astype(np.float32), start)


#: (L,) joint index of each limb's two ends.
_LIMB_A = np.array([a for a, _ in LIMBS], dtype=np.int64)
_LIMB_B = np.array([b for _, b in LIMBS], dtype=np.int64)
_SAMPLES: dict[int, np.ndarray] = {}


def score_limbs(
    pafs: np.ndarray, peaks: Peaks, params: GroupingParams | None = None
) -> list[LimbCandidates]:
    """PAF line-integral score of every candidate pair, per limb.

    Every pair of every limb is scored in one vectorised pass (the pairs of all
    limbs side by side), then cut into one ``(nA, nB)`` matrix per limb. The
    readable version, one pair at a time, is ``limb_score`` in notebook 01
    (``notebooks/01_2d_pose_training.ipynb``, section 6).

    Args:
        pafs: (2 L, h, w) part affinity fields.
        peaks: the frame's :class:`Peaks`.
        params: thresholds.

    Returns:
        One :class:`LimbCandidates` per limb (in limb index order), matches empty.
    """
    params = params or GroupingParams()
    h, w = pafs.shape[1:]
    k = int(params.paf_samples)
    t = _SAMPLES.get(k)
    if t is None:
        t = _SAMPLES[k] = np.linspace(0.0, 1.0, k)
    n = np.diff(peaks.start)
    na, nb = n[_LIMB_A], n[_LIMB_B]
    counts = na * nb
    total = int(counts.sum())
    scores = np.empty(0)
    if total:
        limb = np.repeat(np.arange(NUM_LIMBS), counts)  # (N,) the limb of each pair
        pair = np.arange(total) - (np.cumsum(counts) - counts)[limb]  # index within its limb
        nbl = nb[limb]
        a = peaks.xy[peaks.start[_LIMB_A][limb] + pair // nbl]  # (N, 2)
        b = peaks.xy[peaks.start[_LIMB_B][limb] + pair % nbl]
        vec = b - a
        norm = np.sqrt((vec * vec).sum(axis=1))  # as np.linalg.norm computes it
        unit = vec / np.maximum(norm, 1e-9)[:, None]
        pts = a[:, None, :] + t[None, :, None] * vec[:, None, :]  # (N, K, 2)
        xi = np.clip(np.rint(pts[..., 0]).astype(np.int64), 0, w - 1)
        yi = np.clip(np.rint(pts[..., 1]).astype(np.int64), 0, h - 1)
        lin = yi * w + xi
        lin += (2 * h * w) * limb[:, None]
        flat = np.asarray(pafs).reshape(-1)
        fx = flat.take(lin)
        fy = flat.take(lin + h * w)
        dots = fx * unit[:, 0, None] + fy * unit[:, 1, None]  # (N, K)
        mean = dots.mean(axis=-1) + np.minimum(0.5 * h / np.maximum(norm, 1e-9) - 1.0, 0.0)
        frac = (dots > params.paf_threshold).mean(axis=-1)
        ok = (frac >= params.min_sample_fraction) & (mean > 0) & (norm > 1e-9)
        scores = np.where(ok, mean, -np.inf)
    ends = np.cumsum(counts).tolist()
    out: list[LimbCandidates] = []
    begin = 0
    for li, (ra, rb, end) in enumerate(zip(na.tolist(), nb.tolist(), ends, strict=True)):
        out.append(LimbCandidates(li, scores[begin:end].reshape(ra, rb)))
        begin = end
    return out


#: score matrices up to this many cells are checked in Python (:func:`_small_match`)
_SMALL_MATCH = 64


def _small_match(s: np.ndarray, start_a: int, start_b: int) -> list[list[float]] | None:
    """The accepted pairs ``[ia, ib, score]`` of a small score matrix with no shared peak.

    None when two accepted pairs share a peak (the caller then solves the assignment).
    The same pairs, in the same (row-major) order and the same floats as the numpy path;
    for the one or two candidates per joint of a frame with one person, a dozen numpy
    calls per limb cost more than the loop.
    """
    pairs = []
    used_a: set[int] = set()
    used_b: set[int] = set()
    for r, row in enumerate(s.tolist()):
        for c, v in enumerate(row):
            if math.isfinite(v):
                if r in used_a or c in used_b:
                    return None
                used_a.add(r)
                used_b.add(c)
                pairs.append([float(r + start_a), float(c + start_b), v])
    return pairs


def match_limbs(candidates: list[LimbCandidates], peaks: Peaks) -> list[LimbCandidates]:
    """Bipartite matching of each limb's candidates (in place; also returned).

    Each peak is used at most once per limb; the assignment maximises the summed
    PAF score among the accepted pairs. Where no two accepted pairs share a peak
    (one person in view, and most limbs of a crowd) that assignment is every
    accepted pair, and the Hungarian solver is skipped. The readable version is
    the greedy matching of notebook 01 (``greedy_match`` in
    ``notebooks/01_2d_pose_training.ipynb``, section 6): pairs by descending
    score, each peak once. It usually gives the same pairs; it can differ where
    a peak's best pair blocks a better total (its Exercise 4).
    """
    for cand in candidates:
        s = cand.score
        ja, jb = LIMBS[cand.limb]
        if s.size <= _SMALL_MATCH:
            pairs = _small_match(s, int(peaks.start[ja]), int(peaks.start[jb]))
            if pairs is not None:
                cand.matches = np.array(pairs, dtype=np.float64).reshape(-1, 3)
                continue
        ok = np.isfinite(s)
        if not ok.any():
            cand.matches = np.zeros((0, 3))
            continue
        if ok.sum(axis=0).max() <= 1 and ok.sum(axis=1).max() <= 1:
            rows, cols = np.nonzero(ok)
        else:
            cost = np.where(ok, -s, 1e6)
            rows, cols = linear_sum_assignment(cost)
            keep = ok[rows, cols]
            rows, cols = rows[keep], cols[keep]
        cand.matches = np.stack(
            [rows + peaks.start[ja], cols + peaks.start[jb], s[rows, cols]], axis=1
        ).astype(np.float64)
    return candidates


def assemble(
    candidates: list[LimbCandidates], peaks: Peaks, params: GroupingParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Assemble matched limbs into people along the limb tree.

    Args:
        candidates: matched limb candidates (from :func:`match_limbs`).
        peaks: the frame's peaks.
        params: ``min_parts`` and ``min_person_score``.

    Returns:
        ``(people (P, J) int64 global peak index or -1, person_score (P,) float64)``,
        sorted by decreasing score, after the ``min_parts`` / score filter.
    """
    params = params or GroupingParams()
    owner = np.full(len(peaks.joint), -1, dtype=np.int64)
    people: list[np.ndarray] = []
    limb_score: list[float] = []
    alive: list[bool] = []
    for li in LIMB_ORDER:
        ja, jb = LIMBS[li]
        for ia, ib, s in candidates[li].matches.tolist():
            ia, ib = int(ia), int(ib)
            pa, pb = int(owner[ia]), int(owner[ib])
            if pa >= 0 and pb < 0:
                if people[pa][jb] < 0:
                    people[pa][jb] = ib
                    owner[ib] = pa
                    limb_score[pa] += s
            elif pa < 0 and pb >= 0:
                if people[pb][ja] < 0:
                    people[pb][ja] = ia
                    owner[ia] = pb
                    limb_score[pb] += s
            elif pa < 0 and pb < 0:
                row = np.full(NUM_JOINTS, -1, dtype=np.int64)
                row[ja], row[jb] = ia, ib
                owner[ia] = owner[ib] = len(people)
                people.append(row)
                limb_score.append(float(s))
                alive.append(True)
            elif pa != pb:
                # two partial people joined by this limb: merge if they share no joint
                if not np.any((people[pa] >= 0) & (people[pb] >= 0)):
                    moved = people[pb] >= 0
                    people[pa][moved] = people[pb][moved]
                    owner[people[pb][moved]] = pa
                    limb_score[pa] += limb_score[pb] + s
                    people[pb][:] = -1
                    alive[pb] = False
    if not people:
        return np.zeros((0, NUM_JOINTS), dtype=np.int64), np.zeros(0)
    table = np.stack(people)
    keep = np.asarray(alive)
    found = table >= 0
    n_parts = found.sum(axis=1)
    joint_score = np.where(found, peaks.score[np.maximum(table, 0)], 0.0).sum(axis=1)
    total = joint_score + np.asarray(limb_score)
    mean = total / np.maximum(n_parts, 1)
    keep &= (n_parts >= params.min_parts) & (mean >= params.min_person_score)
    table, total = table[keep], total[keep]
    order = np.argsort(-total, kind="stable")
    return table[order], total[order]


def group(
    heatmaps: np.ndarray,
    pafs: np.ndarray,
    stride: float,
    scale: float = 1.0,
    params: GroupingParams | None = None,
    return_steps: bool = False,
) -> np.ndarray | tuple[np.ndarray, dict[str, Any]]:
    """People in one frame from its network outputs.

    Args:
        heatmaps: (J or J+1, h, w) confidence maps.
        pafs: (2 L, h, w) part affinity fields.
        stride: network input pixels per grid cell.
        scale: the input scale the detector applied to the full frame
            (network input = full frame resized by ``scale``).
        params: thresholds (:class:`GroupingParams`).
        return_steps: also return the intermediate results (peaks, limb
            candidates, people table) for inspection.

    Returns:
        keypoints2d (P, J, 3) float32: u, v full-frame pixels, score in [0, 1]
        (0 = not detected). With ``return_steps``, ``(keypoints2d, steps)``.
    """
    params = params or GroupingParams()
    heat, pafs = _check_maps(heatmaps, pafs)
    if scale <= 0 or stride <= 0:
        raise ValueRangeError(f"stride and scale must be > 0, got {stride}, {scale}")
    peaks = find_peaks(heat, params)
    cands = match_limbs(score_limbs(pafs, peaks, params), peaks)
    table, person_score = assemble(cands, peaks, params)
    kp = np.zeros((len(table), NUM_JOINTS, 3), dtype=np.float32)
    if len(table):
        found = table >= 0
        idx = np.maximum(table, 0)
        uv = grid_to_canvas(peaks.xy[idx], stride) / scale
        kp[..., :2] = np.where(found[..., None], uv, 0.0)
        kp[..., 2] = np.where(found, np.clip(peaks.score[idx], 1e-6, 1.0), 0.0)
    if return_steps:
        return kp, {
            "peaks": peaks,
            "limbs": cands,
            "people": table,
            "person_score": person_score,
        }
    return kp


def steps_in_pixels(steps: dict[str, Any], stride: float, scale: float = 1.0) -> dict[str, Any]:
    """The intermediate results of :func:`group` in full-frame pixels, for plots.

    Args:
        steps: the ``steps`` dict returned by ``group(..., return_steps=True)``.
        stride, scale: as given to :func:`group`.

    Returns:
        dict with ``peaks_uv (K, 2)``, ``peaks_joint (K,)``, ``peaks_score (K,)``,
        ``candidates`` and ``matches``: arrays ``(N, 6)`` of rows
        ``(limb, u_a, v_a, u_b, v_b, score)`` for every accepted candidate pair
        and for the pairs kept by the bipartite matching.
    """
    peaks: Peaks = steps["peaks"]
    uv = grid_to_canvas(peaks.xy, stride) / scale
    cand_rows, match_rows = [], []
    for c in steps["limbs"]:
        ja, jb = LIMBS[c.limb]
        ia, ib = np.nonzero(np.isfinite(c.score))
        a = uv[ia + peaks.start[ja]]
        b = uv[ib + peaks.start[jb]]
        cand_rows.append(np.column_stack([np.full(len(ia), c.limb), a, b, c.score[ia, ib]]))
        if len(c.matches):
            m = c.matches
            match_rows.append(
                np.column_stack(
                    [
                        np.full(len(m), c.limb),
                        uv[m[:, 0].astype(int)],
                        uv[m[:, 1].astype(int)],
                        m[:, 2],
                    ]
                )  # fmt: skip
            )
    empty = np.zeros((0, 6))
    return {
        "peaks_uv": uv,
        "peaks_joint": peaks.joint,
        "peaks_score": peaks.score,
        "candidates": np.concatenate(cand_rows) if cand_rows else empty,
        "matches": np.concatenate(match_rows) if match_rows else empty,
    }

"""Metrics of people tracked over time: identity switches, MPJPE, jitter.

Per frame, the predicted people are matched to the ground-truth people with
:func:`rposelib.metrics.pose3d.match_people` (Hungarian on the mean joint
distance, with a gate). Over the sequence:

* **identity switches**: a ground-truth person whose matched track identity
  changes from one confirmed identity to another (the usual MOT count; frames
  where the person is missed or matched to a tentative track, id ``-1``, do not
  reset the last identity). Reported per 100 ground-truth person-frames.
* **MPJPE**: mean 3D joint error of the matched people, centimetres.
* **jitter**: the mean joint acceleration, ``|p(t+1) - 2 p(t) + p(t-1)|``
  averaged over joints and over every three consecutive frames in which a
  ground-truth person is matched, in cm per frame². The same number for the
  ground truth itself tells how much of it is real motion.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rposelib.errors import ShapeError, describe_array
from rposelib.metrics.pose3d import match_people
from rposelib.skeleton import NUM_JOINTS

__all__ = [
    "MISSED",
    "TENTATIVE",
    "TrackTimeline",
    "TrackingReport",
    "evaluate_tracking",
    "identity_timeline",
    "joint_acceleration",
]


@dataclass
class TrackingReport:
    """Tracking quality over a sequence (see the module docstring).

    Attributes:
        frames: frames scored.
        person_frames: ground-truth people summed over frames.
        matched: person-frames matched to a prediction.
        false_people: predicted person-frames matched to no one.
        id_switches: identity switches.
        switches_per_100: identity switches per 100 ground-truth person-frames.
        mpjpe_cm: mean joint error of the matched people, cm.
        jitter_cm: mean joint acceleration of the predictions, cm / frame².
        gt_jitter_cm: the same for the ground truth, cm / frame².
        gt_tracks: distinct ground-truth identities.
        pred_tracks: distinct confirmed predicted identities.
    """

    frames: int
    person_frames: int
    matched: int
    false_people: int
    id_switches: int
    switches_per_100: float
    mpjpe_cm: float
    jitter_cm: float
    gt_jitter_cm: float
    gt_tracks: int
    pred_tracks: int

    def as_row(self) -> dict[str, float | int]:
        """The report as a flat dict (one table row)."""
        return dict(self.__dict__)


def joint_acceleration(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Mean over joints of ``|c - 2 b + a|`` for three consecutive (J, 3) poses, metres."""
    return float(np.linalg.norm(c - 2 * b + a, axis=-1).mean())


def _poses(x: np.ndarray, name: str, t: int) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.size == 0:
        return arr.reshape(0, NUM_JOINTS, 3)
    if arr.ndim != 3 or arr.shape[1:] != (NUM_JOINTS, 3):
        raise ShapeError(f"{name}[{t}] has {describe_array(arr)}, expected (P, {NUM_JOINTS}, 3)")
    return arr


def _ids(x: Sequence[int] | np.ndarray, n: int, name: str, t: int) -> np.ndarray:
    arr = np.asarray(x, dtype=np.int64).reshape(-1)
    if len(arr) != n:
        raise ShapeError(f"frame {t}: {name} has {len(arr)} ids for {n} people; expected one each")
    return arr


def _matched_frames(
    gt_poses: Sequence[np.ndarray],
    gt_ids: Sequence[Sequence[int]],
    pred_poses: Sequence[np.ndarray],
    pred_ids: Sequence[Sequence[int]],
    gt_valid: Sequence[np.ndarray] | None,
    gate: float,
) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, Any, Any]]:
    """Check the sequences and match every frame: yields ``(t, gt, pred, gt_ids, pred_ids,
    gt_valid, match)`` per frame, ``match`` from :func:`match_people`."""
    n = len(gt_poses)
    if not (len(gt_ids) == len(pred_poses) == len(pred_ids) == n):
        raise ShapeError(
            f"gt_poses, gt_ids, pred_poses, pred_ids must have one entry per frame; got "
            f"{n}, {len(gt_ids)}, {len(pred_poses)}, {len(pred_ids)}"
        )
    for t in range(n):
        g = _poses(gt_poses[t], "gt_poses", t)
        p = _poses(pred_poses[t], "pred_poses", t)
        gi = _ids(gt_ids[t], len(g), "gt_ids", t)
        pi = _ids(pred_ids[t], len(p), "pred_ids", t)
        gv = None if gt_valid is None else np.asarray(gt_valid[t], bool).reshape(len(g), NUM_JOINTS)
        yield t, g, p, gi, pi, gv, match_people(p, g, gt_valid=gv, gate=gate)


def evaluate_tracking(
    gt_poses: Sequence[np.ndarray],
    gt_ids: Sequence[Sequence[int]],
    pred_poses: Sequence[np.ndarray],
    pred_ids: Sequence[Sequence[int]],
    gt_valid: Sequence[np.ndarray] | None = None,
    gate: float = 0.5,
) -> TrackingReport:
    """Score tracked predictions against ground-truth tracks.

    Args:
        gt_poses: per frame (G_t, J, 3) metres.
        gt_ids: per frame (G_t,) ground-truth identities.
        pred_poses: per frame (P_t, J, 3) metres.
        pred_ids: per frame (P_t,) predicted identities (``-1`` = tentative).
        gt_valid: per frame (G_t, J) bool, labelled joints (default all).
        gate: largest mean joint distance of a match, metres.

    Returns:
        A :class:`TrackingReport`.
    """
    n = len(gt_poses)
    last_id: dict[int, int] = {}
    history: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}
    switches = matched = false_people = person_frames = 0
    err_sum, err_n = 0.0, 0
    pred_tracks: set[int] = set()
    for t, g, p, gi, pi, gv, m in _matched_frames(
        gt_poses, gt_ids, pred_poses, pred_ids, gt_valid, gate
    ):
        person_frames += len(g)
        pred_tracks.update(int(i) for i in pi if i >= 0)
        matched += len(m.pairs)
        false_people += len(p) - len(m.pairs)
        for r, c in m.pairs:
            gid, pid = int(gi[c]), int(pi[r])
            mask = np.ones(NUM_JOINTS, bool) if gv is None else gv[c]
            e = np.linalg.norm(p[r] - g[c], axis=-1)[mask]
            err_sum += float(e.sum())
            err_n += int(mask.sum())
            if pid >= 0:
                if gid in last_id and last_id[gid] != pid:
                    switches += 1
                last_id[gid] = pid
            history.setdefault(gid, []).append((t, p[r], g[c]))
    acc, gt_acc = [], []
    for seq in history.values():
        for (t0, p0, g0), (t1, p1, g1), (t2, p2, g2) in zip(seq, seq[1:], seq[2:], strict=False):
            if t1 == t0 + 1 and t2 == t1 + 1:
                acc.append(joint_acceleration(p0, p1, p2))
                gt_acc.append(joint_acceleration(g0, g1, g2))
    gt_tracks = len({int(i) for ids in gt_ids for i in np.asarray(ids).reshape(-1)})
    return TrackingReport(
        frames=n,
        person_frames=person_frames,
        matched=matched,
        false_people=false_people,
        id_switches=switches,
        switches_per_100=100.0 * switches / max(person_frames, 1),
        mpjpe_cm=100.0 * err_sum / max(err_n, 1),
        jitter_cm=100.0 * float(np.mean(acc)) if acc else float("nan"),
        gt_jitter_cm=100.0 * float(np.mean(gt_acc)) if gt_acc else float("nan"),
        gt_tracks=gt_tracks,
        pred_tracks=len(pred_tracks),
    )


#: Cell value of a frame where the person was matched to a tentative track (no identity yet).
TENTATIVE = -1
#: Cell value of a frame where no prediction matched the person.
MISSED = -2


@dataclass(frozen=True)
class TrackTimeline:
    """Track identity per ground-truth person and frame.

    Attributes:
        person_ids: (G,) the ground-truth identities, one per row, ascending.
        tracks: (G, T) int64: the track id matched to person ``person_ids[g]`` in
            frame ``t``, :data:`TENTATIVE` or :data:`MISSED`.
    """

    person_ids: list[int]
    tracks: np.ndarray

    def track_ids(self) -> list[int]:
        """The confirmed track ids that appear, ascending."""
        return sorted(int(i) for i in np.unique(self.tracks) if i >= 0)

    def switches(self) -> list[int]:
        """Identity switches per person (row): changes from one confirmed id to another.

        Missed and tentative frames do not reset the last identity, as in
        :func:`rposelib.metrics.tracking.evaluate_tracking`.
        """
        out = []
        for row in self.tracks:
            ids = row[row >= 0]
            out.append(int(np.count_nonzero(ids[1:] != ids[:-1])))
        return out


def identity_timeline(
    gt_poses: Sequence[np.ndarray],
    gt_ids: Sequence[Sequence[int]],
    pred_poses: Sequence[np.ndarray],
    pred_ids: Sequence[Sequence[int]],
    gt_valid: Sequence[np.ndarray] | None = None,
    gate: float = 0.5,
) -> TrackTimeline:
    """Match the predictions to the ground truth in every frame and record the track ids.

    Args:
        gt_poses: per frame (G_t, J, 3) metres.
        gt_ids: per frame (G_t,) ground-truth identities.
        pred_poses: per frame (P_t, J, 3) metres.
        pred_ids: per frame (P_t,) track ids (``-1`` = tentative).
        gt_valid: per frame (G_t, J) bool, labelled joints (default all).
        gate: largest mean joint distance of a match, metres.

    Returns:
        A :class:`TrackTimeline` with one row per distinct ground-truth identity.

    Raises:
        ShapeError: the sequences differ in length, or a frame's ids do not
            match its number of people.
    """
    frames = list(_matched_frames(gt_poses, gt_ids, pred_poses, pred_ids, gt_valid, gate))
    people = sorted({int(i) for f in frames for i in f[3]})
    row = {pid: r for r, pid in enumerate(people)}
    tracks = np.full((len(people), len(frames)), MISSED, dtype=np.int64)
    for t, _, _, gi, pi, _, m in frames:
        for r, c in m.pairs:
            tracks[row[int(gi[c])], t] = max(int(pi[r]), TENTATIVE)
    return TrackTimeline(people, tracks)

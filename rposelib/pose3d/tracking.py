"""People over time: identities kept across frames, and joints smoothed in time.

The pipeline finds people in each frame independently. A :class:`Tracker` links
them into *tracks*, one per person, frame after frame:

1. **Predict.** Each live track moves its last pose forward with its velocity
   (the low-passed velocity of its mean joint: constant velocity, damped after
   a miss), so a person who walks keeps matching the track they left.
2. **Assign.** The cost of a (track, detection) pair is the mean 3D distance of
   the 15 joints between the prediction and the detection; the Hungarian method
   picks the cheapest one-to-one assignment, first among the tracks matched in
   the previous frame, then among those unseen for one frame, and so on (a
   matching cascade: a track coasting through a miss never takes the detection
   of a track seen just now). A pair whose cost is above the
   *gate* never matches. The gate grows with the time since the track was last
   seen (``gate_m + max_speed_mps * elapsed``), since a person unseen for a
   while may have walked further.
3. **Births and deaths.** A detection no track takes starts a *tentative* track.
   It is *confirmed*, and gets its identity (1, 2, 3, ... never reused), once it
   has been matched in ``min_hits`` frames in a row; a tentative track that
   misses a frame is dropped (a false person on furniture rarely survives
   that). A confirmed track that stays unmatched for more than ``max_misses``
   frames dies. People of tentative tracks are reported with track id ``-1``.

**Smoothing.** Per-frame estimates jitter by a few centimetres. The optional
:class:`OneEuroFilter` (Casiez, Roussel and Vogel, CHI 2012) is a first-order
low-pass filter whose cut-off frequency rises with the speed of the signal:
at rest it filters hard (``min_cutoff_hz``), which removes jitter, and as a
joint moves faster the cut-off rises by ``beta`` Hz per m/s, which keeps the
lag small. With sampling interval ``dt`` a low-pass step with cut-off ``f``
is ``x̂ = x̂_prev + a (x - x̂_prev)`` with ``a = 1 / (1 + 1 / (2π f dt))``; the
speed that sets ``f`` is the joint's 3D speed, itself low-passed at
``d_cutoff_hz``. Each track keeps one filter state per joint. The defaults
(gate, min_hits, max_misses, One-Euro cut-off and beta) were chosen on synthetic
sequences of seeds 1 and 2 (4-person Panoptic-like and ITOP-like, 300 frames
each); ``rpose bench tracking`` measures them on other seeds and prints the
identity switches, jitter and MPJPE with and without the filter.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from rposelib.errors import ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import NUM_JOINTS

__all__ = ["OneEuroParams", "OneEuroFilter", "TrackerConfig", "Tracker", "TrackUpdate"]


@dataclass(frozen=True)
class OneEuroParams:
    """Parameters of the One-Euro filter.

    Attributes:
        min_cutoff_hz: cut-off frequency at rest, Hz (lower = smoother, more lag).
        beta: how fast the cut-off rises with speed, Hz per (m/s).
        d_cutoff_hz: cut-off of the low-pass filter on the speed, Hz.
    """

    min_cutoff_hz: float = 1.0
    beta: float = 1.0
    d_cutoff_hz: float = 1.0

    def __post_init__(self) -> None:
        for name in ("min_cutoff_hz", "d_cutoff_hz"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueRangeError(f"OneEuroParams.{name} must be > 0 Hz, got {v!r}")
        if not (np.isfinite(self.beta) and self.beta >= 0):
            raise ValueRangeError(f"OneEuroParams.beta must be >= 0, got {self.beta!r}")


def _alpha(cutoff_hz: np.ndarray | float, dt: float) -> np.ndarray:
    """Smoothing factor of a first-order low-pass step with this cut-off (Hz) and step (s)."""
    return 1.0 / (1.0 + 1.0 / (2.0 * np.pi * np.asarray(cutoff_hz) * dt))


class OneEuroFilter:
    """One-Euro filter over a (J, 3) pose, one state per joint (speed = 3D joint speed).

    Vectorised over the joints. The readable version, one coordinate sample by
    sample in numpy (``one_euro`` in section 5 of
    ``notebooks/07_your_own_depth_camera.ipynb``), gives the same numbers for a
    joint that moves along one axis; the notebook checks it with
    ``np.testing.assert_allclose``. Per joint and step: the derivative against the
    last estimate, ``(x - x̂_prev) / dt``; its length, the speed, low-passed at
    ``d_cutoff_hz``; the cut-off ``min_cutoff_hz + beta * speed``; one low-pass
    step with that cut-off. Casiez et al. low-pass the signed derivative and take
    its absolute value afterwards; low-passing the speed lets a 3D joint's motion
    in any direction open the filter, and lets noise at rest raise the cut-off a
    little more (the notebook's Exercise 3 measures both forms).

    Args:
        params: the filter's :class:`OneEuroParams`.
    """

    def __init__(self, params: OneEuroParams | None = None) -> None:
        self.params = params or OneEuroParams()
        self._x: np.ndarray | None = None  # (J, 3) last filtered pose
        self._speed: np.ndarray | None = None  # (J,) low-passed speed, m/s

    def reset(self) -> None:
        """Forget the state (the next pose passes unchanged)."""
        self._x = None
        self._speed = None

    def __call__(self, pose: np.ndarray, dt: float) -> np.ndarray:
        """Filter one pose.

        Args:
            pose: (J, 3) metres.
            dt: seconds since the previous pose (> 0).

        Returns:
            (J, 3) float64 metres, the filtered pose.
        """
        x = np.asarray(pose, dtype=np.float64)
        if self._x is None or not dt > 0:
            self._x = x.copy()
            self._speed = np.zeros(x.shape[0])
            return self._x.copy()
        p = self.params
        raw_speed = np.linalg.norm(x - self._x, axis=-1) / dt
        a_d = _alpha(p.d_cutoff_hz, dt)
        self._speed = self._speed + a_d * (raw_speed - self._speed)
        a = _alpha(p.min_cutoff_hz + p.beta * self._speed, dt)[:, None]
        self._x = self._x + a * (x - self._x)
        return self._x.copy()


@dataclass(frozen=True)
class TrackerConfig:
    """How the :class:`Tracker` links people over frames.

    Attributes:
        gate_m: largest mean joint distance (metres) between a track's predicted
            pose and a detection, for a track seen in the previous frame.
        max_speed_mps: the gate grows by this many metres per second since the
            track was last matched.
        min_hits: matched frames in a row before a tentative track is confirmed
            and gets its identity (1 = at once).
        max_misses: frames a confirmed track may stay unmatched before it dies.
        smoothing: One-Euro parameters, or None for no smoothing.
    """

    gate_m: float = 0.45
    max_speed_mps: float = 2.0
    min_hits: int = 3
    max_misses: int = 15
    smoothing: OneEuroParams | None = field(default_factory=OneEuroParams)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.gate_m) and self.gate_m > 0):
            raise ValueRangeError(f"TrackerConfig.gate_m must be > 0 metres, got {self.gate_m!r}")
        if not (np.isfinite(self.max_speed_mps) and self.max_speed_mps >= 0):
            raise ValueRangeError(
                f"TrackerConfig.max_speed_mps must be >= 0, got {self.max_speed_mps!r}"
            )
        for name, lo in (("min_hits", 1), ("max_misses", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueRangeError(f"TrackerConfig.{name} must be an integer >= {lo}, got {v!r}")
        if self.smoothing is not None and not isinstance(self.smoothing, OneEuroParams):
            raise ValueRangeError(
                f"TrackerConfig.smoothing must be OneEuroParams or None, got "
                f"{type(self.smoothing).__name__}"
            )


@dataclass
class _Track:
    key: int  # internal, unique for every track ever made
    pose: np.ndarray  # (J, 3) last matched pose (raw)
    velocity: np.ndarray  # (3,) m/s, the low-passed velocity of the mean joint
    last_time: float
    hits: int = 1
    misses: int = 0
    track_id: int = -1  # -1 while tentative
    filt: OneEuroFilter | None = None


@dataclass
class TrackUpdate:
    """What :meth:`Tracker.update` says about one frame's people.

    Attributes:
        track_ids: (P,) int64, the identity of each person (``-1`` = tentative track).
        poses: (P, J, 3) float32 metres, the smoothed poses (equal to the input
            when smoothing is off).
        new_tracks: identities confirmed in this frame.
        ended_tracks: identities that died in this frame.
    """

    track_ids: np.ndarray
    poses: np.ndarray
    new_tracks: list[int]
    ended_tracks: list[int]


class Tracker:
    """Keeps people's identities across frames (see the module docstring).

    Args:
        config: a :class:`TrackerConfig` (None = the defaults).

    Example::

        tracker = Tracker()
        for t, poses in enumerate(per_frame_poses):   # (P_t, J, 3) metres
            out = tracker.update(poses, t / 30.0)
            out.track_ids, out.poses
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every track; identities start again at 1."""
        self._tracks: list[_Track] = []
        self._next_key = 0
        self._next_id = 1
        self._time: float | None = None

    @property
    def active_ids(self) -> list[int]:
        """Identities of the confirmed tracks alive now."""
        return [t.track_id for t in self._tracks if t.track_id >= 0]

    def _predict(self, now: float) -> np.ndarray:
        out = np.empty((len(self._tracks), NUM_JOINTS, 3))
        for k, t in enumerate(self._tracks):
            dt = now - t.last_time
            damp = 0.5**t.misses  # trust the velocity less after each miss
            out[k] = t.pose + t.velocity * dt * damp
        return out

    def update(self, poses: np.ndarray, timestamp: float) -> TrackUpdate:
        """Link one frame's people to the tracks.

        Args:
            poses: (P, J, 3) metres, camera frame, the frame's people (finite).
            timestamp: seconds; must increase from call to call.

        Returns:
            A :class:`TrackUpdate` aligned with ``poses``.
        """
        p = np.asarray(poses, dtype=np.float64)
        if p.size == 0:
            p = p.reshape(0, NUM_JOINTS, 3)
        if p.ndim != 3 or p.shape[1:] != (NUM_JOINTS, 3):
            raise ShapeError(f"poses has {describe_array(p)}, expected (P, {NUM_JOINTS}, 3) metres")
        if not np.all(np.isfinite(p)):
            raise ValueRangeError("poses contain NaN or inf; the tracker takes finite metres")
        now = float(timestamp)
        if not np.isfinite(now) or (self._time is not None and now <= self._time):
            raise ValueRangeError(
                f"timestamp must increase from frame to frame, got {timestamp!r} after "
                f"{self._time!r} seconds"
            )
        cfg = self.config
        prev_time = self._time
        self._time = now
        n_t, n_d = len(self._tracks), len(p)
        matched_track = np.full(n_d, -1, np.int64)
        if n_t and n_d:
            pred = self._predict(now)
            cost = np.linalg.norm(pred[:, None] - p[None], axis=-1).mean(-1)  # (T, D)
            elapsed = np.array([now - t.last_time for t in self._tracks])
            extra = np.maximum(elapsed - _frame_dt(now, prev_time), 0.0)
            gate = cfg.gate_m + cfg.max_speed_mps * extra
            allowed = cost <= gate[:, None]
            # matching cascade: tracks seen most recently choose first, so a track
            # coasting through a miss never takes the detection of one seen just now
            free = np.ones(n_d, bool)
            misses = np.array([t.misses for t in self._tracks])
            for level in np.unique(misses):
                rows_l = np.flatnonzero(misses == level)
                cols_l = np.flatnonzero(free)
                if not len(cols_l):
                    break
                sub = np.where(allowed[np.ix_(rows_l, cols_l)], cost[np.ix_(rows_l, cols_l)], _BIG)
                r, c = linear_sum_assignment(sub)
                ok = sub[r, c] < _BIG
                matched_track[cols_l[c[ok]]] = rows_l[r[ok]]
                free[cols_l[c[ok]]] = False

        new_ids: list[int] = []
        ended: list[int] = []
        out_ids = np.full(n_d, -1, np.int64)
        out_poses = p.astype(np.float32).copy()
        keep: list[_Track] = []
        taken = set(int(k) for k in matched_track if k >= 0)
        for k, t in enumerate(self._tracks):
            if k in taken:
                continue
            t.misses += 1
            if t.track_id < 0 or t.misses > cfg.max_misses:
                if t.track_id >= 0:
                    ended.append(t.track_id)
                continue
            keep.append(t)
        for d in range(n_d):
            k = int(matched_track[d])
            if k >= 0:
                t = self._tracks[k]
                dt = now - t.last_time
                # the whole body's velocity, low-passed: per-joint differences of
                # jittery poses would throw the prediction off after a miss
                step = (p[d] - t.pose).mean(axis=0) / dt
                t.velocity = t.velocity + _VELOCITY_SMOOTHING * (step - t.velocity)
                t.pose = p[d].copy()
                t.last_time = now
                t.hits += 1
                t.misses = 0
            else:
                t = _Track(
                    key=self._next_key,
                    pose=p[d].copy(),
                    velocity=np.zeros(3),
                    last_time=now,
                    filt=OneEuroFilter(cfg.smoothing) if cfg.smoothing is not None else None,
                )
                self._next_key += 1
            if t.track_id < 0 and t.hits >= cfg.min_hits:
                t.track_id = self._next_id
                self._next_id += 1
                new_ids.append(t.track_id)
            if t.filt is not None:
                out_poses[d] = t.filt(p[d], dt if k >= 0 else 0.0)
            out_ids[d] = t.track_id
            keep.append(t)
        self._tracks = keep
        return TrackUpdate(out_ids, out_poses, new_ids, ended)


_BIG = 1e6  # the cost of a pair outside the gate
_VELOCITY_SMOOTHING = 0.3  # weight of the newest step in the track's velocity


def _frame_dt(now: float, prev: float | None) -> float:
    """Seconds between this frame and the previous one (0 for the first frame)."""
    return 0.0 if prev is None else now - prev

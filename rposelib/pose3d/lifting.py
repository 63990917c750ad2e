"""Lifting 2D landmarks to 3D with the depth image, and missing-depth recovery.

Section II-B of the paper. A landmark at pixel ``(u, v)`` with depth ``Z`` read
from the depth image is lifted to the camera frame (OpenCV convention, metres)::

    x̄ = Z · K⁻¹ · (u, v, 1)ᵀ,   i.e.   x = Z (u - cx) / fx,  y = Z (v - cy) / fy,  z = Z

The depth is read at the nearest pixel ``(round(u), round(v))`` while the exact
sub-pixel ``(u, v)`` enters the formula, so lifting inverts
:meth:`rposelib.camera.Camera.project` exactly where the depth image holds the
joint's depth. The lifted point lies on the body *surface* the sensor sees,
not at the anatomical joint inside the body: that offset, mostly along the
viewing ray, is what the residual regressor learns.

**Missing depth** (a sensor hole under a detected landmark, or a landmark
outside the image) is recovered in three steps, each only for the landmarks
still without depth:

1. the mean of the valid depths in a square window centred on the landmark
   (side ``window`` pixels, or ``window_metres`` scaled by the person's
   distance: ``side = window_metres * fx / Z_person``);
2. the same with the window doubled, up to ``max_window`` pixels;
3. the person's median depth (over the landmarks that have a depth).

:class:`LiftResult` says which landmarks were depth-recovered and which could
not be (no valid depth anywhere on the person); those get the point
``(0, 0, 0)`` and must be treated as missed
(:func:`rposelib.pose3d.people.lift_people` does).

:func:`rposelib.pose3d.people.lift_people` combines lifting with the paper's
acceptance rule and the limb prior or the dummy fill of the R-Pose⁻ variant.

:class:`LiftOptions` holds the options of the window search and of the
``max_gap`` guard, with the library's one default. Everything is vectorised
over people and joints.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rposelib.camera import Camera
from rposelib.config import NUMBA_ENV as NUMBA_ENV  # re-exported: RPOSE_NUMBA
from rposelib.config import compiled_kernel
from rposelib.errors import ConfigError, ShapeError, ValueRangeError, describe_array
from rposelib.skeleton import (
    NUM_JOINTS,
)

__all__ = [
    "LiftOptions",
    "LiftResult",
    "lift",
    "GroundTruthLift",
    "ground_truth_keypoints",
    "lift_ground_truth",
]


# --------------------------------------------------------------------------------------
# options
# --------------------------------------------------------------------------------------
#: Keyword values of :func:`lift` when a lifting record does not name them: the
#: paper's plain lifting (no ``max_gap`` guard).
_PLAIN_RECORD: dict[str, Any] = {
    "window": 5,
    "max_window": 21,
    "window_metres": None,
    "max_gap": None,
}


#: Largest window side (pixels) of the missing-depth search that :class:`LiftOptions` accepts.
MAX_WINDOW = 1023
#: Largest ``window_metres`` / ``max_gap`` (metres) that :class:`LiftOptions` accepts.
MAX_LIFT_METRES = 20.0


@dataclass(frozen=True)
class LiftOptions:
    """How landmarks are lifted: the window search and the ``max_gap`` guard.

    ``LiftOptions()`` is the library's one default, used wherever lifting
    options are left out (the training pairs, the regressors' records, the
    pipeline, ``rpose train3d``): the paper's lifting plus the ``max_gap``
    guard of 0.5 m (a reading farther than that from the person's median depth
    is a hole, e.g. a hand on the silhouette edge that hits the wall behind).
    :meth:`plain` is the paper's lifting without the guard.

    Attributes:
        window: side (pixels) of the first window of the missing-depth search.
        max_window: largest window side (pixels) before the person's median depth.
        window_metres: first window's side in metres on the person (None = pixels).
        max_gap: metres, or None (= no guard).
    """

    window: int = 5
    max_window: int = 21
    window_metres: float | None = None
    max_gap: float | None = 0.5

    def __post_init__(self) -> None:
        def is_int(v: Any) -> bool:
            return isinstance(v, int) and not isinstance(v, bool)

        if not (is_int(self.window) and 1 <= self.window <= MAX_WINDOW):
            raise ValueRangeError(
                f"LiftOptions.window must be an int in [1, {MAX_WINDOW}] pixels, "
                f"got {self.window!r}"
            )
        if not (is_int(self.max_window) and self.window <= self.max_window <= MAX_WINDOW):
            raise ValueRangeError(
                f"LiftOptions.max_window must be an int in [window ({self.window}), "
                f"{MAX_WINDOW}] pixels, got {self.max_window!r}"
            )
        for name in ("window_metres", "max_gap"):
            v = getattr(self, name)
            ok = (
                isinstance(v, int | float)
                and not isinstance(v, bool)
                and math.isfinite(v)
                and 0 < v <= MAX_LIFT_METRES
            )
            if v is not None and not ok:
                raise ValueRangeError(
                    f"LiftOptions.{name} must be None (off) or in (0, {MAX_LIFT_METRES:g}] "
                    f"metres, got {v!r}"
                )

    @classmethod
    def plain(cls) -> LiftOptions:
        """The paper's lifting: no ``max_gap`` guard."""
        return cls(max_gap=None)

    @classmethod
    def from_record(cls, record: Mapping[str, Any] | None) -> LiftOptions:
        """Options from a recorded dict (a checkpoint's ``trained_on["lift_options"]``).

        A record lists the keyword arguments that were given to :func:`lift`;
        keys it leaves out took :func:`lift`'s own values (plain lifting), so
        ``{}`` or ``None`` is :meth:`plain`.

        Raises:
            ConfigError: a key that is not a lifting option.
        """
        rec = dict(record or {})
        unknown = set(rec) - set(_PLAIN_RECORD)
        if unknown:
            raise ConfigError(
                f"unknown lifting option(s) {sorted(unknown)}; expected some of "
                f"{sorted(_PLAIN_RECORD)}"
            )
        return cls(**{**_PLAIN_RECORD, **rec})

    @classmethod
    def coerce(cls, options: LiftOptions | Mapping[str, Any] | None) -> LiftOptions:
        """``options`` as LiftOptions: None = ``LiftOptions()``, a dict = :meth:`from_record`."""
        if options is None:
            return cls()
        if isinstance(options, LiftOptions):
            return options
        if isinstance(options, Mapping):
            return cls.from_record(options)
        raise ConfigError(
            f"lift_options must be LiftOptions, a dict or None, got {type(options).__name__}"
        )

    def as_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`lift` (also the record saved with models)."""
        return asdict(self)

    def describe(self) -> str:
        """One phrase for logs and reports, e.g. ``"max_gap 0.5 m"`` or ``"plain lifting"``."""
        gap = "plain lifting" if self.max_gap is None else f"max_gap {self.max_gap:g} m"
        extra = [
            f"{k} {v}"
            for k, v in self.as_kwargs().items()
            if k != "max_gap" and v != _PLAIN_RECORD[k]
        ]
        return ", ".join([gap, *extra])


# --------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------
@dataclass
class LiftResult:
    """Lifted landmarks of P people.

    Attributes:
        points: (P, J, 3) float32 metres, camera frame. Joints that are not
            detected or whose depth could not be recovered are ``(0, 0, 0)``.
        detected: (P, J) bool, the 2D landmark was detected (score > 0).
        depth_recovered: (P, J) bool, detected but without a valid depth reading
            at its pixel; its depth came from the window mean or the person's
            median depth.
        depth_failed: (P, J) bool, detected but no depth could be found at all
            (the person has no valid depth anywhere); its point is ``(0, 0, 0)``.
        depth: (P, J) float32 metres, the depth ``Z`` used (0 where none).
        depth_source: (P, J) int8: 0 none, 1 direct reading, 2 window mean,
            3 widened window, 4 person median (see :data:`DEPTH_SOURCES`).
    """

    points: np.ndarray
    detected: np.ndarray
    depth_recovered: np.ndarray
    depth_failed: np.ndarray
    depth: np.ndarray
    depth_source: np.ndarray

    #: Names of the codes in :attr:`depth_source`.
    DEPTH_SOURCES = ("none", "direct", "window", "wide window", "person median")

    @property
    def available(self) -> np.ndarray:
        """(P, J) bool: detected and lifted with some depth (``detected & ~depth_failed``)."""
        return self.detected & ~self.depth_failed

    @property
    def num_people(self) -> int:
        return int(self.points.shape[0])


# --------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------
# Every check is O(1) or touches only what lifting reads: the keypoints and the depth
# pixels under the landmarks and in their search windows (a min/max over a whole
# 320x240 frame cost more than lifting the frame's people).
_DEPTH_VALUES_MSG = (
    "depth contains NaN, inf or negative values at the pixels read; expected metres >= 0 "
    "(0 = no reading); clean it with rposelib.frames.sanitize_depth"
)


def _check_keypoints(keypoints2d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked keypoints, the detected mask and the (P, J, 2) pixels (0 where missed).

    Fast path: two sums (NaN or inf in either sends the call to the exact checks,
    which raise on NaN scores and on non-finite pixels of detected landmarks).
    """
    kp = np.asarray(keypoints2d)
    if kp.ndim != 3 or kp.shape[-1] != 3:
        raise ShapeError(f"keypoints2d has {describe_array(kp)}, expected (P, J, 3) = u, v, score")
    if kp.dtype.kind not in "fiu":
        raise ShapeError(f"keypoints2d has dtype {kp.dtype}, expected float32 (u, v, score)")
    score = kp[..., 2]
    det = score > 0
    uv = np.where(det[..., None], kp[..., :2], 0.0)
    if kp.dtype.kind == "f" and not math.isfinite(float(score.sum()) + float(uv.sum())):
        _check_keypoints_exactly(kp, score, det)
    return kp, det, uv


def _check_keypoints_exactly(kp: np.ndarray, score: np.ndarray, det: np.ndarray) -> None:
    """Raise on NaN scores or non-finite pixels of detected landmarks (the slow path)."""
    if np.isnan(score).any():
        raise ValueRangeError(
            f"keypoints2d scores contain {int(np.isnan(score).sum())} NaN value(s); "
            "expected scores in [0, 1] (0 = not detected)"
        )
    uv_bad = det & ~(np.isfinite(kp[..., 0]) & np.isfinite(kp[..., 1]))
    if uv_bad.any():
        p, j = np.argwhere(uv_bad)[0]
        raise ValueRangeError(
            f"keypoints2d has {int(uv_bad.sum())} detected landmark(s) (score > 0) with NaN "
            f"or inf pixel coordinates, e.g. person {p} joint {j}; expected finite (u, v) "
            "pixels for detected landmarks (set score = 0 for missed ones)"
        )


def _check_read_depth(values: np.ndarray) -> None:
    """Raise if depth values read from the frame are NaN, inf or negative."""
    if values.size and not (
        np.minimum.reduce(values, axis=None) >= 0 and np.maximum.reduce(values, axis=None) < np.inf
    ):  # NaN fails both comparisons
        raise ValueRangeError(_DEPTH_VALUES_MSG)


def _check_depth(
    depth: np.ndarray, camera: Camera, frame_index: np.ndarray | None, num_people: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """Shape and dtype of the depth (O(1)) and the frame index; the values are checked
    where they are read (:func:`_check_read_depth`)."""
    d = np.asarray(depth)
    if d.ndim not in (2, 3):
        raise ShapeError(
            f"depth has {describe_array(d)}, expected (H, W) or (F, H, W) float32 metres"
        )
    if d.shape[-2:] != camera.shape:
        raise ShapeError(
            f"depth has shape {d.shape}, but camera {camera.name!r} expects (H, W) = {camera.shape}"
        )
    if d.dtype.kind != "f":
        raise ShapeError(f"depth has dtype {d.dtype}, expected float32 metres (0 = no reading)")
    fi = None
    if d.ndim == 3:
        if frame_index is None:
            if d.shape[0] != 1:
                raise ShapeError(
                    f"depth holds {d.shape[0]} frames {d.shape}; pass frame_index (P,) "
                    "saying which frame each person belongs to"
                )
            fi = np.zeros(num_people, dtype=np.int64)
        else:
            fi = np.asarray(frame_index)
            if fi.shape != (num_people,) or not np.issubdtype(fi.dtype, np.integer):
                raise ShapeError(
                    f"frame_index has {describe_array(fi)}, expected ({num_people},) integers"
                )
            if num_people and (fi.min() < 0 or fi.max() >= d.shape[0]):
                raise ValueRangeError(
                    f"frame_index values must lie in [0, {d.shape[0]}), got "
                    f"[{fi.min()}, {fi.max()}]"
                )
            fi = fi.astype(np.int64, copy=False)
    elif frame_index is not None:
        fi = np.asarray(frame_index)
        if fi.shape != (num_people,) or (num_people and np.any(fi != 0)):
            raise ShapeError(
                f"frame_index {describe_array(fi)} given with a single (H, W) depth frame; "
                "expected none or all zeros"
            )
        fi = None
    return d, fi


def _masked_median(values: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise median of ``values[mask]``: (P,) values and (P,) bool 'has any'.

    Args:
        values: (P, J) float.
        mask: (P, J) bool.

    Returns:
        (P,) medians in ``values``' dtype (0 for rows without a masked value), (P,) bool.
    """
    P, J = values.shape
    n = mask.sum(axis=1)
    s = np.where(mask, values, np.inf)
    s.sort(axis=1)
    # the two middle ranks of n sorted values, as flat indices of s: (P, 2)
    mid = s.reshape(-1).take(_row_starts(P, J) + _median_ranks(J)[n])
    has = n > 0
    return np.where(has, 0.5 * (mid[:, 0] + mid[:, 1]), 0.0), has


_RANKS: dict[int, np.ndarray] = {}
_STARTS: dict[tuple[int, int], np.ndarray] = {}


def _median_ranks(J: int) -> np.ndarray:
    """(J+1, 2) int64: the two middle ranks ``((n-1)//2, n//2)`` of n values (0 for n = 0)."""
    r = _RANKS.get(J)
    if r is None:
        n = np.arange(J + 1)
        r = _RANKS[J] = np.stack([np.maximum(n - 1, 0) // 2, n // 2], axis=1)
    return r


def _row_starts(P: int, J: int) -> np.ndarray:
    """(P, 1) int64 flat index of the first element of each row of a (P, J) array."""
    key = (P, J)
    r = _STARTS.get(key)
    if r is None:
        r = np.arange(0, P * J, J)[:, None]
        if P <= 64:  # one frame's people: cached (batches vary in size)
            _STARTS[key] = r
    return r


# --------------------------------------------------------------------------------------
# lifting
# --------------------------------------------------------------------------------------
def lift(
    keypoints2d: np.ndarray,
    depth: np.ndarray,
    camera: Camera,
    *,
    window: int = 5,
    max_window: int = 21,
    window_metres: float | None = None,
    max_gap: float | None = None,
    frame_index: np.ndarray | None = None,
) -> LiftResult:
    """Lift 2D landmarks to 3D with their depth, recovering missing depth.

    This is the optimised path (a compiled kernel when numba is installed, else a
    vectorised numpy path over people and joints, with ``uint64`` views for the
    bounds tests). The readable versions of the same steps are the
    ``lift_by_hand`` cell of notebook 02 (``notebooks/02_lifting_error_analysis.ipynb``,
    one person, one landmark at a time, checked there and in
    ``tests/test_nb02_lifting_by_hand.py`` against this function) and
    :func:`rposelib.benchmarks.baselines.lift_reference` (the same loop with the
    ``max_gap`` guard, the oracle of ``tests/test_lifting.py``).

    Args:
        keypoints2d: (P, J, 3) u, v (pixels of the full frame), score in [0, 1];
            score 0 = not detected (its u, v are ignored and may be NaN).
        depth: (H, W) float32 metres, 0 = no reading; or (F, H, W) for a batch
            of frames together with ``frame_index``.
        camera: the depth camera; ``camera.shape == depth.shape[-2:]``.
        window: side (pixels) of the first square window whose valid depths
            are averaged when the landmark's own pixel has no reading; the
            window is centred on the pixel, so an even side acts as the next
            odd one (half-side ``window // 2``).
        max_window: the window is doubled while no valid depth is found, up to
            this side (pixels); then the person's median depth is used.
        window_metres: if given, the first window's side is this many metres
            on the person, converted to pixels with the person's median depth
            (``window_metres * fx / Z``), clipped to ``[3, max_window]``.
        max_gap: if given (metres), readings farther than this from the
            person's median depth count as holes (e.g. a hand on the
            silhouette edge that hits the wall behind). ``None`` (the paper's
            behaviour) keeps every reading. This function is the mechanism and
            lifts plainly unless told; the library's default options are
            :class:`LiftOptions` (``lift(..., **LiftOptions().as_kwargs())``).
        frame_index: (P,) int, the frame of each person when ``depth`` is (F, H, W).

    Returns:
        :class:`LiftResult` with (P, J, 3) float32 points in metres.

    Raises:
        ShapeError: wrong shapes or dtypes.
        ValueRangeError: NaN scores, NaN pixels for detected landmarks, NaN, inf
            or negative depth at a pixel that is read (under a landmark or in
            its search window; the rest of the frame is not scanned), bad
            window sizes.
    """
    kp, det, uv = _check_keypoints(keypoints2d)
    P, J = kp.shape[:2]
    d, fi = _check_depth(depth, camera, frame_index, P)
    if not (isinstance(window, (int, np.integer)) and window >= 1):
        raise ValueRangeError(f"window must be a positive number of pixels, got {window!r}")
    if not (isinstance(max_window, (int, np.integer)) and max_window >= window):
        raise ValueRangeError(
            f"max_window must be an integer >= window={window}, got {max_window!r}"
        )
    if window_metres is not None and not (math.isfinite(window_metres) and window_metres > 0):
        raise ValueRangeError(f"window_metres must be > 0 metres, got {window_metres!r}")
    if max_gap is not None and not (max_gap > 0):
        raise ValueRangeError(f"max_gap must be > 0 metres, got {max_gap!r}")

    kernel = _compiled_kernel() if d.dtype == np.float32 and uv.dtype in _KERNEL_UV else None
    if kernel is not None:
        return _lift_compiled(kernel, uv, det, d, fi, camera, window, max_window,
                              window_metres, max_gap)  # fmt: skip

    H, W = camera.shape
    flat = d.reshape(-1)
    # (P, J, 2) the pixel read, (u, v); far outside the image (|u| > 1e12) stays far
    uvi = np.rint(np.clip(uv, -1e12, 1e12)).astype(np.int64)
    # unsigned view: negative indices become huge, so one comparison tests both ends
    inside = np.logical_and.reduce(uvi.view(np.uint64) < _consts(W, H)[0], axis=2)
    inside &= det
    lin = uvi @ _consts(W, H)[1]  # v * W + u
    lin *= inside  # pixels outside the image read pixel 0 and are masked below
    frame_base = None
    if fi is not None:
        frame_base = fi * (H * W)
        lin += frame_base[:, None]
    z = flat.take(lin)
    _check_read_depth(z)
    z *= inside
    have = z > 0

    person_med = person_has = None
    if max_gap is not None:
        person_med, person_has = _masked_median(z, have)
        far = np.abs(z - person_med[:, None]) > max_gap
        far &= have
        if far.any():
            z[far] = 0.0
            have ^= far
            person_med, person_has = _masked_median(z, have)
    source = have.astype(np.int8)

    need = det > have  # detected without depth (have implies det)
    if need.any():
        _search_windows(
            z, source, need, flat, (H, W), frame_base, uvi, camera, window, max_window,
            window_metres, max_gap, person_med, person_has,
        )  # fmt: skip
        if need.any():
            med_all, has_all = _masked_median(z, z > 0)
            fill = need & has_all[:, None]
            z = np.where(fill, med_all[:, None], z)
            source[fill] = 4
            need &= ~fill

    # need: detected, still without depth (failed)
    ok = det > need
    zf = z * ok
    points = np.empty((P, J, 3), np.float32)
    # x = Z (u - cx) / fx, y = Z (v - cy) / fy, in the dtypes of the scalar formula
    xy = zf[..., None] * (uv - _camera_consts(camera, uv.dtype)[0])
    points[..., :2] = xy / _camera_consts(camera, xy.dtype)[1]
    points[..., 2] = zf
    return LiftResult(
        points=points,
        detected=det,
        depth_recovered=ok & (source >= 2),
        depth_failed=need,
        depth=zf.astype(np.float32, copy=False),
        depth_source=source,
    )


#: keypoint dtypes the compiled kernel takes; it takes float32 depth only (its window sums
#: are exact in float64 in any order, so the loop and numpy's pairwise sum agree)
_KERNEL_UV = (np.dtype(np.float32), np.dtype(np.float64))


def _compiled_kernel() -> Any:
    """:func:`rposelib.pose3d._lift_kernel.lift_kernel`, or None (see :func:`compiled_kernel`)."""
    return compiled_kernel("rposelib.pose3d._lift_kernel", "lift_kernel")


def compiled_lifting() -> bool:
    """True when :func:`lift` runs its compiled kernel (``numba`` installed, not disabled)."""
    return _compiled_kernel() is not None


def _lift_compiled(
    kernel: Any,
    uv: np.ndarray,
    det: np.ndarray,
    d: np.ndarray,
    fi: np.ndarray | None,
    camera: Camera,
    window: int,
    max_window: int,
    window_metres: float | None,
    max_gap: float | None,
) -> LiftResult:
    """:func:`lift` after its checks, in one compiled pass (see ``_lift_kernel``)."""
    P, J = det.shape
    H, W = camera.shape
    base = np.zeros(P, np.int64) if fi is None else fi * (H * W)
    cam = _camera_consts(camera, uv.dtype)
    cam4 = np.concatenate(cam)  # cx, cy, fx, fy
    points = np.empty((P, J, 3), np.float32)
    z = np.empty((P, J), np.float32)
    source = np.empty((P, J), np.int8)
    failed = np.empty((P, J), bool)
    status = kernel(
        np.ascontiguousarray(uv), np.ascontiguousarray(det), d.reshape(-1), base, H, W,
        int(window), int(max_window),
        -1.0 if window_metres is None else float(window_metres * camera.fx),
        -1.0 if max_gap is None else float(max_gap),
        cam4, points, z, source, failed,
    )  # fmt: skip
    if status:
        raise ValueRangeError(_DEPTH_VALUES_MSG)
    return LiftResult(
        points=points,
        detected=det,
        depth_recovered=source >= 2,
        depth_failed=failed,
        depth=z,
        depth_source=source,
    )


_CONSTS: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
_CAMERA_CONSTS: dict[tuple[float, float, float, float, str], tuple[np.ndarray, np.ndarray]] = {}


def _consts(W: int, H: int) -> tuple[np.ndarray, np.ndarray]:
    """(2,) uint64 ``(W, H)`` bounds and (2,) int64 ``(1, W)`` strides of a (u, v) pixel."""
    c = _CONSTS.get((W, H))
    if c is None:
        c = _CONSTS[(W, H)] = (np.array([W, H], np.uint64), np.array([1, W], np.int64))
    return c


def _camera_consts(camera: Camera, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    """(2,) ``(cx, cy)`` and ``(fx, fy)`` in ``dtype`` (as a Python float meets that dtype)."""
    key = (camera.cx, camera.cy, camera.fx, camera.fy, np.dtype(dtype).str)
    c = _CAMERA_CONSTS.get(key)
    if c is None:
        c = _CAMERA_CONSTS[key] = (
            np.array([camera.cx, camera.cy], dtype),
            np.array([camera.fx, camera.fy], dtype),
        )
    return c


def _search_windows(
    z: np.ndarray,
    source: np.ndarray,
    need: np.ndarray,
    flat: np.ndarray,
    shape: tuple[int, int],
    frame_base: np.ndarray | None,
    uvi: np.ndarray,
    camera: Camera,
    window: int,
    max_window: int,
    window_metres: float | None,
    max_gap: float | None,
    person_med: np.ndarray | None,
    person_has: np.ndarray | None,
) -> None:
    """Steps 1 and 2 of the missing-depth recovery, in place on ``z``, ``source``, ``need``.

    Widens the window step by step (half-sides ``r0, max(r0, 1)·2, max(r0, 1)·4, ...,
    max_window // 2``), each step only for the landmarks still without depth; most
    holes are filled by the first, smallest window.

    Args:
        z: (P, J) depth, metres (0 = none); filled where a window finds a depth.
        source: (P, J) int8 depth source codes; 2 (first window) or 3 (widened).
        need: (P, J) bool, detected without depth; cleared where filled.
        flat: the raveled depth, (H·W,) or (F·H·W,).
        shape: (H, W).
        frame_base: (P,) int64 offset of each person's frame in ``flat``, or None.
        uvi: (P, J, 2) int64 pixel (u, v) of each landmark.
        camera, window, max_window, window_metres, max_gap: as in :func:`lift`.
        person_med, person_has: (P,) the person's median direct depth and whether
            it has one (computed here if ``window_metres`` needs them).
    """
    P, J = need.shape
    rmax = max_window // 2
    if window_metres is not None and person_med is None:
        person_med, person_has = _masked_median(z, z > 0)
    idx = need.reshape(-1).nonzero()[0]  # flat (p * J + j) of the landmarks without depth
    rows = idx // J
    vu = uvi.reshape(-1, 2).take(idx, axis=0)  # (M, 2) u, v
    if window_metres is not None:
        side = np.where(
            person_has, window_metres * camera.fx / np.maximum(person_med, 1e-6), window
        )
        side = np.minimum(np.maximum(np.rint(side), 3), max_window).astype(np.int64)
        radius0: np.ndarray | int = (side // 2)[rows]
    else:
        radius0 = int(window) // 2
    base = None if frame_base is None else frame_base[rows]
    gap = None
    if max_gap is not None:
        gap = (person_med[rows], person_has[rows], max_gap)  # type: ignore[index]
    zflat, sflat, nflat = z.reshape(-1), source.reshape(-1), need.reshape(-1)
    step = 0
    while idx.size:
        if isinstance(radius0, int):
            r: np.ndarray | int = min(radius0 if step == 0 else max(radius0, 1) * 2**step, rmax)
        else:
            r = np.minimum(radius0 if step == 0 else np.maximum(radius0, 1) * 2**step, rmax)
        zs = _window_mean(flat, shape, base, vu, r, gap)
        found = zs > 0
        hit = idx[found]
        zflat[hit] = zs[found]
        sflat[hit] = 2 if step == 0 else 3
        nflat[hit] = False
        if (r if isinstance(r, int) else int(r.min(initial=rmax))) >= rmax:
            break
        step += 1
        keep = ~found
        idx, vu = idx[keep], vu[keep]
        if not isinstance(radius0, int):
            radius0 = radius0[keep]
        if base is not None:
            base = base[keep]
        if gap is not None:
            gap = (gap[0][keep], gap[1][keep], gap[2])


_OFFSETS: dict[int, np.ndarray] = {}


def _offsets(r: int) -> np.ndarray:
    """(2r+1,) int64 ``-r ... r`` (cached)."""
    off = _OFFSETS.get(r)
    if off is None:
        off = _OFFSETS[r] = np.arange(-r, r + 1)
    return off


def _window_mean(
    flat: np.ndarray,
    shape: tuple[int, int],
    base: np.ndarray | None,
    vu: np.ndarray,
    radius: np.ndarray | int,
    gap: tuple[np.ndarray, np.ndarray, float] | None,
) -> np.ndarray:
    """Mean valid depth in square windows of half-side ``radius`` around pixels ``vu``.

    Only the M landmarks that need it are gathered (M is small), so this costs
    O(M · side²) instead of a full-frame filter. The values read are checked
    (:func:`_check_read_depth`).

    Args:
        flat: the raveled depth (H·W or F·H·W), metres.
        shape: (H, W).
        base: (M,) int64 offset of each landmark's frame in ``flat``, or None.
        vu: (M, 2) int64 pixel (u, v) of the window centres.
        radius: half-side in pixels, one int for all or (M,) int64.
        gap: ``(median (M,), has median (M,) bool, max_gap metres)``: readings
            farther than ``max_gap`` from the person's median are holes; or None.

    Returns:
        (M,) float64 metres, 0 where the window holds no valid reading.
    """
    H, W = shape
    varying = not isinstance(radius, int)
    R = int(radius.max(initial=0)) if varying else radius  # type: ignore[union-attr]
    off = _offsets(R)
    # (u - R, v - R) < (W - 2R, H - 2R) unsigned: every window lies inside the image
    if (
        not varying
        and (W > 2 * R < H)
        and ((vu - R).view(np.uint64) < _consts(W - 2 * R, H - 2 * R)[0]).all()
    ):
        # one gather with the window's flat offsets
        centre = vu @ _consts(W, H)[1]
        if base is not None:
            centre += base
        vals = flat.take(centre[:, None] + _flat_offsets(R, W))  # (M, S*S)
        _check_read_depth(vals)
        good = vals > 0
    else:
        vv = vu[:, 1:] + off  # (M, S)
        uu = vu[:, :1] + off
        vok = vv.view(np.uint64) < H
        uok = uu.view(np.uint64) < W
        if varying:
            inr = np.abs(off) <= radius[:, None]  # type: ignore[index]
            vok &= inr
            uok &= inr
        vv *= vok
        vv *= W
        uu *= uok
        if base is not None:
            vv += base[:, None]
        lin = vv[:, :, None] + uu[:, None, :]  # outside pixels read pixel 0, masked below
        M = vu.shape[0]
        vals = flat.take(lin).reshape(M, -1)
        _check_read_depth(vals)
        good = vals > 0
        good &= (vok[:, :, None] & uok[:, None, :]).reshape(M, -1)
    if gap is not None:
        med, has, g = gap
        dist = np.abs(vals - med[:, None])
        # people without a median keep every reading: their threshold is +inf
        limit = np.where(has, np.asarray(g, dist.dtype), np.asarray(np.inf, dist.dtype))
        good &= dist <= limit[:, None]
    n = good.sum(axis=1)
    tot = (vals * good).sum(axis=1, dtype=np.float64)
    return np.divide(tot, n, out=np.zeros(n.shape), where=n > 0)


_FLAT_OFFSETS: dict[tuple[int, int], np.ndarray] = {}


def _flat_offsets(r: int, W: int) -> np.ndarray:
    """(S*S,) int64 flat offsets ``dv * W + du`` of a window of half-side r (cached)."""
    key = (r, W)
    off = _FLAT_OFFSETS.get(key)
    if off is None:
        d = np.arange(-r, r + 1)
        off = _FLAT_OFFSETS[key] = (d[:, None] * W + d[None, :]).reshape(-1)
    return off


# --------------------------------------------------------------------------------------
# acceptance rule and dummy fill
# --------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------
# lift + accept + recover
# --------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------
# straightforward per-person references (tests and benchmark)
# --------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------
# analysis on frames with ground truth (notebooks 02 and 03)
# --------------------------------------------------------------------------------------
@dataclass
class GroundTruthLift:
    """Every ground-truth person of some frames, lifted from 2D keypoints aligned with it.

    Attributes:
        lifted: (N, J, 3) float32 metres, the lifted landmarks (0 where missed).
        gt: (N, J, 3) float32 metres, the true joints.
        keypoints: (N, J, 3) float32 the u, v, score that were lifted.
        detected: (N, J) bool, score > 0.
        available: (N, J) bool, detected and lifted with some depth.
        visible: (N, J) bool, the joint is seen by the sensor (not occluded).
        valid: (N, J) bool, the joint has a ground-truth label.
        depth_source: (N, J) int8, see :attr:`LiftResult.DEPTH_SOURCES`.
        frame: (N,) int64 frame index of each person.
    """

    lifted: np.ndarray
    gt: np.ndarray
    keypoints: np.ndarray
    detected: np.ndarray
    available: np.ndarray
    visible: np.ndarray
    valid: np.ndarray
    depth_source: np.ndarray
    frame: np.ndarray

    def __len__(self) -> int:
        return int(self.gt.shape[0])

    @property
    def error(self) -> np.ndarray:
        """(N, J, 3) float64 signed error ``lifted - gt``, metres (NaN where not available)."""
        e = self.lifted.astype(np.float64) - self.gt
        return np.where(self.available[..., None], e, np.nan)


def ground_truth_keypoints(frames: list, score: float = 1.0) -> list[np.ndarray]:
    """Exact 2D keypoints of every person: the projected joints, score 0 outside the image.

    Args:
        frames: :class:`rposelib.frames.Frame` list.
        score: score of the joints inside the image.

    Returns:
        Per frame a (P_i, J, 3) float32 array aligned with ``frame.people``.
    """
    out = []
    for fr in frames:
        uv = fr.joints2d()
        inside = fr.camera.contains(uv)
        s = np.where(inside, np.float32(score), np.float32(0.0))[..., None]
        out.append(np.concatenate([uv, s], axis=-1).astype(np.float32))
    return out


def lift_ground_truth(
    frames: list, keypoints: list[np.ndarray] | None = None, **lift_kwargs
) -> GroundTruthLift:
    """Lift every ground-truth person of ``frames`` from keypoints aligned with ``frame.people``.

    Args:
        frames: frames with ground truth (all with the same camera for one batched call).
        keypoints: per frame (P_i, J, 3) u, v, score in the order of ``frame.people``
            (e.g. :func:`ground_truth_keypoints` or ``rposelib.pose3d.pairs.NoisyGroundTruth2D``);
            ``None`` = the exact projections.
        **lift_kwargs: passed to :func:`lift`.

    Returns:
        :class:`GroundTruthLift` with one row per ground-truth person.
    """
    if keypoints is None:
        keypoints = ground_truth_keypoints(frames)
    if len(keypoints) != len(frames):
        raise ShapeError(f"{len(keypoints)} keypoint arrays for {len(frames)} frames")
    counts = [fr.num_people for fr in frames]
    for i, (k, n) in enumerate(zip(keypoints, counts, strict=True)):
        if np.asarray(k).shape != (n, NUM_JOINTS, 3):
            raise ShapeError(
                f"keypoints of frame {i} have shape {np.asarray(k).shape}, expected "
                f"({n}, {NUM_JOINTS}, 3) aligned with its people"
            )
    J = NUM_JOINTS
    kp = (
        np.concatenate([np.asarray(k, np.float32) for k in keypoints])
        if frames
        else np.zeros((0, J, 3), np.float32)
    )
    fi = np.repeat(np.arange(len(frames)), counts).astype(np.int64)
    cams = {repr(fr.camera) for fr in frames}
    if len(cams) <= 1 and frames:
        res = lift(
            kp,
            np.stack([fr.depth for fr in frames]),
            frames[0].camera,
            frame_index=fi,
            **lift_kwargs,
        )
        parts = [res]
    else:
        parts = [
            lift(np.asarray(k, np.float32), fr.depth, fr.camera, **lift_kwargs)
            for fr, k in zip(frames, keypoints, strict=True)
        ]

    def cat(attr: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        arrs = [getattr(r, attr) for r in parts]
        return np.concatenate(arrs).astype(dtype) if arrs else np.zeros((0, *shape), dtype)

    def gt_cat(method: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        arrs = [getattr(fr, method)() for fr in frames]
        return np.concatenate(arrs).astype(dtype) if arrs else np.zeros((0, *shape), dtype)

    return GroundTruthLift(
        lifted=cat("points", (J, 3), np.float32),
        gt=gt_cat("joints3d", (J, 3), np.float32),
        keypoints=kp,
        detected=cat("detected", (J,), bool),
        available=cat("available", (J,), bool),
        visible=gt_cat("visible", (J,), bool),
        valid=gt_cat("valid", (J,), bool),
        depth_source=cat("depth_source", (J,), np.int8),
        frame=fi,
    )

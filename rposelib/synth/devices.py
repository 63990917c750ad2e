"""Depth sensors per device, modelled from how each one measures depth.

Each device turns the clean ray-cast depth of a scene (``(H, W)`` float32
metres, 0 where nothing was hit) and, optionally, the near-infrared
reflectance of the surface seen at every pixel into what that sensor would
report: ``(H, W)`` float32 metres, whole millimetres
(:func:`rposelib.synth.sensor.quantize_mm`), 0 = no reading, never NaN.
The old generic models of :mod:`rposelib.synth.sensor` stay as they were (the
shipped checkpoints were trained on them); these models stand beside them.

**Structured light** (:class:`StructuredLight`: the Asus Xtion of ITOP, the
Kinect v1 of UTD-MHAD; both PrimeSense designs). An infrared projector a
baseline ``b`` beside the IR camera casts a fixed dot pattern; the camera
finds each pixel's pattern patch in a stored reference image by block matching
along the row and reads a disparity ``d = b * f / z`` (pixels of the native
640-px image, in 1/8-px steps). What follows from that:

1. *projector shadow*: a surface point that the projector cannot see carries no
   pattern. In projector coordinates ``u_p = u - s * d`` (``s`` = side of the
   projector, +1 at +x of the camera) a point is occluded when a pixel on the
   projector's side of it in the same row has a smaller (``s = +1``) or larger
   (``s = -1``) ``u_p``: that nearer surface crossed the projector's ray. The
   shadow therefore lies on *one* side of an object, ``b * f * (1/z_near -
   1/z_far)`` pixels wide, never all around it;
2. *block matching*: the correlation window (about 9x9 native pixels) straddles
   depth edges; the patch with the stronger texture (the nearer surface) wins,
   so foreground bleeds 1-2 output pixels onto the background and into shadows
   narrower than about twice that (why real ITOP people show no shadow at a
   1 m gap to the wall, while furniture a few metres closer casts wide ones),
   and edges come out blocky; a few edge pixels get an interpolated disparity;
3. *signal dropouts*: the dots' brightness in the IR image falls as
   ``reflectance * cos(incidence) / z**2``; where it sinks below the matcher's
   threshold (dark hair and cloth, grazing floors, far walls) readings drop
   out in blobs of about the window's size;
4. *disparity noise and quantisation*: correlated plus white noise in
   disparity, then rounding to ``1/subpixel`` native pixels, so both the noise
   and the depth step grow with ``z**2`` (2.6 cm at 3 m for ITOP, measured on the
   real frames' depth levels);
5. *range*: the firmware reports nothing beyond the last disparity level it
   accepts (4.238 m on every real ITOP frame) or nearer than the minimum range.

**Time of flight** (:class:`TimeOfFlight`: the Kinect v2 of CMU Panoptic). The
camera floods the scene with modulated infrared light and measures the phase
of the returned signal at every pixel. What follows from that:

1. *mixed ("flying") pixels*: a pixel whose footprint straddles a depth jump
   integrates light from both surfaces and reports a depth between them; the
   on-board flying-pixel filter then zeroes most pixels near jumps (real
   Kinect v2 frames have ~80% zeros in the 2-px band outside a person), the
   survivors are the flying pixels;
2. *signal*: the received amplitude is ``reflectance * cos(incidence) *
   illumination(angle off axis) / z**2``; the illumination of the diffused
   laser falls off towards the image corners. Low signal gives per-pixel
   *speckle dropouts* (more towards the periphery, on dark materials, far
   away) and *noise* of standard deviation ``~ 1 / sqrt(signal)``, i.e.
   ``~ z / sqrt(reflectance)``;
3. *multipath*: light bounced off a second surface first travels further; near
   concave corners (floor meets wall) it biases the depth upward and makes the
   phase inconsistent (more dropouts). The corner strength is a local
   concavity of the clean depth: on a plane ``1/z`` is linear in the pixel
   coordinates, so ``box_mean(1/z) - 1/z > 0`` exactly where two planes meet
   in a concave crease;
4. *range*: readings fade out with the signal and stop at ``max_range_m``.

Both derive from :class:`DepthDevice`, which holds what they share: the
checks of ``apply``, its opening and its range cut; each device writes only
its physics. Every parameter of every device is in :data:`DEVICES`, with its
physical meaning and source in the class docstrings; ``jitter`` gives, per
device, the range within which :meth:`DepthDevice.jittered` draws a frame's
parameters (unit-to-unit and scene-to-scene variation).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from statistics import NormalDist
from typing import TypeVar

import cv2
import numpy as np

from rposelib.camera import Camera
from rposelib.errors import ConfigError, ShapeError, ValueRangeError, describe_array
from rposelib.synth.sensor import quantize_mm

__all__ = [
    "DepthDevice",
    "StructuredLight",
    "TimeOfFlight",
    "DEVICES",
    "get_device",
    "XTION_ITOP",
    "KINECT_V1_UTD",
    "KINECT_V2_PANOPTIC",
]

_F32 = np.float32
_K3 = np.ones((3, 3), np.uint8)
_DISK5 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
_K5 = np.ones((5, 5), np.uint8)
#: relative illumination maps of the time-of-flight devices, per camera (read-only)
_ILLUM_CACHE: dict[tuple, np.ndarray] = {}


# --------------------------------------------------------------------------- checks
def _check_inputs(
    who: str,
    clean: np.ndarray,
    rng: np.random.Generator,
    camera: Camera,
    reflectance: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate the arguments of ``apply``; returns float32 ``clean`` and ``reflectance``."""
    if not isinstance(camera, Camera):
        raise ValueRangeError(
            f"{who}: camera must be an rposelib Camera, got {type(camera).__name__}"
        )
    if not isinstance(rng, np.random.Generator):
        raise ValueRangeError(
            f"{who}: rng must be a numpy.random.Generator, got {type(rng).__name__}"
        )
    if not isinstance(clean, np.ndarray) or clean.ndim != 2:
        raise ShapeError(f"{who}: clean must be a (H, W) array, got {describe_array(clean)}")
    if clean.dtype.kind != "f":
        raise ShapeError(f"{who}: clean must be float metres, got {describe_array(clean)}")
    if clean.shape != camera.shape:
        raise ShapeError(
            f"{who}: clean has shape {clean.shape} but camera {camera.name!r} is {camera.shape}"
        )
    z = np.ascontiguousarray(clean, dtype=_F32)
    if not np.isfinite(z).all():
        raise ValueRangeError(f"{who}: clean contains NaN or inf (use 0 for 'nothing hit')")
    if z.size and float(z.min()) < 0:
        raise ValueRangeError(f"{who}: clean must be >= 0 metres, got min {float(z.min())}")
    if reflectance is None:
        return z, None
    if not isinstance(reflectance, np.ndarray) or reflectance.shape != clean.shape:
        raise ShapeError(
            f"{who}: reflectance must have the shape of clean {clean.shape}, "
            f"got {describe_array(reflectance)}"
        )
    if reflectance.dtype.kind != "f":
        raise ShapeError(
            f"{who}: reflectance must be float in [0, 1], got {describe_array(reflectance)}"
        )
    r = np.ascontiguousarray(reflectance, dtype=_F32)
    if not np.isfinite(r).all() or (r.size and (float(r.min()) < 0 or float(r.max()) > 1)):
        raise ValueRangeError(f"{who}: reflectance must be finite and in [0, 1]")
    return z, r


# --------------------------------------------------------------------------- random fields
def _smooth_normal(rng: np.random.Generator, H: int, W: int, cell: int) -> np.ndarray:
    """(H, W) float32, unit-variance Gaussian noise correlated over ``cell`` pixels."""
    c = max(int(cell), 1)
    h, w = (H + c - 1) // c + 1, (W + c - 1) // c + 1
    cells = rng.standard_normal((h, w), dtype=_F32)
    # straight to (H, W): contiguous, cells about ``c`` pixels apart
    up = cv2.resize(cells, (W, H), interpolation=cv2.INTER_LINEAR)
    # bilinear interpolation shrinks the variance (to about 0.44 in 2D)
    up *= _F32(1.0 / 0.67)
    return up


def _dropped(log_signal: np.ndarray, log_floor: float, width: float, g: np.ndarray) -> np.ndarray:
    """Dropout test ``u < sigmoid((log_floor - log_signal) / width)`` written with ``g``.

    ``g`` is a standard normal (white or smooth) field; ``u = Phi(g)`` is then
    uniform and ``logit(u) ~ 1.702 g`` (the logistic approximation of the normal
    CDF), so the test becomes ``log_signal < log_floor - 1.702 width g``: half
    of the pixels drop out where the signal equals the floor, fewer above it.
    """
    lim = g * _F32(-1.702 * width)
    lim += _F32(log_floor)
    return log_signal < lim


def _probit(p: float) -> np.float32:
    """Standard normal quantile of ``p`` (``-inf`` / ``+inf`` outside (0, 1))."""
    if p <= 0.0:
        return _F32(-np.inf)
    if p >= 1.0:
        return _F32(np.inf)
    return _F32(NormalDist().inv_cdf(p))


def _speckle(
    rng: np.random.Generator, ratio: np.ndarray, steepness: int, work: np.ndarray
) -> np.ndarray:
    """Per-pixel dropouts with probability ``1 / (1 + ratio ** steepness)``.

    ``ratio`` is the received signal over the floor (1 = half drop out); the
    test ``u < 1 / (1 + r**k)`` is evaluated as ``u * r**k < 1 - u`` (integer
    power: multiplications only). Equivalent to a logistic in ``log r`` of
    width ``1 / steepness``. ``ratio`` is overwritten; ``work`` is a float32
    scratch array of the same shape.

    Returns:
        (H, W) bool, True = dropped.
    """
    np.minimum(ratio, _F32(1e6), out=ratio)
    np.copyto(work, ratio)
    for _ in range(int(steepness) - 1):
        work *= ratio
    u = rng.random(ratio.shape, dtype=_F32, out=ratio)
    work *= u
    np.subtract(_F32(1.0), u, out=u)
    return work < u


def _white(
    rng: np.random.Generator, H: int, W: int, sigma: float, out: np.ndarray | None = None
) -> np.ndarray:
    """(H, W) float32 white noise, zero mean, standard deviation ``sigma`` (uniform).

    Uniform rather than Gaussian: numpy draws float32 uniforms several times
    faster, and after the correlated part and the quantisation the shape of
    the per-pixel part does not show. ``out``: an (H, W) float32 array to fill.
    """
    w = rng.random((H, W), dtype=_F32, out=out)
    w -= _F32(0.5)
    w *= _F32(sigma * np.sqrt(12.0))
    return w


_PAIR_X = np.ones((1, 2), np.uint8)
_PAIR_Y = np.ones((2, 1), np.uint8)


def _slope2(zf: np.ndarray, focal: float) -> np.ndarray:
    """Squared surface slope ``(|grad z| * f / z) ** 2`` (tan**2 of the tilt), jump-robust.

    Of the forward and backward difference the smaller one is taken (a jump
    only spoils one of them; ``cv2.erode`` with a 2-px kernel), so depth edges
    are not mistaken for grazing surfaces.

    Args:
        zf: (H, W) float32 metres, > 0 everywhere (holes filled with anything).
        focal: focal length, pixels.
    """
    H, W = zf.shape
    ax = np.empty_like(zf)
    np.subtract(zf[:, 1:], zf[:, :-1], out=ax[:, 1:])
    ax[:, 0] = 0.0
    np.abs(ax, out=ax)
    gx = cv2.erode(ax, _PAIR_X, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
    ay = np.empty_like(zf)
    np.subtract(zf[1:], zf[:-1], out=ay[1:])
    ay[0] = 0.0
    np.abs(ay, out=ay)
    gy = cv2.erode(ay, _PAIR_Y, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
    gx *= gx
    gy *= gy
    gx += gy
    zz = zf * zf
    zz *= _F32(1.0 / (focal * focal))
    gx /= zz
    return gx


def _jitter(dev, rng: np.random.Generator):
    """Copy of ``dev`` with each parameter named in ``dev.jitter`` drawn uniformly in range."""
    if not isinstance(rng, np.random.Generator):
        raise ValueRangeError(
            f"{dev.name}.jittered: rng must be a numpy.random.Generator, got {type(rng).__name__}"
        )
    changes = {}
    for key, lo, hi in dev.jitter:
        v = float(rng.uniform(lo, hi))
        if isinstance(getattr(dev, key), int):
            v = int(round(v))
        changes[key] = v
    return replace(dev, **changes)


def _check_jitter(dev) -> None:
    names = {f.name for f in fields(dev)}
    for item in dev.jitter:
        if len(item) != 3 or item[0] not in names or not item[1] <= item[2]:
            raise ConfigError(f"{dev.name}: bad jitter entry {item!r} (need (field, lo, hi))")


# --------------------------------------------------------------------------- the base device
_D = TypeVar("_D", bound="DepthDevice")


class DepthDevice:
    """What every depth device shares: the checks, the opening and the close of ``apply``.

    A device is a frozen dataclass deriving from this class, with at least the
    fields ``name``, ``min_range_m``, ``max_range_m`` and ``jitter`` (see
    :class:`StructuredLight`, :class:`TimeOfFlight`); it writes only its
    physics, :meth:`_measure`. :meth:`apply` checks the inputs, hands the
    float32 depth, its hit mask and the reflectance to :meth:`_measure`, then
    drops the readings outside ``[min_range_m, max_range_m]`` and rounds to
    whole millimetres.
    """

    name: str
    min_range_m: float
    max_range_m: float
    jitter: tuple[tuple[str, float, float], ...]

    def jittered(self: _D, rng: np.random.Generator) -> _D:
        """This device with its ``jitter`` parameters drawn for one frame (uniform in range)."""
        return _jitter(self, rng)

    def apply(
        self,
        clean: np.ndarray,
        rng: np.random.Generator,
        camera: Camera,
        reflectance: np.ndarray | None = None,
    ) -> np.ndarray:
        """What this camera reports for a scene.

        Args:
            clean: (H, W) float32 metres, the ray-cast depth, 0 = nothing hit.
            rng: the frame's random generator (the result depends only on its state).
            camera: intrinsics of ``clean`` (its shape must match).
            reflectance: (H, W) float in [0, 1], near-infrared albedo of the
                surface at each pixel; None = 0.5 everywhere.

        Returns:
            (H, W) float32 metres, whole millimetres, 0 = no reading.

        Raises:
            ShapeError: wrong shape or dtype of ``clean`` or ``reflectance``.
            ValueRangeError: NaN/inf/negative ``clean``, reflectance outside [0, 1].
        """
        z, refl = _check_inputs(f"{self.name}.apply", clean, rng, camera, reflectance)
        zn, valid = self._measure(z, z > 0, refl, rng, camera)
        # the range the firmware reports
        valid &= zn >= _F32(self.min_range_m)
        valid &= zn <= _F32(self.max_range_m)
        zn *= valid
        return quantize_mm(zn)

    def _measure(
        self,
        z: np.ndarray,
        hit: np.ndarray,
        refl: np.ndarray | None,
        rng: np.random.Generator,
        camera: Camera,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The device's physics: its depth before the range cut, and where it reads.

        Args:
            z: (H, W) float32 metres, the checked clean depth, 0 = nothing hit.
            hit: (H, W) bool, ``z > 0``.
            refl: (H, W) float32 in [0, 1], or None (0.5 everywhere).
            rng: the frame's random generator.
            camera: intrinsics of ``z``.

        Returns:
            zn: (H, W) float32 metres (may be overwritten by :meth:`apply`);
            valid: (H, W) bool, False where the device gives no reading.
        """
        raise NotImplementedError(f"{type(self).__name__} must define _measure")


# --------------------------------------------------------------------------- structured light
@dataclass(frozen=True)
class StructuredLight(DepthDevice):
    """A PrimeSense-type structured-light depth camera (Asus Xtion, Kinect v1).

    Lengths in metres, ``*_px`` in pixels of the output image unless said
    "native" (the sensor's 640-px-wide disparity image). Sources: the
    geometry and 1/8-px disparity steps follow Khoshelham & Elberink, "Accuracy
    and resolution of Kinect depth data for indoor mapping applications"
    (Sensors 2012) and Konolige & Mihelich's technical description of Kinect
    calibration; the depth levels, range end, dead columns and shadow side were
    measured on the real ITOP frames of ``../shared/real/`` (see each field).

    Attributes:
        name: device key in :data:`DEVICES`.
        baseline_m: projector-camera baseline (7.5 cm on both PrimeSense
            designs; the real ITOP depth levels ``z_k = 8 b f_native / k``
            give ``b * f_native = 42.9`` m px with ``f_native = 2 fx``).
        projector_side: +1 projector at +x of the IR camera (shadows on the
            image's left of objects), -1 at -x (shadows on the right).
        native_width: width of the disparity image the matcher works on;
            disparities are computed with ``fx * native_width / camera.width``.
        subpixel: disparity steps per native pixel (PrimeSense: 8).
        min_range_m, max_range_m: nearest and farthest reading the firmware
            reports (after quantisation).
        sigma_disp_corr, sigma_disp_white: standard deviation, native pixels,
            of the spatially correlated (over ``corr_cell_px``) and of the
            per-pixel disparity noise (tuned to the real body noise).
        corr_cell_px: correlation length of the disparity noise (the
            matcher's window makes neighbouring errors alike).
        bleed_px: mean radius, output pixels, by which a nearer surface bleeds
            over a farther one or into a pattern-less pixel (about half the
            9x9 native correlation window); varies along edges in 0..2 px.
        edge_jump_rel: a neighbour ``r`` pixels away counts as a nearer surface
            when its disparity is larger by ``r * edge_jump_rel`` (relative).
        edge_mix_prob: share of bled edge pixels that get a disparity
            interpolated between the two surfaces (the matcher's sub-pixel
            peak fit across an edge).
        signal_floor: received dot brightness ``reflectance * cos**p / z**2``
            (m^-2) at which half the readings drop out (very dark hair or cloth,
            reflectance ~0.05, at 3 m; a light wall at 4.2 m keeps its readings,
            as on the real ITOP frames).
        signal_width: width, in natural-log units, of the dropout transition.
        grazing_power: the dots' brightness goes as ``cos(incidence) ** grazing_power``
            (below Lambert's 1: the matcher needs contrast, not brightness, and
            the real ITOP floors and body sides keep their readings).
        blob_cell_px: size of the dropout blobs.
        dead_cols_left, dead_cols_right: image columns without readings at the
            left/right border (the matcher's search runs off the reference
            pattern; 3 on the left of every real ITOP frame).
        jitter: ``(field, low, high)`` per parameter that varies per frame.
    """

    name: str
    baseline_m: float = 0.075
    projector_side: int = -1
    native_width: int = 640
    subpixel: int = 8
    min_range_m: float = 0.5
    max_range_m: float = 4.24
    sigma_disp_corr: float = 0.08
    sigma_disp_white: float = 0.03
    corr_cell_px: int = 4
    bleed_px: float = 1.8
    edge_jump_rel: float = 0.03
    edge_mix_prob: float = 0.08
    signal_floor: float = 0.006
    signal_width: float = 0.3
    grazing_power: float = 0.5
    blob_cell_px: int = 4
    dead_cols_left: int = 0
    dead_cols_right: int = 0
    jitter: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.projector_side not in (-1, 1):
            raise ConfigError(f"{self.name}: projector_side must be +1 or -1")
        if not (0 < self.min_range_m < self.max_range_m and self.baseline_m > 0):
            raise ConfigError(f"{self.name}: need 0 < min_range_m < max_range_m, baseline_m > 0")
        _check_jitter(self)

    def shadow(self, clean: np.ndarray, camera: Camera) -> np.ndarray:
        """(H, W) bool: pixels the projector cannot see (occluded in the same row).

        Args:
            clean: (H, W) float32 metres, 0 = nothing hit.
            camera: intrinsics of ``clean``.
        """
        z = np.asarray(clean, dtype=_F32)
        with np.errstate(divide="ignore"):
            d = _F32(self.baseline_m * camera.fx) / z
        d[z <= 0] = 0.0
        return self._shadow(d)

    def _shadow(self, disp: np.ndarray) -> np.ndarray:
        """Shadow mask from the output-pixel disparity ``b f / z`` (0 = nothing hit).

        The projector sees a point of column ``u`` at column ``u_p = u - s d``.
        Walking away from the projector's side, a point is occluded when an
        earlier pixel (on the projector's side) already reached a ``u_p``
        beyond it; a running min/max per row finds that in one pass. Pixels
        with nothing hit have ``d = 0`` and never occlude.
        """
        H, W = disp.shape
        cols = np.arange(W, dtype=_F32)
        tol = _F32(0.05)
        if self.projector_side > 0:
            up = cols - disp  # occluders lie to the right (larger u)
            run = np.minimum.accumulate(up[:, ::-1], axis=1)[:, ::-1]
            sh = np.zeros((H, W), bool)
            np.greater(up[:, :-1], run[:, 1:] + tol, out=sh[:, :-1])
        else:
            up = cols + disp  # occluders lie to the left
            run = np.maximum.accumulate(up, axis=1)
            sh = np.zeros((H, W), bool)
            np.less(up[:, 1:], run[:, :-1] - tol, out=sh[:, 1:])
        sh &= disp > 0
        return sh

    def _measure(self, z, hit, refl, rng, camera) -> tuple[np.ndarray, np.ndarray]:
        """Shadow, block matching, dropouts, disparity noise and steps, dead columns.

        Arguments and returns as in :meth:`DepthDevice._measure`.
        """
        H, W = z.shape
        bf = _F32(self.baseline_m * camera.fx)  # output-pixel disparity = bf / z
        disp = np.maximum(z, _F32(1e-3))
        np.divide(bf, disp, out=disp)
        disp *= hit
        # 1. projector shadow: no pattern, disparity 0
        disp *= ~self._shadow(disp)
        # 2. block matching: a nearer surface (or any pattern, into a pattern-less
        # pixel) within 1-2 px bleeds over; a neighbour r px away counts as
        # nearer when its disparity is larger by r * edge_jump_rel (so a slanted
        # floor is no edge); the radius varies along the edge (smooth field)
        d1 = cv2.dilate(disp, _K3)
        d2 = cv2.dilate(disp, _DISK5)
        g = _smooth_normal(rng, H, W, 3)
        t2, t1 = (_probit(self.bleed_px - k) for k in (1.0, 0.0))
        take2 = d2 > disp * _F32(1.0 + 2.0 * self.edge_jump_rel)
        take2 &= g < t2
        take1 = d1 > disp * _F32(1.0 + self.edge_jump_rel)
        take1 &= g < t1
        take1 &= ~take2
        bled = disp.copy()
        np.copyto(bled, d1, where=take1)
        np.copyto(bled, d2, where=take2)
        # a few bled pixels over a real surface get an interpolated disparity
        idx = np.flatnonzero((take1 | take2) & (disp > 0))
        u = rng.random(len(idx), dtype=_F32)
        idx, u = idx[u < self.edge_mix_prob], u[u < self.edge_mix_prob]
        if len(idx):
            a = u * _F32(1.0 / self.edge_mix_prob)  # uniform on [0, 1)
            bf_flat, d_flat = bled.reshape(-1), disp.reshape(-1)
            bf_flat[idx] = a * bf_flat[idx] + (_F32(1.0) - a) * d_flat[idx]
        valid = bled > 0
        # 3. signal dropouts in blobs, from dot brightness reflectance * cos**p / z**2,
        # on a half-resolution grid (the blobs are larger than 2 px anyway)
        zh = np.where(hit[::2, ::2], z[::2, ::2], bf / np.maximum(bled[::2, ::2], _F32(1e-3)))
        zh = np.clip(zh, _F32(0.1), _F32(50.0)).astype(_F32)
        logs = np.log1p(_slope2(zh, 0.5 * camera.fx))
        logs *= _F32(-0.5 * self.grazing_power)  # log cos(incidence) ** power
        logs -= _F32(2.0) * np.log(zh)
        if refl is None:
            logs += _F32(np.log(0.5))
        else:
            logs += np.log(np.maximum(refl[::2, ::2], _F32(1e-3)))
        gh = _smooth_normal(rng, zh.shape[0], zh.shape[1], max(self.blob_cell_px // 2, 1))
        drop = _dropped(logs, float(np.log(self.signal_floor)), self.signal_width, gh)
        up = cv2.resize(
            drop.view(np.uint8),
            (2 * drop.shape[1], 2 * drop.shape[0]),
            interpolation=cv2.INTER_NEAREST,
        )
        valid &= up[:H, :W] == 0
        # 4. disparity noise (correlated + white) and 1/subpixel quantisation, native pixels
        q = _F32(self.subpixel * self.native_width / camera.width)  # steps per output pixel
        steps = _smooth_normal(rng, H, W, self.corr_cell_px)
        steps *= _F32(self.sigma_disp_corr * self.subpixel)
        steps += _white(rng, H, W, self.sigma_disp_white * self.subpixel)
        bled *= q
        steps += bled
        np.rint(steps, out=steps)
        np.maximum(steps, _F32(1.0), out=steps)
        zn = np.divide(bf * q, steps, out=steps)
        # 5. dead border columns (the range: DepthDevice.apply)
        if self.dead_cols_left:
            valid[:, : self.dead_cols_left] = False
        if self.dead_cols_right:
            valid[:, W - self.dead_cols_right :] = False
        return zn, valid


# --------------------------------------------------------------------------- time of flight
@dataclass(frozen=True)
class TimeOfFlight(DepthDevice):
    """A continuous-wave time-of-flight depth camera (Kinect v2).

    Lengths in metres, ``*_px`` in output pixels. Sources: the noise and range
    behaviour follow Fankhauser et al., "Kinect v2 for mobile robot navigation:
    evaluation and modeling" (ICAR 2015) and Sarbolandi et al., "Kinect range
    sensing: structured-light versus time-of-flight Kinect" (CVIU 2015) (noise
    ~ 1/sqrt(amplitude), mixed pixels at edges, multipath in corners, dropouts
    on dark and far surfaces); the amounts were tuned on the real CMU Panoptic
    frames of ``../shared/real/`` (zeros outside people, speckle towards the
    corners, body noise).

    Attributes:
        name: device key in :data:`DEVICES`.
        min_range_m, max_range_m: nearest and farthest reading reported.
        sigma_ref_m: depth noise standard deviation for the reference signal
            (reflectance 0.5, fronto-parallel, on the optical axis, 1 m); the
            noise scales as ``sqrt(signal_ref / signal)``, i.e. ``~ z / sqrt(reflectance)``.
        sigma_max_m: cap of the noise standard deviation (weaker pixels drop out).
        noise_corr: share of the noise variance that is spatially correlated
            over ``corr_cell_px`` (the on-board smoothing filters).
        corr_cell_px: correlation length of that share.
        illum_radius, illum_exponent: the illumination (diffused laser times
            lens vignetting) falls off as ``exp(-(tan(angle off axis) /
            illum_radius) ** illum_exponent)``: flat in the middle, steep at the
            edge, as the speckle on the real Panoptic frames shows (few dropouts
            within ~25 degrees of the axis, dark corners beyond ~40 degrees).
        signal_floor: received amplitude ``reflectance * cos(incidence) *
            illumination / z**2`` (m^-2) at which half the pixels drop out.
        signal_steepness: the share dropped is ``1 / (1 + (signal / signal_floor)
            ** signal_steepness)`` per pixel (per-pixel speckle: the phase
            unwrapping fails pixel by pixel; 3 = a logistic of width 1/3 in log signal).
        grazing_power: amplitude ``~ cos(incidence) ** grazing_power`` (Lambert: 1).
        jump_abs_m, jump_rel: a depth jump is larger than ``jump_abs_m + jump_rel * z``
            between neighbours (what the flying-pixel filter looks for).
        mix_prob: share of the pixels within 1 px of a jump whose footprint
            mixes the two surfaces (depth uniformly between them).
        filter_bg: share of the pixels within 2 px beyond a nearer surface
            that the flying-pixel filter zeroes.
        filter_fg: share of the pixels within 1 px before a farther surface it zeroes.
        multipath_window_px: box size of the concavity measure.
        multipath_gain: depth bias per metre of concavity excess
            ``(box_mean(1/z) - 1/z) * z**2`` (indirect light travels further).
        multipath_drop_m: concavity excess that lowers the effective signal by
            a factor e (inconsistent phases between modulation frequencies).
        jitter: ``(field, low, high)`` per parameter that varies per frame.
    """

    name: str
    min_range_m: float = 0.5
    max_range_m: float = 8.0
    sigma_ref_m: float = 0.0025
    sigma_max_m: float = 0.06
    noise_corr: float = 0.5
    corr_cell_px: int = 3
    illum_radius: float = 0.65
    illum_exponent: float = 4.0
    signal_floor: float = 0.006
    signal_steepness: int = 3
    grazing_power: float = 1.0
    jump_abs_m: float = 0.05
    jump_rel: float = 0.02
    mix_prob: float = 0.8
    filter_bg: float = 0.8
    filter_fg: float = 0.5
    multipath_window_px: int = 15
    multipath_gain: float = 0.5
    multipath_drop_m: float = 0.05
    jitter: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        if not 0 < self.min_range_m < self.max_range_m:
            raise ConfigError(f"{self.name}: need 0 < min_range_m < max_range_m")
        _check_jitter(self)

    def _log_illumination(self, camera: Camera, stride: int = 1) -> np.ndarray:
        """Minus the log of the relative illumination at every ``stride``-th pixel (float32)."""
        key = (camera, stride, self.illum_radius, self.illum_exponent)
        cached = _ILLUM_CACHE.get(key)
        if cached is None:
            u = np.arange(0, camera.width, stride, dtype=np.float64)
            v = np.arange(0, camera.height, stride, dtype=np.float64)
            tan2 = ((v - camera.cy) / camera.fy)[:, None] ** 2 + ((u - camera.cx) / camera.fx) ** 2
            cached = ((tan2 / self.illum_radius**2) ** (0.5 * self.illum_exponent)).astype(_F32)
            cached.setflags(write=False)
            if len(_ILLUM_CACHE) > 16:
                _ILLUM_CACHE.clear()
            _ILLUM_CACHE[key] = cached
        return cached

    def concavity(self, clean: np.ndarray) -> np.ndarray:
        """(H, W) float32 metres: how far each pixel lies behind its local plane (>= 0).

        ``(box_mean(1/z) - 1/z) * z**2`` over a ``multipath_window_px`` box of
        hit pixels, 0 where the box holds a depth jump or no surface. Positive
        only in concave creases (on a plane ``1/z`` is linear in the pixel
        coordinates, so its box mean equals the centre value).

        Args:
            clean: (H, W) float32 metres, 0 = nothing hit.
        """
        z = np.asarray(clean, dtype=_F32)
        hit = z > 0
        zf = np.where(hit, z, _F32(100.0))
        thr = zf * _F32(self.jump_rel)
        thr += _F32(self.jump_abs_m)
        jump = cv2.dilate(zf, _K3) - cv2.erode(zf, _K3) > thr
        return self._concavity(zf, hit, jump, self.multipath_window_px)

    @staticmethod
    def _concavity(zf: np.ndarray, hit: np.ndarray, jump: np.ndarray, window: int) -> np.ndarray:
        """:meth:`concavity` from the far-filled depth, hit and jump masks, box ``window`` px."""
        k = (int(window) | 1,) * 2
        with np.errstate(divide="ignore"):
            inv = _F32(1.0) / zf
        inv *= hit
        num = cv2.boxFilter(inv, -1, k, borderType=cv2.BORDER_REFLECT)
        den = cv2.boxFilter(hit.astype(_F32), -1, k, borderType=cv2.BORDER_REFLECT)
        bad = (jump | ~hit).astype(_F32)
        near_jump = cv2.boxFilter(bad, -1, k, borderType=cv2.BORDER_REFLECT) > _F32(1e-6)
        np.maximum(den, _F32(1e-6), out=den)
        num /= den
        num -= inv
        num *= zf
        num *= zf
        np.maximum(num, _F32(0.0), out=num)
        num[near_jump] = 0.0
        return num

    def _measure(self, z, hit, refl, rng, camera) -> tuple[np.ndarray, np.ndarray]:
        """Mixed pixels and the flying-pixel filter, signal and speckle, noise, multipath.

        Arguments and returns as in :meth:`DepthDevice._measure`.
        """
        H, W = z.shape
        # (large temporaries are reused through ``out=``: fresh pages cost more
        # than the arithmetic on them)
        zf = z.copy()  # nothing hit: far away (100 m)
        np.copyto(zf, _F32(100.0), where=~hit)
        # 1. depth jumps: mixed pixels, then the on-board flying-pixel filter
        thr = zf * _F32(self.jump_rel)
        thr += _F32(self.jump_abs_m)
        mn3 = cv2.erode(zf, _K3)
        mx3 = cv2.dilate(zf, _K3)
        buf = np.subtract(mx3, mn3)
        jump = buf > thr
        # everything else of this step happens within 2 px of a jump: work on those pixels
        near = cv2.dilate(jump.view(np.uint8), _K5)
        cand = np.flatnonzero(near)
        zf_c, mn_c, mx_c = zf.reshape(-1)[cand], mn3.reshape(-1)[cand], mx3.reshape(-1)[cand]
        thr_c = thr.reshape(-1)[cand]
        hit_c = hit.reshape(-1)[cand]
        zm = z.copy()
        sel = jump.reshape(-1)[cand] & hit_c & (mx_c < _F32(99.0))
        idx = cand[sel]
        u = rng.random(len(idx), dtype=_F32)
        keep = u < self.mix_prob
        idx, u, lo, hi = idx[keep], u[keep], mn_c[sel][keep], mx_c[sel][keep]
        if len(idx):  # footprint shares: depth uniformly between the two surfaces
            zm.reshape(-1)[idx] = lo + u * _F32(1.0 / self.mix_prob) * (hi - lo)
        e5_c = cv2.erode(zf, _K5, dst=buf).reshape(-1)[cand]
        bg2 = zf_c - e5_c > thr_c  # within 2 px beyond a nearer surface
        fg1 = mx_c - zf_c > thr_c  # within 1 px before a farther one
        sel = (bg2 | fg1) & hit_c
        u = rng.random(int(sel.sum()), dtype=_F32)
        limit = np.where(bg2[sel], _F32(self.filter_bg), _F32(self.filter_fg))
        valid = hit.copy()
        valid.reshape(-1)[cand[sel][u < limit]] = False
        # 2. received amplitude reflectance * cos(incidence) * illumination / z**2, less
        # where multipath spoils the phase; incidence, illumination and multipath vary
        # smoothly and are evaluated on a half-resolution grid
        zh = np.ascontiguousarray(zf[::2, ::2])
        geo = np.log1p(_slope2(zh, 0.5 * camera.fx))
        geo *= _F32(-0.5 * self.grazing_power)  # log cos(incidence) ** power
        exc = self._concavity(zh, hit[::2, ::2], jump[::2, ::2], self.multipath_window_px // 2)
        geo -= exc * _F32(1.0 / max(self.multipath_drop_m, 1e-6))
        geo -= self._log_illumination(camera, 2)
        np.exp(geo, out=geo)
        size = (2 * zh.shape[1], 2 * zh.shape[0])
        amp = cv2.resize(geo, size, dst=mn3, interpolation=cv2.INTER_NEAREST)[:H, :W]
        excess = cv2.resize(exc, size, dst=thr, interpolation=cv2.INTER_LINEAR)[:H, :W]
        amp *= refl if refl is not None else _F32(0.5)
        np.multiply(zf, zf, out=mx3)
        amp /= mx3
        np.maximum(amp, _F32(1e-9), out=amp)
        np.multiply(amp, _F32(1.0 / self.signal_floor), out=buf)
        valid &= ~_speckle(rng, buf, self.signal_steepness, mx3)
        # 3. noise sigma_ref * sqrt(amp_ref / amp) (correlated + white), multipath bias
        sigma = np.sqrt(amp, out=amp)
        np.divide(_F32(self.sigma_ref_m * np.sqrt(0.5)), sigma, out=sigma)
        np.minimum(sigma, _F32(self.sigma_max_m), out=sigma)
        noise = _smooth_normal(rng, H, W, self.corr_cell_px)
        noise *= _F32(np.sqrt(self.noise_corr))
        noise += _white(rng, H, W, np.sqrt(1.0 - self.noise_corr), out=buf)
        noise *= sigma
        noise += zm
        excess *= _F32(self.multipath_gain)
        noise += excess
        return noise, valid  # (4. the range: DepthDevice.apply)


# --------------------------------------------------------------------------- the devices
#: Asus Xtion of ITOP (front view, 320x240 output of a 640-px disparity image).
#: Shadow side, dead columns, range end and depth levels measured on the real
#: ITOP frames (zero runs sit on the +u side of the nearer surface 2:1; columns
#: 0-2 are empty; no reading beyond 4.238 m, the last 1/8-px level below 4.24 m).
XTION_ITOP = StructuredLight(
    name="xtion",
    baseline_m=0.075,
    projector_side=-1,
    max_range_m=4.24,
    dead_cols_left=3,
    # flying pixels at > 0.3 m jumps: 12.7-15.4% on the real ITOP frames
    # (rposelib.synth.realism); 0.08 gave 8% on itop_v2 frames, 0.35 gives ~13%
    edge_mix_prob=0.35,
    # dot-signal floor: the real ITOP people have almost no holes (0.00-0.01% of their
    # pixels) and 1.7-4.3% zeros in the band around them; the Kinect v1's floor
    # (0.004-0.008, which gives UTD-MHAD's 1% holes) left 0.95% holes and a 5.1% band
    # on itop_v2's Xtion frames, mostly dropouts on dark clothes; 0.002-0.005 leaves
    # 0.34% and 2.2% (160 frames of seed 0, rposelib.benchmarks.realism)
    signal_floor=0.0035,
    jitter=(
        ("sigma_disp_corr", 0.06, 0.10),
        ("sigma_disp_white", 0.02, 0.04),
        ("bleed_px", 1.6, 2.0),
        ("signal_floor", 0.002, 0.005),
    ),
)
#: Kinect v1 of UTD-MHAD (320x240). Kinect for Windows SDK default range 0.8-4.0 m
#: (4.0-4.5 m per frame). Noise tuned to the real UTD body noise (12.9 mm). The
#: projector side is taken from the Xtion (same PrimeSense layout; the UTD frames
#: were flipped left-right to ITOP's orientation): uncertain, since with the
#: background removed no shadow on a wall can be measured.
KINECT_V1_UTD = StructuredLight(
    name="kinect_v1",
    baseline_m=0.075,
    projector_side=-1,
    min_range_m=0.8,
    max_range_m=4.0,
    sigma_disp_corr=0.07,
    sigma_disp_white=0.005,
    corr_cell_px=6,
    edge_mix_prob=0.35,  # the Xtion's (same PrimeSense matcher)
    jitter=(
        ("sigma_disp_corr", 0.055, 0.085),
        ("sigma_disp_white", 0.0, 0.01),
        ("bleed_px", 1.6, 2.0),
        ("signal_floor", 0.004, 0.008),
        ("max_range_m", 4.0, 4.5),
    ),
)
#: Kinect v2 of CMU Panoptic (512x424), readings up to 8 m (Panoptic's max 7.98 m).
KINECT_V2_PANOPTIC = TimeOfFlight(
    name="kinect_v2",
    # holes inside people: 0.05-1.1% on the real Panoptic frames; with the
    # clothed bodies' reflectances a floor of 0.0045-0.0075 left 2.7%, 0.0025-0.0045
    # ~1.6% but let through pixels with decimetres of noise; 0.0035-0.0055 keeps ~2%
    signal_floor=0.0045,
    jitter=(
        ("sigma_ref_m", 0.002, 0.003),
        ("signal_floor", 0.0035, 0.0055),
        ("filter_bg", 0.72, 0.88),
        ("mix_prob", 0.7, 0.9),
        ("multipath_gain", 0.3, 0.7),
    ),
)

DEVICES: dict[str, DepthDevice] = {
    "xtion": XTION_ITOP,
    "kinect_v1": KINECT_V1_UTD,
    "kinect_v2": KINECT_V2_PANOPTIC,
}


def get_device(name: str) -> DepthDevice:
    """The device model called ``name`` (a key of :data:`DEVICES`).

    Raises:
        ConfigError: unknown name (the message lists the known devices).
    """
    try:
        return DEVICES[name]
    except (KeyError, TypeError):
        raise ConfigError(
            f"unknown depth device {name!r}; known devices: {', '.join(sorted(DEVICES))}"
        ) from None

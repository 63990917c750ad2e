"""Lag and jitter of a smoothing filter, measured on a test signal with a known truth.

A filter that removes jitter makes a moving signal trail behind the truth
(*lag*); one that follows motion quickly lets more noise through (*jitter*).
:func:`ramp_signal` builds one coordinate of a joint that stands still, then
moves at a constant speed, with Gaussian measurement noise; :func:`rest_jitter_cm`
and :func:`ramp_lag_ms` measure the two sides of the trade-off on a filtered
copy of it (notebook 07, section 5, and its exercises).

* **jitter at rest**: the mean ``|x(t+1) - 2 x(t) + x(t-1)|`` over the still
  part, cm per frame² (the same acceleration
  :func:`rposelib.metrics.tracking.evaluate_tracking` reports for 3D joints);
* **lag while moving**: the mean distance the filtered signal trails the truth
  over the moving part (after ``settle_s``), divided by the speed: the delay in
  milliseconds of a filter that reproduces the ramp late.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rposelib.errors import ShapeError, ValueRangeError

__all__ = ["RampSignal", "ramp_signal", "rest_jitter_cm", "ramp_lag_ms"]


@dataclass(frozen=True)
class RampSignal:
    """A still-then-moving coordinate with noise.

    Attributes:
        time_s: (T,) float64 seconds, ``t / fps``.
        truth: (T,) float64 metres: 0 while still, then ``speed_mps * (t - still_s)``.
        noisy: (T,) float64 metres, ``truth`` plus Gaussian noise.
        fps: frames per second.
        still_s: seconds before the motion starts.
        speed_mps: speed of the motion, m/s.
    """

    time_s: np.ndarray
    truth: np.ndarray
    noisy: np.ndarray
    fps: float
    still_s: float
    speed_mps: float

    @property
    def dt(self) -> float:
        """Seconds between samples."""
        return 1.0 / self.fps


def ramp_signal(
    fps: float = 30.0,
    still_s: float = 2.0,
    move_s: float = 3.0,
    speed_mps: float = 1.0,
    noise_m: float = 0.01,
    seed: int = 0,
) -> RampSignal:
    """One joint coordinate: still for ``still_s``, then moving at ``speed_mps`` for ``move_s``.

    Args:
        fps: samples per second.
        still_s, move_s: seconds still, then seconds moving.
        speed_mps: speed of the motion, m/s (> 0).
        noise_m: standard deviation of the measurement noise, metres.
        seed: seed of the noise.

    Returns:
        A :class:`RampSignal` of ``round((still_s + move_s) * fps)`` samples.
    """
    if not (fps > 0 and still_s > 0 and move_s > 0 and speed_mps > 0 and noise_m >= 0):
        raise ValueRangeError(
            f"ramp_signal needs fps, still_s, move_s, speed_mps > 0 and noise_m >= 0; got "
            f"fps={fps}, still_s={still_s}, move_s={move_s}, speed_mps={speed_mps}, "
            f"noise_m={noise_m}"
        )
    t = np.arange(int(round((still_s + move_s) * fps))) / fps
    truth = speed_mps * np.maximum(t - still_s, 0.0)
    noisy = truth + np.random.default_rng(seed).normal(0.0, noise_m, len(t))
    return RampSignal(t, truth, noisy, float(fps), float(still_s), float(speed_mps))


def _filtered(signal: RampSignal, filtered: np.ndarray) -> np.ndarray:
    y = np.asarray(filtered, dtype=np.float64).reshape(-1)
    if y.shape != signal.truth.shape:
        raise ShapeError(
            f"filtered has {y.shape[0]} samples, expected {signal.truth.shape[0]} (one per sample "
            "of the signal)"
        )
    return y


def rest_jitter_cm(signal: RampSignal, filtered: np.ndarray, settle_s: float = 0.5) -> float:
    """Mean ``|x(t+1) - 2 x(t) + x(t-1)|`` of ``filtered`` while the truth is still, cm / frame².

    Args:
        signal: the test signal.
        filtered: (T,) metres, the filter's output on ``signal.noisy``.
        settle_s: seconds skipped at the start (the filter's start-up).
    """
    y = _filtered(signal, filtered)
    still = y[(signal.time_s >= settle_s) & (signal.time_s < signal.still_s)]
    return float(np.abs(np.diff(still, 2)).mean() * 100.0)


def ramp_lag_ms(signal: RampSignal, filtered: np.ndarray, settle_s: float = 0.5) -> float:
    """How late ``filtered`` follows the moving part: mean (truth - filtered) / speed, ms.

    Args:
        signal: the test signal.
        filtered: (T,) metres, the filter's output on ``signal.noisy``.
        settle_s: seconds after the motion starts that are skipped (the filter
            needs a moment to see the speed).
    """
    y = _filtered(signal, filtered)
    moving = signal.time_s >= signal.still_s + settle_s
    return float((signal.truth[moving] - y[moving]).mean() / signal.speed_mps * 1000.0)

"""Solutions of the exercises of notebook 07 (your own depth camera).

Each ``exercise_k()`` runs exercise k (small under the smoke switch) and asserts the
outcome the notebook tells the student to expect. Run them all with
``python notebooks/solutions/07_your_own_depth_camera.py``.
"""

from __future__ import annotations

import numpy as np

from rposelib.config import pick
from rposelib.metrics.smoothing import RampSignal, ramp_lag_ms, ramp_signal, rest_jitter_cm
from rposelib.pipeline import Pipeline
from rposelib.pose3d.tracking import OneEuroFilter, OneEuroParams, Tracker, TrackerConfig
from rposelib.synth.sequence import generate_sequence, sequence_states
from rposelib.viz.timeline import MISSED, TENTATIVE, identity_timeline

# the notebook's parameters
MIN_CUTOFF_HZ = 1.0
BETA = 1.0
NOISE_CM = 1.0
SEED = 5
PEOPLE = (3, 3)
N_FRAMES = pick(90, 30)


def _filter(signal: RampSignal, min_cutoff_hz: float, beta: float) -> np.ndarray:
    """The library's One-Euro filter on the signal, as one joint moving along x."""
    f = OneEuroFilter(OneEuroParams(min_cutoff_hz=min_cutoff_hz, beta=beta))
    return np.array([f(np.array([[x, 0.0, 0.0]]), signal.dt)[0, 0] for x in signal.noisy])


def _trade(signal: RampSignal, min_cutoff_hz: float, beta: float) -> tuple[float, float]:
    """(jitter at rest in cm / frame², lag in ms) of the filter on the signal."""
    y = _filter(signal, min_cutoff_hz, beta)
    return rest_jitter_cm(signal, y), ramp_lag_ms(signal, y)


def exercise_1() -> None:
    """Larger beta: less lag, more jitter at rest."""
    ramp = ramp_signal(noise_m=NOISE_CM / 100, seed=SEED)
    betas = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0)
    jitter, lag = zip(*(_trade(ramp, MIN_CUTOFF_HZ, b) for b in betas), strict=True)
    for b, j, g in zip(betas, jitter, lag, strict=True):
        print(f"beta {b:4g}: jitter at rest {j:.3f} cm/frame², lag {g:5.1f} ms")
    assert all(np.diff(lag) < 0), f"the lag does not fall with beta: {lag}"
    assert all(np.diff(jitter) > 0), f"the jitter at rest does not rise with beta: {jitter}"


def exercise_2() -> None:
    """beta = 0: a lower cut-off gives less jitter and more lag; a tuned pair beats the defaults."""
    ramp = ramp_signal(noise_m=NOISE_CM / 100, seed=SEED)
    cutoffs = (4.0, 2.0, 1.0, 0.5, 0.25)
    jitter, lag = zip(*(_trade(ramp, c, 0.0) for c in cutoffs), strict=True)
    for c, j, g in zip(cutoffs, jitter, lag, strict=True):
        print(f"beta 0, min_cutoff {c:4g} Hz: jitter at rest {j:.3f} cm/frame², lag {g:5.1f} ms")
    assert all(np.diff(jitter) < 0), f"the jitter does not fall with the cut-off: {jitter}"
    assert all(np.diff(lag) > 0), f"the lag does not grow as the cut-off falls: {lag}"
    default = _trade(ramp, MIN_CUTOFF_HZ, BETA)
    tuned = _trade(ramp, MIN_CUTOFF_HZ / 4, 2 * BETA)
    print(
        f"defaults  ({MIN_CUTOFF_HZ:g} Hz, beta {BETA:g}): {default[0]:.3f} cm/frame², "
        f"{default[1]:.1f} ms"
    )
    print(
        f"tuned ({MIN_CUTOFF_HZ / 4:g} Hz, beta {2 * BETA:g}): {tuned[0]:.3f} cm/frame², "
        f"{tuned[1]:.1f} ms"
    )
    assert tuned[0] < default[0] and tuned[1] < default[1], (tuned, default)


def one_euro_classic(x, time_s, min_cutoff_hz=MIN_CUTOFF_HZ, beta=BETA, d_cutoff_hz=1.0):
    """Casiez et al.'s form: the signed derivative is low-passed, its size sets the cut-off."""

    def alpha(cutoff_hz, dt):
        return 1.0 / (1.0 + 1.0 / (2 * np.pi * cutoff_hz * dt))

    y = np.empty(len(x))
    y[0], dx_hat = x[0], 0.0
    for t in range(1, len(x)):
        dt = time_s[t] - time_s[t - 1]
        dx = (x[t] - y[t - 1]) / dt
        dx_hat += alpha(d_cutoff_hz, dt) * (dx - dx_hat)  # signed, m/s
        cutoff = min_cutoff_hz + beta * abs(dx_hat)
        y[t] = y[t - 1] + alpha(cutoff, dt) * (x[t] - y[t - 1])
    return y


def exercise_3() -> None:
    """The classic variant: the library's output on a clean ramp, the same lag, less jitter."""
    clean = ramp_signal(noise_m=0.0, seed=SEED)
    np.testing.assert_allclose(
        one_euro_classic(clean.noisy, clean.time_s), _filter(clean, MIN_CUTOFF_HZ, BETA), atol=1e-12
    )
    ramp = ramp_signal(noise_m=NOISE_CM / 100, seed=SEED)
    classic = one_euro_classic(ramp.noisy, ramp.time_s)
    c_jit, c_lag = rest_jitter_cm(ramp, classic), ramp_lag_ms(ramp, classic)
    l_jit, l_lag = _trade(ramp, MIN_CUTOFF_HZ, BETA)
    print(f"library (speed low-passed): jitter {l_jit:.3f} cm/frame², lag {l_lag:.2f} ms")
    print(f"classic (signed derivative): jitter {c_jit:.3f} cm/frame², lag {c_lag:.2f} ms")
    assert abs(c_lag - l_lag) < 1.0, (c_lag, l_lag)
    assert c_jit < l_jit, (c_jit, l_jit)


def _tracked_timeline(config: TrackerConfig, noise_m: float = 0.01):
    """The notebook's sequence (its true people, no rendering) with noisy detections, tracked."""
    states = sequence_states("panoptic", N_FRAMES, SEED, people=PEOPLE)
    rng = np.random.default_rng(SEED)
    gt = [s.joints_camera() for s in states]
    dets = [g + rng.normal(0.0, noise_m, g.shape) for g in gt]
    tracker = Tracker(config)
    out = [tracker.update(d, s.time_s) for d, s in zip(dets, states, strict=True)]
    return identity_timeline(
        gt, [s.track_ids for s in states], [u.poses for u in out], [u.track_ids for u in out]
    )


def _pipeline_timeline(config: TrackerConfig):
    """The notebook's sequence through the shipped pipeline, its raw poses re-tracked (cell 24)."""
    frames = generate_sequence("panoptic", N_FRAMES, SEED, people=PEOPLE)
    results = list(Pipeline.from_pretrained(setting="panoptic").track(frames))
    raw = [
        np.stack([p.joints3d_raw for p in r.people]) if r.people else np.zeros((0, 15, 3))
        for r in results
    ]
    tracker = Tracker(config)
    out = [tracker.update(p, r.timestamp) for p, r in zip(raw, results, strict=True)]
    return identity_timeline(
        [f.joints3d() for f in frames],
        [np.array([p.person_id for p in f.people]) for f in frames],
        [u.poses for u in out],
        [u.track_ids for u in out],
        gt_valid=[f.valid() for f in frames],
    )


def main_track_share(timeline) -> float:
    """Mean over people of the share of their frames spent on their most frequent track."""
    shares = []
    for row in timeline.tracks:
        seen = row[row != MISSED]
        ids = seen[seen >= 0]
        top = np.bincount(ids).max() if len(ids) else 0
        shares.append(top / max(len(seen), 1))
    return float(np.mean(shares))


def exercise_4() -> None:
    """min_hits=1: no tentative start; a 2 cm gate breaks the tracks."""
    base = _tracked_timeline(TrackerConfig(smoothing=None))
    at_once = _tracked_timeline(TrackerConfig(smoothing=None, min_hits=1))
    narrow = _tracked_timeline(TrackerConfig(smoothing=None, gate_m=0.02))
    present = base.tracks[:, 0] != MISSED  # people seen in the first frame
    assert np.all(base.tracks[present, :2] == TENTATIVE), base.tracks[:, :3]
    assert not np.any(at_once.tracks == TENTATIVE), "min_hits=1 still shows tentative frames"
    share = {gate: main_track_share(t) for gate, t in (("0.45", base), ("0.02", narrow))}
    print("share of each person's frames on their main track, by gate (m):", share)
    assert share["0.45"] > 0.9, share
    assert share["0.02"] < 0.8 * share["0.45"], share
    # on the pipeline's own poses, as in the notebook's cell: identity switches appear
    piped = _pipeline_timeline(TrackerConfig(smoothing=None, gate_m=0.02))
    tracks = np.unique(piped.tracks[piped.tracks >= 0])
    print(f"pipeline poses, 2 cm gate: switches {piped.switches()}, {len(tracks)} tracks")
    assert sum(piped.switches()) > 0, piped.switches()
    if pick(True, False):  # the full 90 frames: more tracks than people
        assert len(tracks) > len(piped.person_ids), tracks


if __name__ == "__main__":
    for k in range(1, 5):
        print(f"-- exercise {k}")
        globals()[f"exercise_{k}"]()
    print("all exercises pass")

"""Solutions to the exercises of notebook 03 (the pairwise limb prior).

Each ``exercise_k()`` runs exercise k on the embedded tiny test set
(``data/synth/itop_test``, fewer frames under the smoke switch) with the shipped
prior (``data/prior/itop_synth.npz``), prints what it found and asserts what the
notebook tells the student to expect. Run them all with
``python notebooks/solutions/03_limb_prior_recovery.py``.
"""

from __future__ import annotations

import numpy as np

from rposelib import skeleton as sk
from rposelib.config import pick
from rposelib.datasets.shards import load_tiny
from rposelib.pose3d.lifting import GroundTruthLift, lift_ground_truth
from rposelib.pose3d.pairs import NoisyGroundTruth2D
from rposelib.pose3d.people import accept_people, dummy_fill, simulate_missed
from rposelib.pose3d.prior import LimbPrior, gaussian_condition, limb_features

N_FRAMES = pick(100, 40)  # frames of the tiny test set used here
HANDS = [sk.R_HAND, sk.L_HAND]
ELBOWS = [sk.R_ELBOW, sk.L_ELBOW]


def _lifted(pixel_sigma: float = 1.5) -> GroundTruthLift:
    """Every joint of the test people lifted at its true pixel plus ``pixel_sigma`` of noise."""
    frames = load_tiny("itop_test")[:N_FRAMES]
    noisy = NoisyGroundTruth2D(
        pixel_sigma=pixel_sigma,
        occluded_sigma=pixel_sigma,
        drop_occluded=0.0,
        drop_visible=0.0,
        score_range=(1.0, 1.0),
        seed=5,
    )
    return lift_ground_truth(frames, noisy(frames))


def _errors(prior: LimbPrior, g: GroundTruthLift, det: np.ndarray) -> np.ndarray:
    """(N, J) metres: distance of each joint after the prior's recovery to the truth."""
    return np.linalg.norm(prior.recover(g.lifted, det)[0] - g.gt, axis=-1)


def exercise_1() -> None:
    """The worked example with correlation 0 and 0.95."""
    mean, sd, upper = np.array([0.30, 0.31]), 0.02, np.array([0.34])
    for rho, want_mean, want_sd in ((0.0, 0.31, 0.02), (0.95, 0.348, 0.02 * np.sqrt(1 - 0.95**2))):
        cov = np.array([[sd**2, rho * sd * sd], [rho * sd * sd, sd**2]])
        m, c = gaussian_condition(mean, cov, observed=[0], values=upper)
        print(f"rho {rho}: forearm {m[0]:.4f} m, std {np.sqrt(c[0, 0]) * 100:.2f} cm")
        assert abs(m[0] - want_mean) < 1e-9, (rho, m)
        assert abs(np.sqrt(c[0, 0]) - want_sd) < 1e-9, (rho, c)
    assert abs(want_sd * 100 - 0.62) < 0.005  # the notebook's "about 0.62 cm"


def exercise_2() -> None:
    """More missed joints per person: the prior's error grows, the dummy stays far."""
    prior, g = LimbPrior.default(), _lifted()
    prior_err, dummy_err = {}, {}
    for n in (1, 6):
        det = simulate_missed(g.available, "random", n_missed=n, seed=1)
        keep, _ = accept_people(det)
        missed = g.available & ~det & keep[:, None]
        prior_err[n] = _errors(prior, g, det)[missed].mean()
        dummy = dummy_fill(g.lifted, det)[0]
        dummy_err[n] = np.linalg.norm(dummy - g.gt, axis=-1)[missed].mean()
        print(f"N_MISSED={n}: prior {prior_err[n] * 100:.1f} cm, dummy {dummy_err[n]:.2f} m")
    assert prior_err[6] > prior_err[1] + 0.02, prior_err  # a few cm more
    assert min(dummy_err.values()) > 1.0, dummy_err  # metres away, whatever N_MISSED


def exercise_3() -> None:
    """The hands alone, then the hands with their elbows (their parent joints) missed."""
    prior, g = LimbPrior.default(), _lifted()
    hand_err = {}
    for name, drop in (("hands", HANDS), ("hands and elbows", HANDS + ELBOWS)):
        det = g.available.copy()
        det[:, drop] = False
        assert accept_people(det)[0].all()
        hand_err[name] = _errors(prior, g, det)[:, HANDS].mean()
        print(f"{name} missed: the hands are {hand_err[name] * 100:.1f} cm off on average")
    assert hand_err["hands and elbows"] > hand_err["hands"] + 0.10, hand_err


def exercise_4() -> None:
    """PIXEL_SIGMA = 4: the prior loses to the marginal at the hands."""
    prior = LimbPrior.default()
    marginal = prior.marginal()
    gain, far_off = {}, {}
    for sigma in (1.5, 4.0):
        g = _lifted(sigma)
        det = simulate_missed(g.available, "random", n_missed=3, seed=1)
        keep, _ = accept_people(det)
        m = (g.available & ~det & keep[:, None])[:, HANDS]
        e_prior = _errors(prior, g, det)[:, HANDS][m].mean()
        e_marg = _errors(marginal, g, det)[:, HANDS][m].mean()
        gain[sigma] = (e_marg - e_prior) * 100
        upper = [sk.LIMB_NAMES.index(n) for n in ("R_Shoulder-R_Elbow", "L_Shoulder-L_Elbow")]
        off = limb_features(g.lifted)[:, upper, 3] - limb_features(g.gt)[:, upper, 3]
        far_off[sigma] = float((np.abs(off) > 0.30).mean())
        print(
            f"PIXEL_SIGMA={sigma}: gain at the hands {gain[sigma]:+.1f} cm; "
            f"{far_off[sigma]:.1%} of the lifted upper arms more than 30 cm too long or short"
        )
    assert gain[1.5] > 0 > gain[4.0], gain  # the prior wins at 1.5 px and loses at 4 px
    assert far_off[1.5] < 0.05 < 0.20 < far_off[4.0], far_off  # a few percent, then over a fifth
    _exercise_4_guard(prior, marginal)


def _plausible_upper_arms(prior: LimbPrior, lifted: np.ndarray, k: float = 3.0) -> np.ndarray:
    """(N, 2) bool: the lifted right / left upper arm's length is within ``k`` prior stds."""
    feats = limb_features(lifted)
    ok = []
    for name in ("R_Shoulder-R_Elbow", "L_Shoulder-L_Elbow"):
        li = sk.LIMB_NAMES.index(name)
        z = (feats[:, li, 3] - prior.limb_mean[li, 3]) / np.sqrt(prior.limb_cov[li, 3, 3])
        ok.append(np.abs(z) <= k)  # False for NaN (an arm that was not lifted) too
    return np.stack(ok, axis=1)


def _exercise_4_guard(prior: LimbPrior, marginal: LimbPrior) -> None:
    """One answer to the question: condition only on plausible parent limbs.

    A hand whose lifted upper arm is more than 3 standard deviations too long or
    short for the prior is placed with the marginal instead of the conditional
    mean. At 1.5 px this keeps the prior's gain; at 4 px it is about as good as
    the marginal, far better than the plain prior.
    """
    for sigma in (1.5, 4.0):
        g = _lifted(sigma)
        det = simulate_missed(g.available, "random", n_missed=3, seed=1)
        keep, _ = accept_people(det)
        m = (g.available & ~det & keep[:, None])[:, HANDS]
        with_prior = prior.recover(g.lifted, det)[0]
        with_marginal = marginal.recover(g.lifted, det)[0]
        guarded = with_prior.copy()
        bad = ~_plausible_upper_arms(prior, g.lifted)  # (N, 2), the order of HANDS
        for k, hand in enumerate(HANDS):
            guarded[bad[:, k], hand] = with_marginal[bad[:, k], hand]
        err = {
            name: np.linalg.norm(pose - g.gt, axis=-1)[:, HANDS][m].mean() * 100
            for name, pose in (
                ("prior", with_prior),
                ("marginal", with_marginal),
                ("guarded", guarded),
            )
        }
        print(
            f"PIXEL_SIGMA={sigma}: hands' mean error (cm)",
            {k: round(float(v), 1) for k, v in err.items()},
        )
        if sigma == 1.5:
            assert err["guarded"] < err["marginal"], err  # the prior's gain is kept
        else:
            assert err["guarded"] < err["marginal"] + 1.0 < err["prior"], (
                err
            )  # close to the marginal


if __name__ == "__main__":
    for k, ex in enumerate((exercise_1, exercise_2, exercise_3, exercise_4), start=1):
        print(f"-- exercise {k}")
        ex()

"""Notebook 03's by-hand pieces agree with the library: the pairwise Gaussian of one limb and
its parent, the conditional mean and covariance, and the walk down the limb tree (the walk is
compiled from the notebook's own cell, so the test follows the notebook)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support.notebook_code import notebook_function

from rposelib import skeleton as sk
from rposelib.datasets.shards import load_tiny
from rposelib.pose3d.prior import LimbPrior, limb_features

J = sk.NUM_JOINTS
NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "03_limb_prior_recovery.ipynb"


def _notebook_walk():
    """The notebook's readable walk (``walk_down_the_tree``), compiled from its cell."""
    return notebook_function(NOTEBOOK, "walk_down_the_tree", {"np": np, "sk": sk})


walk_down_the_tree = _notebook_walk()


@pytest.fixture(scope="module")
def poses() -> np.ndarray:
    return np.concatenate([f.joints3d() for f in load_tiny("itop_test")])


@pytest.fixture(scope="module")
def prior() -> LimbPrior:
    return LimbPrior.default()


def test_pair_gaussian_by_hand_is_what_fit_stores(poses: np.ndarray) -> None:
    fitted = LimbPrior.fit(poses, mirror=True)
    mirrored = poses[:, sk.FLIP_PERM] * np.array([-1.0, 1.0, 1.0])
    f = limb_features(np.concatenate([poses, mirrored]))
    for li in range(1, sk.NUM_LIMBS):
        rows = np.concatenate([f[:, sk.PARENT_LIMB[li]], f[:, li]], axis=1)
        np.testing.assert_allclose(rows.mean(0), fitted.pair_mean[li], atol=1e-12)
        cov = np.cov(rows, rowvar=False) + 1e-6 * np.eye(8)
        np.testing.assert_allclose(cov, fitted.pair_cov[li], atol=1e-12)


def test_conditioning_by_hand_matches_the_library(prior: LimbPrior, poses: np.ndarray) -> None:
    feats = limb_features(poses)
    for li in range(1, sk.NUM_LIMBS):
        mu, S = prior.pair_mean[li], prior.pair_cov[li]
        f_p = feats[:, sk.PARENT_LIMB[li]]
        cond = mu[4:] + np.linalg.solve(S[:4, :4], (f_p - mu[:4]).T).T @ S[4:, :4].T
        np.testing.assert_allclose(cond, prior.conditional_mean(li, f_p), atol=1e-10)
        cov = S[4:, 4:] - S[4:, :4] @ np.linalg.solve(S[:4, :4], S[:4, 4:])
        np.testing.assert_allclose(cov, prior.conditional_cov(li), atol=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_walk_by_hand_matches_recover(prior: LimbPrior, poses: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(seed)
    det = rng.random(poses.shape[:2]) > 0.4  # chains of missed joints are common
    det[:, [sk.NECK, sk.TORSO]] = True
    assert (~det & ~det[:, [max(p, 0) for p in sk.PARENT_JOINT]]).any()  # some chains
    by_hand = np.stack([walk_down_the_tree(p, d, prior) for p, d in zip(poses, det, strict=True)])
    out, recovered = prior.recover(poses, det)
    np.testing.assert_allclose(by_hand, out, atol=1e-5)
    np.testing.assert_array_equal(recovered, ~det)


def test_marginal_walk_places_the_average_limb(prior: LimbPrior, poses: np.ndarray) -> None:
    marginal = prior.marginal()
    det = np.ones(poses.shape[:2], bool)
    det[:, sk.L_HAND] = False
    out, _ = marginal.recover(poses, det)
    li = sk.LIMBS.index((sk.L_ELBOW, sk.L_HAND))
    m = prior.limb_mean[li]
    want = poses[:, sk.L_ELBOW] + m[:3] / np.linalg.norm(m[:3]) * m[3]  # whatever the upper arm
    np.testing.assert_allclose(out[:, sk.L_HAND], want, atol=1e-5)

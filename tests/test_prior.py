"""The pairwise limb prior: fitting, conditioning, recovery, persistence, degenerate input."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib import skeleton as sk
from rposelib.benchmarks.baselines import recover_reference
from rposelib.errors import DataFormatError, ShapeError, ValueRangeError
from rposelib.pose3d.people import dummy_fill
from rposelib.pose3d.prior import PRIOR_FORMAT, LimbPrior, gaussian_condition, limb_features
from rposelib.viz.skeleton3d import plot_pose_3d

J = sk.NUM_JOINTS


def family(n: int, seed: int = 0) -> np.ndarray:
    """A skeleton family: one proportion template, scaled per person, limbs swung a little.

    Built limb by limb down the tree so that lengths are exact multiples of the
    template and directions vary smoothly: the conditional Gaussian should
    predict a child limb from its parent well.
    """
    rng = np.random.default_rng(seed)
    tmpl = {  # unit direction (camera frame, y down) and length of each limb
        (sk.NECK, sk.TORSO): ((0, 1, 0), 0.24),
        (sk.NECK, sk.HEAD): ((0, -1, 0), 0.23),
        (sk.TORSO, sk.L_HIP): ((0.45, 0.9, 0), 0.26),
        (sk.L_HIP, sk.L_KNEE): ((0, 1, 0), 0.47),
        (sk.L_KNEE, sk.L_FOOT): ((0, 1, 0.05), 0.46),
        (sk.NECK, sk.L_SHOULDER): ((1, 0.1, 0), 0.18),
        (sk.L_SHOULDER, sk.L_ELBOW): ((0.1, 1, 0), 0.30),
        (sk.L_ELBOW, sk.L_HAND): ((0.05, 1, -0.2), 0.31),
    }
    for (a, b), (d, length) in list(tmpl.items()):
        ra, rb = sk.FLIP_PERM[a], sk.FLIP_PERM[b]
        tmpl[(int(ra), int(rb))] = ((-d[0], d[1], d[2]), length)
    scale = rng.uniform(0.8, 1.2, n)
    swing = rng.normal(0, 0.15, (n, sk.NUM_LIMBS, 3))
    out = np.zeros((n, J, 3))
    out[:, sk.NECK] = np.stack(
        [rng.uniform(-0.5, 0.5, n), rng.uniform(-0.4, 0.0, n), rng.uniform(2, 4, n)], -1
    )
    for li in sk.LIMB_ORDER:
        a, b = sk.LIMBS[li]
        d, length = tmpl[(a, b)]
        d = np.asarray(d, float) / np.linalg.norm(d)
        # children swing with their parent limb (correlated directions)
        parent_swing = swing[:, sk.PARENT_LIMB[li]] if sk.PARENT_LIMB[li] >= 0 else 0.0
        dd = d + swing[:, li] * 0.5 + parent_swing * 0.5
        dd /= np.linalg.norm(dd, axis=1, keepdims=True)
        out[:, b] = out[:, a] + dd * (length * scale)[:, None]
    return out.astype(np.float32)


@pytest.fixture(scope="module")
def prior() -> LimbPrior:
    return LimbPrior.fit(family(3000, seed=1), source="family")


def random_missing(n: int, k: int, seed: int, joints=None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pool = np.array(
        joints
        if joints is not None
        else [j for j in range(J) if j not in (*sk.SPINE_JOINTS, *sk.TRUNK_JOINTS)]
    )
    det = np.ones((n, J), bool)
    for i in range(n):
        det[i, rng.choice(pool, k, replace=False)] = False
    return det


def test_fit_statistics_and_features(prior) -> None:
    poses = family(50, seed=2)
    f = limb_features(poses)
    assert f.shape == (50, sk.NUM_LIMBS, 4)
    np.testing.assert_allclose(np.linalg.norm(f[..., :3], axis=-1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(f[..., 3], sk.limb_lengths(poses), rtol=1e-5)
    assert prior.counts.tolist() == [3000] * sk.NUM_LIMBS
    # mean spine length ~ 0.24 m (scale averages to 1)
    assert prior.limb_mean[sk.SPINE_LIMB, 3] == pytest.approx(0.24, rel=0.03)
    rows = prior.summary()
    assert len(rows) == sk.NUM_LIMBS and rows[0]["parent"] == "-"
    for li in range(sk.NUM_LIMBS):
        c = prior.conditional_cov(li)
        assert np.all(np.linalg.eigvalsh(c) > 0)
        # conditioning never increases the variance of the length
        assert c[3, 3] <= prior.limb_cov[li, 3, 3] + 1e-9


def test_conditional_mean_matches_generic_conditioning(prior) -> None:
    li = sk.LIMBS.index((sk.L_ELBOW, sk.L_HAND))
    fpar = limb_features(family(7, seed=3))[:, sk.PARENT_LIMB[li]]
    m, c = gaussian_condition(prior.pair_mean[li], prior.pair_cov[li], np.arange(4), fpar)
    np.testing.assert_allclose(prior.conditional_mean(li, fpar), m, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(prior.conditional_cov(li), c, rtol=1e-9, atol=1e-12)


def test_gaussian_condition_worked_example() -> None:
    # 2-D: x2 = x1 exactly correlated 0.8: E[x2 | x1=a] = 0.8 a, var 1 - 0.64
    m, c = gaussian_condition(np.zeros(2), np.array([[1.0, 0.8], [0.8, 1.0]]), [0], np.array([2.0]))
    assert m[0] == pytest.approx(1.6) and c[0, 0] == pytest.approx(0.36)


def test_recovers_removed_joint_of_the_family(prior) -> None:
    test = family(400, seed=9)
    for joint in (sk.L_HAND, sk.R_ELBOW, sk.HEAD, sk.L_FOOT, sk.R_KNEE):
        det = np.ones((400, J), bool)
        det[:, joint] = False
        out, rec = prior.recover(test, det)
        err = np.linalg.norm(out[:, joint] - test[:, joint], axis=-1)
        assert rec[:, joint].all() and rec.sum() == 400
        assert err.mean() < 0.08, (sk.JOINT_NAMES[joint], err.mean())
        # much better than the dummy fill, and better than the marginal mean limb
        dummy, _ = dummy_fill(test, det)
        assert err.mean() < 0.2 * np.linalg.norm(dummy[:, joint] - test[:, joint], -1).mean()


def test_conditioning_beats_marginal_mean(prior) -> None:
    test = family(400, seed=10)
    det = np.ones((400, J), bool)
    det[:, sk.L_FOOT] = False
    out, _ = prior.recover(test, det)
    li = sk.LIMBS.index((sk.L_KNEE, sk.L_FOOT))
    m = prior.limb_mean[li]
    marg = test[:, sk.L_KNEE] + m[:3] / np.linalg.norm(m[:3]) * m[3]
    e_cond = np.linalg.norm(out[:, sk.L_FOOT] - test[:, sk.L_FOOT], axis=-1).mean()
    e_marg = np.linalg.norm(marg - test[:, sk.L_FOOT], axis=-1).mean()
    assert e_cond < 0.8 * e_marg


def test_chain_of_missed_joints_is_walked_from_the_spine(prior) -> None:
    test = family(200, seed=4)
    det = np.ones((200, J), bool)
    det[:, [sk.L_ELBOW, sk.L_HAND, sk.R_KNEE, sk.R_FOOT]] = False
    out, rec = prior.recover(test, det)
    assert rec[:, [sk.L_ELBOW, sk.L_HAND, sk.R_KNEE, sk.R_FOOT]].all()
    err = np.linalg.norm(out - test, axis=-1)[:, [sk.L_ELBOW, sk.L_HAND, sk.R_KNEE, sk.R_FOOT]]
    assert err.mean() < 0.12


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(0, 6))
def test_nothing_changes_when_no_joint_is_missing(prior, seed: int, n: int) -> None:
    test = family(n, seed=seed)
    out, rec = prior.recover(test, np.ones((n, J), bool))
    np.testing.assert_array_equal(out, test)
    assert not rec.any()
    # and detected joints of incomplete people are untouched bit for bit
    det = random_missing(n, 3, seed)
    out, rec = prior.recover(test, det)
    np.testing.assert_array_equal(out[det], test[det])
    np.testing.assert_array_equal(rec, ~det)


def test_vectorised_matches_per_person_reference(prior) -> None:
    test = family(300, seed=5)
    rng = np.random.default_rng(5)
    det = rng.random((300, J)) > 0.25
    det[:40, sk.NECK] = False  # some with a missed spine joint
    det[40:60, sk.TORSO] = False
    det[60:70, list(sk.SPINE_JOINTS)] = False  # some not anchored at all
    a, ra = prior.recover(test, det)
    b, rb = recover_reference(test, det, prior)
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(ra, rb)


def test_missed_spine_joint_uses_spine_mean(prior) -> None:
    test = family(100, seed=6)
    for missing, present in ((sk.TORSO, sk.NECK), (sk.NECK, sk.TORSO)):
        det = np.ones((100, J), bool)
        det[:, missing] = False
        out, rec = prior.recover(test, det)
        assert rec[:, missing].all()
        spine = prior.limb_mean[sk.SPINE_LIMB]
        sign = 1 if missing == sk.TORSO else -1
        expect = test[:, present] + sign * spine[:3] / np.linalg.norm(spine[:3]) * spine[3]
        np.testing.assert_allclose(out[:, missing], expect, atol=1e-5)


def test_unanchored_joints_stay_dummy_and_not_recovered(prior) -> None:
    test = family(3, seed=7)
    det = np.ones((3, J), bool)
    det[:, [sk.NECK, sk.TORSO, sk.L_SHOULDER, sk.L_HAND]] = False
    out, rec = prior.recover(test, det)
    assert np.isfinite(out).all()
    # the hand hangs from the detected elbow with the limb's marginal mean
    assert rec[:, sk.L_HAND].all()
    # Neck, Torso and the shoulder cannot be reached from anything
    assert not rec[:, [sk.NECK, sk.TORSO, sk.L_SHOULDER]].any()
    assert (out[:, [sk.NECK, sk.TORSO, sk.L_SHOULDER]] == 0).all()


def test_all_joints_missing_gives_zeros_not_nan(prior) -> None:
    pts = np.full((2, J, 3), np.nan, np.float32)
    out, rec = prior.recover(pts, np.zeros((2, J), bool))
    assert np.isfinite(out).all() and (out == 0).all() and not rec.any()


def test_zero_length_parent_limb_falls_back_to_marginal(prior) -> None:
    test = family(4, seed=8)
    test[:, sk.L_ELBOW] = test[:, sk.L_SHOULDER]  # upper arm of zero length
    det = np.ones((4, J), bool)
    det[:, sk.L_HAND] = False
    out, rec = prior.recover(test, det)
    assert np.isfinite(out).all() and rec[:, sk.L_HAND].all()
    li = sk.LIMBS.index((sk.L_ELBOW, sk.L_HAND))
    got = np.linalg.norm(out[:, sk.L_HAND] - out[:, sk.L_ELBOW], axis=-1)
    np.testing.assert_allclose(got, prior.limb_mean[li, 3], rtol=1e-5)


def test_recover_rejects_bad_input(prior) -> None:
    test = family(2)
    det = np.ones((2, J), bool)
    det[0, 4] = False
    bad = test.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueRangeError, match="person 1 joint R_Shoulder"):
        prior.recover(bad, det)
    with pytest.raises(ShapeError):
        prior.recover(test[:, :10], det[:, :10])
    with pytest.raises(ShapeError):
        prior.recover(test, det.astype(np.uint8))
    ok = test.copy()
    ok[0, 4] = np.nan  # NaN at a missed joint is fine
    out, _ = prior.recover(ok, det)
    assert np.isfinite(out).all()


def test_fit_degenerate_inputs() -> None:
    poses = family(200, seed=11)
    poses[:50, sk.L_HAND] = poses[:50, sk.L_ELBOW]  # zero-length forearms are skipped
    p = LimbPrior.fit(poses)
    li = sk.LIMBS.index((sk.L_ELBOW, sk.L_HAND))
    assert p.counts[li] == 150 and p.provenance["skipped_short"] == 50
    assert np.isfinite(p.pair_cov).all()
    valid = np.ones((200, J), bool)
    nanp = poses.copy()
    nanp[3, 5] = np.nan
    with pytest.raises(ValueRangeError, match="NaN"):
        LimbPrior.fit(nanp, valid)
    # with valid=None, NaN joints are simply not used
    assert LimbPrior.fit(nanp).counts.min() >= 148
    with pytest.raises(ValueRangeError, match="L_Knee-L_Foot"):
        v = valid.copy()
        v[5:, sk.L_FOOT] = False
        LimbPrior.fit(poses, v)
    with pytest.raises(ShapeError):
        LimbPrior.fit(poses[..., :2])


def test_mirror_fit_is_symmetric() -> None:
    p = LimbPrior.fit(family(500, seed=12), mirror=True)
    m = p.limb_mean
    flipped = m[sk.LIMB_FLIP_PERM] * np.array([-1, 1, 1, 1])
    np.testing.assert_allclose(m, flipped, atol=1e-9)


def test_save_load_round_trip(tmp_path, prior) -> None:
    path = prior.save(tmp_path / "sub" / "prior.npz")
    q = LimbPrior.load(path)
    for f in ("limb_mean", "limb_cov", "pair_mean", "pair_cov", "counts"):
        np.testing.assert_array_equal(getattr(q, f), getattr(prior, f))
    assert q.provenance["source"] == "family" and q.provenance["format"] == PRIOR_FORMAT
    test = family(20, seed=13)
    det = random_missing(20, 3, 13)
    np.testing.assert_array_equal(q.recover(test, det)[0], prior.recover(test, det)[0])
    assert path.stat().st_size < 20_000
    # deterministic: the same data gives the same file content
    again = LimbPrior.fit(family(3000, seed=1), source="family").save(tmp_path / "again.npz")
    assert again.read_bytes() == path.read_bytes()


def test_load_errors(tmp_path) -> None:
    with pytest.raises(DataFormatError, match="does not exist"):
        LimbPrior.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", format=np.array("something-else"))
    with pytest.raises(DataFormatError, match="format tag"):
        LimbPrior.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DataFormatError, match="cannot read"):
        LimbPrior.load(tmp_path / "junk.npz")
    p = LimbPrior.fit(family(100))
    path = p.save(tmp_path / "p.npz")
    z = dict(np.load(path))
    z["limbs"] = z["limbs"][::-1]
    np.savez(tmp_path / "wrong_limbs.npz", **z)
    with pytest.raises(DataFormatError, match="limbs"):
        LimbPrior.load(tmp_path / "wrong_limbs.npz")


def test_simulate_missed() -> None:
    from rposelib.pose3d.people import LIMB_END_JOINTS, simulate_missed

    av = np.ones((50, J), bool)
    av[0, list(LIMB_END_JOINTS)[:8]] = False  # only one candidate left for person 0
    det = simulate_missed(av, "random", n_missed=3, seed=3)
    lost = av & ~det
    assert lost[1:].sum(axis=1).tolist() == [3] * 49 and lost[0].sum() == 1
    assert not lost[:, list(sk.SPINE_JOINTS) + list(sk.TRUNK_JOINTS)].any()
    assert not (det & ~av).any()
    np.testing.assert_array_equal(det, simulate_missed(av, "random", n_missed=3, seed=3))
    vis = np.random.default_rng(0).random((50, J)) > 0.3
    np.testing.assert_array_equal(simulate_missed(av, "occlusion", visible=vis), av & vis)
    with pytest.raises(ShapeError):
        simulate_missed(av, "occlusion")
    with pytest.raises(ValueRangeError):
        simulate_missed(av, "sideways")


def test_marginal_prior_ignores_the_parent(prior) -> None:
    m = prior.marginal()
    li = sk.LIMBS.index((sk.L_ELBOW, sk.L_HAND))
    f = limb_features(family(5, seed=21))[:, sk.PARENT_LIMB[li]]
    got = m.conditional_mean(li, f)
    np.testing.assert_allclose(got, np.broadcast_to(prior.pair_mean[li, 4:], got.shape), atol=1e-12)
    assert not np.allclose(prior.conditional_mean(li, f), got)


def test_plot_pose_3d_draws() -> None:

    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    mask = np.ones(J, bool)
    mask[sk.L_HAND] = False
    plot_pose_3d(ax, family(1)[0], mask=mask, equal=True, label="x")
    assert len(ax.lines) == sk.NUM_LIMBS - 1
    plt.close(fig)


def test_singular_covariance_is_a_clear_error(prior) -> None:
    cov = prior.pair_cov.copy()
    cov[3, :4, :4] = 0.0
    with pytest.raises(ValueRangeError, match="singular"):
        LimbPrior(prior.limb_mean, prior.limb_cov, prior.pair_mean, cov, prior.counts)

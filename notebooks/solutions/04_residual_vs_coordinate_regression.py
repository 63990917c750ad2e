"""Solutions of the exercises of notebook 04 (residual vs coordinate regression).

Each ``exercise_k()`` runs the solution of Exercise k (small under the smoke switch,
through :func:`rposelib.config.pick`) and asserts the outcome the notebook says the
student should see. The 2D keypoints are the ground truth made detector-like
(:class:`~rposelib.pose3d.pairs.NoisyGroundTruth2D`) so that no 2D CNN has to run.
Run them all: ``python notebooks/solutions/04_residual_vs_coordinate_regression.py``.
"""

from __future__ import annotations

import numpy as np
import torch

from rposelib.config import DATA_DIR, pick
from rposelib.datasets.shards import load_tiny
from rposelib.errors import ConfigError
from rposelib.experiments.regimes import Band, RegimeBands, regime_study
from rposelib.pose3d.pairs import NoisyGroundTruth2D, build_lifted_set
from rposelib.pose3d.prior import shipped_prior
from rposelib.pose3d.regressor import build_regressor, fit_standardizer, load_variants
from rposelib.pose3d.train import PairData, variant_tables

torch.set_num_threads(1)
SEED = 0
WIDTH = pick(256, 64)


def _lifted(name: str, n_frames: int, mode: str = "prior"):
    """The first ``n_frames`` frames of a tiny ITOP-like set, lifted with noisy 2D keypoints."""
    frames = load_tiny(name)[:n_frames]
    return build_lifted_set(
        frames, NoisyGroundTruth2D(seed=SEED), shipped_prior("itop"), mode, progress=False
    )


def exercise_1() -> None:
    """An untrained, zero-initialised R-Pose is the identity; C-Reg outputs the mean pose."""
    models, _ = load_variants(DATA_DIR / "regressor", "itop")
    ls = _lifted("itop_test", pick(100, 40))
    rpose = build_regressor("rpose", width=WIDTH, stats=models["rpose"].stats(), seed=SEED)
    out = rpose.predict(ls.lifted)
    assert np.abs(out - ls.lifted).max() < 1e-5  # the lifted pose, up to float32 rounding
    tables = variant_tables({"rpose": rpose}, {"prior": ls})
    assert abs(tables["R-Pose"].mAP - tables["Lifted only"].mAP) < 1e-6
    # without the zero-initialised output layer the untrained network moves the joints
    rand = build_regressor(
        "rpose", width=WIDTH, stats=models["rpose"].stats(), seed=SEED, zero_init=False
    )
    moved = np.linalg.norm(rand.predict(ls.lifted) - ls.lifted, axis=-1)
    assert np.median(moved) > 0.01, np.median(moved)  # more than a centimetre
    # an untrained C-Reg: the training mean pose, for every person
    creg = build_regressor("creg", width=WIDTH, stats=models["creg"].stats(), seed=SEED)
    c_out = creg.predict(ls.lifted)
    np.testing.assert_allclose(c_out, np.broadcast_to(models["creg"].stats().out_mean, c_out.shape))
    c_map = variant_tables({"creg": creg}, {"prior": ls}, baseline=False)["C-Reg"].mAP
    print(
        f"untrained R-Pose = lifted (mAP {tables['R-Pose'].mAP:.1f}); "
        f"zero_init=False moves joints by {100 * np.median(moved):.1f} cm; "
        f"untrained C-Reg mAP {c_map:.1f}"
    )
    assert c_map < 10.0, c_map


def exercise_2() -> None:
    """Separate statistics break the identity shortcut (and the library refuses them)."""
    ls = _lifted("itop_train", pick(200, 60))
    pairs = PairData.from_lifted_set(ls)
    sep = fit_standardizer(pairs.lifted, pairs.target, pairs.valid, shared=False)
    try:
        build_regressor("rpose", width=WIDTH, stats=sep)
    except ConfigError as exc:
        assert "shared" in str(exc), exc
    else:
        raise AssertionError("an R-Pose accepted separate input and target statistics")
    # the shortcut by hand with f = 0: s_out(x̂) = 0 + s_in(x̄)
    x = pairs.lifted
    x_hat = sep.out_std * ((x - sep.in_mean) / sep.in_std) + sep.out_mean
    shift = np.linalg.norm(x_hat - x, axis=-1)  # (N, J) metres
    mean_res = (pairs.target - pairs.lifted)[pairs.valid].mean(0)  # mean residual, (3,)
    dz = (x_hat - x)[..., 2].mean()
    print(
        f"zero network with separate statistics moves a joint by {100 * shift.mean():.1f} cm "
        f"on average ({100 * dz:+.1f} cm in depth; mean residual {np.round(100 * mean_res, 1)} cm)"
    )
    assert shift.mean() > 0.01, shift.mean()
    assert abs(dz) > max(abs((x_hat - x)[..., 0].mean()), abs((x_hat - x)[..., 1].mean()))
    # with shared statistics the same formula is the identity
    sh = fit_standardizer(pairs.lifted, pairs.target, pairs.valid, shared=True)
    same = sh.out_std * ((x - sh.in_mean) / sh.in_std) + sh.out_mean
    np.testing.assert_allclose(same, x, atol=1e-5)


def exercise_3() -> None:
    """Trained on far people, tested on near ones: C-Reg loses more than R-Pose."""
    bands = RegimeBands(train=Band(3.5, 4.5), unseen=Band(2.0, 3.0))
    res = regime_study(
        "itop",
        [pick(500, 150)],
        pick(150, 60),
        width=WIDTH,
        steps=pick(600, 300),
        bands=bands,
        seed=SEED,
        progress=False,
    )
    n = res.train_sizes[-1]
    drop = {m: res.value("seen", n, m) - res.value("unseen", n, m) for m in ("R-Pose", "C-Reg")}
    print(res.to_markdown())
    print("mAP lost from seen to unseen positions:", {k: round(v, 1) for k, v in drop.items()})
    assert drop["C-Reg"] > drop["R-Pose"], drop
    gap = res.value("unseen", n, "R-Pose") - res.value("unseen", n, "C-Reg")
    assert gap > 15, gap


def exercise_4() -> None:
    """The residual spreads a small fraction of the coordinates; these spread most in depth."""
    ls = _lifted("itop_train", pick(200, 60))
    pairs = PairData.from_lifted_set(ls)
    v = pairs.valid
    coords = pairs.target[v]  # (M, 3) what C-Reg outputs
    resid = (pairs.target - pairs.lifted)[v]  # (M, 3) what R-Pose outputs
    s_c, s_r = coords.std(0), resid.std(0)
    print(
        "std per axis (cm): coordinates", np.round(100 * s_c, 1), "residual", np.round(100 * s_r, 1)
    )
    assert (s_r < 0.3 * s_c).all(), (s_r, s_c)
    assert s_c.argmax() == 2, s_c  # depth


if __name__ == "__main__":
    exercise_1()
    exercise_2()
    exercise_3()
    exercise_4()

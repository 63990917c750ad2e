"""The pairwise limb prior: fit, condition, recover missed joints.

Section II-B of the paper. Every limb ``l = (a, b)`` (a directed pair of joints,
:data:`rposelib.skeleton.LIMBS`) is described by four numbers, its unit
direction and its length::

    f_l = [ (X_b - X_a) / |X_b - X_a| ,  |X_b - X_a| ]      (4,)

Limbs form a tree rooted at the spine (Neck -> Torso). For every limb and its
parent limb ``pa(l)`` the prior is a joint Gaussian over the 8 numbers
``[f_pa(l), f_l]`` learned from training poses (the spine itself gets a
marginal 4-D Gaussian). Writing the blocks of that Gaussian as ``μ_p, μ_c``
and ``Σ_pp, Σ_pc, Σ_cp, Σ_cc``, the limb given its observed parent limb is
Gaussian with mean and covariance::

    μ_c|p = μ_c + Σ_cp Σ_pp⁻¹ (f_pa - μ_p)
    Σ_c|p = Σ_cc - Σ_cp Σ_pp⁻¹ Σ_pc

A missed joint ``b`` is placed at ``X_a + d · s`` where ``(d, s)`` is the
conditional mean with ``d`` re-normalised to a unit vector and ``s`` kept
positive. :meth:`LimbPrior.recover` walks :data:`~rposelib.skeleton.LIMB_ORDER`
from the spine so that a parent limb is always placed before its children;
it is vectorised over people (the only Python loop is over the 14 limbs).
The readable per-person walk is in notebook 03 and in
:func:`rposelib.benchmarks.baselines.recover_reference`.

Fallbacks (the acceptance rule of :func:`rposelib.pose3d.lifting.accept_people`
normally guarantees that they are not needed):

* a missed spine joint (Neck or Torso) with the other one present is placed
  with the spine's marginal mean (Torso = Neck + mean spine vector, or the
  reverse);
* a limb whose parent joint is present but whose parent limb is not (or has
  zero length) is placed with the limb's marginal mean;
* a joint that cannot be reached at all (both spine joints missed and no
  present ancestor) is set to the dummy value ``(0, 0, 0)`` and reported as
  *not* recovered.

Outputs never contain NaN.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rposelib.config import DATA_DIR
from rposelib.datasets.files import read_npz_arrays
from rposelib.errors import (
    DataFormatError,
    ShapeError,
    UnitsError,
    ValueRangeError,
    describe_array,
)
from rposelib.skeleton import (
    FLIP_PERM,
    JOINT_NAMES,
    LIMB_ARRAY,
    LIMB_NAMES,
    LIMB_ORDER,
    LIMBS,
    NUM_JOINTS,
    NUM_LIMBS,
    PARENT_LIMB,
    SPINE_LIMB,
)

__all__ = [
    "LimbPrior",
    "limb_features",
    "gaussian_condition",
    "PRIOR_FORMAT",
    "DEFAULT_PRIOR_PATH",
    "shipped_prior",
    "shipped_prior_path",
    "SHIPPED_PRIORS",
    "check_points",
]

#: Format tag stored in saved priors.
PRIOR_FORMAT = "rposelib-limb-prior-v1"

#: Where the small prior fitted on the embedded synthetic ITOP-like training
#: shard lives (see data/README.md).
DEFAULT_PRIOR_PATH = DATA_DIR / "prior" / "itop_synth.npz"

#: The ``data/prior/`` file each shipped regressor setting lifts with. The 2D CNN's
#: landmarks follow ITOP's anatomy in every setting, so ``panoptic_v2`` (regressors
#: trained on the realistic world whose outputs follow Panoptic's joint definitions)
#: lifts with the Panoptic setting's ITOP-anatomy prior, as its training pairs were.
SHIPPED_PRIORS: dict[str, str] = {
    "itop": "itop_synth.npz",
    "panoptic": "panoptic_synth.npz",
    "panoptic_v2": "panoptic_synth.npz",
}

#: Shortest limb (metres) that defines a direction; shorter limbs are skipped
#: when fitting and fall back to the marginal mean when conditioning.
MIN_LIMB_LENGTH = 1e-3
#: No human limb (nor the neck-pelvis spine) is longer than this, metres.
MAX_LIMB_M = 1.5


def limb_features(joints: np.ndarray, eps: float = MIN_LIMB_LENGTH) -> np.ndarray:
    """Unit direction and length of every limb.

    Args:
        joints: (..., J, 3) metres.
        eps: limbs shorter than this get direction ``(0, 0, 0)``.

    Returns:
        (..., L, 4) float64 ``[dx, dy, dz, length]``.
    """
    vec = joints[..., LIMB_ARRAY[:, 1], :].astype(np.float64) - joints[..., LIMB_ARRAY[:, 0], :]
    length = np.linalg.norm(vec, axis=-1, keepdims=True)
    direc = np.where(length > eps, vec / np.maximum(length, eps), 0.0)
    return np.concatenate([direc, length], axis=-1)


def gaussian_condition(
    mean: np.ndarray, cov: np.ndarray, observed: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Condition a Gaussian on some of its coordinates.

    Args:
        mean: (D,) mean.
        cov: (D, D) covariance.
        observed: indices (K,) of the observed coordinates.
        values: (..., K) observed values.

    Returns:
        mean: (..., D-K) conditional mean of the other coordinates (in order).
        cov: (D-K, D-K) conditional covariance.
    """
    mean = np.asarray(mean, np.float64)
    cov = np.asarray(cov, np.float64)
    obs = np.asarray(observed, np.int64)
    rest = np.setdiff1d(np.arange(mean.shape[0]), obs)
    s_oo = cov[np.ix_(obs, obs)]
    s_ro = cov[np.ix_(rest, obs)]
    gain = np.linalg.solve(s_oo, s_ro.T).T  # Σ_ro Σ_oo⁻¹
    m = mean[rest] + (np.asarray(values, np.float64) - mean[obs]) @ gain.T
    c = cov[np.ix_(rest, rest)] - gain @ s_ro.T
    return m, c


@dataclass
class _Level:
    """Limbs at one depth of the tree, with their precomputed conditional-mean maps."""

    limbs: np.ndarray
    a: np.ndarray
    b: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    idx: np.ndarray  # (4, nL) joints a, pa, pb, b of each limb
    gain_t: np.ndarray
    offset: np.ndarray
    marg: np.ndarray
    marg_dir: np.ndarray
    min_len: np.ndarray


@dataclass
class LimbPrior:
    """Pairwise Gaussian prior over limbs (unit direction + length).

    Attributes:
        limb_mean: (L, 4) marginal mean of every limb's features.
        limb_cov: (L, 4, 4) marginal covariance.
        pair_mean: (L, 8) mean of ``[f_parent, f_limb]``; the spine row (no
            parent) repeats its marginal mean twice.
        pair_cov: (L, 8, 8) covariance of ``[f_parent, f_limb]``; the spine row
            is the covariance of ``[f_spine, f_spine]``.
        counts: (L,) int, training samples per limb pair.
        provenance: what it was fitted on (source, number of poses, mirroring, ridge,
            skipped zero-length limbs, joint names and limbs).
    """

    limb_mean: np.ndarray
    limb_cov: np.ndarray
    pair_mean: np.ndarray
    pair_cov: np.ndarray
    counts: np.ndarray
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        L = NUM_LIMBS
        for name, shape in (
            ("limb_mean", (L, 4)),
            ("limb_cov", (L, 4, 4)),
            ("pair_mean", (L, 8)),
            ("pair_cov", (L, 8, 8)),
            ("counts", (L,)),
        ):
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                raise ShapeError(f"LimbPrior.{name} has {describe_array(a)}, expected {shape}")
            if not np.isfinite(a).all():
                raise ValueRangeError(f"LimbPrior.{name} contains NaN or inf")
            setattr(self, name, a.astype(np.int64 if name == "counts" else np.float64))
        # gains Σ_cp Σ_pp⁻¹ (L, 4, 4) and the conditional covariances, precomputed
        s_pp = self.pair_cov[:, :4, :4]
        s_cp = self.pair_cov[:, 4:, :4]
        try:
            sol = np.linalg.solve(s_pp, np.transpose(s_cp, (0, 2, 1)))
        except np.linalg.LinAlgError:
            bad = [LIMB_NAMES[i] for i in range(L) if np.linalg.matrix_rank(s_pp[i]) < 4]
            raise ValueRangeError(
                f"LimbPrior: the parent-limb covariance is singular for {bad}; refit with a "
                "larger ridge or more varied poses"
            ) from None
        self._gain = np.transpose(sol, (0, 2, 1))
        self._gain[SPINE_LIMB] = 0.0
        self._cond_cov = self.pair_cov[:, 4:, 4:] - self._gain @ np.transpose(s_cp, (0, 2, 1))
        self._cond_cov[SPINE_LIMB] = self.limb_cov[SPINE_LIMB]
        self._mean_len = self.limb_mean[:, 3].copy()
        self._build_levels()

    def _build_levels(self) -> None:
        """Group limbs by depth in the tree and precompute the affine conditional means."""
        marg_dir = self.limb_mean[:, :3] / np.maximum(
            np.linalg.norm(self.limb_mean[:, :3], axis=1, keepdims=True), 1e-9
        )
        m = self.limb_mean[SPINE_LIMB]
        self._spine_vec = marg_dir[SPINE_LIMB] * max(m[3], 1e-3)
        depth = {SPINE_LIMB: 0}
        for li in LIMB_ORDER[1:]:
            depth[li] = depth[PARENT_LIMB[li]] + 1
        self._levels = []
        for d in range(1, max(depth.values()) + 1):
            ls = np.asarray([li for li in LIMB_ORDER if depth[li] == d], np.int64)
            par = np.asarray([PARENT_LIMB[li] for li in ls], np.int64)
            gain = self._gain[ls]  # (nL, 4, 4)
            # μ_c|p = (μ_c - G μ_p) + G f
            offset = self.pair_mean[ls, 4:] - np.einsum("lij,lj->li", gain, self.pair_mean[ls, :4])
            self._levels.append(
                _Level(
                    limbs=ls,
                    a=LIMB_ARRAY[ls, 0],
                    b=LIMB_ARRAY[ls, 1],
                    pa=LIMB_ARRAY[par, 0],
                    pb=LIMB_ARRAY[par, 1],
                    idx=np.stack(
                        [
                            LIMB_ARRAY[ls, 0],
                            LIMB_ARRAY[par, 0],
                            LIMB_ARRAY[par, 1],
                            LIMB_ARRAY[ls, 1],
                        ]
                    ),
                    gain_t=np.ascontiguousarray(np.transpose(gain, (0, 2, 1))),
                    offset=offset,
                    marg=self.limb_mean[ls],
                    marg_dir=marg_dir[ls],
                    min_len=0.1 * self._mean_len[ls],
                )
            )

    # -- fitting -----------------------------------------------------------------------
    @classmethod
    def fit(
        cls,
        poses3d: np.ndarray,
        valid: np.ndarray | None = None,
        *,
        mirror: bool = False,
        min_samples: int = 10,
        ridge: float = 1e-6,
        source: str = "",
    ) -> LimbPrior:
        """Fit the prior on training poses.

        Args:
            poses3d: (N, J, 3) metres, camera frame.
            valid: (N, J) bool, joints with a label; ``None`` = every finite joint.
                Samples of a limb pair are used only where all their joints are
                valid and both limbs are longer than 1 mm (zero-length limbs
                have no direction and are skipped; their number is recorded in
                ``provenance["skipped_short"]``).
            mirror: also use the left-right mirrored poses (x -> -x, left and
                right swapped), which makes the prior symmetric.
            min_samples: fewer samples than this for a limb pair raises.
            ridge: added to the covariance diagonals (keeps Σ_pp invertible).
            source: free text naming the data, stored in the provenance.

        Returns:
            The fitted :class:`LimbPrior`.

        Raises:
            ShapeError: wrong shapes. ValueRangeError: NaN at a valid joint,
            too few samples for a limb pair.
        """
        poses = np.asarray(poses3d)
        if poses.ndim != 3 or poses.shape[1:] != (NUM_JOINTS, 3):
            raise ShapeError(
                f"poses3d has {describe_array(poses)}, expected (N, {NUM_JOINTS}, 3) metres"
            )
        poses = poses.astype(np.float64)
        finite = np.isfinite(poses).all(axis=-1)
        if valid is None:
            val = finite
        else:
            val = np.asarray(valid)
            if val.shape != poses.shape[:2] or val.dtype != bool:
                raise ShapeError(
                    f"valid has {describe_array(val)}, expected {poses.shape[:2]} bool"
                )
            if (val & ~finite).any():
                raise ValueRangeError(
                    f"poses3d has {int((val & ~finite).sum())} NaN/inf joint(s) marked valid; "
                    "mark them invalid or remove them"
                )
        poses = np.where(val[..., None], poses, 0.0)
        if mirror:
            flipped = poses[:, FLIP_PERM] * np.array([-1.0, 1.0, 1.0])
            poses = np.concatenate([poses, flipped])
            val = np.concatenate([val, val[:, FLIP_PERM]])
        feats = limb_features(poses)  # (N, L, 4)
        long_enough = feats[..., 3] > MIN_LIMB_LENGTH
        limb_ok = val[:, LIMB_ARRAY[:, 0]] & val[:, LIMB_ARRAY[:, 1]]
        skipped_short = int((limb_ok & ~long_enough).sum())
        ok = limb_ok & long_enough  # (N, L)

        L = NUM_LIMBS
        limb_mean = np.zeros((L, 4))
        limb_cov = np.zeros((L, 4, 4))
        pair_mean = np.zeros((L, 8))
        pair_cov = np.zeros((L, 8, 8))
        counts = np.zeros(L, np.int64)
        eye4, eye8 = np.eye(4) * ridge, np.eye(8) * ridge
        for li in range(L):
            x = feats[ok[:, li], li]
            if x.shape[0] < min_samples:
                raise ValueRangeError(
                    f"only {x.shape[0]} valid sample(s) of limb {LIMB_NAMES[li]} "
                    f"(need {min_samples}) to fit the limb prior"
                )
            limb_mean[li] = x.mean(axis=0)
            limb_cov[li] = np.cov(x, rowvar=False) + eye4
        for li in range(L):
            pl = PARENT_LIMB[li]
            if pl < 0:
                pair_mean[li] = np.concatenate([limb_mean[li], limb_mean[li]])
                c = limb_cov[li]
                pair_cov[li] = np.block([[c, c], [c, c]]) + eye8
                counts[li] = int(ok[:, li].sum())
                continue
            both = ok[:, li] & ok[:, pl]
            if both.sum() < min_samples:
                raise ValueRangeError(
                    f"only {int(both.sum())} sample(s) with both {LIMB_NAMES[pl]} and "
                    f"{LIMB_NAMES[li]} valid (need {min_samples}) to fit the limb prior"
                )
            x = np.concatenate([feats[both, pl], feats[both, li]], axis=1)
            pair_mean[li] = x.mean(axis=0)
            pair_cov[li] = np.cov(x, rowvar=False) + eye8
            counts[li] = int(both.sum())
        prov = {
            "format": PRIOR_FORMAT,
            "source": source,
            "num_poses": int(poses3d.shape[0]) if hasattr(poses3d, "shape") else len(poses3d),
            "mirror": bool(mirror),
            "ridge": float(ridge),
            "skipped_short": skipped_short,
            "joint_names": list(JOINT_NAMES),
            "limbs": [list(map(int, lb)) for lb in LIMBS],
        }
        return cls(limb_mean, limb_cov, pair_mean, pair_cov, counts, prov)

    # -- Gaussian queries ----------------------------------------------------------------
    def conditional_mean(self, limb: int, parent_features: np.ndarray) -> np.ndarray:
        """Mean of ``p(f_limb | f_parent)``: ``μ_c + Σ_cp Σ_pp⁻¹ (f_parent - μ_p)``.

        The gain ``Σ_cp Σ_pp⁻¹`` is precomputed; the same formula written out
        with one :func:`numpy.linalg.solve` is in notebook 03 (section 3), and
        :func:`gaussian_condition` is the general case.

        Args:
            limb: limb index (for the spine, the marginal mean is returned).
            parent_features: (..., 4) ``[unit direction, length]`` of the parent limb.

        Returns:
            (..., 4) float64, the raw conditional mean (direction not normalised).
        """
        f = np.asarray(parent_features, np.float64)
        if limb == SPINE_LIMB:
            return np.broadcast_to(self.limb_mean[limb], f.shape).copy()
        return self.pair_mean[limb, 4:] + (f - self.pair_mean[limb, :4]) @ self._gain[limb].T

    def conditional_cov(self, limb: int) -> np.ndarray:
        """(4, 4) covariance of ``p(f_limb | f_parent)`` (independent of the parent value)."""
        return self._cond_cov[limb].copy()

    def mean_pose(self, neck: np.ndarray | None = None) -> np.ndarray:
        """(J, 3) pose built from the marginal means, walking the tree from the Neck."""
        pts = np.zeros((NUM_JOINTS, 3))
        if neck is not None:
            pts[LIMBS[SPINE_LIMB][0]] = neck
        for li in LIMB_ORDER:
            a, b = LIMBS[li]
            m = self.limb_mean[li]
            d = m[:3] / max(np.linalg.norm(m[:3]), 1e-9)
            pts[b] = pts[a] + d * m[3]
        return pts.astype(np.float32)

    def marginal(self) -> LimbPrior:
        """The same limbs without the pairwise coupling (cross-covariances set to 0).

        Its "conditional" mean is each limb's marginal mean whatever the parent
        limb looks like: the baseline that shows what conditioning buys.
        """
        cov = self.pair_cov.copy()
        cov[:, :4, 4:] = 0.0
        cov[:, 4:, :4] = 0.0
        prov = {**self.provenance, "marginal": True}
        return LimbPrior(self.limb_mean, self.limb_cov, self.pair_mean, cov, self.counts, prov)

    # -- recovery ------------------------------------------------------------------------
    def recover(self, points: np.ndarray, detected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fill missed joints with the conditional mean of their limb.

        This is the optimised path: vectorised over people, one tree level at a
        time, with the conditional means precomputed as affine maps. The readable
        version is the per-person walk down :data:`~rposelib.skeleton.LIMB_ORDER`
        written out in ``notebooks/03_limb_prior_recovery.ipynb`` (section 4,
        ``walk_down_the_tree``, for people with a spine) and
        :func:`rposelib.benchmarks.baselines.recover_reference` (the same walk with
        the fallbacks of the module docstring); ``tests/test_prior.py`` and
        ``tests/test_nb03_limb_walk.py`` check that they agree with this one.

        Args:
            points: (P, J, 3) metres, camera frame; values at missed joints are
                ignored (they may be anything, NaN included).
            detected: (P, J) bool, joints that are present (kept unchanged).

        Returns:
            poses: (P, J, 3) float32 metres; detected joints are returned
                bit-for-bit unchanged.
            recovered: (P, J) bool, joints placed by the prior (or the spine /
                marginal fallbacks). Missed joints that cannot be reached are
                ``(0, 0, 0)`` with ``recovered`` False.

        Raises:
            ShapeError: wrong shapes or dtypes. ValueRangeError: NaN or inf at a
            detected joint.
        """
        pts_in, det = check_points(points, detected)
        out = np.array(pts_in, dtype=np.float32)  # detected joints are copied unchanged
        recovered = np.zeros_like(det)
        if det.shape[0] == 0 or det.all():
            return out, recovered
        np.copyto(out, np.float32(0.0), where=~det[..., None])
        av = det.copy()

        # spine: its marginal mean, either way round
        a0, b0 = LIMBS[SPINE_LIMB]
        fwd = av[:, a0] & ~av[:, b0]
        back = ~av[:, a0] & av[:, b0]
        if fwd.any():
            out[fwd, b0] = out[fwd, a0] + self._spine_vec
            av[fwd, b0] = recovered[fwd, b0] = True
        if back.any():
            out[back, a0] = out[back, b0] - self._spine_vec
            av[back, a0] = recovered[back, a0] = True

        # the other limbs, one tree level at a time (limbs of a level are independent)
        J = NUM_JOINTS
        flat = out.reshape(-1, 3)
        avf = av.reshape(-1)
        recf = recovered.reshape(-1)
        for lv in self._levels:
            need = av[:, lv.a] > av[:, lv.b]  # (M, nL): parent joint present, child missed
            k, p = np.nonzero(need.T)  # grouped by limb
            if p.size == 0:
                continue
            idx = lv.idx[:, k] + p * J  # (4, n) flat rows of a, pa, pb, b
            g = flat.take(idx[:3], axis=0).astype(np.float64)  # (3, n, 3)
            xa = g[0]
            pvec = g[2] - g[1]
            plen = np.sqrt(np.einsum("ij,ij->i", pvec, pvec))
            fpar = np.concatenate(
                (pvec / np.maximum(plen, MIN_LIMB_LENGTH)[:, None], plen[:, None]), axis=1
            )
            if p.size <= 512:
                mu = np.einsum("ij,ijk->ik", fpar, lv.gain_t[k]) + lv.offset[k]
            else:  # large batches: one product per limb of the level (einsum: no BLAS threads)
                mu = np.empty((p.size, 4))
                cnt = np.bincount(k, minlength=lv.limbs.size)
                s0 = 0
                for i in np.flatnonzero(cnt):
                    s1 = s0 + cnt[i]
                    mu[s0:s1] = np.einsum("ij,jk->ik", fpar[s0:s1], lv.gain_t[i]) + lv.offset[i]
                    s0 = s1
            # the parent limb ends at a (present) or is the spine (both ends present once
            # one is): only its start pa can be missing
            cond = avf.take(idx[1]) & (plen > MIN_LIMB_LENGTH)
            if not cond.all():
                mu[~cond] = lv.marg[k[~cond]]
            dnorm = np.sqrt(np.einsum("ij,ij->i", mu[:, :3], mu[:, :3]))
            ok = dnorm > 1e-6
            if ok.all():
                direc = mu[:, :3] / dnorm[:, None]
            else:
                direc = mu[:, :3] / np.where(ok, dnorm, 1.0)[:, None]
                direc[~ok] = lv.marg_dir[k[~ok]]
            length = np.maximum(mu[:, 3], lv.min_len[k])
            ib = idx[3]
            flat[ib] = xa + direc * length[:, None]
            avf[ib] = True
            recf[ib] = True

        return out, recovered

    # -- persistence ---------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the prior to a small ``.npz`` (atomically) with its provenance as JSON.

        The file is byte-for-byte reproducible: the same prior gives the same sha256.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        prov = dict(self.provenance)
        prov.pop("path", None)  # where it was loaded from is not part of the prior
        prov.setdefault("format", PRIOR_FORMAT)
        fd, tmp = tempfile.mkstemp(suffix=".npz", dir=path.parent)
        os.close(fd)
        try:
            _write_npz(
                tmp,
                {
                    "format": np.array(PRIOR_FORMAT),
                    "limb_mean": self.limb_mean,
                    "limb_cov": self.limb_cov,
                    "pair_mean": self.pair_mean,
                    "pair_cov": self.pair_cov,
                    "counts": self.counts,
                    "limbs": LIMB_ARRAY,
                    "provenance": np.array(json.dumps(prov, sort_keys=True)),
                },
            )
            os.chmod(tmp, 0o644)  # mkstemp makes it private
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> LimbPrior:
        """Read a prior written by :meth:`save`.

        Raises:
            DataFormatError: missing file, wrong format tag, missing key, or a
            prior fitted on a different limb definition.
        """
        path = Path(path)
        if not path.is_file():
            raise DataFormatError(
                f"limb prior file {path} does not exist; fit one with LimbPrior.fit(...).save()"
            )
        try:
            data = read_npz_arrays(path, what="limb prior (LimbPrior.save .npz)")
        except DataFormatError as e:
            raise DataFormatError(f"cannot read limb prior: {e}") from None
        tag = str(data.get("format", ""))
        if tag != PRIOR_FORMAT:
            raise DataFormatError(
                f"{path}: format tag {tag!r}, expected {PRIOR_FORMAT!r} (a LimbPrior.save file)"
            )
        for key in ("limb_mean", "limb_cov", "pair_mean", "pair_cov", "counts", "limbs"):
            if key not in data:
                raise DataFormatError(f"{path}: key {key!r} missing from the limb prior")
        if data["limbs"].shape != LIMB_ARRAY.shape or not np.array_equal(data["limbs"], LIMB_ARRAY):
            raise DataFormatError(
                f"{path}: the prior was fitted on limbs {data['limbs'].tolist()}, which differ "
                f"from rposelib.skeleton.LIMBS {LIMB_ARRAY.tolist()}"
            )
        for key in ("limb_mean", "limb_cov", "pair_mean", "pair_cov", "counts"):
            if data[key].dtype.kind not in "biuf":
                raise DataFormatError(
                    f"{path} [{key}]: has dtype {data[key].dtype}, expected numbers"
                )
        prov: Any = {}
        if "provenance" in data:
            text = data["provenance"]
            if text.dtype.kind != "U" or text.shape != ():
                raise DataFormatError(
                    f"{path} [provenance]: has {describe_array(text)}, expected a JSON string"
                )
            try:
                prov = json.loads(str(text))
            except (ValueError, RecursionError) as e:
                raise DataFormatError(
                    f"{path} [provenance]: is not valid JSON ({str(text)[:40]!r}: {e}); expected "
                    "a JSON object"
                ) from None
            if not isinstance(prov, dict):
                raise DataFormatError(
                    f"{path} [provenance]: is a JSON {type(prov).__name__}, expected an object"
                )
        prov["path"] = str(path)
        lengths = np.asarray(data["limb_mean"], dtype=np.float64)[..., 3:4]
        if lengths.size and np.isfinite(lengths).all() and np.abs(lengths).max() > MAX_LIMB_M:
            raise UnitsError(
                f"{path} [limb_mean]: a mean limb length of {np.abs(lengths).max():.4g} m, "
                f"longer than any human limb ({MAX_LIMB_M:g} m); the prior was fitted on "
                "millimetres, expected metres"
            )
        try:
            return cls(
                data["limb_mean"],
                data["limb_cov"],
                data["pair_mean"],
                data["pair_cov"],
                data["counts"],
                prov,
            )
        except (ShapeError, ValueRangeError) as e:
            raise DataFormatError(f"{path}: {e}") from e

    @classmethod
    def default(cls) -> LimbPrior:
        """The prior fitted on the embedded synthetic ITOP-like training shard."""
        return cls.load(DEFAULT_PRIOR_PATH)

    def summary(self) -> list[dict]:
        """Per-limb rows: name, samples, mean length and its std (metres), mean direction."""
        rows = []
        for li in range(NUM_LIMBS):
            d = self.limb_mean[li, :3]
            rows.append(
                {
                    "limb": LIMB_NAMES[li],
                    "parent": LIMB_NAMES[PARENT_LIMB[li]] if PARENT_LIMB[li] >= 0 else "-",
                    "samples": int(self.counts[li]),
                    "length_m": float(self.limb_mean[li, 3]),
                    "length_std_m": float(np.sqrt(self.limb_cov[li, 3, 3])),
                    "direction": [float(x) for x in d / max(np.linalg.norm(d), 1e-9)],
                    "direction_spread": float(1.0 - np.linalg.norm(d)),
                }
            )
        return rows


def _write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Like :func:`numpy.savez`, but byte-for-byte reproducible (fixed zip timestamps)."""

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            with zf.open(info, "w") as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)


def check_points(points: np.ndarray, detected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points)
    det = np.asarray(detected)
    if pts.ndim != 3 or pts.shape[1:] != (NUM_JOINTS, 3):
        raise ShapeError(f"points has {describe_array(pts)}, expected (P, {NUM_JOINTS}, 3) metres")
    if det.shape != pts.shape[:2] or det.dtype != bool:
        raise ShapeError(f"detected has {describe_array(det)}, expected {pts.shape[:2]} bool")
    if not np.issubdtype(pts.dtype, np.floating):
        pts = pts.astype(np.float64)
    bad = det & ~np.isfinite(pts).all(axis=-1)
    if bad.any():
        p, j = np.argwhere(bad)[0]
        raise ValueRangeError(
            f"points has {int(bad.sum())} NaN/inf coordinate(s) at detected joints, e.g. "
            f"person {p} joint {JOINT_NAMES[j]}; expected finite metres (mark it not detected)"
        )
    return pts, det


def shipped_prior_path(name: str) -> Path:
    """The ``data/prior/`` file of a setting (or preset): :data:`SHIPPED_PRIORS`, else
    ``<name>_synth.npz`` (which may not exist)."""
    return DATA_DIR / "prior" / SHIPPED_PRIORS.get(name, f"{name}_synth.npz")


def shipped_prior(preset: str = "itop") -> LimbPrior | None:
    """The limb prior shipped for a setting or preset (None if absent)."""
    path = shipped_prior_path(preset)
    return LimbPrior.load(path) if path.is_file() else None

"""Is this detection a person? A measured score that rejects furniture, floor and wall patches.

The paper's acceptance rule (:func:`rposelib.pose3d.people.accept_people`) asks
only for a trunk: Neck, Torso and two of the shoulders and hips. On real frames
a 2D CNN also groups landmarks on chairs, on the floor at the image's border or
along the edge of a wall, and such a "person" passes the rule. Lifted to 3D it
gives itself away: its limbs have lengths no body has, its shoulders sit a few
centimetres apart, its 2D scores are low and few of its landmarks are found.

:func:`person_features` measures that on the landmarks that were lifted (not on
the joints the prior filled in):

==================  ===========================================================
``joints``          share of the 15 landmarks available (detected, with depth)
``mean_score``      mean 2D score of the detected landmarks
``plausible``       share of the limbs with both ends available whose 3D length
                    lies within :data:`PLAUSIBLE_RATIO` times the prior's mean
                    length of that limb
``limbs``           share of the 14 limbs with both ends available
``worst_limb``      log(1 + the largest |length - mean| / sd) over those limbs,
                    sd from the prior (floored at :data:`MIN_LENGTH_SD`)
``shoulders``       3D shoulder width over the prior's mean shoulder width (the
                    sum of its two Neck-Shoulder limb lengths), 0 when a
                    shoulder is missing
``has_shoulders``   both shoulders available
``depth_spread``    depth range (max - min) of the available landmarks, metres,
                    clipped at 2 m
==================  ===========================================================

:class:`PersonScore` is a logistic regression on these features, standardised;
``PersonScore.fit`` learns it from labelled detections (a detection is a person
when it matches a ground-truth person in 2D) on synthetic furnished scenes with
distractor objects, and picks the decision threshold that keeps a set recall of
the true people (:func:`rposelib.experiments.person_score.fit_person_score`
does all of it for a detector; ``rpose person-score`` is the command). The
score is stored as JSON (format tag ``rposelib-person-score-v1``) with the
detector and the data it was fitted on; the pipeline applies it after the
acceptance rule and reports the people it drops with their score.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rposelib.errors import CheckpointError, ShapeError, ValueRangeError, describe_array
from rposelib.pose3d.prior import LimbPrior
from rposelib.skeleton import L_SHOULDER, LIMB_ARRAY, LIMBS, NECK, NUM_JOINTS, R_SHOULDER

__all__ = [
    "FEATURE_NAMES",
    "PLAUSIBLE_RATIO",
    "MIN_LENGTH_SD",
    "FORMAT",
    "limb_length_stats",
    "person_features",
    "PersonScore",
]

#: Names of the columns of :func:`person_features`.
FEATURE_NAMES: tuple[str, ...] = (
    "joints",
    "mean_score",
    "plausible",
    "limbs",
    "worst_limb",
    "shoulders",
    "has_shoulders",
    "depth_spread",
)
#: A limb is plausible when its length over the prior's mean length lies in this range.
PLAUSIBLE_RATIO: tuple[float, float] = (0.5, 1.6)
#: Floor of the prior's length standard deviation in ``worst_limb``, metres.
MIN_LENGTH_SD: float = 0.02
#: Format tag of the JSON file.
FORMAT = "rposelib-person-score-v1"
#: Largest person-score file read (the shipped one is about 2 kB).
MAX_FILE_BYTES = 1 << 20

_NECK_SHOULDER = [
    i for i, (a, b) in enumerate(LIMBS) if a == NECK and b in (R_SHOULDER, L_SHOULDER)
]


def limb_length_stats(prior: LimbPrior) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, sd)``, each (L,) metres: the prior's marginal limb lengths and their spread."""
    mean = np.asarray(prior.limb_mean[:, 3], dtype=np.float64)
    sd = np.sqrt(np.maximum(np.asarray(prior.limb_cov[:, 3, 3], dtype=np.float64), 0.0))
    return mean, sd


def person_features(
    points: np.ndarray,
    available: np.ndarray,
    scores: np.ndarray,
    lengths: tuple[np.ndarray, np.ndarray] | LimbPrior,
) -> np.ndarray:
    """The evidence that each detection is a person (see the module's table).

    Args:
        points: (P, J, 3) float metres, camera frame (values at unavailable joints are ignored).
        available: (P, J) bool, landmarks detected and lifted (not filled by the prior).
        scores: (P, J) float 2D scores in [0, 1] (0 = not detected).
        lengths: ``(mean, sd)`` limb lengths, (L,) metres each
            (:func:`limb_length_stats`), or a limb prior to take them from.

    Returns:
        (P, len(FEATURE_NAMES)) float64.
    """
    pts = np.asarray(points, dtype=np.float64)
    av = np.asarray(available, dtype=bool)
    sc = np.asarray(scores, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[1:] != (NUM_JOINTS, 3):
        raise ShapeError(f"points has {describe_array(pts)}, expected (P, {NUM_JOINTS}, 3) metres")
    if av.shape != pts.shape[:2] or sc.shape != pts.shape[:2]:
        raise ShapeError(
            f"available {describe_array(av)} and scores {describe_array(sc)} must both be "
            f"{pts.shape[:2]}"
        )
    P = pts.shape[0]
    out = np.zeros((P, len(FEATURE_NAMES)), np.float64)
    if P == 0:
        return out
    pts = np.where(av[..., None], pts, 0.0)
    mean_len, sd = limb_length_stats(lengths) if isinstance(lengths, LimbPrior) else lengths
    mean_len = np.maximum(np.asarray(mean_len, np.float64), 1e-3)
    sd = np.maximum(np.asarray(sd, np.float64), MIN_LENGTH_SD)
    if mean_len.shape != (len(LIMBS),) or sd.shape != (len(LIMBS),):
        raise ShapeError(
            f"limb lengths {mean_len.shape} / sd {sd.shape}, expected ({len(LIMBS)},) each"
        )
    both = av[:, LIMB_ARRAY[:, 0]] & av[:, LIMB_ARRAY[:, 1]]  # (P, L)
    length = np.linalg.norm(pts[:, LIMB_ARRAY[:, 0]] - pts[:, LIMB_ARRAY[:, 1]], axis=-1)
    ratio = length / mean_len
    ok = both & (ratio > PLAUSIBLE_RATIO[0]) & (ratio < PLAUSIBLE_RATIO[1])
    n_both = both.sum(axis=1)
    dev = np.where(both, np.abs(length - mean_len) / sd, 0.0).max(axis=1)
    detected = sc > 0
    n_det = detected.sum(axis=1)
    has_sh = av[:, R_SHOULDER] & av[:, L_SHOULDER]
    width = np.linalg.norm(pts[:, R_SHOULDER] - pts[:, L_SHOULDER], axis=-1)
    mean_width = max(float(mean_len[_NECK_SHOULDER].sum()), 1e-3)
    zmax = np.where(av, pts[..., 2], -np.inf).max(axis=1)
    zmin = np.where(av, pts[..., 2], np.inf).min(axis=1)
    spread = np.where(av.any(axis=1), zmax - zmin, 0.0)
    out[:, 0] = av.sum(axis=1) / NUM_JOINTS
    out[:, 1] = np.where(n_det > 0, (sc * detected).sum(axis=1) / np.maximum(n_det, 1), 0.0)
    out[:, 2] = np.where(n_both > 0, ok.sum(axis=1) / np.maximum(n_both, 1), 0.0)
    out[:, 3] = n_both / len(LIMBS)
    out[:, 4] = np.log1p(dev)
    out[:, 5] = np.where(has_sh, width / mean_width, 0.0)
    out[:, 6] = has_sh.astype(np.float64)
    out[:, 7] = np.minimum(spread, 2.0)
    return out


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


@dataclass
class PersonScore:
    """A logistic person score on :func:`person_features`.

    Attributes:
        weights: (F,) weights of the standardised features.
        bias: the intercept.
        mean, std: (F,) standardisation of the features (fitted on the training detections).
        lengths, length_sd: (L,) metres, the limb lengths the features compare with
            (:func:`limb_length_stats` of the prior it was fitted with).
        threshold: detections scoring below it are rejected.
        provenance: what it was fitted on (detector, data, counts, measured recall).
    """

    weights: np.ndarray
    bias: float
    mean: np.ndarray
    std: np.ndarray
    lengths: np.ndarray
    length_sd: np.ndarray
    threshold: float = 0.5
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        F = len(FEATURE_NAMES)
        for name, n in (
            ("weights", F),
            ("mean", F),
            ("std", F),
            ("lengths", len(LIMBS)),
            ("length_sd", len(LIMBS)),
        ):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ValueRangeError(
                    f"PersonScore.{name} has {describe_array(v)}, expected ({n},) finite values"
                )
            setattr(self, name, v)
        if np.any(self.lengths <= 0) or np.any(self.length_sd < 0):
            raise ValueRangeError("PersonScore.lengths must be > 0 and length_sd >= 0 metres")
        if np.any(self.std <= 0):
            raise ValueRangeError(f"PersonScore.std must be > 0, got {self.std.tolist()}")
        if not (math.isfinite(self.bias) and 0.0 <= self.threshold <= 1.0):
            raise ValueRangeError(
                f"PersonScore bias {self.bias} must be finite and threshold {self.threshold} "
                "in [0, 1]"
            )

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """(P,) probability that each detection is a person, from (P, F) features."""
        f = np.asarray(features, dtype=np.float64)
        if f.ndim != 2 or f.shape[1] != len(FEATURE_NAMES):
            raise ShapeError(
                f"features has {describe_array(f)}, expected (P, {len(FEATURE_NAMES)})"
            )
        return _sigmoid(((f - self.mean) / self.std) @ self.weights + self.bias)

    def accept(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(keep (P,) bool, score (P,) float)``: keep = score >= threshold."""
        s = self(features)
        return s >= self.threshold, s

    def features(self, points: np.ndarray, available: np.ndarray, scores: np.ndarray) -> np.ndarray:
        """:func:`person_features` against this score's limb lengths."""
        return person_features(points, available, scores, (self.lengths, self.length_sd))

    @classmethod
    def fit(
        cls,
        features: np.ndarray,
        labels: np.ndarray,
        lengths: tuple[np.ndarray, np.ndarray],
        *,
        recall: float = 0.995,
        l2: float = 1.0,
        iterations: int = 50,
        provenance: dict[str, Any] | None = None,
    ) -> PersonScore:
        """Fit the logistic regression (Newton steps, L2 penalty) and the threshold.

        Args:
            features: (N, F) features of labelled detections.
            labels: (N,) bool, True = the detection is a person.
            lengths: the ``(mean, sd)`` limb lengths the features were computed with.
            recall: the threshold keeps at least this share of the true people of
                ``features`` (the highest threshold that does).
            l2: penalty on the weights (not the bias), in units of the sample count.
            iterations: Newton steps (it converges in about 10).
            provenance: recorded with the score.
        """
        x = np.asarray(features, dtype=np.float64)
        y = np.asarray(labels, dtype=bool)
        if x.ndim != 2 or x.shape[1] != len(FEATURE_NAMES) or y.shape != (x.shape[0],):
            raise ShapeError(
                f"features {describe_array(x)} / labels {describe_array(y)}; expected "
                f"(N, {len(FEATURE_NAMES)}) and (N,) bool"
            )
        if y.all() or not y.any():
            raise ValueRangeError(
                f"PersonScore.fit needs both people and non-people, got {int(y.sum())} of "
                f"{y.size} labelled as people"
            )
        if not 0.0 < recall <= 1.0:
            raise ValueRangeError(f"recall must be in (0, 1], got {recall}")
        mean = x.mean(axis=0)
        std = np.where(x.std(axis=0) > 1e-9, x.std(axis=0), 1.0)
        xs = np.concatenate([(x - mean) / std, np.ones((len(x), 1))], axis=1)
        w = np.zeros(xs.shape[1])
        pen = np.full(xs.shape[1], float(l2))
        pen[-1] = 0.0
        for _ in range(int(iterations)):
            p = _sigmoid(xs @ w)
            grad = xs.T @ (p - y) + pen * w
            hess = (xs * (p * (1 - p))[:, None]).T @ xs + np.diag(pen + 1e-9)
            step = np.linalg.solve(hess, grad)
            w -= step
            if np.abs(step).max() < 1e-8:
                break
        model = cls(
            w[:-1], float(w[-1]), mean, std, lengths[0], lengths[1], 0.5, dict(provenance or {})
        )
        s = np.sort(model(x[y]))
        k = int(math.floor((1.0 - recall) * len(s)))
        model.threshold = float(min(max(s[k] - 1e-9, 0.0), 0.5)) if len(s) else 0.5
        return model

    def fitted_for(self, sha256: str) -> bool:
        """True when ``provenance["detector_sha256"]`` (one hex string or a list) holds it."""
        rec = self.provenance.get("detector_sha256")
        shas = [rec] if isinstance(rec, str) else list(rec or [])
        return sha256 in shas

    # -- files ---------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "features": list(FEATURE_NAMES),
            "weights": self.weights.tolist(),
            "bias": self.bias,
            "mean": self.mean.tolist(),
            "std": self.std.tolist(),
            "lengths": self.lengths.tolist(),
            "length_sd": self.length_sd.tolist(),
            "threshold": self.threshold,
            "provenance": self.provenance,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the score as JSON (atomically); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1, sort_keys=True) + "\n")
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> PersonScore:
        """Read a score written by :meth:`save`; a damaged file names what is wrong.

        Raises:
            CheckpointError: missing, too big (over :data:`MAX_FILE_BYTES`), not JSON,
                another format, or a value of the wrong type, shape or range (named).
        """
        path = Path(path)
        try:
            size = path.stat().st_size
            if size > MAX_FILE_BYTES:
                raise CheckpointError(
                    f"{path}: {size} bytes, more than a person score holds "
                    f"({MAX_FILE_BYTES} at most); expected the JSON written by PersonScore.save"
                )
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
            first = (str(exc).strip().splitlines() or [""])[0][:200]
            raise CheckpointError(
                f"{path}: cannot read the person score ({type(exc).__name__}: {first}); "
                "expected the JSON written by PersonScore.save"
            ) from None
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            found = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise CheckpointError(f"{path}: format {found!r}, expected {FORMAT!r}")
        if d.get("features") != list(FEATURE_NAMES):
            raise CheckpointError(
                f"{path}: features {str(d.get('features'))[:200]}, expected {list(FEATURE_NAMES)}"
            )
        sizes = {
            "weights": len(FEATURE_NAMES),
            "mean": len(FEATURE_NAMES),
            "std": len(FEATURE_NAMES),
            "lengths": len(LIMBS),
            "length_sd": len(LIMBS),
        }
        arrays = {}
        for key, n in sizes.items():
            v = d.get(key)
            if not (isinstance(v, list) and len(v) == n and all(_is_number(x) for x in v)):
                raise CheckpointError(
                    f"{path} [{key}]: is {str(v)[:80]!r}, expected a list of {n} numbers"
                )
            arrays[key] = np.asarray(v, dtype=np.float64)
        for key in ("bias", "threshold"):
            if not _is_number(d.get(key)):
                raise CheckpointError(
                    f"{path} [{key}]: is {str(d.get(key))[:80]!r}, expected a number"
                )
        prov = d.get("provenance") or {}
        if not isinstance(prov, dict):
            raise CheckpointError(
                f"{path} [provenance]: is a {type(prov).__name__}, expected a dict"
            )
        try:
            return cls(
                arrays["weights"],
                float(d["bias"]),
                arrays["mean"],
                arrays["std"],
                arrays["lengths"],
                arrays["length_sd"],
                float(d["threshold"]),
                prov,
            )
        except ValueRangeError as exc:
            raise CheckpointError(f"{path}: bad person score ({exc})") from None


def _is_number(x: Any) -> bool:
    """A JSON number (int or float, not a bool)."""
    return isinstance(x, int | float) and not isinstance(x, bool)

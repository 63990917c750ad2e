"""The fair residual-vs-coordinate experiment: test people where no training person stood.

The paper's claim (Section IV, Table 2) is that regressing the *residual*
``x̂ = f(x̄) + x̄`` (R-Pose) beats regressing the coordinates ``x̂ = f(x̄)``
(C-Reg), most clearly when people may stand anywhere in the scene. A test that
moves the lifted and the true poses together cannot show it: the residual is
unchanged by construction. Here every person is *rendered* where it stands by the
synthetic generator, so a person farther away is seen along other rays, at another
pixel scale and with the sensor's noise at that range.

The experiment, :func:`regime_study`:

* training people stand only in one band of floor distance from the camera
  (:attr:`RegimeBands.train`, e.g. 2-3 m for ``"itop"``);
* test people come from a disjoint stream and are evaluated in two regimes:
  ``"seen"``, people inside the training band (the default setting of the rest
  of the library, where training covers every place a test person stands), and
  ``"unseen"``, people in a band no training person stood in
  (:attr:`RegimeBands.unseen`, e.g. 3.5-4.5 m);
* a learning curve: each variant (R-Pose, R-Pose⁻, C-Reg by default) is trained
  on the first ``n`` training frames for every ``n`` of ``train_sizes``, the same
  number of optimiser steps for every ``n`` (so a small set is seen for more
  epochs, not trained less).

Frames are drawn from the generator's ordinary streams (``make_frame(preset, seed,
i)``); a frame is rendered only when its scene (:func:`rposelib.synth.scene.sample_scene`,
cheap: no rendering) puts at least one person in a band that is wanted, and only the
people inside the band count (as training pairs, or as test ground truth). The 2D
keypoints are, by default, the ground truth made detector-like
(:class:`~rposelib.pose3d.pairs.NoisyGroundTruth2D`: pixel noise, dropped occluded
joints), so that the 2D keypoints err the same way (in pixels) in every band and the
regimes differ in what the 3D stage makes of them; pass ``source=make_source("detector")``
for the real detector.

Metrics: mAP@10cm over the 15 joints (a hit rate: a joint counts when the method's
person matched to the ground-truth person has it within 10 cm; people the 2D stage or
the acceptance rule lost are misses) with the library's evaluation
(:func:`~rposelib.pose3d.train.variant_tables`), and mMPJPE (cm) over the people
matched to the ground truth *when lifting*, the same people for every method (the
evaluation's own re-matching drops people a method moves more than 0.5 m away, which
would hide exactly the errors this experiment is about).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from rposelib.errors import ConfigError, ShapeError, ValueRangeError
from rposelib.frames import Frame
from rposelib.pose3d.pairs import KeypointSource, LiftedSet, NoisyGroundTruth2D, build_lifted_set
from rposelib.pose3d.prior import shipped_prior
from rposelib.pose3d.regressor import VARIANT_LABELS, VARIANTS, PoseRegressor
from rposelib.pose3d.train import (
    COMPACT,
    PairData,
    TrainConfig,
    matched_errors,
    predict_lifted_set,
    train_regressor,
    variant_tables,
    with_overrides,
)
from rposelib.synth.generate import check_generate_args, make_frame
from rposelib.synth.scene import get_preset, sample_scene

__all__ = [
    "Band",
    "RegimeBands",
    "BANDS",
    "REGIMES",
    "scene_distances",
    "frames_in_bands",
    "person_distances",
    "people_in_band",
    "steps_to_epochs",
    "RegimeResult",
    "regime_study",
]

#: The two test regimes: test people inside the training band, and outside it.
REGIMES = ("seen", "unseen")
#: The methods the study trains by default (R-Pose* behaves as R-Pose here, see notebook 04).
DEFAULT_VARIANTS = ("rpose", "rpose_noprior", "creg")
#: Seed offsets of the training and test streams (as :data:`~rposelib.experiments.synthetic.
#: SPLIT_SEEDS`' train and test).
TRAIN_SEED, TEST_SEED = 11, 13


@dataclass(frozen=True)
class Band:
    """People whose floor distance from the camera lies in ``[near, far)`` metres.

    The distance is the one the generator records per person
    (``frame.meta["distance_m"]``): from the camera's foot to the person's floor point.
    """

    near: float
    far: float

    def __post_init__(self) -> None:
        if not (0.0 <= self.near < self.far) or not math.isfinite(self.far):
            raise ValueRangeError(f"a band needs 0 <= near < far < inf, got {self}")

    def contains(self, distance: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the distances (metres) lie in the band."""
        d = np.asarray(distance, dtype=np.float64)
        return (d >= self.near) & (d < self.far)

    def __str__(self) -> str:
        return f"{self.near:g}-{self.far:g} m"


@dataclass(frozen=True)
class RegimeBands:
    """Where training people stand (``train``, also the "seen" test band) and where the
    "unseen" test people stand (``unseen``, disjoint from ``train``)."""

    train: Band
    unseen: Band

    def __post_init__(self) -> None:
        if self.train.near < self.unseen.far and self.unseen.near < self.train.far:
            raise ValueRangeError(f"the unseen band {self.unseen} overlaps the train band")

    def band(self, regime: str) -> Band:
        """The test band of ``regime`` (``"seen"`` or ``"unseen"``)."""
        if regime not in REGIMES:
            raise ConfigError(f"unknown regime {regime!r}; expected one of {REGIMES}")
        return self.train if regime == "seen" else self.unseen


#: Default bands per preset: a near training band and a far unseen band inside the preset's
#: distance range (ITOP-like people stand 2-4.5 m away, Panoptic-like ones 1.5-4.5 m).
BANDS: dict[str, RegimeBands] = {
    "itop": RegimeBands(train=Band(2.0, 3.0), unseen=Band(3.5, 4.5)),
    "panoptic": RegimeBands(train=Band(1.5, 2.8), unseen=Band(3.2, 4.5)),
}


def scene_distances(preset: str, seed: int, index: int) -> np.ndarray:
    """(P,) floor distances (metres) of the people of frame ``index`` of ``(preset, seed)``.

    Draws only the scene (:func:`~rposelib.synth.scene.sample_scene`, with the frame's own
    random stream, as :func:`~rposelib.synth.generate.make_frame` does first), so it costs
    about a millisecond where rendering costs 40-200 ms; the values equal the rendered
    frame's ``meta["distance_m"]`` (up to its rounding to 0.1 mm).
    """
    pre = get_preset(preset)
    if pre.world != 1:
        raise ConfigError(f"regime studies use world-1 presets (itop, panoptic), not {preset!r}")
    spec = sample_scene(pre, np.random.default_rng([int(seed), int(index)]))
    return np.hypot(spec.positions[:, 0], spec.positions[:, 2])


def frames_in_bands(
    preset: str,
    n_frames: int,
    seed: int,
    bands: Sequence[Band],
    max_scan: int | None = None,
    progress: bool = False,
) -> list[list[Frame]]:
    """For each band, the first ``n_frames`` frames of ``(preset, seed)`` with a person in it.

    Frames are scanned in index order; a frame is rendered once even when it serves several
    bands (the same object is then in several lists).

    Args:
        preset: a world-1 preset name.
        n_frames: frames wanted per band, >= 1.
        seed: the stream's seed.
        bands: the bands.
        max_scan: most frame indices to look at (default ``200 * n_frames``).
        progress: a tqdm bar over the rendered frames.

    Returns:
        One list of frames per band, in index order.

    Raises:
        ValueRangeError: fewer than ``n_frames`` frames found for a band within ``max_scan``.
    """
    check_generate_args(preset, n_frames, seed)
    max_scan = 200 * n_frames if max_scan is None else int(max_scan)
    out: list[list[Frame]] = [[] for _ in bands]
    bar = tqdm(total=n_frames * len(bands), desc=f"{preset} frames", disable=not progress)
    for i in range(max_scan):
        if all(len(o) >= n_frames for o in out):
            break
        d = scene_distances(preset, seed, i)
        want = [
            len(o) < n_frames and bool(b.contains(d).any()) for o, b in zip(out, bands, strict=True)
        ]
        if any(want):
            fr = make_frame(preset, seed, i)
            for o, w in zip(out, want, strict=True):
                if w:
                    o.append(fr)
                    bar.update(1)
    bar.close()
    short = [str(b) for o, b in zip(out, bands, strict=True) if len(o) < n_frames]
    if short:
        raise ValueRangeError(
            f"fewer than {n_frames} frames of {preset!r} (seed {seed}) with a person in "
            f"{short} within {max_scan} frames; widen the band or raise max_scan"
        )
    return out


def person_distances(frames: Sequence[Frame]) -> np.ndarray:
    """(G,) floor distance of every ground-truth person, in the order of a LiftedSet's ``gt``."""
    out = []
    for f in frames:
        d = (f.meta or {}).get("distance_m")
        if d is None or len(d) != f.num_people:
            raise ShapeError(
                f"frame {f.meta.get('index')} has no per-person meta['distance_m'] for its "
                f"{f.num_people} people (only synthetic world-1 frames record it)"
            )
        out.append(np.asarray(d, dtype=np.float64))
    return np.concatenate(out) if out else np.zeros(0)


def people_in_band(ls: LiftedSet, distances: np.ndarray, band: Band) -> LiftedSet:
    """The LiftedSet restricted to the ground-truth people inside ``band``.

    Kept: the ground-truth people in the band and the lifted people matched to them (their
    indices renumbered). Dropped: the other ground-truth people, the lifted people matched
    to them, and false detections (a hit rate such as AP@10cm does not count them). Frames
    stay (a frame may keep no one).

    Args:
        ls: a LiftedSet.
        distances: (G,) metres, one per ``ls.gt`` person (:func:`person_distances`).
        band: the band.
    """
    distances = np.asarray(distances)
    if distances.shape != (len(ls.gt),):
        raise ShapeError(f"distances have shape {distances.shape}, expected ({len(ls.gt)},)")
    keep_gt = band.contains(distances)
    new_index = np.cumsum(keep_gt) - 1
    keep = ls.match >= 0
    keep[keep] = keep_gt[ls.match[keep]]
    info = {**ls.info, "band": [band.near, band.far]}
    info.update(n_gt=int(keep_gt.sum()), n_people=int(keep.sum()), n_matched=int(keep.sum()))
    return replace(
        ls,
        lifted=ls.lifted[keep],
        conf=ls.conf[keep],
        detected=ls.detected[keep],
        recovered=ls.recovered[keep],
        frame=ls.frame[keep],
        match=new_index[ls.match[keep]].astype(np.int64),
        gt=ls.gt[keep_gt],
        gt_valid=ls.gt_valid[keep_gt],
        gt_frame=ls.gt_frame[keep_gt],
        info=info,
    )


def steps_to_epochs(steps: int, n_pairs: int, batch_size: int) -> int:
    """Epochs that give at least ``steps`` optimiser steps over ``n_pairs`` pairs (>= 1)."""
    per_epoch = max(1, math.ceil(n_pairs / batch_size))
    return max(1, math.ceil(steps / per_epoch))


@dataclass
class RegimeResult:
    """What :func:`regime_study` measured.

    Attributes:
        preset: the synthetic preset.
        bands: the training and unseen bands.
        rows: one dict per (regime, training frames, method): ``regime``, ``n_frames``
            (training frames), ``n_pairs`` (training people in the band), ``method``
            (a label of :data:`~rposelib.pose3d.regressor.VARIANT_LABELS`, or
            ``"Lifted only"``), ``mAP`` (percent, 15 joints), ``mMPJPE`` (cm, people
            matched when lifting).
        part_tables: ``(regime, n_frames)`` -> method -> its
            :class:`~rposelib.metrics.PartTable` (per part AP and MPJPE).
        info: the settings (source, width, steps, test people per regime, ...).
    """

    preset: str
    bands: RegimeBands
    rows: list[dict[str, Any]] = field(default_factory=list)
    part_tables: dict[tuple[str, int], dict[str, Any]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def train_sizes(self) -> list[int]:
        return sorted({r["n_frames"] for r in self.rows})

    @property
    def methods(self) -> list[str]:
        return list(dict.fromkeys(r["method"] for r in self.rows))

    def value(self, regime: str, n_frames: int, method: str, metric: str = "mAP") -> float:
        """One number: ``metric`` (``"mAP"`` or ``"mMPJPE"``) of ``method`` in ``regime``
        after training on ``n_frames`` frames."""
        if metric not in ("mAP", "mMPJPE"):
            raise ConfigError(f"metric must be 'mAP' or 'mMPJPE', got {metric!r}")
        for r in self.rows:
            if (r["regime"], r["n_frames"], r["method"]) == (regime, n_frames, method):
                return float(r[metric])
        raise ConfigError(
            f"no result for regime {regime!r}, {n_frames} frames, method {method!r}; have "
            f"regimes {REGIMES}, sizes {self.train_sizes}, methods {self.methods}"
        )

    def curve(self, regime: str, method: str, metric: str = "mAP") -> np.ndarray:
        """(S,) ``metric`` over :attr:`train_sizes`."""
        return np.array([self.value(regime, n, method, metric) for n in self.train_sizes])

    def table(self, metric: str = "mAP", digits: int = 1) -> str:
        """A Markdown table: one row per training size, one column per regime and method."""
        cols = [(g, m) for g in REGIMES for m in self.methods]
        unit = "%" if metric == "mAP" else "cm"
        head = f"| {metric} ({unit}): training frames (people) | " + " | ".join(
            f"{m}, {g}" for g, m in cols
        )
        out = [head + " |", "|---" * (len(cols) + 1) + "|"]
        for n in self.train_sizes:
            pairs = next(r["n_pairs"] for r in self.rows if r["n_frames"] == n)
            vals = " | ".join(f"{self.value(g, n, m, metric):.{digits}f}" for g, m in cols)
            out.append(f"| {n} ({pairs}) | {vals} |")
        return "\n".join(out) + "\n"

    def to_markdown(self) -> str:
        """Both tables with a line saying what was measured."""
        i = self.info
        head = (
            f"**{self.preset}**: trained on people {self.bands.train} away; tested on "
            f"{i.get('n_test_people', {}).get('seen', '?')} people in the same band (seen) and "
            f"{i.get('n_test_people', {}).get('unseen', '?')} at {self.bands.unseen} "
            f"(unseen); 2D keypoints: {i.get('source', '?')}; width {i.get('width')}, "
            f"{i.get('steps')} steps.\n\n"
        )
        return head + self.table("mAP") + "\n" + self.table("mMPJPE")


def _lift_both(frames: Sequence[Frame], source: KeypointSource, prior: Any) -> dict[str, Any]:
    kps = source(frames)
    return {
        m: build_lifted_set(frames, source, prior, m, progress=False, keypoints=kps)
        for m in ("prior", "dummy")
    }


def _mmpjpe(ls: LiftedSet, poses: np.ndarray | None) -> float:
    err, val = matched_errors(ls, poses)
    return float(100.0 * err[val].mean()) if val.any() else math.nan


def regime_study(
    preset: str = "itop",
    train_sizes: Sequence[int] = (100, 300, 1000),
    n_test: int = 200,
    *,
    variants: Sequence[str] = DEFAULT_VARIANTS,
    width: int = 256,
    steps: int = 600,
    base: TrainConfig = COMPACT,
    bands: RegimeBands | None = None,
    seed: int = 0,
    source: KeypointSource | None = None,
    prior: Any = None,
    baseline: bool = True,
    progress: bool = True,
) -> RegimeResult:
    """Train R-Pose, R-Pose⁻ and C-Reg on people in one band; test inside and outside it.

    See the module docstring for the design. The sizes are the caller's (a notebook picks
    them with :func:`rposelib.config.pick`). Cost on one CPU core: rendering about 40 ms per
    ITOP-like and 190 ms per Panoptic-like frame (frames without anyone in a wanted band are
    not rendered), then ``len(train_sizes) * len(variants)`` short trainings.

    Args:
        preset: ``"itop"`` (one person) or ``"panoptic"`` (2-5 people).
        train_sizes: the learning curve's numbers of training frames (each a prefix of the
            largest set).
        n_test: test frames per regime (each with at least one person in its band).
        variants: regressor variants of :data:`~rposelib.pose3d.regressor.VARIANTS`.
        width: the networks' width (the architecture of :class:`~rposelib.pose3d.train.
            TrainConfig` ``base`` otherwise: 3 blocks, dropout, loss).
        steps: optimiser steps per training run, the same for every size.
        base: the training config the runs start from (``COMPACT``).
        bands: where training and unseen test people stand (default :data:`BANDS`).
        seed: data and training seed (training stream ``seed + 11``, test ``seed + 13``).
        source: 2D keypoint source (default noisy ground truth with ``seed``).
        prior: the limb prior (default the preset's shipped one).
        baseline: also report ``"Lifted only"`` (the lifted poses, no regressor).
        progress: tqdm bars.

    Returns:
        A :class:`RegimeResult`.
    """
    sizes, bands = _checked_study(preset, train_sizes, variants, bands)
    source = source if source is not None else NoisyGroundTruth2D(seed=seed)
    prior = prior if prior is not None else shipped_prior(preset)

    (train_frames,) = frames_in_bands(
        preset, sizes[-1], seed + TRAIN_SEED, [bands.train], progress=progress
    )
    seen_frames, unseen_frames = frames_in_bands(
        preset, n_test, seed + TEST_SEED, [bands.train, bands.unseen], progress=progress
    )
    tests: dict[str, dict[str, Any]] = {}
    for regime, frames in zip(REGIMES, (seen_frames, unseen_frames), strict=True):
        sets, dist = _lift_both(frames, source, prior), person_distances(frames)
        tests[regime] = {m: people_in_band(s, dist, bands.band(regime)) for m, s in sets.items()}
    result = RegimeResult(
        preset,
        bands,
        info={
            "source": source.name,
            "width": width,
            "steps": steps,
            "seed": seed,
            "n_test_frames": n_test,
            "n_test_people": {g: len(tests[g]["prior"].gt) for g in REGIMES},
            "variants": list(variants),
        },
    )
    models, n_pairs = _train_curve(
        train_frames, sizes, variants, bands, source, prior, base, width, steps, seed, progress
    )
    for n in sizes:
        for regime in REGIMES:
            _score(result, regime, n, n_pairs[n], models[n], tests[regime], baseline)
    return result


def _checked_study(
    preset: str, train_sizes: Sequence[int], variants: Sequence[str], bands: RegimeBands | None
) -> tuple[list[int], RegimeBands]:
    """The sorted training sizes and the bands of a study, or an error naming the bad value."""
    bad = [v for v in variants if v not in VARIANTS]
    if bad or not variants:
        raise ConfigError(f"unknown variants {bad}; expected names of {list(VARIANTS)}")
    sizes = sorted({int(n) for n in train_sizes})
    if not sizes or sizes[0] < 2:
        raise ValueRangeError(f"train_sizes must be integers >= 2, got {list(train_sizes)}")
    if bands is None:
        if preset not in BANDS:
            raise ConfigError(f"no default bands for preset {preset!r}; pass bands=")
        bands = BANDS[preset]
    return sizes, bands


def _train_curve(
    train_frames: list[Frame],
    sizes: list[int],
    variants: Sequence[str],
    bands: RegimeBands,
    source: KeypointSource,
    prior: Any,
    base: TrainConfig,
    width: int,
    steps: int,
    seed: int,
    progress: bool,
) -> tuple[dict[int, dict[str, PoseRegressor]], dict[int, int]]:
    """Every variant trained on the first ``n`` training frames for every ``n`` of ``sizes``,
    ``steps`` optimiser steps each; returns the models and the number of pairs per size."""
    bar = tqdm(
        [(n, v) for n in sizes for v in variants], desc="regime trainings", disable=not progress
    )
    models: dict[int, dict[str, PoseRegressor]] = {n: {} for n in sizes}
    train_sets = {}
    for n, v in bar:
        if n not in train_sets:
            frames = train_frames[:n]
            sets = _lift_both(frames, source, prior)
            train_sets[n] = {
                m: people_in_band(s, person_distances(frames), bands.train) for m, s in sets.items()
            }
        pairs = PairData.from_lifted_set(train_sets[n][VARIANTS[v]["lifting"]])
        epochs = steps_to_epochs(steps, len(pairs), base.batch_size)
        cfg = with_overrides(
            base,
            variant=v,
            width=width,
            epochs=epochs,
            lr_halve_every=max(1, epochs // 4),
            seed=seed,
            setting="regimes",
        )
        models[n][v] = train_regressor(cfg, pairs, progress=False)[0]
    n_pairs = {n: len(PairData.from_lifted_set(train_sets[n]["prior"])) for n in sizes}
    return models, n_pairs


def _score(
    result: RegimeResult,
    regime: str,
    n: int,
    n_pairs: int,
    models: dict[str, PoseRegressor],
    sets: dict[str, LiftedSet],
    baseline: bool,
) -> None:
    """Add the tables and rows of one (regime, training size) cell to ``result``."""
    tables = variant_tables(models, sets, baseline=baseline)
    result.part_tables[(regime, n)] = tables
    for label, t in tables.items():
        key = next((v for v in models if VARIANT_LABELS[v] == label), None)
        ls = sets[VARIANTS[key]["lifting"]] if key else sets["prior"]
        poses = None if key is None else predict_lifted_set(models[key], ls)
        result.rows.append(
            {
                "regime": regime,
                "n_frames": n,
                "n_pairs": n_pairs,
                "method": label,
                "mAP": float(t.mAP),
                "mMPJPE": _mmpjpe(ls, poses),
            }
        )

"""Synthetic experiments: training and test material drawn from :mod:`rposelib.synth`.

The method's modules (:mod:`rposelib.pose2d`, :mod:`rposelib.pose3d`) take
frames and never import the generator; this module is where the synthetic
world meets them:

* 2D training: :func:`parse_synth_spec` and :func:`synth_frames` (the
  ``--synth itop:2000,panoptic:1000`` frames of ``rpose train2d``);
* the limb prior: :func:`fit_synthetic` (``rpose prior``);
* 3D training: :func:`synth_chunks` and :func:`synth_lifted_sets` (lifted
  pairs of freshly generated frames), :data:`SPLIT_SEEDS`, :class:`Experiment`
  and :func:`prepare_synth_experiment` (train / val / test sets, the prior fitted
  on the training split, the 2D source).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rposelib import synth
from rposelib.config import BUILD_DIR
from rposelib.errors import ConfigError
from rposelib.frames import Frame
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.pairs import (
    PAIRS_VERSION,
    KeypointSource,
    LiftedSet,
    build_lifted_set,
    cache_key,
    code_fingerprint,
    fit_prior_from_frames,
    make_source,
    prior_fingerprint,
)
from rposelib.pose3d.prior import LimbPrior, shipped_prior
from rposelib.pose3d.regressor import VARIANTS
from rposelib.pose3d.train import PairData
from rposelib.synth import generate
from rposelib.synth.generate import parallel_frames


def parse_synth_spec(spec: str) -> list[tuple[str, int]]:
    """Parse ``"itop:2000,panoptic:1000"`` into ``[("itop", 2000), ("panoptic", 1000)]``."""
    items: list[tuple[str, int]] = []
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        name, _, n = part.partition(":")
        try:
            count = int(n)
        except ValueError:
            raise ConfigError(
                f"bad --synth item {part!r}; expected PRESET:N, e.g. itop:2000"
            ) from None
        if count < 1:
            raise ConfigError(f"bad --synth item {part!r}: N must be >= 1")
        items.append((name.strip(), count))
    if not items:
        raise ConfigError(f"empty --synth spec {spec!r}; expected e.g. itop:2000,panoptic:1000")
    return items


def synth_frames(
    preset: str, n_frames: int, seed: int, progress: bool = True, workers: int = 1
) -> Iterable[Frame]:
    """Stream ``n_frames`` synthetic frames of ``preset`` (frame ``i`` depends on ``(seed, i)``).

    A generator over :func:`rposelib.synth.iter_frames`, so a large training
    set never sits in memory as full frames. With ``workers > 1`` the frames
    are rendered by that many processes (:func:`rposelib.synth.generate.parallel_frames`):
    the same frames in the same order, only sooner on a CPU with as many cores.
    """
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    it = parallel_frames(preset, n_frames, seed, workers)  # one worker: in this process
    yield from tqdm(it, total=n_frames, desc=f"synth {preset}", disable=not progress, leave=False)


def fit_synthetic(preset: str, n_frames: int, seed: int, *, mirror: bool = True) -> LimbPrior:
    """Fit a prior on the ground-truth poses of freshly generated synthetic frames.

    Args:
        preset: ``"itop"`` or ``"panoptic"`` (see :func:`rposelib.synth.generate`).
        n_frames: frames to generate.
        seed: generator seed (use one disjoint from the test sets').
        mirror: also fit on the left-right mirrored poses.
    """

    frames = generate(preset, n_frames, seed, progress=True)
    poses = np.concatenate([f.joints3d() for f in frames])
    valid = np.concatenate([f.valid() for f in frames])
    return LimbPrior.fit(
        poses,
        valid,
        mirror=mirror,
        source=f"rposelib.synth.generate({preset!r}, {n_frames}, seed={seed}) ground truth",
    )


def synth_chunks(preset: str, n_frames: int, seed: int, chunk: int = 250) -> Iterator[list[Frame]]:
    """The synthetic frames of a pair stream, chunk by chunk.

    First world: chunk ``k`` is ``rposelib.synth.generate(preset, n, seed + 7919 * k)`` with
    ``n`` up to ``chunk``. Realistic world (``itop_v2``, ``panoptic_v2``, ...): chunk ``k`` is
    frames ``k * chunk ...`` of the one stream ``(preset, seed)``, because its bodies come from
    an identity pool per seed (:func:`rposelib.synth.avatar.identity`): one seed per split
    meshes its 256 bodies once, where a seed per chunk would mesh about 160 new ones for
    every 250 frames (half a second each). :func:`synth_lifted_sets` and the benchmarks read
    the same streams.
    """

    if synth.get_preset(preset).world == 2:
        for start in range(0, n_frames, chunk):
            yield list(synth.iter_frames(preset, min(chunk, n_frames - start), seed, start))
        return
    for k in range((n_frames + chunk - 1) // chunk):
        yield synth.generate(preset, min(chunk, n_frames - k * chunk), seed + 7919 * k)


def synth_lifted_sets(
    preset: str,
    n_frames: int,
    seed: int,
    source: KeypointSource,
    prior: Any,
    modes: Sequence[str] = ("prior", "dummy"),
    cache_dir: str | os.PathLike | None = None,
    chunk: int = 250,
    progress: bool = True,
    lift_options: LiftOptions | dict[str, Any] | None = None,
) -> dict[str, LiftedSet]:
    """Generate synthetic frames chunk by chunk, detect once, lift in every mode, cache.

    Frames of chunk ``k`` come from ``rposelib.synth.generate(preset, n, seed + 7919 * k)``
    and are dropped once lifted, so memory stays bounded. Each mode's set is cached as
    ``<cache_dir>/<preset>-<mode>-<n_frames>-<hash>.npz``; the hash covers the code
    (:func:`code_fingerprint`), the preset,
    frame count, seed, chunk size, the source's config, the prior, the lifting options
    (``lift_options``, see :func:`build_lifted_set`) and the mode.

    Returns:
        mode -> :class:`LiftedSet`.
    """

    opts = LiftOptions.coerce(lift_options).as_kwargs()
    base = {
        "code": code_fingerprint(),
        "synth": preset,
        "n_frames": n_frames,
        "seed": seed,
        "chunk": chunk,
        "source": source.config(),
        "prior": prior_fingerprint(prior),
        "lift_options": opts,
    }

    def cache_path(m: str) -> Path | None:
        if cache_dir is None:
            return None
        key = cache_key({"version": PAIRS_VERSION, **base, "mode": m})
        return Path(cache_dir) / f"{preset}-{m}-{n_frames}-{key}.npz"

    paths = {m: cache_path(m) for m in modes}
    out: dict[str, LiftedSet] = {}
    for m, p in paths.items():
        if p is not None and p.is_file():
            out[m] = LiftedSet.load(p)
    todo = [m for m in modes if m not in out]
    if not todo:
        return out
    parts: dict[str, list[LiftedSet]] = {m: [] for m in todo}
    bar = tqdm(
        total=n_frames,
        desc=f"{preset} pairs {'+'.join(todo)}",
        unit="frame",
        disable=not progress,
    )
    for frames in synth_chunks(preset, n_frames, seed, chunk):
        kps = source(frames)
        for m in todo:
            parts[m].append(
                build_lifted_set(
                    frames, source, prior, m, progress=False, keypoints=kps, lift_options=opts
                )
            )
        bar.update(len(frames))
    bar.close()
    for m in todo:
        ls = LiftedSet.concatenate(parts[m])
        ls.info["key"] = {"version": PAIRS_VERSION, **base, "mode": m}
        if paths[m] is not None:
            ls.save(paths[m])
        out[m] = ls
    return out


#: Offsets added to the experiment seed for the synthetic splits (chunk k of a split adds
#: another 7919 k, see :func:`rposelib.pose3d.pairs.synth_lifted_sets`).
SPLIT_SEEDS: dict[str, int] = {"train": 11, "val": 12, "test": 13}


@dataclass
class Experiment:
    """Lifted sets of one experiment, per split and lifting mode.

    Attributes:
        prior: the limb prior (fitted on ground-truth training poses).
        source: the keypoint source's name.
        train, val, test: mode (``"prior"``, ``"dummy"``) -> LiftedSet.
        lift_options: keyword arguments of :func:`rposelib.pose3d.lifting.lift` the sets were
            lifted with (recorded with the regressors trained on them).
    """

    prior: Any
    source: str
    train: dict[str, Any]
    val: dict[str, Any]
    test: dict[str, Any]
    lift_options: dict[str, Any] = field(default_factory=dict)

    def pairs(self, split: str, variant: str) -> PairData:
        """Training pairs of ``split`` for ``variant`` (its lifting mode)."""
        return PairData.from_lifted_set(getattr(self, split)[VARIANTS[variant]["lifting"]])


def fit_synth_prior(
    preset: str, n_frames: int, seed: int, cache_dir: str | os.PathLike | None = None
) -> Any:
    """Limb prior fitted on the ground truth of ``synth.generate(preset, n_frames, seed)``."""

    path = None
    if cache_dir is not None:
        path = Path(cache_dir) / f"prior-{preset}-{n_frames}-{seed}.npz"
        if path.is_file():
            return LimbPrior.load(path)
    prior = fit_prior_from_frames(synth.generate(preset, n_frames, seed))
    if path is not None:
        prior.save(path)
    return prior


def prepare_synth_experiment(
    preset: str = "itop",
    n_train: int = 6000,
    n_val: int = 500,
    n_test: int = 1000,
    seed: int = 0,
    source: Any = None,
    cache_dir: str | os.PathLike | None = None,
    modes: tuple[str, ...] = ("prior", "dummy"),
    n_prior: int = 500,
    progress: bool = True,
    prior: Any = None,
    lift_options: LiftOptions | dict[str, Any] | None = None,
) -> Experiment:
    """Generate, detect, lift and cache the synthetic train / val / test sets.

    Seeds: train ``seed + 11``, val ``seed + 12``, test ``seed + 13`` (:data:`SPLIT_SEEDS`;
    streams of ``rposelib.synth`` disjoint from each other and from the embedded tiny sets,
    which use seeds 1-4). The limb prior is ``prior`` if given, else the shipped
    prior of the preset's name (:func:`~rposelib.pose3d.prior.shipped_prior`, the one the
    pipeline uses: ``panoptic_v2`` lifts with the ITOP-anatomy ``panoptic_synth.npz``, as
    its detector's landmarks follow ITOP's), else one fitted on ``n_prior`` frames of seed
    ``seed + 100`` (e.g. ``itop_v2``). ``lift_options`` say how
    to lift (:class:`~rposelib.pose3d.lifting.LiftOptions`; None = ``LiftOptions()``,
    ``LiftOptions.plain()`` = the paper's plain lifting). Cached under ``cache_dir`` (default
    ``build/pairs``) keyed by every input, so a second call is a load.
    """

    cache = Path(cache_dir) if cache_dir is not None else BUILD_DIR / "pairs"
    source = source if source is not None else make_source("auto")
    if prior is None:
        prior = shipped_prior(preset)
    if prior is None:
        prior = fit_synth_prior(preset, n_prior, seed + 100, cache)
    opts = LiftOptions.coerce(lift_options).as_kwargs()
    kw = dict(
        source=source,
        prior=prior,
        modes=modes,
        cache_dir=cache,
        progress=progress,
        lift_options=opts,
    )
    return Experiment(
        prior=prior,
        source=source.name,
        train=synth_lifted_sets(preset, n_train, seed + SPLIT_SEEDS["train"], **kw),
        val=synth_lifted_sets(preset, n_val, seed + SPLIT_SEEDS["val"], **kw),
        test=synth_lifted_sets(preset, n_test, seed + SPLIT_SEEDS["test"], **kw),
        lift_options=opts,
    )

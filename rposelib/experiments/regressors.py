"""Training, evaluating and shipping the regressors of Section III (Table 2).

What ``rpose train3d``, ``rpose evaluate`` and ``rpose ship-regressors`` do,
as functions:

* :func:`train_synthetic_regressors` generates the synthetic training frames,
  runs the 2D keypoint source on them (the pretrained detector when
  ``data/pose2d/mpm*.pt`` exists, else noisy ground truth), lifts them with and
  without the limb prior, caches the pairs and trains the variants (compact CPU
  setting by default, the paper's with ``paper=True``); checkpoints go to
  ``<out>/<setting>-<variant>.pt`` beside the fitted ``prior.npz``.
* :func:`evaluate_regressors` prints the Table 2 analogue (AP@10cm and MPJPE per
  body part, their means) for the lifted-only baseline and every variant found,
  on the synthetic test stream, the embedded tiny test set, or ITOP files.
* :func:`ship_regressors` writes slim int8 (or float16) copies to ``data/regressor/``.

Under ``torchrun`` (:mod:`rposelib.distributed`) the training functions join the
process group; in :func:`train_synthetic_regressors` rank 0 makes (and caches) the
pairs first and the other ranks read its cache; only rank 0 prints and writes files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from rposelib import distributed
from rposelib.checkpoints import load_checkpoint
from rposelib.config import BUILD_DIR, is_smoke, torch_device
from rposelib.datasets.itop import ITOPDataset, itop_paths
from rposelib.datasets.shards import TINY_DATASETS, frames_from_spec, load_tiny
from rposelib.errors import ConfigError
from rposelib.experiments.synthetic import SPLIT_SEEDS, prepare_synth_experiment, synth_lifted_sets
from rposelib.metrics import tables_to_markdown
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.pairs import (
    LiftedSet,
    build_lifted_set,
    cached_lifted_set,
    frames_fingerprint,
    make_source,
    source_for,
)
from rposelib.pose3d.prior import SHIPPED_PRIORS, LimbPrior, shipped_prior_path
from rposelib.pose3d.regressor import SHIPPED_DIR, VARIANT_LABELS, VARIANTS, load_variants
from rposelib.pose3d.train import (
    COMPACT,
    PAPER,
    PairData,
    strip_training_state,
    train_regressor,
    train_variants,
    variant_tables,
    with_overrides,
)
from rposelib.synth import get_preset

__all__ = [
    "DEFAULT_OUT",
    "select_variants",
    "lift_options_of",
    "format_tables",
    "train_synthetic_regressors",
    "evaluate_regressors",
    "ship_regressors",
    "shipped_setting",
    "check_mix",
    "SHIP_PRECISIONS",
    "regressor_files",
    "finetune_regressors",
]

#: Where ``rpose train3d`` writes its checkpoints by default.
DEFAULT_OUT = BUILD_DIR / "regressor"


def select_variants(names: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Variant names, ``"all"`` (or none) = every variant of :data:`VARIANTS`."""
    if not names or "all" in names:
        return tuple(VARIANTS)
    bad = [n for n in names if n not in VARIANTS]
    if bad:
        raise ConfigError(f"unknown variant(s) {bad}; expected {list(VARIANTS)} or all")
    return tuple(dict.fromkeys(names))


def lift_options_of(infos: dict[str, dict]) -> LiftOptions:
    """The lifting options the loaded regressors were trained with (one set for all).

    Checkpoints written before the options were recorded were trained on plain lifting.
    """
    found = {LiftOptions.from_record(i.get("lift_options")) for i in infos.values()}
    if len(found) > 1:
        raise ConfigError(
            "the regressors were trained on pairs lifted with different options: "
            + "; ".join(f"{v}: {i.get('lift_options') or {}}" for v, i in infos.items())
        )
    return next(iter(found)) if found else LiftOptions.plain()


def format_tables(tables: dict, title: str) -> str:
    """The Table 2 analogue as Markdown: AP@10cm and MPJPE per part of every row."""
    return (
        f"### Table 2 analogue ({title})\n\n"
        + tables_to_markdown(tables, "ap")
        + "\n"
        + tables_to_markdown(tables, "mpjpe")
    )


def train_synthetic_regressors(
    variants: tuple[str, ...] | list[str] = ("all",),
    *,
    preset: str = "itop",
    seed: int = 0,
    paper: bool = False,
    overrides: dict[str, Any] | None = None,
    n_train: int | None = None,
    n_val: int = 500,
    n_test: int = 1000,
    keypoints: str = "auto",
    detector: str | None = None,
    lift_options: LiftOptions | None = None,
    prior: str | Path | None = None,
    cache: str | Path = BUILD_DIR / "pairs",
    out: str | Path = DEFAULT_OUT,
    resume: bool = True,
    smoke: bool = False,
    device: str = "cpu",
    threads: int | None = 1,
    mix: Sequence[tuple[str, int]] = (),
) -> str:
    """Train the regressor variants on synthetic pairs; returns the test tables as Markdown.

    Args:
        variants: names from :data:`VARIANTS`, or ``("all",)``.
        preset: ``"itop"`` or ``"panoptic"``.
        seed: seed of the data and of the training.
        paper: the paper's setting (width 2048, 200 epochs) instead of the compact one.
        overrides: :class:`rposelib.pose3d.train.TrainConfig` fields to change
            (None values are ignored).
        n_train, n_val, n_test: synthetic frames per split (``n_train`` None = 8000).
        keypoints: 2D source, ``"auto"``, ``"detector"`` or ``"gt"``.
        detector: a 2D detector checkpoint (default: the shipped one).
        lift_options: how to lift (None = ``LiftOptions()``).
        prior: limb prior file (``.npz``) the pairs are lifted and filled with (None = the
            shipped prior of the preset's name, :func:`~rposelib.pose3d.prior.shipped_prior`,
            else one fitted on the preset's labels).
        cache: pair cache folder.
        out: checkpoint folder.
        resume: continue from checkpoints already in ``out``.
        smoke: tiny data and epochs (also when the smoke switch is on).
        device: torch device to train on.
        threads: torch threads (None or 0 = torch's default).
        mix: ``(preset, frames)`` pairs of further training frames from other presets
            (e.g. ``[("itop", 8000)]`` beside ``preset="itop_v2"``), made with the same 2D
            source, prior and lifting (training seed of each preset's stream, cached alike)
            and pooled with the preset's own; validation and test stay on ``preset``.
            Recorded in the checkpoints' ``trained_on["mix"]``.
    """
    mix = check_mix(mix, preset)
    dev = torch_device(device)  # fail before any frame is made
    with distributed.session(dev) as where:
        if threads:
            torch.set_num_threads(threads)
        smoke = smoke or is_smoke()
        base = with_overrides(PAPER if paper else COMPACT, seed=seed, **(overrides or {}))
        if smoke:
            base = with_overrides(
                base,
                epochs=min(base.epochs, 2),
                width=min(base.width, 64),
                lr_halve_every=1,
                setting=f"{base.setting}-smoke",
            )
        n_train = n_train if n_train else (200 if smoke else 8000)
        n_val = 50 if smoke else n_val
        n_test = 50 if smoke else n_test
        source = make_source(keypoints, detector, seed=seed)
        distributed.main_print(
            f"2D keypoints from: {source.name}; setting {base.setting}: width {base.width}, "
            f"{base.num_blocks} blocks, {base.epochs} epochs, lr halved every "
            f"{base.lr_halve_every}{', mirror augmentation' if base.mirror else ''}"
        )
        with distributed.main_first():  # rank 0 makes and caches the pairs, the others read them
            exp = prepare_synth_experiment(
                preset,
                n_train,
                n_val,
                n_test,
                seed,
                source,
                cache,
                lift_options=lift_options,
                prior=None if prior is None else LimbPrior.load(prior),
            )
            if smoke:
                mix = [(p, min(n, 50)) for p, n in mix]
            for other, n in mix:
                extra = synth_lifted_sets(
                    other,
                    n,
                    seed + SPLIT_SEEDS["train"],
                    source,
                    exp.prior,
                    modes=tuple(exp.train),
                    cache_dir=cache,
                    lift_options=exp.lift_options,
                )
                for m, own in exp.train.items():
                    pooled = LiftedSet.concatenate([own, extra[m]])
                    # the key checkpoints resume by covers every part of the pool
                    pooled.info["key"] = {"pooled": [own.info.get("key"), extra[m].info.get("key")]}
                    exp.train[m] = pooled
        if mix:
            others = ", ".join(f"{n} {p}" for p, n in mix)
            distributed.main_print(f"training frames: {n_train} {preset} + {others}")
        distributed.main_print(f"lifting: {LiftOptions.from_record(exp.lift_options).describe()}")
        out = Path(out)
        if where.is_main:
            out.mkdir(parents=True, exist_ok=True)
            exp.prior.save(out / "prior.npz")
        res = train_variants(
            exp,
            select_variants(list(variants)),
            base,
            out,
            resume=resume,
            trained_on={
                "preset": preset,
                "seed": seed,
                "n_train_frames": n_train,
                **({"mix": [[p, n] for p, n in mix]} if mix else {}),
            },
            device=dev,
        )
        for v, (_, hist) in res.items():
            h = hist[-1]
            distributed.main_print(
                f"{VARIANT_LABELS[v]:8s} epoch {int(h['epoch'])}: train loss {h['train_loss']:.4f}"
                f", val MPJPE {h.get('val_mpjpe_cm', float('nan')):.2f} cm, val AP@10cm "
                f"{h.get('val_ap10', float('nan')):.2f}"
            )
        if not where.is_main:
            return ""
        tables = variant_tables({v: m for v, (m, _) in res.items()}, exp.test)
        text = format_tables(
            tables,
            f"test: synthetic {preset}, {n_test} frames, seed {seed + SPLIT_SEEDS['test']}"
            f", 2D source {source.name}",
        )
        distributed.main_print(text)
        distributed.main_print(f"checkpoints in {out}")
        return text


def check_mix(mix: Sequence[tuple[str, int]], preset: str) -> list[tuple[str, int]]:
    """``train_synthetic_regressors``' ``mix``, checked: known presets other than ``preset``,
    each once, with a positive frame count and ``preset``'s joint definition.

    Raises:
        ConfigError: naming the bad entry.
    """
    out: list[tuple[str, int]] = []
    ours = get_preset(preset).joints
    for item in mix:
        if not (isinstance(item, tuple | list) and len(item) == 2):
            raise ConfigError(f"mix entry {item!r}: expected (preset, frames)")
        name, n = str(item[0]), item[1]
        theirs = get_preset(name).joints  # ConfigError for an unknown preset
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"mix entry {item!r}: frames must be a positive integer")
        if name == preset or name in [p for p, _ in out]:
            raise ConfigError(
                f"mix entry {item!r}: {name!r} is the trained preset or appears twice"
            )
        if ours != theirs:
            raise ConfigError(
                f"mix entry {item!r}: {name!r} labels {theirs} joints, {preset!r} {ours} "
                "joints; a pool must share one joint definition"
            )
        out.append((name, n))
    return out


def shipped_setting(preset: str) -> str:
    """The shipped regressor setting (``data/regressor/<setting>_<variant>.pt``) of a preset.

    The preset's own when it has shipped regressors (:data:`SHIPPED_PRIORS`: ``itop``,
    ``panoptic``, ``panoptic_v2``), else its setting's (``itop_v2`` -> ``itop``).
    """
    return preset if preset in SHIPPED_PRIORS else get_preset(preset).setting


def evaluate_regressors(
    *,
    checkpoints: str | Path | None = None,
    setting: str = "compact",
    preset: str = "itop",
    seed: int = 0,
    keypoints: str = "auto",
    detector: str | None = None,
    n_test: int = 1000,
    tiny: bool = False,
    itop: str | Path | None = None,
    max_frames: int | None = None,
    cache: str | Path = BUILD_DIR / "pairs",
) -> str:
    """The Table 2 analogue of every regressor found, as Markdown (also printed).

    Args:
        checkpoints: folder with ``<setting>-<variant>.pt`` [and ``prior.npz``]
            (default ``build/regressor`` if it has them, else the shipped
            ``data/regressor/<preset>_<variant>.pt``).
        setting: checkpoint prefix (``compact``, ``paper``).
        preset: a synthetic preset (``"itop"``, ``"panoptic"``, ``"panoptic_v2"``, ...);
            :func:`shipped_setting` names the shipped files, prior and tiny test set used
            by default (``itop_v2`` uses the ``itop`` ones).
        seed: seed of the synthetic test stream (as in training).
        keypoints, detector: the 2D source (``"auto"`` = the one the models were trained with).
        n_test: synthetic test frames.
        tiny: the embedded tiny test set instead.
        itop: folder with the ITOP side-view test ``.h5`` files instead.
        max_frames: limit of ITOP frames.
        cache: pair cache folder.
    """
    kind = shipped_setting(preset)  # the shipped files' prefix
    if checkpoints:
        folder = Path(checkpoints)
    elif any(DEFAULT_OUT.glob(f"{setting}-*.pt")):
        folder = DEFAULT_OUT
    else:
        folder, setting = SHIPPED_DIR, kind
    models, infos = load_variants(folder, setting)
    if not models:
        models, infos = load_variants(folder, kind)
    if not models:
        raise ConfigError(
            f"no {setting}-<variant>.pt / {kind}_<variant>.pt regressor checkpoints in "
            f"{folder}; train them with `rpose train3d`"
        )
    prior_path = folder / "prior.npz"
    if not prior_path.is_file():
        prior_path = shipped_prior_path(kind)
    prior = LimbPrior.load(prior_path)
    if keypoints == "auto" and not detector:
        # the 2D source the models were trained with
        source = source_for(next(iter(infos.values())), seed=seed)
    else:
        source = make_source(keypoints, detector, seed=seed)
    modes = tuple(sorted({VARIANTS[v]["lifting"] for v in models} | {"prior"}))
    opts = lift_options_of(infos)  # lift as the regressors' training pairs were
    if itop or tiny:
        if itop:
            ds = ITOPDataset(*itop_paths(itop, split="test", view="side"))
            n = len(ds) if not max_frames else min(max_frames, len(ds))
            frames = [ds[i] for i in range(n)]
            title = f"ITOP side test ({n} frames) from {itop}"
        else:
            if f"{kind}_test" not in TINY_DATASETS:
                raise ConfigError(
                    f"no embedded tiny test set has the {kind} regressors' joints (the tiny "
                    "sets are labelled with the first world's ITOP anatomy); evaluate them on "
                    f"the synthetic {preset} test stream (without --tiny)"
                )
            frames = load_tiny(f"{kind}_test")
            title = f"embedded tiny {kind}_test ({len(frames)} frames)"
        key = {
            "frames": frames_fingerprint(frames),
            "source": source.config(),
            "prior": str(prior_path),
            "lift_options": opts.as_kwargs(),
        }
        sets = {
            m: cached_lifted_set(
                cache,
                {**key, "mode": m},
                lambda m=m: build_lifted_set(frames, source, prior, m, lift_options=opts),
                label=f"eval-{m}",
            )[0]
            for m in modes
        }
    else:
        n_test = 50 if is_smoke() else n_test
        # the test stream of prepare_synth_experiment, lifted with the prior the
        # models were trained with
        sets = synth_lifted_sets(
            preset,
            n_test,
            seed + SPLIT_SEEDS["test"],
            source,
            prior,
            modes=modes,
            cache_dir=cache,
            lift_options=opts,
        )
        title = f"synthetic {preset} test, {n_test} frames, seed {seed + SPLIT_SEEDS['test']}"
    tables = variant_tables(models, sets)
    text = format_tables(
        tables, f"{title}; 2D source {source.name}; lifting {opts.describe()}; models {folder}"
    )
    print(text)
    return text


#: How ``rpose ship-regressors`` may store the Linear weights.
SHIP_PRECISIONS = ("int8", "float16")


def ship_regressors(
    src: str | Path = DEFAULT_OUT,
    dst: str | Path = SHIPPED_DIR,
    setting: str = "compact",
    preset: str = "itop",
    precision: str = "int8",
) -> list[Path]:
    """Write slim copies of ``src/<setting>-<v>.pt`` as ``dst/<preset>_<v>.pt``.

    Args:
        precision: ``"int8"`` (one scale per weight row, a quarter of float32) or
            ``"float16"`` (half); see :func:`~rposelib.pose3d.train.strip_training_state`.
    """
    if precision not in SHIP_PRECISIONS:
        raise ConfigError(f"precision must be one of {SHIP_PRECISIONS}, got {precision!r}")
    src, dst = Path(src), Path(dst)
    dst.mkdir(parents=True, exist_ok=True)
    written = []
    for v in VARIANTS:
        p = src / f"{setting}-{v}.pt"
        if p.is_file():
            out = dst / f"{preset}_{v}.pt"
            strip_training_state(p, out, half=precision == "float16", int8=precision == "int8")
            print(f"{p} -> {out} ({precision}, {out.stat().st_size / 1e6:.2f} MB)")
            written.append(out)
    return written


def regressor_files(folder: str | Path, setting: str = "itop") -> tuple[dict[str, Path], Path]:
    """The regressor checkpoints of a folder and their prior.

    ``compact-<variant>.pt`` (``rpose train3d``'s naming) or ``<setting>_<variant>.pt``
    (``data/regressor``'s); the prior is ``prior.npz`` beside them, else the shipped
    shipped prior of the setting (:func:`~rposelib.pose3d.prior.shipped_prior_path`).

    Returns:
        ``(variant -> path, prior path)``.
    """
    folder = Path(folder)
    found: dict[str, Path] = {}
    for v in VARIANTS:
        for name in (f"compact-{v}.pt", f"{setting}_{v}.pt"):
            if (folder / name).is_file():
                found[v] = folder / name
                break
    prior = folder / "prior.npz"
    return found, prior if prior.is_file() else shipped_prior_path(setting)


def finetune_regressors(
    init: str | Path,
    data: list[str] | tuple[str, ...],
    *,
    val: list[str] | tuple[str, ...] = (),
    variants: tuple[str, ...] | list[str] = ("all",),
    setting: str = "itop",
    detector: str | None = None,
    epochs: int = 20,
    lr: float = 2e-4,
    lr_halve_every: int = 8,
    batch_size: int = 64,
    mirror: bool = True,
    seed: int = 0,
    out: str | Path = BUILD_DIR / "regressor" / "finetuned",
    threads: int | None = 1,
    device: str = "cpu",
) -> dict[str, Path]:
    """Fine-tune regressors on the frames of any reader (``rpose train3d --init``).

    The frames (:func:`rposelib.datasets.shards.frames_from_spec` specs: shard folders,
    tiny sets, UTD-MHAD files or folders, mapped ``.npz``, with ``#subjects=`` /
    ``#frames=`` filters) are detected with ``detector`` (default the shipped MPM),
    lifted as the init regressors' pairs were (their recorded lifting options, their
    prior) and matched to the labels; each variant then trains from its init
    checkpoint (network and standardisation kept) for ``epochs`` at ``lr``.

    Args:
        init: folder of the regressors to start from (see :func:`regressor_files`).
        data: training frame specs.
        val: validation frame specs (printed each epoch; none = no validation).
        variants: variants to fine-tune (``("all",)`` = every one found in ``init``).
        setting: file prefix of shipped regressors and of the fallback prior.
        detector: 2D detector checkpoint.
        epochs, lr, lr_halve_every, batch_size, mirror, seed: the training.
        out: folder of the fine-tuned ``compact-<variant>.pt`` (and ``prior.npz``).
        threads: torch threads (None or 0 = torch's default).
        device: torch device to train on.

    Returns:
        variant -> written checkpoint.
    """
    dev = torch_device(device)
    with distributed.session(dev) as where:
        if threads:
            torch.set_num_threads(threads)
        paths, prior_path = regressor_files(init, setting)
        wanted = select_variants(list(variants))
        paths = {v: p for v, p in paths.items() if v in wanted}
        if not paths:
            raise ConfigError(
                f"no regressor checkpoints for {list(wanted)} in {init} (compact-<variant>.pt or "
                f"{setting}_<variant>.pt)"
            )
        if not data:
            raise ConfigError("train3d --init needs --data: the frames to fine-tune on")
        prior = LimbPrior.load(prior_path)
        infos = {
            v: dict(load_checkpoint(p, kind="regressor").get("trained_on") or {})
            for v, p in paths.items()
        }
        opts = lift_options_of(infos)
        source = make_source("detector", detector, seed=seed)
        frames = [f for spec in data for f in frames_from_spec(spec)]
        val_frames = [f for spec in val for f in frames_from_spec(spec)]
        modes = sorted({VARIANTS[v]["lifting"] for v in paths})
        kps = source(frames)
        vkps = source(val_frames) if val_frames else None
        sets = {
            m: build_lifted_set(
                frames, source, prior, m, progress=False, keypoints=kps, lift_options=opts
            )
            for m in modes
        }
        vsets = (
            {
                m: build_lifted_set(
                    val_frames, source, prior, m, progress=False, keypoints=vkps, lift_options=opts
                )
                for m in modes
            }
            if val_frames
            else {}
        )
        out = Path(out)
        if where.is_main:
            out.mkdir(parents=True, exist_ok=True)
            prior.save(out / "prior.npz")
        written = {}
        for v, p in paths.items():
            mode = VARIANTS[v]["lifting"]
            train = PairData.from_lifted_set(sets[mode])
            vpairs = PairData.from_lifted_set(vsets[mode]) if vsets else None
            cfg = with_overrides(
                COMPACT,
                variant=v,
                epochs=epochs,
                lr=lr,
                lr_halve_every=lr_halve_every,
                batch_size=min(batch_size, max(len(train) // 2, 2)),
                mirror=mirror,
                seed=seed,
            )
            prov = dict(infos[v])
            prov.update(
                {
                    "finetuned_from": str(p),
                    "finetune_data": list(data),
                    "finetune_frames": len(frames),
                    "n_train_pairs": len(train),
                    "source": source.name,
                    "lift_options": opts.as_kwargs(),
                }
            )
            ck = out / f"compact-{v}.pt"
            _, hist = train_regressor(
                cfg,
                train,
                vpairs,
                checkpoint=ck,
                trained_on=prov,
                progress=False,
                device=dev,
                init=p,
            )
            h = hist[-1]
            distributed.main_print(
                f"{VARIANT_LABELS[v]:8s} fine-tuned {epochs} epochs on {len(train)} pairs of "
                f"{len(frames)} frames: train loss {h['train_loss']:.4f}"
                + (f", val AP@10cm {h['val_ap10']:.2f}" if "val_ap10" in h else "")
            )
            written[v] = ck
        return written

"""``rpose train3d`` and ``rpose evaluate``: the regressors of Section III and Table 2.

``rpose train3d --variant rpose|rpose_conf|rpose_noprior|creg|all`` generates the
synthetic training frames (``rposelib.synth``), runs the 2D keypoint source on
them (the pretrained detector when ``data/pose2d/mpm*.pt`` exists, else noisy
ground truth; ``--keypoints``), lifts them with and without the limb prior
(readings farther than ``--max-gap`` metres from the person's depth count as holes;
``--max-gap 0`` is the paper's plain lifting),
caches the pairs in ``build/pairs/`` and trains the variants (compact CPU
setting by default, ``--paper`` for the paper's). Checkpoints go to
``build/regressor/<setting>-<variant>.pt`` beside the fitted ``prior.npz``.

``rpose evaluate`` prints the Table 2 analogue (AP@10cm and MPJPE per body
part, their means) for the lifted-only baseline and every variant found, on
the itop-like synthetic test set, the embedded tiny test set, or ITOP files.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rposelib.config import BUILD_DIR, DATA_DIR, is_smoke, torch_device
from rposelib.errors import ConfigError
from rposelib.regressor import VARIANT_LABELS, VARIANTS
from rposelib.train3d import SPLIT_SEEDS

#: Where the shipped compact checkpoints live.
SHIPPED_DIR = DATA_DIR / "regressor"
DEFAULT_OUT = BUILD_DIR / "regressor"


def _variants(names: list[str]) -> tuple[str, ...]:
    if not names or "all" in names:
        return tuple(VARIANTS)
    bad = [n for n in names if n not in VARIANTS]
    if bad:
        raise ConfigError(f"unknown variant(s) {bad}; expected {list(VARIANTS)} or all")
    return tuple(dict.fromkeys(names))


def _add_data_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--keypoints",
        choices=("auto", "detector", "gt"),
        default="auto",
        help="2D source: pretrained detector, noisy ground truth, or auto (detector "
        "if data/pose2d/mpm*.pt exists)",
    )
    p.add_argument("--detector", default=None, help="2D detector checkpoint")
    p.add_argument("--preset", default="itop", choices=("itop", "panoptic"))
    p.add_argument("--seed", type=int, default=0, help="seed of data and training")
    p.add_argument("--cache", default=str(BUILD_DIR / "pairs"), help="pair cache folder")


def lift_options_from_args(max_gap: float | None) -> dict | None:
    """``--max-gap`` as lifting options: None = the default, 0 = off (the paper's lifting)."""
    if max_gap is None:
        return None
    if not max_gap >= 0:
        raise ConfigError(f"--max-gap must be >= 0 metres (0 = off), got {max_gap}")
    return {} if max_gap == 0 else {"max_gap": float(max_gap)}


def _lift_options_of(infos: dict[str, dict]) -> dict:
    """The lifting options the loaded regressors were trained with (one set for all).

    Checkpoints written before the options were recorded were trained on plain lifting.
    """
    found = {repr(sorted((i.get("lift_options") or {}).items())): i for i in infos.values()}
    if len(found) > 1:
        raise ConfigError(
            "the regressors were trained on pairs lifted with different options: "
            + "; ".join(f"{v}: {i.get('lift_options') or {}}" for v, i in infos.items())
        )
    return dict(next(iter(infos.values())).get("lift_options") or {}) if infos else {}


def _train_cmd(args: argparse.Namespace) -> int:
    import torch

    from rposelib.train3d import (
        COMPACT,
        PAPER,
        make_source,
        prepare_synth_experiment,
        train_variants,
        variant_tables,
        with_overrides,
    )

    device = torch_device(args.device)  # fail before any frame is made
    if args.threads:
        torch.set_num_threads(args.threads)
    smoke = args.smoke or is_smoke()
    base = PAPER if args.paper else COMPACT
    base = with_overrides(
        base,
        width=args.width,
        num_blocks=args.blocks,
        epochs=args.epochs,
        lr_halve_every=args.lr_halve_every,
        batch_size=args.batch_size,
        dropout=args.dropout,
        seed=args.seed,
        lr=args.lr,
        loss_beta=args.loss_beta,
        mirror=args.mirror,
    )
    if smoke:
        base = with_overrides(
            base,
            epochs=min(base.epochs, 2),
            width=min(base.width, 64),
            lr_halve_every=1,
            setting=f"{base.setting}-smoke",
        )
    n_train = args.n_train if args.n_train else (200 if smoke else 8000)
    n_val = 50 if smoke else args.n_val
    n_test = 50 if smoke else args.n_test
    source = make_source(args.keypoints, args.detector, seed=args.seed)
    print(
        f"2D keypoints from: {source.name}; setting {base.setting}: width {base.width}, "
        f"{base.num_blocks} blocks, {base.epochs} epochs, lr halved every "
        f"{base.lr_halve_every}{', mirror augmentation' if base.mirror else ''}"
    )
    exp = prepare_synth_experiment(
        args.preset,
        n_train,
        n_val,
        n_test,
        args.seed,
        source,
        args.cache,
        lift_options=lift_options_from_args(args.max_gap),
    )
    print(f"lifting options: {exp.lift_options or 'none (plain lifting)'}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    exp.prior.save(out / "prior.npz")
    res = train_variants(
        exp,
        _variants(args.variant),
        base,
        out,
        resume=not args.no_resume,
        trained_on={"preset": args.preset, "seed": args.seed, "n_train_frames": n_train},
        device=device,
    )
    for v, (_, hist) in res.items():
        h = hist[-1]
        print(
            f"{VARIANT_LABELS[v]:8s} epoch {int(h['epoch'])}: train loss {h['train_loss']:.4f}"
            f", val MPJPE {h.get('val_mpjpe_cm', float('nan')):.2f} cm, val AP@10cm "
            f"{h.get('val_ap10', float('nan')):.2f}"
        )
    tables = variant_tables({v: m for v, (m, _) in res.items()}, exp.test)
    _print_tables(
        tables,
        f"test: synthetic {args.preset}, {n_test} frames, seed {args.seed + SPLIT_SEEDS['test']}"
        f", 2D source {source.name}",
    )
    print(f"checkpoints in {out}")
    return 0


def _print_tables(tables: dict, title: str) -> str:
    from rposelib.metrics import tables_to_markdown

    text = (
        f"### Table 2 analogue ({title})\n\n"
        + tables_to_markdown(tables, "ap")
        + "\n"
        + tables_to_markdown(tables, "mpjpe")
    )
    print(text)
    return text


def load_variants(folder: str | Path, setting: str = "compact") -> tuple[dict, dict]:
    """Every ``<setting>-<variant>.pt`` (or ``<setting>_<variant>.pt``) regressor in ``folder``.

    Returns:
        variant -> model, and variant -> the checkpoint's ``trained_on``.
    """
    from rposelib.regressor import load_regressor

    models, infos = {}, {}
    for v in VARIANTS:
        p = Path(folder) / f"{setting}-{v}.pt"
        if not p.is_file():
            p = Path(folder) / f"{setting}_{v}.pt"  # shipped naming: data/regressor/itop_rpose.pt
        if p.is_file():
            models[v], ck = load_regressor(p, variant=v, return_checkpoint=True)
            infos[v] = ck.get("trained_on") or {}
    return models, infos


def _eval_cmd(args: argparse.Namespace) -> int:
    from rposelib.pairs import build_lifted_set, cached_lifted_set, frames_fingerprint
    from rposelib.prior import LimbPrior
    from rposelib.train3d import make_source, source_for

    setting = args.setting
    if args.checkpoints:
        folder = Path(args.checkpoints)
    elif any(DEFAULT_OUT.glob(f"{setting}-*.pt")):
        folder = DEFAULT_OUT
    else:
        folder, setting = SHIPPED_DIR, args.preset
    models, infos = load_variants(folder, setting)
    if not models:
        models, infos = load_variants(folder, args.preset)
    if not models:
        raise ConfigError(
            f"no {setting}-<variant>.pt / {args.preset}_<variant>.pt regressor checkpoints in "
            f"{folder}; train them with `rpose train3d`"
        )
    prior_path = folder / "prior.npz"
    if not prior_path.is_file():
        prior_path = DATA_DIR / "prior" / f"{args.preset}_synth.npz"
    prior = LimbPrior.load(prior_path)
    if args.keypoints == "auto" and not args.detector:
        # the 2D source the models were trained with
        source = source_for(next(iter(infos.values())), seed=args.seed)
    else:
        source = make_source(args.keypoints, args.detector, seed=args.seed)
    modes = tuple(sorted({VARIANTS[v]["lifting"] for v in models} | {"prior"}))
    lift_options = _lift_options_of(infos)  # lift as the regressors' training pairs were
    if args.itop or args.tiny:
        if args.itop:
            from rposelib.datasets.itop import ITOPDataset, itop_paths

            ds = ITOPDataset(*itop_paths(args.itop, split="test", view="side"))
            n = len(ds) if not args.max_frames else min(args.max_frames, len(ds))
            frames = [ds[i] for i in range(n)]
            title = f"ITOP side test ({n} frames) from {args.itop}"
        else:
            from rposelib.datasets.shards import load_tiny

            frames = load_tiny("itop_test" if args.preset == "itop" else "panoptic_test")
            title = f"embedded tiny {args.preset}_test ({len(frames)} frames)"
        key = {
            "frames": frames_fingerprint(frames),
            "source": source.config(),
            "prior": str(prior_path),
            "lift_options": lift_options,
        }
        sets = {
            m: cached_lifted_set(
                args.cache,
                {**key, "mode": m},
                lambda m=m: build_lifted_set(frames, source, prior, m, lift_options=lift_options),
                label=f"eval-{m}",
            )[0]
            for m in modes
        }
    else:
        from rposelib.pairs import synth_lifted_sets

        n_test = 50 if is_smoke() else args.n_test
        # the test stream of prepare_synth_experiment, lifted with the prior the
        # models were trained with
        sets = synth_lifted_sets(
            args.preset,
            n_test,
            args.seed + SPLIT_SEEDS["test"],
            source,
            prior,
            modes=modes,
            cache_dir=args.cache,
            lift_options=lift_options,
        )
        title = (
            f"synthetic {args.preset} test, {n_test} frames, seed {args.seed + SPLIT_SEEDS['test']}"
        )
    from rposelib.train3d import variant_tables

    tables = variant_tables(models, sets)
    text = _print_tables(
        tables,
        f"{title}; 2D source {source.name}; lifting {lift_options or 'plain'}; models {folder}",
    )
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0


def _ship_cmd(args: argparse.Namespace) -> int:
    """Copy slim float16 checkpoints of a training folder to ``data/regressor/<preset>_<v>.pt``."""
    from rposelib.train3d import strip_training_state

    src, dst = Path(args.src), Path(args.dst)
    dst.mkdir(parents=True, exist_ok=True)
    for v in VARIANTS:
        p = src / f"{args.setting}-{v}.pt"
        if p.is_file():
            out = dst / f"{args.preset}_{v}.pt"
            strip_training_state(p, out, half=True)
            print(f"{p} -> {out} ({out.stat().st_size / 1e6:.2f} MB)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``train3d`` and ``evaluate``."""
    p = sub.add_parser(
        "train3d",
        help="train the 3D regressors (R-Pose, R-Pose*, R-Pose-, C-Reg)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--variant",
        nargs="+",
        default=["all"],
        help=f"variants to train: {', '.join(VARIANTS)} or all (default)",
    )
    p.add_argument(
        "--paper",
        action="store_true",
        help="the paper's setting: width 2048, 200 epochs, lr halved every 20",
    )
    p.add_argument("--width", type=int, default=None)
    p.add_argument("--blocks", type=int, default=None)
    p.add_argument("--epochs", type=int, default=None)
    p.add_argument("--lr", type=float, default=None)
    p.add_argument("--lr-halve-every", type=int, default=None)
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--dropout", type=float, default=None)
    p.add_argument(
        "--loss-beta",
        type=float,
        default=None,
        help="smooth-L1 switch point, standardised units (default 0.05)",
    )
    p.add_argument(
        "--mirror",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="mirror augmentation: train on pairs and their mirror images (left and right "
        "swapped, camera x negated); default: the setting's",
    )
    p.add_argument(
        "--max-gap",
        type=float,
        default=None,
        help="lifting guard, metres: depth readings farther than this from the person's "
        "median depth count as holes (default 0.5; 0 = off, the paper's lifting)",
    )
    p.add_argument("--n-train", type=int, default=None, help="training frames (default 8000)")
    p.add_argument("--n-val", type=int, default=500)
    p.add_argument("--n-test", type=int, default=1000)
    p.add_argument("--out", default=str(DEFAULT_OUT), help="checkpoint folder")
    p.add_argument("--no-resume", action="store_true", help="ignore existing checkpoints")
    p.add_argument("--smoke", action="store_true", help="tiny data and epochs")
    p.add_argument("--device", default="cpu", help="torch device to train on (cpu, cuda, mps)")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (default 1: small MLP batches gain little from more, and "
        "lose a lot on a busy machine; 0 = torch's default)",
    )
    _add_data_args(p)
    p.set_defaults(func=_train_cmd)

    e = sub.add_parser("evaluate", help="print the Table 2 analogue (AP@10cm, MPJPE per part)")
    e.add_argument(
        "--checkpoints",
        default=None,
        help="folder with <setting>-<variant>.pt [and prior.npz] (default build/regressor if it "
        "has them, else the shipped data/regressor/<preset>_<variant>.pt)",
    )
    e.add_argument("--setting", default="compact", help="checkpoint prefix (compact, paper)")
    e.add_argument("--n-test", type=int, default=1000, help="synthetic test frames")
    e.add_argument("--tiny", action="store_true", help="the embedded tiny test set instead")
    e.add_argument("--itop", default=None, help="folder with the ITOP side-view test .h5 files")
    e.add_argument("--max-frames", type=int, default=None, help="limit ITOP frames")
    e.add_argument("--markdown", default=None, help="also write the tables to this file")
    _add_data_args(e)
    e.set_defaults(func=_eval_cmd)

    s = sub.add_parser("ship-regressors", help="copy slim fp16 regressor checkpoints to data/")
    s.add_argument("--src", default=str(DEFAULT_OUT))
    s.add_argument("--dst", default=str(SHIPPED_DIR))
    s.add_argument("--setting", default="compact")
    s.add_argument("--preset", default="itop", help="name prefix of the shipped files")
    s.set_defaults(func=_ship_cmd)

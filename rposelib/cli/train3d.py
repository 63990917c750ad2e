"""``rpose train3d``: train the 3D regressors (R-Pose, R-Pose*, R-Pose⁻, C-Reg) on synthetic pairs.

``rpose train3d --variant rpose|rpose_conf|rpose_noprior|creg|all`` generates the
synthetic training frames, runs the 2D keypoint source on them (the pretrained
detector when ``data/pose2d/mpm*.pt`` exists, else noisy ground truth;
``--keypoints``), lifts them with and without the limb prior (readings farther
than ``--max-gap`` metres from the person's depth count as holes; ``--max-gap off``
is the paper's plain lifting), caches the pairs in ``build/pairs/`` and trains the
variants (compact CPU setting by default, ``--paper`` for the paper's).
Checkpoints go to ``build/regressor/<setting>-<variant>.pt`` beside the fitted
``prior.npz``. The work is :func:`rposelib.experiments.regressors.train_synthetic_regressors`.
``--mix PRESET:N ...`` pools training frames of other presets with ``--preset``'s (both
worlds, e.g. ``--preset itop_v2 --mix itop:8000``); validation and test stay on ``--preset``.

Fine-tuning on real labelled frames of any reader (:func:`rposelib.experiments.regressors.
finetune_regressors`): ``--init`` names the regressors to start from, ``--data`` the frames::

    rpose train3d --init data/regressor --detector data/pose2d/mpm_synth.pt \
        --data "../shared/real/utd_mhad_s1-4.npz#subjects=1,2&frames=300" \
        --epochs 20 --out build/regressor/utd300
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rposelib.cli.args import (
    add_data_arguments,
    device,
    existing_dir,
    existing_file,
    float_in,
    frame_spec,
    int_in,
    nonnegative_int,
    output_dir,
    positive_float,
    positive_int,
)
from rposelib.cli.commands import add_command
from rposelib.errors import ConfigError, RposeError
from rposelib.experiments.regressors import (
    DEFAULT_OUT,
    finetune_regressors,
    train_synthetic_regressors,
)
from rposelib.pipeline import PIPELINE_SETTINGS
from rposelib.pose3d.lifting import MAX_LIFT_METRES, LiftOptions
from rposelib.pose3d.regressor import CONFIG_RANGES, VARIANTS
from rposelib.synth.scene import PRESETS, get_preset

__all__ = ["add_arguments", "register", "max_gap_arg"]


def max_gap_arg(text: str) -> LiftOptions:
    """``--max-gap``: metres > 0, or ``off`` (the paper's plain lifting), as LiftOptions."""
    if text.strip().lower() in ("off", "none"):
        return LiftOptions.plain()
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--max-gap takes metres > 0 or 'off', got {text!r}"
        ) from None
    if not 0 < value <= MAX_LIFT_METRES:
        raise argparse.ArgumentTypeError(
            f"--max-gap must be > 0 and <= {MAX_LIFT_METRES:g} metres, got {text!r}; pass "
            "--max-gap off for plain lifting"
        )
    return LiftOptions(max_gap=value)


def _cmd(args: argparse.Namespace) -> int:
    if args.init:
        finetune_regressors(
            args.init,
            args.data,
            val=args.val,
            variants=args.variant,
            setting=args.setting,
            detector=args.detector,
            epochs=args.epochs or 20,
            lr=args.lr or 2e-4,
            lr_halve_every=args.lr_halve_every or 8,
            batch_size=args.batch_size or 64,
            mirror=True if args.mirror is None else args.mirror,
            seed=args.seed,
            out=args.out if Path(args.out) != Path(DEFAULT_OUT) else DEFAULT_OUT / "finetuned",
            threads=args.threads,
            device=args.device,
        )
        return 0
    if args.data or args.val:
        raise ConfigError(
            "rpose train3d: --data / --val name frames to fine-tune on; they need --init DIR"
        )
    train_synthetic_regressors(
        args.variant,
        preset=args.preset,
        seed=args.seed,
        paper=args.paper,
        overrides={
            "width": args.width,
            "num_blocks": args.blocks,
            "epochs": args.epochs,
            "lr_halve_every": args.lr_halve_every,
            "batch_size": args.batch_size,
            "dropout": args.dropout,
            "lr": args.lr,
            "loss_beta": args.loss_beta,
            "mirror": args.mirror,
        },
        n_train=args.n_train,
        n_val=args.n_val,
        n_test=args.n_test,
        keypoints=args.keypoints,
        detector=args.detector,
        lift_options=args.max_gap,
        prior=args.prior,
        cache=args.cache,
        out=args.out,
        resume=not args.no_resume,
        smoke=args.smoke,
        device=args.device,
        threads=args.threads,
        mix=args.mix,
    )
    return 0


def _mix_item(text: str) -> tuple[str, int]:
    """``--mix PRESET:N`` (argparse type): a known preset and a positive frame count."""
    name, sep, count = text.rpartition(":")
    try:
        get_preset(name)
        n = int(count)
    except (RposeError, ValueError):
        n = 0
    if not sep or n < 1:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected PRESET:FRAMES with a preset of {sorted(PRESETS)} and FRAMES >= 1"
        )
    return name, n


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose train3d``."""
    add_arguments(add_command(sub, "train3d"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose train3d``."""
    p.description = __doc__
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument(
        "--variant",
        nargs="+",
        default=["all"],
        choices=[*VARIANTS, "all"],
        metavar="VARIANT",
        help=f"variants to train: {', '.join(VARIANTS)} or all (default)",
    )
    p.add_argument(
        "--paper",
        action="store_true",
        help="the paper's setting: width 2048, 200 epochs, lr halved every 20",
    )
    p.add_argument("--width", type=int_in(*CONFIG_RANGES["width"]), default=None)
    p.add_argument("--blocks", type=int_in(*CONFIG_RANGES["num_blocks"]), default=None)
    p.add_argument("--epochs", type=positive_int, default=None)
    p.add_argument("--lr", type=positive_float, default=None, help="Adam learning rate (> 0)")
    p.add_argument("--lr-halve-every", type=positive_int, default=None)
    p.add_argument("--batch-size", type=int_in(2, 1 << 20), default=None)
    p.add_argument("--dropout", type=float_in(0.0, 1.0, hi_open=True), default=None)
    p.add_argument(
        "--loss-beta",
        type=positive_float,
        default=None,
        help="smooth-L1 switch point, standardised units (> 0, default 0.05)",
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
        type=max_gap_arg,
        default=None,
        metavar="METRES|off",
        help="lifting guard: depth readings farther than this from the person's median depth "
        f"count as holes (default {LiftOptions().max_gap}; off = the paper's plain lifting)",
    )
    p.add_argument(
        "--n-train", type=positive_int, default=None, help="training frames (default 8000)"
    )
    p.add_argument("--n-val", type=positive_int, default=500, help="validation frames")
    p.add_argument("--n-test", type=positive_int, default=1000, help="test frames")
    p.add_argument("--out", type=output_dir, default=str(DEFAULT_OUT), help="checkpoint folder")
    p.add_argument("--no-resume", action="store_true", help="ignore existing checkpoints")
    p.add_argument("--smoke", action="store_true", help="tiny data and epochs")
    p.add_argument(
        "--init",
        type=existing_dir,
        default=None,
        metavar="DIR",
        help="fine-tune the regressors of DIR (compact-<variant>.pt or <setting>_<variant>.pt) "
        "on --data instead of training on synthetic pairs",
    )
    p.add_argument(
        "--data",
        nargs="*",
        type=frame_spec,
        default=[],
        help="with --init: frames to fine-tune on (shard folders, tiny sets, UTD-MHAD files, "
        "mapped .npz; filters #subjects=1,2&frames=N)",
    )
    p.add_argument(
        "--val", nargs="*", type=frame_spec, default=[], help="with --init: validation frames"
    )
    p.add_argument(
        "--setting",
        default="itop",
        choices=PIPELINE_SETTINGS,
        help="with --init: prefix of shipped regressor files and fallback prior",
    )
    p.add_argument(
        "--device", type=device, default="cpu", help="torch device to train on (cpu, cuda, mps)"
    )
    p.add_argument(
        "--threads",
        type=nonnegative_int,
        default=1,
        help="torch threads (default 1: small MLP batches gain little from more, and "
        "lose a lot on a busy machine; 0 = torch's default)",
    )
    add_data_arguments(p)
    p.add_argument(
        "--prior",
        type=existing_file,
        default=None,
        help="limb prior (.npz) to lift and fill the pairs with (default: the shipped prior "
        "of the preset's name, else one fitted on the preset's labels; panoptic_v2, whose "
        "labels follow Panoptic's definitions while the detector's landmarks follow ITOP's, "
        "lifts with the ITOP-anatomy data/prior/panoptic_synth.npz)",
    )
    p.add_argument(
        "--mix",
        nargs="+",
        type=_mix_item,
        default=[],
        metavar="PRESET:N",
        help="further training frames from other presets, pooled with --preset's (e.g. "
        "--preset itop_v2 --mix itop:8000); same 2D source, prior and lifting; validation "
        "and test stay on --preset",
    )
    p.set_defaults(func=_cmd)

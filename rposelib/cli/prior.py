"""``rpose prior``: fit the limb prior on the ground truth of synthetic training poses.

Example (the command behind ``data/prior/itop_synth.npz``)::

    rpose prior --preset itop --frames 3000 --seed 7001 --out data/prior/itop_synth.npz
"""

from __future__ import annotations

import argparse

from rposelib.cli.args import output_file, positive_int, seed
from rposelib.cli.commands import add_command
from rposelib.pose3d.prior import DEFAULT_PRIOR_PATH


def _cmd(args: argparse.Namespace) -> int:
    # here, not at the top: the synthetic world (open3d, plotly) is too heavy for a parser
    from rposelib.experiments.synthetic import fit_synthetic

    prior = fit_synthetic(args.preset, args.frames, args.seed, mirror=not args.no_mirror)
    path = prior.save(args.out)
    print(f"wrote {path} ({path.stat().st_size} bytes) from {prior.provenance['num_poses']} poses")
    for row in prior.summary():
        print(f"  {row['limb']:<22} {row['length_m']:.3f} ± {row['length_std_m']:.3f} m")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``rpose prior``."""
    add_arguments(add_command(sub, "prior"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Fill the parser of ``rpose prior``."""
    p.add_argument("--preset", default="itop", choices=("itop", "panoptic"))
    p.add_argument("--frames", type=positive_int, default=2000, help="synthetic frames to fit on")
    p.add_argument("--seed", type=seed, default=7001)
    p.add_argument("--no-mirror", action="store_true", help="do not add mirrored poses")
    p.add_argument(
        "--out", type=output_file, default=str(DEFAULT_PRIOR_PATH), help="the .npz to write"
    )
    p.set_defaults(func=_cmd)

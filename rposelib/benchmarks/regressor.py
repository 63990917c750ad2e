"""Speed of the 3D regressors: parameters, poses/s at batch 1 and batched, int8 accuracy.

Run: ``.venv/bin/python -m rposelib.benchmarks.regressor [--quick]`` (or ``rpose bench regressor``).

Prints, for the paper's size (width 2048, 12.8 M parameters) and the compact CPU
default (width 512):

* ``PoseRegressor.predict`` (numpy in and out, shape and finiteness checks, the
  standardisation) against the bare forward on an already standardised tensor, at
  batch 1, interleaved in the same run: the overhead of the public call;

* poses/s at batch 1 and batched (1024 poses per call) for the plain PyTorch
  model (``PoseRegressor``: standardise, BatchNorm, dropout module in eval mode),
  the folded float32 model (``FastRegressor``: BatchNorm and the standardisation
  folded into the Linear layers, ``torch.inference_mode``) and the folded model with
  int8 hidden layers (fbgemm dynamic quantisation, per-channel weights);
* the bare matrix-multiply bound of the layers at the same batch (the same
  ``addmm`` calls on preallocated buffers, nothing else), measured in the same run,
  and the fraction of it the float32 model reaches;
* AP@10cm and MPJPE of float32 vs int8 on the synthetic itop test set, with a
  trained model (``build/regressor/**/paper-rpose.pt`` if present, else the shipped
  compact ``data/regressor/itop_rpose.pt``).

Timings are the best of several repeats (the machine is shared; the load average
at the start is printed). Threads: ``torch.get_num_threads()``.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from rposelib.config import BUILD_DIR, DATA_DIR
from rposelib.datasets.shards import load_tiny
from rposelib.experiments.regressors import lift_options_of
from rposelib.experiments.synthetic import SPLIT_SEEDS, synth_lifted_sets
from rposelib.pose3d.pairs import LiftedSet, build_lifted_set, source_for
from rposelib.pose3d.prior import LimbPrior, shipped_prior, shipped_prior_path
from rposelib.pose3d.regressor import (
    SHIPPED_DIR,
    VARIANTS,
    build_regressor,
    count_parameters,
    fast_regressor,
    load_regressor,
    load_variants,
)
from rposelib.pose3d.train import evaluate_lifted_set
from rposelib.skeleton import NUM_JOINTS

warnings.filterwarnings("ignore", message=".*quantiz.*")

FORWARD = "PoseRegressor forward alone (standardised tensor in)"
PREDICT = "PoseRegressor.predict (numpy in and out, checks, standardisation)"
#: issue 20: ``predict`` at batch 1 costs at most this much more than the bare forward
TARGET_PREDICT_OVERHEAD = 0.05
warnings.filterwarnings("ignore", category=DeprecationWarning)


def _rates(fns: list, batch: int, seconds: float, repeats: int) -> list[float]:
    """Best poses/s of each function; the repeats are interleaved across the functions so
    that they all see the same machine load."""
    with torch.inference_mode():
        counts = []
        for fn in fns:
            for _ in range(3):
                fn()
            t0, n = time.perf_counter(), 0
            while time.perf_counter() - t0 < seconds / (4 * len(fns)):
                fn()
                n += 1
            counts.append(max(n, 1))
        best = [0.0] * len(fns)
        for _ in range(repeats):
            for k, (fn, n) in enumerate(zip(fns, counts, strict=True)):
                t = time.perf_counter()
                for _ in range(n):
                    fn()
                best[k] = max(best[k], n * batch / (time.perf_counter() - t))
    return best


def paired_overhead(base, other, seconds: float = 2.0, block: int = 20) -> float:
    """Median over alternating blocks of ``time(other) / time(base) - 1``.

    ``block`` calls of one, then ``block`` of the other, again and again for about
    ``seconds``: each ratio compares neighbouring blocks, so a drift of the machine's
    speed (this shared 2-core machine drifts by tens of percent within minutes) cancels.
    """
    with torch.inference_mode():
        for _ in range(3):
            base()
            other()
        ratios = []
        t_end = time.perf_counter() + seconds
        while time.perf_counter() < t_end or len(ratios) < 5:
            t0 = time.perf_counter()
            for _ in range(block):
                base()
            t1 = time.perf_counter()
            for _ in range(block):
                other()
            t2 = time.perf_counter()
            ratios.append((t2 - t1) / max(t1 - t0, 1e-12))
    return float(np.median(ratios)) - 1.0


def _predict_overhead(width: int, seconds: float) -> float:
    """:func:`paired_overhead` of ``PoseRegressor.predict`` over its bare forward, batch 1."""
    model = build_regressor("rpose", width=width, seed=0, zero_init=False).eval()
    x1 = torch.randn(1, NUM_JOINTS, 3)
    z1, n1 = model.standardize(x1), x1.numpy()
    return paired_overhead(lambda: model(z1), lambda: model.predict(n1), seconds)


def _matmul_chain(fast, batch: int):
    """The bare ``addmm`` of every layer on preallocated outputs (nothing else)."""
    ws = [fast.w_in, *fast.hidden_w, fast.w_out]
    bs = [fast.b_in, *fast.hidden_b, fast.b_out]
    x = torch.randn(batch, ws[0].shape[1])
    outs = [torch.empty(batch, w.shape[0]) for w in ws]
    wts = [w.t() for w in ws]

    def mm() -> None:
        h = x
        for w, b, o in zip(wts, bs, outs, strict=True):
            torch.addmm(b, h, w, out=o)
            h = o

    return mm


def speed_rows(width: int, quick: bool) -> list[dict]:
    seconds, repeats = (0.6, 2) if quick else (2.0, 5)
    big = 256 if quick else 1024
    model = build_regressor("rpose", width=width, num_blocks=3, seed=0, zero_init=False).eval()
    fast32 = fast_regressor(model)
    fast8 = fast_regressor(model, int8=True)
    J = NUM_JOINTS
    names = (
        FORWARD,
        PREDICT,
        "PoseRegressor fp32 (plain PyTorch, eval)",
        "FastRegressor fp32 (BN + standardisation folded)",
        "FastRegressor int8 hidden layers",
    )
    x1, xb = torch.randn(1, J, 3), torch.randn(big, J, 3)
    z1, zb = model.standardize(x1), model.standardize(xb)
    n1, nb = x1.numpy(), xb.numpy()
    # the bare forward takes the standardised tensor; predict takes and returns numpy
    one = (lambda: model(z1), lambda: model.predict(n1))
    many = (lambda: model(zb), lambda: model.predict(nb))
    fns = (lambda x: model(model.standardize(x)), fast32, fast8)
    b1 = _rates([*one] + [lambda f=f: f(x1) for f in fns], 1, seconds, repeats)
    bb = _rates(
        [*many] + [lambda f=f: f(xb) for f in fns] + [_matmul_chain(fast32, big)],
        big,
        seconds,
        repeats,
    )
    return [
        {"width": width, "model": n, "b1": r1, "bb": rb, "bound": bb[-1]}
        for n, r1, rb in zip(names, b1, bb[:-1], strict=True)
    ]


def _trained_model() -> tuple[Path | None, object, dict]:
    hits = sorted(BUILD_DIR.glob("regressor/**/paper-rpose.pt"), key=os.path.getmtime)
    for p in [*reversed(hits), DATA_DIR / "regressor" / "itop_rpose.pt"]:
        if p.is_file():
            model, ck = load_regressor(p, return_checkpoint=True)
            return p, model, ck.get("trained_on") or {}
    return None, None, {}


def _test_set(trained_on: dict, quick: bool):
    """The cached synthetic itop test set of the model's 2D source, else the tiny one."""

    if not quick:
        for p in sorted(BUILD_DIR.glob("pairs/itop-prior-1000-*.npz"), key=os.path.getmtime)[::-1]:
            ls = LiftedSet.load(p)
            if ls.info.get("source") == trained_on.get("source"):
                return ls, f"synthetic itop test (1000 frames, {p.name})"

    ls = build_lifted_set(
        load_tiny("itop_test"),
        source_for(trained_on),
        shipped_prior("itop"),
        "prior",
        progress=False,
    )
    return ls, "tiny itop_test"


def accuracy_rows(quick: bool) -> tuple[str, list[tuple[str, float, float]]]:

    path, model, trained_on = _trained_model()
    if model is None:
        return "no trained regressor found", []
    ls, name = _test_set(trained_on, quick)
    rows = []
    for label, fast in (("fp32", fast_regressor(model)), ("int8", fast_regressor(model, True))):
        tab = evaluate_lifted_set(ls, fast.predict(ls.lifted, ls.conf))[0]
        rows.append((label, tab.mAP, tab.mMPJPE))
    w = model.config.width
    return (
        f"R-Pose width {w} from {path.name}, 2D source {trained_on.get('source')}, on {name}"
    ), rows


def shipped_accuracy(
    presets: tuple[str, ...] = ("itop", "panoptic", "panoptic_v2"),
    n_test: int = 300,
    seed: int = 0,
) -> str:
    """R-Pose mAP@10cm of every shipped regressor, float32 vs int8 hidden layers.

    The same test stream, 2D source, prior and lifting options as ``rpose evaluate
    --checkpoints data/regressor --preset P --n-test N`` (its pair cache is shared), so
    the float32 column reproduces that command's table.

    Args:
        presets: synthetic presets (``data/regressor/<preset>_<variant>.pt``).
        n_test: synthetic test frames per preset.
        seed: seed of the test stream (as in training).

    Returns:
        A markdown table: preset, variant, mAP and mMPJPE (cm) for the plain model,
        the folded float32 model and the int8 one, and the int8 mAP loss.
    """
    lines = [
        f"### Shipped regressors, float32 vs int8 (synthetic test, {n_test} frames, "
        f"seed {seed + SPLIT_SEEDS['test']})",
        "",
        "| preset | variant | mAP plain fp32 | mAP folded fp32 | mAP int8 | int8 mAP loss | "
        "mMPJPE fp32 cm | mMPJPE int8 cm | max abs diff int8 (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for preset in presets:
        models, infos = load_variants(SHIPPED_DIR, preset)
        if not models:
            lines.append(f"| {preset} | (no shipped regressors) | | | | | | | |")
            continue
        prior = LimbPrior.load(shipped_prior_path(preset))
        source = source_for(next(iter(infos.values())), seed=seed)
        modes = tuple(sorted({VARIANTS[v]["lifting"] for v in models}))
        sets = synth_lifted_sets(
            preset,
            n_test,
            seed + SPLIT_SEEDS["test"],
            source,
            prior,
            modes=modes,
            cache_dir=BUILD_DIR / "pairs",
            lift_options=lift_options_of(infos),
        )
        for variant, model in models.items():
            ls = sets[VARIANTS[variant]["lifting"]]
            conf = ls.conf if model.config.channels == 4 else None
            plain = model.predict(ls.lifted, conf)
            p32 = fast_regressor(model).predict(ls.lifted, conf)
            p8 = fast_regressor(model, int8=True).predict(ls.lifted, conf)
            t_plain = evaluate_lifted_set(ls, plain)[0]
            t32 = evaluate_lifted_set(ls, p32)[0]
            t8 = evaluate_lifted_set(ls, p8)[0]
            diff = float(np.abs(p8 - p32).max(initial=0.0)) * 1e3
            lines.append(
                f"| {preset} | {variant} | {t_plain.mAP:.2f} | {t32.mAP:.2f} | {t8.mAP:.2f} | "
                f"{t32.mAP - t8.mAP:+.2f} | {t32.mMPJPE:.2f} | {t8.mMPJPE:.2f} | {diff:.1f} |"
            )
            print(lines[-1], flush=True)
    return "\n".join(lines) + "\n"


def run(quick: bool = False) -> str:
    """Run the benchmark; returns the tables as markdown text."""
    torch.manual_seed(0)
    load = os.getloadavg()
    lines = [
        "## Regressor speed (CPU)",
        "",
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, load average at start "
        f"{load[0]:.2f} / {load[1]:.2f}; best of repeats; batched = "
        f"{256 if quick else 1024} poses per call",
        "",
        "| threads | width | params (R-Pose) | model | poses/s batch 1 | poses/s batched | "
        "matmul bound poses/s (batched) | batched % of bound |",
        "|---|---|---|---|---|---|---|---|",
    ]
    default_threads = torch.get_num_threads()
    paper_b1: list[tuple[float, str, int]] = []
    overhead: list[tuple[int, float]] = []  # (threads, predict time / forward time - 1)
    frac: list[float] = []
    thread_set = [default_threads] if quick or default_threads == 1 else [default_threads, 1]
    for threads in thread_set:
        torch.set_num_threads(threads)
        for width in (2048, 512):
            n = count_parameters(build_regressor("rpose", width=width))
            rows = speed_rows(width, quick)
            if width == 2048:
                overhead.append((threads, _predict_overhead(width, 1.0 if quick else 10.0)))
            for r in rows:
                if width == 2048 and r["model"] not in (FORWARD, PREDICT):
                    paper_b1.append((r["b1"], r["model"], threads))
                    if r["model"].startswith("FastRegressor fp32"):
                        frac.append(100 * r["bb"] / r["bound"])
                lines.append(
                    f"| {threads} | {width} | {n:,} | {r['model']} | {r['b1']:,.0f} | "
                    f"{r['bb']:,.0f} | {r['bound']:,.0f} | {100 * r['bb'] / r['bound']:.0f}% |"
                )
    torch.set_num_threads(default_threads)
    best = max(paper_b1, key=lambda r: r[0]) if paper_b1 else None
    if best:
        lines.append(
            f"\nPaper size, batch 1: best {best[0]:,.0f} poses/s ({best[1]}, {best[2]} threads); "
            f"target >= 1,700. Batched fp32 (FastRegressor) at {min(frac):.0f}-{max(frac):.0f}% "
            "of the bare matmul bound; target >= 80%."
        )
    for threads, o in overhead:
        lines.append(
            f"`PoseRegressor.predict` at batch 1, paper size, {threads} thread(s): "
            f"{100 * o:+.1f}% time over the bare forward (median of alternating blocks of "
            f"20 calls); target <= "
            f"{100 * TARGET_PREDICT_OVERHEAD:.0f}% "
            f"({'met' if o <= TARGET_PREDICT_OVERHEAD else 'NOT met'})."
        )
    where, acc = accuracy_rows(quick)
    lines += [
        "",
        f"### float32 vs int8 accuracy ({where})",
        "",
        "| weights | mAP@10cm | mMPJPE cm |",
        "|---|---|---|",
    ]
    lines += [f"| {a} | {m:.2f} | {e:.2f} |" for a, m, e in acc]
    if len(acc) == 2:
        lines.append(f"\nint8 mAP loss: {acc[0][1] - acc[1][1]:+.2f} points")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short timings (smoke)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument(
        "--shipped-accuracy",
        type=int,
        metavar="N_TEST",
        default=None,
        help="only the fp32 vs int8 mAP of every shipped regressor on N_TEST synthetic frames",
    )
    a = ap.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    if a.shipped_accuracy:
        print(shipped_accuracy(n_test=a.shipped_accuracy))
    else:
        print(run(quick=a.quick))

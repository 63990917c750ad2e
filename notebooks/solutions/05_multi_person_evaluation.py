"""Solutions to the exercises of notebook 05, multi-person evaluation.

Each ``exercise_k()`` runs the exercise on the shipped ``panoptic`` pipeline and the
embedded ``panoptic_test`` frames (8 of them under the smoke switch, 32 otherwise),
prints what it finds and asserts what the notebook says the student should see.

Run them all: ``.venv/bin/python notebooks/solutions/05_multi_person_evaluation.py``.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from rposelib.config import pick
from rposelib.datasets.shards import load_tiny
from rposelib.experiments.evaluation import PipelineEvaluation, evaluate_pipeline
from rposelib.experiments.regimes import BANDS, RegimeBands, regime_study
from rposelib.metrics import PartTable, evaluate_frames, match_people
from rposelib.pipeline import Pipeline

N_FRAMES = pick(32, 8)  # as the notebook's parameters
GATE = 0.5  # metres
AP_THRESHOLD = 0.10  # metres
# the fair test, as the notebook's parameters (the smallest training set of its curve)
REGIME_SIZE = pick(30, 20)
REGIME_TEST = pick(40, 12)
REGIME_STEPS = pick(400, 150)
REGIME_WIDTH = pick(256, 128)


@cache
def _frames() -> list:
    return load_tiny("panoptic_test")[:N_FRAMES]


@cache
def _evaluation(variant: str = "rpose") -> PipelineEvaluation:
    """The notebook's evaluation of one variant on the same frames."""
    pipe = Pipeline.from_pretrained(variant, setting="panoptic")
    return evaluate_pipeline(pipe, _frames(), gate=GATE, threshold=AP_THRESHOLD)


def _inputs(ev: PipelineEvaluation) -> tuple[list, list, list]:
    preds = [r.joints3d() for r in ev.results]
    return preds, [f.joints3d() for f in _frames()], [f.valid() for f in _frames()]


def exercise_1() -> None:
    """The matching gate: fewer matches and a lower mAP when it shrinks, no change above 0.5 m."""
    preds, gts, valids = _inputs(_evaluation())
    gates = (0.05, 0.1, 0.25, 0.5, 1.0, 2.0)
    matched, maps = {}, {}
    for gate in gates:
        t, rep = evaluate_frames(preds, gts, valids, AP_THRESHOLD, gate)
        matched[gate], maps[gate] = rep.n_matched, t.mAP
        print(f"gate {gate:4.2f} m: {rep.n_matched:3d} of {rep.n_gt} matched, mAP {t.mAP:.2f}")
    # a wider gate allows a superset of pairs: the matching never makes fewer pairs
    counts = [matched[g] for g in gates]
    assert counts == sorted(counts), counts
    # too tight: true matches refused, each refused person a miss
    assert matched[0.05] < matched[GATE] and maps[0.05] < maps[GATE] - 5, (matched, maps)
    assert matched[0.1] <= matched[GATE] and maps[0.1] <= maps[GATE], (matched, maps)
    # beyond 0.5 m: (almost) no new pairs, and those hit no joint within 10 cm
    assert matched[2.0] - matched[GATE] <= max(1, 0.05 * rep.n_gt), matched
    assert abs(maps[2.0] - maps[GATE]) < 0.5, maps


def exercise_2() -> None:
    """AP@k for other k: grows with k; equals the table at 10 cm; hands lowest at every k."""
    thresholds = (0.05, 0.10, 0.15, 0.20)
    for variant in ("rpose", "creg"):
        ev = _evaluation(variant)
        tabs = [PartTable.from_errors(ev.errors, ev.valid, k) for k in thresholds]
        maps = [t.mAP for t in tabs]
        print(
            variant,
            " ".join(f"AP@{100 * k:.0f}cm {m:.2f}" for k, m in zip(thresholds, maps, strict=True)),
        )
        assert all(a < b for a, b in zip(maps, maps[1:], strict=False)), maps
        np.testing.assert_allclose(tabs[1].ap, ev.table.ap)
        for k, t in zip(thresholds, tabs, strict=True):
            parts = t.ap_parts()
            assert min(parts, key=parts.get) == "Hands", (variant, k, parts)


def exercise_3() -> None:
    """Per-person matching cost: median below 10 cm, all below the gate, a mean hides misses."""
    ev = _evaluation()
    costs, hidden_misses = [], 0
    for r, f in zip(ev.results, _frames(), strict=True):
        pred, gt, valid = r.joints3d(), f.joints3d(), f.valid()
        m = match_people(pred, gt, gt_valid=valid, gate=GATE)
        costs.extend(m.cost.tolist())
        for (p, g), c in zip(m.pairs, m.cost, strict=True):
            err = np.linalg.norm(pred[p] - gt[g], axis=-1)
            hidden_misses += int(c < AP_THRESHOLD and bool((err[valid[g]] >= AP_THRESHOLD).any()))
    costs_cm = 100 * np.asarray(costs)
    hist, edges = np.histogram(costs_cm, bins=np.arange(0, 100 * GATE + 5, 5))
    print(
        "matched people per 5 cm of mean joint distance:",
        {int(e): int(h) for e, h in zip(edges[:-1], hist, strict=True)},
    )
    print(f"median {np.median(costs_cm):.1f} cm, worst {costs_cm.max():.1f} cm; ", end="")
    print(f"{hidden_misses} people under 10 cm on average still miss a joint at 10 cm")
    assert len(costs) == ev.report.n_matched
    assert np.median(costs_cm) < 100 * AP_THRESHOLD, np.median(costs_cm)
    assert costs_cm.max() <= 100 * GATE
    assert hidden_misses >= 1


def exercise_4() -> None:
    """Misses: AP over the matched people is higher; full AP = matched AP x matched share."""
    ev = _evaluation()
    matched = ev.match[:, 1] >= 0
    full = ev.table
    found = PartTable.from_errors(ev.errors[matched], ev.valid[matched], AP_THRESHOLD)
    share = ev.valid[matched].sum(0) / ev.valid.sum(0)
    print(f"{int((~matched).sum())} of {len(matched)} people missed")
    print(f"mAP {full.mAP:.2f} over everyone, {found.mAP:.2f} over the people found")
    np.testing.assert_allclose(full.ap, found.ap * share)
    if (~matched).any():
        assert found.mAP > full.mAP, (found.mAP, full.mAP)


def exercise_5() -> None:
    """Train where the far people stand: C-Reg recovers there far more than R-Pose changes;
    trained far and tested near, both fall, R-Pose stays ahead of C-Reg."""
    import torch  # here, after rposelib (its import sets OMP_WAIT_POLICY before torch starts)

    torch.set_num_threads(1)  # small networks: one thread is as fast
    near = BANDS["panoptic"]
    far = RegimeBands(train=near.unseen, unseen=near.train)  # the bands swapped
    maps = {}
    for trained, bands in (("near", near), ("far", far)):
        res = regime_study(
            "panoptic",
            (REGIME_SIZE,),
            REGIME_TEST,
            variants=("rpose", "creg"),
            width=REGIME_WIDTH,
            steps=REGIME_STEPS,
            bands=bands,
            baseline=False,
            progress=False,
        )
        for regime in ("seen", "unseen"):
            tested = trained if regime == "seen" else ("far" if trained == "near" else "near")
            for m in ("R-Pose", "C-Reg"):
                maps[(m, trained, tested)] = res.value(regime, REGIME_SIZE, m)
    for (m, trained, tested), v in sorted(maps.items()):
        print(f"{m:7s} trained {trained:4s} tested {tested:4s}: mAP {v:.1f}")
    gain = {m: maps[(m, "far", "far")] - maps[(m, "near", "far")] for m in ("R-Pose", "C-Reg")}
    print("gain on the far people from training there:", {m: round(g, 1) for m, g in gain.items()})
    assert gain["C-Reg"] > gain["R-Pose"] + 10, gain
    assert maps[("R-Pose", "far", "near")] > maps[("C-Reg", "far", "near")], maps
    assert maps[("R-Pose", "far", "near")] < maps[("R-Pose", "near", "near")], maps
    assert maps[("C-Reg", "far", "near")] < maps[("C-Reg", "near", "near")], maps


if __name__ == "__main__":
    exercises = (exercise_1, exercise_2, exercise_3, exercise_4, exercise_5)
    for k, fn in enumerate(exercises, start=1):
        print(f"-- exercise {k}")
        fn()

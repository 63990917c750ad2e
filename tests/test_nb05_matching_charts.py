"""Notebook 05's pieces: the person matching and AP@10cm against readable references, and
the charts it draws (cost matrix, cost per stage, per-part bars in the method palette)."""

from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_hex

from rposelib.errors import ShapeError
from rposelib.metrics import PartTable, evaluate_frames, match_people
from rposelib.pipeline import STAGES
from rposelib.skeleton import NUM_JOINTS
from rposelib.viz.charts import STAGE_COLOURS, plot_cost, plot_cost_matrix, plot_parts
from rposelib.viz.palette import METHOD_COLOURS


def _reference_match(pred, gt, gt_valid, gate):
    """Brute force: among all pairings of allowed pairs, the most pairs, then least cost."""
    both = np.isfinite(pred).all(-1)[:, None] & gt_valid[None]
    d = np.linalg.norm(np.nan_to_num(pred)[:, None] - gt[None], axis=-1)
    n = both.sum(-1)
    cost = np.where(n > 0, (d * both).sum(-1) / np.maximum(n, 1), np.inf)
    best, best_key = [], (0, 0.0)
    p, g = cost.shape
    for k in range(min(p, g), 0, -1):
        for rows in itertools.permutations(range(p), k):
            for cols in itertools.combinations(range(g), k):
                pairs = list(zip(rows, cols, strict=True))
                if all(cost[r, c] <= gate for r, c in pairs):
                    key = (k, -sum(cost[r, c] for r, c in pairs))
                    if not best or key > best_key:
                        best, best_key = sorted(pairs), key
        if best:
            break
    return best


def _people(rng, n):
    base = rng.uniform(-2, 2, size=(n, 1, 3)) + np.array([0, 0, 4.0])
    return base + rng.normal(0, 0.2, size=(n, NUM_JOINTS, 3))


@pytest.mark.parametrize("seed", range(12))
def test_match_people_agrees_with_brute_force(seed):
    rng = np.random.default_rng(seed)
    gt = _people(rng, int(rng.integers(1, 5)))
    pred = _people(rng, int(rng.integers(0, 5)))
    if len(pred) and len(gt):  # some predictions close to a true person
        k = min(len(pred), len(gt))
        pred[:k] = gt[rng.permutation(len(gt))[:k]] + rng.normal(0, 0.05, (k, NUM_JOINTS, 3))
    valid = rng.random((len(gt), NUM_JOINTS)) > 0.2
    pred[rng.random(pred.shape[:2]) < 0.1] = np.nan
    gate = float(rng.choice([0.1, 0.5, 2.0]))
    m = match_people(pred, gt, gt_valid=valid, gate=gate)
    ref = _reference_match(pred, gt, valid, gate)
    assert len(m.pairs) == len(ref)
    # the same number of pairs and the same total cost (ties may pick other pairs)
    costs = [m.cost.sum(), 0.0]
    both = np.isfinite(pred).all(-1)[:, None] & valid[None]
    d = np.linalg.norm(np.nan_to_num(pred)[:, None] - gt[None], axis=-1)
    for r, c in ref:
        costs[1] += (d[r, c] * both[r, c]).sum() / both[r, c].sum()
    np.testing.assert_allclose(*costs, atol=1e-9)
    assert np.all(m.cost <= gate)


def test_ap_is_a_hit_rate_over_ground_truth_joints():
    rng = np.random.default_rng(0)
    gts = [_people(rng, 3) for _ in range(4)]
    valids = [rng.random((3, NUM_JOINTS)) > 0.1 for _ in gts]
    preds = [g[:2] + rng.normal(0, 0.06, g[:2].shape) for g in gts]  # person 2 always missed
    table, rep = evaluate_frames(preds, gts, valids, threshold=0.10, gate=0.5)
    hits = sum(
        ((np.linalg.norm(p - g[:2], axis=-1) < 0.10) & v[:2]).sum(0)
        for p, g, v in zip(preds, gts, valids, strict=True)
    )
    counts = sum(v.sum(0) for v in valids)
    np.testing.assert_allclose(table.ap, 100 * hits / counts)
    assert rep.n_missed == 4 and rep.n_false == 0
    # a false detection far from everyone changes nothing but the count
    far = [np.concatenate([p, g[:1] + [0, 0, 10.0]]) for p, g in zip(preds, gts, strict=True)]
    table2, rep2 = evaluate_frames(far, gts, valids, threshold=0.10, gate=0.5)
    np.testing.assert_array_equal(table2.ap, table.ap)
    assert rep2.n_false == 4


def _table(ap_value: float) -> PartTable:
    err = np.full((4, NUM_JOINTS), 0.05)
    err[: int(4 * (1 - ap_value))] = 0.5
    return PartTable.from_errors(err)


def test_plot_parts_uses_the_method_palette():
    tables = {"R-Pose": _table(0.75), "C-Reg": _table(0.5), "Something else": _table(0.25)}
    fig = plot_parts(tables, "t")
    ax = fig.axes[0]
    handles, labels = ax.get_legend_handles_labels()
    assert labels == list(tables)
    colours = [to_hex(h.patches[0].get_facecolor()) for h in handles]
    assert colours[:2] == [METHOD_COLOURS["R-Pose"], METHOD_COLOURS["C-Reg"]]
    assert colours[2] not in METHOD_COLOURS.values()
    plt.close(fig)


def test_plot_cost_has_no_empty_slot():
    rows = [{"people": n, **{s: float(i + 1) for i, s in enumerate(STAGES)}} for n in (1, 2, 3, 8)]
    fig = plot_cost(rows)
    ax = fig.axes[0]
    centres = sorted({round(p.get_x() + p.get_width() / 2, 6) for p in ax.patches})
    assert centres == [0, 1, 2, 3]  # side by side, whatever the counts
    assert [t.get_text() for t in ax.get_xticklabels()] == ["1", "2", "3", "8"]
    faces = {to_hex(p.get_facecolor()) for p in ax.patches}
    assert faces == set(STAGE_COLOURS.values())
    assert not faces & set(METHOD_COLOURS.values())
    plt.close(fig)


def test_plot_cost_matrix_reads():
    cost = np.array([[0.03, 1.4, 0.6], [1.4, 0.1, np.inf]])
    ax = plot_cost_matrix(cost, np.array([[0, 0], [1, 1]]), gate=0.5)
    texts = [t.get_text() for t in ax.texts]
    assert texts == ["0.03", "1.40", "0.60", "1.40", "0.10", "n/a"]
    # integer ticks, a colorbar in metres
    assert list(ax.get_xticks()) == [0, 1, 2] and list(ax.get_yticks()) == [0, 1]
    cbar_axes = [a for a in ax.figure.axes if a is not ax]
    assert cbar_axes and "(m)" in cbar_axes[0].get_ylabel()
    # every number contrasts with its cell: dark cells get white text, light ones black
    colours = [to_hex(t.get_color()) for t in ax.texts]
    assert colours[0] == "#ffffff" and colours[1] == "#000000"
    plt.close(ax.figure)
    with pytest.raises(ShapeError):
        plot_cost_matrix(np.zeros(3))
    plt.close("all")
    plot_cost_matrix(np.zeros((0, 3)), gate=0.5)  # nobody predicted: still draws
    plt.close("all")

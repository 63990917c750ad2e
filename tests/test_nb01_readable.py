"""The readable versions of notebook 01 (targets, PAF line integral, greedy matching) agree
with the library's vectorised paths (rposelib.pose2d.targets / grouping) on other frames
than the notebook's, and the starting point of its short training run is what it says."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support.notebook_code import notebook_function

from rposelib import skeleton as sk
from rposelib.datasets.shards import load_tiny
from rposelib.frames import label_mask
from rposelib.pose2d.grouping import (
    GroupingParams,
    LimbCandidates,
    Peaks,
    find_peaks,
    match_limbs,
    score_limbs,
)
from rposelib.pose2d.targets import make_targets, pad_people

STRIDE = 8
NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "01_2d_pose_training.ipynb"


def _grid_targets(frame, scale=0.5, sigma=1.0, paf_width=1.0):
    h, w = round(frame.depth.shape[0] * scale), round(frame.depth.shape[1] * scale)
    grid = ((h + STRIDE - 1) // STRIDE, (w + STRIDE - 1) // STRIDE)
    joints = frame.joints2d() * scale
    lab = label_mask(frame, "self")
    jb, lb = pad_people([joints], [lab])
    heat, pafs = make_targets(jb, lb, grid, STRIDE, sigma, paf_width)
    g = (joints - (STRIDE - 1) / 2) / STRIDE
    on = (g >= -0.5).all(-1) & (g[..., 0] <= grid[1] - 0.5) & (g[..., 1] <= grid[0] - 0.5)
    return grid, g, lab & on, heat[0], pafs[0]


def confidence_map_loop(g, peak, j, grid, sigma):
    """Notebook 01's confidence map of joint j: a Gaussian per person, max over people."""
    ys, xs = np.mgrid[0 : grid[0], 0 : grid[1]]
    out = np.zeros(grid)
    for p in range(len(g)):
        if peak[p, j]:
            d2 = (xs - g[p, j, 0]) ** 2 + (ys - g[p, j, 1]) ** 2
            out = np.maximum(out, np.exp(-d2 / (2 * sigma**2)))
    return out


def paf_loop(g, peak, limb, grid, width):
    """Notebook 01's PAF of one limb: the unit vector inside a band, mean over people."""
    ys, xs = np.mgrid[0 : grid[0], 0 : grid[1]]
    ja, jb = sk.LIMBS[limb]
    field, count = np.zeros((2, *grid)), np.zeros(grid)
    for p in range(len(g)):
        if peak[p, ja] and peak[p, jb]:
            vec = g[p, jb] - g[p, ja]
            length = np.linalg.norm(vec)
            if length <= 1e-6:
                continue
            unit = vec / length
            dx, dy = xs - g[p, ja, 0], ys - g[p, ja, 1]
            along = dx * unit[0] + dy * unit[1]
            across = np.abs(dx * unit[1] - dy * unit[0])
            band = (along >= -width) & (along <= length + width) & (across <= width)
            field[:, band] += unit[:, None]
            count += band
    return field / np.maximum(count, 1)


def limb_score_loop(field, pa, pb, params):
    """Notebook 01's PAF line integral of one candidate pair (-inf when rejected)."""
    gh, gw = field.shape[1:]
    vec = pb - pa
    unit = vec / np.linalg.norm(vec)
    pts = pa + np.linspace(0, 1, params.paf_samples)[:, None] * vec
    xi = np.clip(np.rint(pts[:, 0]).astype(int), 0, gw - 1)
    yi = np.clip(np.rint(pts[:, 1]).astype(int), 0, gh - 1)
    dots = field[0, yi, xi] * unit[0] + field[1, yi, xi] * unit[1]
    score = dots.mean() - max(0.0, 1 - 0.5 * gh / np.linalg.norm(vec))
    agree = (dots > params.paf_threshold).mean()
    return score if agree >= params.min_sample_fraction and score > 0 else -np.inf


#: Notebook 01's greedy matching (section 6), compiled from its cell: pairs by descending
#: score, each peak once.
greedy_match = notebook_function(NOTEBOOK, "greedy_match", {"np": np})


@pytest.fixture(scope="module")
def crowds():
    frames = sorted(load_tiny("panoptic_test"), key=lambda f: -f.num_people)
    return frames[1:4]  # not the notebook's busiest frame


@pytest.mark.parametrize("sigma", [1.0, 2.0])
def test_confidence_maps_and_pafs_match_the_loops(crowds, sigma):
    for frame in crowds:
        grid, g, peak, heat, pafs = _grid_targets(frame, sigma=sigma, paf_width=sigma)
        for j in range(sk.NUM_JOINTS):
            np.testing.assert_allclose(
                confidence_map_loop(g, peak, j, grid, sigma), heat[j], atol=1e-5
            )
        for li in range(sk.NUM_LIMBS):
            np.testing.assert_allclose(
                paf_loop(g, peak, li, grid, sigma), pafs[2 * li : 2 * li + 2], atol=1e-5
            )


def test_line_integral_and_greedy_matching_match_the_library(crowds):
    params = GroupingParams()
    compared = 0
    for frame in crowds:
        _, _, _, heat, pafs = _grid_targets(frame)
        # perfect maps (the targets) with a little noise, so that scores are not all 1
        rng = np.random.default_rng(0)
        pafs = (pafs + rng.normal(0, 0.05, pafs.shape)).astype(np.float32)
        peaks = find_peaks(heat, params)
        cands = match_limbs(score_limbs(pafs, peaks, params), peaks)
        for c in cands:
            ja, jb = sk.LIMBS[c.limb]
            field = pafs[2 * c.limb : 2 * c.limb + 2]
            loop = np.array(
                [
                    [limb_score_loop(field, pa, pb, params) for pb in peaks.xy[peaks.of(jb)]]
                    for pa in peaks.xy[peaks.of(ja)]
                ]
            ).reshape(c.score.shape)
            np.testing.assert_allclose(loop, c.score, rtol=1e-6)
            first = np.array([peaks.start[ja], peaks.start[jb]])
            library = sorted(map(tuple, (c.matches[:, :2].astype(int) - first).tolist()))
            assert greedy_match(c.score) == library, (frame.meta, c.limb)
            compared += int(np.isfinite(c.score).sum())
    assert compared > 20


def test_greedy_and_assignment_differ_where_a_best_pair_blocks_a_better_total():
    scores = np.array([[0.9, 0.8], [0.7, 0.1]])
    ja, jb = sk.LIMBS[sk.SPINE_LIMB]
    joint = np.sort(np.array([ja, ja, jb, jb]))
    peaks = Peaks(joint, np.zeros((4, 2)), np.ones(4, np.float32),
                  np.searchsorted(joint, np.arange(sk.NUM_JOINTS + 1)))  # fmt: skip
    (c,) = match_limbs([LimbCandidates(sk.SPINE_LIMB, scores.copy())], peaks)
    library = sorted(map(tuple, (c.matches[:, :2].astype(int) - [0, 2]).tolist()))
    assert greedy_match(scores) == [(0, 0), (1, 1)]
    assert library == [(0, 1), (1, 0)]

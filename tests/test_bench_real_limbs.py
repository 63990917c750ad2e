"""`rpose bench real_limbs`: limb lengths of the people found on real frames."""

from __future__ import annotations

import math

import numpy as np

from rposelib.benchmarks import BENCHMARKS, real_limbs
from rposelib.experiments.real import (
    LIMB_FAMILIES,
    REFERENCE_LENGTHS,
    family_lengths,
    limb_length_errors,
)
from rposelib.skeleton import L_ELBOW, L_HAND, R_ELBOW, R_HAND
from rposelib.synth import make_frame


def test_family_lengths_average_both_sides_and_people():
    people = [np.asarray(p, np.float64) for p in make_frame("panoptic", 0, 0).joints3d()]
    got = family_lengths(people)
    assert set(got) == set(LIMB_FAMILIES)
    fore = [
        np.linalg.norm(p[h] - p[e])
        for p in people
        for e, h in ((R_ELBOW, R_HAND), (L_ELBOW, L_HAND))
    ]
    assert math.isclose(got["Elbow-Hand"], float(np.mean(fore)), rel_tol=1e-12)
    # a missing hand leaves its forearm out, the rest stays
    holed = [p.copy() for p in people]
    holed[0][R_HAND] = np.nan
    fore2 = [v for k, v in enumerate(fore) if k != 0]
    assert math.isclose(family_lengths(holed)["Elbow-Hand"], float(np.mean(fore2)))
    assert all(math.isnan(v) for v in family_lengths([]).values())
    err = limb_length_errors(got, "panoptic")
    ref = REFERENCE_LENGTHS["panoptic"]["Elbow-Hand"]
    assert math.isclose(err["Elbow-Hand"], got["Elbow-Hand"] / ref - 1.0)
    assert math.isclose(err["mean_abs"], np.mean([abs(err[f]) for f in LIMB_FAMILIES]))


def test_references_are_the_settings_label_lengths():
    assert REFERENCE_LENGTHS["panoptic"]["Neck-Torso"] > 0.45  # BodyCenter torso
    assert REFERENCE_LENGTHS["itop"]["Neck-Torso"] < 0.3


def test_without_real_frames_it_says_where_they_go(tmp_path):
    text = real_limbs.run(real=tmp_path / "absent")
    assert "no real reference frames" in text and "absent" in text
    assert BENCHMARKS["real_limbs"] is real_limbs


def test_on_frames_in_the_real_layout_it_measures_the_people_found(tmp_path):
    # an ITOP-like synthetic frame stored as the real ITOP files are (uint16 millimetres):
    # the shipped ITOP-setting pipeline finds its person and the table says how long its limbs are
    f = make_frame("itop", 0, 1)
    np.save(tmp_path / "ITOP_test_0.npy", np.round(f.depth * 1000).astype(np.uint16))
    text = real_limbs.run(real=tmp_path, panoptic=(), panoptic_v2=())
    assert "### itop setting: 1 real frames" in text
    assert "shipped (1 people)" in text
    row = next(line for line in text.splitlines() if line.startswith("| Hip-Knee |"))
    got = float(row.split("|")[3].split()[0])
    truth = family_lengths([np.asarray(f.joints3d()[0], np.float64)])["Hip-Knee"]
    assert abs(got - truth) < 0.05
    assert "panoptic setting" not in text


def test_the_panoptic_v2_setting_is_measured_on_the_kinect_v2_frames(tmp_path):
    # a realistic Panoptic-like frame stored as the real Panoptic .mat files are (metres):
    # both Panoptic settings find its people; the panoptic_v2 regressors, trained on labels
    # with Panoptic's definitions, come closer to the real Panoptic limb lengths
    from rposelib.synth import generate
    from rposelib.testing.layouts import write_depth_mat

    f = generate("panoptic_v2", 1, seed=27)[0]
    write_depth_mat(tmp_path / "panoptic_depth_00.mat", f.depth)
    text = real_limbs.run(real=tmp_path, itop=())
    assert "### panoptic setting: 1 real frames" in text
    assert "### panoptic_v2 setting: 1 real frames" in text
    means = [
        float(line.split("|")[3].strip(" *%"))
        for line in text.splitlines()
        if line.startswith("| **mean abs. error**")
    ]
    assert len(means) == 2 and means[1] < means[0]

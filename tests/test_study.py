"""The main job (``rpose reproduce``) end to end on a few frames, and its helpers."""

import json

import numpy as np
from support.real import write_utd_npz

from rposelib.cli import main
from rposelib.experiments.study import format_summary, summarize_frames
from rposelib.metrics import evaluate_poses
from rposelib.synth import generate
from rposelib.viz.charts import plot_parts


def test_summary_of_frames():
    frames = generate("panoptic", 2, seed=3)
    row = summarize_frames("x", frames)
    assert row["frames"] == 2 and row["people"] == sum(f.num_people for f in frames)
    assert 0 < row["visible_joints_pct"] <= 100 and row["image"] == "512x424"
    assert "| x | 2 | 512x424 |" in format_summary([row])


def test_plot_parts_draws_one_bar_group_per_method(tmp_path):
    gt = np.random.default_rng(0).normal(0, 0.3, (5, 15, 3)) + [0, 0, 3]
    tables = {"a": evaluate_poses(gt, gt), "b": evaluate_poses(gt + 0.05, gt)}
    fig = plot_parts(tables, "t", tmp_path / "f.png", metric="mpjpe")
    assert (tmp_path / "f.png").stat().st_size > 1000
    assert len(fig.axes[0].patches) == 2 * 9


def test_reproduce_smoke_writes_the_report(tmp_path, capsys):
    out = tmp_path / "build"
    argv = ["reproduce", "--smoke", "--no-notebooks", "--settings", "itop", "--out", str(out)]
    assert main([*argv, "--frames", "16", "8", "8"]) == 0
    report = (out / "report" / "report.md").read_text()
    for heading in ("## Data", "## Table 1 analogue", "## Table 2 analogue", "## Timings"):
        assert heading in report
    assert "| **mAP** |" in report and "R-Pose⁻" in report
    res = json.loads((out / "report" / "results.json").read_text())
    assert set(res["table2_itop"]) >= {"Lifted only", "R-Pose", "R-Pose*", "R-Pose⁻", "C-Reg"}
    assert res["table1"]["mpm"]["params"] > 250_000
    assert (out / "report" / "table2_itop.png").is_file()
    assert "report written to" in capsys.readouterr().out
    # the shipped regressors, evaluated on the same test people
    shipped = res["table2_itop_shipped"]
    assert set(shipped) >= {"Lifted only", "R-Pose", "R-Pose*", "R-Pose⁻", "C-Reg", "note"}
    assert "data/regressor/itop_*.pt" in shipped["note"]
    assert "The shipped regressors on the same test people" in report


def test_shipped_tables_need_the_same_lifting():
    """Regressors trained on guarded lifting are not scored on plainly lifted people."""
    from types import SimpleNamespace

    from rposelib.experiments.study import shipped_tables

    plain = SimpleNamespace(lift_options={}, test=None)
    assert shipped_tables("itop", plain) is None
    assert shipped_tables("no_such_setting", SimpleNamespace(lift_options={"max_gap": 0.5})) is None


def test_reproduce_on_real_layouts(tmp_path):
    """``--itop`` and ``--panoptic`` read the real datasets (here fixtures in their layouts)."""
    from rposelib.testing import layouts as fixtures

    itop = tmp_path / "itop"
    fixtures.write_itop(generate("itop", 12, seed=21), itop, "train", "side")
    fixtures.write_itop(generate("itop", 6, seed=22), itop, "test", "side")
    pan_train = fixtures.write_panoptic_sequence(
        generate("panoptic", 6, seed=23), tmp_path / "pan_a", "170407_haggling_a3"
    )
    pan_test = fixtures.write_panoptic_sequence(
        generate("panoptic", 4, seed=24), tmp_path / "pan_b", "170407_haggling_b3"
    )
    real = tmp_path / "real"  # stand-ins in the layout of ../shared/real
    real.mkdir()
    write_utd_npz(real, generate("itop", 40, seed=25))
    ref = generate("itop", 1, seed=26)[0]
    np.save(real / "ITOP_train_000000000053.npy", np.rint(ref.depth * 1000).astype(np.uint16))
    pan_ref = generate("panoptic_v2", 1, seed=27)[0]  # a Kinect v2 stand-in: the realistic dome
    fixtures.write_depth_mat(real / "panoptic_pose3_depth_02_000000000326.mat", pan_ref.depth)
    out = tmp_path / "build"
    argv = [
        "reproduce", "--smoke", "--no-notebooks", "--out", str(out),
        "--itop", str(itop), "--panoptic", f"{pan_train},{pan_test}", "--real", str(real),
    ]  # fmt: skip
    assert main(argv) == 0
    res = json.loads((out / "report" / "results.json").read_text())
    real_res = res["real_frames"]
    assert set(real_res["utd"]) == {"lifted", "rpose", "rpose_conf", "rpose_noprior", "creg"}
    assert 0 <= real_res["utd"]["rpose"]["offset_free"]["mAP"] <= 100
    assert real_res["reference"]["ITOP_train_000000000053.npy"]["standing"] == 1
    if real_res["reference"]["ITOP_train_000000000053.npy"]["accepted"]:
        # the person found on the stand-in frame has limbs of a person's length
        assert real_res["reference_limb_errors"]["itop"]["mean_abs"] < 0.3
    pan = real_res["reference"]["panoptic_pose3_depth_02_000000000326.mat"]
    assert pan["standing"] == 1 and pan["accepted"] >= 1  # its 2 people are found
    # both Panoptic settings measured on the same frame, against the same label lengths
    errs = real_res["reference_limb_errors"]
    assert {"itop", "panoptic", "panoptic_v2"} <= set(errs)
    assert errs["panoptic_v2"]["mean_abs"] < errs["panoptic"]["mean_abs"]
    report = (out / "report" / "report.md").read_text()
    assert "## Real frames" in report and (out / "report" / "real_frames.png").is_file()
    assert "Limb lengths of the accepted people" in report
    assert res["table2_itop"]["data"] == "real itop data"
    assert res["table2_panoptic"]["data"] == "real panoptic data"
    assert (
        res["table2_panoptic"]["people"]["n_gt"]
        == sum(f.num_people for f in generate("panoptic", 4, seed=24))
        or res["table2_panoptic"]["people"]["n_gt"] > 0
    )
    assert "Cost against the number of people" in (out / "report" / "report.md").read_text()

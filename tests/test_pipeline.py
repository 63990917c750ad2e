"""End-to-end pipeline tests with an oracle 2D stage.

The oracle renders the training targets (confidence maps and PAFs) of the
ground-truth 2D joints in place of a CNN, so grouping, lifting, the prior, the
regressor and the bookkeeping are tested on known answers without a trained model.
"""

import numpy as np
import pytest

from rposelib.camera import ITOP_XTION
from rposelib.errors import CheckpointError, ConfigError, ShapeError, ValueRangeError
from rposelib.metrics import evaluate_frames
from rposelib.pipeline import STAGES, Pipeline, default_paths
from rposelib.pose2d.grouping import GroupingParams
from rposelib.pose2d.targets import make_targets, pad_people
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.people import accept_people
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import build_regressor, fit_standardizer, save_regressor
from rposelib.synth import generate


class OracleDetector:
    """Stands in for a Detector: maps drawn from the ground truth of known frames."""

    stride = 4
    input_scale = 1.0

    def __init__(self, frames):
        self.params = GroupingParams()
        self.by_key = {f.depth.tobytes()[:4096] + f.depth[::9, ::9].tobytes(): f for f in frames}

    def predict_maps(self, depth):
        heats, pafs = [], []
        for d in depth:
            f = self.by_key.get(d.tobytes()[:4096] + d[::9, ::9].tobytes())
            h, w = d.shape[0] // self.stride, d.shape[1] // self.stride
            if f is None or not f.people:
                joints = np.zeros((1, 1, 15, 2))
                lab = np.zeros((1, 1, 15), bool)
            else:
                joints, lab = pad_people([f.joints2d()], [f.visible()])
            hm, pf = make_targets(joints, lab, (h, w), self.stride, sigma=1.0)
            heats.append(hm[0])
            pafs.append(pf[0])
        return np.stack(heats), np.stack(pafs)


@pytest.fixture(scope="module")
def itop_frames():
    return generate("itop", 4, seed=123)


@pytest.fixture(scope="module")
def panoptic_frames():
    return generate("panoptic", 3, seed=321)


@pytest.fixture(scope="module")
def prior():
    return LimbPrior.fit(np.concatenate([f.joints3d() for f in generate("itop", 60, seed=5)]))


def _regressor(variant, frames):
    gt = np.concatenate([f.joints3d() for f in frames])
    stats = fit_standardizer(gt + 0.05, gt, shared=variant != "creg")
    return build_regressor(variant, width=32, num_blocks=1, stats=stats, seed=0)


def test_oracle_pipeline_finds_every_person_with_a_small_lifting_error(itop_frames, prior):
    pipe = Pipeline(OracleDetector(itop_frames), prior, variant="lifted")
    depth = np.stack([f.depth for f in itop_frames])
    res = pipe.run(depth, ITOP_XTION)
    assert len(res) == len(itop_frames)
    # the oracle sees the visible joints: people the acceptance rule keeps are found
    expected = [int(accept_people(f.visible())[0].sum()) for f in itop_frames]
    assert [len(r.people) for r in res] == expected
    assert sum(expected) >= 2
    table, rep = evaluate_frames([r.joints3d() for r in res], [f.joints3d() for f in itop_frames])
    assert rep.n_matched == sum(expected) and rep.n_false == 0
    assert table.mMPJPE < 20  # surface points and prior fills, within 20 cm on average
    p = res[0].people[0]
    assert p.joints3d.shape == (15, 3) and p.joints3d.dtype == np.float32
    assert np.isfinite(p.joints3d).all() and p.recovered.dtype == bool
    assert set(pipe.last_timings) == set(STAGES)
    # missed joints come back with the projection of their recovered position
    if p.recovered.any():
        assert np.all(p.joints2d[p.recovered] != 0)


def test_zero_residual_regressor_returns_the_lifted_pose(itop_frames, prior):
    reg = _regressor("rpose", itop_frames)
    pipe = Pipeline(OracleDetector(itop_frames), prior, reg, variant="rpose")
    people = pipe(itop_frames[0].depth, ITOP_XTION)
    assert accept_people(itop_frames[0].visible())[0].all()
    assert len(people) == 1
    np.testing.assert_allclose(people[0].joints3d, people[0].lifted, atol=1e-5)


def test_every_variant_runs_in_a_batch_of_multi_person_frames(panoptic_frames, prior):
    cam = panoptic_frames[0].camera
    depth = np.stack([f.depth for f in panoptic_frames])
    for variant in ("rpose", "rpose_conf", "rpose_noprior", "creg"):
        reg = _regressor(variant, panoptic_frames)
        pipe = Pipeline(OracleDetector(panoptic_frames), prior, reg, variant=variant)
        res = pipe.run(depth, cam)
        # every person is either returned or rejected with a reason
        for r, f in zip(res, panoptic_frames, strict=True):
            assert len(r.people) + len(r.rejected) == r.num_detections
            assert r.num_detections <= f.num_people
            assert all(isinstance(reason, str) and reason for _, reason in r.rejected)
            for p in r.people:
                assert np.isfinite(p.joints3d).all()
        acceptable = sum(int(accept_people(f.visible())[0].sum()) for f in panoptic_frames)
        assert sum(len(r.people) for r in res) >= 0.8 * acceptable


def test_empty_and_garbage_input(itop_frames, prior):
    pipe = Pipeline(OracleDetector(itop_frames), prior, variant="lifted")
    assert pipe(np.zeros(ITOP_XTION.shape, np.float32), ITOP_XTION) == []
    assert pipe.run([], ITOP_XTION) == []
    bad = np.zeros(ITOP_XTION.shape, np.float32)
    bad[3, 3] = np.nan
    with pytest.raises(ValueRangeError, match="NaN"):
        pipe(bad, ITOP_XTION)
    with pytest.raises(ShapeError, match="float32 metres"):
        pipe(np.zeros(ITOP_XTION.shape, np.uint16), ITOP_XTION)
    with pytest.raises(ShapeError, match=r"\(H, W\) = \(240, 320\)"):
        pipe(np.zeros((100, 100), np.float32), ITOP_XTION)
    with pytest.raises(ShapeError, match="Pipeline.run"):
        pipe(np.zeros((2, 240, 320), np.float32), ITOP_XTION)


def test_configuration_errors(itop_frames, prior, tmp_path):
    det = OracleDetector(itop_frames)
    with pytest.raises(ConfigError, match="unknown variant"):
        Pipeline(det, prior, variant="nope")
    with pytest.raises(ConfigError, match="needs a regressor"):
        Pipeline(det, prior, variant="rpose")
    with pytest.raises(ConfigError, match="trained as 'creg'"):
        Pipeline(det, prior, _regressor("creg", itop_frames), variant="rpose")
    with pytest.raises(ConfigError, match="LimbPrior"):
        Pipeline(det, None, variant="lifted")
    with pytest.raises(ConfigError, match="unknown setting"):
        default_paths("kinect")
    with pytest.raises(CheckpointError, match="does not exist"):
        Pipeline.from_pretrained("lifted", detector=tmp_path / "missing.pt")


def test_evaluate_pipeline_scores_every_ground_truth_person(panoptic_frames, prior):
    from rposelib.experiments.evaluation import evaluate_pipeline

    pipe = Pipeline(OracleDetector(panoptic_frames), prior, variant="lifted")
    ev = evaluate_pipeline(pipe, panoptic_frames, batch_size=2)
    n_gt = sum(f.num_people for f in panoptic_frames)
    assert ev.errors.shape == (n_gt, 15) and ev.visible.shape == (n_gt, 15)
    assert ev.report.n_gt == n_gt and len(ev.results) == len(panoptic_frames)
    matched = ev.match[:, 1] >= 0
    assert matched.sum() == ev.report.n_matched
    assert np.isnan(ev.errors[~matched]).all() and np.isfinite(ev.errors[matched]).all()
    # visible joints are lifted from their own surface: their error is small
    e = ev.errors[matched][ev.visible[matched]]
    assert np.median(e) < 0.15
    assert ev.timings["cnn"] >= 0 and 0 <= ev.table.mAP <= 100


def test_from_pretrained_lifts_as_the_regressor_was_trained(itop_frames, tmp_path):
    path = tmp_path / "r.pt"
    save_regressor(path, _regressor("rpose", itop_frames), {"lift_options": {"max_gap": 0.7}})
    assert Pipeline.from_pretrained("rpose", regressor=path).lift_options == LiftOptions(
        max_gap=0.7
    )
    over = Pipeline.from_pretrained("rpose", regressor=path, lift_options=LiftOptions.plain())
    assert over.lift_options == LiftOptions.plain()
    old = tmp_path / "old.pt"  # written before the options were recorded: plain lifting
    save_regressor(old, _regressor("rpose", itop_frames), {"source": "x"})
    assert Pipeline.from_pretrained("rpose", regressor=old).lift_options == LiftOptions.plain()
    # None means the one default everywhere: here, in the pairs and in rpose train3d
    assert Pipeline.from_pretrained("lifted").lift_options == LiftOptions()


def test_shipped_regressors_run_int8_by_default_where_measured():
    from rposelib.pose3d.regressor import FastRegressor, PoseRegressor  # the two classes

    auto = Pipeline.from_pretrained("rpose", "itop")
    assert isinstance(auto.regressor, FastRegressor) and auto.regressor.int8
    paths = default_paths("itop", "rpose")
    given = Pipeline.from_pretrained("rpose", "itop", regressor=paths["regressor"])
    assert isinstance(given.regressor, PoseRegressor)  # a file of unknown int8 loss: fp32
    assert isinstance(Pipeline.from_pretrained("creg", "panoptic").regressor, PoseRegressor)
    fp32 = Pipeline.from_pretrained("rpose", "itop", int8=False)
    frames = generate("itop", 2, seed=99)
    a = auto.run([f.depth for f in frames], frames[0].camera)
    b = fp32.run([f.depth for f in frames], frames[0].camera)
    for ra, rb in zip(a, b, strict=True):
        assert len(ra.people) == len(rb.people)
        if ra.people:  # int8 moves joints by millimetres, not centimetres
            assert np.abs(ra.joints3d() - rb.joints3d()).max() < 0.02
    with pytest.raises(ConfigError, match="int8"):
        Pipeline.from_pretrained("rpose", "itop", int8="fast")


def test_panoptic_v2_setting_outputs_panoptic_joint_definitions():
    """The realistic-world Panoptic regressors put the torso at BodyCenter, near the pelvis."""
    from rposelib.config import DATA_DIR  # only this test names the shipped files
    from rposelib.skeleton import L_HIP, NECK, R_HIP, TORSO

    paths = default_paths("panoptic_v2", "rpose")
    assert paths["regressor"] == DATA_DIR / "regressor" / "panoptic_v2_rpose.pt"
    assert paths["prior"] == DATA_DIR / "prior" / "panoptic_synth.npz"  # ITOP-anatomy lifting
    frames = generate("panoptic_v2", 3, seed=41)
    spans = {}
    for setting in ("panoptic", "panoptic_v2"):
        pipe = Pipeline.from_pretrained("rpose", setting)
        people = [p.joints3d for r in pipe.run([f.depth for f in frames], frames[0].camera)
                  for p in r.people]  # fmt: skip
        assert len(people) >= 3
        j = np.stack(people)
        hips = 0.5 * (j[:, L_HIP] + j[:, R_HIP])
        spans[setting] = (
            float(np.median(np.linalg.norm(j[:, NECK] - j[:, TORSO], axis=-1))),
            float(np.median(np.linalg.norm(j[:, TORSO] - hips, axis=-1))),
        )
    # real Panoptic labels (official_stats): Neck-Torso ~0.50 m, Torso-Hip ~0.10 m;
    # ITOP's anatomy puts the torso at mid-spine, about halfway
    neck_torso, torso_hip = spans["panoptic_v2"]
    assert neck_torso > 0.38 and torso_hip < 0.16
    assert spans["panoptic"][1] > torso_hip + 0.05

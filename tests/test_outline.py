"""The zero outline (a first-world sensor artefact), peak confidences, the CNN without it."""

from __future__ import annotations

import numpy as np
import pytest

from rposelib.errors import ShapeError
from rposelib.pose2d.detector import Detector
from rposelib.synth import generate
from rposelib.synth.realism import with_zero_outline, without_zero_outline


def _scene() -> tuple[np.ndarray, np.ndarray]:
    depth = np.full((40, 50), 4.0, np.float32)
    mask = np.zeros((40, 50), bool)
    mask[10:30, 20:30] = True
    depth[mask] = 2.5
    return depth, mask


def test_the_outline_zeroes_a_ring_outside_the_people_only() -> None:
    depth, mask = _scene()
    out = with_zero_outline(depth, [mask], width=1)
    ring = np.zeros_like(mask)
    ring[9:31, 19:31] = True
    ring &= ~mask
    assert np.all(out[ring] == 0) and np.all(out[mask] == 2.5)
    assert np.all(out[~ring & ~mask] == 4.0)
    assert depth[9, 19] == 4.0  # the input is not touched


def test_removing_the_outline_fills_it_from_the_background() -> None:
    depth, mask = _scene()
    ringed = with_zero_outline(depth, [mask], width=1)
    back = without_zero_outline(ringed, [mask])
    np.testing.assert_array_equal(back, depth)
    alone = np.where(mask, depth, 0).astype(np.float32)  # background removed: nothing to fill
    np.testing.assert_array_equal(without_zero_outline(alone, [mask]), alone)


def test_outline_shapes_are_checked() -> None:
    depth, mask = _scene()
    with pytest.raises(ShapeError, match="mask"):
        with_zero_outline(depth, [mask[:5]])
    with pytest.raises(ShapeError, match="depth"):
        without_zero_outline(depth[None], [mask])


def test_joint_confidences_read_the_map_at_the_joints() -> None:
    det = Detector.from_checkpoint()
    f = generate("itop", 1, seed=5)[0]
    j2 = np.stack([p.joints2d for p in f.people]).astype(np.float64)
    j2[0, 0] = (-500.0, 10.0)  # off the image
    j2[0, 1] = np.nan
    (conf,) = det.joint_confidences(f.depth, [j2])
    assert conf.shape == (len(f.people), 15)
    assert np.isnan(conf[0, 0]) and np.isnan(conf[0, 1])
    ok = conf[0, 2:]
    assert np.all((ok >= 0) & (ok <= 1.0 + 1e-6))
    assert np.nanmean(ok) > 0.3  # the shipped MPM is sure where a synthetic person stands
    with pytest.raises(ShapeError, match="joint sets"):
        det.joint_confidences(f.depth, [j2, j2])


def _realistic_detectors() -> list[str]:
    """The committed detectors trained on the realistic world (its presets in their provenance)."""
    from rposelib.checkpoints import load_checkpoint
    from rposelib.config import DATA_DIR

    out = []
    for path in sorted((DATA_DIR / "pose2d").glob("*.pt")):
        prov = load_checkpoint(path, kind="pose2d").get("trained_on") or {}
        if "_v2" in str(prov.get("synth") or "") + str(prov.get("command") or ""):
            out.append(path.name)
    return out


@pytest.mark.parametrize("name", _realistic_detectors())
def test_a_realistic_world_detector_ignores_the_zero_outline(name) -> None:
    """Issue 16: adding or removing a 1-px zero outline around the people of real-like
    frames moves the CNN's peak confidences at the joints by < 0.03 on average."""
    from rposelib.config import DATA_DIR

    det = Detector.from_checkpoint(DATA_DIR / "pose2d" / name)
    frames = generate("itop_v2", 8, seed=778)
    masks = [[p.mask for p in f.people] for f in frames]
    joints = [np.stack([p.joints2d for p in f.people]) for f in frames]
    vis = np.concatenate([np.stack([p.visible for p in f.people]) for f in frames])
    variants = {
        "as is": [f.depth for f in frames],
        "outline added": [
            with_zero_outline(f.depth, m) for f, m in zip(frames, masks, strict=True)
        ],
        "outline removed": [
            without_zero_outline(f.depth, m) for f, m in zip(frames, masks, strict=True)
        ],
    }
    conf = {
        k: np.concatenate(det.joint_confidences(np.stack(d), joints))[vis]
        for k, d in variants.items()
    }
    assert np.nanmean(conf["as is"]) > 0.5  # it does see the people
    for k in ("outline added", "outline removed"):
        change = float(np.nanmean(np.abs(conf[k] - conf["as is"])))
        assert change < 0.03, f"{name}: {k} moves the peak confidences by {change:.3f}"


def test_there_is_a_realistic_world_detector_to_check() -> None:
    assert _realistic_detectors(), "no detector in data/pose2d was trained on the realistic world"

"""Tests of rposelib.synth.sequence: synthetic sequences of people moving over time."""

from __future__ import annotations

import numpy as np
import pytest

from rposelib import skeleton as sk
from rposelib.cli import main
from rposelib.datasets.shards import load_frames
from rposelib.errors import ConfigError, ValueRangeError
from rposelib.synth.poses import ANGLE_LIMITS
from rposelib.synth.sequence import (
    MIN_GAP,
    SPEED_RANGE,
    generate_sequence,
    iter_sequence,
    sequence_states,
)


@pytest.fixture(scope="module")
def itop_seq():
    return generate_sequence("itop", 8, seed=3)


@pytest.fixture(scope="module")
def panoptic_seq():
    # a slow frame rate spreads few frames over 6 s of people moving in the dome
    return generate_sequence("panoptic", 12, seed=4, fps=2.0, people=(4, 4))


@pytest.fixture(scope="module")
def long_states():
    # 90 s of a three-person dome at 10 frames/s, without rendering
    return sequence_states("panoptic", 900, seed=5, fps=10.0, people=(3, 3))


def _same(a, b):
    assert a.depth.tobytes() == b.depth.tobytes()
    assert a.meta == b.meta
    assert [p.person_id for p in a.people] == [p.person_id for p in b.people]
    for p, q in zip(a.people, b.people, strict=True):
        assert p.joints3d.tobytes() == q.joints3d.tobytes()
        assert np.array_equal(p.visible, q.visible) and np.array_equal(p.mask, q.mask)


# -- determinism -----------------------------------------------------------------------------------
def test_same_seed_gives_identical_frames_and_prefixes(itop_seq):
    again = generate_sequence("itop", 8, seed=3)
    for a, b in zip(itop_seq, again, strict=True):
        _same(a, b)
    short = list(iter_sequence("itop", 3, seed=3))
    for a, b in zip(short, itop_seq[:3], strict=True):
        _same(a, b)
    other = generate_sequence("itop", 1, seed=4)[0]
    assert other.depth.tobytes() != itop_seq[0].depth.tobytes()


def test_multi_person_prefix_is_byte_identical(panoptic_seq):
    short = generate_sequence("panoptic", 3, seed=4, fps=2.0, people=(4, 4))
    for a, b in zip(short, panoptic_seq[:3], strict=True):
        _same(a, b)


def test_states_do_not_depend_on_the_number_of_frames():
    long = sequence_states("panoptic", 300, seed=8, fps=10.0)
    short = sequence_states("panoptic", 120, seed=8, fps=10.0)
    for a, b in zip(short, long[:120], strict=True):
        assert np.array_equal(a.track_ids, b.track_ids)
        assert a.joints_room.tobytes() == b.joints_room.tobytes()


# -- identities ------------------------------------------------------------------------------------
def test_identities_persist_and_new_people_get_new_ids(long_states):
    seen: dict[int, list[int]] = {}
    stature: dict[int, float] = {}
    for s in long_states:
        assert s.num_people <= 3
        assert len(set(s.track_ids.tolist())) == s.num_people
        for k, pid in enumerate(s.track_ids.tolist()):
            seen.setdefault(pid, []).append(s.index)
            stature.setdefault(pid, float(s.bodies.stature[k]))
            assert s.bodies.stature[k] == stature[pid]  # the same body all along
    ids = sorted(seen)
    assert ids == list(range(len(ids)))  # numbered in order of appearance
    assert len(ids) > 3  # people left and others came
    for pid, frames in seen.items():
        # one unbroken stay per identity: an id is never used again after its person left
        assert frames == list(range(frames[0], frames[-1] + 1)), pid
    firsts = [seen[i][0] for i in ids]
    assert firsts == sorted(firsts)
    assert all(f == 0 for f in firsts[:3]) and all(f > 0 for f in firsts[3:])


def test_people_walk_in_and_out_of_the_field_of_view(long_states):
    cam = generate_sequence("panoptic", 1, seed=5, fps=10.0, people=(3, 3))[0].camera
    stays: dict[int, list] = {}
    for s in long_states:
        jc = s.joints_camera()
        for k, pid in enumerate(s.track_ids.tolist()):
            stays.setdefault(pid, []).append((s.index, jc[k]))
    last_index = long_states[-1].index
    ends = [stay[0] for stay in stays.values() if stay[0][0] > 0]  # walked in
    ends += [stay[-1] for stay in stays.values() if stay[-1][0] < last_index]  # walked out
    assert len(ends) >= 2
    for _, jc in ends:
        assert np.all(jc[:, 2] > 0)
        uv, _ = cam.project(jc)
        assert np.all((uv[:, 0] < 0) | (uv[:, 0] >= cam.width))


# -- plausibility ----------------------------------------------------------------------------------
def test_motion_is_smooth_separated_on_the_floor_and_within_limits():
    states = sequence_states("panoptic", 450, seed=6, people=(4, 4))  # 15 s at 30 fps
    biggest = 0.0
    for a, b in zip(states[:-1], states[1:], strict=True):
        common, ia, ib = np.intersect1d(a.track_ids, b.track_ids, return_indices=True)
        if common.size:
            biggest = max(biggest, float(np.abs(a.joints_room[ia] - b.joints_room[ib]).max()))
    assert biggest < 0.15
    walking = 0
    for s in states:
        for key, (lo, hi) in ANGLE_LIMITS.items():
            assert np.all(s.params[key] >= lo - 1e-9) and np.all(s.params[key] <= hi + 1e-9), key
        feet = s.joints_room[:, [sk.R_FOOT, sk.L_FOOT], 1]
        assert np.all(feet >= 0.0) and np.all(feet.min(axis=1) < 0.2)
        assert np.all(s.joints_room[..., 1] >= -1e-9)
        hips = (s.joints_room[:, sk.R_HIP] + s.joints_room[:, sk.L_HIP])[:, [0, 2]] / 2
        d = np.linalg.norm(hips[:, None] - hips[None], axis=-1) + 9 * np.eye(len(hips))
        assert np.all(d > MIN_GAP - 0.15)
        assert np.all(s.speed <= SPEED_RANGE[1] + 1e-9)
        walking += sum(a == "walking" for a in s.actions)
    assert walking > 0


def test_walking_keeps_the_stance_foot_planted(long_states):
    slip, speed = [], []
    prev = {}
    for s in long_states:
        for k, pid in enumerate(s.track_ids.tolist()):
            feet = s.joints_room[k, [sk.R_FOOT, sk.L_FOOT]]
            low = int(np.argmin(feet[:, 1]))
            last = prev.get(pid)
            if s.speed[k] > 0.3 and last is not None and last[0] == s.index - 1 and last[1] == low:
                slip.append(np.linalg.norm(feet[low, [0, 2]] - last[2][[0, 2]]) * 10.0)
                speed.append(s.speed[k])
            prev[pid] = (s.index, low, feet[low])
    assert len(slip) > 50
    assert np.median(slip) < 0.35 * np.median(speed)


# -- frames ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["itop", "panoptic"])
def test_frame_contract(which, itop_seq, panoptic_seq):
    frames = itop_seq if which == "itop" else panoptic_seq
    fps = 30.0 if which == "itop" else 2.0
    for i, f in enumerate(frames):
        H, W = f.camera.shape
        assert f.depth.shape == (H, W) and f.depth.dtype == np.float32
        assert np.all(np.isfinite(f.depth)) and f.depth.min() >= 0.0
        m = f.meta
        assert m["source"] == "synth" and m["preset"] == which and m["sequence"] is True
        assert m["index"] == i and m["fps"] == fps and m["time_s"] == pytest.approx(i / fps)
        assert m["track_ids"] == [p.person_id for p in f.people]
        assert len(m["actions"]) == f.num_people and set(m["track_ids"]) <= set(m["present_ids"])
        inst = f.instance_map()
        for k, p in enumerate(f.people):
            assert p.joints3d.shape == (sk.NUM_JOINTS, 3) and p.joints3d.dtype == np.float32
            assert p.joints2d.dtype == np.float32 and p.visible.dtype == bool
            assert p.mask.shape == (H, W) and p.mask.dtype == bool
            uv = np.floor(p.joints2d + 0.5).astype(int)
            inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            assert inside.any()  # listed only with a joint in the image
            assert not p.visible[~inside].any()
            # a visible joint's pixel shows that person
            u, v = uv[p.visible, 0], uv[p.visible, 1]
            assert np.all(inst[v, u] == k + 1)
    if which == "itop":
        assert all(f.num_people == 1 for f in frames)


def test_people_occlude_one_another(panoptic_seq):
    hidden_by_other = 0
    for f in panoptic_seq:
        inst = f.instance_map()
        H, W = inst.shape
        for k, p in enumerate(f.people):
            uv = np.floor(p.joints2d + 0.5).astype(int)
            inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            j = ~p.visible & inside
            owner = inst[uv[j, 1], uv[j, 0]]
            hidden_by_other += int(np.sum((owner > 0) & (owner != k + 1)))
    assert hidden_by_other > 0


def test_cli_writes_a_sequence_to_shards(tmp_path, capsys):
    out = tmp_path / "seq"
    rc = main(["generate", "--preset", "itop", "--frames", "5", "--seed", "3", "--sequence",
               "--shard-size", "3", "--out", str(out), "--quiet"])  # fmt: skip
    assert rc == 0 and "sequence" in capsys.readouterr().out
    back = load_frames(out)
    ref = generate_sequence("itop", 5, seed=3)
    assert len(back) == 5
    for a, b in zip(back, ref, strict=True):
        assert a.depth.tobytes() == b.depth.tobytes()
        assert [p.person_id for p in a.people] == [p.person_id for p in b.people]
        assert a.meta["time_s"] == b.meta["time_s"] and a.meta["track_ids"] == b.meta["track_ids"]
        assert a.meta["sequence"] is True and a.meta["fps"] == 30.0
    bad = tmp_path / "bad"
    assert main(["generate", "--preset", "itop_v2", "--frames", "2", "--sequence",
                 "--out", str(bad), "--quiet"]) == 1  # fmt: skip
    assert main(["generate", "--preset", "itop", "--frames", "2", "--sequence", "--fps", "0",
                 "--out", str(bad), "--quiet"]) == 1  # fmt: skip
    assert "fps" in capsys.readouterr().err


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueRangeError, match="n_frames"):
        generate_sequence("itop", 0, seed=1)
    for fps in (0, -5.0, float("nan")):
        with pytest.raises(ValueRangeError, match="fps"):
            generate_sequence("itop", 2, seed=1, fps=fps)
    with pytest.raises(ConfigError, match="unknown synthetic preset"):
        generate_sequence("nope", 2, seed=1)
    with pytest.raises(ConfigError, match="itop"):
        generate_sequence("panoptic_v2", 2, seed=1)
    with pytest.raises(ValueRangeError, match="seed"):
        sequence_states("itop", 2, seed=-1)
    with pytest.raises(ValueRangeError, match="people"):
        generate_sequence("itop", 2, seed=1, people=(2, 3))

"""Tests of rposelib.synth: contracts, determinism, bodies, visibility, sensor model, CLI."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rposelib import skeleton as sk
from rposelib.camera import ITOP_XTION, PANOPTIC_KINECT2
from rposelib.errors import ConfigError, DataFormatError, ValueRangeError
from rposelib.synth import compute_visibility, generate, iter_frames, make_frame
from rposelib.synth.body import (  # noqa: E402
    MEAN_STATURE,
    STATURE_RANGE,
    body_primitives,
    joint_radii,
    sample_bodies,
)
from rposelib.synth.poses import (  # noqa: E402
    ACTIONS,
    ANGLE_LIMITS,
    forward_kinematics,
    sample_pose_params,
)
from rposelib.synth.sensor import KINECT_V2, XTION, quantize_mm


@pytest.fixture(scope="module")
def itop_frames():
    return generate("itop", 6, seed=11)


@pytest.fixture(scope="module")
def panoptic_frames():
    return generate("panoptic", 4, seed=12)


# -- contracts -------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["itop", "panoptic"])
def test_frame_contract(which, itop_frames, panoptic_frames):
    frames = itop_frames if which == "itop" else panoptic_frames
    cam = ITOP_XTION if which == "itop" else PANOPTIC_KINECT2
    for i, f in enumerate(frames):
        assert f.camera == cam
        assert f.depth.shape == cam.shape and f.depth.dtype == np.float32
        assert np.all(np.isfinite(f.depth)) and f.depth.min() == 0.0  # holes exist
        valid = f.depth > 0
        assert 0.4 < valid.mean() < 1.0
        assert f.depth[valid].min() >= 0.5 and f.depth.max() <= 8.0
        assert f.meta["source"] == "synth" and f.meta["preset"] == which
        assert f.meta["seed"] == (11 if which == "itop" else 12) and f.meta["index"] == i
        n = f.num_people
        assert (n == 1) if which == "itop" else (2 <= n <= 5)
        assert len(f.meta["actions"]) == n
        for p in f.people:
            assert p.joints3d.shape == (sk.NUM_JOINTS, 3) and p.joints3d.dtype == np.float32
            assert p.joints2d.shape == (sk.NUM_JOINTS, 2) and p.joints2d.dtype == np.float32
            assert p.visible.dtype == bool and p.valid.all()
            assert p.mask.shape == cam.shape and p.mask.dtype == bool and p.mask.any()
            uv, z = cam.project(p.joints3d)
            np.testing.assert_allclose(uv, p.joints2d, atol=1e-3)
            lo, hi = (1.5, 5.5) if which == "itop" else (1.0, 5.5)
            assert lo < float(np.median(z)) < hi
        inst = f.instance_map()
        assert inst.max() <= n


def test_depth_is_whole_millimetres(itop_frames, panoptic_frames):
    for f in itop_frames + panoptic_frames:
        mm = f.depth.astype(np.float64) * 1000
        assert np.all(np.abs(mm - np.rint(mm)) < 1e-3)
        assert np.array_equal(quantize_mm(f.depth), f.depth)


# -- determinism -----------------------------------------------------------------------------------
def _same(a, b) -> bool:
    if not np.array_equal(a.depth, b.depth) or a.meta != b.meta or a.num_people != b.num_people:
        return False
    return all(
        np.array_equal(p.joints3d, q.joints3d)
        and np.array_equal(p.visible, q.visible)
        and np.array_equal(p.mask, q.mask)
        for p, q in zip(a.people, b.people, strict=True)
    )


def test_deterministic_and_splittable(itop_frames):
    again = generate("itop", 6, seed=11)
    assert all(_same(a, b) for a, b in zip(itop_frames, again, strict=True))
    part = list(iter_frames("itop", 2, 11, start=3))
    assert _same(part[0], itop_frames[3]) and _same(part[1], itop_frames[4])
    assert _same(make_frame("itop", 11, 5), itop_frames[5])
    other = generate("itop", 1, seed=12)[0]
    assert not np.array_equal(other.depth, itop_frames[0].depth)


# -- bad arguments ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, exc, words",
    [
        (("itop", 0, 0), ValueRangeError, "n_frames"),
        (("itop", -3, 0), ValueRangeError, "n_frames"),
        (("itop", 2.5, 0), ValueRangeError, "integer"),
        (("kinect", 1, 0), ConfigError, "itop"),
        (("itop", 1, -1), ValueRangeError, "seed"),
    ],
)
def test_bad_arguments(args, exc, words):
    with pytest.raises(exc, match=words):
        generate(*args)
    with pytest.raises(exc, match=words):
        next(iter_frames(*args))


# -- bodies and poses ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def posed():
    rng = np.random.default_rng(3)
    n = 660
    actions = [ACTIONS[i % len(ACTIONS)] for i in range(n)]
    bodies = sample_bodies(rng, n)
    params = sample_pose_params(rng, actions)
    joints, frames = forward_kinematics(params, bodies)
    return bodies, params, joints, frames


def test_limb_lengths_match_itop(posed):
    bodies, _, joints, _ = posed
    lengths = sk.limb_lengths(joints)
    for family, ref in sk.ITOP_MEAN_LIMB_LENGTHS.items():
        idx = [i for i in range(sk.NUM_LIMBS) if sk.limb_family(i) == family]
        mean = lengths[:, idx].mean()
        assert abs(mean - ref) / ref < 0.05, (family, mean, ref)
    assert STATURE_RANGE[0] <= bodies.stature.min() and bodies.stature.max() <= STATURE_RANGE[1]
    assert abs(bodies.stature.mean() - MEAN_STATURE) < 0.03
    assert bodies.stature.std() > 0.05 and bodies.build.std() > 0.1


def test_angles_within_limits(posed):
    _, params, _, _ = posed
    for key, (lo, hi) in ANGLE_LIMITS.items():
        assert params[key].min() >= lo and params[key].max() <= hi, key


def test_joints_inside_body(posed):
    bodies, _, joints, frames = posed
    prims = body_primitives(joints, frames, bodies)
    n = joints.shape[0]
    owner = np.repeat(np.arange(n), sk.NUM_JOINTS)
    assert prims.contains(joints.reshape(-1, 3), owner).all()
    # a point well outside the body is outside
    far = joints[:, sk.TORSO] + np.array([0.0, 0.0, 1.0])
    assert not prims.contains(far, np.arange(n)).any()


def test_actions_shape_the_pose(posed):
    _, params, joints, _ = posed
    acts = np.asarray([ACTIONS[i % len(ACTIONS)] for i in range(joints.shape[0])])
    y = joints[..., 1]
    hands_up = np.maximum(y[:, sk.R_HAND], y[:, sk.L_HAND]) > y[:, sk.NECK]
    assert hands_up[acts == "waving"].mean() > 0.6
    assert hands_up[acts == "standing"].mean() < 0.05
    # bending and squatting bring the head down relative to standing
    head = y[:, sk.HEAD] - np.minimum(y[:, sk.R_FOOT], y[:, sk.L_FOOT])
    assert head[acts == "bending"].mean() < head[acts == "standing"].mean() - 0.3
    assert head[acts == "squatting"].mean() < head[acts == "standing"].mean() - 0.3
    # mirroring: the acting arm is the left one about half of the time
    wave = acts == "waving"
    left_up = y[wave, sk.L_HAND] > y[wave, sk.R_HAND]
    assert 0.25 < left_up.mean() < 0.75


def test_feet_on_floor(itop_frames):
    # the lowest joint of a standing person is a foot, 4-15 cm above the floor plane;
    # the floor is where most of the bottom image rows are, so check the foot's
    # height through the camera pose stored in the meta
    for f in itop_frames:
        p = f.people[0]
        t = np.deg2rad(f.meta["camera_tilt_deg"])
        h = f.meta["camera_height_m"]
        # room height of a camera-frame point: h - (y cos t + z sin t)
        height = h - (p.joints3d[:, 1] * np.cos(t) + p.joints3d[:, 2] * np.sin(t))
        feet = height[[sk.R_FOOT, sk.L_FOOT]].min()
        assert 0.03 < feet < 0.2, (f.meta["actions"], feet)
        assert height[sk.HEAD] > 0.5


# -- visibility ------------------------------------------------------------------------------------
def test_visibility_agrees_with_render(itop_frames, panoptic_frames):
    n_vis = n_occl = 0
    for f in itop_frames + panoptic_frames:
        inst = f.instance_map()
        H, W = f.depth.shape
        for i, p in enumerate(f.people):
            u = np.floor(p.joints2d[:, 0] + 0.5).astype(int)
            v = np.floor(p.joints2d[:, 1] + 0.5).astype(int)
            inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
            assert not p.visible[~inside].any()
            uc, vc = np.clip(u, 0, W - 1), np.clip(v, 0, H - 1)
            own = inst[vc, uc] == i + 1
            # visible => the person's own surface is at the joint pixel
            assert own[p.visible].all()
            # covered by someone else (or background) => not visible
            assert not p.visible[inside & ~own].any()
            # visible joints with a reading: the surface is a little in front of the joint
            d = f.depth[vc, uc]
            ok = p.visible & (d > 0)
            dz = p.joints3d[ok, 2] - d[ok]
            assert np.all(dz > -0.06) and np.all(dz < 0.4)
            n_vis += int(p.visible.sum())
            n_occl += int((inside & ~own).sum())
    assert n_vis > 0 and n_occl > 0  # panoptic people occlude each other


def test_lifted_surface_differs_from_joint_along_the_ray(itop_frames):
    dz_all, lat_all = [], []
    for f in itop_frames:
        p = f.people[0]
        u = np.floor(p.joints2d[:, 0] + 0.5).astype(int)
        v = np.floor(p.joints2d[:, 1] + 0.5).astype(int)
        ok = p.visible.copy()
        ok[ok] &= f.depth[v[ok], u[ok]] > 0
        z = f.depth[v[ok], u[ok]]
        lifted = f.camera.lift(np.stack([u[ok], v[ok]], -1).astype(np.float32), z)
        diff = p.joints3d[ok] - lifted
        dz_all.append(diff[:, 2])
        lat_all.append(np.linalg.norm(diff[:, :2], axis=1))
    dz = np.concatenate(dz_all)
    lat = np.concatenate(lat_all)
    assert 0.03 < np.median(dz) < 0.15  # surface in front of the joint by a body radius
    assert np.median(lat) < 0.4 * np.median(dz)  # mostly along the viewing axis


def test_compute_visibility_rule():
    depth = np.full((10, 10), 3.0, np.float32)
    inst = np.zeros((10, 10), np.uint8)
    inst[2:8, 2:8] = 1
    depth[2:8, 2:8] = 2.0
    j3 = np.zeros((1, sk.NUM_JOINTS, 3))
    j3[..., 2] = 2.1
    j2 = np.full((1, sk.NUM_JOINTS, 2), 5.0)
    j2[0, 1] = (0.0, 0.0)  # on the background
    j2[0, 2] = (20.0, 5.0)  # outside the image
    j3[0, 3, 2] = 2.5  # far behind the surface: self-occluded
    radii = np.full((1, sk.NUM_JOINTS), 0.1)
    vis = compute_visibility(j3, j2, radii, depth, inst)
    expected = np.ones(sk.NUM_JOINTS, bool)
    expected[[1, 2, 3]] = False
    np.testing.assert_array_equal(vis[0], expected)
    assert joint_radii(sample_bodies(np.random.default_rng(0), 2)).shape == (2, sk.NUM_JOINTS)


# -- sensor model ----------------------------------------------------------------------------------
@pytest.mark.parametrize("sensor", [XTION, KINECT_V2])
def test_sensor_model(sensor):
    H, W = 120, 160
    z = np.zeros((H, W), np.float32)
    z[:, :40] = 1.0
    z[:, 40:80] = 3.0
    z[:, 80:120] = 4.0
    z[:, 120:] = 9.0  # beyond range
    z[:10] = 0.0  # nothing hit
    out = sensor.apply(z, np.random.default_rng(0), focal=285.0)
    assert out.dtype == np.float32 and out.shape == z.shape and np.all(np.isfinite(out))
    assert np.array_equal(quantize_mm(out), out)
    assert np.all(out[:10] == 0) and np.all(out[:, 120:] == 0)
    valid = out > 0
    assert valid[10:, :120].mean() > 0.8
    # invalid at the discontinuities, errors grow with distance
    assert valid[10:, 38:42].mean() < valid[10:, 10:30].mean()
    e1 = np.abs(out[10:, 5:35][valid[10:, 5:35]] - 1.0)
    e4 = np.abs(out[10:, 85:115][valid[10:, 85:115]] - 4.0)
    assert e1.mean() < e4.mean() < 0.05
    # same generator state -> same output
    again = sensor.apply(z, np.random.default_rng(0), focal=285.0)
    assert np.array_equal(out, again)


# -- CLI -------------------------------------------------------------------------------------------
def test_cli_generate(tmp_path, capsys):
    from rposelib.cli import main
    from rposelib.datasets.shards import load_frames

    out = tmp_path / "gen"
    rc = main(["generate", "--preset", "panoptic", "--frames", "3", "--seed", "5",
               "--out", str(out), "--shard-size", "2", "--quiet"])  # fmt: skip
    assert rc == 0
    assert "wrote 3 panoptic frames" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [
        "shard-00000.npz",
        "shard-00001.npz",
        "shard-manifest.json",
    ]
    loaded = load_frames(out)
    ref = generate("panoptic", 3, seed=5)
    assert all(_same(a, b) for a, b in zip(loaded, ref, strict=True))
    # existing shards are not overwritten silently; bad arguments fail cleanly
    assert (
        main(["generate", "--preset", "itop", "--frames", "1", "--out", str(out), "--quiet"]) == 1
    )
    with pytest.raises(SystemExit) as e:  # checked when parsed: a usage error, nothing made
        main(["generate", "--preset", "itop", "--frames", "0", "--out", str(tmp_path / "x")])
    assert e.value.code == 2 and not (tmp_path / "x").exists()


# -- statistics helpers ----------------------------------------------------------------------------
def test_stats_helpers(itop_frames, panoptic_frames):
    from rposelib.synth import stats

    frames = itop_frames + panoptic_frames
    occ = stats.occlusion_breakdown(frames)
    assert abs(sum(occ.values()) - 1.0) < 1e-9
    assert occ["visible"] == pytest.approx(np.mean(np.concatenate([f.visible() for f in frames])))
    table = stats.limb_length_table(frames)
    assert set(table) == set(sk.ITOP_MEAN_LIMB_LENGTHS)
    vis = stats.visibility_by_joint(frames)
    assert vis.shape == (sk.NUM_JOINTS,) and np.all((vis >= 0) & (vis <= 1))
    dz, joint = stats.surface_offsets(frames)
    assert dz.shape == joint.shape and dz.size > 50
    d = stats.person_distances(frames)
    assert d.shape == (sum(f.num_people for f in frames),) and np.all(d > 1.0)


def test_visibility_recomputed_from_clean_render():
    from rposelib.synth import make_frame_and_render
    from rposelib.synth.body import BodyShape

    frame, clean, inst = make_frame_and_render("panoptic", 12, 1)
    assert _same(frame, make_frame("panoptic", 12, 1))
    assert clean.dtype == np.float32 and clean.shape == frame.depth.shape
    np.testing.assert_array_equal(frame.instance_map(), inst)
    # holes of the sensor model only remove readings (or move them by the noise)
    both = (frame.depth > 0) & (clean > 0)
    assert np.median(np.abs(frame.depth[both] - clean[both])) < 0.01
    assert np.all(frame.depth[clean == 0] == 0)
    st = np.asarray(frame.meta["stature_m"])
    shape = BodyShape(stature=st, build=np.asarray(frame.meta["build"]),
                      lengths=np.zeros((len(st), 8)), scale=st / MEAN_STATURE)  # fmt: skip
    radii = joint_radii(shape)
    vis = compute_visibility(frame.joints3d(), frame.joints2d(), radii, clean, inst)
    assert (vis == frame.visible()).mean() > 0.99  # radii from rounded meta: ties may differ
    with pytest.raises(ValueRangeError, match="index"):
        make_frame("itop", 1, -1)
    with pytest.raises(ValueRangeError, match="seed"):
        make_frame("itop", -5, 0)


@settings(max_examples=6, deadline=None)
@given(
    preset=st.sampled_from(["itop", "panoptic"]),
    seed=st.integers(0, 2**32 - 1),
    index=st.integers(0, 10**6),
)
def test_any_frame_keeps_the_contract(preset, seed, index):
    f = make_frame(preset, seed, index)
    assert f.meta["seed"] == seed and f.meta["index"] == index
    assert np.all(np.isfinite(f.depth)) and f.depth.min() >= 0 and (f.depth > 0).mean() > 0.3
    lo, hi = (1, 1) if preset == "itop" else (2, 5)
    assert lo <= f.num_people <= hi
    for p in f.people:
        assert np.all(p.joints3d[:, 2] > 0.5) and p.mask.any()
        lengths = sk.limb_lengths(p.joints3d)
        assert np.all(lengths > 0.1) and np.all(lengths < 0.7)


def test_people_override_places_a_crowd_and_is_checked():
    from rposelib.errors import ValueRangeError
    from rposelib.synth import generate

    frames = generate("panoptic", 2, seed=5, people=(7, 7))
    assert all(5 <= f.num_people <= 7 for f in frames)
    assert generate("itop", 1, seed=5, people=(1, 1))[0].num_people == 1
    with pytest.raises(ValueRangeError, match="exactly one person"):
        generate("itop", 1, seed=5, people=(2, 2))
    # the default stream is unchanged by the option's existence
    a = generate("panoptic", 1, seed=5)[0]
    b = generate("panoptic", 1, seed=5, people=None)[0]
    assert np.array_equal(a.depth, b.depth)
    for bad in ((0, 2), (3, 2), (1, 99), "x"):
        with pytest.raises(ValueRangeError, match="people"):
            generate("panoptic", 1, seed=5, people=bad)


# -- rpose generate --resume -----------------------------------------------------------------------
def _gen_argv(out, *extra: str) -> list[str]:
    return ["generate", "--preset", "itop", "--frames", "5", "--seed", "9", "--shard-size", "2",
            "--out", str(out), "--quiet", *extra]  # fmt: skip


def _files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _stop_after_first_shard(out) -> None:
    """Rewind a finished set to where a writer stopped after shard 1 of 3 stands: the manifest
    as it was then, shard 2 renamed into place but not listed, a leftover temporary file."""
    mpath = out / "shard-manifest.json"
    doc = json.loads(mpath.read_text())
    doc["complete"] = False
    doc["shards"] = doc["shards"][:1]
    del doc["frames"]
    mpath.write_text(json.dumps(doc, indent=1, sort_keys=True), encoding="utf-8")
    (out / "shard-00002.npz").unlink()
    (out / "shard-00002.npz.tmp").write_bytes(b"half")


def test_generate_resume_continues_a_stopped_run_byte_for_byte(tmp_path, monkeypatch, capsys):
    from rposelib.cli import main
    from rposelib.datasets.shards import list_shards, shard_progress

    gen = sys.modules["rposelib.synth.generate"]  # the module rpose generate renders with

    ref = tmp_path / "ref"
    assert main(_gen_argv(ref)) == 0
    want = _files(ref)
    assert len(want) == 4  # 3 shards and the manifest

    # a run stopped (Ctrl-C) while rendering frame 4: shard 1 of 3 written
    real = gen.iter_frames

    def stopping(*a, **kw):
        for k, f in enumerate(real(*a, **kw)):
            if k == 3:
                raise KeyboardInterrupt
            yield f

    out = tmp_path / "stopped"
    monkeypatch.setattr(gen, "iter_frames", stopping)
    with pytest.raises(KeyboardInterrupt):
        main(_gen_argv(out))
    monkeypatch.setattr(gen, "iter_frames", real)
    prog = shard_progress(out)
    assert not prog.complete and prog.frames_done == 2 and len(prog.shards) == 1
    with pytest.raises(DataFormatError, match="incomplete"):
        list_shards(out)  # a stopped set is not taken for a whole one
    capsys.readouterr()

    rendered = []

    def counting(*a, **kw):
        rendered.append(kw.get("start", 0))
        return real(*a, **kw)

    monkeypatch.setattr(gen, "iter_frames", counting)
    assert main(_gen_argv(out, "--resume")) == 0
    assert rendered == [2]  # only frames 2..4 were made again
    assert "wrote 3 itop frames after the 2 already written" in capsys.readouterr().out
    assert _files(out) == want

    # resuming a complete set changes nothing and says so
    assert main(_gen_argv(out, "--resume")) == 0
    assert "already complete: 5 frames in 3 shard(s)" in capsys.readouterr().out
    assert _files(out) == want and rendered == [2]

    # other arguments than the stopped run's: refused, nothing written
    _stop_after_first_shard(out)
    assert main(_gen_argv(out, "--resume", "--compression", "3")) == 1
    assert "cannot resume" in capsys.readouterr().err
    # the same arguments with two workers: the rest rendered in parallel, the same bytes
    monkeypatch.setattr(gen, "iter_frames", real)
    assert main(_gen_argv(out, "--resume", "--workers", "2")) == 0
    assert _files(out) == want


def test_generate_resume_of_a_sequence_drops_the_frames_written(tmp_path, capsys):
    from rposelib.cli import main

    ref, out = tmp_path / "ref", tmp_path / "out"
    for folder in (ref, out):
        assert main(_gen_argv(folder, "--sequence")) == 0
    want = _files(ref)
    _stop_after_first_shard(out)
    assert _files(out) != want
    capsys.readouterr()
    assert main(_gen_argv(out, "--sequence", "--resume")) == 0
    assert "sequence frames after the 2 already written" in capsys.readouterr().out
    assert _files(out) == want
    # --resume on an empty folder is a plain first run
    fresh = tmp_path / "fresh"
    assert main(_gen_argv(fresh, "--sequence", "--resume")) == 0
    assert _files(fresh) == want

"""Tests of rposelib.synth.avatar: clothed skinned bodies (mesh, skinning, materials, radii)."""

from __future__ import annotations

import inspect
import os

import numpy as np
import pytest

os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
import open3d as o3d
import open3d.core as o3c

from rposelib import skeleton as sk
from rposelib.errors import ShapeError, ValueRangeError
from rposelib.synth import avatar as av
from rposelib.synth.body import body_primitives, primitive_mesh
from rposelib.synth.poses import ACTIONS, forward_kinematics, sample_pose_params

#: Outfits that together use every top, bottom, shoe, hair and item option.
OUTFITS = (
    av.Outfit("tight", "trousers", "sneakers", "short", ("cup", "phone")),
    av.Outfit("loose", "wide_trousers", "boots", "long", ("backpack", "handbag")),
    av.Outfit("coat", "skirt", "flats", "bun", ("shoulder_bag",)),
    av.Outfit("dress", "skirt", "sneakers", "ponytail", ("box",)),
    av.Outfit("tight", "shorts", "boots", "short", ()),
)


@pytest.fixture(scope="module")
def people() -> list[av.Identity]:
    return [
        av.sample_identity(np.random.default_rng([11, i]), outfit=o) for i, o in enumerate(OUTFITS)
    ]


def _o3d_mesh(vertices: np.ndarray, triangles: np.ndarray) -> o3d.geometry.TriangleMesh:
    return o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(vertices, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(triangles, dtype=np.int32)),
    )


def _signed_volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Volume enclosed by a closed mesh (divergence theorem), m^3; > 0 for outward faces."""
    v = np.asarray(vertices, dtype=np.float64)[triangles]
    return float(np.einsum("ti,ti->t", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def _winding_number(vertices: np.ndarray, triangles: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(Q,) generalised winding number of a closed mesh around points q (Q, 3)."""
    v = np.asarray(vertices, dtype=np.float64)
    a, b, c = (v[triangles[:, k]][None] - q[:, None] for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    det = np.einsum("qti,qti->qt", a, np.cross(b, c))
    den = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la + (c * a).sum(-1) * lb
    return np.abs((2 * np.arctan2(det, den)).sum(axis=1) / (4 * np.pi))


def test_rest_meshes_are_watertight_and_sized(people):
    for p in people:
        m = _o3d_mesh(p.vertices, p.triangles)
        assert m.is_watertight(), p.outfit
        assert m.get_volume() > 0.04  # a person's volume (m^3)
        assert _signed_volume(p.vertices, p.triangles) > 0.04  # outward faces
        assert 2000 <= len(p.triangles) <= 7000
        assert p.vertices.dtype == np.float32 and p.triangles.dtype == np.int32
        assert p.vertices.shape[1] == 3 and p.triangles.shape[1] == 3


def test_posed_meshes_stay_closed(people):
    rng = np.random.default_rng(3)
    p = people[0]
    for action in ("standing", "walking", "talking"):
        J, fr = forward_kinematics(sample_pose_params(rng, [action]), p.shape)
        v = av.pose_vertices([p], J, fr)[0]
        m = _o3d_mesh(v, p.triangles)
        # the same closed 2-manifold (LBS keeps the triangles); limbs that touch may
        # make it self-intersect, as real limbs touch
        assert m.is_edge_manifold(allow_boundary_edges=False) and m.is_vertex_manifold()
        assert (
            abs(_signed_volume(v, p.triangles) / _signed_volume(p.vertices, p.triangles) - 1) < 0.1
        )
        assert np.isfinite(v).all()


def test_joints_inside_posed_bodies(people):
    """Every joint lies inside the posed surface for random poses of all actions.

    Inside = winding number above 1/2 (robust where posed limbs interpenetrate, e.g. arms
    crossed). Open3D's parity-based ``compute_occupancy`` is reported beside it: it
    calls a point inside two overlapping parts 'outside'.
    """
    rng = np.random.default_rng(5)
    n_per = 10  # 5 people x 10 poses = 50 poses over all actions
    inside, occupied = [], []
    for i, p in enumerate(people):
        acts = [ACTIONS[(i * n_per + k) % len(ACTIONS)] for k in range(n_per)]
        J, fr = forward_kinematics(sample_pose_params(rng, acts), av.stack_shapes([p] * n_per))
        verts = av.pose_vertices([p] * n_per, J, fr)
        for k in range(n_per):
            inside.append(_winding_number(verts[k], p.triangles, J[k]) > 0.5)
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3c.Tensor.from_numpy(verts[k]),
                o3c.Tensor.from_numpy(p.triangles.astype(np.uint32)),
            )
            occ = scene.compute_occupancy(
                o3c.Tensor.from_numpy(J[k].astype(np.float32)), nsamples=5
            )
            occupied.append(occ.numpy() > 0.5)
    share = np.mean(inside, axis=0)
    for j in range(sk.NUM_JOINTS):
        assert share[j] >= 0.98, (sk.JOINT_NAMES[j], share[j])
    assert np.mean(occupied) >= 0.9


def test_identity_is_deterministic_and_varies():
    a = av.identity(0, 1)
    b = av.sample_identity(np.random.default_rng([0, 7919, 1]))
    assert a.outfit == b.outfit
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.triangles, b.triangles)
    np.testing.assert_array_equal(a.bone_weight, b.bone_weight)
    np.testing.assert_array_equal(a.reflectance, b.reflectance)
    assert av.identity(0, 1) is a  # cached


def test_identities_differ(people):
    a, b = people[0], people[4]
    assert a.vertices.shape != b.vertices.shape or not np.allclose(a.vertices, b.vertices)
    assert a.shape.stature[0] != b.shape.stature[0]


def test_skinning_weights(people):
    for p in people:
        V = p.vertices.shape[0]
        assert p.bone_index.shape == (V, 4) and p.bone_index.dtype == np.int16
        assert p.bone_weight.shape == (V, 4) and p.bone_weight.dtype == np.float32
        np.testing.assert_allclose(p.bone_weight.sum(axis=1), 1.0, atol=1e-5)
        assert (p.bone_weight >= 0).all()
        assert p.bone_index.min() >= 0 and p.bone_index.max() < len(av.BONES)
        # rigid things follow one bone only
        rigid = np.isin(p.part, [av.PARTS.index(n) for n in ("phone", "cup", "box", "backpack")])
        if rigid.any():
            np.testing.assert_allclose(p.bone_weight[rigid, 0], 1.0)
        # every bone drives some vertices
        used = np.unique(p.bone_index[p.bone_weight > 0.2])
        assert len(used) == len(av.BONES)


def test_rest_pose_gives_back_rest_vertices(people):
    p = people[1]
    J, fr = forward_kinematics(av.rest_pose_params(), p.shape)
    np.testing.assert_allclose(J[0], p.rest_joints, atol=1e-12)
    v = av.pose_vertices([p], J, fr)[0]
    np.testing.assert_allclose(v, p.vertices, atol=2e-5)


def test_pose_vertices_moves_parts_with_their_bones(people):
    p = people[0]
    params = av.rest_pose_params()
    params["elbow"][0, 1] = 90.0  # bend the left elbow
    J, fr = forward_kinematics(params, p.shape)
    v = av.pose_vertices([p], J, fr)[0]
    hand = (p.bone_index[:, 0] == av.BONES.index("l_hand")) & (p.bone_weight[:, 0] > 0.99)
    pelvis = (p.bone_index[:, 0] == av.BONES.index("pelvis")) & (p.bone_weight[:, 0] > 0.99)
    assert hand.any() and pelvis.any()
    # the hand turned rigidly about the elbow: distances to the elbow are kept
    d0 = np.linalg.norm(p.vertices[hand] - p.rest_joints[sk.L_ELBOW], axis=1)
    d1 = np.linalg.norm(v[hand] - J[0, sk.L_ELBOW], axis=1)
    np.testing.assert_allclose(d1, d0, atol=1e-4)
    assert np.abs(v[hand] - p.vertices[hand]).max() > 0.1
    np.testing.assert_allclose(v[pelvis], p.vertices[pelvis], atol=1e-5)


def test_every_option_is_reachable_and_documented():
    rng = np.random.default_rng(0)
    seen: dict[str, set] = {"top": set(), "bottom": set(), "shoes": set(), "hair": set()}
    items: set[str] = set()
    for k in range(1200):
        o = av.sample_outfit(rng, female=bool(k % 2))
        for key in seen:
            seen[key].add(getattr(o, key))
        items.update(o.items)
    assert seen["top"] == set(av.TOPS)
    assert seen["bottom"] == set(av.BOTTOMS)
    assert seen["shoes"] == set(av.SHOES)
    assert seen["hair"] == set(av.HAIRS)
    assert items == set(av.ITEMS)
    source = inspect.getsource(av)
    for name in (*av.TOPS, *av.BOTTOMS, *av.SHOES, *av.HAIRS, *av.ITEMS, *av.PARTS):
        assert f"``{name}``" in source or f'"{name}",  #' in source, name


def test_materials_and_labels(people):
    for p, outfit in zip(people, OUTFITS, strict=True):
        assert p.reflectance.dtype == np.float32 and p.part.dtype == np.uint8
        assert ((p.reflectance >= 0) & (p.reflectance <= 1)).all()
        assert p.part.max() < len(av.PARTS)
        present = {av.PARTS[i] for i in np.unique(p.part)}
        assert {"skin", "hair", "shoes"} <= present
        want = {"phone": "phone", "cup": "cup", "box": "box", "backpack": "backpack",
                "handbag": "bag", "shoulder_bag": "bag"}  # fmt: skip
        for item in outfit.items:
            assert want[item] in present, (item, present)
        assert ("coat" in present) == (outfit.top == "coat")
        assert ("dress" in present) == (outfit.top == "dress")
        skin = p.reflectance[p.part == 0]
        assert ((skin >= 0.45) & (skin <= 0.6)).all()


def test_radii(people):
    for p in people:
        assert p.radii.shape == (sk.NUM_JOINTS,) and p.radii.dtype == np.float64
        assert (p.radii > 0.02).all() and (p.radii < 0.35).all()
        assert p.radii[sk.TORSO] > p.radii[sk.L_ELBOW] > p.radii[sk.L_HAND]


def test_widths_vary_and_exceed_the_capsule_body(people):
    new, old = [], []
    for p in people:
        J, fr = forward_kinematics(av.rest_pose_params(), p.shape)
        prims = body_primitives(J, fr, p.shape)
        v, t, _ = primitive_mesh(prims)
        arm_joints = [sk.R_SHOULDER, sk.L_SHOULDER, sk.R_ELBOW, sk.L_ELBOW, sk.R_HAND, sk.L_HAND]
        arm = np.repeat(np.isin(prims.joint, arm_joints), v.shape[0] // len(prims))
        keep = ~arm[t].any(axis=1)
        yc, yh = av.width_heights(J[0])
        old.append([av.frontal_width(v, t[keep], yc), av.frontal_width(v, t[keep], yh)])
        new.append([p.traits["chest_width_m"], p.traits["hip_width_m"]])
    new, old = np.asarray(new), np.asarray(old)
    assert (new.std(axis=0) > 0.005).all()
    assert (new.mean(axis=0) > old.mean(axis=0)).all()
    assert (new > 0.25).all() and (new < 0.7).all()


def test_stack_shapes_and_bad_input(people):
    sh = av.stack_shapes(people[:3])
    assert sh.num_people == 3
    np.testing.assert_array_equal(sh.stature, [p.shape.stature[0] for p in people[:3]])
    with pytest.raises(ValueRangeError):
        av.stack_shapes([])
    with pytest.raises(ValueRangeError):
        av.identity(-1, 0)
    with pytest.raises(ValueRangeError):
        av.Outfit("cape", "trousers", "sneakers", "short", ())
    with pytest.raises(ValueRangeError):
        av.Outfit("tight", "trousers", "sneakers", "short", ("box", "phone"))
    J, fr = forward_kinematics(av.rest_pose_params(), people[0].shape)
    with pytest.raises(ShapeError):
        av.pose_vertices(people[:2], J, fr)

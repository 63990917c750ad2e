"""One home for each copy (issue 32, item 2): the datasets' sequence protocol, the viewers' traces.

The ITOP and UTD-MHAD readers take ``len``, iteration, indexing and subsets from
:class:`rposelib.datasets.frame_sequence.FrameSequence`; every 3D viewer draws with the
helpers of :mod:`rposelib.viz.traces`, still importable from ``rposelib.viz.viewer3d``.
"""

from __future__ import annotations

import ast
import pickle
from pathlib import Path

import numpy as np
import pytest

from rposelib.camera import ITOP_XTION
from rposelib.datasets.frame_sequence import FrameSequence
from rposelib.datasets.itop import ITOPDataset
from rposelib.datasets.utd import UTDDataset
from rposelib.errors import ShapeError
from rposelib.skeleton import JOINT_NAMES, NUM_JOINTS
from rposelib.testing.layouts import simple_frames, write_itop, write_utd_sequence
from rposelib.viz import traces, viewer3d

VIZ = Path(__file__).resolve().parents[1] / "rposelib" / "viz"
PROTOCOL = ("__len__", "__iter__", "__getitem__")


class _Numbers(FrameSequence):
    """A FrameSequence whose frame i is the pair (its row's value, i)."""

    _label = "numbers"
    _row_fields = ("values", "names")

    def __init__(self, n: int) -> None:
        self.values = np.arange(n) * 10
        self.names = np.array([f"f{i}" for i in range(n)])

    def _frame(self, i: int):
        return int(self.values[i]), i


# -- the sequence protocol -------------------------------------------------------------------
def test_frame_sequence_indexes_slices_masks_and_iterates():
    s = _Numbers(5)
    assert len(s) == 5 and s[0] == (0, 0) and s[-1] == (40, 4)
    assert [v for v, _ in s] == [0, 10, 20, 30, 40]
    sub = s[1:4]
    assert type(sub) is _Numbers and len(sub) == 3 and sub[0] == (10, 0)
    assert sub.names.tolist() == ["f1", "f2", "f3"]
    assert [v for v, _ in s[[4, 0]]] == [40, 0]
    assert [v for v, _ in s[np.array([True, False, True, False, False])]] == [0, 20]
    assert len(s[5:]) == 0 and len(s) == 5  # the original is untouched
    for bad in (5, -6):
        with pytest.raises(IndexError, match=rf"numbers index {bad} out of range for 5 frames"):
            s[bad]


@pytest.mark.parametrize("cls", [ITOPDataset, UTDDataset])
def test_readers_take_the_protocol_from_frame_sequence(cls):
    assert issubclass(cls, FrameSequence)
    assert not [m for m in PROTOCOL if m in vars(cls)], "written again in the reader"


def test_itop_and_utd_subsets_read_the_same_frames(tmp_path):
    itop = ITOPDataset(*write_itop(simple_frames(4, ITOP_XTION, 1, seed=11), tmp_path))
    utd = UTDDataset([write_utd_sequence(simple_frames(3, ITOP_XTION, 1, seed=5), tmp_path)])
    for ds, label in ((itop, "ITOP"), (utd, "UTD-MHAD")):
        sub = ds[np.array([2, 0])]
        assert type(sub) is type(ds) and list(sub.ids) == [ds.ids[2], ds.ids[0]]
        np.testing.assert_array_equal(sub[0].depth, ds[2].depth)
        np.testing.assert_array_equal(sub[1].people[0].joints3d, ds[0].people[0].joints3d)
        assert [f.meta["id"] for f in ds[::2]] == list(ds.ids[::2])
        with pytest.raises(IndexError, match=f"{label} index 9 out of range"):
            ds[9]
        again = pickle.loads(pickle.dumps(sub))
        np.testing.assert_array_equal(again[1].depth, ds[0].depth)
    assert utd[1:]._cache == {} and utd._cache  # a subset decodes its own depth files


# -- the viewers' traces ---------------------------------------------------------------------
MOVED = (
    "ERROR_COLORSCALE",
    "as_poses",
    "bone_polyline",
    "frustum_trace",
    "joint_flags",
    "joint_scores",
    "joints_box",
    "lifted_trace",
    "per_joint_errors_cm",
    "person_colour",
    "point_cloud_trace",
    "scene_layout",
    "skeleton_traces",
)


def test_trace_helpers_have_one_home_and_keep_their_documented_names():
    for name in MOVED:
        assert getattr(viewer3d, name) is getattr(traces, name), name
        assert name in viewer3d.__all__ and name in traces.__all__
        obj = getattr(traces, name)
        assert getattr(obj, "__module__", "rposelib.viz.traces") == "rposelib.viz.traces"


def _imports_from(path: Path) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.setdefault(node.module, set()).update(a.name for a in node.names)
    return out


@pytest.mark.parametrize(
    "module, from_viewer3d",
    [("sequence.py", {"depth_point_cloud"}), ("browse.py", {"frame_figure"})],
)
def test_every_viewer_draws_with_the_trace_module(module, from_viewer3d):
    imports = _imports_from(VIZ / module)
    assert imports.get("rposelib.viz.traces")
    assert imports.get("rposelib.viz.viewer3d", set()) == from_viewer3d
    src = (VIZ / module).read_text()
    for helper in ("def _xyz(", "def _hover(", "def bone_polyline("):
        assert helper not in src


def test_joint_hover_texts():
    scores = np.linspace(0.0, 1.0, NUM_JOINTS, dtype=np.float32)
    recovered = np.zeros(NUM_JOINTS, bool)
    recovered[3] = True
    full = traces.joint_hover_texts("GT p0", scores=scores, recovered=recovered)
    plain = traces.joint_hover_texts(
        "track 2", scores=scores, recovered=recovered, mark_undetected=False
    )
    assert full[0] == f"GT p0<br>{JOINT_NAMES[0]}<br>score 0.00 (not detected)"
    assert plain[0] == f"track 2<br>{JOINT_NAMES[0]}<br>score 0.00"
    assert plain[3].endswith("<br>recovered by the limb prior")
    errors = np.full(NUM_JOINTS, 4.0, np.float32)
    errors[1] = np.nan
    valid = np.ones(NUM_JOINTS, bool)
    valid[2] = False
    texts = traces.joint_hover_texts("pred p1", errors, valid)
    assert texts[0].endswith("error 4.0 cm") and texts[1].endswith("error: missing")
    assert texts[2].endswith("(no label)") and len(texts) == NUM_JOINTS


def test_xyz_mm_and_per_joint_checks():
    pts = np.array([[0.0012, -1.5, 2.0]], np.float32)
    d = traces.xyz_mm(pts, np.int16)
    assert d["type"] == "scatter3d" and d["x"].dtype == np.int16
    assert (d["x"][0], d["y"][0], d["z"][0]) == (1, -1500, 2000)
    assert traces.xyz_mm(pts)["x"].dtype == np.float32
    with pytest.raises(ShapeError, match=r"expected \(2, 15\) scores in \[0, 1\]"):
        traces.joint_scores(np.zeros((1, NUM_JOINTS)), 2)
    with pytest.raises(ShapeError, match=r"recovered has .* expected \(1, 15\) bool"):
        traces.joint_flags(np.zeros((1, NUM_JOINTS), np.float32), 1)
    assert traces.joint_flags(np.ones((1, NUM_JOINTS), np.uint8), 1).dtype == bool


def test_people_poses_reads_an_empty_step_as_no_one():
    for empty in ([], np.zeros((0, NUM_JOINTS, 3)), np.zeros(0)):
        out = traces.people_poses(empty, "poses[0]")
        assert out.shape == (0, NUM_JOINTS, 3) and out.dtype == np.float32
    one = traces.people_poses(np.ones((NUM_JOINTS, 3)), "poses[0]")
    assert one.shape == (1, NUM_JOINTS, 3) and one.dtype == np.float32
    with pytest.raises(ShapeError, match=r"poses\[0\] has"):
        traces.people_poses(np.ones((2, 3)), "poses[0]")

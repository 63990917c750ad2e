"""Tracked people: frame_figure without ground truth, the sequence browser, the video overlay.

Also the track palette they share. The browser check (``-m browser``) plays the
exported sequence in headless Chromium.
"""

from __future__ import annotations

import time

import numpy as np
import plotly.graph_objects as go
import pytest
from support.browser import find_chromium, render_html
from support.frames import stick_frame

from rposelib.errors import ShapeError, ValueRangeError
from rposelib.frames import Frame
from rposelib.skeleton import HEAD, NUM_JOINTS, TORSO
from rposelib.testing.layouts import simple_frames
from rposelib.viz import (
    export_html,
    figure_nbytes,
    frame_figure,
    overlay_image,
    sequence_figure,
    track_colour,
    track_colour_bgr,
)
from rposelib.viz.overlay import UNTRACKED_RGB, depth_to_bgr, track_rgb


@pytest.fixture(scope="module")
def frame() -> Frame:
    return stick_frame("itop", n_people=2, seed=1)


@pytest.fixture(scope="module")
def user_frame(frame) -> Frame:
    """The same depth with no ground truth: a user's own frame."""
    return Frame(depth=frame.depth, camera=frame.camera)


@pytest.fixture(scope="module")
def sequence():
    """6 frames; track 4 walks right, track 9 leaves after step 2, track 2 comes at step 3."""
    frames = simple_frames(6, stick_frame("itop").camera, 2, seed=3)
    poses, ids, scores = [], [], []
    for t, f in enumerate(frames):
        j = f.joints3d() + np.float32([0.02 * t, 0.0, 0.0])
        poses.append(j)
        ids.append(np.array([4, 9 if t < 3 else 2]))
        sc = np.full((2, NUM_JOINTS), 0.75, np.float32)
        sc[0, HEAD] = 0.0
        scores.append(sc)
    return frames, poses, ids, scores


def by_name(fig: go.Figure) -> dict:
    return {t.name: t for t in fig.data}


# -- palette -------------------------------------------------------------------------


def test_track_colour_is_deterministic_and_neighbours_differ():
    assert track_colour(7) == track_colour(np.int64(7)) == track_colour(7.0)
    rgb = np.array([track_rgb(i) for i in range(300)])
    assert np.all((rgb >= 0) & (rgb <= 1))
    assert np.linalg.norm(np.diff(rgb, axis=0), axis=1).min() > 0.3  # id and id + 1
    near = [np.linalg.norm(rgb[i] - rgb[i + k]) for i in range(200) for k in range(2, 9)]
    assert min(near) > 0.12  # ids a few apart stay apart
    assert len({track_colour(i) for i in range(300)}) == 300
    r, g, b = (round(c * 255) for c in track_rgb(12))
    assert track_colour_bgr(12) == (b, g, r) and track_colour(12) == f"rgba({r},{g},{b},1.0)"
    assert track_rgb(-1) == UNTRACKED_RGB == track_rgb(-5)
    with pytest.raises(ValueRangeError, match="integer"):
        track_colour(2.5)


# -- frame_figure without ground truth -------------------------------------------------


def test_frame_figure_without_ground_truth_draws_tracks(user_frame, frame):
    pred = frame.joints3d()
    scores = np.full((2, NUM_JOINTS), 0.8, np.float32)
    scores[1, HEAD] = 0.0
    recovered = np.zeros((2, NUM_JOINTS), bool)
    recovered[1, HEAD] = True
    fig = frame_figure(
        user_frame, pred, track_ids=[3, 11], scores=scores, recovered=recovered, max_points=300
    )
    traces = by_name(fig)
    assert {"track 3", "track 3 bones", "track 11", "track 11 bones"} <= set(traces)
    assert not any(n.startswith(("GT", "false det")) for n in traces)
    joints = traces["track 11"]
    assert joints.showlegend is not False and traces["track 11 bones"].showlegend is False
    assert joints.marker.color == track_colour(11) == traces["track 11 bones"].line.color
    np.testing.assert_allclose(joints.x, pred[1, :, 0])
    assert "track 11<br>Head<br>score 0.00" in joints.text[HEAD]
    assert "recovered by the limb prior" in joints.text[HEAD]
    assert "score 0.80" in joints.text[TORSO] and "recovered" not in joints.text[TORSO]
    assert joints.marker.symbol[HEAD] == "circle-open" and joints.marker.symbol[TORSO] == "circle"
    assert "tracks 3, 11" in fig.layout.title.text
    # without track ids: by row, still drawn as people (not grey false detections)
    rows = by_name(frame_figure(user_frame, pred, pred_label="R-Pose", max_points=300))
    assert {"R-Pose 0", "R-Pose 0 bones", "R-Pose 1", "R-Pose 1 bones"} <= set(rows)
    assert rows["R-Pose 0"].marker.color != rows["R-Pose 1"].marker.color
    # one person: framed on it, as a one-person ground-truth view is
    solo = frame_figure(user_frame, pred[:1], track_ids=[3], max_points=300)
    assert "frustum" not in by_name(solo) and solo.layout.scene.xaxis.range is not None


def test_same_track_has_the_same_colour_in_every_figure(user_frame, frame):
    pred = frame.joints3d()
    a = by_name(frame_figure(user_frame, pred, track_ids=[5, 6], max_points=100))
    b = by_name(frame_figure(user_frame, pred[::-1], track_ids=[6, 5], max_points=100))
    assert a["track 5"].marker.color == b["track 5"].marker.color == track_colour(5)
    assert a["track 6"].marker.color == b["track 6"].marker.color != a["track 5"].marker.color
    # with ground truth, track ids make the predictions free: GT is drawn grey beside them
    with_gt = by_name(frame_figure(frame, pred[:1], track_ids=[5], max_points=100))
    assert with_gt["track 5"].marker.color == track_colour(5)
    assert {"GT joints p0", "GT joints p1"} <= set(with_gt)
    assert with_gt["GT bones p0"].line.color == with_gt["GT bones p1"].line.color


def test_frame_figure_with_ground_truth_is_unchanged_and_shows_scores(frame):
    pred = frame.joints3d() + 0.02
    plain = frame_figure(frame, pred, max_points=100)
    scores = np.full((2, NUM_JOINTS), 0.5, np.float32)
    scored = frame_figure(frame, pred, max_points=100, scores=scores)
    assert [t.name for t in plain.data] == [t.name for t in scored.data]
    assert "pred joints p0" in by_name(plain)
    p0 = by_name(scored)["pred joints p0"].text[0]
    assert p0.startswith("pred p0<br>Head<br>error ") and p0.endswith("<br>score 0.50")
    assert "score" not in by_name(plain)["pred joints p0"].text[0]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(track_ids=[1, 2, 3]), r"track_ids has shape \(3,\).*expected \(2,\) integers"),
        (dict(track_ids=[1.5, 2.0]), r"track_ids has shape \(2,\) float64.*integers"),
        (dict(scores=np.zeros((2, 14))), r"scores has shape \(2, 14\).*expected \(2, 15\)"),
        (dict(recovered=np.zeros(2, bool)), r"recovered has shape \(2,\).*expected \(2, 15\) bool"),
    ],
)
def test_frame_figure_wrong_shapes_say_which_argument(user_frame, frame, kwargs, match):
    with pytest.raises(ShapeError, match=match):
        frame_figure(user_frame, frame.joints3d(), max_points=10, **kwargs)


def test_frame_figure_track_arguments_need_free_predictions(user_frame, frame):
    with pytest.raises(ValueRangeError, match="pred is None"):
        frame_figure(user_frame, track_ids=[1])
    with pytest.raises(ValueRangeError, match="not aligned"):
        frame_figure(frame, frame.joints3d(), person=0, track_ids=[1, 2])
    with pytest.raises(ShapeError, match=r"pred has 3 people but the frame has 2.*track_ids"):
        frame_figure(frame, np.zeros((3, NUM_JOINTS, 3)))
    with pytest.raises(ShapeError, match=r"pred has shape \(2, 14, 3\)"):
        frame_figure(user_frame, np.zeros((2, 14, 3)), track_ids=[1, 2])


# -- sequence_figure -------------------------------------------------------------------


def test_sequence_figure_animates_every_step_with_fixed_ranges(sequence):
    frames, poses, ids, scores = sequence
    fig = sequence_figure(frames, None, poses, ids, scores, fps=10, trail_s=0.5, max_points=500)
    assert len(fig.frames) == 6 == len(fig.layout.sliders[0].steps)
    assert [f.name for f in fig.frames] == [str(t) for t in range(6)]
    assert [list(s.args[0]) for s in fig.layout.sliders[0].steps] == [[str(t)] for t in range(6)]
    assert [b.label for b in fig.layout.updatemenus[0].buttons] == ["▶ play", "❚❚ pause"]
    assert fig.layout.updatemenus[0].buttons[0].args[1]["frame"]["duration"] == 100.0
    names = [t.name for t in fig.data]
    assert names[0] == "point cloud"
    for k in (2, 4, 9):
        assert {f"track {k}", f"track {k} bones", f"track {k} trail"} <= set(names)
    scene = fig.layout.scene
    assert scene.aspectmode == "manual"
    for axis in (scene.xaxis, scene.yaxis, scene.zaxis):  # fixed, millimetres, labelled in m
        assert axis.range is not None and axis.range[1] > axis.range[0]
        assert len(axis.tickvals) == len(axis.ticktext) >= 2
    assert all(f.layout.scene.xaxis.range is None for f in fig.frames)  # no jumping views
    # every frame updates every trace; an absent track is empty there
    i9, i2 = names.index("track 9"), names.index("track 2")
    assert all(list(f.traces) == list(range(len(names))) for f in fig.frames)
    assert len(fig.frames[0].data[i9].x) == NUM_JOINTS and len(fig.frames[0].data[i2].x) == 0
    assert len(fig.frames[5].data[i9].x) == 0 and len(fig.frames[5].data[i2].x) == NUM_JOINTS
    # millimetres: the joints of track 4 at step 5, its trail = the last 0.5 s of its torso
    i4 = names.index("track 4")
    np.testing.assert_allclose(fig.frames[5].data[i4].x, poses[5][0, :, 0] * 1000, rtol=1e-5)
    trail = fig.frames[5].data[names.index("track 4 trail")]
    np.testing.assert_allclose(trail.x, [p[0, TORSO, 0] * 1000 for p in poses[0:6]], rtol=1e-5)
    assert "score 0.00" in fig.frames[1].data[i4].text[HEAD]
    cloud = fig.frames[2].data[0]
    assert 0 < len(cloud.x) <= 500 and np.asarray(cloud.x).dtype == np.int16
    assert fig.data[i4].marker.color == track_colour(4)


def test_sequence_figure_stays_small(sequence):
    frames = simple_frames(8, stick_frame("itop").camera, 2, seed=4)
    poses = [f.joints3d() for f in frames]
    ids = [np.array([0, 1])] * len(frames)
    small = figure_nbytes(sequence_figure(frames, None, poses, ids, max_points=3000))
    one = figure_nbytes(sequence_figure(frames[:1], None, poses[:1], ids[:1], max_points=3000))
    per_frame = (small - one) / 7
    print(f"\nsequence figure: {per_frame / 1e3:.1f} kB per frame of 3000 points")
    assert per_frame * 100 < 5e6  # 100 frames x 3000 points: a few MB


def test_sequence_exports_to_offline_html(tmp_path, sequence):
    frames, poses, ids, _ = sequence
    depths = np.stack([f.depth for f in frames])  # (T, H, W) and a camera also work
    fig = sequence_figure(depths, frames[0].camera, poses, ids, max_points=200)
    html = export_html(fig, tmp_path / "seq.html", title="sequence").read_text()
    assert "cdn.plot.ly" not in html.split("<body>")[0] and 'src="http' not in html
    assert "plotly.js v" in html  # embedded
    frames_js = html[html.index("Plotly.addFrames") :]  # how plotly's to_html adds frames
    assert all(f'"name":"{t}"' in frames_js for t in range(6))


def test_sequence_figure_bad_inputs(sequence):
    frames, poses, ids, scores = sequence
    with pytest.raises(ShapeError, match=r"track_ids has 5 time steps, expected 6"):
        sequence_figure(frames, None, poses, ids[:5])
    bad = [*ids[:2], np.array([1, 2, 3]), *ids[3:]]
    with pytest.raises(ShapeError, match=r"track_ids\[2\] has shape \(3,\)"):
        sequence_figure(frames, None, poses, bad)
    with pytest.raises(ShapeError, match=r"scores\[0\] has shape \(2, 3\)"):
        sequence_figure(frames, None, poses, ids, [np.zeros((2, 3))] * 6)
    with pytest.raises(ValueRangeError, match=r"track_ids\[1\] = \[4, 4\] holds a track id twice"):
        sequence_figure(frames, None, poses, [ids[0], np.array([4, 4]), *ids[2:]])
    with pytest.raises(ValueRangeError, match="camera"):
        sequence_figure([f.depth for f in frames], None, poses, ids)
    with pytest.raises(ValueRangeError, match="no(ne)?"):
        sequence_figure([], frames[0].camera, [], [])


def test_sequence_figure_untracked_and_empty_steps(sequence):
    frames, poses, _, _ = sequence
    ids = [np.array([-1, -1])] * 3 + [np.zeros(0, int)] * 3
    poses = poses[:3] + [np.zeros((0, NUM_JOINTS, 3), np.float32)] * 3
    fig = sequence_figure(frames, None, poses, ids, max_points=100)
    names = [t.name for t in fig.data]
    assert names.count("untracked") == 2 and not any(n.endswith("trail") for n in names)
    assert [t.showlegend for t in fig.data if t.name == "untracked"] == [True, False]
    rows = sequence_figure(frames, None, poses, None, max_points=100)  # no track ids: by row
    assert "person 0" in [t.name for t in rows.data]


# -- overlay_image ---------------------------------------------------------------------


def test_overlay_image_draws_the_skeletons_in_track_colours(frame):
    kp = frame.joints2d()
    base = depth_to_bgr(frame.depth, 0.5, 6.0, colormap=0)
    img = overlay_image(frame.depth, kp, [3, 8], vmin=0.5, vmax=6.0, colormap=0, labels=False)
    assert img.shape == (*frame.depth.shape, 3) and img.dtype == np.uint8
    changed = np.any(img != base, axis=-1)
    for p in range(2):
        u, v = np.round(kp[p, TORSO]).astype(int)
        assert changed[v - 1 : v + 2, u - 1 : u + 2].all()  # drawn at the joint
        got = img[v, u].astype(int)
        assert np.abs(got - np.array(track_colour_bgr([3, 8][p]))).max() <= 40
    far = np.ones_like(changed)
    for p in range(2):
        lo, hi = kp[p].min(0) - 12, kp[p].max(0) + 12
        far[int(max(lo[1], 0)) : int(hi[1]), int(max(lo[0], 0)) : int(hi[0])] = False
    assert not changed[far].any()  # nothing drawn away from the people
    labelled = overlay_image(frame.depth, kp, [3, 8], text="frame 7  30 fps")
    assert (labelled[:8, :40] != overlay_image(frame.depth, kp, [3, 8])[:8, :40]).any()


def test_overlay_image_hollow_for_undetected_joints(frame):
    kp = frame.joints2d()[:1]
    scores = np.ones((1, NUM_JOINTS), np.float32)
    scores[0, TORSO] = 0.0
    base = depth_to_bgr(frame.depth, 0.5, 6.0, colormap=0)
    img = overlay_image(frame.depth, kp, [1], scores, vmin=0.5, vmax=6.0, colormap=0)
    u, v = np.round(kp[0, TORSO]).astype(int)
    full = overlay_image(frame.depth, kp, [1], vmin=0.5, vmax=6.0, colormap=0)
    assert (full[v, u] != img[v, u]).any()  # filled vs hollow at the joint centre
    assert (img != base).any()
    also = overlay_image(frame.depth, np.dstack([kp, scores[..., None]]), [1], vmin=0.5, vmax=6.0)
    assert np.array_equal(also, overlay_image(frame.depth, kp, [1], scores, vmin=0.5, vmax=6.0))


def test_overlay_image_survives_nan_and_joints_off_the_image(frame):
    kp = frame.joints2d().astype(np.float64)
    kp[0, HEAD] = np.nan
    kp[0, 13] = (1e12, -1e12)
    kp[1] = (-5e9, 3e9)  # a whole person far off the image
    kp[1, 0] = (np.inf, 10)
    depth = frame.depth.copy()
    depth[:5, :5] = np.nan
    scores = np.full(kp.shape[:2], np.nan, np.float32)
    img = overlay_image(depth, kp, np.array([1, 2]), scores, text="x")
    assert img.shape == (*depth.shape, 3) and img.dtype == np.uint8
    assert (depth_to_bgr(depth)[:5, :5] == 0).all()  # NaN depth: drawn as no reading
    assert overlay_image(depth, np.zeros((0, NUM_JOINTS, 2))).shape == img.shape
    assert overlay_image(np.zeros((40, 30), np.float32), np.zeros((0, NUM_JOINTS, 2))).max() == 0
    with pytest.raises(ShapeError, match=r"joints2d has shape \(2, 14, 2\)"):
        overlay_image(depth, np.zeros((2, 14, 2)))
    with pytest.raises(ShapeError, match=r"track_ids has shape \(3,\)"):
        overlay_image(depth, kp, [1, 2, 3])
    with pytest.raises(ShapeError, match=r"scores has shape \(2,\)"):
        overlay_image(depth, kp, None, np.ones(2))
    with pytest.raises(ShapeError, match="depth"):
        overlay_image(np.zeros((2, 3, 4)), kp)


@pytest.mark.parametrize("camera", ["itop", "panoptic"])
def test_overlay_image_is_fast(camera):
    f = stick_frame(camera, n_people=3, seed=2)
    kp, ids = f.joints2d(), np.array([3, 4, 17])
    overlay_image(f.depth, kp, ids, text="frame 0")
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        for k in range(20):
            overlay_image(f.depth, kp, ids, text=f"frame {k}", vmin=0.5, vmax=6.0)
        runs.append((time.perf_counter() - t0) / 20 * 1e3)
    h, w = f.depth.shape
    print(f"\noverlay_image {w}x{h}, 3 people: {min(runs):.2f} ms (best of 5 x 20)")
    assert min(runs) < 25.0  # a sanity bound for a shared machine; targets: 2 / 5 ms


# -- in a browser ------------------------------------------------------------------------


#: Injected into the exported page: jump to step 5 as the slider does, and write what
#: the two tracks' traces hold before and after into the status element. (Plotly's ``to_html`` plays
#: a figure with frames once on load; the first jump interrupts that play-through, whose
#: promise plotly then rejects unhandled: the one error the test expects.)
PLAY_SCRIPT = """<script>
window.addEventListener('load', function () {
  var out = {};
  var opts = {frame: {duration: 0, redraw: true}, transition: {duration: 0}, mode: 'immediate'};
  function write(state) {
    var gd = document.querySelector('.js-plotly-plot');
    out.state = state;
    out.errors = (window.__rposeErrors || []).slice();
    out.slider = gd._fullLayout.sliders[0].active;
    var pre = document.getElementById('rpose-status') || document.createElement('pre');
    pre.id = 'rpose-status';
    document.body.appendChild(pre);
    pre.textContent = JSON.stringify(out);
  }
  function n(trace) { return trace.x ? trace.x.length : 0; }
  function lengths(gd) { return [n(gd._fullData[__I2__]), n(gd._fullData[__I9__])]; }
  function run() {
    var gd = document.querySelector('.js-plotly-plot');
    if (!gd || !gd._fullData) { setTimeout(run, 50); return; }
    out.before = lengths(gd);
    Plotly.animate(gd, ['5'], opts).then(function () {
      out.step5 = lengths(gd);
      write('done');  // and again later: the export's own status report overwrites it once
      setInterval(function () { write('done'); }, 250);
    }, function () { write('rejected'); });
  }
  setTimeout(run, 200);
});
</script>"""


@pytest.mark.browser
def test_exported_sequence_plays_in_chromium(tmp_path, sequence):
    if find_chromium() is None:
        pytest.skip("chromium is not installed (scripts/install_chromium.sh)")
    frames, poses, ids, scores = sequence
    fig = sequence_figure(frames, None, poses, ids, scores, max_points=400)
    names = [t.name for t in fig.data]  # track 2 is there from step 3 on, track 9 until step 2
    script = PLAY_SCRIPT.replace("__I2__", str(names.index("track 2")))
    script = script.replace("__I9__", str(names.index("track 9")))
    path = export_html(fig, tmp_path / "seq.html", test_hooks=True)
    path.write_text(path.read_text().replace("</body>", script + "</body>"))
    report = render_html(path, tmp_path / "seq.png", virtual_time_ms=20000)
    status = report.status
    assert status is not None, report.stderr[-2000:]
    if "state" not in status:  # the page drew (its status report) but the jump had not ended
        assert status["reason"] == "rendered" and status["errors"] == [], status
        pytest.skip("headless Chromium did not finish the jump within its virtual time budget")
    assert status["state"] == "done", status
    assert status["errors"] in ([], ["unhandledrejection: undefined"])  # see PLAY_SCRIPT
    assert status["before"][0] == 0  # track 2 is not there at first ...
    assert status["step5"] == [NUM_JOINTS, 0]  # ... but at step 5, and track 9 is gone
    assert status["slider"] == 5

"""BVH export (checked with the third-party bvhio reader), our BVH reader, and the
BVH -> rig configuration mapping.

Frames: the rig works in the internal frame (x forward, y left, z up, metres); BVH files
are Y up, facing +Z, left +X, centimetres (animtool.conventions).
"""

from __future__ import annotations

import itertools
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from animtool import paths
from animtool.bvh import (
    BvhMotion,
    angle_tracks_for_axes,
    angles_for_axes,
    matrix_to_quat_xyzw,
    parse_bvh,
    read_bvh,
    rig_q_from_bvh,
)
from animtool.clip import Clip
from animtool.conventions import axis_rotation, euler_to_matrix, matrix_to_euler, vec_to_bvh_cm
from animtool.errors import BvhError, OutputError
from animtool.rig import load_rig

from conftest import in_range_sinusoids  # noqa: E402

FPS = 30.0
FRAMES = 24
from exporters.skeleton import export_joints  # noqa: E402


# ---------------------------------------------------------------------------------------
# fixtures and helpers


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _signed_matrix(axes, angles) -> np.ndarray:
    """R = R_ax0(a0) R_ax1(a1) ... for signed axis names, built with euler_to_matrix."""
    base = tuple(a.lstrip("-") for a in axes)
    signs = np.array([-1.0 if a.startswith("-") else 1.0 for a in axes])
    a = np.asarray(angles, dtype=float) * signs
    if len(base) == 3:
        return euler_to_matrix(base, a)
    R = np.eye(3)
    for ax, v in zip(base, a):
        R = R @ axis_rotation(ax, v)
    return R


def _wobble_q(rig, frames: int = FRAMES, fps: float = FPS) -> np.ndarray:
    """Standing pose + smooth sinusoids on every joint angle (inside its range), a root
    that walks, bobs and turns through more than a full circle of yaw."""
    t = np.arange(frames) / fps
    q = in_range_sinusoids(rig, frames, fps, margin=0.05, amp_frac=0.9, amp_max=0.7, freq_hz=1.1,
                           phase_per_dof=0.7)
    yaw = np.linspace(0.0, 7.0, frames)  # > 2 pi: exercises unwrapping
    pitch = 0.15 * np.sin(2 * np.pi * 0.8 * t)
    roll = 0.1 * np.cos(2 * np.pi * 0.6 * t)
    R = euler_to_matrix("zyx", np.stack([yaw, pitch, roll], axis=-1))
    q[:, 3:7] = matrix_to_quat_xyzw(R)
    q[:, 0] += 0.9 * t
    q[:, 1] += 0.2 * np.sin(t)
    q[:, 2] += 0.03 * np.sin(2 * np.pi * 2 * t)
    return q


@pytest.fixture(scope="module")
def wobble(rig):
    return Clip(rig=rig, fps=FPS, q=_wobble_q(rig), name="wobble")


@pytest.fixture(scope="module")
def wobble_bvh(wobble, tmp_path_factory) -> Path:
    from exporters.bvh import BvhExporter

    path = tmp_path_factory.mktemp("bvh") / "wobble.bvh"
    BvhExporter().write(wobble, path)
    return path


def _pin_positions_cm(rig, q: np.ndarray, names: list[str]) -> np.ndarray:
    """(F, J, 3) Pinocchio world joint positions in BVH axes [cm] (a toe joint: its foot's
    placement applied to the ball line's point on the sole)."""
    from exporters.skeleton import export_joints

    toes = {j.name: j for j in export_joints(rig) if j.toe}
    out = np.empty((q.shape[0], len(names), 3))
    for f, qf in enumerate(q):
        P = rig.world_placements(qf)
        out[f] = [vec_to_bvh_cm(P[toes[n].segment.name].act(toes[n].offset_m) if n in toes else P[n].translation)
                  for n in names]
    return out


def _bvhio_positions(path: Path, frames: list[int]) -> tuple[list[str], np.ndarray]:
    """Joint names and world positions (len(frames), J, 3) [file units] from bvhio."""
    bvhio = pytest.importorskip("bvhio")
    root = bvhio.readAsHierarchy(str(path))
    layout = root.layout()
    out = np.empty((len(frames), len(layout), 3))
    for i, f in enumerate(frames):
        root.loadPose(f)
        out[i] = [list(j.PositionWorld) for j, _, _ in layout]
    return [j.Name for j, _, _ in layout], out


def _mocap_dir() -> Path:
    shared = paths.shared_dir()
    if shared is None:
        pytest.skip("../shared is absent (set ANIMTOOL_SHARED): real mocap BVH files are not available")
    d = shared / "data" / "mocap"
    if not d.is_dir() or not list(d.glob("*.bvh")):
        pytest.skip(f"no mocap BVH files in {d}")
    return d


# ---------------------------------------------------------------------------------------
# (a) export, read back with bvhio


def test_export_reads_in_bvhio(rig, wobble, wobble_bvh):
    bvhio = pytest.importorskip("bvhio")
    container = bvhio.readAsBvh(str(wobble_bvh))
    assert container.FrameCount == FRAMES
    assert container.FrameTime == 1.0 / FPS  # repr(1/fps) round-trips exactly
    names, got = _bvhio_positions(wobble_bvh, list(range(FRAMES)))
    assert names == [j.name for j in export_joints(rig)]
    want = _pin_positions_cm(rig, wobble.q, names)
    assert np.abs(got - want).max() < 1e-3  # cm; bvhio computes in float32


def test_export_rotations_are_the_rigs(rig, wobble):
    """The exporter composes joint rotations for all frames at once: the same as
    Rig.local_rotation frame by frame."""
    from exporters.skeleton import segment_local_rotations as local_rotations

    q = wobble.q.copy()
    q[:, 3:7] *= 1.7  # an unnormalised quaternion is normalised by both
    for seg in rig.segments:
        R = local_rotations(rig, q, seg)
        for f in (0, 7, FRAMES - 1):
            assert np.allclose(R[f], rig.local_rotation(q[f], seg), atol=1e-12), seg.name


def test_export_text_facts(rig, wobble, wobble_bvh):
    text = wobble_bvh.read_text()
    lines = text.split("\n")
    assert lines[:3] == ["HIERARCHY", f"ROOT {rig.root.name}", "{"]
    assert "#" not in text and "\r" not in text and text.endswith("\n")
    assert f"Frame Time: {1.0 / FPS!r}" in lines
    assert f"Frames: {FRAMES}" in lines
    chans = [ln.strip() for ln in lines if ln.strip().startswith("CHANNELS")]
    assert chans[0] == "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    assert chans[1:] == ["CHANNELS 3 Zrotation Xrotation Yrotation"] * (len(export_joints(rig)) - 1)
    for ln in lines:
        m = re.match(r"\s*(ROOT|JOINT) (.*)$", ln)
        if m:
            assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", m.group(2))
        if re.match(r"\s*(ROOT|JOINT|End Site)", ln):
            assert "{" not in ln
    joints = export_joints(rig)
    n_leaves = sum(1 for s in joints if not any(c.parent == s.name for c in joints))
    assert text.count("End Site") == n_leaves
    m = read_bvh(wobble_bvh)
    assert m.joints[0].offset.tolist() == [0.0, 0.0, 0.0]
    for j, s in zip(m.joints[1:], joints[1:]):
        assert np.allclose(j.offset, vec_to_bvh_cm(s.offset_m), atol=1e-6)
    ends = {j.name: j.end_site for j in m.joints if j.end_site is not None}
    for s in rig.segments:
        if s.end_site_m is not None and s.name in ends:
            assert np.allclose(ends[s.name], vec_to_bvh_cm(s.end_site_m), atol=1e-6)
    # a foot's toes: a joint at the ball line on the sole, ending at the foot's toe tip
    by_name = {j.name: j for j in m.joints}
    for foot in rig.feet:
        toe = by_name[foot.name.replace("Foot", "ToeBase")]
        assert m.joints[toe.parent].name == foot.name and foot.name not in ends
        assert np.allclose(toe.offset, vec_to_bvh_cm(np.array([foot.ball_x_m, 0.0, foot.sole_z_m])), atol=1e-6)
        assert np.allclose(toe.offset + toe.end_site, vec_to_bvh_cm(foot.end_site_m), atol=1e-6)


def test_export_angles_continuous(wobble_bvh):
    m = read_bvh(wobble_bvh)
    rot_cols = [k for ji, j in enumerate(m.joints) for k in range(m.channel_slice(ji).start, m.channel_slice(ji).stop)
                if j.channels[k - m.channel_slice(ji).start].endswith("rotation")]
    steps = np.abs(np.diff(m.frames[:, rot_cols], axis=0))
    assert steps.max() < 90.0  # degrees per frame: no 360 jumps, no branch flips
    yaw = m.channel(0, "Yrotation")  # internal yaw is BVH Y
    assert yaw[-1] - yaw[0] > 360.0  # the root turned 7 rad and the track is unwrapped


def test_export_arm_through_gimbal(rig, tmp_path):
    """The shoulder swinging forward through horizontal passes the ZXY middle angle of
    90 deg in BVH axes: the tracks must stay continuous and the pose exact."""
    from exporters.bvh import BvhExporter

    n = 40
    q = np.tile(rig.pose_q("standing"), (n, 1))
    arm = rig.segment("LeftArm")
    q[:, arm.idx_q] = np.linspace(math.radians(-20), math.radians(-170), n)
    q[:, arm.idx_q + 1] = math.radians(-90) + 0.02 * np.sin(np.arange(n))
    path = tmp_path / "arm.bvh"
    BvhExporter().write(Clip(rig=rig, fps=FPS, q=q), path)
    m = read_bvh(path)
    ji = m.joint_index("LeftArm")
    steps = np.abs(np.diff(m.frames[:, m.channel_slice(ji)], axis=0))
    assert steps.max() < 180.0
    want = _pin_positions_cm(rig, q, m.joint_names)
    assert np.abs(m.world_positions() - want).max() < 1e-4


def test_export_names_map_and_errors(rig, wobble, tmp_path):
    from exporters.bvh import BvhExporter

    ex = BvhExporter()
    names = {"Hips": "mixamorig_Hips", "LeftArm": "LeftShoulderArm"}
    path = tmp_path / "named.bvh"
    ex.write(wobble, path, names=names)
    m = read_bvh(path)
    assert m.joint_names[0] == "mixamorig_Hips" and "LeftShoulderArm" in m.joint_names
    q2 = rig_q_from_bvh(rig, m, names=names)
    assert np.abs(q2[:, 7:] - wobble.q[:, 7:]).max() < 1e-6
    with pytest.raises(BvhError, match="lacks rig 'humanoid' joint.*Hips"):
        rig_q_from_bvh(rig, m)
    for bad, msg in [({"Nope": "X"}, "unknown rig joint"), ({"Hips": "Left Leg"}, "must match"),
                     ({"Hips": "Spine"}, "used for both")]:
        with pytest.raises(OutputError, match=msg):
            ex.write(wobble, tmp_path / "bad.bvh", names=bad)
    assert not (tmp_path / "bad.bvh").exists()


def test_export_refuses_bad_clips_and_writes_atomically(rig, wobble, tmp_path):
    from exporters.bvh import BvhExporter

    ex = BvhExporter()
    path = tmp_path / "keep.bvh"
    ex.write(wobble, path)
    before = path.read_bytes()
    q = wobble.q.copy()
    q[5, 10] = np.nan
    with pytest.raises(OutputError, match="frame 5 has non-finite"):
        ex.write(Clip(rig=rig, fps=FPS, q=q), path)
    with pytest.raises(OutputError, match="no frames"):
        ex.write(Clip(rig=rig, fps=FPS, q=q[:0]), path)
    with pytest.raises(OutputError, match="fps"):
        ex.write(Clip(rig=rig, fps=0.0, q=wobble.q), path)
    with pytest.raises(OutputError, match="cannot write"):
        ex.write(wobble, tmp_path / "no" / "such" / "dir.bvh")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.bvh"]  # no .part leftovers


def test_exporter_registry(monkeypatch):
    import exporters
    from exporters.bvh import BvhExporter

    ex = exporters.available_exporters()
    assert isinstance(ex["bvh"], BvhExporter)
    assert isinstance(exporters.exporter_for_suffix(".BVH"), BvhExporter)
    assert isinstance(exporters.exporter_for_suffix("bvh"), BvhExporter)
    with pytest.raises(OutputError, match=r"unknown output format '\.fbx'; known extensions: .*\.bvh"):
        exporters.exporter_for_suffix(".fbx")
    with pytest.raises(OutputError, match="no file extension"):
        exporters.exporter_for_suffix("")

    class _BrokenEP:
        name, value = "broken", "nowhere:Nothing"

        def load(self):
            raise ImportError("no module named nowhere")

    monkeypatch.setattr(exporters, "entry_points", lambda group: [_BrokenEP()])
    with pytest.warns(RuntimeWarning, match="broken"):
        ex = exporters.available_exporters()
    assert list(ex) == ["bvh", "usd"]  # the built-ins still there (plain checkout, not installed)


# ---------------------------------------------------------------------------------------
# (b) round trip through our reader


def test_round_trip_rig_q(rig, wobble, wobble_bvh):
    m = read_bvh(wobble_bvh)
    assert m.n_frames == FRAMES and m.joint_names == [j.name for j in export_joints(rig)]
    assert math.isclose(m.frame_time_s, 1.0 / FPS, rel_tol=0, abs_tol=0)
    # our FK on the file agrees with Pinocchio
    assert np.abs(m.world_positions() - _pin_positions_cm(rig, wobble.q, m.joint_names)).max() < 1e-4
    q2 = rig_q_from_bvh(rig, m)
    assert q2.shape == wobble.q.shape
    for f in range(FRAMES):
        A, B = rig.world_placements(wobble.q[f]), rig.world_placements(q2[f])
        for n in A:
            assert np.abs(A[n].homogeneous - B[n].homogeneous).max() < 1e-6, (f, n)
    # the clip stays inside the joint ranges, so the branch is the original one
    assert np.abs(q2[:, 7:] - wobble.q[:, 7:]).max() < 1e-6
    assert np.allclose(np.linalg.norm(q2[:, 3:7], axis=1), 1.0)


def test_rig_q_from_bvh_errors(rig):
    text = _SMALL.replace("ROOT Hips", "ROOT Pelvis")
    with pytest.raises(BvhError) as e:
        rig_q_from_bvh(rig, parse_bvh(text, "small.bvh"))
    msg = str(e.value)
    assert msg.startswith("small.bvh: ") and "Hips" in msg and "LeftFoot" in msg and "Pelvis" in msg
    with pytest.raises(BvhError, match="unit_m"):
        rig_q_from_bvh(rig, parse_bvh(_SMALL), unit_m=0)


# ---------------------------------------------------------------------------------------
# (c) rotation -> angles


def _rig_axis_lists(rig):
    out = {}
    for s in rig.joints:
        out.setdefault(s.axes, s)
    return out


def test_angles_for_rig_axes_in_range(rig):
    rng = np.random.default_rng(7)
    for axes, seg in _rig_axis_lists(rig).items():
        lo, hi = seg.lower_rad, seg.upper_rad
        eps = 1e-6
        samples = [lo + eps, hi - eps, lo, hi, 0.5 * (lo + hi)]
        samples += [np.where(rng.random(len(axes)) < 0.5, lo + eps, hi - eps) for _ in range(8)]
        samples += list(rng.uniform(lo, hi, size=(40, len(axes))))
        for a in samples:
            R = _signed_matrix(axes, a)
            got = angles_for_axes(axes, R, lower=lo, upper=hi)
            assert np.allclose(_signed_matrix(axes, got), R, atol=1e-12), (axes, a, got)
            assert np.allclose(got, a, atol=1e-7), (axes, np.degrees(a), np.degrees(got))
            got_prev = angles_for_axes(axes, R, prev=a + rng.normal(0, 0.05, len(axes)))
            assert np.allclose(got_prev, a, atol=1e-7), (axes, a, got_prev)


ALL_AXIS_LISTS = (
    [tuple(p) for p in itertools.permutations("xyz")]
    + [(a, b, a) for a in "xyz" for b in "xyz" if a != b]
    + [(a, b) for a in "xyz" for b in "xyz" if a != b]
    + [(a,) for a in "xyz"]
)


@pytest.mark.parametrize("axes", ALL_AXIS_LISTS, ids=lambda a: "".join(a))
@pytest.mark.parametrize("signs", ["+++", "-+-", "--+"])
def test_angles_for_axes_general(axes, signs):
    axes = tuple(("-" if s == "-" else "") + a for a, s in zip(axes, signs))
    rng = np.random.default_rng(abs(hash(axes)) % 2**32)
    proper = len(axes) == 3 and axes[0][-1] == axes[2][-1]
    for _ in range(60):
        a = rng.uniform(-math.pi, math.pi, len(axes))
        if len(axes) == 3:
            a[1] = rng.uniform(0.05, math.pi - 0.05) if proper else rng.uniform(-1.5, 1.5)
            a[1] *= -1.0 if axes[1].startswith("-") else 1.0
        R = _signed_matrix(axes, a)
        got = angles_for_axes(axes, R)
        assert np.allclose(_signed_matrix(axes, got), R, atol=1e-12)
        assert np.all(np.abs(got) <= math.pi + 1e-12)
        # with the truth (nudged) as the previous frame, the truth comes back
        got = angles_for_axes(axes, R, prev=a + rng.normal(0, 0.1, len(axes)))
        assert np.allclose(got, a, atol=1e-9)
        # 2 pi shifts follow the previous frame
        got = angles_for_axes(axes, R, prev=a + 2 * math.pi)
        assert np.allclose(got, a + 2 * math.pi, atol=1e-9)


def test_angles_for_axes_matches_matrix_to_euler():
    rng = np.random.default_rng(3)
    for order in ("ZXY", "XYZ", "ZYX", "YXZ"):
        for _ in range(30):
            a = rng.uniform(-math.pi, math.pi, 3)
            a[1] = rng.uniform(-1.5, 1.5)
            R = euler_to_matrix(order, a)
            assert np.allclose(angles_for_axes(tuple(order), R), matrix_to_euler(order, R), atol=1e-10)


def test_angles_for_axes_gimbal_lock_and_hinge_projection():
    # Tait-Bryan at middle = 90 deg and proper Euler at middle = 0: the first angle is kept
    for axes, mid in ((("z", "x", "y"), math.pi / 2), (("y", "x", "y"), 0.0), (("y", "-x", "y"), math.pi)):
        R = _signed_matrix(axes, [0.3, mid, -0.4])
        got = angles_for_axes(axes, R, prev=[0.25, mid, 0.0])
        assert np.allclose(_signed_matrix(axes, got), R, atol=1e-12)
        assert math.isclose(got[0], 0.25, abs_tol=1e-12)
    # a hinge takes the nearest rotation about its axis
    R = _signed_matrix(("x",), [0.7]) @ _signed_matrix(("y",), [0.05])
    assert math.isclose(angles_for_axes(("x",), R)[0], 0.7, abs_tol=1e-3)
    assert math.isclose(angles_for_axes(("-x",), R)[0], -0.7, abs_tol=1e-3)
    with pytest.raises(ValueError):
        angles_for_axes(("x", "x"), np.eye(3))
    with pytest.raises(ValueError):
        angles_for_axes(("w",), np.eye(3))


def test_angle_tracks_continuous_through_90():
    # ZXY middle angle sweeping from 0 to 150 deg: the track follows, no branch flip
    n = 61
    true = np.stack([np.linspace(0.2, 1.0, n), np.radians(np.linspace(0, 150, n)), np.linspace(-0.3, 0.4, n)], -1)
    R = euler_to_matrix("zxy", true)
    got = angle_tracks_for_axes(("z", "x", "y"), R, start=true[0])
    assert np.allclose(euler_to_matrix("zxy", got), R, atol=1e-12)
    assert np.abs(np.diff(got, axis=0)).max() < 0.2
    # the yaw of a spinning body is unwrapped
    yaw = np.linspace(0, 6 * math.pi, 50)
    got = angle_tracks_for_axes(("y",), euler_to_matrix("zxy", np.stack([0 * yaw, 0 * yaw, yaw], -1)))
    assert np.allclose(got[:, 0], yaw, atol=1e-12)


def test_matrix_to_quat_matches_pinocchio():
    pin = pytest.importorskip("pinocchio")
    rng = np.random.default_rng(11)
    Rs = euler_to_matrix("zyx", rng.uniform(-math.pi, math.pi, (200, 3)))
    Rs = np.concatenate([Rs, [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]])
    q = matrix_to_quat_xyzw(Rs)
    for R, qq in zip(Rs, q):
        back = pin.Quaternion(qq[3], qq[0], qq[1], qq[2]).toRotationMatrix()
        assert np.allclose(back, R, atol=1e-12)


# ---------------------------------------------------------------------------------------
# (d) real mocap files

MOCAP_FRAMES = {"cmu_16_15_walk_daz43": 472, "cmu_07_03_walk_daz43": 416, "cmu_05_01_walk_daz43": 599}
MOCAP_SPEED_MPS = {"cmu_16_15_walk_daz43": 1.08, "cmu_07_03_walk_daz43": 1.00, "cmu_05_01_walk_daz43": 0.87}


@pytest.mark.parametrize("stem", sorted(MOCAP_FRAMES))
def test_reader_on_real_mocap(stem):
    path = _mocap_dir() / f"{stem}.bvh"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    m = read_bvh(path)
    assert m.n_joints == 43 and m.n_frames == MOCAP_FRAMES[stem]
    assert m.n_channels == 6 + 42 * 3
    assert math.isclose(m.frame_time_s, 0.00833333) and round(m.fps) == 120
    assert m.joints[0].channels == ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
    assert all(j.channels == ("Zrotation", "Xrotation", "Yrotation") for j in m.joints[1:])
    assert m.joints[0].name == "hip" and {"lThigh", "rShin", "lFoot", "head"} <= set(m.joint_names)
    assert sum(j.end_site is not None for j in m.joints) > 0
    wp = m.world_positions()
    assert wp.shape == (m.n_frames, 43, 3) and np.isfinite(wp).all()
    # walking along +Z at the README's speed (cm, s), skipping the T-pose blend-in
    root = m.root_positions()
    d = root[-1] - root[6]
    speed = math.hypot(d[0], d[2]) / 100 / ((m.n_frames - 7) * m.frame_time_s)
    assert abs(speed - MOCAP_SPEED_MPS[stem]) < 0.05 and d[2] > 0
    assert 70 < np.median(root[6:, 1]) < 120  # hip height [cm]


def test_reader_fk_matches_bvhio_on_mocap():
    path = _mocap_dir() / "cmu_16_15_walk_daz43.bvh"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    m = read_bvh(path)
    names, ref = _bvhio_positions(path, [100, 300])
    assert names == m.joint_names
    assert np.abs(m.world_positions()[[100, 300]] - ref).max() < 1e-3


_MIXED = """HIERARCHY
ROOT Hips {
\tOFFSET 1 2 3
\tCHANNELS 6 Zposition Xposition Yposition Yrotation Xrotation Zrotation
\tJOINT A
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\tJOINT B {
\t\t\tOFFSET 0 0 12
\t\t\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
\t\t\tJOINT C
\t\t\t{
\t\t\t\tOFFSET 5 0 0
\t\t\t\tCHANNELS 1 Yrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 1 0 0
\t\t\t\t}
\t\t\t}
\t\t\tJOINT D
\t\t\t{
\t\t\t\tOFFSET 0 -3 0
\t\t\t\tCHANNELS 0
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 0 -1 0
\t\t\t\t}
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 8.333333e-03
1 2 3 10 20 30 40 50 60 1 2 3 70 80 90 45
4 5 6 -10 25 -35 4 5 6 7 8 9 11 12 13 -33
-1.5E+1 2.5e0 .5 170 -80 95 -120 30 10 0 0 0 0 0 0 181
"""


def test_reader_mixed_orders_and_channel_subsets_match_bvhio(tmp_path):
    path = tmp_path / "mixed.bvh"
    path.write_bytes(_MIXED.replace("\n", "\r\n").encode())
    m = read_bvh(path)
    assert [j.channels for j in m.joints][2] == ("Xposition", "Yposition", "Zposition",
                                                 "Zrotation", "Yrotation", "Xrotation")
    assert [j.rotation_order for j in m.joints] == ["YXZ", "XZY", "ZYX", "Y", ""]
    assert math.isclose(m.frame_time_s, 8.333333e-3)
    # bvhio needs each '{' on its own line (FORMATS.md); ours takes both
    plain = tmp_path / "mixed_plain.bvh"
    plain.write_text(re.sub(r" \{\n", "\n{\n", _MIXED))
    names, ref = _bvhio_positions(plain, [0, 1, 2])
    assert names == m.joint_names
    assert np.abs(m.world_positions() - ref).max() < 1e-3
    # position channels replace the offset's components (root and joint B)
    assert np.allclose(m.root_positions()[0], [2, 3, 1])
    ends = m.end_site_world_positions()
    assert set(ends) == {3, 4} and np.isfinite(ends[3]).all()


# ---------------------------------------------------------------------------------------
# (e) malformed input

_SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 1 2 3
1 91 0 5 0 0 4 5 6
"""
_SMALL_LINES = _SMALL.split("\n")


def _sub(old: str, new: str, text: str = _SMALL) -> str:
    assert old in text
    return text.replace(old, new, 1)


MALFORMED = [
    # (id, text, line, message pattern)
    ("empty", "", 1, "empty file"),
    ("blank", "  \n\t\n", 1, "empty file"),
    ("no-hierarchy", _SMALL.split("\n", 1)[1], 1, "missing HIERARCHY"),
    ("no-motion", _SMALL.split("MOTION")[0], 15, "missing MOTION"),
    ("motion-only", "MOTION\nFrames: 0\nFrame Time: 1\n", 1, "missing HIERARCHY"),
    ("unknown-keyword", _sub("OFFSET 0 10 0", "OFFSETT 0 10 0"), 8, "unknown keyword 'OFFSETT'"),
    ("unknown-channel", _sub("Zrotation Xrotation Yrotation", "Zrotation Wrotation Yrotation"), 5,
     "unknown channel name 'Wrotation'"),
    ("channel-count-short", _sub("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation"),
     9, "wrong channel count"),
    ("channel-count-7", _sub("CHANNELS 3 Zrotation", "CHANNELS 7 Zrotation"), 9, "wrong channel count 7"),
    ("channel-count-word", _sub("CHANNELS 3 Zrotation", "CHANNELS three Zrotation"), 9, "wrong channel count"),
    ("channel-twice", _sub("Zrotation Xrotation Yrotation", "Zrotation Xrotation Zrotation"), 5, "listed twice"),
    ("row-short", _sub("1 91 0 5 0 0 4 5 6", "1 91 0 5 0 0 4 5"), 20, "has 8 values, expected 9"),
    ("row-long", _sub("0 90 0 0 0 0 1 2 3", "0 90 0 0 0 0 1 2 3 4"), 19, "has 10 values, expected 9"),
    ("truncated", _SMALL.rsplit("1 91", 1)[0], 19, r"truncated: 'Frames: 2' but the file ends after 1"),
    ("truncated-no-rows", _SMALL.split("0 90")[0], 18, "ends after 0 motion"),
    ("extra-rows", _SMALL + "2 92 0 0 0 0 7 8 9\n", 21, "more motion rows than 'Frames: 2'"),
    ("nan", _sub("1 91 0 5", "1 nan 0 5"), 20, "non-finite value 'nan'"),
    ("inf", _sub("1 91 0 5", "1 -inf 0 5"), 20, "non-finite value '-inf'"),
    ("overflow", _sub("1 91 0 5", "1 1e999 0 5"), 20, "not finite"),
    ("non-numeric", _sub("1 91 0 5", "1 9l 0 5"), 20, "'9l' is not a number"),
    ("comma", _sub("1 91 0 5", "1 91,0 0 5"), 20, "is not a number"),
    ("frame-time-zero", _sub("Frame Time: 0.0333333", "Frame Time: 0"), 18, "Frame Time must be > 0"),
    ("frame-time-negative", _sub("Frame Time: 0.0333333", "Frame Time: -0.1"), 18, "Frame Time must be > 0"),
    ("frame-time-word", _sub("Frame Time: 0.0333333", "Frame Time: fast"), 18, "not a number"),
    ("frame-time-missing", _sub("Frame Time: 0.0333333\n", ""), 18, "expected 'Frame Time: dt'"),
    ("frames-missing", _sub("Frames: 2\n", ""), 17, "expected 'Frames: N'"),
    ("frames-negative", _sub("Frames: 2", "Frames: -2"), 17, "whole number"),
    ("frames-float", _sub("Frames: 2", "Frames: 2.5"), 17, "whole number"),
    ("unclosed-brace", _sub("    }\n  }\n}\n", "    }\n  }\n"), 15, "unbalanced braces: joint 'Hips' opened at line 2"),
    ("extra-brace", _sub("    }\n  }\n}\n", "    }\n  }\n}\n}\n"), 16, "unbalanced braces: '}' without"),
    ("no-open-brace", _sub("JOINT Spine\n  {\n", "JOINT Spine\n"), 7, "expected '{' after joint 'Spine'"),
    ("duplicate-name", _sub("JOINT Spine", "JOINT Hips"), 6, "duplicate joint name 'Hips' .first at line 2"),
    ("offset-short", _sub("OFFSET 0 10 0", "OFFSET 0 10"), 8, "OFFSET needs 3 numbers, got 2"),
    ("offset-word", _sub("OFFSET 0 10 0", "OFFSET 0 ten 0"), 8, "'ten' is not a number"),
    ("offset-missing", _sub("    OFFSET 0 10 0\n", ""), 13, "joint 'Spine' .line 6. has no OFFSET"),
    ("second-root", _sub("MOTION", "ROOT Other\n{\n}\nMOTION"), 16, "a second ROOT"),
    ("motion-missing-keyword", _sub("MOTION\n", ""), 16, "missing MOTION before 'Frames: 2'"),
    ("end-site-typo", _sub("End Site", "End Sight"), 10, "expected 'End Site'"),
    ("channels-in-end-site", _sub("OFFSET 0 5 0", "OFFSET 0 5 0\n      CHANNELS 0"), 13, "CHANNELS inside an End Site"),
    ("joint-no-name", _sub("JOINT Spine", "JOINT"), 6, "JOINT without a name"),
]


@pytest.mark.parametrize("text,line,pattern", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_raises_bvh_error_with_line(text, line, pattern, tmp_path):
    with pytest.raises(BvhError) as e:
        parse_bvh(text, path="in.bvh")
    assert e.value.line == line, str(e.value)
    assert re.search(pattern, e.value.message), str(e.value)
    assert str(e.value).startswith(f"in.bvh:{line}: ") and "\n" not in str(e.value)
    # the same through a file
    p = tmp_path / "f.bvh"
    p.write_text(text)
    with pytest.raises(BvhError) as e2:
        read_bvh(p)
    assert (e2.value.path, e2.value.line) == (str(p), line)


def test_file_level_errors(tmp_path):
    with pytest.raises(BvhError, match="no such file") as e:
        read_bvh(tmp_path / "missing.bvh")
    assert e.value.path == str(tmp_path / "missing.bvh") and e.value.line is None
    with pytest.raises(BvhError, match="is a directory"):
        read_bvh(tmp_path)
    p = tmp_path / "bin.bvh"
    p.write_bytes(b"HIERARCHY\nROOT a\n\x00\x01\x02\xff\xfe")
    with pytest.raises(BvhError, match="binary") as e:
        read_bvh(p)
    assert e.value.line == 3
    p.write_bytes(b"")
    with pytest.raises(BvhError, match="empty file"):
        read_bvh(p)


def test_reader_tolerates_real_world_variants(tmp_path):
    base = parse_bvh(_SMALL)
    variants = {
        "crlf": _SMALL.replace("\n", "\r\n"),
        "cr": _SMALL.replace("\n", "\r"),
        "tabs": _SMALL.replace("  ", "\t"),
        "brace-same-line": _SMALL.replace("Hips\n{", "Hips {").replace("Spine\n  {", "Spine{"),
        "closing-on-one-line": _SMALL.replace("    }\n  }\n}\n", "    } } }\n"),
        "scientific": _SMALL.replace("1 91 0 5 0 0 4 5 6", "1.0e0 9.1E+01 0 5 0. -0.0 4 .5e1 6"),
        "no-trailing-newline": _SMALL.rstrip("\n"),
        "blank-lines": _SMALL.replace("\n", "\n\n"),
        "lowercase-channels": _SMALL.replace("Zrotation Xrotation Yrotation\n    End", "zrotation XROTATION "
                                             "Yrotation\n    End"),
        "frames-no-space": _SMALL.replace("Frames: 2", "Frames:2").replace("Frame Time: ", "Frame Time:\t"),
    }
    for name, text in variants.items():
        m = parse_bvh(text, name)
        assert m.joint_names == ["Hips", "Spine"], name
        assert m.n_frames == 2 and np.allclose(m.frames, base.frames), name
        assert np.allclose(m.world_positions(), base.world_positions()), name
    p = tmp_path / "bom.bvh"
    p.write_bytes(b"\xef\xbb\xbf" + _SMALL.replace("Spine", "Sp\u00efne").encode("utf-8") + b"\x1a")
    assert read_bvh(p).joint_names == ["Hips", "Sp\u00efne"]
    p.write_bytes(_SMALL.replace("Spine", "Sp\xefne").encode("latin-1"))
    assert read_bvh(p).joint_names == ["Hips", "Sp\u00efne"]
    zero = parse_bvh(_SMALL.replace("Frames: 2", "Frames: 0").split("0 90")[0])
    assert zero.frames.shape == (0, 9) and zero.world_positions().shape == (0, 2, 3)


def test_small_fk_by_hand():
    m = parse_bvh(_SMALL)
    wp = m.world_positions()
    assert np.allclose(wp[0], [[0, 90, 0], [0, 100, 0]])
    # frame 1: root at (1, 91, 0) rotated 5 deg about Z; Spine offset (0, 10, 0)
    c, s = math.cos(math.radians(5)), math.sin(math.radians(5))
    assert np.allclose(wp[1, 1], [1 - 10 * s, 91 + 10 * c, 0])
    assert m.channel_slice(1) == slice(6, 9)
    assert isinstance(m, BvhMotion) and m.channel(1, "Xposition") is None


# ---------------------------------------------------------------------------------------
# (f) fuzz: mutations parse or raise BvhError, never anything else

_GARBAGE = ["", "nan", "inf", "-inf", "1e999", "1e-999", "{", "}", "{ {", "JOINT", "ROOT", "End", "Site", "End Site",
            "CHANNELS", "OFFSET", "MOTION", "HIERARCHY", "Frames:", "Frame Time:", "0", "-1", "7", "99999999999999999999",
            "abc", "1.5.3", "Xrotation", "Zposition", "\t", "\r", "\u00a0", "\x0c", "1_0", "0x10", "+.5", "é", "#"]


@st.composite
def _mutated(draw) -> str:
    lines = list(_SMALL_LINES)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "duplicate", "swap", "token", "insert", "truncate"]))
        if not lines:
            lines = [""]
        i = draw(st.integers(0, len(lines) - 1))
        if op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "insert":
            lines.insert(i, draw(st.sampled_from(_GARBAGE) | st.text(max_size=12)))
        elif op == "token":
            toks = lines[i].split()
            if toks:
                k = draw(st.integers(0, len(toks) - 1))
                toks[k] = draw(st.sampled_from(_GARBAGE) | st.text(max_size=8))
                lines[i] = " ".join(toks)
        else:
            text = "\n".join(lines)
            cut = draw(st.integers(0, len(text)))
            lines = text[:cut].split("\n")
    return "\n".join(lines)


@settings(max_examples=200, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutated())
def test_fuzz_mutations_parse_or_raise_bvh_error(text):
    try:
        m = parse_bvh(text, "fuzz.bvh")
    except BvhError as e:
        assert e.line is None or e.line >= 1
        assert "\n" not in str(e)
        return
    wp = m.world_positions()
    assert wp.shape == (m.n_frames, m.n_joints, 3)
    assert np.isfinite(m.frames).all() and m.frame_time_s > 0


@settings(max_examples=50, deadline=None, database=None)
@given(st.binary(max_size=200) | st.builds(lambda a, b: a + b, st.just(_SMALL.encode()[:300]), st.binary(max_size=40)))
def test_fuzz_bytes_read_or_raise_bvh_error(data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.bvh"
        p.write_bytes(data)
        try:
            read_bvh(p)
        except BvhError:
            pass

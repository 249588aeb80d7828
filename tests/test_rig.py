"""The rig: structure, anthropometry, poses, and its file's error paths."""

import math
import textwrap

import numpy as np
import pinocchio as pin
import pytest

from animtool.errors import PoseError, RigError
from animtool.rig import build_rig, load_rig
from animtool.yamlio import parse_yaml

HUMANIK = {"Hips", "Spine", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm",
           "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot"}


def test_paper_counts(rig):
    assert len(rig.segments) == 15
    assert rig.joint_dof == 34
    assert rig.nv == 40 and rig.nq == 41  # free-flyer: 6 velocity, 7 position coordinates
    assert set(rig.segment_names) == HUMANIK
    assert rig.segments[0].name == "Hips" and rig.segments[0].is_root


def test_mass_and_height(rig):
    assert rig.total_mass() == pytest.approx(65.0)
    data = rig.model.createData()
    pin.framesForwardKinematics(rig.model, data, rig.tpose_q)
    head_top = data.oMf[rig.frame_id("Head_end")].translation[2]
    assert head_top == pytest.approx(1.70, abs=1e-9)


def test_tpose_is_zero_angles_and_arms_out(rig):
    q = rig.tpose_q
    assert np.all(q[7:] == 0)
    P = rig.world_placements(q)
    for side, sign in (("Left", 1), ("Right", -1)):
        d = P[f"{side}Hand"].translation - P[f"{side}Arm"].translation
        assert sign * d[1] > 0.3 and abs(d[0]) < 1e-9 and abs(d[2]) < 1e-9  # arm along +-y
        assert np.allclose(P[f"{side}Arm"].rotation, np.eye(3))


def test_standing_pose(rig, standing):
    data = rig.model.createData()
    c = pin.centerOfMass(rig.model, data, standing)
    P = rig.world_placements(standing)
    ankles = np.mean([P["LeftFoot"].translation, P["RightFoot"].translation], axis=0)
    assert c[0] - ankles[0] == pytest.approx(0.045, abs=1e-6)  # CoM 4.5 cm ahead of the ankles
    assert 0.54 * 1.7 < c[2] < 0.59 * 1.7  # CoM height, usual fraction of stature
    assert math.degrees(rig.angles(standing, "LeftLeg")[0]) == pytest.approx(5.0)
    # soles flat on the floor, pelvis upright, arms down
    for foot in ("LeftFoot", "RightFoot"):
        assert np.allclose(P[foot].rotation, np.eye(3), atol=1e-9)
        assert min(p[2] for p in rig.sole_polygon_world(standing)[foot]) == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(P["Hips"].rotation, np.eye(3))
    assert P["LeftHand"].translation[2] < P["LeftArm"].translation[2] - 0.4


def test_feet_heel_behind_ankle():
    bare = load_rig("humanoid-barefoot")
    for foot in bare.feet:
        xs = foot.sole_m[:, 0]
        assert xs.min() == pytest.approx(-0.2 * 0.152 * 1.7)  # heel behind the ankle
        assert xs.max() == pytest.approx(0.8 * 0.152 * 1.7)  # toes in front
        assert xs.max() - xs.min() == pytest.approx(0.152 * 1.7)  # Winter: foot 0.152 H


def test_shoes_extend_the_sole_only(rig):
    bare = load_rig("humanoid-barefoot")
    for shod, barefoot in zip(rig.feet, bare.feet):
        assert shod.sole_m[:, 0].min() == pytest.approx(barefoot.sole_m[:, 0].min() - 0.010)
        assert shod.sole_m[:, 0].max() == pytest.approx(barefoot.sole_m[:, 0].max() + 0.015)
        assert np.allclose(shod.sole_m[:, 1], barefoot.sole_m[:, 1])
    assert np.allclose(rig.pose_q("standing"), bare.pose_q("standing"))  # same body, same stance
    assert rig.total_mass() == bare.total_mass()


def test_mirror_symmetry(rig):
    """Equal angles on both sides give a pose mirrored across the sagittal plane."""
    rng = np.random.default_rng(0)
    q = rig.pose_q("standing").copy()
    for s in rig.joints:
        if s.name.startswith("Left"):
            a = rng.uniform(s.lower_rad, s.upper_rad)
            q[s.idx_q:s.idx_q + s.nq] = a
            r = rig.segment("Right" + s.name[4:])
            q[r.idx_q:r.idx_q + r.nq] = a
    P = rig.world_placements(q)
    M = np.diag([1.0, -1.0, 1.0])
    for s in rig.segments:
        if s.name.startswith("Left"):
            pl, pr = P[s.name].translation, P["Right" + s.name[4:]].translation
            assert np.allclose(M @ pl, pr, atol=1e-9)


def test_inertias_positive_definite(rig):
    for s in rig.segments:
        ev = np.linalg.eigvalsh(s.inertia_kgm2)
        assert ev.min() > 0
        assert ev.max() <= ev.sum() - ev.max() + 1e-12  # triangle inequality of principal moments


def test_scaling(rig):
    big = load_rig(height_m=1.87, mass_kg=90)
    assert big.total_mass() == pytest.approx(90)
    assert big.segment("LeftUpLeg").offset_m[1] == pytest.approx(rig.segment("LeftUpLeg").offset_m[1] * 1.1)


def _rig_text(extra="", seg_extra=""):
    return textwrap.dedent(f"""\
        name: tiny
        height_m: 1.0
        mass_kg: 10
        {extra}
        segments:
          Hips:
            parent: null
            mass_fraction: 0.5
            shapes: [{{type: box, center_h: [0, 0, 0], size_h: [0.1, 0.1, 0.1]}}]
          LeftFoot:
            parent: Hips
            offset_h: [0, 0, -0.5]
            mass_fraction: 0.5
            {seg_extra}
            joint: {{axes: [y], range_deg: [[-10, 10]]}}
            sole_h: [[-0.05, -0.02], [0.1, -0.02], [0.1, 0.02], [-0.05, 0.02]]
            contact: true
            shapes: [{{type: box, center_h: [0, 0, 0], size_h: [0.1, 0.1, 0.1]}}]
        """)


def test_tiny_rig_builds():
    data, lines = parse_yaml(_rig_text(), "tiny.yaml")
    r = build_rig(data, lines)
    assert r.nv == 7 and r.total_mass() == pytest.approx(10)


@pytest.mark.parametrize("text,needle,line", [
    (_rig_text(extra="colour: red"), "unknown key 'colour'", 4),
    (_rig_text(seg_extra="massfraction: 0.1"), "unknown key 'massfraction'", 14),
    (_rig_text().replace("parent: Hips", "parent: Pelvis"), "parent 'Pelvis' is not a segment", 11),
    (_rig_text().replace("mass_fraction: 0.5\n    ", "mass_fraction: -0.5\n    ", 1), "mass_fraction must be > 0", 8),
    (_rig_text().replace("[[-10, 10]]", "[[10, -10]]"), "min < max", 15),
    (_rig_text().replace("axes: [y]", "axes: [w]"), "joint.axes", 15),
    (_rig_text().replace("axes: [y], range_deg: [[-10, 10]]", "axes: [y, -y], range_deg: [[-10, 10], [-5, 5]]"),
     "repeats an axis", 15),
    (_rig_text().replace("height_m: 1.0", "height_m: .nan"), "must be finite", 2),
    (_rig_text(seg_extra="toe_extension_max_deg: 120"), "toe_extension_max_deg must lie in [0, 90]", 14),
    (_rig_text(seg_extra="toe_extension_max_deg: -5"), "toe_extension_max_deg", 14),
])
def test_rig_errors_name_the_line(text, needle, line):
    data, lines = parse_yaml(text, "tiny.yaml")
    with pytest.raises(RigError) as ei:
        build_rig(data, lines)
    msg = str(ei.value)
    assert needle in msg, msg
    assert msg.startswith(f"tiny.yaml:{line}:"), msg


def test_unknown_body_lists_bodies(rig):
    with pytest.raises(RigError, match="no body 'Tail'.*LeftFoot"):
        rig.segment("Tail")


def test_unknown_pose_lists_poses(rig):
    with pytest.raises(PoseError, match="poses: standing, tpose"):
        rig.pose_q("sitting")


def test_unknown_rig_lists_rigs():
    with pytest.raises(RigError, match="shipped rigs: humanoid, humanoid-barefoot"):
        load_rig("robot")

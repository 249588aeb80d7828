"""Toes that bend at the ball line: the sole's geometry, the retargeted walk's push-off on
them, the exported toe joint (read back by an independent BVH parser)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from animtool import paths
from animtool.balance.frame import (sole_outline_local, sole_points_world, supporting_part,
                                    toe_extension_rad)
from animtool.rig import load_rig


def _pitched(seg, pitch_rad: float) -> pin.SE3:
    """A sole placement turned heel-up by ``pitch_rad`` about its ball line, that line on
    the floor (world = sole frame at zero pitch)."""
    R = pin.utils.rpyToMatrix(0.0, pitch_rad, 0.0)  # about y: +pitch takes x towards -z (toe down)
    ball = np.array([seg.ball_x_m, 0.0, 0.0])
    return pin.SE3(R, ball - R @ ball)


@pytest.fixture(scope="module")
def foot():
    return load_rig().segment("LeftFoot")


def test_the_outline_gets_the_ball_line(foot):
    P, toe = sole_outline_local(foot)
    on = np.isclose(P[:, 0], foot.ball_x_m)
    assert on.sum() == 2 and not toe[on].any()  # the two crossings, on the hind side
    assert np.all(P[toe, 0] > foot.ball_x_m) and np.all(P[~toe, 0] <= foot.ball_x_m + 1e-12)
    assert len(P) == len(foot.sole_m) + 2


@pytest.mark.parametrize("deg", [5.0, 20.0, 45.0])
def test_toes_stay_flat_on_the_floor_as_the_heel_rises(foot, deg):
    rig = load_rig()
    M = _pitched(foot, math.radians(deg))
    assert math.isclose(toe_extension_rad(foot, M.rotation), math.radians(deg), abs_tol=1e-9)
    P = sole_points_world(rig, foot.name, M)
    _, toe = sole_outline_local(foot)
    assert np.abs(P[toe, 2]).max() < 1e-9  # the toes lie on the floor
    assert P[~toe, 2].min() > -1e-9  # nothing under it
    # the support: from the ball line to the tip, 6-7 cm deep on this rig (a rigid plate
    # on its tip supports a strip along the tip only)
    S = supporting_part(rig, foot.name, M)
    depth = float(np.ptp(S[:, 0]))
    assert depth > 0.06 and math.isclose(float(S[:, 0].max()), float(np.max(foot.sole_m[:, 0])), abs_tol=1e-9)


def test_past_their_range_the_toes_turn_with_the_foot(foot):
    rig = load_rig()
    lim = foot.toe_max_rad
    assert math.isclose(math.degrees(lim), 50.0)  # Bojsen-Moller & Lamoreux 1979, shod
    M = _pitched(foot, lim + math.radians(10.0))
    assert math.isclose(toe_extension_rad(foot, M.rotation), lim)
    tip = float(np.max(foot.sole_m[:, 0])) - foot.ball_x_m
    P = sole_points_world(rig, foot.name, M)
    assert math.isclose(float(P[:, 2].min()), -tip * math.sin(math.radians(10.0)), rel_tol=1e-6)
    # toe up (on the heel) and a rigid sole: no bend
    assert toe_extension_rad(foot, _pitched(foot, -0.3).rotation) == 0.0
    rigid = replace(foot, toe_max_rad=0.0)
    assert toe_extension_rad(rigid, M.rotation) == 0.0


def _walk(fps: float):
    shared = paths.shared_dir()
    if shared is None:
        pytest.skip("../shared is absent (set ANIMTOOL_SHARED): the CMU walks are not available")
    from animtool.quiet import silence_stdout
    from animtool.walking import load_walk

    rig = load_rig()
    with silence_stdout():
        return rig, load_walk(rig, shared / "data" / "mocap" / "cmu_16_15_walk_daz43.bvh", fps=fps)


def test_a_foot_on_toes_tilted_sideways_rolls_about_its_ball_line(foot):
    """A stance taken over on its bent toes with the foot tilted sideways (CMU 07_03 after
    heel strike: 27 deg heel-up, its toe corners 0.5 mm under and 7.8 mm over the floor)
    rolls about its ball line (:func:`~animtool.contact.standing_edge`): as the
    heel rises a further 20 deg no toe point moves and the lowest stays on the floor.
    About the horizontal axis through the line's middle at the floor instead
    the low corner swung along the floor by over a millimetre (`check`'s slide limit)."""
    from animtool.stepping.ik import StanceRef
    from animtool.contact import ball_line, lateral_axis, on_its_toes, standing_edge

    rig = load_rig()
    R = pin.utils.rpyToMatrix(math.radians(6.0), 0.0, 0.0) @ _pitched(foot, math.radians(27.0)).rotation
    M = pin.SE3(R, np.zeros(3))
    M = pin.SE3(R, np.array([0.0, 0.0, -sole_points_world(rig, foot.name, M)[:, 2].min()]))
    _, toe = sole_outline_local(foot)
    P0 = sole_points_world(rig, foot.name, M)
    assert on_its_toes(rig, foot.name, M) and np.ptp(P0[toe, 2]) > 0.005  # tilted: one side up
    low = int(np.argmin(np.where(toe, P0[:, 2], np.inf)))

    def rolled(e, axis):
        return sole_points_world(rig, foot.name, StanceRef(oMsole0=M, edge_point_m=e, edge_axis=axis)
                                 .placement(math.radians(20.0)))

    e, axis = standing_edge(rig, foot.name, M)
    P1 = rolled(e, axis)
    assert np.abs(P1[toe] - P0[toe]).max() < 1e-9 and P1[~toe, 2].max() > P0[~toe, 2].max() + 0.01  # heel up
    # a foot taken over with its toes 2 mm up: the line is taken that much lower (the
    # runner's rows bring the foot down onto it)
    up = pin.SE3(R, M.translation + np.array([0.0, 0.0, 0.002]))
    e_up, axis_up = standing_edge(rig, foot.name, up)
    assert np.allclose(e_up, e) and np.allclose(axis_up, axis)
    mid = ball_line(rig, foot.name, M).mean(axis=0)
    P2 = rolled(np.array([mid[0], mid[1], 0.0]), lateral_axis(R))
    assert np.linalg.norm((P2[low] - P0[low])[:2]) > 0.001
    # level across (no tilt): the horizontal axis through the line's middle on the floor
    L = _pitched(foot, math.radians(27.0))
    e_l, axis_l = standing_edge(rig, foot.name, L)
    mid_l = ball_line(rig, foot.name, L).mean(axis=0)
    assert np.allclose(e_l, [mid_l[0], mid_l[1], 0.0]) and np.allclose(axis_l, [0.0, 1.0, 0.0])


@pytest.mark.slow
def test_the_retargeted_push_off_rolls_over_the_ball_with_the_toes_down():
    """On the retargeted CMU 16_15 walk (120 fps), every frame a foot is down on its toes
    (toe contact, heel up) has its ball line and toes on the floor (within 2.5 mm: the
    retarget's floor tolerance) while the foot is pitched up to 50 deg."""
    rig, w = _walk(120.0)
    data = rig.model.createData()
    names = [f.name for f in rig.feet]
    seen = 0
    for k in range(len(w.q)):
        pin.framesForwardKinematics(rig.model, data, w.q[k])
        for j, name in enumerate(names):
            if not (w.toe_contacts[k, j] and not w.heel_contacts[k, j]):
                continue
            seg = rig.segment(name)
            M = data.oMf[rig.sole_frame(name)]
            phi = toe_extension_rad(seg, M.rotation)
            if phi < math.radians(5.0):
                continue
            seen += 1
            P = sole_points_world(rig, name, M)
            _, toe = sole_outline_local(seg)
            assert np.abs(P[toe, 2]).max() < 2.5e-3, (k, name, P[toe, 2])
            assert phi < seg.toe_max_rad
    assert seen > 20  # every push-off of the clip


def test_the_exported_toe_joint_keeps_the_toes_level(tmp_path):
    """The BVH written for the walk: read by bvhio, each toe joint sits on its sole's ball
    line (Pinocchio's foot placement); where a foot pitches toe-down, the toe bone (the
    file's offsets and rotations) is level."""
    bvhio = pytest.importorskip("bvhio")
    from animtool.bvh import read_bvh
    from animtool.clip import Clip
    from animtool.conventions import vec_to_bvh_cm
    from exporters.bvh import BvhExporter

    rig, w = _walk(30.0)
    clip = Clip(rig=rig, fps=30.0, q=w.q)
    path = tmp_path / "walk.bvh"
    BvhExporter().write(clip, path)
    root = bvhio.readAsHierarchy(str(path))
    layout = {j.Name: j for j, _, _ in root.layout()}
    m = read_bvh(path)
    names = m.joint_names
    Rw, _ = m.world_transforms()
    data = rig.model.createData()
    checked = 0
    for f in range(0, len(w.q), 2):
        root.loadPose(f)
        pin.framesForwardKinematics(rig.model, data, w.q[f])
        for foot in rig.feet:
            toe = layout[foot.name.replace("Foot", "ToeBase")]
            M = data.oMf[rig.frame_id(foot.name)]
            want = vec_to_bvh_cm(M.act(np.array([foot.ball_x_m, 0.0, foot.sole_z_m])))
            assert np.abs(np.array(list(toe.PositionWorld)) - want).max() < 1e-3
            phi = toe_extension_rad(foot, data.oMf[rig.sole_frame(foot.name)].rotation)
            if phi < math.radians(5.0) or phi >= foot.toe_max_rad:
                continue
            # the toe bone (joint -> end site, the file's own offsets and rotations) in the
            # world, BVH y up: level
            ti = names.index(toe.Name)
            d = Rw[f, ti] @ m.joints[ti].end_site
            assert abs(d[1]) / np.linalg.norm(d) < 0.02, (f, foot.name, d)
            checked += 1
    assert checked > 5

"""The step's fast paths give the answers of their plain forms: the closed-form leg in
scalar arithmetic against its matrix form, the written-out cross product against
``np.cross``, the touchdown IK with shared stance-leg solutions against the IK without,
the step QPs shared across runners handed out one runner at a time."""

import gc
import math

import numpy as np
import pinocchio as pin

from animtool.stepping.ik import LowerBodyIK, StanceMemo, StanceRef
from animtool.stepping.legs import Leg, rot_x, rot_y, rot_z, yxz_angles
from animtool.vec3 import cross, cross_rows


def _leg_in_matrix_form(leg: Leg, oMpelvis, oMsole, knee_min_rad: float, swivel0_rad: float) -> np.ndarray:
    """:meth:`Leg.solve`'s angles computed with 3x3 rotation matrices (the module's
    conventions: ``R_hip = Ry(a) Rx(b) Rz(swivel)``, ``R_ank = Ry Rx Rz`` of what is left)."""
    Rp = oMpelvis.rotation
    d = Rp.T @ (leg.ankle_position(oMsole) - leg.hip_position(oMpelvis))
    n = float(np.linalg.norm(d))
    L1, L2 = leg.L1, leg.L2
    n_max = leg.reach(knee_min_rad)
    if n > n_max:
        knee, d = knee_min_rad, d * (n_max / n)
    else:
        knee = math.pi - math.acos(min(1.0, max(-1.0, (L1 * L1 + L2 * L2 - n * n) / (2 * L1 * L2))))
    w = np.array([-L2 * math.sin(knee), 0.0, -L1 - L2 * math.cos(knee)])
    S = Rp.T @ oMsole.rotation

    def angles(swivel):
        u = rot_z(swivel) @ w
        rho, phi = math.hypot(u[1], u[2]), math.atan2(u[2], u[1])
        cb = min(1.0, max(-1.0, float(d[1]) / max(rho, 1e-12)))
        b = min([math.acos(cb) - phi, -math.acos(cb) - phi], key=lambda x: abs(math.remainder(x, 2 * math.pi)))
        b = math.remainder(b, 2 * math.pi)
        v = rot_x(b) @ u
        a = math.remainder(math.atan2(d[0], d[2]) - math.atan2(v[0], v[2]), 2 * math.pi)
        R_ank = (rot_y(a) @ rot_x(b) @ rot_z(swivel) @ rot_y(knee)).T @ S
        return np.array([a, b, swivel]), np.array(yxz_angles(R_ank))

    s0, s1 = swivel0_rad, swivel0_rad + 1e-3
    f0, f1 = angles(s0)[1][2], angles(s1)[1][2]
    for _ in range(8):
        if abs(f1) < 1e-10 or abs(f1 - f0) < 1e-14:
            break
        s0, s1, f0 = s1, s1 - f1 * (s1 - s0) / (f1 - f0), f1
        f1 = angles(s1)[1][2]
    hip, ank = angles(s1)
    sh, sa = leg._signs
    return np.concatenate([hip * sh, [knee], ank * sa])


def test_leg_solve_matches_its_matrix_form(rig, standing):
    """Random pelvis and sole placements around standing (some out of reach, some past a
    joint range): the same angles to 1e-12 rad, the same reach excess and worst joint."""
    rng = np.random.default_rng(3)
    d = rig.model.createData()
    pin.framesForwardKinematics(rig.model, d, standing)
    converged = 0
    for foot in [f.name for f in rig.feet]:
        leg = Leg(rig, foot)
        oMp, oMs = d.oMi[1], d.oMf[rig.sole_frame(foot)]
        for _ in range(300):
            P = pin.SE3(pin.exp3(rng.normal(0, 0.2, 3)), oMp.translation + rng.normal(0, 0.08, 3))
            M = pin.SE3(pin.exp3(rng.normal(0, 0.3, 3)), oMs.translation + rng.normal(0, 0.1, 3))
            knee_min, swivel0 = rng.uniform(0.0, 0.3), rng.normal(0.0, 0.3)
            sol = leg.solve(P, M, knee_min, swivel0)
            ref = _leg_in_matrix_form(leg, P, M, knee_min, swivel0)
            if abs(ref[6]) > 1e-9:  # the swivel's secant did not converge (a pose no step asks for):
                continue  # both forms then wander chaotically, rounding apart
            converged += 1
            assert np.max(np.abs(sol.angles - ref)) < 1e-12
            vals = ref
            over = np.maximum(leg.lower - vals, vals - leg.upper)
            assert abs(sol.limit_excess_rad - max(0.0, float(over.max()))) < 1e-12
    assert converged > 500  # (of 600)


def test_cross_is_np_cross_bit_for_bit():
    rng = np.random.default_rng(4)
    for _ in range(2000):
        a = rng.normal(size=3) * 10.0 ** rng.uniform(-6, 3)
        b = rng.normal(size=3) * 10.0 ** rng.uniform(-6, 3)
        rs = rng.normal(size=(9, 3))
        assert np.array_equal(cross(a, b), np.cross(a, b))
        assert np.array_equal(cross(a, cross(a, b)), np.cross(a, np.cross(a, b)))
        assert np.array_equal(cross_rows(a, rs), np.cross(a, rs))
    assert np.array_equal(cross([1.0, 0.0, 0.0], (0.0, 0.0, 1.0)), np.cross([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]))


def _rolling_case(rig, standing):
    """A stance on the left sole, able to roll over its toe edge, and the CoM carried far
    enough forward that the stance heel must rise (as at a big step's touchdown)."""
    m, d = rig.model, rig.model.createData()
    pin.framesForwardKinematics(m, d, standing)
    oMst = d.oMf[rig.sole_frame("LeftFoot")].copy()
    sole = rig.segment("LeftFoot").sole_m
    toe_x = float(sole[:, 0].max())
    edge = oMst.act(np.array([toe_x, 0.0, 0.0]))
    edge[2] = 0.0
    stance = StanceRef(oMsole0=oMst, edge_point_m=edge, edge_axis=oMst.rotation @ np.array([0.0, 1.0, 0.0]))
    R = d.oMf[rig.frame_id("Hips")].rotation.copy()
    c = pin.centerOfMass(m, d, standing) + np.array([0.16, 0.0, -0.03])
    tgt = d.oMf[rig.sole_frame("RightFoot")].copy()
    return stance, R, c, tgt


def test_shared_stance_solutions_give_the_same_ik(rig, standing):
    """Touchdown IKs for two landing points from one start, with one stance memo and
    without: the same configurations bit for bit, and the second IK reuses stance
    solutions the first computed (its start and first Jacobian)."""
    stance, R, c, tgt = _rolling_case(rig, standing)
    q0 = standing.copy()
    q0[0:3] += c - pin.centerOfMass(rig.model, rig.model.createData(), standing)
    knee = math.radians(5)
    memo = StanceMemo(stance, ("LeftFoot", knee, 0.8))
    sizes = []
    for dx in (0.30, 0.42):
        M = tgt.copy()
        M.translation = tgt.translation + np.array([dx, 0.0, 0.0])
        kw = {"com_target_m": c, "pelvis_R": R, "stance": stance, "oMswing_target": M, "planted": True}
        plain = LowerBodyIK(rig, "LeftFoot", "RightFoot", delta_m=1e-5, knee_min_rad=knee).solve(q0, **kw)
        shared = LowerBodyIK(rig, "LeftFoot", "RightFoot", delta_m=1e-5, knee_min_rad=knee,
                             stance_memo=memo).solve(q0, **kw)
        assert np.array_equal(plain.q, shared.q)
        assert plain.stance.roll_rad == shared.stance.roll_rad and plain.converged == shared.converged
        sizes.append(len(memo.solutions))
    assert plain.stance.roll_rad > 0.0  # (the case rolls the stance foot: the memo's searches are real)
    assert sizes[1] - sizes[0] < sizes[0]  # the second IK found some of its stance solutions kept


def test_a_memo_for_other_settings_is_ignored(rig, standing):
    stance, R, c, tgt = _rolling_case(rig, standing)
    memo = StanceMemo(stance, ("LeftFoot", 0.0, 0.8))  # (another least knee flexion)
    ik = LowerBodyIK(rig, "LeftFoot", "RightFoot", delta_m=1e-5, knee_min_rad=math.radians(5), stance_memo=memo)
    ik.solve(standing, com_target_m=c, pelvis_R=R, stance=stance, oMswing_target=tgt, planted=True)
    assert memo.solutions == {}


def test_step_qps_are_shared_one_runner_at_a_time(rig):
    """A runner gets a QP no live runner holds; once it is freed the next runner gets
    that same QP back (reset); other parameters get a QP of their own."""
    from dataclasses import replace

    from animtool.balance.params import BalanceParams
    from animtool.stepping.params import StepParams
    from animtool.stepping.runner import StepQPPool
    from animtool.stepping.upper_body import step_balance_params

    class Owner:
        pass

    pool = StepQPPool()
    step = StepParams()
    bp = step_balance_params(BalanceParams(), step)
    kw = {"n_feet": 1, "swinging": True, "rolling": False, "solver": "daqp", "n_sole_points": 4}
    a, b = Owner(), Owner()
    qa = pool.take(a, rig, bp, step, **kw)
    qb = pool.take(b, rig, bp, step, **kw)
    assert qa is not qb
    del a
    gc.collect()
    c = Owner()
    assert pool.take(c, rig, bp, step, **kw) is qa
    other = replace(step, w_swing=step.w_swing * 2.0)
    assert pool.take(Owner(), rig, bp, other, **kw) is not qa

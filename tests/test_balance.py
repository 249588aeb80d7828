"""The planted QP's pieces, each checked against an independent computation."""

import math

import numpy as np
import pinocchio as pin
import pytest

from animtool.balance.frame import FrameComputer, convex_hull_ccw, polygon_edges, signed_distance_inside
from animtool.balance.params import BalanceParams
from animtool.balance.pieces import Context, joint_accel_bounds
from animtool.balance.qp import BalanceQP, zmp_from_wrench
from animtool.push import PushSpec


def _state(rig, q0, rng, scale=0.3):
    v = np.zeros(rig.nv)
    v[6:] = rng.normal(0, scale, rig.nv - 6)
    v[0:6] = rng.normal(0, 0.05, 6)
    a = rng.normal(0, 2.0, rig.nv)
    return q0.copy(), v, a


def test_com_acceleration_matches_finite_differences(rig, standing, rng):
    """cdd = (Ag a + dAg v)/m, as the QP uses, against second differences of the CoM."""
    q, v, a = _state(rig, standing, rng)
    fc = FrameComputer(rig)
    fq = fc.compute(0.0, q, v, fc.foot_refs(q), None, np.zeros(3))
    cdd_qp = (fq.Ag[:3] @ a + fq.hdot_drift[:3]) / fq.mass_kg
    data = rig.model.createData()
    h = 1e-4

    def com_at(t):
        dq = v * t + 0.5 * a * t * t
        return pin.centerOfMass(rig.model, data, pin.integrate(rig.model, q, dq))

    # q(t) = q (+) (v t + a t^2/2) is a curve with q' = v, q'' = a only along the tangent
    # for vector-space joints; for the free-flyer compare with pin's own acceleration too
    cdd_fd = (com_at(h) - 2 * com_at(0) + com_at(-h)) / h**2
    pin.centerOfMass(rig.model, data, q, v, a)
    assert np.allclose(cdd_qp, data.acom[0], atol=1e-9)
    assert np.allclose(cdd_qp, cdd_fd, atol=5e-3 * (1 + np.abs(cdd_qp).max()))
    assert np.allclose(fq.vcom_mps, (com_at(h) - com_at(-h)) / (2 * h), atol=1e-6)


def test_zmp_from_qp_wrench_matches_inverse_dynamics(rig, standing, rng):
    """The ground wrench the QP's symbols give, against Pinocchio's RNEA with the push."""
    q, v, a = _state(rig, standing, rng)
    fc = FrameComputer(rig)
    push = PushSpec(force_vector_N=(300.0, -40.0, 10.0), start_s=0.0, duration_s=0.1, body="Spine",
                    point_m=(-0.1, 0.02, 0.05))
    F_push = np.array(push.force_vector_N)
    fq = fc.compute(0.0, q, v, fc.foot_refs(q), push, F_push)
    qp = BalanceQP(rig, BalanceParams())
    ctx = Context(q_ref=q, com_ref_m=fq.com_m, dt_s=1 / 240, params=BalanceParams())
    p, *_ = qp.pack(fq, ctx)
    F, M, _ = (np.array(x).ravel() for x in qp._aux(a, p))
    zmp_qp = zmp_from_wrench(fq.com_m, F, M)
    # independent: RNEA with the push as an external force on its body's joint
    model, data = rig.model, rig.model.createData()
    pin.forwardKinematics(model, data, q)
    seg = rig.segment("Spine")
    oMi = data.oMi[seg.joint_id]
    r_world = oMi.act(np.array(push.point_m))
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    f_world = pin.Force(F_push, np.cross(r_world, F_push))  # about the world origin
    fext[seg.joint_id] = oMi.actInv(f_world)
    tau = pin.rnea(model, data, q, v, a, fext)
    # the root's generalized force is the wrench the floor must supply (root frame)
    oMroot = data.oMi[1]
    w_ground = oMroot.act(pin.Force(tau[0:3], tau[3:6]))  # world axes, about the origin
    Fg, Mg0 = w_ground.linear, w_ground.angular
    zmp_id = np.array([-Mg0[1] / Fg[2], Mg0[0] / Fg[2], 0.0])  # moment about p horizontal = 0 on z = 0
    assert np.allclose(F, Fg, atol=1e-6)
    assert np.allclose(zmp_qp, zmp_id, atol=1e-9)


def test_end_of_step_rows_predict_the_wrench_where_the_step_ends(rig, standing, rng):
    """WrenchAtStepEnd's linear model B x + b of the momentum rate at the END of a
    simulation step (q' = q (+) (v + x dt/2) dt, v' = v + x dt), against RNEA at that
    state, for accelerations x well away from the linearisation point."""
    from animtool.balance.pieces import WrenchAtStepEnd

    q, v, _ = _state(rig, standing, rng, scale=5.0)  # a fast motion (joints at ~5 rad/s)
    dt = 1 / 240
    fc = FrameComputer(rig)
    fq = fc.compute(0.0, q, v, fc.foot_refs(q), None, np.zeros(3))
    x_lin = rng.normal(0, 50.0, rig.nv)
    x_lin[:6] = rng.normal(0, 3.0, 6)  # the root: m/s^2, rad/s^2
    params = BalanceParams()
    ctx = Context(q_ref=q, com_ref_m=fq.com_m, dt_s=dt, params=params, qdd_prev=x_lin)
    piece = WrenchAtStepEnd(rig, params.friction)
    B, b, c1 = piece.end_state(fq, ctx)
    model, data = rig.model, rig.model.createData()
    g = fq.mass_kg * np.array([0.0, 0.0, -9.81])
    err_end, err_start = [], []
    for _ in range(10):
        x = x_lin + rng.normal(0, 20.0, rig.nv)  # the next step's change of the joints
        x[:6] = x_lin[:6] + rng.normal(0, 1.0, 6)
        q1 = pin.integrate(model, q, (v + 0.5 * x * dt) * dt)
        v1 = v + x * dt
        tau = pin.rnea(model, data, q1, v1, x)
        pin.forwardKinematics(model, data, q1)
        w = data.oMi[1].act(pin.Force(tau[0:3], tau[3:6]))  # ground wrench at the step's end, world origin
        c_true = pin.centerOfMass(model, data, q1)
        h_true = np.concatenate([w.linear + g, w.angular - np.cross(c_true, w.linear)])  # about the CoM
        h_end = B @ x + b  # the rows' model: momentum rate about c'
        h_start = fq.Ag @ x + fq.hdot_drift  # what the start-of-step rows see
        err_end.append(np.abs(h_end - h_true).max())
        err_start.append(np.abs(h_start - h_true).max())
    # left: pin 4.1's dhdot/dv, off for composite joints (the dt-scaled term; measured
    # here: 1-2 N with the exact Jacobian, up to 13 N with pin's), and second order in
    # the acceleration change; the start-of-step wrench misses the step's drift by far more
    assert max(err_end) < 15.0, (err_end, err_start)
    assert np.mean(err_end) < 0.4 * np.mean(err_start), (err_end, err_start)
    assert np.allclose(c1, pin.centerOfMass(model, data, pin.integrate(model, q, (v + 0.5 * x_lin * dt) * dt)))


def test_friction_pyramid_is_inside_the_cone():
    """The friction rows allow no horizontal force above mu F_z in any direction, and at
    least cos(pi / sides) of it in every direction."""
    import casadi as ca

    from animtool.balance.pieces import FRICTION_SIDES, friction_rows

    mu = 0.8
    F = ca.SX.sym("F", 3)
    f = ca.Function("f", [F], [friction_rows(ca, F, mu)])
    for a in np.linspace(0.0, 2 * np.pi, 97):
        d = np.array([math.cos(a), math.sin(a)])
        # the largest |F_h| the rows allow along d, for F_z = 1 (bisection on feasibility)
        lo, hi = 0.0, 2.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            ok = np.all(np.array(f(np.array([mid * d[0], mid * d[1], 1.0]))).ravel() <= 1e-12)
            lo, hi = (mid, hi) if ok else (lo, mid)
        assert mu * math.cos(math.pi / FRICTION_SIDES) - 1e-9 <= lo <= mu + 1e-9, (a, lo)


def test_polygon_edges_and_distance():
    sq = convex_hull_ccw(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]))
    E = polygon_edges(sq)
    assert len(E) == 4
    assert signed_distance_inside(E, np.array([0.5, 0.5])) == pytest.approx(0.5)
    assert signed_distance_inside(E, np.array([0.9, 0.5])) == pytest.approx(0.1)
    assert signed_distance_inside(E, np.array([1.2, 0.5])) == pytest.approx(-0.2)


def test_joint_bounds_keep_joints_in_range():
    """Driving a joint at its largest allowed acceleration never leaves the range."""
    dt = 1 / 240
    lo, hi = np.array([-1.0]), np.array([1.0])
    q, v = np.array([0.0]), np.array([3.0])
    for _ in range(400):
        lb, ub = joint_accel_bounds(q, v, lo, hi, 60.0, dt)
        a = ub
        q = q + v * dt + 0.5 * a * dt**2
        v = v + a * dt
        assert q[0] <= hi[0] + 1e-9
    # and from rest inside the range, the fastest approach allowed stops at the limit
    q, v = np.array([0.0]), np.array([0.0])
    for _ in range(400):
        lb, ub = joint_accel_bounds(q, v, lo, hi, 60.0, dt)
        room = hi[0] - q[0]
        q = q + v * dt + 0.5 * ub * dt**2
        v = v + ub * dt
        assert q[0] <= hi[0] + 1e-9
        assert v[0] <= math.sqrt(2 * 60.0 * room) + 1e-9  # never faster than it can still stop
    assert hi[0] - q[0] < 1e-3 and abs(v[0]) <= 60.0 * dt  # it arrives (chatter below one step of braking)


def test_a_joint_pressed_against_its_limit_rests_there():
    """A QP that keeps asking a joint for 50 rad/s^2 towards its limit gets the bound. On
    the braking law alone (``sqrt(2 brake room)``, infinite slope at the limit) the joint
    bounces on the limit: its acceleration changes sign at most steps, up to 87 rad/s^2.
    With ``joint_limit_approach_s`` (the speed towards the limit also at most room / tau)
    it comes to rest on the limit and its acceleration goes to zero."""
    dt = 1 / 240

    def press(tau):
        lo, hi = np.array([-1.0]), np.array([1.0])
        q, v, acc = np.array([0.9]), np.array([0.0]), []
        for _ in range(480):
            _, ub = joint_accel_bounds(q, v, lo, hi, 60.0, dt, approach_s=tau)
            a = np.minimum(50.0, ub)
            acc.append(float(a[0]))
            q, v = q + v * dt + 0.5 * a * dt**2, v + a * dt
            assert q[0] <= hi[0] + 1e-9
        last = np.array(acc[240:])
        return int(np.sum(np.diff(np.sign(last)) != 0)), float(np.abs(last).max()), float(hi[0] - q[0])

    flips, peak, _ = press(0.0)
    assert flips > 100 and peak > 50.0
    assert BalanceParams().joint_limit_approach_s == 0.02  # on by default
    flips, peak, room = press(BalanceParams().joint_limit_approach_s)
    assert flips == 0 and peak < 1e-6 and room < 1e-6


def _one_solve(rig, q, v, F=np.zeros(3), solver="qpoases", params=None, t=0.0):
    params = params or BalanceParams()
    fc = FrameComputer(rig)
    push = PushSpec(force_vector_N=tuple(F) if np.any(F) else (1.0, 0, 0), start_s=0, duration_s=1, body="Hips",
                    point_m=(-0.11, 0, 0.07))
    feet = fc.foot_refs(q)
    fq = fc.compute(t, q, v, feet, push, F)
    qp = BalanceQP(rig, params, solver=solver)
    ctx = Context(q_ref=q, com_ref_m=fq.com_m, dt_s=1 / 240, params=params)
    return qp, fq, ctx, qp.solve(fq, ctx)


def test_no_push_no_motion(rig, standing):
    """Standing still, unpushed, at the reference: the QP asks for no acceleration."""
    _, _, _, res = _one_solve(rig, standing, np.zeros(rig.nv), params=BalanceParams(w2_vertical=0.0))
    assert res.success
    assert np.abs(res.qdd).max() < 1e-7
    # the paper's w2 reward alone lifts the CoM only until the height law balances it
    _, _, _, res = _one_solve(rig, standing, np.zeros(rig.nv))
    assert res.success and abs(res.com_acc_mps2[2]) < 0.01
    assert res.zmp_m[0] == pytest.approx(0.045, abs=1e-4)  # under the CoM


def test_feet_rows_hold_in_the_solution(rig, standing, rng):
    """After a pushed solve the soles' accelerations are what the feet piece demands."""
    v = np.zeros(rig.nv)
    qp, fq, ctx, res = _one_solve(rig, standing, v, F=np.array([300.0, 0, 0]))
    assert res.success
    data = rig.model.createData()
    pin.forwardKinematics(rig.model, data, standing, v, res.qdd)
    pin.updateFramePlacements(rig.model, data)
    for foot in rig.feet:
        acc = pin.getFrameClassicalAcceleration(rig.model, data, rig.sole_frame(foot),
                                                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        assert np.abs(acc.linear).max() < 1e-6 and np.abs(acc.angular).max() < 1e-6


def test_zmp_constraint_binds_on_a_big_push(rig, standing):
    """A large push drives the ZMP to the (shrunk) front of the support, not beyond."""
    _, fq, ctx, res = _one_solve(rig, standing, np.zeros(rig.nv), F=np.array([300.0, 0, 0]))
    assert res.success
    assert res.zmp_margin_m >= ctx.params.zmp_margin_m - 1e-6


def _planted_until_infeasible(rig, q0, push, t_end=1.5, dt=1 / 240, params=None):
    """Mode 1 alone (no stepping), as the generator runs it."""
    params = params or BalanceParams()
    fc = FrameComputer(rig)
    feet = fc.foot_refs(q0)
    qp = BalanceQP(rig, params)
    ctx = Context(q_ref=q0.copy(), com_ref_m=pin.centerOfMass(rig.model, rig.model.createData(), q0), dt_s=dt,
                  params=params)
    q, v = q0.copy(), np.zeros(rig.nv)
    for k in range(int(round(t_end / dt))):
        t = k * dt
        res = qp.solve(fc.compute(t, q, v, feet, push, push.force_at(t)), ctx)
        if not res.success:
            return qp, t, res
        q = pin.integrate(rig.model, q, (v + 0.5 * res.qdd * dt) * dt)
        v = v + res.qdd * dt
    return qp, None, res


def test_infeasible_is_detected_named_and_reset(rig, standing):
    """120 Ns from behind (the paper's fig. 15) has no planted solution: the QP says when
    and which constraint, and a reset solver solves again."""
    push = PushSpec(force_vector_N=(300.0, 0, 0), start_s=0.2, duration_s=0.4, body="Hips",
                    point_m=(-0.11, 0, 0.07))
    qp, t_fail, res = _planted_until_infeasible(rig, standing, push)
    assert t_fail is not None and 0.2 < t_fail < 1.5
    assert res.violated in {"zmp_in_support", "com_height_bound", "joint_limits", "friction", "vertical_force",
                            "symmetry", "feet_fixed", "com_over_support",
                            "capture_point_in_support"}
    qp.reset()
    fc = FrameComputer(rig)
    feet = fc.foot_refs(standing)
    ctx = Context(q_ref=standing, com_ref_m=pin.centerOfMass(rig.model, rig.model.createData(), standing),
                  dt_s=1 / 240, params=BalanceParams())
    assert qp.solve(fc.compute(0.0, standing, np.zeros(rig.nv), feet, push, np.zeros(3)), ctx).success


@pytest.mark.slow
def test_planted_limit_from_behind_between_the_human_figures(rig, standing):
    """The planted mode's limit from behind lies between the humans' 38.4 Ns held and
    43.5 Ns stepped (0.1 s pushes at the lower back)."""
    def push(J):
        return PushSpec(force_vector_N=(J / 0.1, 0, 0), start_s=0.2, duration_s=0.1, body="Hips",
                        point_m=(-0.1105, 0, 0.0732))
    _, t_fail, _ = _planted_until_infeasible(rig, standing, push(38.4), t_end=3.0)
    assert t_fail is None
    _, t_fail, _ = _planted_until_infeasible(rig, standing, push(43.5), t_end=3.0)
    assert t_fail is not None


@pytest.mark.parametrize("solver", ["qpoases", "osqp", "ipopt"])
def test_each_solver_solves_the_same_step(rig, standing, solver):
    _, _, _, ref = _one_solve(rig, standing, np.zeros(rig.nv), F=np.array([200.0, 0, 0]))
    _, _, _, res = _one_solve(rig, standing, np.zeros(rig.nv), F=np.array([200.0, 0, 0]), solver=solver)
    assert res.success, res.solver_status
    tol = {"qpoases": 1e-8, "ipopt": 1e-4, "osqp": 1e-2}[solver]
    assert np.abs(res.qdd - ref.qdd).max() < tol * (1 + np.abs(ref.qdd).max())


def test_trunk_upright_pulls_a_bent_trunk_back_up(rig, standing, rng):
    """TrunkUpright's rows, against finite differences: its Jacobian is the pelvis and
    trunk's world angular-acceleration map (pitch, roll), and its target turns a pelvis
    bent 20 deg forward back (kp e - kd omega, e about -20 deg about the pitch axis)."""
    from types import SimpleNamespace

    from animtool.balance.pieces import TrunkUpright

    params = BalanceParams(w_trunk_upright=1.0)
    piece = TrunkUpright(rig, params)
    q = standing.copy()
    pitch = math.radians(20.0)
    q[3:7] = pin.Quaternion(pin.utils.rotate("y", pitch)).coeffs()  # pelvis pitched forward (+y)
    fill = piece.fill(SimpleNamespace(q=q, v=np.zeros(rig.nv)), SimpleNamespace(params=params))
    t = fill.params["trunk_target"]
    assert t[1] == pytest.approx(-params.trunk_upright_kp_per_s2 * pitch, rel=1e-6)  # back up
    assert abs(t[0]) < 1e-9
    # J x is the world angular acceleration of the pelvis (v = 0: no drift)
    x = rng.normal(size=rig.nv)
    d = rig.model.createData()
    pin.forwardKinematics(rig.model, d, q, np.zeros(rig.nv), x)
    pin.updateFramePlacements(rig.model, d)
    fid = rig.frame_id(rig.root.name)
    a = pin.getFrameClassicalAcceleration(rig.model, d, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).angular
    assert fill.params["trunk_J"][0:2] @ x == pytest.approx(a[0:2], abs=1e-9)


def test_trunk_yaw_damping_row_brakes_a_turning_pelvis(rig, standing, rng):
    """``trunk_yaw_kd_per_s``: a third row brakes the pelvis's turn about the vertical
    (target -kd omega_z, no stiffness: a turned pelvis at rest is left where it is), its
    Jacobian the pelvis's world yaw acceleration map; off (0) the piece has two rows per
    segment as before."""
    from types import SimpleNamespace

    from animtool.balance.pieces import TrunkUpright

    off = TrunkUpright(rig, BalanceParams(w_trunk_upright=1.0))
    params = BalanceParams(w_trunk_upright=1.0, trunk_yaw_kd_per_s=20.0)
    piece = TrunkUpright(rig, params)
    q = standing.copy()
    q[3:7] = pin.Quaternion(pin.utils.rotate("z", math.radians(30.0))).coeffs()  # turned, at rest
    ns = SimpleNamespace(params=params)
    n_off = len(off.fill(SimpleNamespace(q=q, v=np.zeros(rig.nv)), ns).params["trunk_target"])
    rest = piece.fill(SimpleNamespace(q=q, v=np.zeros(rig.nv)), ns).params
    assert len(rest["trunk_target"]) == n_off + 1
    assert abs(rest["trunk_target"][-1]) < 1e-9  # no pull back to any heading
    v = np.zeros(rig.nv)
    v[5] = 1.5  # the free flyer's angular velocity (local = world z here: the pelvis is level)
    turning = piece.fill(SimpleNamespace(q=q, v=v), ns).params
    d = rig.model.createData()
    pin.forwardKinematics(rig.model, d, q, v, np.zeros(rig.nv))
    pin.updateFramePlacements(rig.model, d)
    fid = rig.frame_id(rig.root.name)
    LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    wz = pin.getFrameVelocity(rig.model, d, fid, LWA).angular[2]
    drift = pin.getFrameClassicalAcceleration(rig.model, d, fid, LWA).angular[2]
    assert wz == pytest.approx(1.5, rel=1e-6)
    assert turning["trunk_target"][-1] == pytest.approx(-20.0 * wz - drift, rel=1e-9)
    x = rng.normal(size=rig.nv)
    pin.forwardKinematics(rig.model, d, q, np.zeros(rig.nv), x)
    pin.updateFramePlacements(rig.model, d)
    a = pin.getFrameClassicalAcceleration(rig.model, d, fid, LWA).angular
    assert turning["trunk_J"][-1] @ x == pytest.approx(a[2], abs=1e-9)


def test_the_pelvis_turning_speed_is_bounded_about_each_of_its_axes(rig, standing):
    """``root_angular_speed_rad_s``: the free flyer's angular velocity after the step
    (its own axes, ``v[3:6] + a dt``) stays within the bound: a turn below it may
    accelerate only up to it, one above it (a takeover from a fast walk) must brake back;
    its linear velocity and the joints are not bounded by it."""
    from types import SimpleNamespace

    dt = 1.0 / 240.0
    v = np.zeros(rig.nv)
    v[3:6] = [2.9, -3.5, 0.0]
    fq = SimpleNamespace(q=standing.copy(), v=v)
    params = BalanceParams(root_angular_speed_rad_s=3.0)
    lb, ub = BalanceQP(rig, params).variable_bounds(fq, SimpleNamespace(params=params, dt_s=dt))
    assert ub[3] == pytest.approx((3.0 - 2.9) / dt) and lb[3] == pytest.approx((-3.0 - 2.9) / dt)
    assert lb[4] == pytest.approx((-3.0 + 3.5) / dt) and ub[4] == pytest.approx((3.0 + 3.5) / dt)  # brakes back
    assert ub[5] == pytest.approx(3.0 / dt) and lb[5] == pytest.approx(-3.0 / dt)
    assert np.all(np.isinf(lb[0:3])) and np.all(np.isinf(ub[0:3]))
    free = BalanceParams(root_angular_speed_rad_s=math.inf)
    lb_f, ub_f = BalanceQP(rig, free).variable_bounds(fq, SimpleNamespace(params=free, dt_s=dt))
    assert np.all(np.isinf(ub_f[0:6]))
    assert np.allclose(lb_f[6:], lb[6:]) and np.allclose(ub_f[6:], ub[6:])

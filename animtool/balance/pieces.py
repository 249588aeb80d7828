"""The planted-feet QP, one small piece per constraint or objective term.

Problem (per step, decision ``x = qdd`` [nv], everything else a parameter):

    min   sum of the pieces' costs
    s.t.  lbg <= g(x) <= ubg  (the pieces' constraint rows),  lbx <= x <= ubx

Shared symbols (built by :class:`Symbols` from the centroidal parameters):
``cdd`` the CoM acceleration [m/s^2], ``F`` the ground force [N] and ``M`` the ground
moment about the CoM [N m]:

    m cdd = Ag[:3] x + hd[:3],   F = m cdd - m g - F_push,
    M = Ag[3:] x + hd[3:] - M_push   (M_push: the push's moment about the CoM).

A piece declares its parameters in :meth:`Piece.build` (returning a :class:`Cost` or a
:class:`Rows`) and fills their values and the rows' bounds per step in
:meth:`Piece.fill`. :class:`animtool.balance.qp.BalanceQP` sums them once, symbolically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .frame import FrameQuantities
from .params import BalanceParams

MAX_EDGES = 16
"""Support polygon rows in the QP (unused rows are padded with a harmless F_z >= 0)."""


def constant(values) -> np.ndarray:
    """A read-only float array: bounds that never change, shared by every step's fill."""
    a = np.array(values, dtype=float)
    a.flags.writeable = False
    return a


@dataclass
class Cost:
    """A cost expression (CasADi SX scalar)."""

    expr: object


@dataclass
class Rows:
    """Constraint rows ``lb <= expr <= ub`` (bounds filled per step); ``tol`` is the
    residual accepted by the independent check, in the rows' own unit."""

    expr: object
    n: int
    tol: float = 1e-6


@dataclass
class Fill:
    """What a piece fills at one step: parameter values and, for Rows, bounds."""

    params: dict[str, np.ndarray] = field(default_factory=dict)
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None


class Symbols:
    """The decision vector, the parameter registry and the shared centroidal symbols."""

    def __init__(self, rig, ca):
        self.ca = ca
        self.rig = rig
        self.nv = rig.nv
        self.mass = rig.total_mass()
        self.x = ca.SX.sym("qdd", self.nv)
        self.params: list[tuple[str, tuple[int, int], object]] = []
        self._by_name: dict[str, object] = {}
        Ag = self.param("Ag", (6, self.nv))
        hd = self.param("hdot_drift", 6)
        Fp = self.param("push_force", 3)
        Mp = self.param("push_moment", 3)
        self.com = self.param("com", 3)
        g = np.array([0.0, 0.0, -9.81])
        hdot = ca.mtimes(Ag, self.x) + hd
        self.g = g
        self.Fp, self.Mp = Fp, Mp
        self.hdot = hdot
        """The centroidal momentum rate [N, N m about the CoM] (linear, angular)."""
        self.cdd = hdot[0:3] / self.mass
        self.F = hdot[0:3] - self.mass * g - Fp
        self.M = hdot[3:6] - Mp

    def param(self, name: str, shape) -> object:
        """Declare a parameter block (vector n or matrix (r, c)); returns its symbol."""
        if name in self._by_name:
            return self._by_name[name]
        shape = (shape, 1) if isinstance(shape, int) else tuple(shape)
        sym = self.ca.SX.sym(name, *shape)
        self.params.append((name, shape, sym))
        self._by_name[name] = sym
        return sym

    def joint_slice(self, name: str) -> slice:
        s = self.rig.segment(name)
        return slice(s.idx_v, s.idx_v + s.nq)


def centroidal_fill(fq: FrameQuantities) -> dict[str, np.ndarray]:
    """The shared parameters' values."""
    return {"Ag": fq.Ag, "hdot_drift": fq.hdot_drift, "push_force": fq.push_force_N,
            "push_moment": fq.push_moment_com_Nm, "com": fq.com_m}


class Piece:
    """Base: a named term of the QP."""

    name = "piece"

    def build(self, S: Symbols) -> Cost | Rows:  # pragma: no cover - interface
        raise NotImplementedError

    def fill(self, fq: FrameQuantities, ctx: "Context") -> Fill:
        return Fill()


@dataclass
class Context:
    """Per-clip references the pieces need (fixed over the clip)."""

    q_ref: np.ndarray
    """Posture-return target (the start pose)."""
    com_ref_m: np.ndarray
    """s_ref of eq. 1 (x, y) and the CoM height reference (z) [m]."""
    dt_s: float
    params: BalanceParams
    capture_check: bool = True
    """Whether the capture-point viability check applies now (``params`` switch it on for
    the clip; the generator holds it off until the step's reaction time has passed)."""
    qdd_prev: np.ndarray | None = None
    """(nv,) the previous simulation step's accelerations (None at the first step)."""


# ------------------------------------------------------------------------- constraints


class FeetFixed(Piece):
    """Planted feet: sole-frame acceleration = - drift - kp err - kd vel (Baumgarte),
    6 rows per foot, equality."""

    name = "feet_fixed"

    def __init__(self, n_feet: int):
        self.n = 6 * n_feet

    def build(self, S):
        J = S.param("foot_J", (self.n, S.nv))
        return Rows(S.ca.mtimes(J, S.x), self.n, tol=1e-6)

    def fill(self, fq, ctx):
        p = ctx.params
        rhs = -fq.foot_drift - p.foot_kp_per_s2 * fq.foot_err - foot_damping(p, len(fq.foot_vel)) * fq.foot_vel
        return Fill({"foot_J": fq.foot_J}, lb=rhs, ub=rhs)


def foot_damping(params, n_rows: int) -> np.ndarray:
    """(n_rows,) the Baumgarte damping of the feet's rows [1/s] (6 per foot: linear x, y,
    z, angular x, y, z, world axes): ``foot_kd_per_s``, the vertical rows
    ``foot_kd_vertical_per_s`` when set."""
    kd = np.full(n_rows, float(params.foot_kd_per_s))
    if params.foot_kd_vertical_per_s is not None:
        kd[2::6] = float(params.foot_kd_vertical_per_s)
    return kd


class ZmpInSupport(Piece):
    """Eqs. 4-8 with the push: the ZMP p (on z = 0) inside the support polygon, each
    edge multiplied through by the vertical ground force F_z > 0:

        a (c_x F_z - M_y - c_z F_x) + b (c_y F_z + M_x - c_z F_y) + (c - margin) F_z >= 0
    [N m]."""

    name = "zmp_in_support"

    def build(self, S):
        return Rows(zmp_rows(S.param("edges", (MAX_EDGES, 3)), S.com, S.F, S.M), MAX_EDGES, tol=1e-4)

    def fill(self, fq, ctx):
        return Fill({"edges": support_edges(fq, ctx)}, lb=_ZERO_EDGES, ub=_INF_EDGES)


_ZERO_EDGES = constant(np.zeros(MAX_EDGES))
_INF_EDGES = constant(np.full(MAX_EDGES, np.inf))


def zmp_rows(E, c, F, M):
    """The support rows of :class:`ZmpInSupport` for CoM ``c``, ground force ``F`` and
    moment ``M`` about the CoM (CasADi expressions), edges ``E`` (MAX_EDGES, 3)."""
    px_Fz = c[0] * F[2] - M[1] - c[2] * F[0]
    py_Fz = c[1] * F[2] + M[0] - c[2] * F[1]
    return E[:, 0] * px_Fz + E[:, 1] * py_Fz + E[:, 2] * F[2]


def support_edges(fq: FrameQuantities, ctx: "Context") -> np.ndarray:
    """(MAX_EDGES, 3) the support polygon's edges shrunk by ``zmp_margin_m``; unused rows
    padded with F_z >= 0."""
    E = np.zeros((MAX_EDGES, 3))
    E[:, 2] = 1.0
    n = min(len(fq.edges), MAX_EDGES)
    E[:n] = fq.edges[:n]
    E[:n, 2] -= ctx.params.zmp_margin_m
    return E


FRICTION_SIDES = 16
"""Sides of the friction pyramid: the cone ``|F_h| <= mu F_z`` by the regular polygon
inscribed in its circle (``F_h . n_k <= mu cos(pi / 8) F_z``), so the pyramid never
allows more than ``mu`` and keeps 92 % of it in the worst direction. (The earlier
four-sided ``|F_x|, |F_y| <= mu F_z`` circumscribes the cone: it let a diagonal force
reach ``mu sqrt 2``; the walking push's stance foot needed 0.95 at mu 0.8 in ``animtool
check``, which measures ``|F_h| / F_z``.)"""


def friction_rows(ca, F, mu: float):
    """The friction pyramid (:data:`FRICTION_SIDES` rows ``<= 0``) [N]."""
    k = np.arange(FRICTION_SIDES) * (2.0 * np.pi / FRICTION_SIDES)
    m = mu * np.cos(np.pi / FRICTION_SIDES)
    return ca.vertcat(*[float(np.cos(a)) * F[0] + float(np.sin(a)) * F[1] - m * F[2] for a in k])


def vertical_force_bounds(fq: FrameQuantities, ctx: "Context") -> tuple[float, float]:
    """(least, most) vertical ground force [N] (``min_`` / ``max_vertical_force_bw``)."""
    w = fq.mass_kg * 9.81
    return ctx.params.min_vertical_force_bw * w, ctx.params.max_vertical_force_bw * w


class WrenchAtStepEnd(Piece):
    """EXTENSION (``contact_at_step_end``): the ZMP in the support, the vertical force in
    its bounds and friction, also at the END of the simulation step.

    The integrator holds ``x`` over the step, so the ground wrench at the end is
    ``hdot(q', v', x)`` with ``q' = q (+) (v + x dt/2) dt``, ``v' = v + x dt``. Linearised
    about ``x_lin`` (the previous step's accelerations; 0 at the first), with Pinocchio's
    centroidal derivatives at the end state ``(q', v', x_lin)``:

        hdot_end(x) = B x + b,   B = dhdot/da + dt dhdot/dv + dt^2/2 dhdot/dq,
                                 b = hdot(q', v', x_lin) - B x_lin

    (``dhdot/da`` is ``Ag`` at ``q'``; pin 4.1's ``dhdot/dv`` is a few per cent off for
    composite joints, which only touches the small dt-scaled term). The CoM ``c'`` is the
    end state's. The push keeps its force and its moment about the CoM over the step (the
    push point and the CoM move together within 4 ms). The rows are those of
    :class:`ZmpInSupport`, :class:`VerticalForce` and :class:`Friction` with these
    quantities: ``MAX_EDGES + 1 + FRICTION_SIDES`` rows [N m, N]."""

    name = "wrench_at_step_end"

    def __init__(self, rig, mu: float):
        import pinocchio as pin

        self.pin = pin
        self.model = rig.model
        self.data = rig.model.createData()
        self.mu = mu
        self._lb = np.concatenate([np.zeros(MAX_EDGES), [0.0], np.full(FRICTION_SIDES, -np.inf)])
        self._ub = np.concatenate([np.full(MAX_EDGES, np.inf), [0.0], np.zeros(FRICTION_SIDES)])

    def build(self, S):
        ca = S.ca
        hd = ca.mtimes(S.param("end_B", (6, S.nv)), S.x) + S.param("end_b", 6)
        F = hd[0:3] - S.mass * S.g - S.Fp
        M = hd[3:6] - S.Mp
        zmp = zmp_rows(S.param("edges", (MAX_EDGES, 3)), S.param("end_com", 3), F, M)
        return Rows(ca.vertcat(zmp, F[2], friction_rows(ca, F, self.mu)), MAX_EDGES + 1 + FRICTION_SIDES,
                    tol=1e-4)

    def end_state(self, fq: FrameQuantities, ctx: "Context") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(B [6, nv], b [6], c' [3]) for this step."""
        pin = self.pin
        model, data = self.model, self.data
        dt = ctx.dt_s
        nv = len(fq.v)
        a = np.zeros(nv) if ctx.qdd_prev is None else np.asarray(ctx.qdd_prev, dtype=float)
        q1 = pin.integrate(model, fq.q, (fq.v + 0.5 * a * dt) * dt)
        v1 = fq.v + a * dt
        _, dhdq, dhdv, dhda = pin.computeCentroidalDynamicsDerivatives(model, data, q1, v1, a)
        B = np.array(dhda) + dt * np.array(dhdv) + 0.5 * dt * dt * np.array(dhdq)
        h1 = np.concatenate([data.dhg.linear, data.dhg.angular])
        c1 = np.array(data.com[0])
        return B, h1 - B @ a, c1

    def fill(self, fq, ctx):
        B, b, c1 = self.end_state(fq, ctx)
        f_lo, f_hi = vertical_force_bounds(fq, ctx)
        lb, ub = self._lb.copy(), self._ub.copy()
        lb[MAX_EDGES], ub[MAX_EDGES] = f_lo, f_hi
        return Fill({"end_B": B, "end_b": b, "end_com": c1, "edges": support_edges(fq, ctx)}, lb=lb, ub=ub)


class VerticalForce(Piece):
    """Eq. 3 (no flight) and the EXTENSION's upper bound: F_z in [min, max] body weights."""

    name = "vertical_force"

    def build(self, S):
        return Rows(S.F[2], 1, tol=1e-4)

    def fill(self, fq, ctx):
        f_lo, f_hi = vertical_force_bounds(fq, ctx)
        return Fill(lb=np.array([f_lo]), ub=np.array([f_hi]))


_FRICTION_LB = constant(np.full(FRICTION_SIDES, -np.inf))
_FRICTION_UB = constant(np.zeros(FRICTION_SIDES))


class Friction(Piece):
    """EXTENSION: |F_h| <= mu F_z (the inscribed pyramid of :data:`FRICTION_SIDES` rows) [N]."""

    name = "friction"

    def __init__(self, mu: float):
        self.mu = mu

    def build(self, S):
        return Rows(friction_rows(S.ca, S.F, self.mu), FRICTION_SIDES, tol=1e-4)

    def fill(self, fq, ctx):
        return Fill(lb=_FRICTION_LB, ub=_FRICTION_UB)


class ComLawExact(Piece):
    """Eq. 1 as an equality: horizontal cdd = F_push/m + k_s (c - s_ref) - d c_dot."""

    name = "com_law"

    def build(self, S):
        return Rows(S.cdd[0:2], 2, tol=1e-6)

    def fill(self, fq, ctx):
        t = com_law_target(fq, ctx)
        return Fill(lb=t, ub=t)


class ComHeightBound(Piece):
    """EXTENSION: the CoM may drop at most ``max_com_drop_m``; it must move no faster
    downwards than it can still stop with ``com_brake_mps2`` before the bound."""

    name = "com_height_bound"

    def build(self, S):
        return Rows(S.cdd[2], 1, tol=1e-6)

    def fill(self, fq, ctx):
        p = ctx.params
        z_min = ctx.com_ref_m[2] - p.max_com_drop_m
        lo = brake_lower(fq.com_m[2], fq.vcom_mps[2], z_min, p.com_brake_mps2, ctx.dt_s)
        return Fill(lb=np.array([lo]), ub=np.array([np.inf]))


class Symmetry(Piece):
    """Eq. 9 for knee flexion and ankle pitch: s (theta_dd_R - theta_dd_L) >= 0 with
    s = sign(theta_L - theta_R) (EXTENSION: of the difference predicted
    ``symmetry_lookahead_s`` ahead); s = 0 (no row) when the two agree within 0.01 deg."""

    name = "symmetry"

    def __init__(self, rig):
        self.pairs = []
        for left, right in (("LeftLeg", "RightLeg"), ("LeftFoot", "RightFoot")):
            try:
                L, R = rig.segment(left), rig.segment(right)
            except Exception:  # noqa: BLE001 - rigs without these joints get no rows
                continue
            self.pairs.append((L.idx_v, R.idx_v, L.idx_q, R.idx_q))

    def build(self, S):
        s = S.param("symmetry_sign", max(1, len(self.pairs)))
        rows = [s[i] * (S.x[r] - S.x[l]) for i, (l, r, _, _) in enumerate(self.pairs)] or [0 * S.x[0]]
        return Rows(S.ca.vertcat(*rows), max(1, len(self.pairs)), tol=1e-6)

    def fill(self, fq, ctx):
        la = ctx.params.symmetry_lookahead_s
        s = np.zeros(max(1, len(self.pairs)))
        for i, (lv, rv, lq, rq) in enumerate(self.pairs):
            diff = (fq.q[lq] - fq.q[rq]) + la * (fq.v[lv] - fq.v[rv])
            if abs(diff) > math.radians(0.01):
                s[i] = math.copysign(1.0, diff)
        return Fill({"symmetry_sign": s}, lb=np.zeros_like(s), ub=np.full_like(s, np.inf))


# ------------------------------------------------------------------------------- costs


class Effort(Piece):
    """Eq. 2's first term: w1 theta_dd^T A_theta theta_dd over the joint DOF, plus a tiny
    regularisation of the root's accelerations."""

    name = "effort"

    def __init__(self, rig, params: BalanceParams):
        w = np.full(rig.nv, params.root_regularization)
        for s in rig.joints:
            w[s.idx_v:s.idx_v + s.nq] = params.w1_effort * params.effort_weight(s.name)
        self.w = w

    def build(self, S):
        return Cost(S.ca.dot(self.w * S.x, S.x))


class VerticalReward(Piece):
    """Eq. 2's second term, - w2 s_dd_y: favours upward CoM acceleration."""

    name = "vertical_reward"

    def __init__(self, w2: float):
        self.w2 = w2

    def build(self, S):
        return Cost(-self.w2 * S.cdd[2])


class ComLawSoft(Piece):
    """Eq. 1 as a heavily weighted goal: w |cdd_h - target|^2, target as in
    :func:`com_law_target`."""

    name = "com_law"

    def __init__(self, w: float):
        self.w = w

    def build(self, S):
        t = S.param("com_law_target", 2)
        r = S.cdd[0:2] - t
        return Cost(self.w * S.ca.dot(r, r))

    def fill(self, fq, ctx):
        return Fill({"com_law_target": com_law_target(fq, ctx)})


class ComHeight(Piece):
    """EXTENSION: CoM height law z_dd = kp (z_ref - z) - kd z_dot as a weighted goal."""

    name = "com_height"

    def __init__(self, w: float):
        self.w = w

    def build(self, S):
        t = S.param("com_height_target", 1)
        r = S.cdd[2] - t[0]
        return Cost(self.w * r * r)

    def fill(self, fq, ctx):
        p = ctx.params
        t = p.com_height_kp_per_s2 * (ctx.com_ref_m[2] - fq.com_m[2]) - p.com_height_kd_per_s * fq.vcom_mps[2]
        return Fill({"com_height_target": np.array([t])})


class PostureReturn(Piece):
    """EXTENSION: w sum_j A_j (qdd_j - (kp (q_ref_j - q_j) - kd v_j))^2 over the joint DOF
    and the root's orientation (the root's angular acceleration towards its start
    orientation, local axes)."""

    name = "posture_return"

    def __init__(self, rig, params: BalanceParams):
        w = np.zeros(rig.nv)
        w[3:6] = params.w_posture
        for s in rig.joints:
            w[s.idx_v:s.idx_v + s.nq] = params.w_posture * params.effort_weight(s.name)
        self.w = w
        self.rig = rig

    def build(self, S):
        t = S.param("posture_target", S.nv)
        gain = S.param("posture_gain", 1)
        r = S.x - t
        return Cost(gain[0] * S.ca.dot(self.w * r, r))

    def fill(self, fq, ctx):
        import pinocchio as pin

        p = ctx.params
        t = np.zeros(len(fq.v))
        dq = pin.difference(self.rig.model, fq.q, ctx.q_ref)  # tangent from q to q_ref
        t[3:] = p.posture_kp_per_s2 * dq[3:] - p.posture_kd_per_s * fq.v[3:]
        t[0:3] = 0.0
        return Fill({"posture_target": t, "posture_gain": np.array([posture_gain(fq, ctx)])})


def posture_gain(fq: FrameQuantities, ctx: Context) -> float:
    """Balance first, posture second: the posture pull is ``1 + posture_boost`` times
    stronger once the capture point (CoM + velocity / omega, omega = sqrt(g / z)) is back
    within ``posture_boost_scale_m`` of its reference, and falls to 1x as it leaves."""
    p = ctx.params
    if p.posture_boost <= 0:
        return 1.0
    omega = math.sqrt(9.81 / max(fq.com_m[2], 0.1))
    xi = fq.com_m[:2] + fq.vcom_mps[:2] / omega
    err = float(np.linalg.norm(xi - ctx.com_ref_m[:2]))
    s = max(0.0, 1.0 - err / p.posture_boost_scale_m)
    return 1.0 + p.posture_boost * s


# ------------------------------------------------------------------------------ helpers


def com_law_target(fq: FrameQuantities, ctx: Context) -> np.ndarray:
    """Horizontal CoM acceleration the law asks for [m/s^2]: the push's own
    acceleration plus k_s (c - s_ref) - d c_dot (the person's controlled part)."""
    p = ctx.params
    c, v = fq.com_m[:2], fq.vcom_mps[:2]
    return fq.push_force_N[:2] / fq.mass_kg + p.k_s_per_s2 * (c - ctx.com_ref_m[:2]) - p.com_damping_per_s * v


def brake_lower(x: float, xdot: float, x_min: float, brake: float, dt: float, approach_s: float = 0.0) -> float:
    """Lowest acceleration of a coordinate that keeps it stoppable above ``x_min``:
    after one step its velocity must not be below -sqrt(2 brake (x_next - x_min)).

    ``approach_s`` > 0 also caps the speed towards ``x_min`` at the room left after the
    step divided by ``approach_s`` (as :func:`joint_accel_bounds` caps joints, but
    implicit in the step, so it holds for an ``approach_s`` of a few steps): the braking
    speed alone lets a coordinate arrive at ``x_min`` still moving, and the position row
    then sends it back as fast as it came (an elastic bounce)."""
    room = max(x - x_min, 0.0)
    v_allowed = -math.sqrt(2.0 * brake * room)
    if approach_s > 0.0:  # v' >= -(room + (v + v') dt / 2) / approach_s, solved for v'
        v_allowed = max(v_allowed, -max(room + 0.5 * xdot * dt, 0.0) / (approach_s + 0.5 * dt))
    lo_vel = (v_allowed - xdot) / dt
    lo_pos = 2.0 * (x_min - x - xdot * dt) / dt**2
    return max(lo_vel, lo_pos) if room > 0 else lo_pos


def joint_accel_bounds(q: np.ndarray, v: np.ndarray, lo: np.ndarray, hi: np.ndarray, brake: float,
                       dt: float, approach_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration bounds [rad/s^2] keeping each joint inside [lo, hi] and able to stop
    with ``brake`` before the limit (vectorised :func:`brake_lower` on both sides).

    ``approach_s`` > 0 (``BalanceParams.joint_limit_approach_s``) also caps the speed
    towards a limit at ``room / approach_s``: the braking speed ``sqrt(2 brake room)`` has
    an infinite slope at the limit, so a joint the QP presses against its limit is let
    through at a speed that one step later must be braked to zero, and its acceleration
    flips between the two bounds from one simulation step to the next; the linear cap
    makes the approach an exponential one with this time constant."""
    room_hi = np.maximum(hi - q, 0.0)
    room_lo = np.maximum(q - lo, 0.0)
    v_hi, v_lo = np.sqrt(2 * brake * room_hi), np.sqrt(2 * brake * room_lo)
    if approach_s > 0.0:
        v_hi, v_lo = np.minimum(v_hi, room_hi / approach_s), np.minimum(v_lo, room_lo / approach_s)
    ub = np.minimum((v_hi - v) / dt, 2 * (hi - q - v * dt) / dt**2)
    lb = np.maximum((-v_lo - v) / dt, 2 * (lo - q - v * dt) / dt**2)
    # never ask for the impossible from rounding: keep lb <= ub
    bad = lb > ub
    mid = 0.5 * (lb + ub)
    lb = np.where(bad, mid, lb)
    ub = np.where(bad, mid, ub)
    return lb, ub


class TrunkUpright(Piece):
    """EXTENSION (``w_trunk_upright``): the pelvis and the trunk turn back to upright,
    each keeping its heading: for each, the world pitch and roll rows of
    ``w (J_w x + drift - (kp e - kd omega))^2``, ``e`` the rotation vector from the
    segment's orientation to its upright one [rad/s^2]. Off in quiet-stance balance (the
    hip strategy bends the back, fig. 14); mode 1 after a step turns it on."""

    name = "trunk_upright"

    def __init__(self, rig, params: BalanceParams):
        import pinocchio as pin

        self.pin = pin
        self.model = rig.model
        self.data = rig.model.createData()
        names = [rig.root.name] + [n for n in TRUNK_SEGMENTS if n in rig.segment_names]
        self.frames = [rig.frame_id(n) for n in names]
        self.w = float(params.w_trunk_upright)
        self.yaw_kd = float(params.trunk_yaw_kd_per_s)

    def build(self, S):
        n = 2 * len(self.frames) + (1 if self.yaw_kd > 0 else 0)
        J = S.param("trunk_J", (n, S.nv))
        t = S.param("trunk_target", n)
        r = S.ca.mtimes(J, S.x) - t
        return Cost(self.w * S.ca.dot(r, r))

    def fill(self, fq, ctx):
        pin = self.pin
        p = ctx.params
        model, data = self.model, self.data
        nv = len(fq.v)
        pin.forwardKinematics(model, data, fq.q, fq.v, np.zeros(nv))
        pin.computeJointJacobians(model, data, fq.q)
        pin.updateFramePlacements(model, data)
        LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        z = np.array([0.0, 0.0, 1.0])
        n = 2 * len(self.frames)
        J = np.zeros((n + (1 if self.yaw_kd > 0 else 0), nv))
        t = np.zeros(len(J))
        for i, fid in enumerate(self.frames):
            R = data.oMf[fid].rotation
            f = R[:, 0] - R[2, 0] * z  # the heading, level (conventions.yaw_only, without the angle)
            f = f / max(float(np.linalg.norm(f)), 1e-9)
            zxf = np.array([-f[1], f[0], 0.0])  # z x f (np.cross costs 20 us a call)
            e = pin.log3(np.column_stack([f, zxf, z]) @ R.T)
            w = pin.getFrameVelocity(model, data, fid, LWA).angular
            drift = pin.getFrameClassicalAcceleration(model, data, fid, LWA).angular
            Jf = pin.getFrameJacobian(model, data, fid, LWA)
            J[2 * i:2 * i + 2] = Jf[3:5]
            t[2 * i:2 * i + 2] = (p.trunk_upright_kp_per_s2 * e - p.trunk_upright_kd_per_s * w - drift)[0:2]
            if i == 0 and self.yaw_kd > 0:  # the pelvis's turn about the vertical, damped
                J[n] = Jf[5]
                t[n] = -self.yaw_kd * w[2] - drift[2]
        return Fill({"trunk_J": J, "trunk_target": t})


TRUNK_SEGMENTS = ("Spine",)
"""The segments above the pelvis that :class:`TrunkUpright` also turns upright (if the rig has them)."""


def default_pieces(rig, params: BalanceParams, n_feet: int) -> list[Piece]:
    """The planted-feet QP: the paper's terms plus the documented extensions."""
    pieces: list[Piece] = [FeetFixed(n_feet), ZmpInSupport(), VerticalForce(), Friction(params.friction),
                           ComHeightBound()]
    if params.contact_at_step_end:
        pieces.append(WrenchAtStepEnd(rig, params.friction))
    if params.symmetry:
        pieces.append(Symmetry(rig))
    pieces.append(ComLawExact() if params.com_law == "exact" else ComLawSoft(params.w_com_law))
    pieces += [Effort(rig, params), VerticalReward(params.w2_vertical)]
    if params.w_com_height > 0:
        pieces.append(ComHeight(params.w_com_height))
    if params.w_posture > 0:
        pieces.append(PostureReturn(rig, params))
    if params.w_trunk_upright > 0:
        pieces.append(TrunkUpright(rig, params))
    return pieces

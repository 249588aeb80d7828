"""The QP of a step (paper eqs. 20-21), one per simulation step.

Problem (decision ``x = qdd`` over all DOF, as in mode 1)::

    min   theta_u_dd^T C theta_u_dd + posture return of the upper body        (20)
          + w_com |cdd - cdd_ipm|^2 + w_swing |a_toe - a_spline|^2 + w_pelvis |...|^2
    s.t.  alpha_i p_x + beta_i p_y + gamma_i >= 0  (ZMP in the support)        (21)
          the stance sole fixed or rolling over its edge (and, after touchdown, the
          landed sole fixed)
          no flight, joint ranges (mode 1's braking bound)

Strategy
    The paper fixes the lower body by IK and lets a QP choose the upper body's
    accelerations (eqs. 20-21). Taken literally per simulation step this does not work
    here: mode 1 leaves the knees straight at the switch, where a leg's angles move like
    the square root of time as the foot lifts (infinite acceleration at lift-off), and
    no upper-body motion can cancel the angular momentum that makes. So the lower body's
    IK targets enter at the acceleration level, as the paper's IK tasks in resolved-
    acceleration form: the CoM on the IPM path, the swing foot's toe on its B-spline
    (and the foot level), the pelvis orientation, each with a PD on its error, heavily
    weighted, the legs' ab/adduction and rotation back towards the start pose, and a light
    swing-knee flexion profile (a straight knee
    cannot lift a foot: it must bend first, as in walking); the stance sole is a hard constraint. The upper body
    carries eq. 20's effort ``C`` (mode 1's ``A_theta``) and the posture return, and
    eq. 21 is hard. Where the ZMP can stay inside, the tasks are met and the upper body
    does the balancing, as in the paper; where it cannot, the tasks give way a little
    and the motion stays physical (the ZMP never leaves the support).
    The position-level IK of fig. 10 (:mod:`animtool.stepping.ik`) plans the step and
    checks that the legs can reach the touchdown pose.

All of it is mode 1's :class:`BalanceQP` with a different set of pieces (built once).

Units: SI, world frame, as in :mod:`animtool.balance`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ..balance.pieces import (Context, Cost, Effort, FeetFixed, Fill, Friction, Piece, PostureReturn, Rows,
                              VerticalForce, WrenchAtStepEnd, ZmpInSupport)
from ..balance.params import SHOULDERS
from ..balance.qp import BalanceQP


@dataclass
class StepContext(Context):
    """Mode 1's per-clip context plus the step's task targets at this simulation step."""

    com_acc_target: np.ndarray | None = None
    """(3,) the CoM acceleration the IPM asks for, with its PD [m/s^2]."""
    swing_J: np.ndarray | None = None
    """(6, nv) the swing toe point's Jacobian (linear, then the foot's angular rows)."""
    swing_drift: np.ndarray | None = None
    """(6,) the toe point's acceleration at qdd = 0 [m/s^2, rad/s^2]."""
    swing_target: np.ndarray | None = None
    """(6,) the toe's wanted acceleration (B-spline + PD) and the foot's (PD to level)."""
    pelvis_J: np.ndarray | None = None
    """(3, nv) the pelvis angular Jacobian (world axes)."""
    pelvis_drift: np.ndarray | None = None
    pelvis_target: np.ndarray | None = None
    """(3,) the pelvis' wanted angular acceleration [rad/s^2]."""
    edge_J: np.ndarray | None = None
    """(6, nv) the rolling stance foot's rows: edge point (3), across-axis rotation (2), roll (1)."""
    edge_lb: np.ndarray | None = None
    edge_ub: np.ndarray | None = None
    knee_J: np.ndarray | None = None
    """(1, nv) selects the swing knee's acceleration."""
    knee_drift: np.ndarray | None = None
    knee_target: np.ndarray | None = None
    """(1,) the swing knee's wanted acceleration (its flexion profile + PD) [rad/s^2]."""
    floor_J: np.ndarray | None = None
    """(n, nv) the swing sole outline points' vertical Jacobian rows."""
    floor_lb: np.ndarray | None = None
    """(n,) their least vertical acceleration [m/s^2] (drift removed): above the floor."""


class ComTrack(Piece):
    """The IPM as a task: w |cdd - target|^2 [per (m/s^2)^2]."""

    name = "com_track"

    def __init__(self, w: float):
        self.w = w

    def build(self, S):
        t = S.param("com_acc_target", 3)
        r = S.cdd - t
        return Cost(self.w * S.ca.dot(r, r))

    def fill(self, fq, ctx):
        return Fill({"com_acc_target": np.asarray(ctx.com_acc_target, dtype=float)})


class YawMomentum(Piece):
    """EXTENSION: the body's angular momentum about the vertical through the CoM decays
    to zero: ``w (Ldot_z - M_push,z + k L_z)^2`` [per (N m)^2], ``L_z = (Ag v)_z``.

    The feet are held in six axes, so the floor could supply any torque about the
    vertical and the QP has no reason to swing the arms against the legs. People do: in
    walking the whole body's angular momentum is held close to zero (Herr & Popovic 2008,
    J. Exp. Biol. 211: 467) and the arms, swung opposite the legs, cancel most of the
    legs' vertical angular momentum (Collins, Adamczyk & Kuo 2009, Proc. R. Soc. B 276:
    3679: without arm swing the floor's moment about the vertical rises 63 %). Kudoh &
    Ikeuchi's fig. 16 shows the arm opposite the stepping leg coming forward."""

    name = "yaw_momentum"

    def __init__(self, w: float, k_per_s: float):
        self.w = w
        self.k = k_per_s

    def build(self, S):
        t = S.param("yaw_momentum_rate_target", 1)
        r = S.hdot[5] - S.Mp[2] - t[0]
        return Cost(self.w * r * r)

    def fill(self, fq, ctx):
        L_z = float(fq.Ag[5] @ fq.v)
        return Fill({"yaw_momentum_rate_target": np.array([-self.k * L_z])})


class AccelerationRate(Piece):
    """Smoothness: w |qdd_j - qdd_j,prev|^2 over the joint DOF (a jerk cost, per
    (rad/s^2)^2 of change per simulation step; the root is free). Off by default
    (``StepParams.w_acceleration_rate`` 0): it was tried against the step QP's bang-bang
    arm accelerations (up to 1500 rad/s^2); what fixed the clip was the end-of-step
    contact rows and the joint top speeds (``BalanceParams.contact_at_step_end``,
    ``joint_speed_limits_rad_s``); small weights changed nothing, 1.0 made the step fall
    after landing."""

    name = "acceleration_rate"

    def __init__(self, rig, w: float):
        m = np.zeros(rig.nv)
        for seg in rig.joints:
            m[seg.idx_v:seg.idx_v + seg.nq] = 1.0
        self.mask = m
        self.w = w

    def build(self, S):
        p = S.param("qdd_prev", S.nv)
        r = S.x - p
        return Cost(self.w * S.ca.dot(self.mask * r, r))

    def fill(self, fq, ctx):
        prev = ctx.qdd_prev
        return Fill({"qdd_prev": np.zeros(fq.v.shape[0]) if prev is None else np.asarray(prev, dtype=float)})


class FrameTrack(Piece):
    """A frame's acceleration as a task: sum_i w_i (J x + drift - target)_i^2."""

    def __init__(self, key: str, weights):
        self.key = key
        self.name = f"{key}_track"
        self.w = np.asarray(weights, dtype=float)

    def build(self, S):
        n = len(self.w)
        J = S.param(f"{self.key}_J", (n, S.nv))
        d = S.param(f"{self.key}_drift", n)
        t = S.param(f"{self.key}_target", n)
        r = S.ca.mtimes(J, S.x) + d - t
        return Cost(S.ca.dot(self.w * r, r))

    def fill(self, fq, ctx):
        k = self.key
        return Fill({f"{k}_J": getattr(ctx, f"{k}_J"), f"{k}_drift": getattr(ctx, f"{k}_drift"),
                     f"{k}_target": getattr(ctx, f"{k}_target")})


class EdgeRoll(Piece):
    """The stance foot rolling over a sole edge (heel-off): the edge stays on the floor
    and the foot turns only about it, never below flat.

    Rows: the edge point's acceleration and the foot's angular acceleration across the
    edge axis as equalities with Baumgarte feedback (5, like :class:`FeetFixed`), and the
    roll's angular acceleration about the axis bounded below so the roll stays >= 0 (1)."""

    name = "edge_roll"

    def build(self, S):
        J = S.param("edge_J", (6, S.nv))
        return Rows(S.ca.mtimes(J, S.x), 6, tol=1e-6)

    def fill(self, fq, ctx):
        lb = np.asarray(ctx.edge_lb, dtype=float)
        ub = np.asarray(ctx.edge_ub, dtype=float)
        return Fill({"edge_J": ctx.edge_J}, lb=lb, ub=ub)


class SwingAboveFloor(Piece):
    """EXTENSION: the swing sole's outline points stay above the floor: each point's
    vertical acceleration is bounded below so that it can still stop at z = 0
    (mode 1's braking bound, :func:`~animtool.balance.pieces.brake_lower`), one row per
    point [m/s^2]. The swing task alone is a soft PD: its lag let the foot meet the floor
    early and sink up to 3.7 mm before touchdown (80-100 Ns steps)."""

    name = "swing_above_floor"

    def __init__(self, n_points: int):
        self.n = n_points

    def build(self, S):
        J = S.param("floor_J", (self.n, S.nv))
        return Rows(S.ca.mtimes(J, S.x), self.n, tol=1e-6)

    def fill(self, fq, ctx):
        return Fill({"floor_J": ctx.floor_J}, lb=np.asarray(ctx.floor_lb, dtype=float), ub=np.full(self.n, np.inf))


class UpperPostureReturn(PostureReturn):
    """Mode 1's posture return on the upper body only (the legs follow the step's tasks)."""

    name = "upper_posture_return"

    def __init__(self, rig, params):
        super().__init__(rig, params)
        keep = np.zeros(rig.nv, dtype=bool)
        keep[upper_body_indices(rig)] = True
        self.w = np.where(keep, self.w, 0.0)


class LegTwistReturn(PostureReturn):
    """Mode 1's posture return on the legs' out-of-plane axes only (the hips' and
    ankles' second and third hinges: ab/adduction and rotation): the step's tasks fix
    the legs' pitch, nothing else would keep them from twisting."""

    name = "leg_twist_return"

    def __init__(self, rig, params, weight: float):
        super().__init__(rig, params)
        keep = np.zeros(rig.nv, dtype=bool)
        for s in rig.joints:
            if _is_leg(rig, s) and s.nq == 3:
                keep[s.idx_v + 1:s.idx_v + 3] = True
        self.w = np.where(keep, weight, 0.0)


def lower_body_indices(rig) -> np.ndarray:
    """Velocity indices of the lower body: the free-flyer and every joint on a chain
    from the root to a foot."""
    iv = list(range(0, 6))
    for s in rig.joints:
        if _is_leg(rig, s):
            iv += list(range(s.idx_v, s.idx_v + s.nq))
    return np.array(sorted(iv))


def upper_body_indices(rig) -> np.ndarray:
    """Velocity indices of the upper-body joints (everything not in the lower body)."""
    low = set(lower_body_indices(rig).tolist())
    return np.array([i for i in range(rig.nv) if i not in low])


def _is_leg(rig, seg) -> bool:
    """A segment on a chain from the root to a contact segment (a foot)."""
    chain = set()
    for f in rig.feet:
        s = f
        while not s.is_root:
            chain.add(s.name)
            s = rig.segment(s.parent)
    return seg.name in chain


class StepQP(BalanceQP):
    """Eqs. 20-21 with the step's tasks, on mode 1's machinery (see the module docstring).

    Args:
        rig: the rig; params: mode 1's :class:`BalanceParams` (effort weights, posture
            gains, ZMP margin); step: :class:`StepParams` (task weights).
        n_feet: feet held fixed (the stance foot while flat, the landed foot after
            touchdown); swinging: whether the swing foot's task is in the problem; rolling:
            the stance foot rolls over its edge (:class:`EdgeRoll`); n_sole_points: the
            swing sole's outline points kept above the floor (:class:`SwingAboveFloor`).
    """

    def __init__(self, rig, params, step, *, n_feet: int, swinging: bool, rolling: bool = False,
                 solver: str = "qpoases", n_sole_points: int = 0):
        params = step_balance_params(params, step)
        pieces = [ZmpInSupport(), VerticalForce(), Friction(params.friction), ComTrack(step.w_com_track),
                  FrameTrack("pelvis", [step.w_pelvis] * 3), Effort(rig, params)]
        if params.contact_at_step_end:
            pieces.append(WrenchAtStepEnd(rig, params.friction))
        if n_feet > 0:
            pieces.insert(0, FeetFixed(n_feet))
        if rolling:
            pieces.insert(0, EdgeRoll())
        if swinging:
            pieces.append(FrameTrack("swing", [step.w_swing] * 3 + [step.w_swing_orientation] * 3))
            pieces.append(FrameTrack("knee", [step.w_swing_knee]))
            if step.swing_floor_brake_mps2 > 0 and n_sole_points > 0:
                pieces.append(SwingAboveFloor(n_sole_points))
        if params.w_posture > 0:
            pieces.append(UpperPostureReturn(rig, params))
        if step.w_yaw_momentum > 0:
            pieces.append(YawMomentum(step.w_yaw_momentum, step.yaw_momentum_decay_per_s))
        if step.w_acceleration_rate > 0:
            pieces.append(AccelerationRate(rig, step.w_acceleration_rate))
        if step.w_leg_twist > 0:
            pieces.append(LegTwistReturn(rig, params, step.w_leg_twist))
        super().__init__(rig, params, solver=solver, n_feet=max(n_feet, 1), pieces=pieces)


def step_balance_params(params, step):
    """Mode 1's params as the step's QP uses them: without the viability checks, the
    shoulders' effort weight the step's (``step.shoulder_effort_weight``), and the step's own
    balance values (:func:`~animtool.stepping.params.step_balance`: the feet's hold, the
    ground carrying at least ``step.balance.min_vertical_force_bw``; near zero vertical
    force the ZMP is hypersensitive and the QP would hold it in the toe strip by unloading
    the stance leg: seen, 0.05-0.3 body weights for 50 ms in the late swing, a ZMP no
    recomputation from the clip reproduces)."""
    from .params import step_balance

    params = without_viability(params)
    if step.shoulder_effort_weight is not None:
        w = dict(params.effort_weights)
        for k in SHOULDERS:
            w[k] = float(step.shoulder_effort_weight)
        params = replace(params, effort_weights=w)
    return step_balance(params, step, after_step=False)


def without_viability(params):
    """Mode 1's params without its viability checks (CoM and capture point over the
    support): during a step both are outside the stance foot by design."""
    names = {f.name for f in fields(params)}
    off = {k: False for k in ("require_com_over_support", "require_capture_point_in_support") if k in names}
    return replace(params, **off) if off else params

"""Lower-body IK of a step: the paper's Jacobian pseudo-inverse iteration (eq. 19, fig. 10).

Problem
    Put the CoM where the IPM says and the swing foot where its B-spline (or landing
    point) says, with the stance foot fixed. The paper solves two IK problems in turn
    (fig. 9): the CoM on the chain from the stance foot up to the body, then the swing
    heel on the chain from the pelvis down.

Strategy
    :func:`pseudo_inverse_ik` is fig. 10 for any chain: from ``theta``, while
    ``||r_dest - r|| > delta``: ``dtheta = J^T (J J^T + lambda^2 I)^-1 (r_dest - r)``,
    ``theta += dtheta``. Safeguards the paper does not need to spell out:

    * damping "where it must be": ``lambda = 0`` (the paper's pseudo-inverse) while the
      smallest singular value of ``J`` is above ``sigma_threshold``, rising smoothly at
      a singularity to ``lambda_max`` (or, ``error_scaled``, to ``min(lambda_max,
      ||r_dest - r||)``: Levenberg-Marquardt speed close to the target);
    * a backtracking line search: a step that does not reduce the error is halved, so
      the error shrinks at every iteration until ``delta`` (or the iteration stops,
      reporting ``converged=False``);
    * joint ranges: a joint at a bound that the step would push further is frozen for
      that step (active set), the others clamped;
    * an optional secondary task in the primary's null space.

    :class:`LowerBodyIK` is fig. 9 on this rig. The CoM chain's unknown is the pelvis
    position (its orientation is a target of its own); for every iterate both legs are
    solved in closed form (:class:`animtool.stepping.legs.Leg`: the stance leg from the
    stance sole up to the pelvis, the swing leg from the pelvis down to its sole target,
    the paper's two chains), so the stance sole is exactly fixed, the swing sole exactly
    on target and ``r`` is the whole body's CoM; the Jacobian is taken by central
    differences of that map. A per-joint pseudo-inverse on the legs' angles (tried
    first) was caught at the ankle's 20 deg dorsiflexion limit and at the straight-knee
    singularity mode 1 leaves at the switch. The stance foot may roll over a sole edge
    (:class:`StanceRef`) as little as its ankle range and reach allow.

    Where it is used: the planner checks every candidate's touchdown pose with it. Per
    simulation step the lower body is driven at the acceleration level by the step's QP
    (:mod:`animtool.stepping.upper_body`), because a position IK differentiated twice at
    the switch's straight knees gives unbounded accelerations (a knee bends like the
    square root of time as the foot lifts).

Units: metres and radians; orientation errors are weighted by ``orientation_weight_m``
[m/rad] when mixed with positions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

ResidualFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class IKResult:
    """The outcome of one fig. 10 iteration.

    Attributes:
        theta: the chain's final joint values.
        errors: ``||r_dest - r||`` of the primary task at every iterate (``errors[0]``
            at the start, one more per accepted step) [m, or weighted].
        iterations: accepted steps.
        converged: the last error is below ``delta``.
        damping: lambda used at each accepted step.
        secondary_error: ``||e2||`` at the end (nan without a secondary task).
    """

    theta: np.ndarray
    errors: list[float]
    iterations: int
    converged: bool
    damping: list[float] = field(default_factory=list)
    secondary_error: float = float("nan")

    @property
    def error(self) -> float:
        return self.errors[-1]


def damped_pinv(J: np.ndarray, sigma_threshold: float, lambda_max: float,
                error_norm: float | None = None) -> tuple[np.ndarray, float]:
    """``J^T (J J^T + lambda^2 I)^-1``; returns (pinv, lambda).

    ``lambda = 0`` (the paper's pseudo-inverse) while the smallest singular value of ``J``
    is above ``sigma_threshold``; below it ``lambda^2 = min(lambda_max^2, e^2)`` with ``e``
    the current error norm (Sugihara's error-scaled Levenberg-Marquardt damping: bounded
    steps far from the target, Gauss-Newton speed close to it), or ``lambda_max`` when no
    error is given."""
    m = J.shape[0]
    if m == 0:
        return np.zeros((J.shape[1], 0)), 0.0
    s = np.linalg.svd(J, compute_uv=False)
    smin = float(s[-1]) if len(s) == m else 0.0
    if smin >= sigma_threshold:
        lam2 = 0.0
    else:
        cap = lambda_max**2 if error_norm is None else min(lambda_max**2, error_norm**2 + 1e-14)
        lam2 = cap * (1.0 - (smin / sigma_threshold) ** 2)
    A = J @ J.T + lam2 * np.eye(m)
    return J.T @ np.linalg.solve(A, np.eye(m)), float(np.sqrt(lam2))


def pseudo_inverse_ik(residual: ResidualFn, theta0: np.ndarray, *, delta: float, max_iter: int = 30,
                      lower: np.ndarray | None = None, upper: np.ndarray | None = None,
                      sigma_threshold: float = 0.02, lambda_max: float = 0.05, max_halvings: int = 8,
                      secondary: ResidualFn | None = None, error_scaled: bool = False) -> IKResult:
    """Fig. 10 on a chain: ``residual(theta) -> (r_dest - r, dr/dtheta)``.

    Args:
        residual: the primary task's error and Jacobian at ``theta``.
        theta0: start (the paper: the previous frame's pose).
        delta: stop when the error norm is below this [task units].
        max_iter: accepted steps at most.
        lower, upper: joint bounds (clamped after each step).
        sigma_threshold, lambda_max: the damping rule (see :func:`damped_pinv`).
        max_halvings: backtracking halvings before giving up.
        secondary: an optional task solved in the primary's null space.
    """
    th = np.array(theta0, dtype=float)
    lo = np.full_like(th, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full_like(th, np.inf) if upper is None else np.asarray(upper, dtype=float)
    th = np.clip(th, lo, hi)
    e, J = residual(th)
    err = float(np.linalg.norm(e))
    errors, lams = [err], []
    it = 0
    e2n = float("nan")
    while it < max_iter:
        need_primary = err > delta
        if secondary is not None:
            e2, J2 = secondary(th)
            e2n = float(np.linalg.norm(e2))
        if not need_primary and (secondary is None or it > 0):
            break
        # active set: a joint at a bound the step would push further is frozen for this step
        free = np.ones(len(th), dtype=bool)
        for _ in range(len(th)):
            Jf = J * free
            Jp, lam = damped_pinv(Jf, sigma_threshold, lambda_max, err if error_scaled else None)
            d = Jp @ e
            if secondary is not None:
                N = (np.eye(len(th)) - Jp @ Jf) * free[None, :] * free[:, None]
                J2N = J2 @ N
                J2p, _ = damped_pinv(J2N, sigma_threshold, lambda_max)
                d = d + N @ (J2p @ (e2 - J2 @ d))
            push_out = free & (((th <= lo + 1e-12) & (d < 0)) | ((th >= hi - 1e-12) & (d > 0)))
            if not push_out.any():
                break
            free &= ~push_out
        step = 1.0
        accepted = False
        for _ in range(max_halvings + 1):
            cand = np.clip(th + step * d, lo, hi)
            e_c, J_c = residual(cand)
            err_c = float(np.linalg.norm(e_c))
            if err_c < err or (not need_primary and err_c <= delta):
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        th, e, J, err = cand, e_c, J_c, err_c
        errors.append(err)
        lams.append(lam)
        it += 1
        if not need_primary:
            break  # one null-space pass once the primary is met
    if secondary is not None:
        e2n = float(np.linalg.norm(secondary(th)[0]))
    return IKResult(theta=th, errors=errors, iterations=it, converged=err <= delta, damping=lams,
                    secondary_error=e2n)


def toe_point(rig, foot: str) -> np.ndarray:
    """The middle of a foot's sole front edge, in its sole frame [m]."""
    sole = rig.segment(foot).sole_m
    front = sole[np.isclose(sole[:, 0], sole[:, 0].max(), atol=1e-9)]
    return np.array([front[:, 0].mean(), front[:, 1].mean(), 0.0])


@dataclass(frozen=True)
class StanceRef:
    """Where the stance sole is: ``oMsole0`` (pin.SE3) rolled by ``roll_rad`` about the
    floor line through ``edge_point_m`` along ``edge_axis`` (unit, oriented so a positive
    roll lifts the rest of the foot; horizontal, or for a foot on its bent toes its ball
    line, tilted with the foot: :func:`~animtool.contact.toe_roll_line`); no
    edge: the foot stays flat."""

    oMsole0: object
    edge_point_m: np.ndarray | None = None
    edge_axis: np.ndarray | None = None
    roll_rad: float = 0.0

    def placement(self, roll_rad: float | None = None):
        """The stance sole's placement (pin.SE3) at a roll [rad] (default: its own)."""
        import pinocchio as pin

        r = self.roll_rad if roll_rad is None else roll_rad
        if self.edge_axis is None or r == 0.0:
            return self.oMsole0
        R = pin.exp3(np.asarray(self.edge_axis) * r)
        e = np.asarray(self.edge_point_m)
        return pin.SE3(R, e - R @ e) * self.oMsole0

    def with_roll(self, roll_rad: float) -> "StanceRef":
        from dataclasses import replace

        return replace(self, roll_rad=float(roll_rad))


@dataclass
class StanceMemo:
    """Stance-leg solutions (:meth:`LowerBodyIK.stance_solution`) kept across IK solves
    that share one stance reference: the stance leg does not depend on the swing target,
    so solves for several landing points from the same start (the planner's reach
    bisection) evaluate the same pelvis positions (their start and its first Jacobian)
    with the same hints and get the same solutions. Keyed by the pelvis placement, the
    roll hint and the swivel hint, the whole of the solution's input besides the stance
    reference and ``settings`` (the stance foot's name, the knee's least flexion [rad],
    the furthest roll [rad]), which the memo is tied to (an IK with others ignores it)."""

    stance: StanceRef
    settings: tuple
    solutions: dict = field(default_factory=dict)


@dataclass
class LowerBodyIKResult:
    """The lower body at one time.

    Attributes:
        q: (nq,) the configuration (upper body as given).
        stance: the stance reference with the roll found.
        swing_toe_off_rad: how far the swing foot pitches about its toe (heel-off) [rad].
        com: fig. 10's result over the pelvis position (errors per iteration [m]).
        com_error_m: the final CoM error [m]; swing_error_m: the swing sole's distance
            from its target (a target out of reach) [m]; stance_excess_m: how far the
            stance leg would have had to stretch [m] (0: reached).
        limit_excess_rad: the largest joint-range excursion of the two legs [rad]; worst: which.
        converged: CoM within delta, both feet reached, joints in range.
    """

    q: np.ndarray
    stance: StanceRef
    swing_toe_off_rad: float
    com: IKResult
    com_error_m: float
    swing_error_m: float
    stance_excess_m: float
    limit_excess_rad: float
    worst: str | None
    converged: bool


class LowerBodyIK:
    """The lower body of a step: the CoM by fig. 10's pseudo-inverse iteration, the legs
    in closed form (:class:`animtool.stepping.legs.Leg`).

    fig. 9's two chains: the CoM chain from the stance foot (the stance leg, solved from
    the stance sole up to the pelvis, and everything it carries), then the swing heel
    from the pelvis (the swing leg, solved from the pelvis down to its sole target). The
    iteration's unknown is the pelvis position (its orientation is a target of its own):
    at every iterate both legs are solved for it, so the stance sole is exactly fixed and
    the swing sole exactly on its path, and ``r`` is the whole body's CoM. The Jacobian
    ``dr / d(pelvis position)`` is taken by central differences of that same map.

    The stance foot rolls over its edge (heel-off when the body tips over the toes)
    exactly as far as its ankle runs out of range or the leg out of reach; the swing foot
    pitches about its toe (heel-off at lift-off) exactly as far as its ankle runs out of
    dorsiflexion. Both are 0 while the ankle can do the job: the feet stay flat.

    Args:
        rig: the rig; stance, swing: foot names.
        delta_m: fig. 10's delta [m]. knee_min_rad: least knee flexion (the knees
            unlock to step; the caller may raise it over time). roll_max_rad: the
            furthest the stance foot may roll [rad].
        stance_memo: stance-leg solutions shared by several solves against the same
            stance reference (:class:`StanceMemo`); None: none kept.
    """

    def __init__(self, rig, stance: str, swing: str, *, delta_m: float = 1e-6, knee_min_rad: float = 0.0,
                 roll_max_rad: float = 0.8, toe_off_max_rad: float = 0.8, max_iter: int = 20,
                 stance_memo: StanceMemo | None = None):
        import pinocchio as pin

        from .legs import Leg

        self.pin = pin
        self.rig = rig
        self.model = rig.model
        self.data = rig.model.createData()
        self.delta = delta_m
        self.knee_min = knee_min_rad
        self.roll_max = roll_max_rad
        self.toe_off_max = toe_off_max_rad
        self.max_iter = max_iter
        self.stance_name, self.swing_name = stance, swing
        self.stance_leg = Leg(rig, stance)
        self.swing_leg = Leg(rig, swing)
        self.stance_sole = rig.sole_frame(stance)
        self.swing_sole = rig.sole_frame(swing)
        self.toe_m = toe_point(rig, swing)
        """The swing foot's toe point in its sole frame [m] (its B-spline's point)."""
        self._swivel = {stance: 0.0, swing: 0.0}
        self.stance_memo = stance_memo

    # ------------------------------------------------------------------ pieces
    def roll_relief(self, stance: StanceRef) -> tuple[int, float, float]:
        """Which stance-ankle angle the roll relieves (0 pitch, 1 inversion), the limit it
        runs into as the body tips over the edge, and the sign ``s`` so that
        ``s (angle - limit) >= 0`` inside the range. A roll about the toe edge (axis
        along the foot's +y) plantarflexes the foot under the shank: it relieves the
        dorsiflexion limit; about the heel edge the plantarflexion limit; about a side
        edge the inversion/eversion limits."""
        leg = self.stance_leg
        a_f = stance.oMsole0.rotation.T @ np.asarray(stance.edge_axis)
        sx = leg._signs[1][1]
        if abs(a_f[1]) >= abs(a_f[0]):
            i, effect = 0, float(np.sign(a_f[1])) or 1.0
        else:
            i, effect = 1, (float(np.sign(a_f[0])) or 1.0) * sx
        j = 4 + i
        return (i, float(leg.lower[j]), 1.0) if effect > 0 else (i, float(leg.upper[j]), -1.0)

    def stance_solution(self, oMpelvis, stance: StanceRef, roll_hint: float = 0.0):
        """The stance leg for a pelvis placement, with the least roll of the stance foot
        (>= 0) that keeps the leg within reach: the heel rises only when the hip is further
        from the ankle than the leg is long (a scan up from the hint in 3 deg steps, then
        regula falsi). ``need()`` below is never negative (a reach excess is >= 0), so at
        the scan's first step within reach and range it is 0 and the refinement cannot
        move off that step: the roll found is the scan's (3 deg resolution), and the
        refinement is skipped. Returns (solution, roll). With the pelvis turning with the pendulum (the runner's
        target) the body then tips about the edge as eq. 16's rigid leg does, the stance
        joints barely moving."""
        memo = self.stance_memo
        if memo is None or memo.stance is not stance or memo.settings != (self.stance_name, self.knee_min,
                                                                           self.roll_max):
            return self._stance_solution(oMpelvis, stance, roll_hint)
        key = (oMpelvis.homogeneous.tobytes(), float(roll_hint), self._swivel[self.stance_name])
        hit = memo.solutions.get(key)
        if hit is None:
            hit = memo.solutions[key] = self._stance_solution(oMpelvis, stance, roll_hint)
        return hit

    def _stance_solution(self, oMpelvis, stance: StanceRef, roll_hint: float):
        leg = self.stance_leg
        sw = self._swivel[self.stance_name]
        if stance.edge_axis is None:
            return leg.solve(oMpelvis, stance.placement(0.0), self.knee_min, sw), 0.0

        ia, limit, sgn = self.roll_relief(stance)

        def need(phi):  # > 0: the foot must roll further
            sol = leg.solve(oMpelvis, stance.placement(phi), self.knee_min, sw)
            return max(sol.reach_excess_m, 0.1 * sgn * (limit - sol.ankle[ia])), sol

        g0, sol0 = need(0.0)
        if g0 <= 0.0:
            return sol0, 0.0
        step = math.radians(3.0)  # the scan brackets, regula falsi refines (1 deg: 3 x the leg solves)
        lo, g_lo = 0.0, g0
        start = max(0.0, roll_hint - 2 * step)
        if start > 0.0:
            g_s, sol_s = need(start)
            if g_s > 0.0:
                lo, g_lo = start, g_s
        hi = lo
        while True:
            hi = min(hi + step, self.roll_max)
            g_hi, sol_hi = need(hi)
            if g_hi <= 0.0:
                break
            lo, g_lo = hi, g_hi
            if hi >= self.roll_max:
                return sol_hi, hi  # cannot: the caller sees the ankle out of range
        phi, sol = hi, sol_hi
        for _ in range(30):  # regula falsi (Illinois) in [lo, hi]
            if g_hi == 0.0:
                # the secant point would be hi itself at every iteration (need() is 0 there,
                # and the same leg solve each time): nothing can move
                break
            m = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi != g_lo else 0.5 * (lo + hi)
            g_m, sol_m = need(m)
            if g_m <= 0.0:
                hi, g_hi, phi, sol = m, g_m, m, sol_m
                g_lo *= 0.5
            else:
                lo, g_lo = m, g_m
                g_hi *= 0.5
            if hi - lo < 1e-10:
                break
        return sol, float(phi)

    def swing_solution(self, oMpelvis, oMswing, planted: bool):
        """The swing leg for a pelvis placement; off the floor the foot pitches about its
        toe as far as the ankle lacks dorsiflexion (heel-off)."""
        pin = self.pin
        leg = self.swing_leg
        sw = self._swivel[self.swing_name]
        sol = leg.solve(oMpelvis, oMswing, self.knee_min, sw)
        lo = float(leg.lower[4])
        if planted or sol.ankle[0] >= lo:
            return sol, 0.0, oMswing
        t = self.toe_m

        def pitched(phi):
            Ry = pin.exp3(np.array([0.0, phi, 0.0]))
            return oMswing * pin.SE3(Ry, t - Ry @ t)

        a, b = 0.0, self.toe_off_max
        for _ in range(40):  # bisection: the ankle pitch grows with the foot's pitch
            m = 0.5 * (a + b)
            if leg.solve(oMpelvis, pitched(m), self.knee_min, sw).ankle[0] >= lo:
                b = m
            else:
                a = m
            if b - a < 1e-9:
                break
        M = pitched(b)
        return leg.solve(oMpelvis, M, self.knee_min, sw), b, M

    def assemble(self, q: np.ndarray, p_pelvis: np.ndarray, R_pelvis: np.ndarray, stance: StanceRef, oMswing,
                 planted: bool):
        """The configuration for a pelvis pose: both legs solved (the stance foot rolled
        as little as its ankle allows), the upper body from ``q``.

        Returns (q, stance with its roll, stance solution, swing solution, toe-off, the
        swing sole's placement asked for)."""
        pin = self.pin
        oMp = pin.SE3(R_pelvis, np.asarray(p_pelvis, dtype=float))
        st, roll = self.stance_solution(oMp, stance, stance.roll_rad)
        out = q.copy()
        out[self.stance_leg.iq] = st.angles
        if st.reach_excess_m > 0.0:
            # the stance leg cannot reach: the pelvis goes where the leg takes it
            out[0:7] = pin.SE3ToXYZQUAT(oMp)
            out = self.reroot(out, stance.placement(roll))
            oMp = pin.SE3(pin.Quaternion(out[6], out[3], out[4], out[5]).toRotationMatrix(), out[0:3].copy())
        else:
            out[0:7] = pin.SE3ToXYZQUAT(oMp)
        sw, toe_off, M = self.swing_solution(oMp, oMswing, planted)
        out[self.swing_leg.iq] = sw.angles
        self._swivel[self.stance_name] = float(st.hip[2] * 1.0)
        self._swivel[self.swing_name] = float(sw.hip[2] * 1.0)
        return out, stance.with_roll(roll), st, sw, toe_off, M

    def reroot(self, q: np.ndarray, oMstance) -> np.ndarray:
        """``q`` with the free-flyer moved so the stance sole is exactly at ``oMstance``."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, q)
        soleMroot = self.data.oMf[self.stance_sole].actInv(self.data.oMi[1])
        out = q.copy()
        out[0:7] = pin.SE3ToXYZQUAT(oMstance * soleMroot)
        return out

    # ------------------------------------------------------------------ fig. 10
    def solve(self, q_init: np.ndarray, *, com_target_m: np.ndarray, pelvis_R: np.ndarray, stance: StanceRef,
              oMswing_target, planted: bool = False, fd_step_m: float = 1e-5) -> LowerBodyIKResult:
        """The lower body with the CoM at ``com_target_m`` and the pelvis at ``pelvis_R``.

        ``q_init``: the start (the previous pose advanced by its velocity); its root
        position is fig. 10's initial ``theta`` and its upper-body angles are kept."""
        pin = self.pin
        model, data = self.model, self.data
        target = np.asarray(com_target_m, dtype=float)
        memo: dict = {}

        def evaluate(x):
            key = x.tobytes()
            if key not in memo:
                qq, st, sst, ssw, toe, M = self.assemble(q_init, x, pelvis_R, stance, oMswing_target, planted)
                memo[key] = (target - np.array(pin.centerOfMass(model, data, qq)), (qq, st, sst, ssw, toe, M))
            return memo[key][0]

        n = 3
        steps = np.full(3, fd_step_m)
        chord: dict = {}

        def jacobian(x):
            r = evaluate(x)
            J = np.empty((len(r), n))
            for k in range(n):
                dx = np.zeros(n)
                dx[k] = steps[k]
                J[:, k] = -(evaluate(x + dx) - evaluate(x - dx)) / (2 * steps[k])
            return J

        def residual(x):
            # the chord method: the Jacobian of the start point is reused while it works
            if "J" not in chord:
                chord["J"] = jacobian(x)
            return evaluate(x), chord["J"]

        x0 = np.asarray(q_init[0:3], dtype=float)
        kw = dict(delta=self.delta, max_iter=self.max_iter, max_halvings=6)
        res = pseudo_inverse_ik(residual, x0, **kw)
        for _ in range(3):  # stalled: a fresh Jacobian where it stopped (fig. 10's "obtain J")
            if res.converged:
                break
            chord["J"] = jacobian(res.theta)
            more = pseudo_inverse_ik(residual, res.theta, **kw)
            res = IKResult(theta=more.theta, errors=res.errors + more.errors[1:],
                           iterations=res.iterations + more.iterations, converged=more.converged,
                           damping=res.damping + more.damping)
            if more.iterations == 0:
                break
        r_end = evaluate(res.theta)
        qq, st, sst, ssw, toe, M = memo[res.theta.tobytes()][1]
        com_err = float(np.linalg.norm(r_end[0:3]))
        pin.framesForwardKinematics(model, data, qq)
        sw_err = float(np.linalg.norm(data.oMf[self.swing_sole].translation - M.translation))
        lim = max(sst.limit_excess_rad, ssw.limit_excess_rad)
        worst = sst.worst if sst.limit_excess_rad >= ssw.limit_excess_rad else ssw.worst
        ok = res.converged and sw_err < 1e-6 and sst.reach_excess_m == 0.0 and lim < 1e-6
        return LowerBodyIKResult(q=qq, stance=st, swing_toe_off_rad=toe, com=res, com_error_m=com_err,
                                 swing_error_m=sw_err, stance_excess_m=sst.reach_excess_m, limit_excess_rad=lim,
                                 worst=worst if lim > 0 else None, converged=ok)

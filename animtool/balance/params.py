"""Every parameter of the planted-feet balance QP, with its unit, default and reason.

The paper's model (Kudoh & Ikeuchi, eqs. 1-9) has the CoM law ``k_s``, the effort
weights ``A_theta`` (``w1``), the vertical-acceleration reward ``w2``, no flight, the ZMP
in the support polygon and the knee/ankle symmetry. A literal implementation does not
reproduce the paper's figures (see METHOD.md): the terms marked EXTENSION below are what
we add, each named, documented and switchable; ``presets/paper.yaml`` turns them off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

SHOULDERS = ("LeftArm", "RightArm")

HUMAN_JOINT_SPEEDS_RAD_S = {"Spine": 3.0, "Head": 5.0, "LeftArm": 8.0, "RightArm": 8.0, "LeftForeArm": 8.0,
                            "RightForeArm": 8.0, "LeftHand": 8.0, "RightHand": 8.0}
"""Default per-joint speed bounds [rad/s] (:attr:`BalanceParams.joint_speed_limits_rad_s`)."""


@dataclass(frozen=True)
class BalanceParams:
    # --- the paper ------------------------------------------------------------------------
    k_s_per_s2: float = -11.6
    """CoM law gain, eq. 1: horizontal CoM acceleration = k_s (s - s_ref) [1/s^2]
    (subjects 2 and 4: -11.8 +- 1.42 and -11.2 +- 0.47)."""
    w1_effort: float = 1.0
    """w1 of eq. 2: weight of the joint-acceleration effort theta_dd^T A_theta theta_dd."""
    effort_weights: dict = field(default_factory=lambda: {"LeftArm": 0.15, "RightArm": 0.15})
    """A_theta's diagonal by joint (all axes of that joint); joints not named get 1.0.
    The shoulders are the paper's studied entry (figs. 12-13: 1.5, 0.15, 0.015)."""
    w2_vertical: float = 0.0
    """w2 of eq. 2: reward for upward CoM acceleration [per m/s^2] (the paper: keeps the CoM
    high). Default 0: the CoM height law below does that job; the linear reward only pumps
    the vertical force up, and the CoM then falls back harder (measured: 38 Ns from behind
    holds with w2 = 0 and fails with w2 = 1). ``presets/paper.yaml`` sets 1."""
    symmetry: bool = True
    """Eq. 9 for knee flexion and ankle pitch: the left-right difference may not accelerate
    away from symmetry. EXTENSION: the sign uses the difference predicted
    ``symmetry_lookahead_s`` ahead (angle + rate * lookahead), so a rate difference is
    braked too; 0 is the paper's literal rule."""
    symmetry_lookahead_s: float = 0.1
    min_vertical_force_bw: float = 0.05
    """Eq. 3, no flight: the vertical ground force stays above this many body weights."""
    zmp_margin_m: float = 0.005
    """The support polygon is shrunk by this much [m] so that the ZMP recomputed from the
    exported 30 fps clip (finite differences) stays inside the real soles."""

    # --- EXTENSIONS (METHOD.md: what a literal implementation misses) -------------------
    com_law: str = "soft"
    """``exact``: eq. 1 as an equality (the paper); ``soft``: as a heavily weighted goal
    (``w_com_law``), so planted balance fails only when the ZMP, joint ranges or CoM
    height bound cannot be met (METHOD.md: 44.8/27.7 Ns soft vs 36.3/24.4 exact)."""
    w_com_law: float = 1.0e4
    """Weight of the CoM law residual [per (m/s^2)^2] when ``com_law: soft``."""
    com_damping_per_s: float = 2.0 * math.sqrt(11.6)
    """EXTENSION: CoM velocity feedback d in s_dd = k_s (s - s_ref) - d s_dot [1/s].
    The paper's law is an undamped oscillator (period 1.84 s): a push from behind then
    fails on the swing back to the heel at a third of the paper's impulse. Critical
    damping (2 sqrt(-k_s) = 6.81/s) returns the CoM without overshoot, as the subjects'
    CoM did (fig. 5: acceleration barely depends on velocity, i.e. the human return is
    close to a single approach, not an oscillation)."""
    com_height_kp_per_s2: float = 100.0
    """EXTENSION: CoM height law z_dd = kp (z_ref - z) - kd z_dot [1/s^2]: w2 alone does
    not keep the CoM up (METHOD.md: a 0.29 m drop). Stiff (10 rad/s natural frequency):
    people pushed near the CoM barely change its height; the knees straighten as the back
    bends (fig. 14) instead of the body sinking."""
    com_height_kd_per_s: float = 20.0
    """[1/s], critical for ``com_height_kp_per_s2``."""
    w_com_height: float = 1000.0
    """Weight of the CoM height law residual [per (m/s^2)^2]."""
    max_com_drop_m: float = 0.05
    """EXTENSION: hard bound, the CoM stays within this of its start height [m]."""
    com_brake_mps2: float = 3.0
    """Deceleration assumed available to stop the CoM before its height bound [m/s^2]."""
    max_vertical_force_bw: float = 2.0
    """EXTENSION: the vertical ground force stays below this many body weights: without
    it the QP widens its ZMP margin with 3.6-6.2 body weights (METHOD.md)."""
    friction: float = 0.8
    """EXTENSION: horizontal ground force / vertical <= this (an inscribed 8-sided pyramid,
    :data:`~animtool.balance.pieces.FRICTION_SIDES`; a rubber sole on a dry floor has
    about 0.8-1.0)."""
    posture_kp_per_s2: float = 4.0
    """EXTENSION: posture return, joint accelerations pulled towards
    kp (q_start - q) - kd q_dot [1/s^2], so the body comes back to its start pose."""
    posture_kd_per_s: float = 4.0
    """[1/s], critical for ``posture_kp_per_s2``."""
    w_posture: float = 0.5
    """Weight of the posture-return residual (per joint DOF, times A_theta)."""
    posture_boost: float = 4.0
    """EXTENSION: balance first, posture second. The posture pull is (1 + boost) times
    stronger when the capture point is back near its reference (the body is safe) and
    only 1x while it is away (the body is fighting for balance), so the reaction uses the
    whole body and the return afterwards is brisk. 0 disables it."""
    posture_boost_scale_m: float = 0.03
    """Capture-point distance [m] over which the boost fades out."""
    w_trunk_upright: float = 0.0
    """EXTENSION: weight of the pelvis and trunk's return to upright
    (:class:`~animtool.balance.pieces.TrunkUpright`) [per (rad/s^2)^2]. 0 in quiet-stance
    balance (the hip strategy bends the back, fig. 14); mode 1 after a step takes
    ``step.w_trunk_upright_after_step``."""
    trunk_upright_kp_per_s2: float = 100.0
    """[1/s^2] of that return ..."""
    trunk_upright_kd_per_s: float = 20.0
    """... [1/s] (critical)."""
    trunk_yaw_kd_per_s: float = 0.0
    """EXTENSION: with ``w_trunk_upright`` on, the pelvis's turn about the vertical is
    damped at this rate [1/s] (a third row, ``-kd omega_z``, no stiffness: the heading
    it ends at is free); 0: its yaw is left to the posture return. On a stepped stance the
    step's value holds (``step.balance``, :func:`animtool.stepping.params.step_balance`)."""
    joint_brake_rad_s2: float = 60.0
    """Joint deceleration assumed available to stop before a range limit [rad/s^2]: the
    joint-limit bound lets a joint move only as fast as it can still stop in range."""
    joint_limit_approach_s: float = 0.02
    """EXTENSION: a joint approaches a range limit no faster than its remaining room
    divided by this [s] (0: only the braking law above). That law allows
    ``sqrt(2 brake room)``, whose slope is infinite at the limit: a joint the QP presses
    against its limit bounces on it, its acceleration flipping between the bounds from one
    simulation step to the next (seen in ``push-front-30Ns``'s steps back: the swing hip at
    its 30 deg extension limit, -93 to +128 rad/s^2, and the spine, head, shoulders and
    swing ankle pressed against theirs; the vertical ground force between 0.2 and 2 body
    weights, the 30 fps clip's ZMP 8.7 mm out of the stance foot on one frame). The cap makes
    the last degrees of the approach an exponential one, as the tissues' rising stiffness
    near the end of a joint's range does."""
    max_joint_accel_rad_s2: float = math.inf
    """EXTENSION: no joint accelerates faster than this [rad/s^2] (inf: no bound; the
    step's QP takes the lower of this and ``step.balance``'s)."""
    max_joint_speed_rad_s: float = math.inf
    """EXTENSION: no joint turns faster than this [rad/s] (inf: no bound)."""
    joint_speed_limits_rad_s: dict = field(default_factory=lambda: dict(HUMAN_JOINT_SPEEDS_RAD_S))
    """EXTENSION: per-joint speed bounds [rad/s] (each axis of the named joint; others
    unbounded): a body's joints have top speeds, and without them the QP keeps the ZMP
    in the support by whipping whichever joint is cheapest. Measured on the 120 Ns step
    with the ZMP rows at both ends of each step (``contact_at_step_end``): the spine
    twisted at 11 rad/s and the head at 10.5 rad/s (900 rad/s^2); with those two
    bounded, the elbows and shoulders took over at 15-16 rad/s. Defaults
    (:data:`HUMAN_JOINT_SPEEDS_RAD_S`): spine 3 rad/s (170 deg/s; trunk flexion in trip
    recoveries peaks at about 100-200 deg/s, Grabiner et al. 1993, Pavol et al. 2001),
    head on trunk 5 rad/s, shoulders, elbows and wrists 8 rad/s (460 deg/s, a fast
    reach; arm swings in balance reactions are slower). Mode 1's planted limits barely
    move with them: 41.1 / 28.3 Ns, 41.1 / 28.6 Ns with the bounds at 1000 rad/s."""
    root_angular_speed_rad_s: float = 3.0
    """EXTENSION: the pelvis (the root) turns no faster than this about each of its own
    axes [rad/s], as ``joint_speed_limits_rad_s`` bounds the joints (inf from Python, or a
    large number such as 1000 in a preset, which must be finite: no bound). Without
    it a walker pushed from behind just after heel strike spun its pelvis at 11 rad/s
    about the vertical and 7 rad/s in pitch in the 60 ms before mode 1 gave up (CMU
    16_15, 30 Ns), and at such speeds the one-step integration no longer honours the
    feet's rows (the heel slid 3 mm: ``check`` failed). 3 rad/s (170 deg/s) is the spine's
    bound: trunk angular velocities in trip recoveries peak at about 100-200 deg/s
    (Grabiner et al. 1993, Pavol et al. 2001); the pelvis turns at under 1 rad/s in
    walking. Measured on the walking table (``examples/walk_pushes.py``): still / clean /
    falls of 72 went from 38 / 28 / 32 to 40 / 27 / 30 (at 5 rad/s: 37 / 28 / 34); the
    planted limits are unchanged (41.1 / 28.3 Ns); the standing 150 Ns push, on the edge,
    now falls after three steps (with the older rate: two steps, still)."""
    foot_kp_per_s2: float = 400.0
    """Feet fixed: Baumgarte feedback on foot pose drift [1/s^2] (METHOD.md: without it the
    feet drift 0.6-8.7 mm over 3 s)."""
    foot_kd_per_s: float = 40.0
    """[1/s], critical for ``foot_kp_per_s2``."""
    foot_kd_vertical_per_s: float | None = None
    """[1/s] the same damping for the feet's vertical motion alone (None: ``foot_kd_per_s``);
    the step sets its own feet gains (``step.balance``)."""
    require_com_over_support: bool = True
    """EXTENSION: planted balance is declared lost (a step is needed) when the CoM's ground
    projection leaves the support polygon, even if a QP solution still exists: with the
    CoM law soft, the QP can otherwise keep the ZMP inside for a while with the body
    already falling (seen: CoM 0.4 m behind the heels before the QP gave up). People
    step well before that (Pai & Patton 1997: no CoM velocity is stoppable at the edge)."""
    require_capture_point_in_support: bool = True
    """EXTENSION: planted balance is declared lost (the step is taken now) when the CoM's
    capture point ``xi = c + c_dot / omega`` (``omega = sqrt(g / c_z)``, the linear
    pendulum's) leaves the support polygon. Pai & Patton 1997's region of CoM velocities
    stoppable without a step (about 0.45 body heights/s with the CoM over the heel,
    falling to 0 at the toe) is close to this line: for the default rig the capture point
    at the toe from the heel is 0.83 m/s against their 0.77 m/s. Without it a long push
    keeps the QP feasible while the body gathers speed (120 Ns: the switch came at 0.56 s
    with the CoM at 1.24 m/s, needing a 1.15 m step); with it the step starts at 0.37 s,
    while the push still acts, as people do (Hof 2010: a step needs >= 300 ms, so it must
    start early)."""
    capture_point_margin_m: float = -0.02
    """How far inside the support the capture point must stay [m]; negative: how far
    outside it may go. -2 cm: the trunk and arms' angular momentum moves the centroidal
    moment pivot beyond the ZMP (the hip strategy), so planted balance still holds a
    capture point slightly past the soles. Measured: at 0 the front limit fell from
    28.9 to 25.8 Ns (pushes the QP holds are called lost); at -2 cm both limits are as
    without the check (behind 41.1 Ns, front 28.3 Ns, with and without)."""
    contact_at_step_end: bool = True
    """EXTENSION: the ZMP, vertical-force and friction rows hold at the end of each
    simulation step as well as at its start (:class:`~animtool.balance.pieces.WrenchAtStepEnd`).
    The integrator holds the chosen accelerations over the step while the configuration
    and velocity move on, so the ground wrench drifts; a QP pinned to a support edge at
    each step's start leaves it during the step. Measured on the 120 Ns step (240 Hz):
    RNEA at each step's start equals the QP's ZMP to 1e-9, but the ZMP recomputed from
    the clip's own frames (the second difference averages two steps) was up to 25 cm
    outside in the late swing, with the vertical force at 100 N. Both ends inside make the
    whole step inside (the wrench is close to linear over 4 ms). The planted limits leaned
    on that drift a little: 42.0 / 28.9 Ns without these rows, 41.1 / 28.3 Ns with them
    (``animtool threshold --from behind|front``)."""
    root_regularization: float = 1e-4
    """Tiny weight on the root's accelerations so the QP's Hessian is positive definite."""

    def effort_weight(self, joint: str) -> float:
        return float(self.effort_weights.get(joint, 1.0))

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


COM_LAWS = ("soft", "exact")

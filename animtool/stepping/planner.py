"""Planning a step at the switch from mode 1: which foot, where, and whether it can save the fall.

Problem
    At the frame where the planted QP became infeasible the body has a CoM position and
    velocity (continuous from mode 1), a ZMP on the edge of the two-foot support and a
    push that may still be acting. A step must pick the swing foot, the pendulum's
    pivot on the stance foot, the landing point, and predict whether the body stops.

Strategy (paper sec. 3.4.1-3.4.2, with the choices an implementation has to make)
    * CoP and pivot: the ZMP at the switch, moved ``pivot_inset_m`` inside the stance
      sole, is where the pendulum leans from (the ZMP stays put as the other foot
      unloads). The pendulum's leg pivots at the stance ankle: eq. 16's ``k_a`` is 0,
      and the ankle torque that keeps the CoP ahead of the ankle (at the front of the
      foot, where it was) is the foot's: the ground force acts from the CoP through the
      CoM (:func:`animtool.stepping.ipm.simulate_ipm`'s ``cop_m``) and the leg keeps its
      length (the CoM moves on a sphere about the ankle, which a straight leg can follow).
      ``theta`` is the lean of the CoP -> CoM line.
    * Swing (eq. 16) from the switch state for ``t_step_s``; the leg's length follows a
      quintic from its actual length and rate to ``fraction * length`` at touchdown
      (zero rate and acceleration at both ends), the largest fraction tried first
      (least knee bend, 1 = eq. 16's rigid leg; the sinking may not exceed
      ``max_sink_mps2``). Touchdown is ``t_step_s`` after lift-off.
    * Landing: the landing leg (CoM -> landing point) at ``alpha_c = leg_ratio *
      theta_c`` on the far side of the vertical, in the direction the body leans: the
      landing point (the swing sole's origin, under the ankle) is
      ``c_h + u z_c tan(alpha_c)``, the foot flat with its lift-off heading. In flight
      the runner recomputes it from the CoM's actual state (``retarget_*``).
    * Each candidate is checked twice: fig. 10's IK (:class:`~animtool.stepping.ik.LowerBodyIK`)
      must reach the touchdown pose, then the step is rolled out with the generator's
      own mode 2 (:class:`~animtool.stepping.runner.StepRunner`) to touchdown: the QP
      must keep the ZMP in the stance foot all the way, the sole must touch down flat
      (``landing_tolerance_m``) near its point, the CoM stay near the pendulum's path.
    * Support (eq. 17), from the state the rollout reaches: the landing leg is a spring
      (``k_b``, rest length the touchdown CoM-landing distance, plus the documented
      damper) that takes the impact until the CoM stops sinking (or stops moving along
      the step); then mode 1 takes over on the new support and stops the rest. One step
      cannot save the fall (the plan says ``fell``, with the time and the reason) when
      no candidate passes, when the CoM's ground point leaves the new support, or when
      at the hand-back the CoM's capture point (``c + c_dot / omega``, ``omega =
      sqrt(g / z)``: where the ZMP would have to go to stop it) lies outside the new
      support (less ``capture_margin_m``).

Which foot steps (``foot: auto``)
    Both feet are planned and rolled out; the swing foot is the one whose step is
    possible, preferring the one needing the least knee bend, then the one carrying less
    load at the switch (farther from the ZMP: it lifts without the ZMP having to move),
    then the right foot. A push from behind or the front (both feet equally loaded, the
    same step either way) steps with the right foot; a push from the side steps with
    whichever foot can reach the landing point on the side the body falls to: the foot
    on that side sideways, or the other one crossing over, whichever is possible (the
    rule does not check that the legs do not collide in a crossover). When no foot's
    leg-ratio step is possible, both are planned again with the capture-point landing
    (``StepParams.capture_fallback``), which keeps each foot on its own side of the
    stance foot (:func:`own_side`). A walker in double support, and every step after the
    first, plans the trailing foot first (``prefer``): it steps if its step is possible,
    else the other foot does if its is (a walker pushed sideways towards the foot that
    just landed sets that foot out again: the trailing foot, kept on its own side, could
    only step beside it; CMU 05_01 from the left after heel strike side-steps twice with
    the right foot and stops), and when neither is, the trailing foot steps.

Units: metres, seconds, radians; world frame (x forward, y left, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..balance.frame import (SUPPORT_HEIGHT_M, FootDown, convex_hull_ccw, polygon_edges, signed_distance_inside,
                             sole_outline_local, sole_points_world, toe_extension_rad)
from ..conventions import yaw_only
from .ik import StanceRef, toe_point
from .ipm import IpmPath, LegProfile, simulate_ipm, tilt_direction
from .params import StepParams
from .swing import SwingPath, swing_path


# ------------------------------------------------------------------------ sole geometry
HEEL_STRIKE_MAX_RAD = math.radians(30.0)
"""A stance foot on its heel, tilted toes-up by less than this [rad] (30 deg), is taken
as coming down flat (:func:`foot_flat`, :func:`heel_down`); tilted more, it is still
landing. The retargeted CMU walks' feet at heel strike are tilted 9-23 deg (median 19,
20 heel strikes on the three clips at 120 fps); at 20 deg (session 10) half of them
stayed on their heel: "before toe-off - 50 ms" takes over 33 ms after the leading foot's
heel strike, tilted 20-22 deg, and a step's stance held on its heel has no forward edge
to roll over (07_03's 30 Ns pushes from behind and the right fell there). Since the toes
bend (session 12) the retargeted feet are tilted 2.5-19.6 deg at the heel-strike frame
(30 fps) and up to 23 deg the frame before it (CMU 16_15: coming down flat at 20 deg it
slides on its heel edge and fails ``check``, ``tests/test_walking.py``)."""


def foot_flat(rig, foot: str, oMsole, flat_roll_rad: float):
    """The stance sole's placement for a step taken over from a walk: a foot on its heel
    (tilted toes-up by more than ``flat_roll_rad``, less than :data:`HEEL_STRIKE_MAX_RAD`)
    comes down flat (foot-flat follows heel strike within 50-80 ms in walking): its level
    placement on the floor, its heading kept; any other placement as it is. A heel-only
    support has no edge the body can roll forward over: rolling "over" the inner side of
    the heel strip drove the forefoot 20 cm into the floor (a side push just after heel
    strike, ``check``: "sole 198 mm below the floor")."""
    if not (flat_roll_rad < sole_tilt(oMsole) < HEEL_STRIKE_MAX_RAD):
        return oMsole
    if low_edge_ahead(rig, foot, oMsole):
        return oMsole  # on the toes or an edge: a roll
    return level_on_the_floor(oMsole)


FOOT_DOWN_RATE_RAD_S = 4.0
"""A held foot on its heel comes down flat at this mean rate [rad/s] (:func:`heel_down`):
foot-flat follows heel strike by 50-100 ms in walking, the foot turning about 20 deg."""
FOOT_DOWN_MIN_S = 0.05
"""... taking at least this long [s]."""
HEEL_UP_MAX_RAD = math.radians(6.0)
"""A held foot on its toe with its heel up less than this [rad] comes down flat too
(:func:`heel_down`): at mid-stance people stand on a flat foot, and the retargeted
walks' heels rise early (the rig's rigid plate, see the README's retargeting section:
CMU 16_15's stance heel is 10 mm up, 2 deg, at mid-stance; 05_01's 5-10 deg). More
than this it is heel-off: the foot stays on its toe."""


def heel_down(rig, ref, t0_s: float):
    """``ref`` (a :class:`~animtool.balance.frame.FootRef` held where a walk left it) set
    to come down flat from ``t0_s`` if it is on its heel (:func:`foot_flat`'s test) or
    on its toe with its heel up less than :data:`HEEL_UP_MAX_RAD`, and not already
    supporting all over (its sole rises more than ``SUPPORT_HEIGHT_M`` from its lowest
    point): turning about its low edge by its tilt, the edge only lowered onto the floor
    (a retargeted landing foot hovers a few mm; on it the foot "came down" 4.5 mm up
    and its rolled toe slid 1.5 mm in ``check``), over ``tilt / FOOT_DOWN_RATE_RAD_S``
    (at least :data:`FOOT_DOWN_MIN_S`) with a minimum-jerk ramp.
    Held on an edge it would support only along that edge. Returns ``ref``."""
    M = ref.oMref
    tilt = sole_tilt(M)
    if not on_an_edge(rig, ref.name, M) or tilt >= _flat_max(rig, ref.name, M):
        return ref
    pts = sole_points_world(rig, ref.name, M)
    low = pts[:, 2] <= pts[:, 2].min() + 1e-3
    n = M.rotation[:, 2]
    axis = np.cross(n, np.array([0.0, 0.0, 1.0]))
    axis /= np.linalg.norm(axis)
    pivot = pts[low].mean(axis=0) if not on_its_toes(rig, ref.name, M) else ball_line(rig, ref.name, M).mean(axis=0)
    ref.down = FootDown(oM0=M.copy(), pivot_m=pivot, axis=axis, angle_rad=tilt, t0_s=float(t0_s),
                        duration_s=max(FOOT_DOWN_MIN_S, tilt / FOOT_DOWN_RATE_RAD_S), drop_m=float(pivot[2]))
    return ref


def _flat_max(rig, foot: str, oMsole) -> float:
    """The tilt [rad] below which a held foot is taken as coming down flat: on its toe
    :data:`HEEL_UP_MAX_RAD`, on its heel :data:`HEEL_STRIKE_MAX_RAD`."""
    return HEEL_UP_MAX_RAD if low_edge_ahead(rig, foot, oMsole) else HEEL_STRIKE_MAX_RAD


def low_edge_ahead(rig, foot: str, oMsole) -> bool:
    """Whether a tilted sole's lowest outline points (within 1 mm of the lowest) lie, on
    average, at or ahead of the outline's middle along the foot: the foot stands on its
    toe (or a side edge), not on its heel."""
    pts = sole_points_world(rig, foot, oMsole)
    x = sole_outline_local(rig.segment(foot))[0][:, 0]
    low = pts[:, 2] <= pts[:, 2].min() + 1e-3
    return float(np.mean(x[low])) >= float(np.mean(x))


def sole_tilt(oMsole) -> float:
    """The sole's tilt from level [rad] (the angle of its normal from the vertical)."""
    return math.acos(float(np.clip(oMsole.rotation[2, 2], -1.0, 1.0)))


def level_on_the_floor(oMsole):
    """The sole placement brought level onto the floor: its heading kept, z = 0 (pin.SE3)."""
    import pinocchio as pin

    t = oMsole.translation
    return pin.SE3(yaw_only(oMsole.rotation), np.array([t[0], t[1], 0.0]))


def contact_polygon(rig, foot: str, oMsole, *, flat_roll_rad: float, strip_m: float) -> np.ndarray:
    """The part of a foot's sole that supports (ccw, (n, 2)): the whole outline when the
    foot is flat (tilted less than ``flat_roll_rad``), else a strip ``strip_m`` deep
    along its lowest edge (the foot rolled over that edge)."""
    pts = sole_points_world(rig, foot, oMsole)
    if sole_tilt(oMsole) < flat_roll_rad:
        return convex_hull_ccw(pts[:, :2])
    low = pts[:, 2] <= pts[:, 2].min() + 1e-3
    edge = pts[low, :2]
    c = pts[:, :2].mean(axis=0)
    if len(edge) == 1:
        edge = np.vstack([edge, edge])
    d = edge.mean(axis=0) - c
    n = -d / max(float(np.linalg.norm(d)), 1e-9)  # inwards
    return convex_hull_ccw(np.vstack([edge, edge + strip_m * n]))


def _clip_halfplanes(edges: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The convex polygon ``start`` ((n, 2), ccw) cut by the half-planes
    ``a x + b y + c >= 0`` (rows of ``edges``); (0, 2) when nothing is left."""
    poly = np.asarray(start, dtype=float)
    for a, b, c in edges:
        if len(poly) == 0:
            break
        d = poly @ np.array([a, b]) + c
        out = []
        for i in range(len(poly)):
            j = (i + 1) % len(poly)
            if d[i] >= 0.0:
                out.append(poly[i])
            if (d[i] >= 0.0) != (d[j] >= 0.0):
                t = d[i] / (d[i] - d[j])
                out.append(poly[i] + t * (poly[j] - poly[i]))
        poly = np.array(out).reshape(-1, 2)
    return poly


def _nearest_in_polygon(poly: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the convex polygon ``poly`` ((n, 2), ccw) nearest to ``p``."""
    if len(poly) == 1:
        return poly[0].copy()
    edges = polygon_edges(poly).reshape(-1, 3)
    if len(edges) >= 3 and signed_distance_inside(edges, p) >= 0.0:
        return p.copy()
    best, best_d = poly[0].copy(), math.inf
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ab = b - a
        t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-18), 0.0, 1.0))
        x = a + t * ab
        dd = float((x - p) @ (x - p))
        if dd < best_d:
            best, best_d = x, dd
    return best


def nearest_inside(hull_ccw: np.ndarray, p_xy: np.ndarray, inset_m: float) -> np.ndarray:
    """The point of the polygon shrunk by ``inset_m`` nearest to ``p_xy`` (2-D), exactly.

    A polygon narrower than twice the inset (a tandem stance after a side step: the two
    feet one before the other) has nothing left when shrunk by it: the inset is then half
    the largest that leaves something (found by bisection). (The largest itself leaves a
    point or a sliver where the polygon is widest, at one of the feet: on a stance 1.2 m
    long the CoM was sent 30 cm along it and the body bent over; at half of it the
    shrunk polygon is a strip along the stance's middle and the point stays across from
    ``p_xy``.) Where the CoM comes to rest after a step (``StepParams.rest_inset_m``):
    :func:`project_into`'s cyclic projections stop wherever their last pass left them
    when the set is empty or a thin sliver, and sent the CoM to rest 3 mm inside the
    support's edge, which it slid out of 1.4 s later (CMU 16_15 pushed from the right
    after heel strike, 30 Ns; with the exact point it still falls there, the CoM leaving
    the stance before it reaches the point: the walking table is neutral to this change,
    one push flipping between still and a fall)."""
    hull = np.asarray(hull_ccw, dtype=float)
    edges = polygon_edges(hull)
    p0 = np.asarray(p_xy, dtype=float)[:2].copy()

    def shrunk(inset: float) -> np.ndarray:
        e = edges.copy()
        e[:, 2] -= inset
        return _clip_halfplanes(e, hull)

    poly = shrunk(float(inset_m))
    if len(poly) == 0:
        lo, hi = 0.0, float(inset_m)  # the largest inset that leaves a polygon
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if len(shrunk(mid)) else (lo, mid)
        poly = shrunk(0.5 * lo)
        if len(poly) == 0:
            poly = hull
    return _nearest_in_polygon(poly, p0)


def project_into(hull_ccw: np.ndarray, p_xy: np.ndarray, inset_m: float) -> np.ndarray:
    """A point of the polygon shrunk by ``inset_m`` near ``p_xy`` (2-D): cyclic
    projections onto the violated half-planes (the nearest point when one edge is
    violated; near a corner, a point inside but not always the nearest; see
    :func:`nearest_inside` for the exact one). The step's CoP and pivot use it."""
    edges = polygon_edges(hull_ccw)
    shrunk = edges.copy()
    shrunk[:, 2] -= inset_m
    p = np.asarray(p_xy, dtype=float)[:2].copy()
    for _ in range(50):  # cyclic projections onto the violated half-planes (convex set)
        d = shrunk[:, 0] * p[0] + shrunk[:, 1] * p[1] + shrunk[:, 2]
        i = int(np.argmin(d))
        if d[i] >= -1e-12:
            break
        p = p - d[i] * shrunk[i, :2]
    return p


def roll_edge(hull_ccw: np.ndarray, fall_dir_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sole edge the body falls over (its outward normal closest to the fall
    direction) as (point [m], unit axis): positive rotation about the axis lifts the
    rest of the foot."""
    edges = polygon_edges(hull_ccw)
    u = np.asarray(fall_dir_xy, dtype=float)[:2]
    i = int(np.argmin(edges[:, 0] * u[0] + edges[:, 1] * u[1]))  # inward normal most against u
    n = np.array([edges[i, 0], edges[i, 1], 0.0])  # inward normal
    axis = np.cross(n, [0.0, 0.0, 1.0])
    p0 = hull_ccw[i]
    return np.array([p0[0], p0[1], 0.0]), axis / np.linalg.norm(axis)


def on_an_edge(rig, foot: str, oMsole) -> bool:
    """Whether a sole stands on an edge: it rises more than ``SUPPORT_HEIGHT_M`` from its
    lowest point (a foot landed 0.4 deg off level, 2 mm, is flat: taken as standing on
    an edge it rolled about the wrong one and drove its toe 32 mm into the floor)."""
    return float(np.ptp(sole_points_world(rig, foot, oMsole)[:, 2])) > SUPPORT_HEIGHT_M


TOES_BENT_RAD = 1e-3
"""Toes extended more than this [rad] (:func:`~animtool.balance.frame.toe_extension_rad`)
make the ball line the edge a foot stands and rolls on."""


def ball_line(rig, foot: str, oMsole) -> np.ndarray | None:
    """(2, 3) the ends of a foot's ball line (where its outline crosses x = ``ball_x_m``)
    in the world, or None for a rigid sole."""
    seg = rig.segment(foot)
    P, toe = sole_outline_local(seg)
    if not toe.any():
        return None
    on = np.isclose(P[:, 0], seg.ball_x_m, atol=1e-9)
    ends = P[on]
    ends = ends[[int(np.argmin(ends[:, 1])), int(np.argmax(ends[:, 1]))]]
    R, p = np.asarray(oMsole.rotation), np.asarray(oMsole.translation)
    return ends @ R.T + p


ROLLS_FORWARD_COS = math.cos(math.radians(60.0))
"""A roll edge whose axis is within 60 deg of the foot's lateral axis (the front edge or
a front corner's) rolls the foot forward, over its ball line where its toes bend."""


def lateral_axis(R: np.ndarray) -> np.ndarray:
    """The horizontal unit axis along a sole's y (its left) for its world rotation ``R``:
    a roll about it lifts the heel (the ball line's axis)."""
    y = np.array([R[0, 1], R[1, 1], 0.0])
    return y / max(float(np.linalg.norm(y)), 1e-9)


def rolls_forward(axis: np.ndarray, R: np.ndarray) -> bool:
    """Whether a roll about the horizontal ``axis`` lifts the heel of a sole with world
    rotation ``R`` (see :data:`ROLLS_FORWARD_COS`)."""
    return float(np.asarray(axis) @ lateral_axis(R)) > ROLLS_FORWARD_COS


def on_its_toes(rig, foot: str, oMsole) -> bool:
    """Whether a foot stands on its bent toes (the ball line the lowest of its hind part)."""
    return toe_extension_rad(rig.segment(foot), np.asarray(oMsole.rotation)) > TOES_BENT_RAD


def toe_roll_edge(rig, foot: str, oMsole, e0: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A foot whose toes bend rolls forward about its ball line, not its toe tip: the edge
    ``(e0, axis)`` :func:`roll_edge` picked moved back to the ball line when it faces
    forward (its axis within 60 deg of the foot's lateral axis: the front edge or a front
    corner's) and its point is ahead of the ball, else unchanged. (Rolled about the
    toes' front-left corner, a foot's toes, bent level by its pitch, rose 10 mm off the
    floor as it rolled: CMU 05_01 pushed from behind at mid-stance, 120 Ns.)"""
    ends = ball_line(rig, foot, oMsole)
    if ends is None:
        return e0, axis
    R = np.asarray(oMsole.rotation)
    y = lateral_axis(R)
    x = np.cross(y, [0.0, 0.0, 1.0])  # forward along the foot, horizontal
    mid = ends.mean(axis=0)
    if not rolls_forward(axis, R) or float((np.asarray(e0) - mid)[:2] @ x[:2]) <= 0.0:
        return e0, axis
    return np.array([mid[0], mid[1], 0.0]), y


def toe_roll_line(rig, foot: str, oMsole) -> tuple[np.ndarray, np.ndarray]:
    """The line a foot on its bent toes rolls about [m, world]: its ball line itself, along
    the sole's own lateral axis (tilted with the foot, not its horizontal projection),
    through the line's middle raised or lowered so the lowest toe point comes onto the
    floor; the axis oriented so a positive roll lifts the heel. The toes are bent level
    along the foot (:func:`~animtool.balance.frame.toe_extension_rad`), so a roll about the
    ball line leaves every toe point where it is. About the horizontal axis through the
    line's middle at the floor (up to session 19), a foot taken over on its toes tilted
    sideways (the mocap's, CMU 07_03 after heel strike: its toe corners 0.5 mm under and
    7.8 mm over the floor) swung its low corner along the floor as it rolled, 2.85 mm from
    27 to 48 deg, and pushed it 2.4 mm under.

    A ball line level across within :data:`TOE_LINE_LEVEL_M` keeps that horizontal axis
    through its middle at the floor: its error there is under 0.4 mm over a 50 deg roll
    (`check` allows 1 mm of slide), and on the one level case of the walking table whose
    outcome the tilted line changed (CMU 16_15 mid-stance, 30 Ns from behind: the line
    0.03 mm up, its axis 0.06 deg off horizontal) that much turned a recovery by a
    strategy into a fall (README, "Landings that bounced")."""
    ends = ball_line(rig, foot, oMsole)
    R = np.asarray(oMsole.rotation)
    mid = ends.mean(axis=0)
    if abs(float(ends[1, 2] - ends[0, 2])) < TOE_LINE_LEVEL_M:
        return np.array([mid[0], mid[1], 0.0]), lateral_axis(R)
    seg = rig.segment(foot)
    P, toe = sole_outline_local(seg)
    on = toe | np.isclose(P[:, 0], seg.ball_x_m, atol=1e-9)
    z_low = float(sole_points_world(rig, foot, oMsole)[on, 2].min())
    return mid - np.array([0.0, 0.0, z_low]), R[:, 1] / np.linalg.norm(R[:, 1])


TOE_LINE_LEVEL_M = 0.001
"""A foot on its toes whose ball line's ends are within this of the same height [m]
(0.6 deg across this rig's 9 cm ball line) rolls about the horizontal axis through the
line's middle (:func:`toe_roll_line`)."""


def standing_edge(rig, foot: str, oMsole) -> tuple[np.ndarray, np.ndarray]:
    """The edge a tilted sole stands on, as :func:`roll_edge` gives it (point on the floor
    [m], or a toe line's, :func:`toe_roll_line`; unit axis; positive rotation lifts the
    rest of the foot): through its lowest
    outline points (within 1 mm of the lowest), across the way to the outline's middle.
    A foot taken over on its toe can roll only about its toe: :func:`roll_edge` on its
    toe strip picked a side of the 2 cm strip for a sideways fall, and the rolled
    support became the whole side of the foot, heel and all, 5 cm in the air.
    On its bent toes it rolls about its ball line (:func:`toe_roll_line`)."""
    if on_its_toes(rig, foot, oMsole):
        return toe_roll_line(rig, foot, oMsole)
    pts = sole_points_world(rig, foot, oMsole)
    low = pts[pts[:, 2] <= pts[:, 2].min() + 1e-3][:, :2]
    e = low.mean(axis=0)
    mid = pts[:, :2].mean(axis=0) - e  # towards the foot's middle
    d = low[-1] - low[0] if len(low) > 1 else np.zeros(2)
    if np.linalg.norm(d) > 1e-6:  # along the edge line, the foot on its left (n = z x axis inwards)
        axis = d / np.linalg.norm(d)
        if axis[0] * mid[1] - axis[1] * mid[0] < 0.0:
            axis = -axis
    else:  # a corner: across the way to the middle
        n = mid / max(float(np.linalg.norm(mid)), 1e-9)
        axis = np.array([n[1], -n[0]])
    return np.array([e[0], e[1], 0.0]), np.array([axis[0], axis[1], 0.0])


# ------------------------------------------------------------------------------- the plan
@dataclass
class StepPlan:
    """A planned step (or the reason it cannot save the fall).

    Attributes:
        swing, stance: foot names. rule: why this foot.
        t_liftoff_s, t_touchdown_s: [s]. pivot_m: the stance pivot [m].
        stance_ref: the stance sole reference (with its roll edge).
        leg_fraction: the stance leg's length at touchdown over its length at lift-off.
        swing_ipm: eq. 16 from lift-off to touchdown; support_ipm: eq. 17 from touchdown
            to the hand-back (None when the step is not possible).
        landing_m: the swing sole's landing point [m]; oMlanding: its placement (pin.SE3).
        theta_c_rad, alpha_c_rad: planned tilt and leg opening at touchdown.
        swing_path: the B-spline. t_handback_s: back to mode 1 [s].
        outcome: ``step`` or ``fell``; fall_time_s, reason: when and why it fails.
        tried: one line per candidate foot (for the report).
    """

    swing: str
    stance: str
    rule: str
    t_liftoff_s: float
    t_touchdown_s: float
    pivot_m: np.ndarray
    stance_ref: StanceRef
    leg_fraction: float = 1.0
    swing_ipm: IpmPath | None = None
    support_ipm: IpmPath | None = None
    landing_m: np.ndarray | None = None
    oMlanding: object = None
    theta_c_rad: float = math.nan
    alpha_c_rad: float = math.nan
    swing_path: SwingPath | None = None
    t_handback_s: float | None = None
    outcome: str = "step"
    fall_time_s: float | None = None
    reason: str | None = None
    tried: list[str] = field(default_factory=list)
    new_support_xy: np.ndarray | None = None
    ankle_m: np.ndarray | None = None
    """The stance ankle: the pendulum leg's pivot (the CoP, ``pivot_m``, is where it leans from)."""
    capture_point_m: np.ndarray | None = None
    leg_profile: LegProfile | None = None
    planned_landing_m: np.ndarray | None = None
    """The landing point the step ended up aiming at (after the in-flight correction)."""
    attempts: list = field(default_factory=list)
    """(leg fraction, why it failed or None) for each fraction tried."""

    tilt_pivot_m: np.ndarray | None = None
    """The stance leg's fulcrum the body tilt theta_c is measured from (``StepParams.tilt_from``)."""
    side_m: np.ndarray | None = None
    """The swing sole's horizontal offset from the CoM at the switch (the step keeps its
    part across the fall direction)."""
    pelvis_R: np.ndarray | None = None
    """The pelvis orientation the step aims for (upright; turned into the step by
    ``StepParams.pelvis_step_yaw_rad``), or None: upright with the switch's heading."""
    landed_sole_xy: np.ndarray | None = None
    """The landed sole's outline on the floor at touchdown [m] (the runner sets it)."""
    landing_rule: str = "leg_ratio"
    """How the landing point is chosen (:func:`plan_landing`): ``leg_ratio`` or ``capture``."""
    late_touchdown_s: float = 0.0
    """How long past ``t_touchdown_s`` the foot may take to reach the floor [s] (0: it is
    set down at the planned time; ``StepParams.max_late_touchdown_s`` when no candidate
    could land on time)."""
    tolerance_note: str | None = None
    """Set when no candidate met every rollout tolerance and the nearest miss was taken
    (``StepParams.rollout_slack``): which tolerance and by how much."""
    failed_swing: "StepPlan | None" = None
    """An impossible step (``outcome`` ``fell`` at the switch): the rigid leg's candidate as
    planned, runnable, when its rollout's QP ran (it lost the ZMP, or the swing reached
    its touchdown and the landing failed a tolerance; not a swing that drags), else None."""
    failed_swing_lost_s: float | None = None
    """How far that rollout's QP ran [s] (the start of its failing simulation step, or the end
    of the rollout)."""
    reach_m: float | None = None
    """The farthest the landing point may lie from the CoM's floor point at touchdown [m],
    which the in-flight correction keeps to: set when the rule's point was out of the
    legs' reach (:func:`_clamp_to_reach`) or for a capture-point step (its planned
    distance plus :data:`REACH_SLACK_M`), else None."""

    @property
    def possible(self) -> bool:
        return self.outcome == "step"


AIRBORNE_HEIGHT_M = 0.01
"""A swing foot whose sole is all higher than this [m] at the switch is in the air (a
walk's swing taken over): its path starts with the toe's velocity."""


def airborne_toe_velocity(rig, foot: str, q: np.ndarray, v: np.ndarray, toe_local: np.ndarray):
    """The swing toe's world velocity [m/s] when ``foot`` is in the air at ``(q, v)``
    (every sole point above :data:`AIRBORNE_HEIGHT_M`), else None (it lifts off the floor)."""
    import pinocchio as pin

    model = rig.model
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    fid = rig.sole_frame(foot)
    M = data.oMf[fid]
    if float(sole_points_world(rig, foot, M)[:, 2].min()) <= AIRBORNE_HEIGHT_M:
        return None
    vel = pin.getFrameVelocity(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    r = M.rotation @ np.asarray(toe_local, dtype=float)
    return np.asarray(vel.linear) + np.cross(np.asarray(vel.angular), r)


SWING_FORCE_ROOM_BW = 0.1
"""The swing pendulum's force floor sits this many body weights above the QP's bound
[-]: a path on the bound itself leaves the QP no room to correct a CoM error downwards."""


def swing_min_vertical_N(params: StepParams, mass_kg: float) -> float | None:
    """The swing pendulum's least vertical stance force [N]: the step QP's bound
    (``min_vertical_force_bw``) when ``swing_force_floor`` is on, else None (eq. 16)."""
    return (params.min_vertical_force_bw + SWING_FORCE_ROOM_BW) * mass_kg * 9.81 if params.swing_force_floor else None


def _pelvis_offsets(rig, q: np.ndarray):
    import pinocchio as pin

    data = rig.model.createData()
    pin.framesForwardKinematics(rig.model, data, q)
    return data


def plan_step(rig, params: StepParams, *, t_s: float, q: np.ndarray, v: np.ndarray, zmp_m: np.ndarray, push,
              mass_kg: float, dt_s: float, q_ref: np.ndarray, balance, solver: str = "qpoases",
              landing_rule: str = "leg_ratio", prefer: str | None = None, held: dict | None = None) -> StepPlan:
    """Plan the step from the switch state ``(t_s, q, v)`` with the last planted ZMP.

    ``held``: {foot: pin.SE3} where a foot that has just landed is held (its reference on
    the floor): the stance's placement instead of where the foot is now when that foot is
    flat and still more than :data:`STANCE_ON_FLOOR_M` up (:func:`_plan_one`).

    ``landing_rule``: ``leg_ratio`` (the paper's, the first step) or ``capture`` (a later
    step: the sole's centre on the capture point at touchdown, :func:`capture_landing`).

    ``prefer``: with ``params.foot`` ``auto``, the foot planned first (a walker's trailing
    foot, about to swing; the trailing foot after a step): it steps if its step is
    possible; if not, the other foot is planned as well and the usual choice is made
    among both (a foot whose step stops the body over one whose does not; when neither
    does, ``prefer`` still steps).

    ``q_ref``: the posture-return target; ``balance``: mode 1's parameters (the step's QP
    uses them); ``solver``: the QP solver (each candidate is rolled out to touchdown)."""
    feet = [f.name for f in rig.feet]
    if params.foot != "auto":
        if params.foot not in ("left", "right"):
            raise ValueError(params.foot)
        want = next(f for f in feet if f.lower().startswith(params.foot))
        rounds = [[want]]
    elif prefer is not None and prefer in feet and len(feet) > 1:
        rounds = [[prefer], [f for f in feet if f != prefer]]
    else:
        rounds = [list(feet)]
    import pinocchio as pin

    data = rig.model.createData()
    pin.framesForwardKinematics(rig.model, data, q)
    load = {f: float(np.linalg.norm(data.oMf[rig.sole_frame(f)].translation[:2] - np.asarray(zmp_m)[:2]))
            for f in feet}

    def plan_feet(swings):
        """(plans, report lines, the possible ones) for these swing feet: the landing
        rule's, then the capture fallback's when none is possible."""
        plans = []
        for swing in swings:
            stance = next(f for f in feet if f != swing) if len(feet) > 1 else swing
            plans.append(_plan_one(rig, params, t_s=t_s, q=q, v=v, zmp_m=zmp_m, push=push, mass_kg=mass_kg,
                                   dt_s=dt_s, swing=swing, stance=stance, q_ref=q_ref, balance=balance,
                                   solver=solver, landing_rule=landing_rule, held=held))
        tried = [f"{p.swing}: " + (f"possible, leg fraction {p.leg_fraction:.2f}" if p.possible else p.reason)
                 for p in plans]
        ok = [p for p in plans if p.possible]
        if not ok and landing_rule == "leg_ratio" and params.capture_fallback:
            # no leg-ratio step works: the capture-point rule (StepParams.capture_fallback)
            more = [_plan_one(rig, params, t_s=t_s, q=q, v=v, zmp_m=zmp_m, push=push, mass_kg=mass_kg, dt_s=dt_s,
                              swing=p.swing, stance=p.stance, q_ref=q_ref, balance=balance, solver=solver,
                              landing_rule="capture", held=held) for p in plans]
            tried += [f"{p.swing} (capture-point landing): " +
                      (f"possible, leg fraction {p.leg_fraction:.2f}" if p.possible else p.reason) for p in more]
            ok = [p for p in more if p.possible]
            plans = plans + more
        return plans, tried, ok

    plans, tried, ok = plan_feet(rounds[0])
    first_round = list(plans)
    if not ok and len(rounds) > 1:
        more, more_tried, ok = plan_feet(rounds[1])
        plans, tried = plans + more, tried + more_tried
    if ok:
        # least knee bend, then the less loaded foot (farther from the ZMP), then the right foot
        ok.sort(key=lambda p: (-round(p.leg_fraction, 2), -round(load[p.swing], 2),
                               0 if p.swing.lower().startswith("right") else 1))
        best = ok[0]
        preferring = len(rounds) > 1
        if preferring and best.swing == prefer:
            best.rule = f"{best.swing} steps first (the trailing foot) and its step is possible"
        elif preferring:
            best.rule = f"{prefer}'s step cannot stop the body; {best.swing}'s can"
        elif len(ok) > 1:
            best.rule = ("both feet could step; " + best.swing + " needs the least knee bend" if
                         round(ok[0].leg_fraction, 2) != round(ok[1].leg_fraction, 2) else
                         "both feet could step; " + best.swing + (" carries less load" if
                         round(load[ok[0].swing], 2) != round(load[ok[1].swing], 2) else " by default"))
        else:
            best.rule = (f"{best.swing} is the only foot whose step is possible" if len(plans) > 1
                         else f"{best.swing} asked for (step.foot)")
    else:
        # no step saves the fall: report the latest-failing candidate (of the preferred foot's)
        pool = first_round if len(rounds) > 1 else plans
        pool.sort(key=lambda p: -(p.fall_time_s or t_s))
        best = pool[0]
        best.rule = "no foot's step can stop the body"
    best.tried = tried
    return best


STANCE_ON_FLOOR_M = 0.002
"""A just-landed flat sole whose lowest point is higher than this [m] is not yet on the
floor: a step begun then takes it where the landing holds it (:func:`_plan_one`). 2 mm:
the audit's depth limit, the other way."""


def _plan_one(rig, params: StepParams, *, t_s, q, v, zmp_m, push, mass_kg, dt_s, swing, stance, q_ref,
              balance, solver, landing_rule: str = "leg_ratio", held: dict | None = None) -> StepPlan:
    import copy

    import pinocchio as pin

    model = rig.model
    data = model.createData()
    pin.centerOfMass(model, data, q, v)
    c0, cv0 = np.array(data.com[0]), np.array(data.vcom[0])
    pin.framesForwardKinematics(model, data, q)
    # a stance that has just landed flat is held where its landing holds it, on the floor
    # (its sole may still be settling from up to landing_tolerance_m: a step begun 4 ms
    # after touchdown held a sole 9.4 mm up through the whole next step and rolled it onto
    # its toes in the air; `check` saw the ZMP 87 mm outside the part of it on the floor).
    # One landed on its heel or an edge comes down as at a takeover (foot_flat, heel_down);
    # one within STANCE_ON_FLOOR_M of the floor is on it (moving the fig. 16 walker's
    # landed sole, 1 mm up and 0.1 deg off level, to the floor changed its second step
    # and it fell: the table's outcomes turn on millimetres, see the README).
    oM_now = data.oMf[rig.sole_frame(stance)].copy()
    if (held and stance in held and not on_an_edge(rig, stance, oM_now)
            and float(sole_points_world(rig, stance, oM_now)[:, 2].min()) > STANCE_ON_FLOOR_M):
        oM_now = held[stance].copy()
    oMst = foot_flat(rig, stance, oM_now, params.flat_roll_rad)
    data0 = pin.Data(model)  # placements at the switch, kept (the pelvis's turn into the step)
    pin.framesForwardKinematics(model, data0, q)
    oMsw0 = data.oMf[rig.sole_frame(swing)].copy()
    hull = contact_polygon(rig, stance, oMst, flat_roll_rad=params.flat_roll_rad, strip_m=params.edge_strip_m)
    ankle = oMst.act(np.array([0.0, 0.0, -rig.segment(stance).sole_z_m]))  # the leg's pivot
    # the CoP: where the pendulum leans from. A later step (the trailing foot, after a
    # double support whose ZMP sat at the front of the support braking the body) leans
    # from the stance ankle's floor point, the classic pendulum walker's pivot: from the
    # toe the pendulum turns the CoM back before it reaches it.
    cop_from = ankle[:2] if landing_rule == "capture" else np.asarray(zmp_m)[:2]
    pxy = project_into(hull, cop_from, params.pivot_inset_m)
    pivot = np.array([pxy[0], pxy[1], 0.0])
    t_td = t_s + params.t_step_s
    force = push.force_at if push is not None else None
    # the edge the body falls over: the direction it leans at touchdown (rigid pendulum)
    f_min = swing_min_vertical_N(params, mass_kg)
    rigid = simulate_ipm(c0, cv0, ankle, t0_s=t_s, duration_s=params.t_step_s, dt_s=dt_s, mass_kg=mass_kg,
                         k_a_Nm_per_rad=params.k_a_Nm_per_rad, push_force_N=force, cop_m=pivot, min_vertical_N=f_min)
    if on_an_edge(rig, stance, oMst):  # taken over on its toe (or an edge): it rolls on that edge
        e0, axis = standing_edge(rig, stance, oMst)
    else:
        e0, axis = toe_roll_edge(rig, stance, oMst,
                                 *roll_edge(hull, tilt_direction(rigid.com_m[-1], pivot, fallback=cv0)[:2]))
    stance_ref = (StanceRef(oMsole0=oMst, edge_point_m=e0, edge_axis=axis) if params.max_roll_rad > 0
                  else StanceRef(oMsole0=oMst))
    tilt_pivot = tilt_fulcrum(rig, params.tilt_from, stance, oMst, pivot, ankle)
    # the step lands with the sole's inner edge on the CoM's line (Hof 2010: the foot is
    # placed just outside the extrapolated CoM, on the swing foot's side)
    side = np.array([oMsw0.translation[0] - c0[0], oMsw0.translation[1] - c0[1], 0.0])
    sole_w = float(np.ptp(rig.segment(swing).sole_m[:, 1]))
    side = side / max(float(np.linalg.norm(side)), 1e-9) * params.step_side_fraction * sole_w
    r0 = c0 - ankle
    l0 = float(np.linalg.norm(r0))
    ld0 = float(cv0 @ r0) / l0
    toe = toe_point(rig, swing)
    v_toe0 = airborne_toe_velocity(rig, swing, q, v, toe)

    severity = [math.inf]
    lost_at = [None]  # how far the last rollout's QP ran [s]: the start of its failing step, or its end

    def rollout(trial: StepPlan) -> str | None:
        """Run the step (the generator's own mode 2) from the switch to touchdown: does the
        QP keep the ZMP in the stance foot, does the foot land where planned, and can the
        landing stop the body (eq. 17 from the state actually reached)?"""
        from .runner import StepRunner

        runner = StepRunner(rig, trial, params, balance, q_ref=q_ref, com_ref_m=c0, push=push, dt_s=dt_s,
                            solver=solver)
        qq, vv, t = q.copy(), v.copy(), t_s
        worst_com = 0.0
        lowest = math.inf  # the swing sole's lowest point over the middle third of the swing [m]
        d_sw, fid_sw = model.createData(), rig.sole_frame(swing)
        while t < trial.t_touchdown_s + 0.5 * dt_s:  # up to and including the first step on the ground
            qq, vv, st, res = runner.step(t, qq, vv)
            if not res.success:
                lost_at[0] = t
                return f"no motion keeps the ZMP in the stance foot {t - t_s:.3f} s after lift-off ({res.violated})"
            if st.phase == "swing" and t < runner.t_touchdown_planned - 1e-9:  # (not a late touchdown's wait)
                worst_com = max(worst_com, st.com_error_m)
                s_ = (t + dt_s - t_s) / (runner.t_touchdown_planned - t_s)
                if params.swing_min_clearance_m > 0.0 and 1.0 / 3.0 <= s_ <= 2.0 / 3.0:
                    pin.framesForwardKinematics(model, d_sw, qq)
                    lowest = min(lowest, float(sole_points_world(rig, swing, d_sw.oMf[fid_sw])[:, 2].min()))
            t += dt_s
        if lowest < params.swing_min_clearance_m:
            severity[0] = math.inf  # (not a near miss: the foot would be on the floor)
            return (f"the swing foot drags: {lowest * 1000:.1f} mm above the floor mid-swing (the leg cannot "
                    f"swing it clear that fast)")
        lost_at[0] = t  # the QP ran the swing to its touchdown (the landing is judged next)
        miss, gap = runner.landing_miss_m, runner.landing_gap_m
        # how far past its tolerance the worst criterion is (1: at the tolerance)
        severity[0] = max(gap / params.landing_tolerance_m if math.isfinite(gap) else math.inf,
                          miss / params.landing_miss_m, worst_com / params.com_tolerance_m)
        if not math.isfinite(gap) or gap > params.landing_tolerance_m:
            return f"the foot touches down {gap * 100:.1f} cm above the floor (the landing point is out of reach)"
        if miss > params.landing_miss_m:
            return f"the foot lands {miss * 100:.1f} cm from where it aimed (out of reach)"
        if worst_com > params.com_tolerance_m:
            return (f"the CoM strays {worst_com * 100:.1f} cm from the pendulum's path (the ZMP or a joint "
                    f"range holds it back)")
        return None

    def attempt(frac: float, late_s: float = 0.0):
        """(trial plan before the rollout, the rolled-out plan, why not or None)."""
        prof = LegProfile(t_s, t_td, l0, ld0, frac * l0)
        sw = simulate_ipm(c0, cv0, ankle, t0_s=t_s, duration_s=params.t_step_s, dt_s=dt_s, mass_kg=mass_kg,
                          k_a_Nm_per_rad=params.k_a_Nm_per_rad, push_force_N=force, leg_profile=prof, cop_m=pivot,
                          min_vertical_N=f_min)
        c_td = sw.com_m[-1]
        if sw.t_s[-1] < t_td - 0.5 * dt_s:  # the path diverged before touchdown
            trial = StepPlan(swing=swing, stance=stance, rule="", t_liftoff_s=t_s, t_touchdown_s=t_td, pivot_m=pivot,
                             stance_ref=stance_ref, leg_fraction=frac, swing_ipm=sw, ankle_m=ankle, leg_profile=prof,
                             tilt_pivot_m=tilt_pivot, side_m=side, landing_rule=landing_rule)
            return trial, None, "the pendulum diverges before touchdown (the stance leg cannot carry the body)"
        R_land = yaw_only(oMsw0.rotation)
        land, theta, alpha = plan_landing(rig, landing_rule, swing, R_land, c_td, sw.com_vel_mps[-1], pivot,
                                          params.leg_ratio, fallback=cv0, tilt_pivot=tilt_pivot, side_m=side,
                                          stance_hull=hull)
        reach = None
        if params.clamp_to_reach:
            land, reach = _clamp_to_reach(rig, params, q, c_td, stance_ref, R_land, land, stance, swing, hull,
                                          slack=landing_rule == "capture")
        oMland = pin.SE3(R_land, land)
        trial = StepPlan(swing=swing, stance=stance, rule="", t_liftoff_s=t_s, t_touchdown_s=t_td, pivot_m=pivot,
                         stance_ref=stance_ref, leg_fraction=frac, swing_ipm=sw, landing_m=land, oMlanding=oMland,
                         swing_path=swing_path(oMsw0.act(toe), oMland.act(toe), t_liftoff_s=t_s,
                                               duration_s=params.t_step_s, clearance_m=params.swing_clearance_m,
                                               start_velocity_mps=v_toe0),
                         ankle_m=ankle, leg_profile=prof, theta_c_rad=theta, alpha_c_rad=alpha,
                         tilt_pivot_m=tilt_pivot, side_m=side, landing_rule=landing_rule, reach_m=reach,
                         late_touchdown_s=late_s,
                         pelvis_R=step_pelvis_rotation(rig, params, data0, land, swing)
                         if params.pelvis_step_yaw_rad > 0 else None)
        if frac < 1.0 and float(np.min(sw.com_acc_mps2[:, 2])) < -params.max_sink_mps2:
            return trial, None, f"the CoM would drop faster than {params.max_sink_mps2:g} m/s^2"
        land_poly = convex_hull_ccw(sole_points_world(rig, swing, oMland)[:, :2])
        if _polygons_overlap(hull, land_poly):
            return trial, None, f"the landing point {_fmt(land)} m puts the {swing} on the {stance}"
        # 1) fig. 10's IK: can the legs take the touchdown pose at all?
        why = _touchdown_pose_check(rig, params, q, c_td, stance_ref, oMland, stance, swing)
        if why is not None:
            return trial, None, why
        # 2) the step itself, as the generator will run it, to touchdown and its landing
        initial = copy.copy(trial)
        why = rollout(trial)
        return initial, trial, why

    # the least shortening that works: scan down from the rigid leg (the feasible set
    # is not an interval: too much sinking folds the legs into their ranges)
    attempts = []
    first = None

    def scan(late_s: float):
        """The leg fractions from the rigid leg down: (the first candidate that passes or
        None, the nearest miss whose QP ran to touchdown (severity, initial, rolled, why)
        or None)."""
        nonlocal first
        near = None
        for frac in np.arange(1.0, params.min_leg_fraction - 1e-9, -params.leg_fraction_step):
            severity[0] = math.inf
            lost_at[0] = None
            initial, rolled, why = attempt(float(frac), late_s)
            attempts.append((round(float(frac), 3), f"{why} (late touchdown allowed)" if why and late_s else why))
            if first is None:
                first = (initial, why, copy.copy(initial) if lost_at[0] is not None else None, lost_at[0])
            if why is None:
                return (initial, rolled), near
            if rolled is not None and severity[0] <= params.rollout_slack and (near is None or severity[0] < near[0]):
                near = (severity[0], initial, rolled, why)
        return None, near

    found, near = scan(0.0)
    if found is None and near is None and params.max_late_touchdown_s > 0.0:
        # nothing lands on time: again, the foot allowed to reach the floor a little later
        found, near = scan(params.max_late_touchdown_s)
    note = None
    if found is None and near is not None:
        # no candidate within every tolerance: the nearest miss is taken (its motion is the
        # QP's, the full body's dynamics, to touchdown; the tolerances judge how closely it
        # follows the pendulum and the spline)
        found = (near[1], near[2])
        note = (f"taken although {near[3].split(' (')[0]} ({near[0]:.2f} x its tolerance, step.rollout_slack "
                f"{params.rollout_slack:g})")
    if found is None:
        plan = first[0]
        plan.outcome, plan.fall_time_s = "fell", t_s
        plan.reason = (f"a step to {_fmt(plan.landing_m)} m is not possible (rigid stance leg: {first[1]}; "
                       f"shortened down to {params.min_leg_fraction:.2f}: {attempts[-1][1]})")
        plan.swing_path = None  # nothing to run
        plan.attempts = attempts
        # the rigid leg's step as far as its QP kept the ZMP in the stance foot (its rollout
        # ran it; the generator may show it: StepParams.show_failed_swing)
        plan.failed_swing, plan.failed_swing_lost_s = first[2], first[3]
        return plan
    plan, rolled = found
    # the generator re-runs the step from the initial plan (it is deterministic); the
    # rollout's outcome of the landing decides whether this step saves the fall
    for key in ("outcome", "fall_time_s", "reason", "t_handback_s", "capture_point_m", "new_support_xy"):
        setattr(plan, key, getattr(rolled, key))
    if plan.late_touchdown_s > 0.0:
        late = f"the foot reaches the floor {rolled.t_touchdown_s - plan.t_touchdown_s:.3f} s after the planned touchdown"
        note = f"{note}; {late}" if note else late
    plan.planned_landing_m = rolled.landing_m
    plan.attempts = attempts
    plan.tolerance_note = note
    return plan


def support_phase(plan: StepPlan, params: StepParams, c_td: np.ndarray, v_td: np.ndarray, push, mass_kg: float,
                  dt_s: float) -> None:
    """Eq. 17 from the touchdown state: the landing leg takes the impact until the CoM
    stops sinking, stops moving along the step, is slower than ``handback_speed_mps`` or
    barely sinks with its capture point in the new support; then mode 1 on the new
    support does the rest, if the capture point is in it. Sets ``plan.support_ipm`` and
    ``plan.t_handback_s``, or the plan's fall (``outcome``, ``fall_time_s``, ``reason``)."""
    t_td = plan.t_touchdown_s
    force = push.force_at if push is not None else None
    u = tilt_direction(c_td, plan.pivot_m, fallback=v_td)
    c_b = 2.0 * params.landing_damping_ratio * math.sqrt(params.k_b_N_per_m * mass_kg)
    edges = polygon_edges(plan.new_support_xy)

    def capture_room(c, vv):  # how far the capture point is inside the new support [m]
        xi = c[:2] + vv[:2] / math.sqrt(9.81 / max(c[2], 0.1))
        return signed_distance_inside(edges, xi) - params.capture_margin_m

    def done(c, vv):  # the landing's impact is over: mode 1 on both feet takes over
        return (vv[2] >= 0.0 or float(vv @ u) <= 0.0 or float(np.linalg.norm(vv)) <= params.handback_speed_mps
                or (abs(vv[2]) <= 0.1 and capture_room(c, vv) >= 0.0))

    # the landed foot's CoP: towards its capture point, as far as its sole reaches
    omega_td = math.sqrt(9.81 / max(c_td[2], 0.1))
    xi_td = c_td[:2] + v_td[:2] / omega_td
    land_cop = None
    if plan.landed_sole_xy is not None:
        lc = project_into(plan.landed_sole_xy, xi_td, params.capture_margin_m)
        land_cop = np.array([lc[0], lc[1], 0.0])
    sp = simulate_ipm(c_td, v_td, plan.ankle_m, t0_s=t_td, duration_s=params.max_support_s, dt_s=dt_s,
                      mass_kg=mass_kg, cop_m=plan.pivot_m, landing_m=plan.oMlanding.translation,
                      landing_cop_m=land_cop,
                      k_b_N_per_m=params.k_b_N_per_m, c_b_Ns_per_m=c_b, push_force_N=force, unilateral=True,
                      stop=done)
    plan.support_ipm = sp
    inside = np.array([signed_distance_inside(edges, c[:2]) for c in sp.com_m])
    # (at touchdown the CoM may still be over the gap between the feet, as in walking:
    # it counts from when it is first over the new support)
    first_in = np.nonzero(inside >= 0.0)[0]
    out = np.nonzero(inside < 0.0)[0]
    out = out[out > first_in[0]] if len(first_in) else out[-1:]
    c_hb, v_hb = sp.com_m[-1], sp.com_vel_mps[-1]
    stopped = done(c_hb, v_hb)
    # can mode 1 stop the rest? the capture point (linear pendulum) must be in the support
    omega = math.sqrt(9.81 / max(c_hb[2], 0.1))
    xi = c_hb[:2] + v_hb[:2] / omega
    xi_in = capture_room(c_hb, v_hb)
    plan.capture_point_m = np.array([xi[0], xi[1], 0.0])
    plan.t_handback_s = None
    plan.outcome, plan.fall_time_s, plan.reason = "step", None, None
    if len(out):
        plan.outcome, plan.fall_time_s = "fell", float(sp.t_s[out[0]])
        plan.reason = (f"one step cannot stop the body: the CoM leaves the new support "
                       f"{sp.t_s[out[0]] - t_td:.3f} s after touchdown")
    elif not stopped:
        plan.outcome, plan.fall_time_s = "fell", float(sp.t_s[-1])
        plan.reason = (f"one step cannot stop the body: the landing leg has not stopped the CoM "
                       f"{params.max_support_s} s after touchdown")
    elif xi_in < -params.handback_capture_slack_m:
        plan.outcome, plan.fall_time_s = "fell", float(sp.t_s[-1])
        plan.reason = (f"one step cannot stop the body: {sp.t_s[-1] - t_td:.3f} s after touchdown the CoM's "
                       f"capture point is {-xi_in * 100:.1f} cm outside the new support")
    else:
        plan.t_handback_s = float(sp.t_s[-1])


def plan_landing(rig, rule: str, swing: str, R_land: np.ndarray, c_td: np.ndarray, v_td: np.ndarray,
                 pivot: np.ndarray, leg_ratio: float, *, fallback=None, tilt_pivot=None, side_m=None,
                 stance_hull: np.ndarray | None = None):
    """The landing point by ``rule``: (the swing sole's origin on the floor [m], theta_c,
    alpha_c [rad]; the tilts as the leg-ratio rule measures them, also for ``capture``).

    ``leg_ratio``: :func:`landing_point` (the paper's). ``capture``: :func:`capture_landing`
    with the sole turned by ``R_land``, moved sideways off the stance sole
    ``stance_hull`` (ccw, (n, 2)) if it would land on it."""
    if rule == "leg_ratio":
        return landing_point(c_td, pivot, leg_ratio, fallback=fallback, tilt_pivot=tilt_pivot, vel_mps=v_td,
                             side_m=side_m)
    if rule != "capture":
        raise ValueError(f"landing rule {rule!r}: expected one of leg_ratio, capture")
    land = capture_landing(rig, swing, R_land, c_td, v_td)
    if stance_hull is not None:
        land = _no_crossover(land, R_land, stance_hull, side_m, swing)
        land = _off_the_stance_foot(rig, swing, R_land, land, stance_hull, side_m)
    u = _fall_direction(c_td, pivot, v_td, fallback)
    theta = fall_plane_tilt(c_td, pivot if tilt_pivot is None else tilt_pivot, u)
    alpha = fall_plane_tilt(c_td, land, -u)  # the landing leg's angle on the far side
    return land, theta, alpha


def capture_landing(rig, swing: str, R_land: np.ndarray, c_td: np.ndarray, v_td: np.ndarray) -> np.ndarray:
    """EXTENSION (steps after the first, ``StepParams.next_step_landing``): the swing sole's
    origin [m] that puts the sole's centre on the CoM's capture point at touchdown,
    ``xi = c + c_dot / omega``, ``omega = sqrt(g / z)`` (the point where a ZMP would stop
    the linear pendulum; Hof 2008's extrapolated CoM). The leg-ratio rule measures the
    body's tilt over the stance foot and ignores its speed: on a step taken from a
    stepped stance (the trailing foot, the CoM still behind or just over the foot it
    landed on, moving 1.3 m/s) the tilt is near 0 and the rule sets the foot down under
    the CoM, with the capture point 14 cm ahead of it. People stepping to stop (Hof
    2010, METHOD.md) place the foot at a nearly constant offset from the extrapolated
    CoM; with the capture point on the sole's centre the ankle can move the CoP both ways
    to stop the rest."""
    seg = rig.segment(swing)
    centre = np.array([float(np.mean(seg.sole_m[:, 0])), float(np.mean(seg.sole_m[:, 1])), 0.0])
    omega = math.sqrt(9.81 / max(float(c_td[2]), 0.1))
    xi = np.array([c_td[0] + v_td[0] / omega, c_td[1] + v_td[1] / omega, 0.0])
    land = xi - np.asarray(R_land) @ centre
    land[2] = 0.0
    return land


STEP_WIDTH_MIN_M = 0.12
"""A capture-point step lands at least this far [m] to its own side of the stance sole's
centre line (:func:`_no_crossover`)."""


def sole_left(R_land) -> np.ndarray:
    """The horizontal unit vector [-] to the left of a sole turned by ``R_land``."""
    n = np.asarray(R_land, dtype=float)[:, 1].copy()
    n[2] = 0.0
    return n / max(float(np.linalg.norm(n)), 1e-9)


def own_side(swing: str, R_land, side_m) -> np.ndarray | None:
    """The horizontal unit vector [-] from the stance foot towards the swing foot's own
    side: the landed sole's left (``R_land``'s y axis) for a left foot, its right for a
    right foot (by the segment's name), else the side ``side_m`` lies on (None without
    it). Anatomical, not where the swing foot happens to be: after a first step that
    landed across the stance foot (a walker pushed towards the stance side), the side the
    swing foot was on pointed the capture step the wrong way, and the right foot was set
    down 25 cm to the left of a CoM falling right at 0.8 m/s (CMU 05_01, 30 Ns from the
    left before toe-off)."""
    n = sole_left(R_land)
    name = swing.lower()
    if name.startswith("left"):
        return n
    if name.startswith("right"):
        return -n
    if side_m is None:
        return None
    return n if float(np.asarray(side_m)[:2] @ n[:2]) >= 0.0 else -n


def _no_crossover(land: np.ndarray, R_land, stance_hull: np.ndarray, side_m, swing: str = "") -> np.ndarray:
    """``land`` kept on the swing foot's own side (:func:`own_side`) of the stance foot (its origin at least
    :data:`STEP_WIDTH_MIN_M` from the stance sole's centre, across the heading): when the
    capture point lies beyond the stance foot (a fall sideways towards the stance side,
    after a side step), the trailing foot steps beside the stance foot instead of across
    it, and the stance foot steps out next (a side shuffle). A crossover put the legs in
    their ranges (``joint_limits``) on every side push during a walk."""
    n = own_side(swing, R_land, side_m)
    if n is None:
        return land
    c = np.array([*np.asarray(stance_hull, dtype=float).mean(axis=0), 0.0])
    off = float((np.asarray(land) - c)[:2] @ n[:2])
    if off < STEP_WIDTH_MIN_M:
        land = np.asarray(land, dtype=float) + n * (STEP_WIDTH_MIN_M - off)
    return land


def _off_the_stance_foot(rig, swing: str, R_land, land: np.ndarray, stance_hull: np.ndarray, side_m) -> np.ndarray:
    """``land`` moved sideways (to the swing foot's own side, :func:`own_side`) in 1 cm steps until
    the landed sole clears the stance sole (at most 0.3 m; then unchanged)."""
    import pinocchio as pin

    n = own_side(swing, R_land, side_m)
    if n is None:
        n = sole_left(R_land)
    for k in range(31):
        cand = land + n * (0.01 * k)
        poly = convex_hull_ccw(sole_points_world(rig, swing, pin.SE3(np.asarray(R_land), cand))[:, :2])
        if not _polygons_overlap(stance_hull, poly):
            return cand
    return land


def _fall_direction(c_td, pivot, vel_mps, fallback) -> np.ndarray:
    if vel_mps is not None:
        vh = np.array([vel_mps[0], vel_mps[1], 0.0])
        if float(np.linalg.norm(vh)) > 0.05:
            return vh / float(np.linalg.norm(vh))
    return tilt_direction(c_td, pivot, fallback=fallback)


def landing_point(c_td: np.ndarray, pivot: np.ndarray, leg_ratio: float, fallback=None, tilt_pivot=None,
                  vel_mps=None, side_m: np.ndarray | None = None):
    """The leg-ratio rule: (landing point on the floor [m], theta_c, alpha_c [rad]).

    The fall direction ``u`` is the CoM's horizontal velocity at touchdown ``vel_mps``
    (the way the body falls; with the foot on that line the capture point has no
    sideways offset from it), or, when it is slower than 5 cm/s or not given, the line
    from the CoP ``pivot`` to the CoM. ``theta_c``: the stance leg's tilt in the vertical
    plane along ``u`` (from ``tilt_pivot``, default the CoP, to the CoM: the paper's IPM
    is that plane's pendulum); ``alpha_c = leg_ratio * theta_c``: the landing leg's
    (CoM -> landing point) on the other side of the vertical, along ``u``.

    ``side_m``: the swing foot's horizontal offset from the CoM at the switch; its part
    across ``u`` is kept (the step keeps the stance width: a foot landing on the CoM's
    line would leave the CoM outside the thin support between the feet)."""
    u = _fall_direction(c_td, pivot, vel_mps, fallback)
    theta = fall_plane_tilt(c_td, pivot if tilt_pivot is None else tilt_pivot, u)
    alpha = leg_ratio * theta
    land = np.array([c_td[0], c_td[1], 0.0]) + u * c_td[2] * math.tan(alpha)
    if side_m is not None:
        n = np.array([-u[1], u[0], 0.0])
        land = land + n * float(np.asarray(side_m)[:2] @ n[:2])
    return land, theta, alpha


def tilt_fulcrum(rig, tilt_from: str, stance: str, oMsole, cop_m: np.ndarray, ankle_m: np.ndarray) -> np.ndarray:
    """The stance leg's fulcrum [m] for the leg-ratio rule (see ``StepParams.tilt_from``):
    ``cop``, ``ankle``, or ``ball`` (the CoP brought back to the ball of the foot's line
    if it is in front of it, on the floor)."""
    if tilt_from == "ankle":
        return np.asarray(ankle_m, dtype=float).copy()
    if tilt_from == "cop":
        return np.asarray(cop_m, dtype=float).copy()
    seg = rig.segment(stance)
    local = oMsole.actInv(np.asarray(cop_m, dtype=float))
    if seg.ball_x_m is not None and local[0] > seg.ball_x_m:
        local[0] = seg.ball_x_m
    p = oMsole.act(local)
    p[2] = 0.0
    return p


def fall_plane_tilt(com_m: np.ndarray, pivot_m: np.ndarray, u: np.ndarray) -> float:
    """The angle [rad] of the line pivot -> CoM from the vertical, in the vertical plane
    along the horizontal unit ``u`` (positive leaning towards ``u``)."""
    r = np.asarray(com_m, dtype=float) - np.asarray(pivot_m, dtype=float)
    return float(math.atan2(float(r[:2] @ np.asarray(u)[:2]), float(r[2])))


def retarget_landing(rig, plan: StepPlan, params: StepParams, c: np.ndarray, cv: np.ndarray, t_s: float, push,
                     mass_kg: float, dt_s: float):
    """The swing IPM from the CoM's actual state at ``t_s`` to touchdown and the landing
    point it gives: (the new swing IPM path, landing point, theta_c, alpha_c)."""
    force = push.force_at if push is not None else None
    sw = simulate_ipm(c, cv, plan.ankle_m, t0_s=t_s, duration_s=max(plan.t_touchdown_s - t_s, dt_s), dt_s=dt_s,
                      mass_kg=mass_kg, k_a_Nm_per_rad=params.k_a_Nm_per_rad, push_force_N=force,
                      leg_profile=plan.leg_profile, cop_m=plan.pivot_m,
                      min_vertical_N=swing_min_vertical_N(params, mass_kg))
    hull = None
    if plan.landing_rule == "capture":
        hull = convex_hull_ccw(sole_points_world(rig, plan.stance, plan.stance_ref.oMsole0)[:, :2])
    land, theta, alpha = plan_landing(rig, plan.landing_rule, plan.swing, plan.oMlanding.rotation, sw.com_m[-1],
                                      sw.com_vel_mps[-1], plan.pivot_m, params.leg_ratio, fallback=cv,
                                      tilt_pivot=plan.tilt_pivot_m, side_m=plan.side_m, stance_hull=hull)
    if plan.reach_m is not None:
        land = _within(land, sw.com_m[-1], plan.reach_m)
    return sw, land, theta, alpha


def _within(land: np.ndarray, c_td: np.ndarray, reach_m: float) -> np.ndarray:
    """``land`` brought along the line to the CoM's floor point to within ``reach_m`` of it."""
    g = np.array([c_td[0], c_td[1], 0.0])
    d = np.asarray(land, dtype=float) - g
    n = float(np.linalg.norm(d[:2]))
    return g + d * (reach_m / n) if n > reach_m else np.asarray(land, dtype=float)


REACH_SLACK_M = 0.02
"""How much further from the CoM's floor point than planned the in-flight correction may
move a landing point [m]: the planned point passed the reach check, a point much further
out has not (the 120 Ns walking push's second step, unlimited, moved 25 cm forward in
flight and the foot lagged its path by 11 cm)."""


def _clamp_to_reach(rig, params: StepParams, q, c_td, stance_ref, R_land, land, stance, swing, stance_hull,
                    slack: bool = False):
    """EXTENSION (``StepParams.clamp_to_reach``): (landing point, reach [m] or None). When
    fig. 10's IK cannot put the swing sole on the rule's point (out of the swing leg's
    reach at touchdown), the point
    is brought towards the CoM's floor point, by bisection, to the farthest the legs
    reach; ``reach`` is its distance from that floor point, which the in-flight
    correction keeps to. A shorter step does not stop the body by itself: the landing
    phase says so and the trailing foot steps next (``max_steps``). The paper's single
    step has no such limit (its landing point was always reachable from standing); a
    walker's pushed step (the swing foot 0.5 m behind, the body moving 1-2 m/s) or a
    hard push from the front lands short and keeps stepping, as people stumbling do."""
    import pinocchio as pin

    g = np.array([c_td[0], c_td[1], 0.0])

    def why(p):
        M = pin.SE3(np.asarray(R_land), p)
        if _polygons_overlap(stance_hull, convex_hull_ccw(sole_points_world(rig, swing, M)[:, :2])):
            return "overlap"
        return _touchdown_pose_check(rig, params, q, c_td, stance_ref, M, stance, swing)

    w = why(land)
    if w is None or "swing leg's reach" not in w:
        # within reach: a capture-point step's recomputed point may move REACH_SLACK_M further
        # out in flight (``slack``); the leg-ratio step's is not held (the paper's ratio at
        # touchdown: the 55 Ns step's point moves 4 cm in flight; held, its ratio was 0.92)
        return land, (float(np.linalg.norm((land - g)[:2])) + REACH_SLACK_M if slack else None)
    lo, hi = 0.0, 1.0
    for _ in range(7):  # (to 1/128 of the step)
        mid = 0.5 * (lo + hi)
        if why(g + mid * (land - g)) is None:
            lo = mid
        else:
            hi = mid
    if lo <= 0.0:
        return land, None
    out = g + lo * (land - g)
    return out, float(np.linalg.norm((out - g)[:2]))


def step_pelvis_rotation(rig, params: StepParams, data, landing_m: np.ndarray, swing: str) -> np.ndarray:
    """The pelvis orientation a step aims for: upright, its heading turned by up to
    ``params.pelvis_step_yaw_rad`` so the swing hip moves towards the landing point (the
    pelvic rotation of a long step). ``data``: placements at the switch (oMf current)."""
    import pinocchio as pin


    Mp = data.oMf[rig.frame_id(rig.root.name)]
    R = yaw_only(Mp.rotation)
    if params.pelvis_step_yaw_rad <= 0.0:
        return R
    thigh = rig.segment(rig.segment(rig.segment(swing).parent).parent)  # foot -> shank -> thigh: the hip joint
    hip = data.oMi[thigh.joint_id].translation
    r = np.asarray(hip - Mp.translation)[:2]
    dvec = np.asarray(landing_m)[:2] - np.asarray(hip)[:2]
    nr, nd = float(np.linalg.norm(r)), float(np.linalg.norm(dvec))
    if nr < 1e-6 or nd < 1e-6:
        return R
    s = float(r[0] * dvec[1] - r[1] * dvec[0]) / (nr * nd)  # sin of the angle from the hip offset to the step
    yaw = params.pelvis_step_yaw_rad * float(np.clip(s, -1.0, 1.0))
    return pin.exp3(np.array([0.0, 0.0, yaw])) @ R


def _touchdown_pose_check(rig, params: StepParams, q: np.ndarray, c_td: np.ndarray, stance_ref: StanceRef, oMland,
                          stance: str, swing: str) -> str | None:
    """Fig. 10's IK (:class:`LowerBodyIK`) for the touchdown pose from the switch pose: the
    CoM where the IPM puts it, the landing sole flat on its point, the pelvis upright.
    Returns why the legs cannot reach it, or None (a quick filter before the rollout)."""
    import pinocchio as pin

    from .ik import LowerBodyIK
    from .runner import KNEE_UNLOCK_RAD

    ik = LowerBodyIK(rig, stance, swing, delta_m=1e-5, knee_min_rad=KNEE_UNLOCK_RAD)
    d = pin.Data(rig.model)
    pin.framesForwardKinematics(rig.model, d, q)
    R = step_pelvis_rotation(rig, params, d, oMland.translation, swing)
    q0 = q.copy()
    q0[0:3] = q[0:3] + (c_td - pin.centerOfMass(rig.model, d, q))
    res = ik.solve(q0, com_target_m=c_td, pelvis_R=R, stance=stance_ref, oMswing_target=oMland, planted=True)
    if res.com_error_m > 0.02:
        return f"the touchdown pose is out of the legs' reach (the CoM {res.com_error_m * 100:.1f} cm off)"
    if res.swing_error_m > 0.01:
        return f"the landing point is out of the swing leg's reach by {res.swing_error_m * 100:.1f} cm"
    # (joint ranges are the rollout's to judge: the stance foot rolls there)
    return None


def _polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Two convex polygons overlap (separating axis test on their edges)."""
    for P, Q in ((a, b), (b, a)):
        E = polygon_edges(P)
        for ex, ey, ec in E:
            if np.all(ex * Q[:, 0] + ey * Q[:, 1] + ec < 0.0):
                return False
    return True


def _fmt(p) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in np.asarray(p)[:2]) + ")"

"""The capture point (DCM) of the linear inverted pendulum and N-step capturability.

Problem
    A body of CoM ``c`` (floor point, [m]) moving at ``c_dot`` [m/s] at a constant height
    ``z`` is a linear inverted pendulum (LIPM) on its centre of pressure ``p``:
    ``c_ddot = omega^2 (c - p)``, ``omega = sqrt(g / z)``. Its divergent component, the
    capture point or DCM ``xi = c + c_dot / omega``, obeys ``xi_dot = omega (xi - p)``: held
    at a fixed ``p`` it runs away as ``xi(t) = p + (xi_0 - p) e^(omega t)``, while the
    convergent part ``s = c - c_dot / omega`` settles onto ``p``. The body can stop over a
    support exactly when ``xi`` is inside it (the CoP placed on ``xi`` holds it there and the
    CoM converges to it). Is the body capturable in N steps, and by what margin?

Strategy (Koolen, Boer, Rebula, Goswami, Pratt 2012, "Capturability-based analysis and
control of legged locomotion, Part 1", IJRR 31:1094)
    * 0 steps: ``xi`` inside the support polygon. The margin is its signed distance to
      the polygon's edges.
    * A step takes at least ``step_time_s`` from lift-off to touchdown. Its sole centre
      lands within ``reach_m`` of the swinging foot's natural place beside the stance foot
      (the stance foot's centre moved the stance width to the swinging foot's side,
      :class:`~animtool.recovery.body.StepBody`: each leg may lean as far from under its
      own hip, so the span's disk is centred a hip width aside). The first step uses that
      disk; later steps, whose side alternates, a disk of ``reach - stance width`` about
      the stance centre (inside both sides' disks). Each later foot offers the CoP a disk
      of radius ``r`` about its centre (the largest inside the sole, less the CoP inset).
      Both are inner bounds, so "capturable" here is sufficient, not necessary. With the
      disk foot, N-step capturability is ``|xi - f| <= d_N`` about the stance foot's
      centre ``f``, with ``d_0 = r`` and ``d_N = r + (reach' + d_(N-1) - r) e^(-omega dt)``,
      ``dt`` the time between touchdowns (Koolen et al. eq. 21; the CoP held on the disk's
      edge nearest ``xi`` while the foot swings, the next foot set down as far towards ``xi``
      as the reach allows).
    * The first step leaves from the real stance sole, a polygon ``P``, and may have its
      own time ``T`` to touchdown (a reaction still to come, or a swing already under way).
      Its capture point at touchdown is ``e xi_0 + (1 - e) p``, ``e = e^(omega T)``, with
      ``p`` in ``P``: its distance to the first reach disk's centre ``g`` is
      ``(e - 1) |p - q|``, ``q = (e xi_0 - g) / (e - 1)``, least at the point of ``P`` nearest
      ``q``. So the body is capturable in ``N >= 1`` steps when
      ``(e - 1) dist(q, P) <= reach + d_(N-1)``, the margin being the difference [m, at the
      touchdown].
    * Between touchdowns there may be a double support (``double_support_s``, the weight
      transfer before the trailing foot can lift); the estimate keeps the CoP on the new
      foot then (an inner bound again).

Everything is closed form and numpy: one estimate costs a few polygon distances.

Units: metres, seconds; world frame (x forward, y left), the floor at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..conventions import GRAVITY_MPS2
from .geometry import nearest_point, signed_distance

MIN_STEP_TIME_S = 0.25
"""Shortest swing, lift-off to touchdown [s]: the swing of every recovery step of the paper's
subjects (about 8 frames at 30 fps), within young adults' 0.2-0.3 s for a rapid
recovery step (Hsiao-Wecksler & Robinovitch 2007; Hof et al. 2010 have a whole step,
onset to touchdown, take at least 0.3 s)."""

MAX_ESTIMATE_STEPS = 3
"""Steps the sweep's estimate looks ahead [-]: the issue's table reads every fall against
capture in up to three steps."""


def lipm_omega(com_height_m: float, gravity_mps2: float = GRAVITY_MPS2) -> float:
    """The LIPM's natural frequency ``sqrt(g / z)`` [1/s]."""
    if not com_height_m > 0.0:
        raise ValueError(f"the CoM height must be > 0, got {com_height_m}")
    return math.sqrt(gravity_mps2 / com_height_m)


def capture_point(com_xy_m: np.ndarray, com_vel_xy_mps: np.ndarray, omega_per_s: float) -> np.ndarray:
    """The instantaneous capture point (DCM) ``c + c_dot / omega`` on the floor [m]."""
    return np.asarray(com_xy_m, dtype=float)[..., :2] + np.asarray(com_vel_xy_mps, dtype=float)[..., :2] / omega_per_s


def dcm_after(xi_m: np.ndarray, cop_m: np.ndarray, omega_per_s: float, t_s: float) -> np.ndarray:
    """The DCM ``t_s`` later with the CoP held at ``cop_m`` [m]: ``p + (xi - p) e^(omega t)``."""
    p = np.asarray(cop_m, dtype=float)
    return p + (np.asarray(xi_m, dtype=float) - p) * math.exp(omega_per_s * t_s)


def capture_radii(n_steps: int, omega_per_s: float, reach_m: float, foot_radius_m: float,
                  step_interval_s: float) -> np.ndarray:
    """``d_0 .. d_n`` [m]: the N-step capture regions' radii about a disk foot's centre
    (Koolen et al. 2012, eq. 21), ``step_interval_s`` between touchdowns."""
    d = [foot_radius_m]
    k = math.exp(-omega_per_s * step_interval_s)
    for _ in range(n_steps):
        d.append(foot_radius_m + (reach_m + d[-1] - foot_radius_m) * k)
    return np.array(d)


@dataclass(frozen=True)
class Capturability:
    """An N-step capturability estimate.

    Attributes:
        capture_point_m: the DCM at the state (x, y) [m].
        omega_per_s: the LIPM's frequency [1/s].
        margins_m: for N = 0 .. ``max_steps``, how far inside the N-step capture region the
            state is [m] (> 0: capturable in N steps). N = 0: the DCM's signed distance to
            the support's edges; N >= 1: ``reach + d_(N-1) - (e - 1) dist(q, P)``, measured
            at the first touchdown.
        steps_needed: the least N with a positive margin, or None (not within ``max_steps``).
        stance: the foot kept down for the first step (when the estimate chose it), or None.
        com_m, com_vel_mps: the state it was computed from (floor point [m], horizontal
            velocity [m/s]).
    """

    capture_point_m: np.ndarray
    omega_per_s: float
    margins_m: tuple[float, ...]
    steps_needed: int | None
    stance: str | None = None
    com_m: np.ndarray | None = None
    com_vel_mps: np.ndarray | None = None

    @property
    def capturable(self) -> bool:
        return self.steps_needed is not None

    @property
    def max_steps(self) -> int:
        return len(self.margins_m) - 1

    def as_dict(self) -> dict:
        return {"capture_point_m": [float(v) for v in self.capture_point_m], "omega_per_s": self.omega_per_s,
                "margins_m": [float(m) for m in self.margins_m], "steps_needed": self.steps_needed,
                "stance": self.stance}


def capturability(com_xy_m: np.ndarray, com_vel_xy_mps: np.ndarray, *, com_height_m: float,
                  support_m: np.ndarray, stance_sole_m: np.ndarray, stance_centre_m: np.ndarray,
                  reach_m: float, foot_radius_m: float, reach_centre_m: np.ndarray | None = None,
                  later_reach_m: float | None = None, max_steps: int = MAX_ESTIMATE_STEPS,
                  step_time_s: float = MIN_STEP_TIME_S, first_step_time_s: float | None = None,
                  double_support_s: float = 0.0, wait_s: float = 0.0, gravity_mps2: float = GRAVITY_MPS2,
                  stance: str | None = None) -> Capturability:
    """N-step capturability of a LIPM state (see the module docstring).

    Args:
        com_xy_m, com_vel_xy_mps: the CoM's floor point [m] and horizontal velocity [m/s].
        com_height_m: the LIPM height [m].
        support_m: the support polygon now (both soles' hull in double support) for N = 0.
        stance_sole_m: the sole kept down during the first step, polygon [m].
        stance_centre_m: its centre [m].
        reach_m: the radius of the first step's landing disk [m], about ``reach_centre_m``
            (default the stance centre); later_reach_m: the later steps' disk about their
            stance centre (default ``reach_m``).
        foot_radius_m: the CoP disk of each later foot [m].
        max_steps: N looked at, 0 .. max_steps.
        step_time_s: shortest swing [s]; first_step_time_s: the first swing's time to its
            touchdown (default ``step_time_s``); double_support_s: least time both feet are
            down between two steps [s].
        wait_s: time before the first lift-off [s], the CoP meanwhile on the point of
            ``support_m`` nearest the DCM (it slows the DCM the most at each instant; held
            there, the DCM runs along the line from it).
    """
    if max_steps < 0:
        raise ValueError(f"max_steps must be >= 0, got {max_steps}")
    w = lipm_omega(com_height_m, gravity_mps2)
    xi = capture_point(com_xy_m, com_vel_xy_mps, w)
    margins = [float(signed_distance(xi, support_m))]
    xi0 = xi
    if wait_s > 0.0 and max_steps > 0:
        p = nearest_point(xi, support_m)
        xi = dcm_after(xi, p, w, wait_s)
    if max_steps > 0:
        T = step_time_s if first_step_time_s is None else first_step_time_s
        later = reach_m if later_reach_m is None else later_reach_m
        d = capture_radii(max_steps - 1, w, later, foot_radius_m, step_time_s + double_support_s)
        e = math.exp(w * T)
        f = np.asarray(stance_centre_m if reach_centre_m is None else reach_centre_m, dtype=float)
        if e - 1.0 < 1e-12:  # no time to the touchdown: the DCM is where it is
            dist = float(np.linalg.norm(xi - f))
        else:
            q = (e * xi - f) / (e - 1.0)
            dist = (e - 1.0) * max(0.0, -float(signed_distance(q, stance_sole_m)))
        margins += [float(reach_m + d[n - 1] - dist) for n in range(1, max_steps + 1)]
    need = next((n for n, m in enumerate(margins) if m > 0.0), None)
    return Capturability(capture_point_m=xi0, omega_per_s=w, margins_m=tuple(margins), steps_needed=need,
                         stance=stance, com_m=np.asarray(com_xy_m, dtype=float)[:2].copy(),
                         com_vel_mps=np.asarray(com_vel_xy_mps, dtype=float)[:2].copy())


def capturability_two_feet(body, com_xy_m: np.ndarray, com_vel_xy_mps: np.ndarray,
                           feet_xy_m: dict[str, np.ndarray], feet_yaw_rad: dict[str, float] | None = None, *,
                           max_steps: int = MAX_ESTIMATE_STEPS, step_time_s: float = MIN_STEP_TIME_S,
                           first_step_time_s: float | None = None, double_support_s: float = 0.0,
                           wait_s: float = 0.0, cop_inset_m: float = 0.0, com_height_m: float | None = None
                           ) -> Capturability:
    """Capturability with both feet down: either foot may stay while the other steps; the
    better choice (fewer steps, then the larger margin) is returned, its stance named.

    ``body``: a :class:`~animtool.recovery.body.StepBody`; ``feet_xy_m``: each foot's sole
    origin on the floor by name [m]; ``feet_yaw_rad``: their headings (default 0);
    ``cop_inset_m``: the CoP stays this far inside every sole [m]."""
    from .geometry import convex_hull, inset, rot2

    yaw = feet_yaw_rad or {}
    soles = {f.name: f.sole_world(feet_xy_m[f.name], yaw.get(f.name, 0.0)) for f in body.feet}
    hull = convex_hull(np.vstack(list(soles.values())))
    best = None
    for f in body.feet:
        fy = yaw.get(f.name, 0.0)
        centre = f.centre_world(feet_xy_m[f.name], fy)
        aside = centre + rot2(fy) @ np.array([0.0, body.other(f.name).side * body.stance_width_m])
        est = capturability(com_xy_m, com_vel_xy_mps, com_height_m=com_height_m or body.com_height_m,
                            support_m=inset(hull, cop_inset_m) if cop_inset_m > 0 else hull,
                            stance_sole_m=inset(soles[f.name], cop_inset_m) if cop_inset_m > 0 else soles[f.name],
                            stance_centre_m=centre, reach_centre_m=aside, reach_m=body.reach_m,
                            later_reach_m=body.reach_m - body.stance_width_m,
                            foot_radius_m=body.foot_radius_m - cop_inset_m, max_steps=max_steps,
                            step_time_s=step_time_s, first_step_time_s=first_step_time_s,
                            double_support_s=double_support_s, wait_s=wait_s, gravity_mps2=body.gravity_mps2,
                            stance=f.name)
        key = (est.steps_needed if est.capturable else max_steps + 1,
               -est.margins_m[est.steps_needed if est.capturable else -1])
        if best is None or key < best[0]:
            best = (key, est)
    return best[1]


def standing_push_estimate(body, impulse_Ns: float, direction_deg: float, *, reaction_s: float,
                           push_duration_s: float, max_steps: int = MAX_ESTIMATE_STEPS,
                           step_time_s: float = MIN_STEP_TIME_S, double_support_s: float = 0.0,
                           cop_inset_m: float = 0.0) -> Capturability:
    """The estimate for a constant push on the standing body, read at the push's end.

    From rest at the standing CoM, the push's force ``F`` (``impulse / duration`` along
    ``direction_deg``, counter-clockwise from forward) acts for ``push_duration_s`` while the
    CoP holds the point of the two soles (inset) nearest the DCM the impulse alone would
    give: with a force the LIPM is the same with its CoP moved by ``-F / (m omega^2)``.
    Then both feet stay down until ``reaction_s`` after the onset (the CoP nearest the DCM)
    and the first swing takes ``step_time_s``."""
    from .geometry import convex_hull, inset

    w = lipm_omega(body.com_height_m, body.gravity_mps2)
    a = math.radians(direction_deg)
    u = np.array([math.cos(a), math.sin(a)])
    feet = {f.name: xy for f, xy in zip(body.feet, body.standing_feet_xy_m)}
    hull = convex_hull(np.vstack([f.sole_world(feet[f.name], 0.0) for f in body.feet]))
    if cop_inset_m > 0:
        hull = inset(hull, cop_inset_m)
    c0 = np.asarray(body.standing_com_xy_m, dtype=float)
    d = max(push_duration_s, 1e-9)
    p = nearest_point(c0 + impulse_Ns / body.mass_kg / w * u, hull)
    p_eff = p - (impulse_Ns / d) / (body.mass_kg * w * w) * u
    e = math.exp(w * d)
    xi = p_eff + (c0 - p_eff) * e
    s = p_eff + (c0 - p_eff) / e
    c, v = 0.5 * (xi + s), 0.5 * w * (xi - s)
    return capturability_two_feet(body, c, v, feet, max_steps=max_steps, step_time_s=step_time_s,
                                  double_support_s=double_support_s, wait_s=max(0.0, reaction_s - push_duration_s),
                                  cop_inset_m=cop_inset_m)

"""The inverted pendulum (IPM) of a step: the CoM path of mode 2 (paper eqs. 16-18).

Problem
    The body is a point mass ``m`` at the CoM ``c`` on a massless leg from a pivot ``p``
    on the stance foot (on the floor). Before touchdown (eq. 16) a rotational spring
    ``k_a`` at the pivot resists the tilt ``theta`` (angle between the leg and the
    vertical)::

        m l^2 theta_dd = m l g sin(theta) - k_a theta                    (16)

    After touchdown (eq. 17) the landing leg is a linear spring from the landing point
    ``L`` to the CoM whose rest length ``x_c`` is the CoM-to-landing distance at
    touchdown; by eq. 18 its force along the leg is ``f_g = k_b (x_c - x)`` (x the current
    distance, compression only: a foot cannot pull)::

        m l^2 theta_dd = m l g sin(theta) - (moment of f_g about the pivot)   (17)

    The paper writes that moment as ``k_b l (x_c - x)``, i.e. with the spring force taken
    perpendicular to the stance leg; here it is the spring force's true moment (its
    line of action through ``L`` and the CoM), which is what eq. 18 measures and what
    puts the ground reaction of the two legs on the segment pivot-landing point, inside
    the double support polygon.

Strategy
    Eqs. 16-17 are planar; here they are written as vectors in 3-D (a spherical
    pendulum), so a push from any direction tilts the pendulum in its own vertical
    plane. In a vertical plane through the pivot the vector form is exactly eq. 16
    (and eq. 17 with the exact moment arm). The push force acts on the point mass
    while it lasts. The stance leg is rigid, as in eq. 16, except that the real CoM's
    velocity along the leg at the switch (the body sinking a little as it pitches) is
    kept and damped out (``leg_damping_per_s``) instead of being cut, so the CoM
    velocity is continuous at the switch from mode 1; or it follows a prescribed
    length (:class:`LegProfile`, the planner's knee bend). The leg may pivot at one
    point (the stance ankle) while the ground force meets the floor at another (the CoP
    at the front of the foot, ``cop_m``): the force then acts from the CoP through the
    CoM, sized to keep the leg's length; eq. 16 is the case where the two coincide.

Solution
    :func:`simulate_ipm` integrates the vector equations with RK4 on the simulation
    step and returns an :class:`IpmPath` (times, CoM position, velocity, acceleration,
    leg forces). :func:`tilt_angle` gives ``theta`` of a CoM about a pivot and
    :func:`small_angle_theta` the closed-form solution of the linearised eq. 16 (used
    by the tests to check the integrator).

Units: metres, seconds, kilograms, newtons, radians; world frame (x forward, y left,
z up), the floor at z = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..conventions import GRAVITY_VECTOR

Z_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class LegProfile:
    """A prescribed stance-leg length (pivot -> CoM) over ``[t0_s, t1_s]``: the quintic
    from ``(length0_m, rate0_mps, 0)`` to ``(length1_m, 0, 0)`` (length, rate,
    acceleration), constant after ``t1_s``. The zero end accelerations make the sinking
    start and stop gently (the knees are straight at the switch).

    Eq. 16 has a rigid leg; a profile lets the CoM sink while it tilts (the stance knee
    bending) so the landing point stays within reach of both legs (see the planner)."""

    t0_s: float
    t1_s: float
    length0_m: float
    rate0_mps: float
    length1_m: float

    def at(self, t_s: float) -> tuple[float, float, float]:
        """Length [m], rate [m/s] and its derivative [m/s^2] at ``t_s``."""
        T = self.t1_s - self.t0_s
        if t_s >= self.t1_s or T <= 0:
            return self.length1_m, 0.0, 0.0
        s = max(0.0, t_s - self.t0_s)
        l0, v0, l1 = self.length0_m, self.rate0_mps, self.length1_m
        d = l1 - l0 - v0 * T
        e = -v0
        c3 = (10 * d - 4 * e * T) / T**3
        c4 = (-15 * d + 7 * e * T) / T**4
        c5 = (6 * d - 3 * e * T) / T**5
        l = l0 + v0 * s + c3 * s**3 + c4 * s**4 + c5 * s**5
        ld = v0 + 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4
        ldd = 6 * c3 * s + 12 * c4 * s**2 + 20 * c5 * s**3
        return l, ld, ldd


@dataclass(frozen=True)
class IpmPath:
    """A sampled IPM trajectory.

    Attributes:
        t_s: (n,) sample times [s], ``t_s[0]`` the start.
        com_m: (n, 3) CoM position [m]. com_vel_mps: (n, 3) velocity [m/s].
        com_acc_mps2: (n, 3) acceleration [m/s^2] (from the equations, not differences).
        stance_force_N: (n,) stance leg force along the leg (> 0 compression) [N].
        spring_force_N: (n,) landing leg spring force (> 0 compression) [N]; zeros
            before touchdown.
        pivot_m: (3,) the stance pivot. landing_m: (3,) the landing point or None.
        rest_length_m: the landing spring's rest length x_c [m] (None before touchdown).
    """

    t_s: np.ndarray
    com_m: np.ndarray
    com_vel_mps: np.ndarray
    com_acc_mps2: np.ndarray
    stance_force_N: np.ndarray
    spring_force_N: np.ndarray
    pivot_m: np.ndarray
    landing_m: np.ndarray | None = None
    rest_length_m: float | None = None

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """CoM position and velocity at ``t_s`` (linear interpolation between samples,
        clamped to the path's ends)."""
        t = np.clip(t_s, self.t_s[0], self.t_s[-1])
        i = int(np.clip(np.searchsorted(self.t_s, t) - 1, 0, len(self.t_s) - 2))
        h = self.t_s[i + 1] - self.t_s[i]
        w = 0.0 if h <= 0 else (t - self.t_s[i]) / h
        return ((1 - w) * self.com_m[i] + w * self.com_m[i + 1],
                (1 - w) * self.com_vel_mps[i] + w * self.com_vel_mps[i + 1])

    def state(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM position, velocity and acceleration at ``t_s`` (interpolated, clamped)."""
        t = np.clip(t_s, self.t_s[0], self.t_s[-1])
        i = int(np.clip(np.searchsorted(self.t_s, t) - 1, 0, len(self.t_s) - 2))
        h = self.t_s[i + 1] - self.t_s[i]
        w = 0.0 if h <= 0 else (t - self.t_s[i]) / h
        lerp = lambda A: (1 - w) * A[i] + w * A[i + 1]  # noqa: E731
        return lerp(self.com_m), lerp(self.com_vel_mps), lerp(self.com_acc_mps2)

    @property
    def tilt_rad(self) -> np.ndarray:
        """theta per sample: the stance leg's angle from the vertical [rad]."""
        return np.array([tilt_angle(c, self.pivot_m) for c in self.com_m])


def tilt_angle(com_m: np.ndarray, pivot_m: np.ndarray) -> float:
    """theta [rad]: angle between the vertical and the line pivot -> CoM."""
    r = np.asarray(com_m, dtype=float) - np.asarray(pivot_m, dtype=float)
    return float(math.atan2(math.hypot(r[0], r[1]), r[2]))


def tilt_direction(com_m: np.ndarray, pivot_m: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    """Unit horizontal direction the pendulum leans towards (from the pivot to the
    CoM's ground projection); ``fallback`` (or +x) when the CoM is right above it."""
    r = np.asarray(com_m, dtype=float) - np.asarray(pivot_m, dtype=float)
    h = np.array([r[0], r[1], 0.0])
    n = float(np.linalg.norm(h))
    if n < 1e-9:
        f = np.array([1.0, 0.0, 0.0]) if fallback is None else np.asarray(fallback, dtype=float)
        return f / max(float(np.linalg.norm(f)), 1e-12)
    return h / n


def small_angle_theta(theta0_rad: float, omega0_rad_s: float, t_s, *, length_m: float, mass_kg: float,
                      k_a_Nm_per_rad: float = 0.0, g_mps2: float = 9.81):
    """Closed-form solution of eq. 16 linearised (sin theta ~ theta).

    ``m l^2 theta_dd = (m l g - k_a) theta``: with ``w^2 = g / l - k_a / (m l^2)``,
    ``theta = theta0 cosh(w t) + omega0 / w sinh(w t)`` for ``w^2 > 0`` (falling),
    ``cos``/``sin`` for ``w^2 < 0`` (a stiff ankle holds the body), linear for 0.
    """
    t = np.asarray(t_s, dtype=float)
    w2 = g_mps2 / length_m - k_a_Nm_per_rad / (mass_kg * length_m**2)
    if abs(w2) < 1e-12:
        return theta0_rad + omega0_rad_s * t
    if w2 > 0:
        w = math.sqrt(w2)
        return theta0_rad * np.cosh(w * t) + omega0_rad_s / w * np.sinh(w * t)
    w = math.sqrt(-w2)
    return theta0_rad * np.cos(w * t) + omega0_rad_s / w * np.sin(w * t)


def _accel(c: np.ndarray, v: np.ndarray, t: float, *, pivot: np.ndarray, mass: float, k_a: float,
           landing: np.ndarray | None, k_b: float, c_b: float, rest: float | None, leg_damping: float,
           push: Callable[[float], np.ndarray] | None, leg: LegProfile | None,
           unilateral: bool, cop: np.ndarray | None = None,
           landing_cop: np.ndarray | None = None,
           min_vertical_N: float | None = None) -> tuple[np.ndarray, float, float]:
    """CoM acceleration and the two leg forces (stance, spring) at one state."""
    a_ext = GRAVITY_VECTOR.copy()
    if push is not None:
        a_ext = a_ext + np.asarray(push(t), dtype=float) / mass
    r = c - pivot
    l = float(np.linalg.norm(r))
    rh = r / l
    # ankle spring (eq. 16): torque -k_a theta about the axis normal to the tilt plane,
    # i.e. a force -k_a theta / l along e_theta (the direction theta grows)
    if k_a != 0.0:
        theta = math.atan2(math.hypot(r[0], r[1]), r[2])
        horiz = np.array([r[0], r[1], 0.0])
        hn = float(np.linalg.norm(horiz))
        if hn > 1e-12:
            u = horiz / hn
            e_theta = math.cos(theta) * u - math.sin(theta) * Z_UP
            a_ext = a_ext - (k_a * theta / l) * e_theta / mass
    f_spring = 0.0
    if landing is not None and rest is not None and k_b > 0.0:
        d = c - landing
        x = float(np.linalg.norm(d))
        xdot = float(d @ v) / x
        f_spring = k_b * max(0.0, rest - x) - c_b * xdot if rest > x else 0.0  # eq. 18 (+ damper)
        f_spring = max(0.0, f_spring)  # compression only: a foot cannot pull
        if f_spring > 0.0:
            e = d / x
            if landing_cop is not None:
                w = c - landing_cop
                e = w / float(np.linalg.norm(w))
            a_ext = a_ext + f_spring * e / mass
    # stance leg: rigid (eq. 16) with the initial length rate damped out, or following
    # a prescribed length profile (Baumgarte-stabilised)
    ldot = float(v @ rh)
    if leg is not None:
        lp, lpd, lpdd = leg.at(t)
        lddot_des = lpdd - 2.0 * leg_damping * (ldot - lpd) - leg_damping**2 * (l - lp)
    else:
        lddot_des = -leg_damping * ldot
    # the stance force acts along the leg, or (with a separate CoP) from the CoP through
    # the CoM: an ankle torque puts the ground reaction's CoP ahead of the ankle
    u = rh
    if cop is not None:
        w = c - cop
        u = w / float(np.linalg.norm(w))
    mu = (lddot_des - float(rh @ a_ext) - (float(v @ v) - ldot * ldot) / l) / max(float(rh @ u), 1e-6)
    if unilateral and mu < 0.0:
        mu = 0.0  # a leg cannot pull: it extends freely instead
    if min_vertical_N is not None and u[2] > 1e-6 and mass * mu * u[2] < min_vertical_N:
        mu = min_vertical_N / (mass * u[2])  # the foot rolls up on its toes: the CoM leaves the sphere
    return a_ext + mu * u, mass * mu, f_spring


def simulate_ipm(com0_m, vel0_mps, pivot_m, *, t0_s: float, duration_s: float, dt_s: float, mass_kg: float,
                 k_a_Nm_per_rad: float = 0.0, landing_m=None, k_b_N_per_m: float = 0.0, c_b_Ns_per_m: float = 0.0,
                 rest_length_m: float | None = None, leg_damping_per_s: float = 20.0,
                 push_force_N: Callable[[float], np.ndarray] | None = None,
                 leg_profile: LegProfile | None = None, unilateral: bool = False, cop_m=None,
                 landing_cop_m=None, stop: Callable[[np.ndarray, np.ndarray], bool] | None = None,
                 min_vertical_N: float | None = None) -> IpmPath:
    """Integrate eq. 16 (no ``landing_m``) or eq. 17 (with it) from ``(com0, vel0)``.

    Args:
        com0_m, vel0_mps: CoM position [m] and velocity [m/s] at ``t0_s``.
        pivot_m: the stance pivot on the floor [m].
        t0_s: start time [s]; duration_s: how long [s]; dt_s: sample step [s] (RK4).
        mass_kg: body mass [kg]. k_a_Nm_per_rad: ankle spring [N m/rad] (eq. 16).
        landing_m: landing point [m] (after touchdown); k_b_N_per_m: leg spring [N/m];
        c_b_Ns_per_m: a damper along the landing leg [N s/m] (EXTENSION, see the planner).
        rest_length_m: its rest length x_c [m] (default: the distance at the start).
        leg_damping_per_s: rate [1/s] at which the stance leg's initial length rate decays
            (or, with ``leg_profile``, the stiffness of the length tracking).
        leg_profile: a prescribed stance-leg length (:class:`LegProfile`), else rigid.
        unilateral: the stance leg cannot pull (its force is clamped at 0 and it extends).
        cop_m: where the stance force meets the floor (the CoP) when it is not the pivot:
            the leg pivots at ``pivot_m`` (the ankle) and an ankle torque moves the CoP to
            ``cop_m`` (the edge of the foot); the force then acts from the CoP through the
            CoM (no angular momentum about the CoM), its size keeping the leg's length.
        landing_cop_m: where the landing leg's force meets the floor when it is not the
            landing point (the landed foot's ankle torque moves its CoP towards its toe):
            the spring's size from its compression, its line from this CoP through the CoM.
        push_force_N: force on the CoM [N] as a function of time [s] (the push).
        stop: optional ``stop(com, vel) -> bool`` checked after every step (ends early).
        min_vertical_N: EXTENSION: the stance force's vertical part never drops below this
            [N] (the step's QP bound, ``StepParams.balance``'s ``min_vertical_force_bw``): where the rigid
            leg would need less (a fast vault: the 120 Ns walking push's pendulum needed
            -0.3 body weights, a leg pulling the body down), the force stays at the bound
            and the CoM rises off the leg's sphere, the stance foot rolling up on its toes,
            as the QP's motion does. None: eq. 16's rigid leg.
    """
    c = np.array(com0_m, dtype=float)
    v = np.array(vel0_mps, dtype=float)
    pivot = np.array(pivot_m, dtype=float)
    landing = None if landing_m is None else np.array(landing_m, dtype=float)
    rest = rest_length_m
    if landing is not None and rest is None:
        rest = float(np.linalg.norm(c - landing))
    kw = dict(pivot=pivot, mass=mass_kg, k_a=k_a_Nm_per_rad, landing=landing, k_b=k_b_N_per_m, c_b=c_b_Ns_per_m,
              rest=rest,
              leg_damping=leg_damping_per_s, push=push_force_N, leg=leg_profile, unilateral=unilateral,
              cop=None if cop_m is None else np.asarray(cop_m, dtype=float),
              landing_cop=None if landing_cop_m is None else np.asarray(landing_cop_m, dtype=float),
              min_vertical_N=min_vertical_N)
    n = max(1, int(round(duration_s / dt_s)))
    T, C, V, A, FS, FB = [], [], [], [], [], []
    t = t0_s
    err = np.seterr(all="ignore")  # a diverging pendulum (a body that cannot be held) ends the path
    try:
        T, C, V, A, FS, FB = _integrate(c, v, t, t0_s, n, dt_s, kw, stop)
    finally:
        np.seterr(**err)
    return IpmPath(t_s=np.array(T), com_m=np.array(C), com_vel_mps=np.array(V), com_acc_mps2=np.array(A),
                   stance_force_N=np.array(FS), spring_force_N=np.array(FB), pivot_m=pivot, landing_m=landing,
                   rest_length_m=rest)


def _integrate(c, v, t, t0_s, n, dt_s, kw, stop):
    """RK4 of :func:`_accel` from ``(c, v)`` for ``n`` steps; stops early at ``stop`` or
    when the state is no longer finite (the last finite sample ends the path)."""
    T, C, V, A, FS, FB = [], [], [], [], [], []
    for i in range(n + 1):
        a, fs, fb = _accel(c, v, t, **kw)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(c)) and np.all(np.isfinite(v))) and T:
            break
        T.append(t)
        C.append(c.copy())
        V.append(v.copy())
        A.append(a)
        FS.append(fs)
        FB.append(fb)
        if i == n or (stop is not None and i > 0 and stop(c, v)):
            break
        # RK4; the push is sampled at the step's start (it is piecewise constant on the grid)
        h = dt_s
        k1v, k1c = a, v
        k2v = _accel(c + 0.5 * h * k1c, v + 0.5 * h * k1v, t, **kw)[0]
        k2c = v + 0.5 * h * k1v
        k3v = _accel(c + 0.5 * h * k2c, v + 0.5 * h * k2v, t, **kw)[0]
        k3c = v + 0.5 * h * k2v
        k4v = _accel(c + h * k3c, v + h * k3v, t, **kw)[0]
        k4c = v + h * k3v
        c = c + h / 6.0 * (k1c + 2 * k2c + 2 * k3c + k4c)
        v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        t = t0_s + (i + 1) * dt_s
    return T, C, V, A, FS, FB

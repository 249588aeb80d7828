"""The push: a force [N] on a point of a body, constant over a time window.

Directions live in the internal frame (x forward, y left, z up). ``from`` names where the
pusher stands: ``behind`` pushes the character forward (+x), ``front`` backward (-x),
``left`` towards the character's right (-y), ``right`` towards its left (+y).
``direction_deg`` is the direction the force points, in the horizontal plane,
counter-clockwise seen from above from +x (0 = forward, 90 = to the character's left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .conventions import TIME_TOLERANCE_S

FROM_DIRECTIONS_DEG = {"behind": 0.0, "front": 180.0, "left": -90.0, "right": 90.0}
"""``from`` -> direction the force points [deg] (see module docstring)."""

PROFILES = ("constant", "half-sine")


@dataclass(frozen=True)
class PushSpec:
    """A resolved push.

    Attributes:
        force_vector_N: the peak force in the internal (world) frame [N].
        start_s: when the force starts [s].
        duration_s: how long it lasts [s].
        body: the rig segment it acts on.
        point_m: point of application in that segment's frame [m].
        profile: ``constant`` (the paper's rectangular push) or ``half-sine``.
        source: how the direction was given (``from: behind``, ``direction_deg: 30``, ...).
    """

    force_vector_N: tuple[float, float, float]
    start_s: float
    duration_s: float
    body: str
    point_m: tuple[float, float, float]
    profile: str = "constant"
    source: str = ""

    @property
    def force_N(self) -> float:
        """Peak force magnitude [N]."""
        return float(np.linalg.norm(self.force_vector_N))

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def impulse_Ns(self) -> float:
        """Magnitude of the impulse [N s] (integral of the force over the window)."""
        shape = 1.0 if self.profile == "constant" else 2.0 / math.pi
        return self.force_N * self.duration_s * shape

    def impulse_between_Ns(self, t0_s: float, t1_s: float) -> float:
        """Magnitude of the impulse that acts within [t0, t1] [N s]: the part of the push
        window inside it (0 when the push starts at or after ``t1_s``)."""
        a, b = max(t0_s, self.start_s), min(t1_s, self.end_s)
        if b <= a or self.duration_s <= 0:
            return 0.0
        if self.profile == "half-sine":
            w = math.pi / self.duration_s
            return self.force_N * (math.cos(w * (a - self.start_s)) - math.cos(w * (b - self.start_s))) / w
        return self.force_N * (b - a)

    def active(self, t_s: float) -> bool:
        return self.start_s - TIME_TOLERANCE_S <= t_s < self.end_s - TIME_TOLERANCE_S

    def force_at(self, t_s: float) -> np.ndarray:
        """Force [N] in the world frame at time ``t_s`` (zero outside the window).

        The window is half-open, [start, end), so a push of duration d sampled at
        step dt acts on exactly round(d / dt) steps.
        """
        if not self.active(t_s):
            return np.zeros(3)
        F = np.asarray(self.force_vector_N, dtype=float)
        if self.profile == "half-sine":
            return F * math.sin(math.pi * (t_s - self.start_s) / self.duration_s)
        return F.copy()

    def mean_force_over(self, t0_s: float, t1_s: float) -> np.ndarray:
        """Mean force over [t0, t1) [N], exactly: what a step of the integrator must feel
        for the impulse to be right when the push starts or ends inside the step. Every
        phase's simulation step samples the push this way (planted balance over its planted
        step, the step's QP over a simulation step); :meth:`force_at` is the force as a
        function of time, for the pendulum models that integrate it themselves."""
        h = t1_s - t0_s
        if h <= 0:
            return self.force_at(t0_s)
        a, b = max(t0_s, self.start_s), min(t1_s, self.end_s)
        F = np.asarray(self.force_vector_N, dtype=float)
        if b <= a:
            return np.zeros(3)
        if self.profile == "half-sine":
            w = math.pi / self.duration_s
            integral = (math.cos(w * (a - self.start_s)) - math.cos(w * (b - self.start_s))) / w
            return F * integral / h
        return F * (b - a) / h


def direction_from_deg(direction_deg: float) -> np.ndarray:
    """Unit horizontal vector for a force direction [deg] (0 = +x, 90 = +y)."""
    a = math.radians(direction_deg)
    return np.array([math.cos(a), math.sin(a), 0.0])

"""The body's state, ``State(t, q, v)``, and the one integrator every phase advances it with.

Units: SI; ``q`` Pinocchio configuration (free-flyer first), ``v`` its tangent velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class State:
    """Time [s], configuration and velocity of the body at one simulation step."""

    t: float
    q: np.ndarray
    v: np.ndarray


def integrate(model, q: np.ndarray, v: np.ndarray, a: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """One step of the semi-implicit midpoint rule on the configuration manifold:
    ``q <- integrate(q, (v + a dt / 2) dt)`` (``pinocchio.integrate``: the free-flyer's
    rotation stays a rotation), ``v <- v + a dt``. Exact for a constant acceleration over
    the step, so the push's impulse and the CoM's parabola come out right at any rate."""
    import pinocchio as pin

    q_next = pin.integrate(model, q, (v + 0.5 * a * dt_s) * dt_s)
    return q_next, v + a * dt_s

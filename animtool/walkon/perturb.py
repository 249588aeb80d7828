"""A stand-in for "after a recovery": a walk frame perturbed.

Used by the tests and the demo to exercise the walk-on without the generator: a frame of
the walk with its root shifted sideways (the planted feet held where they are by the leg
IK, the swing leg carried with the body), its velocity scaled (a slowed walker), and the
planted soles' velocities made consistent with them standing still
(:func:`animtool.walking.contact_consistent_velocity`).
"""

from __future__ import annotations

import math

import numpy as np

from .blend import State
from .kin import Kin, root_yaw


def perturbed_state(rig, walk, frame: int, *, lateral_m: float = 0.10, speed_factor: float = 0.6,
                    t_s: float = 0.0) -> tuple[State, list[str]]:
    """The walk's frame ``frame`` with the root moved ``lateral_m`` [m] to its left (negative:
    right), the feet down held, the velocity times ``speed_factor``; (state, feet down)."""
    from ..walking import contact_consistent_velocity, feet_down_at

    kin = Kin(rig)
    q = np.array(walk.q[frame], dtype=float)
    down = feet_down_at(rig, q, [f for j, f in enumerate(walk.feet) if walk.contacts[frame, j]])
    soles = {f: kin.sole(q, f) for f in down}
    yaw = root_yaw(q)
    q[0] += -math.sin(yaw) * lateral_m
    q[1] += math.cos(yaw) * lateral_m
    for f in down:
        q, _ = kin.solve_leg(q, f, soles[f])
    v = np.asarray(walk.v[frame], dtype=float) * float(speed_factor)
    v = contact_consistent_velocity(rig, q, v, down)
    return State(float(t_s), q, v), down

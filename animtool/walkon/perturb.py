"""A stand-in for "after a recovery": a walk frame perturbed.

Used by the tests and the demo to exercise the walk-on without the generator: a frame of
the walk with its root shifted sideways (the planted feet held where they are by the leg
IK, the swing leg carried with the body), its velocity scaled (a slowed walker), and the
planted soles' velocities made consistent with them standing still
(:func:`animtool.walking.contact_consistent_velocity`). The planted feet are put on the
floor as a recovery leaves them (:mod:`animtool.walkon.planted`: flat where they lie,
at their own pitch about their heel or ball line), not with the retargeted walk's few
millimetres of roll and dip.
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
    # the feet down as a recovery leaves them: on the floor (the walk's sole placed flat
    # where it lies and rolled to its own pitch about its pivot line, no roll or dip)
    from .planted import SoleGeometry, pitch_yaw

    soles = {}
    for f in down:
        geo = SoleGeometry(rig.segment(f))
        M = kin.sole(q, f)
        xy, yaw = geo.flat_of(M)
        soles[f] = geo.placement(xy, yaw, pitch_yaw(M)[0])
    yaw = root_yaw(q)
    q[0] += -math.sin(yaw) * lateral_m
    q[1] += math.cos(yaw) * lateral_m
    for f in down:
        q, _ = kin.solve_leg(q, f, soles[f])
    v = np.asarray(walk.v[frame], dtype=float) * float(speed_factor)
    v = contact_consistent_velocity(rig, q, v, down)
    return State(float(t_s), q, v), down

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
from .kin import Kin, fix_feet, root_yaw


def perturbed_state(rig, walk, frame: int, *, lateral_m: float = 0.10, speed_factor: float = 0.6,
                    t_s: float = 0.0, toward_stance: bool = True) -> tuple[State, list[str]]:
    """The walk's frame ``frame`` with the root moved ``lateral_m`` [m] sideways, the feet
    down held, the velocity times ``speed_factor``; (state, feet down).

    ``toward_stance``: the root moves toward the side of the foot down (in double support
    the right-hand one of the rig's feet order's last), as a sideways push from the other
    side leaves a walker caught on that leg; otherwise ``lateral_m`` > 0 is to the left.
    (Moved 10 cm away from a single stance foot, the hip of the CMU walkers' narrow gait
    is out of the leg's reach.)"""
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
    side = float(lateral_m)
    if toward_stance and down:
        left = (-math.sin(yaw), math.cos(yaw))
        M = kin.sole(q, down[-1])
        rel = (M.translation[0] - q[0]) * left[0] + (M.translation[1] - q[1]) * left[1]
        side = abs(side) * (1.0 if rel > 0 else -1.0)
    q[0] += -math.sin(yaw) * side
    q[1] += math.cos(yaw) * side
    # the legs reach the held soles (rolling further over their pivot line where the
    # shifted hip needs it, as the blend's foot holding does)
    cont = np.array([[f in down for f in kin.feet]])
    Q, _ = fix_feet(kin, q[None, :], cont, {f: [soles[f]] for f in down})
    q = Q[0]
    v = np.asarray(walk.v[frame], dtype=float) * float(speed_factor)
    v = contact_consistent_velocity(rig, q, v, down)
    return State(float(t_s), q, v), down

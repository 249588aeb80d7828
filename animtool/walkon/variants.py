"""Variants of a retargeted walk: time-scaled and mirrored (left-right).

``time_scaled(walk, factor)`` plays the walk ``factor`` times faster (the same poses, the
same stride, cadence and speed times ``factor``), resampled at the walk's own frame rate:
frame ``i`` of the result is the walk at ``t = i * factor / fps``, interpolated on the
configuration manifold (:func:`pinocchio.interpolate`); velocities are scaled by
``factor``, contacts and gait events are carried to the new times.

``mirrored(rig, walk)`` reflects the walk in the world's x-z plane (y -> -y): the root's
path and orientation are reflected, each joint's angles go to its mirror segment
(``Left*`` <-> ``Right*``) with the signs that make the reflected rotation, the feet's
contacts and events swap. A rig whose right side mirrors its left (``mirror_of``) maps
each angle onto the same angle of the other side; the signs are derived from the axes, so
any rig whose sides are reflections works.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import InputError
from .kin import matrix_to_quat_xyzw, quat_xyzw_to_matrix

M_Y = np.diag([1.0, -1.0, 1.0])
"""The reflection y -> -y."""


def time_scaled(walk, factor: float):
    """The walk played ``factor`` times as fast (``factor`` > 0), same frame rate."""
    import pinocchio as pin

    f = float(factor)
    if not (math.isfinite(f) and f > 0.0):
        raise InputError(f"a time scale must be a positive number, got {factor!r}")
    fps = float(walk.fps)
    T = (walk.frames - 1) / fps
    n = math.floor(T / f * fps + 1e-9) + 1
    if n < 2:
        raise InputError(f"the walk ({T:.2f} s) played {f:g} times as fast is shorter than two frames")
    model = walk.rig.model
    Q = np.empty((n, walk.q.shape[1]))
    V = np.empty((n, walk.v.shape[1]))
    idx = np.empty(n, dtype=int)
    for i in range(n):
        s = i * f  # source frame (fractional)
        a = min(math.floor(s), walk.frames - 1)
        b = min(a + 1, walk.frames - 1)
        u = s - a
        Q[i] = pin.interpolate(model, walk.q[a], walk.q[b], u) if b != a else walk.q[a]
        V[i] = ((1 - u) * walk.v[a] + u * walk.v[b]) * f
        idx[i] = min(round(s), walk.frames - 1)

    def retime(e):
        t = e.time_s / f
        return replace(e, time_s=t, frame=round(t * fps))

    events = [retime(e) for e in walk.events if e.time_s / f <= (n - 1) / fps + 1e-9]
    stances = [replace(s, start=round(s.start / f), end=min(round(s.end / f), n - 1),
                       heel_strike_s=s.heel_strike_s / f, toe_off_s=s.toe_off_s / f,
                       foot_flat_s=None if s.foot_flat_s is None else s.foot_flat_s / f,
                       heel_off_s=None if s.heel_off_s is None else s.heel_off_s / f,
                       mid_stance_s=s.mid_stance_s / f,
                       single_support_s=(None if s.single_support_s is None
                                         else tuple(x / f for x in s.single_support_s)))
               for s in walk.stances]
    steps = [replace(s, time_s=s.time_s / f, duration_s=s.duration_s / f) for s in walk.steps]
    return replace(walk, q=Q, v=V, contacts=walk.contacts[idx].copy(), heel_contacts=walk.heel_contacts[idx].copy(),
                   toe_contacts=walk.toe_contacts[idx].copy(), events=events, stances=stances, steps=steps,
                   name=f"{walk.name}@x{f:g}")


def mirror_name(name: str) -> str:
    """``LeftFoot`` <-> ``RightFoot``; a central name is its own mirror."""
    if name.startswith("Left"):
        return "Right" + name[4:]
    if name.startswith("Right"):
        return "Left" + name[5:]
    return name


def _axis_vec(a: str) -> np.ndarray:
    from ..rig import signed_axis

    return signed_axis(a)


def mirror_map(rig) -> tuple[np.ndarray, np.ndarray]:
    """(index, sign) over the joint angles: mirrored ``q[k] = sign[k] * q[index[k]]`` for
    the joint entries (the root's 7 entries are handled apart). A hinge about axis ``a``
    reflected is a hinge about ``M a`` by the opposite angle (a reflection reverses
    rotation senses), so an angle maps with sign -1 onto an axis equal to ``M a`` and +1
    onto ``-M a``."""
    index = np.arange(rig.nq)
    sign = np.ones(rig.nq)
    for s in rig.joints:
        p = rig.segment(mirror_name(s.name))
        if p.nq != s.nq:
            raise InputError(f"rig {rig.name!r}: {s.name} and {p.name} have different joints; it cannot be mirrored")
        for i in range(s.nq):
            ma = M_Y @ _axis_vec(s.axes[i])
            pa = _axis_vec(p.axes[i])
            if np.allclose(pa, ma):
                sg = -1.0
            elif np.allclose(pa, -ma):
                sg = 1.0
            else:
                raise InputError(f"rig {rig.name!r}: {p.name} axis {p.axes[i]} is not the mirror of {s.name} axis "
                                 f"{s.axes[i]}; the rig cannot be mirrored")
            index[p.idx_q + i] = s.idx_q + i
            sign[p.idx_q + i] = sg
    return index, sign


def mirror_q(rig, q: np.ndarray, index: np.ndarray | None = None, sign: np.ndarray | None = None) -> np.ndarray:
    """One configuration reflected (y -> -y)."""
    if index is None or sign is None:
        index, sign = mirror_map(rig)
    out = sign * np.asarray(q, dtype=float)[index]
    out[0:3] = M_Y @ q[0:3]
    R = quat_xyzw_to_matrix(q[3:7])
    out[3:7] = matrix_to_quat_xyzw(M_Y @ R @ M_Y)
    return out


def mirrored(rig, walk):
    """The walk reflected left-right (see the module)."""
    index, sign = mirror_map(rig)
    Q = np.array([mirror_q(rig, q, index, sign) for q in walk.q])
    for i in range(1, len(Q)):  # quaternion signs continuous
        if np.dot(Q[i, 3:7], Q[i - 1, 3:7]) < 0:
            Q[i, 3:7] *= -1.0
    # velocities: joint rates as the angles, the root's linear (local) reflected, its
    # angular (a pseudo-vector) reflected and reversed
    vidx = np.arange(rig.nv)
    vsign = np.ones(rig.nv)
    for s in rig.joints:
        p = rig.segment(mirror_name(s.name))
        for i in range(s.nq):
            vidx[p.idx_v + i] = s.idx_v + i
            vsign[p.idx_v + i] = sign[p.idx_q + i]
    V = vsign * np.asarray(walk.v)[:, vidx]
    V[:, 0:3] = np.asarray(walk.v)[:, 0:3] @ M_Y.T
    V[:, 3:6] = -(np.asarray(walk.v)[:, 3:6] @ M_Y.T)
    feet = tuple(walk.feet)
    col = [feet.index(mirror_name(f)) for f in feet]

    def mev(e):
        x, y, z = e.position_m
        return replace(e, foot=mirror_name(e.foot), position_m=(x, -y, z))

    stances = [replace(s, foot=mirror_name(s.foot), heel_m=(s.heel_m[0], -s.heel_m[1], s.heel_m[2]))
               for s in walk.stances]
    steps = [replace(s, foot=mirror_name(s.foot), width_m=-s.width_m) for s in walk.steps]
    return replace(walk, q=Q, v=V, contacts=walk.contacts[:, col].copy(),
                   heel_contacts=walk.heel_contacts[:, col].copy(),
                   toe_contacts=walk.toe_contacts[:, col].copy(), events=[mev(e) for e in walk.events],
                   stances=stances, steps=steps, name=f"{walk.name}@mirrored")


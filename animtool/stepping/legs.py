"""Closed-form leg geometry: the hip, knee and ankle angles that put a foot where asked.

A leg of this rig is a ball hip (three hinges ``y, +-x, +-z``), a hinge knee (``y``)
and a ball ankle (``y, +-x, +-z``), the thigh and shank along the segment's ``-z`` at
zero angles. Given the pelvis placement and the sole placement:

* the knee flexion follows from the hip-ankle distance (law of cosines), bounded below
  by ``knee_min_rad`` (a leg reaching further is clamped: the foot falls short along
  the hip-ankle line, reported as ``reach_excess_m``);
* the hip's two pointing angles put the ankle on the hip-ankle line; its third angle
  (the swivel about that line) is chosen so the ankle needs no abduction (the knee
  points where the foot points);
* the ankle's angles are what is left between the shank and the sole.

This is the inner part of :class:`animtool.stepping.ik.LowerBodyIK`: the IK's
pseudo-inverse iteration (fig. 10) moves the pelvis until the CoM is on target, with the
legs solved here at every iterate, so the feet are always exactly placed and the chain is
never caught at the straight-knee singularity or at a joint range.

Units: metres, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import RigError


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yxz_angles(R: np.ndarray) -> tuple[float, float, float]:
    """(a, b, c) with ``R = Ry(a) Rx(b) Rz(c)``."""
    b = math.asin(min(1.0, max(-1.0, -float(R[1, 2]))))
    a = math.atan2(float(R[0, 2]), float(R[2, 2]))
    c = math.atan2(float(R[1, 0]), float(R[1, 1]))
    return a, b, c


def _hip(swivel: float, w0: float, w2: float, d1: float, a_d: float) -> tuple:
    """The hip's pointing angles (a, b) for a swivel [rad] that put the ankle (at ``(w0, 0,
    w2)`` from the hip at zero hip angles, the knee bent) on the hip-ankle line ``d`` (its
    y component ``d1``, ``a_d = atan2(d0, d2)``) [m]; returns ``(a, b, ca, sa, cb, sb,
    cs, ss)``, the cosines and sines :func:`_ankle_twist` and :func:`_ankle_angles` use.
    ``Ry(a) Rx(b) Rz(swivel)`` in scalar arithmetic (:func:`rot_y`, :func:`rot_x`,
    :func:`rot_z` in matrix form)."""
    two_pi = 2 * math.pi
    cs, ss = math.cos(swivel), math.sin(swivel)
    u0, u1, u2 = cs * w0, ss * w0, w2  # Rz(swivel) w
    rho = math.hypot(u1, u2)
    phi = math.atan2(u2, u1)
    cb_ = min(1.0, max(-1.0, d1 / max(rho, 1e-12)))
    ac = math.acos(cb_)
    c1, c2 = ac - phi, -ac - phi
    b = c1 if abs(math.remainder(c1, two_pi)) <= abs(math.remainder(c2, two_pi)) else c2
    b = math.remainder(b, two_pi)
    cb, sb = math.cos(b), math.sin(b)
    v0, v2 = u0, sb * u1 + cb * u2  # Rx(b) u (its x and z)
    a = math.remainder(a_d - math.atan2(v0, v2), two_pi)
    return a, b, math.cos(a), math.sin(a), cb, sb, cs, ss


def _column1(h: tuple) -> tuple:
    """Column 1 of ``Ry(a) Rx(b) Rz(swivel) Ry(knee)`` (the knee's y turns no y)."""
    _, _, ca, sa, cb, sb, cs, ss = h
    return (-ca * ss + sa * sb * cs, cb * cs, sa * ss + ca * sb * cs)


def _dot(m: tuple, S: list, j: int) -> float:
    """``(M^T S)[i, j]`` for ``m`` column i of M."""
    return m[0] * S[0][j] + m[1] * S[1][j] + m[2] * S[2][j]


def _ankle_twist(h: tuple, S: list) -> float:
    """The ankle's third angle for hip angles ``h`` (:func:`_hip`) and the sole's rotation
    ``S`` in the pelvis frame (``R_ank = Ry Rx Rz``: atan2(R_ank[1,0], R_ank[1,1]))."""
    m = _column1(h)
    return math.atan2(_dot(m, S, 0), _dot(m, S, 1))


def _ankle_angles(h: tuple, ck: float, sk: float, S: list) -> tuple[float, float, float]:
    """The ankle's angles (:func:`yxz_angles` of ``R_ank = M^T S``, M = Ry(a) Rx(b)
    Rz(swivel) Ry(knee)) for hip angles ``h`` and the knee's cosine and sine."""
    _, _, ca, sa, cb, sb, cs, ss = h
    b0 = (ca * cs + sa * sb * ss, cb * ss, -sa * cs + ca * sb * ss)  # column 0 of Ry Rx Rz
    b2 = (sa * cb, -sb, ca * cb)  # column 2 of Ry Rx Rz
    m0 = tuple(b0[i] * ck - b2[i] * sk for i in range(3))
    m1 = _column1(h)
    m2 = tuple(b0[i] * sk + b2[i] * ck for i in range(3))
    # yxz_angles reads [1,2], [0,2], [2,2], [1,0], [1,1]
    return (math.atan2(_dot(m0, S, 2), _dot(m2, S, 2)), math.asin(min(1.0, max(-1.0, -_dot(m1, S, 2)))),
            math.atan2(_dot(m1, S, 0), _dot(m1, S, 1)))


@dataclass
class LegSolution:
    """Angles of one leg (hip 3, knee 1, ankle 3, in the rig's axis order and signs) [rad].

    ``reach_excess_m``: how far the ankle target lies beyond the leg's reach (0 when
    reached); ``reach_margin_m``: the signed room left (reach minus distance).
    ``limit_excess_rad``: the largest excursion beyond a joint range (0 when
    all are in range); ``worst``: that joint's name.
    """

    hip: np.ndarray
    knee: float
    ankle: np.ndarray
    reach_excess_m: float
    limit_excess_rad: float
    worst: str | None
    reach_margin_m: float = 0.0

    @property
    def angles(self) -> np.ndarray:
        return np.concatenate([self.hip, [self.knee], self.ankle])


class Leg:
    """One leg of a rig, solved in closed form.

    Args:
        rig: the rig; foot: the foot segment (its parent is the knee, the knee's the hip).
    """

    def __init__(self, rig, foot: str):
        f = rig.segment(foot)
        k = rig.segment(f.parent)
        h = rig.segment(k.parent)
        if not rig.segment(h.parent).is_root:
            raise RigError(f"{foot}: the closed-form leg needs the hip on the root")
        self._signs = []
        for seg, want in ((h, ("y", "x", "z")), (f, ("y", "x", "z"))):
            if len(seg.axes) != 3 or tuple(a.lstrip("-") for a in seg.axes) != want:
                raise RigError(f"{seg.name}: the closed-form leg needs axes y, x, z (signs free), got {seg.axes}")
            if seg.axes[0] != "y":
                raise RigError(f"{seg.name}: the first axis must be +y, got {seg.axes[0]}")
            self._signs.append(np.array([1.0] + [-1.0 if a.startswith("-") else 1.0 for a in seg.axes[1:]]))
        if k.axes != ("y",):
            raise RigError(f"{k.name}: the closed-form leg needs a knee about +y, got {k.axes}")
        for seg in (k, f):
            if abs(seg.offset_m[0]) > 1e-9 or abs(seg.offset_m[1]) > 1e-9 or seg.offset_m[2] >= 0:
                raise RigError(f"{seg.name}: the closed-form leg needs segments along -z")
        self.hip_seg, self.knee_seg, self.foot_seg = h, k, f
        self.hip_offset = np.asarray(h.offset_m, dtype=float)
        self.L1 = float(-k.offset_m[2])
        self.L2 = float(-f.offset_m[2])
        self.ankle_in_sole = np.array([0.0, 0.0, -f.sole_z_m])
        self.iq = np.concatenate([np.arange(s.idx_q, s.idx_q + s.nq) for s in (h, k, f)])
        self.iv = np.concatenate([np.arange(s.idx_v, s.idx_v + s.nq) for s in (h, k, f)])
        self.lower = np.concatenate([h.lower_rad, k.lower_rad, f.lower_rad])
        self.upper = np.concatenate([h.upper_rad, k.upper_rad, f.upper_rad])
        self.names = [f"{h.name}[{i}]" for i in range(3)] + [k.name] + [f"{f.name}[{i}]" for i in range(3)]

    def reach(self, knee_min_rad: float) -> float:
        """Hip-ankle distance at the least knee flexion [m]."""
        k = knee_min_rad
        return math.hypot(self.L2 * math.sin(k), self.L1 + self.L2 * math.cos(k))

    def hip_position(self, oMpelvis) -> np.ndarray:
        return oMpelvis.act(self.hip_offset)

    def ankle_position(self, oMsole) -> np.ndarray:
        return oMsole.act(self.ankle_in_sole)

    def solve(self, oMpelvis, oMsole, knee_min_rad: float = 0.0, swivel0_rad: float = 0.0) -> LegSolution:
        """The leg's angles for a pelvis placement and a sole placement (pin.SE3).

        The rotations are composed in scalar arithmetic (this runs thousands of times per
        planned step: 3x3 numpy products cost more in call overhead than in arithmetic);
        :func:`rot_x`, :func:`rot_y`, :func:`rot_z` and :func:`yxz_angles` state the same
        conventions in matrix form."""
        Rp = oMpelvis.rotation
        d = Rp.T @ (self.ankle_position(oMsole) - self.hip_position(oMpelvis))
        n = float(np.linalg.norm(d))
        L1, L2 = self.L1, self.L2
        n_max = self.reach(knee_min_rad)
        excess = max(0.0, n - n_max)
        if excess > 0.0:
            knee = knee_min_rad
            d = d * (n_max / n)
        else:
            c = (L1 * L1 + L2 * L2 - n * n) / (2 * L1 * L2)
            knee = math.pi - math.acos(min(1.0, max(-1.0, float(c))))
        d0, d1, d2 = (float(x) for x in d)
        ck, sk = math.cos(knee), math.sin(knee)
        w0, w2 = -L2 * sk, -L1 - L2 * ck  # the ankle from the hip at zero hip angles, knee bent
        S = (Rp.T @ oMsole.rotation).tolist()  # the sole's rotation in the pelvis frame
        a_d = math.atan2(d0, d2)
        # the swivel: no ankle abduction (secant on its third angle)
        s0, s1 = swivel0_rad, swivel0_rad + 1e-3
        f0, f1 = _ankle_twist(_hip(s0, w0, w2, d1, a_d), S), _ankle_twist(_hip(s1, w0, w2, d1, a_d), S)
        for _ in range(8):
            if abs(f1) < 1e-10 or abs(f1 - f0) < 1e-14:
                break
            s0, s1, f0 = s1, s1 - f1 * (s1 - s0) / (f1 - f0), f1
            f1 = _ankle_twist(_hip(s1, w0, w2, d1, a_d), S)
        h = _hip(s1, w0, w2, d1, a_d)
        ank_a, ank_b, ank_c = _ankle_angles(h, ck, sk, S)
        sh, sa_ = self._signs
        hip_ = np.array([h[0], h[1], s1]) * sh
        ank = np.array([ank_a, ank_b, ank_c]) * sa_
        vals = np.concatenate([hip_, [knee], ank])
        over = np.maximum(self.lower - vals, vals - self.upper)
        i = int(np.argmax(over))
        return LegSolution(hip=hip_, knee=knee, ankle=ank, reach_excess_m=excess,
                           limit_excess_rad=max(0.0, float(over[i])), worst=self.names[i] if over[i] > 0 else None,
                           reach_margin_m=n_max - n)

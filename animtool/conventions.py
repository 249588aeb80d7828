"""Frames, axes, units and Euler conventions: every conversion lives here.

Internal frame (the rig, Pinocchio, the QP, reports): right-handed, metres,
``x`` forward (the direction the character faces at rest), ``y`` to the character's
left, ``z`` up. Gravity is ``(0, 0, -9.81)`` [m/s^2]. The floor is ``z = 0``.

BVH frame (exports): right-handed, centimetres, ``Y`` up, the character faces ``+Z``,
its left is ``+X``. The map internal -> BVH is the proper rotation
``X_bvh = y, Y_bvh = z, Z_bvh = x`` (a cyclic permutation), so a rotation by an angle
about the internal ``y`` axis is the same angle about BVH ``X``, internal ``z`` is BVH ``Y``
and internal ``x`` is BVH ``Z``.

Euler angles: a channel list such as ``("Z", "X", "Y")`` means ``R = Rz @ Rx @ Ry``
(column vectors, the order the channels are listed in the BVH file, the first is the
outermost rotation).

USD: the stage is written Y up with ``metersPerUnit = 0.01`` to match BVH, so the same
axis map applies.
"""

from __future__ import annotations

import math

import numpy as np

GRAVITY_MPS2 = 9.81
"""Magnitude of gravity [m/s^2]."""

GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY_MPS2])
"""Gravity in the internal frame [m/s^2]."""

M_TO_CM = 100.0

# Internal axis name -> BVH axis name (the rotation map is a permutation).
INTERNAL_TO_BVH_AXIS = {"x": "Z", "y": "X", "z": "Y"}
BVH_TO_INTERNAL_AXIS = {v: k for k, v in INTERNAL_TO_BVH_AXIS.items()}

# P maps internal coordinates to BVH coordinates: v_bvh = P @ v_int.
P_INTERNAL_TO_BVH = np.array(
    [
        [0.0, 1.0, 0.0],  # X_bvh = y
        [0.0, 0.0, 1.0],  # Y_bvh = z
        [1.0, 0.0, 0.0],  # Z_bvh = x
    ]
)

TIME_TOLERANCE_S = 1e-9
"""One tolerance for comparing times [s] (frame times, push windows)."""


def vec_to_bvh_cm(v_m: np.ndarray) -> np.ndarray:
    """Internal vector(s) [m] -> BVH vector(s) [cm]. Works on (..., 3) arrays."""
    return np.asarray(v_m) @ P_INTERNAL_TO_BVH.T * M_TO_CM


def vec_from_bvh_cm(v_cm: np.ndarray, unit_m: float = 0.01) -> np.ndarray:
    """BVH vector(s) in file units -> internal vector(s) [m]. ``unit_m`` is metres per file unit."""
    return np.asarray(v_cm) @ P_INTERNAL_TO_BVH * unit_m


def rot_to_bvh(R_int: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) in the internal frame -> the same rotation in BVH axes."""
    return P_INTERNAL_TO_BVH @ R_int @ P_INTERNAL_TO_BVH.T


def rot_from_bvh(R_bvh: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) in BVH axes -> the same rotation in the internal frame."""
    return P_INTERNAL_TO_BVH.T @ R_bvh @ P_INTERNAL_TO_BVH


def axis_rotation(axis: str, angle_rad: np.ndarray | float) -> np.ndarray:
    """Rotation matrix about a principal axis ``'x'|'y'|'z'`` (either case). Broadcasts."""
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    ax = axis.lower()
    if ax == "x":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif ax == "y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    elif ax == "z":
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    else:
        raise ValueError(f"unknown axis {axis!r}")
    return np.moveaxis(np.array(m, dtype=float), (0, 1), (-2, -1))


def euler_to_matrix(order: str | tuple[str, ...], angles_rad: np.ndarray) -> np.ndarray:
    """Euler angles (..., 3) in channel order -> rotation (..., 3, 3); ``R = R0 @ R1 @ R2``."""
    angles_rad = np.asarray(angles_rad, dtype=float)
    R = axis_rotation(order[0], angles_rad[..., 0])
    for i in (1, 2):
        R = R @ axis_rotation(order[i], angles_rad[..., i])
    return R


_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def matrix_to_euler(order: str | tuple[str, ...], R: np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) -> Euler angles (..., 3) [rad] for a Tait-Bryan channel order.

    ``order`` is three distinct axes, e.g. ``"ZXY"``: ``R = Rz(a0) @ Rx(a1) @ Ry(a2)``.
    The middle angle is in [-pi/2, pi/2].
    """
    i, j, k = (_AXIS_INDEX[a.lower()] for a in order)
    if len({i, j, k}) != 3:
        raise ValueError(f"only Tait-Bryan orders are supported, got {order!r}")
    # parity: +1 for cyclic (xyz, yzx, zxy), -1 otherwise
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    R = np.asarray(R, dtype=float)
    # For R = Ri(a) Rj(b) Rk(c):  R[i, k] = sign * sin(b)
    sb = np.clip(sign * R[..., i, k], -1.0, 1.0)
    b = np.arcsin(sb)
    a = np.arctan2(-sign * R[..., j, k], R[..., k, k])
    c = np.arctan2(-sign * R[..., i, j], R[..., i, i])
    return np.stack([a, b, c], axis=-1)


def yaw_only(R: np.ndarray) -> np.ndarray:
    """The upright rotation (about ``z``) with the heading of ``R`` (where its ``x`` axis
    points, seen from above)."""
    yaw = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def unwrap_angles(angles_rad: np.ndarray) -> np.ndarray:
    """Unwrap Euler angle tracks (frames, ...) along time so they do not jump by 2 pi."""
    return np.unwrap(np.asarray(angles_rad, dtype=float), axis=0)

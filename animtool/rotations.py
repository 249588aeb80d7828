"""Batched rotation helpers on arrays of 3-vectors and 3x3 matrices (``...`` leading axes):
unit vectors, skew matrices, axis-angle rotations, the smallest rotation between two
directions and a rotation's angle. Used by the retarget and the foot lock."""

from __future__ import annotations

import numpy as np


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def axis_angle_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about unit ``axis`` (..., 3) by ``angle`` (...) [rad]."""
    K = _skew(_unit(np.asarray(axis, dtype=float)))
    a = np.asarray(angle, dtype=float)[..., None, None]
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * (K @ K)


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotations (..., 3, 3) taking directions ``a`` onto ``b`` (..., 3)."""
    a, b = np.broadcast_arrays(_unit(np.asarray(a, dtype=float)), _unit(np.asarray(b, dtype=float)))
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    K = _skew(v)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = np.eye(3) + K + (K @ K) / np.maximum(1.0 + c, 1e-12)[..., None, None]
    opposite = c < -1.0 + 1e-9
    if np.any(opposite):
        aa = a[opposite]
        helper = np.where(np.abs(aa[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        axis = _unit(np.cross(aa, helper))
        R[opposite] = axis_angle_matrix(axis, np.full(len(aa), np.pi))
    return R


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle [rad] of rotations (..., 3, 3)."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))

"""Planted soles that cannot slide: a stance as a flat placement and a pitch per frame.

Problem
    A retargeted walk's stance feet are held at a heel and a toe point by the foot lock,
    but the rest of the sole turns about them a little (roll, yaw), so its corners move
    along the floor by 3-11 mm in a stance (``animtool check`` on the CMU walks), and a
    sole edge dips up to 5 mm under the floor.

Strategy
    A stance is described by where the sole lies when flat (``xy`` of the sole origin and
    its heading ``yaw``, on the floor) and by the sole's pitch per frame. Toe up (pitch < 0,
    after heel strike) the sole turns about its heel line (the back of the outline);
    toe down (pitch > 0, heel off) about its ball line, the toes bent flat on the floor
    (a rigid sole: about its tip), the pitch at most the toes' range. Roll is level. Every
    sole point then stays on or above the floor and the points on the pivot line do not
    move: no slide by construction, whatever the pitch sequence.

Conventions: the sole frame's rotation is ``Rz(yaw) Ry(pitch)``; a positive rotation
about the sole's y axis points its toes down.
"""

from __future__ import annotations

import math

import numpy as np

from ..balance.frame import toes_bend


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pitch_yaw(M) -> tuple[float, float]:
    """The sole's pitch (toes down positive) and heading [rad] of a placement."""
    R = np.asarray(M.rotation)
    return math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0])), math.atan2(R[1, 0], R[0, 0])


class SoleGeometry:
    """A foot's pivot lines in its sole frame: the heel line ``x_heel`` and the ball line
    ``x_ball`` (the tip for a rigid sole), at the outline's mean width ``y_mid`` [m]."""

    def __init__(self, seg):
        s = np.asarray(seg.sole_m, dtype=float)
        self.x_heel = float(s[:, 0].min())
        self.bends = toes_bend(seg)
        self.x_ball = float(seg.ball_x_m) if self.bends else float(s[:, 0].max())
        self.y_mid = float(np.mean(s[:, 1]))
        self.pitch_max = float(seg.toe_max_rad) if self.bends else math.radians(80.0)

    def pivot_x(self, pitch: float) -> float:
        return self.x_heel if pitch < 0.0 else self.x_ball

    def flat_of(self, M) -> tuple[np.ndarray, float]:
        """Where the sole placed at ``M`` lies when turned back flat about the pivot line it
        stands on (its heel line toe up, its ball line toe down): (origin xy [m], yaw)."""
        pitch, yaw = pitch_yaw(M)
        x = self.pivot_x(pitch)
        p = np.asarray(M.rotation) @ np.array([x, self.y_mid, 0.0]) + np.asarray(M.translation)
        o = p[:2] - (_rz(yaw) @ np.array([x, self.y_mid, 0.0]))[:2]
        return o, yaw

    def pivot_of(self, M) -> np.ndarray:
        """The middle of the pivot line (heel line toe up, ball line toe down) of a sole at
        placement ``M``, world [m]."""
        x = self.pivot_x(pitch_yaw(M)[0])
        return np.asarray(M.rotation) @ np.array([x, self.y_mid, 0.0]) + np.asarray(M.translation)

    def turned_about_pivot(self, M, dR: np.ndarray, dp: np.ndarray):
        """``M`` turned by ``dR`` about its pivot line's middle, then shifted by ``dp``."""
        import pinocchio as pin

        c = self.pivot_of(M)
        R = np.asarray(dR) @ np.asarray(M.rotation)
        return pin.SE3(R, c + np.asarray(dR) @ (np.asarray(M.translation) - c) + np.asarray(dp))

    def placement(self, xy: np.ndarray, yaw: float, pitch: float):
        """The sole placement (pin.SE3) of a foot flat at ``xy``, ``yaw``, turned by ``pitch``
        about the pivot line for that pitch (clamped to the toes' range)."""
        import pinocchio as pin

        pitch = min(float(pitch), self.pitch_max)
        x = self.pivot_x(pitch)
        Rz = _rz(yaw)
        pivot = np.array([xy[0], xy[1], 0.0]) + Rz @ np.array([x, self.y_mid, 0.0])
        R = Rz @ _ry(pitch)
        return pin.SE3(R, pivot - R @ np.array([x, self.y_mid, 0.0]))


def stance_targets(geo: SoleGeometry, soles: list, flat_index: int | None = None) -> list:
    """Non-sliding placements for a stance whose source soles are ``soles`` (pin.SE3 per
    frame): the pitch of each source frame about one flat placement, that of the
    flattest source frame (or of ``flat_index``)."""
    pitches = [pitch_yaw(M)[0] for M in soles]
    i = int(np.argmin(np.abs(pitches))) if flat_index is None else int(flat_index)
    xy, yaw = geo.flat_of(soles[i])
    return [geo.placement(xy, yaw, p) for p in pitches]

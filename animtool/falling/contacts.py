"""A geometric judge of every body's floor contacts in a clip, independent of MuJoCo.

From the clip's configurations alone (Pinocchio forward kinematics of the frames) and the
rig's collision shapes (:func:`animtool.falling.mjcf.collision_shapes`: capsules, ellipsoids,
boxes), each shape's lowest point is found in closed form:

* capsule with axis ends a, b and radius r: ``min(a_z, b_z) - r``, at the lower end;
* ellipsoid with centre c, semi-axes s along the columns of its rotation R:
  ``c_z - |diag(s) R^T e_z|``, at ``c - R diag(s)^2 R^T e_z / |diag(s) R^T e_z|``;
* box with centre c, half extents h: ``c_z - sum_i h_i |R_zi|``, at the corner
  ``c - sum_i h_i sign(R_zi) R e_i``.

A body touches the floor at a frame when its lowest point is within
:data:`TOUCH_TOLERANCE_M` of z = 0. Its penetration is ``max(0, -z_lowest)``.

Sliding under load: without forces, the load on one body cannot be told from geometry; a
body resting on the floor over three consecutive frames (the frame before, the frame and
the frame after all touching) is taken as bearing load there. Its slip is the horizontal
velocity of the material point that is lowest at the frame (central difference of that
body-fixed point over the two neighbouring frames): zero for a shape rolling or resting, the
sliding speed otherwise. Slip distances sum ``|slip| dt`` over loaded frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..rig import Rig
from .mjcf import CollisionShape, collision_shapes

TOUCH_TOLERANCE_M = 0.005
"""A shape within 5 mm of the floor touches it: above the 1-3 mm a contact solver leaves
between resting shapes and the floor (and the 0.25 mm a 5 ms contact sinks under the weight),
below the 1-2 cm a limb swinging just over the floor clears it by."""

SLIP_TOLERANCE_MPS = 0.05
"""Slip faster than 5 cm/s on a loaded frame counts as sliding (the stance-foot tolerance
people's feet keep on a dry floor is well under this; slower is finite-difference noise
from 30 fps frames of a body settling on a soft contact)."""


@dataclass(frozen=True)
class BodyContacts:
    """One body's floor contacts over a clip.

    ``touching``: per frame, the body is within the touch tolerance of the floor.
    ``lowest_z_m``: per frame, its lowest shape point's height [m] (negative: below the floor).
    ``slip_mps``: per frame, the horizontal speed of its lowest material point on loaded frames,
    0 elsewhere [m/s]."""

    body: str
    touching: np.ndarray
    lowest_z_m: np.ndarray
    slip_mps: np.ndarray
    max_penetration_m: float
    max_penetration_frame: int
    max_slip_mps: float
    slip_distance_m: float
    sliding_frames: int
    first_touch_frame: int | None


@dataclass(frozen=True)
class ContactJudgement:
    """Every body's contacts (:class:`BodyContacts`, in rig order) and the clip's worst figures."""

    bodies: tuple[BodyContacts, ...]
    fps: float
    max_penetration_m: float
    max_penetration_body: str
    max_slip_mps: float
    max_slip_body: str

    def body(self, name: str) -> BodyContacts:
        for b in self.bodies:
            if b.body == name:
                return b
        raise KeyError(name)

    def touch_order(self) -> list[str]:
        """Bodies that touch the floor at some frame, by their first touching frame."""
        hit = [b for b in self.bodies if b.first_touch_frame is not None]
        return [b.body for b in sorted(hit, key=lambda b: b.first_touch_frame)]


def lowest_point(shape: CollisionShape, R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """World position of the lowest point of ``shape`` on a body placed at (R, p) [m]."""
    if shape.kind == "capsule":
        a, b = p + R @ shape.a_m, p + R @ shape.b_m
        end = a if a[2] <= b[2] else b
        return end - np.array([0.0, 0.0, float(shape.size_m[0])])
    c = p + R @ shape.center_m
    rz = R[2, :]  # e_z in the shape's axes
    if shape.kind == "ellipsoid":
        s = shape.size_m
        w = s * rz
        n = float(np.linalg.norm(w))
        return c - R @ (s * w) / n
    if shape.kind == "box":
        return c - R @ (shape.size_m * np.sign(rz))
    raise ValueError(shape.kind)


def judge_contacts(rig: Rig, Q: np.ndarray, fps: float, shapes: tuple[CollisionShape, ...] | None = None,
                   touch_tolerance_m: float = TOUCH_TOLERANCE_M,
                   slip_tolerance_mps: float = SLIP_TOLERANCE_MPS) -> ContactJudgement:
    """Judge every body's floor contacts over the frames ``Q`` (frames x nq) at ``fps``."""
    import pinocchio as pin

    Q = np.asarray(Q, dtype=float)
    n = Q.shape[0]
    shapes = collision_shapes(rig) if shapes is None else shapes
    model = rig.model
    data = model.createData()
    fids = {s.name: rig.frame_id(s.name) for s in rig.segments}
    # placements per frame per body
    R_all = {s.name: np.zeros((n, 3, 3)) for s in rig.segments}
    p_all = {s.name: np.zeros((n, 3)) for s in rig.segments}
    for k in range(n):
        pin.framesForwardKinematics(model, data, Q[k])
        for name, fid in fids.items():
            M = data.oMf[fid]
            R_all[name][k] = M.rotation
            p_all[name][k] = M.translation
    by_body: dict[str, list[CollisionShape]] = {}
    for sh in shapes:
        by_body.setdefault(sh.body, []).append(sh)
    dt = 1.0 / fps
    out = []
    for seg in rig.segments:
        zs = np.full(n, np.inf)
        low_local = np.zeros((n, 3))  # the lowest point in the body frame
        for k in range(n):
            R, p = R_all[seg.name][k], p_all[seg.name][k]
            for sh in by_body.get(seg.name, []):
                w = lowest_point(sh, R, p)
                if w[2] < zs[k]:
                    zs[k] = w[2]
                    low_local[k] = R.T @ (w - p)
        touching = zs <= touch_tolerance_m
        slip = np.zeros(n)
        for k in range(1, n - 1):
            if touching[k - 1] and touching[k] and touching[k + 1]:
                a = p_all[seg.name][k - 1] + R_all[seg.name][k - 1] @ low_local[k]
                b = p_all[seg.name][k + 1] + R_all[seg.name][k + 1] @ low_local[k]
                slip[k] = float(np.linalg.norm((b - a)[:2])) / (2 * dt)
        pen = np.maximum(0.0, -zs)
        kmax = int(np.argmax(pen)) if n else 0
        first = int(np.argmax(touching)) if touching.any() else None
        out.append(BodyContacts(body=seg.name, touching=touching, lowest_z_m=zs, slip_mps=slip,
                                max_penetration_m=float(pen.max()) if n else 0.0, max_penetration_frame=kmax,
                                max_slip_mps=float(slip.max()) if n else 0.0,
                                slip_distance_m=float(slip.sum() * dt),
                                sliding_frames=int((slip > slip_tolerance_mps).sum()), first_touch_frame=first))
    worst_pen = max(out, key=lambda b: b.max_penetration_m)
    worst_slip = max(out, key=lambda b: b.max_slip_mps)
    return ContactJudgement(bodies=tuple(out), fps=float(fps), max_penetration_m=worst_pen.max_penetration_m,
                            max_penetration_body=worst_pen.body, max_slip_mps=worst_slip.max_slip_mps,
                            max_slip_body=worst_slip.body)

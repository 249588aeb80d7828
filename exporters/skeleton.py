"""The skeleton the exporters write: the rig's segments, plus a toe joint per foot whose
toes bend.

The rig's dynamics has one rigid body per foot; a foot whose toes bend
(``Segment.toe_max_rad`` > 0) has massless toes in front of its ball line that stay
level while the foot pitches toe-down (:func:`animtool.balance.frame.toe_extension_rad`),
so the support, ``animtool check`` and the retarget see them. The exported skeleton
gives those toes a joint of their own (``LeftToeBase``/``RightToeBase``, the HumanIK
names), a child of the foot at the ball line on the sole, turning about the foot's
lateral axis by the toes' extension, so a DCC tool shows the toes flat on the floor
where the physics has them. The toe joint's angle is a function of the foot's world
orientation, nothing else: a clip read back (:func:`animtool.bvh.rig_q_from_bvh`)
ignores it.

Frames and units: internal (x forward, y left, z up), metres, radians; the exporters
convert with :mod:`animtool.conventions`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from animtool.balance.frame import toe_extension_rad, toes_bend
from animtool.conventions import axis_rotation


@dataclass(frozen=True)
class ExportJoint:
    """One joint of the exported skeleton.

    Attributes:
        name: the joint's rig-side name (a segment's name, or the toe joint's).
        parent: its parent joint's name (None for the root).
        offset_m: (3,) its rest offset in the parent's frame [m].
        segment: the rig segment it is (for a toe joint: its foot).
        toe: True for a toe joint.
        end_site_m: (3,) for a leaf, its end site in its own frame [m] (None: a stub).
    """

    name: str
    parent: str | None
    offset_m: np.ndarray
    segment: Any
    toe: bool = False
    end_site_m: np.ndarray | None = None


def toe_joint_name(foot_name: str) -> str:
    """The toe joint's name for a foot segment (``LeftFoot`` -> ``LeftToeBase``)."""
    return foot_name.replace("Foot", "ToeBase") if "Foot" in foot_name else f"{foot_name}Toes"


def bending_feet(rig: Any) -> list[Any]:
    """The contact segments whose toes bend (``toe_max_rad`` > 0 and a ball line)."""
    return [s for s in rig.segments if s.contact and toes_bend(s)]


def export_joints(rig: Any) -> list[ExportJoint]:
    """The exported skeleton, parent-first: ``rig.segments`` in order, each foot whose toes
    bend followed by its toe joint (at the ball line on the sole, its end site the foot's:
    the toe tip)."""
    out = []
    bend = {s.name for s in bending_feet(rig)}
    for s in rig.segments:
        end = None if s.name in bend else s.end_site_m
        out.append(ExportJoint(name=s.name, parent=s.parent, offset_m=np.asarray(s.offset_m, dtype=float),
                               segment=s, end_site_m=None if end is None else np.asarray(end, dtype=float)))
        if s.name in bend:
            off = np.array([s.ball_x_m, 0.0, s.sole_z_m])
            tip = (np.asarray(s.end_site_m, dtype=float) if s.end_site_m is not None else
                   np.array([float(np.max(np.asarray(s.sole_m)[:, 0])), 0.0, s.sole_z_m]))
            out.append(ExportJoint(name=toe_joint_name(s.name), parent=s.name, offset_m=off, segment=s, toe=True,
                                   end_site_m=tip - off))
    return out


def segment_local_rotations(rig: Any, q: np.ndarray, seg: Any) -> np.ndarray:
    """(F, 3, 3) joint rotations parent -> segment, internal frame, for configurations
    ``q`` (F, nq): :meth:`animtool.rig.Rig.local_rotation` over all frames at once (the
    same composition, ``R = R_ax0 @ R_ax1 @ R_ax2`` with ``'-x'`` turning by ``-angle``;
    the root from its xyzw quaternion, normalised). A test pins the two together."""
    q = np.asarray(q, dtype=float)
    if seg.is_root:
        x, y, z, w = (q[:, 3 + i] for i in range(4))
        n = np.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / n, y / n, z / n, w / n
        return np.stack([
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ], -2)
    R = np.broadcast_to(np.eye(3), (q.shape[0], 3, 3))
    for i, ax in enumerate(seg.axes):
        a = q[:, seg.idx_q + i]
        R = R @ (axis_rotation(ax[1], -a) if ax.startswith("-") else axis_rotation(ax, a))
    return R


def toe_rotations(foot: Any, R_foot_world: np.ndarray) -> np.ndarray:
    """(F, 3, 3) the toe joint's rotation foot -> toes for the foot's world rotations
    (F, 3, 3): about the foot's y axis by minus the toes' extension (toe up)."""
    phi = np.array([toe_extension_rad(foot, R) for R in R_foot_world])
    c, s = np.cos(-phi), np.sin(-phi)
    R = np.zeros((len(phi), 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    return R


def joint_local_rotation_tracks(rig: Any, q: np.ndarray, joints: list[ExportJoint] | None = None
                                ) -> dict[str, np.ndarray]:
    """Per exported joint, its rotation parent -> joint (F, 3, 3), internal frame, over the
    frames ``q`` (F, nq): a segment's from its angles, a toe joint's from its foot's world
    rotation (composed here once, parent first, for every joint)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    joints = export_joints(rig) if joints is None else joints
    local: dict[str, np.ndarray] = {}
    world: dict[str, np.ndarray] = {}
    for j in joints:
        L = toe_rotations(j.segment, world[j.parent]) if j.toe else segment_local_rotations(rig, q, j.segment)
        local[j.name] = L
        world[j.name] = L if j.parent is None else world[j.parent] @ L
    return local


def joint_world_transforms(rig: Any, q: np.ndarray, joints: list[ExportJoint] | None = None,
                           local: dict[str, np.ndarray] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per exported joint, its world rotation (F, 3, 3) and position (F, 3) [m] over the
    frames ``q`` (F, nq), internal frame: the root at ``q[:, 0:3]``, every other joint
    its parent's placement times (its rest offset, its local rotation). ``local``: the
    :func:`joint_local_rotation_tracks` of these frames if the caller has them."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    joints = export_joints(rig) if joints is None else joints
    local = joint_local_rotation_tracks(rig, q, joints) if local is None else local
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for j in joints:
        if j.parent is None:
            out[j.name] = (local[j.name], q[:, 0:3].copy())
        else:
            Rp, tp = out[j.parent]
            out[j.name] = (Rp @ local[j.name], tp + Rp @ j.offset_m)
    return out

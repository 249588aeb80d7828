"""A rigidly skinned body mesh built from a rig's segment shapes.

Each segment's primitives (capsules, ellipsoids, boxes; :meth:`animtool.rig.Shape.mesh`)
are triangulated with trimesh in the segment frame and placed with the segment's world
placement at a configuration ``q``. Every vertex belongs to exactly one segment (rigid
skinning, weight 1), so the mesh can be bound to a skeleton joint per segment (a foot's
shapes in front of its ball line to its toe joint, :mod:`exporters.skeleton`).

Frames and units: the internal frame (x forward, y left, z up), metres. Exporters convert
with :func:`animtool.conventions.vec_to_bvh_cm` (Y up, centimetres).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from animtool.balance.frame import toes_bend

from .skeleton import export_joints, joint_world_transforms


@dataclass(frozen=True)
class BodyMesh:
    """A triangle mesh with one owning joint per vertex.

    Attributes:
        points_m: (N, 3) vertex positions [m], internal frame, at the ``q`` it was built for.
        faces: (M, 3) vertex indices per triangle, counter-clockwise seen from outside.
        joint_index: (N,) index into :func:`exporters.skeleton.export_joints` (the rig's
            segments, then toe joints after their feet) of the joint owning each vertex.
    """

    points_m: np.ndarray
    faces: np.ndarray
    joint_index: np.ndarray

    @property
    def vertex_count(self) -> int:
        return int(self.points_m.shape[0])


def segment_meshes(rig: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per exported joint (:func:`exporters.skeleton.export_joints` order): (vertices [m]
    in the joint's frame, faces). A foot whose toes bend gives its shapes centred in front
    of the ball line to its toe joint."""
    out = []
    for j in export_joints(rig):
        seg = j.segment
        verts, faces, base = [], [], 0
        for shape in seg.shapes:
            m = shape.mesh()
            # a shape centred in front of the ball line is the toes' (its bounds' middle:
            # a box's or an ellipsoid's centre, a capsule's midpoint)
            toe_shape = toes_bend(seg) and float(np.asarray(m.bounds).mean(axis=0)[0]) > seg.ball_x_m
            if toe_shape != j.toe:
                continue
            v = np.asarray(m.vertices, dtype=float) - (j.offset_m if j.toe else 0.0)
            verts.append(v)
            faces.append(np.asarray(m.faces, dtype=np.int64) + base)
            base += v.shape[0]
        if verts:
            out.append((np.concatenate(verts), np.concatenate(faces)))
        else:
            out.append((np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)))
    return out


def body_mesh(rig: Any, q: np.ndarray) -> BodyMesh:
    """The whole body at configuration ``q`` (e.g. ``rig.tpose_q`` for a bind pose)."""
    joints = export_joints(rig)
    world = joint_world_transforms(rig, np.asarray(q, dtype=float)[None], joints)
    points, faces, owner, base = [], [], [], 0
    for i, (j, (v, f)) in enumerate(zip(joints, segment_meshes(rig))):
        R, t = world[j.name][0][0], world[j.name][1][0]
        points.append(v @ R.T + t)
        faces.append(f + base)
        owner.append(np.full(v.shape[0], i, dtype=np.int64))
        base += v.shape[0]
    return BodyMesh(points_m=np.concatenate(points), faces=np.concatenate(faces),
                    joint_index=np.concatenate(owner))

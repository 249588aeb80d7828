"""A rigidly skinned body mesh built from a rig's segment shapes.

Each segment's primitives (capsules, ellipsoids, boxes; :meth:`animtool.rig.Shape.mesh`)
are triangulated with trimesh in the segment frame and placed with the segment's world
placement at a configuration ``q``. Every vertex belongs to exactly one segment (rigid
skinning, weight 1), so the mesh can be bound to a skeleton joint per segment.

Frames and units: the internal frame (x forward, y left, z up), metres. Exporters convert
with :func:`animtool.conventions.vec_to_bvh_cm` (Y up, centimetres).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class BodyMesh:
    """A triangle mesh with one owning segment per vertex.

    Attributes:
        points_m: (N, 3) vertex positions [m], internal frame, at the ``q`` it was built for.
        faces: (M, 3) vertex indices per triangle, counter-clockwise seen from outside.
        segment_index: (N,) index into ``rig.segments`` of the segment owning each vertex.
    """

    points_m: np.ndarray
    faces: np.ndarray
    segment_index: np.ndarray

    @property
    def vertex_count(self) -> int:
        return int(self.points_m.shape[0])


def segment_meshes(rig: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per segment (in ``rig.segments`` order): (vertices [m] in the segment frame, faces)."""
    out = []
    for seg in rig.segments:
        verts, faces, base = [], [], 0
        for shape in seg.shapes:
            m = shape.mesh()
            v = np.asarray(m.vertices, dtype=float)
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
    placements = rig.world_placements(np.asarray(q, dtype=float))
    points, faces, owner, base = [], [], [], 0
    for i, (seg, (v, f)) in enumerate(zip(rig.segments, segment_meshes(rig))):
        M = placements[seg.name]
        R, t = np.asarray(M.rotation), np.asarray(M.translation)
        points.append(v @ R.T + t)
        faces.append(f + base)
        owner.append(np.full(v.shape[0], i, dtype=np.int64))
        base += v.shape[0]
    return BodyMesh(points_m=np.concatenate(points), faces=np.concatenate(faces),
                    segment_index=np.concatenate(owner))

"""BVH exporter: a clip on its rig as a Biovision hierarchy + motion file.

What is written (facts in ``shared/FORMATS.md``):

* BVH axes: Y up, the character faces +Z, its left is +X; lengths in centimetres
  (internal x forward, y left, z up, metres, mapped by :mod:`animtool.conventions`).
* ``ROOT`` is the rig's root segment with ``OFFSET 0 0 0`` and six channels
  ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``: the root's world
  position [cm] and rotation. Every other segment is a ``JOINT`` whose OFFSET [cm] is
  the rig's rest offset (the rest pose is the T-pose with zero rotations) and whose three
  channels are ``Zrotation Xrotation Yrotation`` [deg], ``R = Rz @ Rx @ Ry`` being the
  joint's rotation parent -> segment. Angle tracks are continuous over time (no 360 deg
  jumps, no Euler branch flips). ``{`` stands on its own line; no comments.
* Under each foot whose toes bend, a toe joint (``LeftToeBase``, ``RightToeBase``) at the
  ball line on the sole, turning about the foot's lateral axis by the toes' extension
  (:mod:`exporters.skeleton`); it ends in the foot's end site, the toe tip. Reading a
  clip back ignores it (the toes follow from the foot).
* Leaf joints end in an ``End Site``: the rig's end site when it has one, else a stub
  a quarter of the bone's length along the bone. (BVH allows End Sites on leaves only,
  so an end site on a segment that has children is not written.)
* ``Frame Time`` is ``repr(1 / fps)`` [s] so importers recover the exact rate.
* The file is written atomically (temporary file and rename).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from animtool.bvh import angle_tracks_for_axes
from animtool.clip import atomic_write_text
from animtool.conventions import rot_to_bvh, vec_to_bvh_cm
from animtool.errors import OutputError

from .skeleton import ExportJoint, export_joints, joint_local_rotation_tracks

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
EULER_ORDER = ("z", "x", "y")
"""Rotation channel order in BVH axes: ``R = Rz @ Rx @ Ry``."""

_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_END_STUB_FRACTION = 0.25
_CM_FMT = "%.6f"   # 1e-6 cm steps
_DEG_FMT = "%.8f"  # 1e-8 deg steps: < 1e-7 cm at 2 m from the joint


def _fmt(values: np.ndarray, fmt: str) -> list[str]:
    """Format numbers, writing tiny values (that would print as -0) as 0."""
    v = np.asarray(values, dtype=float)
    v = np.where(np.abs(v) < 5e-9, 0.0, v)
    return [fmt % x for x in v.reshape(-1)]


class BvhExporter:
    """Writes a :class:`animtool.clip.Clip` as BVH (Y up, cm, ZXY Euler degrees)."""

    name = "bvh"
    extensions = (".bvh",)
    description = "Biovision BVH: Y up, centimetres, ZXY Euler angles in degrees"

    def write(self, clip: Any, path: str | Path, names: dict[str, str] | None = None) -> None:
        """Write ``clip`` to ``path``.

        ``names``: optional map rig segment name -> joint name in the file (segments not
        in it keep their own names); names must match ``[A-Za-z_][A-Za-z0-9_]*`` and be
        unique. Raises :class:`animtool.errors.OutputError` for an empty or non-finite
        clip, bad names, or a file that cannot be written.
        """
        text = self.to_text(clip, names=names)
        try:
            atomic_write_text(path, text)
        except OSError as e:
            raise OutputError(f"cannot write: {e.strerror or e}", path=str(path)) from None

    # ----- building the text ---------------------------------------------------------------
    def to_text(self, clip: Any, names: dict[str, str] | None = None) -> str:
        """The whole BVH file as a string (see :meth:`write`)."""
        from . import checked_clip_q

        rig = clip.rig
        q = checked_clip_q(clip)
        fps = float(clip.fps)
        joints = export_joints(rig)
        out_names = self._names(joints, names)

        children: dict[str | None, list[ExportJoint]] = {}
        for j in joints:
            children.setdefault(j.parent, []).append(j)
        order: list[ExportJoint] = []
        lines = ["HIERARCHY"]
        self._joint(joints[0], 0, children, out_names, order, lines)

        local = joint_local_rotation_tracks(rig, q, joints)
        cols = [self._root_columns(q, local[order[0].name])]
        for j in order[1:]:
            cols.append(self._joint_columns(local[j.name]))
        data = np.concatenate(cols, axis=1)
        n_pos = 3
        lines += ["MOTION", f"Frames: {q.shape[0]}", f"Frame Time: {1.0 / fps!r}"]
        for row in data:
            lines.append(" ".join(_fmt(row[:n_pos], _CM_FMT) + _fmt(row[n_pos:], _DEG_FMT)))
        return "\n".join(lines) + "\n"

    @staticmethod
    def _names(joints: list[ExportJoint], names: dict[str, str] | None) -> dict[str, str]:
        names = dict(names or {})
        seg_names = [j.name for j in joints]
        unknown = sorted(set(names) - set(seg_names))
        if unknown:
            raise OutputError(f"joint name map: unknown rig joint(s) {', '.join(unknown)}; joints: "
                              f"{', '.join(seg_names)}")
        out = {n: str(names.get(n, n)) for n in seg_names}
        seen: dict[str, str] = {}
        for seg, name in out.items():
            if not _NAME_RE.fullmatch(name):
                raise OutputError(f"joint name {name!r} for {seg} must match [A-Za-z_][A-Za-z0-9_]*")
            if name in seen:
                raise OutputError(f"joint name {name!r} is used for both {seen[name]} and {seg}")
            seen[name] = seg
        return out

    def _joint(self, seg: Any, depth: int, children: dict, names: dict[str, str], order: list,
               lines: list[str]) -> None:
        """Append the hierarchy text of ``seg`` and its subtree (iterative, depth-first)."""
        stack: list[tuple[Any, int, bool]] = [(seg, depth, False)]
        while stack:
            s, d, closing = stack.pop()
            ind = "  " * d
            if closing:
                lines.append(f"{ind}}}")
                continue
            order.append(s)
            kids = children.get(s.name, [])
            if s.parent is None:
                lines += [f"ROOT {names[s.name]}", "{", f"{ind}  OFFSET {' '.join(_fmt(np.zeros(3), _CM_FMT))}",
                          f"{ind}  CHANNELS 6 {' '.join(ROOT_CHANNELS)}"]
            else:
                off = vec_to_bvh_cm(s.offset_m)
                lines += [f"{ind}JOINT {names[s.name]}", f"{ind}{{", f"{ind}  OFFSET {' '.join(_fmt(off, _CM_FMT))}",
                          f"{ind}  CHANNELS 3 {' '.join(JOINT_CHANNELS)}"]
            if not kids:
                end = self._end_site_m(s)
                lines += [f"{ind}  End Site", f"{ind}  {{",
                          f"{ind}    OFFSET {' '.join(_fmt(vec_to_bvh_cm(end), _CM_FMT))}", f"{ind}  }}"]
            stack.append((s, d, True))
            for k in reversed(kids):
                stack.append((k, d + 1, False))

    @staticmethod
    def _end_site_m(seg: ExportJoint) -> np.ndarray:
        """The leaf's end site [m] in its own frame: the rig's, or a stub along the bone."""
        if seg.end_site_m is not None:
            return np.asarray(seg.end_site_m, dtype=float)
        off = np.asarray(seg.offset_m, dtype=float)
        if np.linalg.norm(off) > 1e-9:
            return off * _END_STUB_FRACTION
        return np.array([0.0, 0.0, 0.05])  # a lone root: 5 cm up

    @classmethod
    def _root_columns(cls, q: np.ndarray, R_root: np.ndarray) -> np.ndarray:
        """(F, 6): root position [cm] and ZXY angles [deg], BVH axes (``R_root``: its
        rotations, internal frame)."""
        return np.concatenate([vec_to_bvh_cm(q[:, 0:3]), cls._joint_columns(R_root)], axis=1)

    @staticmethod
    def _joint_columns(R_local: np.ndarray) -> np.ndarray:
        """(F, 3): a joint's ZXY angles [deg] in BVH axes from its rotations parent ->
        joint (F, 3, 3), internal frame."""
        return np.degrees(angle_tracks_for_axes(EULER_ORDER, rot_to_bvh(R_local)))

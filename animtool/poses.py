"""Resolving ``--pose``: a rig pose name, a pose YAML file, or ``FILE.bvh:FRAME``.

A pose YAML holds ``angles_deg`` (joint name -> one angle per axis [deg]) and optionally
``description``; joints it does not name keep the rig's ``standing`` values. When it
names no hip or ankle, the standing solve (soles flat, pelvis upright, CoM over the feet)
is applied as for ``standing``; otherwise its angles are used as given.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from .errors import PoseError
from .yamlio import check_keys, load_yaml

_POSE_FILE_KEYS = {"description", "angles_deg"}


def resolve_pose_arg(rig, pose: str) -> np.ndarray:
    m = re.match(r"^(?P<file>.+\.bvh):(?P<frame>-?\d+)$", pose, flags=re.IGNORECASE)
    if m:
        return _pose_from_bvh(rig, Path(m.group("file")), int(m.group("frame")))
    if pose.lower().endswith(".bvh"):
        raise PoseError(f"--pose {pose!r}: give a frame, e.g. {pose}:0")
    if pose.lower().endswith((".yaml", ".yml")) or "/" in pose:
        return _pose_from_yaml(rig, Path(pose))
    return rig.pose_q(pose)


def _pose_from_yaml(rig, path: Path) -> np.ndarray:
    data, lines = load_yaml(path)
    check_keys(data, _POSE_FILE_KEYS, lines, error=PoseError)
    angles = data.get("angles_deg") or {}
    check_keys(angles, set(rig.segment_names[1:]), lines, "angles_deg", what="joint", error=PoseError)
    base = rig.poses.get("standing")
    merged = dict(base.angles_deg) if base else {}
    for name, vals in angles.items():
        seg = rig.segment(name)
        vals = vals if isinstance(vals, list) else [vals]
        if len(vals) != seg.nq or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
                                          for v in vals):
            raise PoseError(f"{name} needs {seg.nq} finite angle(s) in degrees ({', '.join(seg.axes)}), got {vals!r}",
                            path=str(path), line=lines.of("angles_deg", name))
        merged[name] = [float(v) for v in vals]
    legs = {s.name for s in rig.feet} | {rig.segment(rig.segment(f.parent).parent).name for f in rig.feet}
    solve = base.com_ahead_of_ankle_m if base and not (legs & set(angles)) else None
    spec = replace(base, name=str(path), angles_deg=merged, com_ahead_of_ankle_m=solve) if base else None
    if spec is None:
        raise PoseError(f"rig {rig.name!r} has no standing pose to start from")
    try:
        return rig.resolve_pose(spec)
    except PoseError as e:
        raise PoseError(e.message, path=str(path)) from None


def _pose_from_bvh(rig, path: Path, frame: int) -> np.ndarray:
    from .bvh import read_bvh, rig_q_from_bvh

    motion = read_bvh(path)
    n = motion.frames.shape[0]
    if not -n <= frame < n:
        raise PoseError(f"frame {frame} is out of range (the file has {n} frames)", path=str(path))
    Q = rig_q_from_bvh(rig, motion)
    q = Q[frame].copy()
    return rig._place_on_floor(q)

"""Import a BVH and a USD file with Blender's own importers and report what Blender sees.

Runs inside a Python that has PyPI's ``bpy`` (``tools/blender_venv.sh`` makes
``.venv-blender``), not inside the project's venv, and imports nothing from animtool::

    .venv-blender/bin/python tests/blender_probe.py --bvh clip.bvh --usd clip.usda \\
        --frames 0,7,15 --out result.json

Each file is imported into a fresh, empty scene:

* BVH: ``bpy.ops.import_anim.bvh`` with ``axis_forward='-Z'``, ``axis_up='Y'`` (a Y-up
  file facing +Z; Blender maps file (x, y, z) to its own (x, -z, y), Z up) and
  ``global_scale=0.01`` (the file is in centimetres; Blender then works in metres),
  ``frame_start=1``, no fps scaling (file frame i is Blender frame 1 + i).
* USD: ``bpy.ops.wm.usd_import`` with ``apply_unit_conversion_scale=True`` and
  ``scale=1`` (the stage's ``metersPerUnit = 0.01`` gives metres) and the stage's Y up
  converted to Z up by the importer (the same (x, -z, y) map). Blender maps time codes
  1:1 to frames (it ignores ``timeCodesPerSecond``).

``--frames`` are clip frame indices ``i``; each is sampled at the action's first frame
plus ``i``. The JSON holds, per file: Blender's version, the armature's bone names (in
Blender's order) and count, the action's frame range, the world position [m] of every
bone's head (``armature.matrix_world @ pose_bone.head``) at each sampled frame, and for
the USD file the mesh objects with their modifiers and vertex group names.
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from typing import Any

import bpy

BVH_FRAME_START = 1


def fresh_scene() -> None:
    """An empty scene (no default cube, camera or light)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)


def armature_objects() -> list[Any]:
    return [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]


def action_of(obj: Any) -> Any:
    ad = obj.animation_data
    return ad.action if ad is not None else None


def describe_armature(arm: Any, frames: list[int]) -> dict[str, Any]:
    """Bones, action range and bone head world positions [m] at ``start + i`` for each i."""
    scene = bpy.context.scene
    action = action_of(arm)
    out: dict[str, Any] = {
        "object": arm.name,
        "bones": [b.name for b in arm.data.bones],
        "bone_count": len(arm.data.bones),
        "parents": {b.name: (b.parent.name if b.parent else None) for b in arm.data.bones},
        "action": action.name if action is not None else None,
        "frame_range": list(action.frame_range) if action is not None else None,
        "fcurve_count": len(action_fcurves(action)) if action is not None else 0,
        "nonzero_rotation_keys": count_nonzero_rotation_keys(action) if action is not None else 0,
    }
    start = int(round(action.frame_range[0])) if action is not None else scene.frame_start
    samples = []
    for i in frames:
        frame = start + i
        scene.frame_set(frame)
        bpy.context.view_layer.update()
        heads = {pb.name: list(arm.matrix_world @ pb.head) for pb in arm.pose.bones}
        samples.append({"clip_frame": i, "blender_frame": frame, "heads_m": heads})
    out["samples"] = samples
    return out


def action_fcurves(action: Any) -> list[Any]:
    """The action's F-curves, for both legacy and slotted (layered) actions."""
    curves = list(getattr(action, "fcurves", []) or [])
    if curves:
        return curves
    for layer in getattr(action, "layers", []) or []:
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", []) or []:
                curves.extend(bag.fcurves)
    return curves


def count_nonzero_rotation_keys(action: Any) -> int:
    """Keyframes on rotation channels whose value is not the identity's (0, or 1 for w)."""
    n = 0
    for fc in action_fcurves(action):
        if "rotation" not in fc.data_path:
            continue
        identity = 1.0 if (fc.data_path.endswith("rotation_quaternion") and fc.array_index == 0) else 0.0
        n += sum(1 for k in fc.keyframe_points if abs(k.co[1] - identity) > 1e-6)
    return n


def probe_bvh(path: str, frames: list[int]) -> dict[str, Any]:
    fresh_scene()
    res = bpy.ops.import_anim.bvh(filepath=path, global_scale=0.01, frame_start=BVH_FRAME_START,
                                  use_fps_scale=False, axis_forward="-Z", axis_up="Y",
                                  rotate_mode="NATIVE")
    arms = armature_objects()
    out: dict[str, Any] = {"operator_result": sorted(res), "armature_count": len(arms)}
    if arms:
        out.update(describe_armature(arms[0], frames))
    return out


def probe_usd(path: str, frames: list[int]) -> dict[str, Any]:
    fresh_scene()
    res = bpy.ops.wm.usd_import(filepath=path, scale=1.0, apply_unit_conversion_scale=True,
                                import_skeletons=True, import_meshes=True, set_frame_range=True)
    scene = bpy.context.scene
    arms = armature_objects()
    out: dict[str, Any] = {"operator_result": sorted(res), "armature_count": len(arms),
                           "scene_frame_range": [scene.frame_start, scene.frame_end],
                           "scene_fps": scene.render.fps / scene.render.fps_base}
    if arms:
        out.update(describe_armature(arms[0], frames))
    meshes = []
    for o in scene.objects:
        if o.type != "MESH":
            continue
        meshes.append({
            "name": o.name,
            "vertex_count": len(o.data.vertices),
            "modifiers": [{"type": m.type, "name": m.name,
                           "object": getattr(getattr(m, "object", None), "name", None)} for m in o.modifiers],
            "vertex_groups": [g.name for g in o.vertex_groups],
            "parent": o.parent.name if o.parent else None,
        })
    out["meshes"] = meshes
    out["object_types"] = sorted({o.type for o in scene.objects})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bvh", help="BVH file to import (Y up, cm)")
    ap.add_argument("--usd", help="USD file to import (.usda/.usdc)")
    ap.add_argument("--frames", default="0", help="comma-separated clip frame indices to sample")
    ap.add_argument("--out", required=True, help="JSON result file")
    args = ap.parse_args(argv)
    frames = [int(x) for x in args.frames.split(",") if x.strip()]
    result: dict[str, Any] = {"blender": bpy.app.version_string, "frames": frames}
    code = 0
    try:
        if args.bvh:
            result["bvh"] = probe_bvh(args.bvh, frames)
        if args.usd:
            result["usd"] = probe_usd(args.usd, frames)
    except Exception:  # noqa: BLE001 - report everything to the caller through the JSON
        result["error"] = traceback.format_exc()
        code = 1
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""USD exporter: a clip as a UsdSkel character (skeleton, animation, skinned body mesh).

Contract (what a pipeline can rely on; facts behind it in ``shared/FORMATS.md``):

* Stage: ``upAxis = "Y"``, ``metersPerUnit = 0.01`` (lengths in centimetres), the
  character faces +Z and its left is +X: the BVH frame of :mod:`animtool.conventions`
  (internal x forward, y left, z up, metres, mapped by ``P_INTERNAL_TO_BVH``), so a joint
  sits exactly where :class:`exporters.bvh.BvhExporter` puts it.
* Time: frame ``i`` of the clip (``t = i / fps`` [s]) is time code ``i``;
  ``timeCodesPerSecond = framesPerSecond = fps``, ``startTimeCode = 0``,
  ``endTimeCode = frames - 1``.
* Prims (``/Character`` is the ``defaultPrim``, a ``SkelRoot``)::

      /Character                 SkelRoot
        Skeleton                 Skeleton (SkelBindingAPI: skel:animationSource)
          Motion                 SkelAnimation
        Body                     Mesh, rigidly skinned (SkelBindingAPI: skel:skeleton)
        Analysis                 Scope: everything that is not the character (optional)
          Push                   BasisCurves arrow + animtool:push:* attributes
          CoM, ZMP               Points (one point each, animated)

* Joints: one per rig segment, parent-first (``rig.segments`` order), each foot whose
  toes bend followed by its toe joint (:mod:`exporters.skeleton`), as path tokens
  ``Hips``, ``Hips/Spine``, ``Hips/Spine/Head`` ...; each name is the rig's segment name,
  or its entry in ``names``, made a valid identifier with ``Tf.MakeValidIdentifier``
  (``mixamorig:Hips`` -> ``mixamorig_Hips``; a clash after that gets ``_2``, ``_3``...).
  ``jointNames`` holds the names as given (Blender 4.5 names its bones after the last
  token element, not after ``jointNames``).
* ``restTransforms``: joint-local T-pose (the rig's rest pose, identity joint rotations,
  root at ``rig.tpose_q``); ``bindTransforms``: the same pose in skeleton space.
* Animation: ``translations`` float3[] joint-local [cm] (the rest offsets; the root's is
  its world position), ``rotations`` quatf[] joint-local (parent -> joint; the root's is
  its world rotation), ``scales`` half3[] all ones (Blender keys every rotation 0 without
  them). Quaternions are unit, ``(real, i, j, k)`` in ``Gf.Quatf`` (``Vt.QuatfArray``
  numpy rows are ``(i, j, k, real)``), with signs unrolled over time so consecutive keys of
  a joint have a non-negative dot product (no 360 deg flips when interpolated).
  Gf matrices are row-vector: ``world = local * parentWorld``.
* Body: every vertex is bound to its segment's joint with weight 1
  (``primvars:skel:jointIndices``/``jointWeights``, ``elementSize`` 1, vertex
  interpolation), ``geomBindTransform`` identity, points in the bind pose in skeleton
  space [cm].
* ``extent`` on the ``SkelRoot``: the skinned body's bounds [cm] at every frame.
* Analysis (``layers=True``): ``/Character/Analysis`` holds ``animtool:mode`` (string,
  one time sample per frame), the push arrow (``Push``: a ``BasisCurves`` ending at the
  point of application, :data:`ARROW_CM_PER_N` long per newton, invisible while no force
  acts, with ``animtool:push:force_N`` float3 [N] and ``animtool:push:point_cm`` float3
  [cm] per frame, stage axes), and the CoM and ZMP paths as one-point ``Points`` (frames
  where a path is not finite are invisible). Deactivating ``Analysis`` leaves the
  character untouched.
* ``customLayerData``: ``animtool`` -> version, clip name, rig, fps, frames, units.
* ``.usda`` (text) or ``.usdc`` (crate) by the extension; written atomically (a
  temporary file with the same extension in the same folder, then a rename).

``pxr`` is imported inside the functions that use it, so importing this module is cheap.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from animtool import __version__
from animtool.conventions import P_INTERNAL_TO_BVH, rot_to_bvh, vec_to_bvh_cm
from animtool.errors import OutputError

from .skeleton import export_joints, joint_local_rotation_tracks, joint_world_transforms

ROOT_PATH = "/Character"
SKELETON_NAME = "Skeleton"
ANIMATION_NAME = "Motion"
MESH_NAME = "Body"
ANALYSIS_NAME = "Analysis"

METERS_PER_UNIT = 0.01
"""Stage unit: centimetres."""

ARROW_CM_PER_N = 0.1
"""Push arrow length per newton of force [cm/N] (300 N draws a 30 cm arrow)."""

ARROW_WIDTH_CM = 1.5
POINT_WIDTH_CM = 4.0


# ---------------------------------------------------------------------------------------
# maths (numpy only)


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) (column vectors) -> unit quaternions (..., 4) as
    (real, i, j, k) with real >= 0 (Shepperd's method, stable for every rotation)."""
    R = np.asarray(R, dtype=float)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cand = np.stack([1.0 + tr,
                     1.0 + R[..., 0, 0] - R[..., 1, 1] - R[..., 2, 2],
                     1.0 - R[..., 0, 0] + R[..., 1, 1] - R[..., 2, 2],
                     1.0 - R[..., 0, 0] - R[..., 1, 1] + R[..., 2, 2]], axis=-1)
    best = np.argmax(cand, axis=-1)
    s21, s12 = R[..., 2, 1], R[..., 1, 2]
    s02, s20 = R[..., 0, 2], R[..., 2, 0]
    s10, s01 = R[..., 1, 0], R[..., 0, 1]
    # each row: 4 * c * (w, x, y, z) for the chosen largest component c
    options = [
        np.stack([cand[..., 0], s21 - s12, s02 - s20, s10 - s01], axis=-1),
        np.stack([s21 - s12, cand[..., 1], s01 + s10, s02 + s20], axis=-1),
        np.stack([s02 - s20, s01 + s10, cand[..., 2], s12 + s21], axis=-1),
        np.stack([s10 - s01, s02 + s20, s12 + s21, cand[..., 3]], axis=-1),
    ]
    q = np.zeros(R.shape[:-2] + (4,))
    for k, v in enumerate(options):
        q = np.where((best == k)[..., None], v, q)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def unroll_quaternion_signs(q: np.ndarray) -> np.ndarray:
    """Quaternion tracks (frames, ..., 4) -> the same rotations with signs chosen so that
    each key has a non-negative dot product with the previous key of its track."""
    out = np.array(q, dtype=float, copy=True)
    for f in range(1, out.shape[0]):
        flip = np.sum(out[f] * out[f - 1], axis=-1) < 0.0
        out[f] = np.where(flip[..., None], -out[f], out[f])
    return out


def row_matrices(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) (column vectors) and translations (..., 3) -> Gf-style 4x4
    row-vector matrices (..., 4, 4): upper-left ``R^T``, bottom row ``(t, 1)``."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    M = np.zeros(R.shape[:-2] + (4, 4))
    M[..., :3, :3] = np.swapaxes(R, -1, -2)
    M[..., 3, :3] = t
    M[..., 3, 3] = 1.0
    return M


# ---------------------------------------------------------------------------------------
# names


def joint_tokens(rig: Any, names: dict[str, str] | None = None) -> tuple[list[str], list[str]]:
    """(path tokens, joint names) per rig segment, parent-first.

    ``names`` maps rig segment name -> output joint name (segments not in it keep theirs).
    Raises :class:`OutputError` for an unknown segment, an empty name or two segments
    given the same name.
    """
    from pxr import Tf

    names = dict(names or {})
    joints = export_joints(rig)
    seg_names = [j.name for j in joints]
    unknown = sorted(set(names) - set(seg_names))
    if unknown:
        raise OutputError(f"joint name map: unknown rig joint(s) {', '.join(unknown)}; joints: "
                          f"{', '.join(seg_names)}")
    out_names: list[str] = []
    seen: dict[str, str] = {}
    for seg in seg_names:
        name = str(names.get(seg, seg))
        if not name.strip():
            raise OutputError(f"joint name for {seg} is empty")
        if name in seen:
            raise OutputError(f"joint name {name!r} is used for both {seen[name]} and {seg}")
        seen[name] = seg
        out_names.append(name)
    # valid identifiers, unique over the whole skeleton (importers name bones by leaf)
    leaf_of: dict[str, str] = {}
    used: set[str] = set()
    for seg, name in zip(seg_names, out_names):
        base = Tf.MakeValidIdentifier(name)
        leaf, k = base, 1
        while leaf in used:
            k += 1
            leaf = f"{base}_{k}"
        used.add(leaf)
        leaf_of[seg] = leaf
    tokens: dict[str, str] = {}
    for s in joints:
        tokens[s.name] = leaf_of[s.name] if s.parent is None else f"{tokens[s.parent]}/{leaf_of[s.name]}"
    return [tokens[n] for n in seg_names], out_names


# ---------------------------------------------------------------------------------------
# the exporter


class UsdExporter:
    """Writes a :class:`animtool.clip.Clip` as a UsdSkel stage (Y up, cm; see module docs)."""

    name = "usd"
    extensions = (".usda", ".usdc")
    description = "OpenUSD UsdSkel: skeleton, animation and skinned body, Y up, centimetres"

    def write(self, clip: Any, path: str | Path, names: dict[str, str] | None = None,
              layers: bool = True) -> None:
        """Write ``clip`` to ``path`` (``.usda`` text or ``.usdc`` binary, by extension).

        ``names``: optional map rig segment name -> output joint name. ``layers``: also
        write ``/Character/Analysis`` (push arrow, CoM, ZMP, mode). Raises
        :class:`animtool.errors.OutputError` for an empty or non-finite clip, a bad name
        map, an unknown extension, or a file that cannot be written; an existing file is
        replaced only once the new one is complete.
        """
        path = Path(path)
        ext = path.suffix.lower()
        if ext not in self.extensions:
            raise OutputError(f"USD output must end in {' or '.join(self.extensions)}, got {path.name!r}")
        stage = self.build_stage(clip, names=names, layers=layers)
        _atomic_export(stage, path, ext)

    # ----- building the stage --------------------------------------------------------------
    def build_stage(self, clip: Any, names: dict[str, str] | None = None, layers: bool = True) -> Any:
        """The stage in memory (a ``Usd.Stage``), as :meth:`write` would save it."""
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

        rig = clip.rig
        q = _checked_q(clip)
        F = q.shape[0]
        tokens, out_names = joint_tokens(rig, names)
        segs = export_joints(rig)
        stage = _new_stage(clip, q)
        root = UsdSkel.Root.Define(stage, ROOT_PATH)
        stage.SetDefaultPrim(root.GetPrim())
        UsdGeom.ModelAPI.Apply(root.GetPrim())
        Usd.ModelAPI(root.GetPrim()).SetKind("component")

        q_rest = np.asarray(rig.tpose_q, dtype=float)
        rest_M, bind_M, rest_t = _rest_and_bind(rig, q_rest, segs)
        skel_path = f"{ROOT_PATH}/{SKELETON_NAME}"
        skel = UsdSkel.Skeleton.Define(stage, skel_path)
        skel.CreateJointsAttr(Vt.TokenArray(tokens))
        skel.CreateJointNamesAttr(Vt.TokenArray(out_names))
        skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(rest_M))
        skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(bind_M))

        anim_path = f"{skel_path}/{ANIMATION_NAME}"
        local = _write_animation(stage, anim_path, tokens, rig, q, segs, rest_t)
        skel_binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
        skel_binding.CreateAnimationSourceRel().SetTargets([Sdf.Path(anim_path)])

        # --- skinned body ---
        self._body(stage, rig, q_rest, skel_path, len(segs))

        # --- bounds: the skinned body's extent per frame, on the SkelRoot ---
        extent_attr = root.CreateExtentAttr()
        for f, box in enumerate(_body_extents_cm(rig, q, segs, local)):
            extent_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, box[0])), Gf.Vec3f(*map(float, box[1]))]),
                            Usd.TimeCode(f))

        # --- analysis layers ---
        if layers:
            self._analysis(stage, clip, q, [rig.world_placements(qf) for qf in q])
        return stage

    @staticmethod
    def _body(stage: Any, rig: Any, q_rest: np.ndarray, skel_path: str, n_joints: int) -> None:
        """The rigidly skinned body mesh, points in the bind pose [cm], skeleton space."""
        from pxr import Gf, Sdf, UsdGeom, UsdSkel, Vt

        from .mesh import body_mesh

        body = body_mesh(rig, q_rest)
        pts = vec_to_bvh_cm(body.points_m).astype(np.float32)
        mesh = UsdGeom.Mesh.Define(stage, f"{ROOT_PATH}/{MESH_NAME}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(body.faces.shape[0], 3, dtype=np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(body.faces.reshape(-1).astype(np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
        mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, pts.min(axis=0))),
                                             Gf.Vec3f(*map(float, pts.max(axis=0)))]))
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(0.72, 0.62, 0.55)]))
        binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
        binding.CreateSkeletonRel().SetTargets([Sdf.Path(skel_path)])
        idx = binding.CreateJointIndicesPrimvar(False, 1)
        idx.Set(Vt.IntArray.FromNumpy(body.joint_index.astype(np.int32)))
        w = binding.CreateJointWeightsPrimvar(False, 1)
        w.Set(Vt.FloatArray.FromNumpy(np.ones(body.vertex_count, dtype=np.float32)))
        binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
        if body.joint_index.max(initial=-1) >= n_joints:  # pragma: no cover - internal invariant
            raise OutputError("body mesh refers to a joint that is not in the skeleton")

    @staticmethod
    def _analysis(stage: Any, clip: Any, q: np.ndarray, placements: list[dict[str, Any]]) -> None:
        """``/Character/Analysis``: mode, push arrow and force, CoM and ZMP (stage axes)."""
        from pxr import Gf, Sdf, Usd, UsdGeom, Vt

        F = q.shape[0]
        rig = clip.rig
        scope = UsdGeom.Scope.Define(stage, f"{ROOT_PATH}/{ANALYSIS_NAME}")
        prim = scope.GetPrim()
        prim.SetDocumentation("animtool analysis overlays (not part of the character); deactivate to hide")

        modes = list(getattr(clip, "mode", None) or [])
        if modes:
            a = prim.CreateAttribute("animtool:mode", Sdf.ValueTypeNames.String, custom=True)
            a.SetDocumentation("balance mode per frame (e.g. planted, stepping)")
            for f in range(min(F, len(modes))):
                a.Set(str(modes[f]), Usd.TimeCode(f))

        push = getattr(clip, "push", None)
        if push is not None:
            curves = UsdGeom.BasisCurves.Define(stage, f"{ROOT_PATH}/{ANALYSIS_NAME}/Push")
            curves.CreateTypeAttr(UsdGeom.Tokens.linear)
            curves.CreateCurveVertexCountsAttr(Vt.IntArray([2, 2, 2]))
            curves.CreateWidthsAttr(Vt.FloatArray([ARROW_WIDTH_CM]))
            curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
            curves.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(0.9, 0.1, 0.1)]))
            p = curves.GetPrim()
            p.SetDocumentation(f"push on {push.body}: arrow ends at the point of application, "
                               f"{ARROW_CM_PER_N} cm per N")
            force_attr = p.CreateAttribute("animtool:push:force_N", Sdf.ValueTypeNames.Float3, custom=True)
            force_attr.SetDocumentation("push force [N] in stage axes (Y up, +Z forward)")
            point_attr = p.CreateAttribute("animtool:push:point_cm", Sdf.ValueTypeNames.Float3, custom=True)
            point_attr.SetDocumentation("point of application [cm], stage space")
            p.CreateAttribute("animtool:push:body", Sdf.ValueTypeNames.String, custom=True).Set(str(push.body))
            pts_attr = curves.CreatePointsAttr()
            vis_attr = curves.CreateVisibilityAttr()
            extent_attr = curves.CreateExtentAttr()
            seg = rig.segment(push.body)
            point_local = np.asarray(push.point_m, dtype=float)
            for f in range(F):
                tc = Usd.TimeCode(f)
                M = placements[f][seg.name]
                point_cm = vec_to_bvh_cm(np.asarray(M.rotation) @ point_local + np.asarray(M.translation))
                force = P_INTERNAL_TO_BVH @ np.asarray(push.force_at(f / clip.fps), dtype=float)
                force_attr.Set(Gf.Vec3f(*map(float, force)), tc)
                point_attr.Set(Gf.Vec3f(*map(float, point_cm)), tc)
                arrow = _arrow_points(point_cm, force * ARROW_CM_PER_N)
                pts_attr.Set(Vt.Vec3fArray.FromNumpy(arrow.astype(np.float32)), tc)
                extent_attr.Set(_extent(arrow, ARROW_WIDTH_CM), tc)
                vis_attr.Set(UsdGeom.Tokens.inherited if np.linalg.norm(force) > 0 else UsdGeom.Tokens.invisible, tc)

        for label, data, color in (("CoM", getattr(clip, "com_m", None), (0.1, 0.4, 0.95)),
                                   ("ZMP", getattr(clip, "zmp_m", None), (0.1, 0.75, 0.2))):
            if data is None:
                continue
            data = np.asarray(data, dtype=float)
            if data.ndim != 2 or data.shape[1] != 3 or data.shape[0] == 0:
                continue
            pts = UsdGeom.Points.Define(stage, f"{ROOT_PATH}/{ANALYSIS_NAME}/{label}")
            pts.CreateWidthsAttr(Vt.FloatArray([POINT_WIDTH_CM]))
            pts.SetWidthsInterpolation(UsdGeom.Tokens.constant)
            pts.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*color)]))
            pts.GetPrim().SetDocumentation(f"{label} path [cm], stage space; invisible where undefined")
            p_attr, v_attr, e_attr = pts.CreatePointsAttr(), pts.CreateVisibilityAttr(), pts.CreateExtentAttr()
            last = None
            for f in range(min(F, data.shape[0])):
                tc = Usd.TimeCode(f)
                ok = bool(np.isfinite(data[f]).all())
                if ok:
                    last = vec_to_bvh_cm(data[f])
                where = last if last is not None else np.zeros(3)
                p_attr.Set(Vt.Vec3fArray.FromNumpy(where.reshape(1, 3).astype(np.float32)), tc)
                e_attr.Set(_extent(where.reshape(1, 3), POINT_WIDTH_CM), tc)
                v_attr.Set(UsdGeom.Tokens.inherited if ok else UsdGeom.Tokens.invisible, tc)


# ---------------------------------------------------------------------------------------
# helpers


def _new_stage(clip: Any, q: np.ndarray) -> Any:
    """An in-memory stage with the clip's axes, units, time codes and documentation."""
    from pxr import Usd, UsdGeom

    rig = clip.rig
    fps = float(clip.fps)
    F = q.shape[0]
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, METERS_PER_UNIT)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(F - 1)
    layer = stage.GetRootLayer()
    layer.documentation = (f"animtool {__version__}: clip {getattr(clip, 'name', 'clip')!r} on rig "
                           f"{rig.name!r}; Y up, centimetres, frame i at time code i")
    layer.customLayerData = {"animtool": {
        "version": __version__,
        "clip": str(getattr(clip, "name", "clip")),
        "rig": str(rig.name),
        "fps": fps,
        "frames": int(F),
        "units": "cm, Y up, character faces +Z, left +X",
        "pushArrowCmPerN": ARROW_CM_PER_N,
    }}
    return stage


def _rest_and_bind(rig: Any, q_rest: np.ndarray, segs: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest (joint-local) and bind (skeleton-space) transforms of the T-pose, as row
    matrices [cm], and the rest translations (J, 3) [cm]."""
    rest_local = joint_local_rotation_tracks(rig, q_rest[None], segs)
    rest_R = np.array([rot_to_bvh(rest_local[s.name][0]) for s in segs])
    rest_t = np.array([vec_to_bvh_cm(q_rest[0:3] if s.parent is None else s.offset_m) for s in segs])
    world = joint_world_transforms(rig, q_rest[None], segs, rest_local)
    bind_R = np.array([rot_to_bvh(world[s.name][0][0]) for s in segs])
    bind_t = np.array([vec_to_bvh_cm(world[s.name][1][0]) for s in segs])
    return row_matrices(rest_R, rest_t), row_matrices(bind_R, bind_t), rest_t


def _write_animation(stage: Any, anim_path: str, tokens: list[str], rig: Any, q: np.ndarray, segs: list,
                     rest_t: np.ndarray) -> dict:
    """The SkelAnimation: translations (the root's path, the rest offsets), rotations (i, j,
    k, real; signs unrolled) and unit scales per frame; returns the joint-local rotation
    tracks."""
    from pxr import Usd, UsdSkel, Vt

    F, J = q.shape[0], len(segs)
    anim = UsdSkel.Animation.Define(stage, anim_path)
    anim.CreateJointsAttr(Vt.TokenArray(tokens))
    local = joint_local_rotation_tracks(rig, q, segs)
    R_local = rot_to_bvh(np.stack([local[s.name] for s in segs], axis=1))  # (F, J, 3, 3)
    quats = unroll_quaternion_signs(quat_wxyz_from_matrix(R_local))  # (F, J, 4) w x y z
    quats_ijkr = np.concatenate([quats[..., 1:], quats[..., :1]], axis=-1).astype(np.float32)
    trans = np.broadcast_to(rest_t, (F, J, 3)).copy()
    trans[:, 0] = vec_to_bvh_cm(q[:, 0:3])
    trans = trans.astype(np.float32)
    t_attr = anim.CreateTranslationsAttr()
    r_attr = anim.CreateRotationsAttr()
    s_attr = anim.CreateScalesAttr()
    ones = Vt.Vec3hArray.FromNumpy(np.ones((J, 3), dtype=np.float16))
    for f in range(F):
        tc = Usd.TimeCode(f)
        t_attr.Set(Vt.Vec3fArray.FromNumpy(trans[f]), tc)
        r_attr.Set(Vt.QuatfArray.FromNumpy(quats_ijkr[f]), tc)
        s_attr.Set(ones, tc)
    return local


def _checked_q(clip: Any) -> np.ndarray:
    from . import checked_clip_q

    return checked_clip_q(clip)


def _body_extents_cm(rig: Any, q: np.ndarray, joints, local: dict[str, np.ndarray]) -> np.ndarray:
    """(frames, 2, 3) min/max corners [cm], stage axes, of the rigidly skinned body per
    frame (``joints``, ``local``: the exported joints and their rotation tracks at ``q``)."""
    from .mesh import segment_meshes

    world = joint_world_transforms(rig, q, joints, local)
    parts = [(j.name, v) for j, (v, _) in zip(joints, segment_meshes(rig)) if v.shape[0]]
    out = np.empty((len(q), 2, 3))
    for f in range(len(q)):
        pts = np.concatenate([v @ world[n][0][f].T + world[n][1][f] for n, v in parts])
        cm = vec_to_bvh_cm(pts)
        out[f, 0], out[f, 1] = cm.min(axis=0), cm.max(axis=0)
    return out


def _arrow_points(tip: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Six points, three 2-point segments: the shaft (tail -> tip) and two head barbs."""
    tip = np.asarray(tip, dtype=float)
    vec = np.asarray(vec, dtype=float)
    length = float(np.linalg.norm(vec))
    if length < 1e-9:
        return np.repeat(tip.reshape(1, 3), 6, axis=0)
    d = vec / length
    side = np.cross(d, [0.0, 1.0, 0.0])  # horizontal, perpendicular to the force
    if np.linalg.norm(side) < 1e-6:
        side = np.cross(d, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    head = min(0.25 * length, 8.0)
    back = tip - d * head
    return np.array([tip - vec, tip, tip, back + side * head * 0.5, tip, back - side * head * 0.5])


def _extent(points: np.ndarray, width: float) -> Any:
    from pxr import Gf, Vt

    p = np.asarray(points, dtype=float)
    lo, hi = p.min(axis=0) - width / 2, p.max(axis=0) + width / 2
    return Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))])


def _atomic_export(stage: Any, path: Path, ext: str) -> None:
    """Export the stage's root layer to ``path`` through a temporary file and a rename."""
    parent = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".part{ext}", dir=parent)
    except OSError as e:
        raise OutputError(f"cannot write: {e.strerror or e}", path=str(path)) from None
    os.close(fd)
    try:
        try:
            ok = stage.GetRootLayer().Export(tmp)
        except Exception as e:  # noqa: BLE001 - pxr raises Tf.ErrorException (a RuntimeError)
            raise OutputError(f"USD export failed: {e}", path=str(path)) from None
        if not ok:
            raise OutputError("USD export failed", path=str(path))
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        from animtool.clip import new_file_mode

        os.chmod(tmp, new_file_mode())
        os.replace(tmp, path)
    except OSError as e:
        _unlink_quietly(tmp)
        raise OutputError(f"cannot write: {e.strerror or e}", path=str(path)) from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _unlink_quietly(p: str) -> None:
    try:
        os.unlink(p)
    except OSError:
        pass

"""USD export (exporters.usd.UsdExporter), read back with pxr.

Frames: the rig works in the internal frame (x forward, y left, z up, metres); the stage
is Y up, facing +Z, left +X, centimetres (animtool.conventions, the BVH frame). Gf
matrices are row-vector: the upper-left 3x3 of a joint's world matrix is R^T where R is
the rotation in column-vector form, and its bottom row is the translation.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdValidation  # noqa: E402

from animtool.conventions import P_INTERNAL_TO_BVH, rot_to_bvh, vec_to_bvh_cm  # noqa: E402
from animtool.balance.frame import toe_extension_rad  # noqa: E402
from animtool.errors import OutputError  # noqa: E402
from exporters.skeleton import export_joints  # noqa: E402
from exporters.usd import (  # noqa: E402
    ANALYSIS_NAME,
    ROOT_PATH,
    UsdExporter,
    quat_wxyz_from_matrix,
    unroll_quaternion_signs,
)

PROJECT = Path(__file__).resolve().parents[1]
SKEL = f"{ROOT_PATH}/Skeleton"
ANIM = f"{SKEL}/Motion"
BODY = f"{ROOT_PATH}/Body"
ANALYSIS = f"{ROOT_PATH}/{ANALYSIS_NAME}"
POS_TOL_CM = 0.01  # 0.1 mm
ROT_TOL = 1e-5     # matrix entries (quatf is float32)


# ---------------------------------------------------------------------------------------
# fixtures and readers


@pytest.fixture(scope="module")
def clip(run_of):
    """A real generated clip: 0.5 s at 30 fps (16 frames), push from behind at 0.2 s."""
    c = run_of("push-behind-30Ns", duration_s=0.5).clip
    assert c.frames == 16 and c.fps == 30
    return c


@pytest.fixture(scope="module")
def files(clip, tmp_path_factory):
    d = tmp_path_factory.mktemp("usd")
    out = {}
    for ext in (".usda", ".usdc"):
        p = d / f"clip{ext}"
        UsdExporter().write(clip, p)
        out[ext] = p
    return out


@pytest.fixture(params=[".usda", ".usdc"])
def stage(request, files):
    return Usd.Stage.Open(str(files[request.param]))


def validation_errors(stage) -> list[str]:
    """Error-severity results of every validator in the UsdValidation registry."""
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    assert len(validators) > 10, "the validation registry found (almost) no validators"
    results = UsdValidation.ValidationContext(validators).Validate(stage)
    return [f"{e.GetValidator().GetMetadata().name if e.GetValidator() else '?'}: {e.GetName()}: "
            f"{e.GetMessage()}" for e in results if e.GetType() == UsdValidation.ValidationErrorType.Error]


def skel_query(stage):
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(SKEL))
    assert skel, f"no Skeleton at {SKEL}"
    return UsdSkel.Cache().GetSkelQuery(skel)


def usd_world(stage, frame: int) -> np.ndarray:
    """(J, 4, 4) joint world matrices (row-vector, cm, stage axes) at time code ``frame``."""
    q = skel_query(stage)
    assert q, "UsdSkel.Cache().GetSkelQuery() is falsy"
    xf = q.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(frame)), False)
    return np.array(xf, dtype=float)


def fk_world(rig, qf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3, 3) rotations and (J, 3) positions [cm] from Pinocchio, stage axes; a toe
    joint from its foot's Pinocchio placement: at the ball line on the sole, turned toe up
    about the foot's y axis by the toes' extension."""
    P = rig.world_placements(qf)
    Rs, ts = [], []
    for j in export_joints(rig):
        M = P[j.segment.name]
        R, t = np.asarray(M.rotation), np.asarray(M.translation)
        if j.toe:
            phi = toe_extension_rad(j.segment, R)
            t = t + R @ np.array([j.segment.ball_x_m, 0.0, j.segment.sole_z_m])
            c, s_ = math.cos(phi), math.sin(phi)
            R = R @ np.array([[c, 0.0, -s_], [0.0, 1.0, 0.0], [s_, 0.0, c]])
        Rs.append(rot_to_bvh(R))
        ts.append(vec_to_bvh_cm(t))
    return np.array(Rs), np.array(ts)


def assert_fk_matches(stage, clip, frames=None) -> None:
    frames = range(clip.frames) if frames is None else frames
    worst_t = worst_r = 0.0
    for f in frames:
        M = usd_world(stage, f)
        R, t = fk_world(clip.rig, clip.q[f])
        worst_t = max(worst_t, float(np.abs(M[:, 3, :3] - t).max()))
        worst_r = max(worst_r, float(np.abs(np.swapaxes(M[:, :3, :3], 1, 2) - R).max()))
    assert worst_t < POS_TOL_CM, f"joint positions differ from FK by up to {worst_t} cm"
    assert worst_r < ROT_TOL, f"joint rotations differ from FK by up to {worst_r} (matrix entries)"


def rotations_track(stage) -> np.ndarray:
    """(F, J, 4) SkelAnimation rotations as (real, i, j, k)."""
    anim = UsdSkel.Animation(stage.GetPrimAtPath(ANIM))
    attr = anim.GetRotationsAttr()
    return np.array([[[r.GetReal(), *r.GetImaginary()] for r in attr.Get(t)] for t in attr.GetTimeSamples()])


# ---------------------------------------------------------------------------------------
# validity


def test_validators_report_no_errors(stage):
    errors = validation_errors(stage)
    for e in errors:
        print(e)
    assert not errors, f"{len(errors)} validation error(s): {errors}"


def test_validators_are_not_vacuous(clip):
    """The same checks do catch what Blender fails on silently (FORMATS.md)."""
    stage = UsdExporter().build_stage(clip)
    stage.GetPrimAtPath(BODY).RemoveAPI(UsdSkel.BindingAPI)
    stage.GetRootLayer().ClearDefaultPrim()
    errors = " ".join(validation_errors(stage))
    assert "MissingSkelBindingAPI" in errors and "DefaultPrim" in errors


def test_topology_and_skeleton_query(stage, rig):
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(SKEL))
    joints = list(skel.GetJointsAttr().Get())
    ok, why = UsdSkel.Topology(joints).Validate()
    assert ok, why
    assert skel.GetPrim().HasAPI(UsdSkel.BindingAPI)
    q = skel_query(stage)
    assert q
    assert [str(j) for j in q.GetJointOrder()] == joints
    exported = export_joints(rig)
    index = {s.name: i for i, s in enumerate(exported)}
    want_parents = [-1 if s.parent is None else index[s.parent] for s in exported]
    assert list(q.GetTopology().GetParentIndices()) == want_parents
    assert joints[0] == "Hips" and joints[1] == "Hips/Spine" and joints[2] == "Hips/Spine/Head"
    # the rig's segments, and a toe joint under each foot
    assert list(skel.GetJointNamesAttr().Get()) == [j.name for j in exported]
    assert [j.name for j in exported if not j.toe] == rig.segment_names
    assert "Hips/LeftUpLeg/LeftLeg/LeftFoot/LeftToeBase" in joints
    assert "Hips/RightUpLeg/RightLeg/RightFoot/RightToeBase" in joints
    assert len(skel.GetRestTransformsAttr().Get()) == len(joints) == len(skel.GetBindTransformsAttr().Get())
    # the animation drives the skeleton, and has scales (Blender needs them)
    src = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()
    assert src == [Sdf.Path(ANIM)]
    anim = UsdSkel.Animation(stage.GetPrimAtPath(ANIM))
    assert list(anim.GetJointsAttr().Get()) == joints
    scales = np.array(anim.GetScalesAttr().Get(Usd.TimeCode(3)), dtype=float)
    assert scales.shape == (len(joints), 3) and np.all(scales == 1.0)


def test_stage_metadata(stage, clip):
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert stage.GetTimeCodesPerSecond() == clip.fps == stage.GetFramesPerSecond()
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == clip.frames - 1
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path(ROOT_PATH)
    assert stage.GetDefaultPrim().IsA(UsdSkel.Root)
    data = stage.GetRootLayer().customLayerData["animtool"]
    from animtool import __version__

    assert data["version"] == __version__ and data["clip"] == clip.name and data["frames"] == clip.frames
    anim = UsdSkel.Animation(stage.GetPrimAtPath(ANIM))
    for attr in (anim.GetTranslationsAttr(), anim.GetRotationsAttr()):
        assert list(attr.GetTimeSamples()) == list(range(clip.frames))


# ---------------------------------------------------------------------------------------
# poses


def test_joint_world_transforms_match_fk_every_frame(stage, clip):
    assert_fk_matches(stage, clip)


def test_rest_and_bind_are_the_tpose(stage, rig):
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(SKEL))
    bind = np.array(skel.GetBindTransformsAttr().Get(), dtype=float)
    R, t = fk_world(rig, rig.tpose_q)
    assert np.abs(bind[:, 3, :3] - t).max() < 1e-9
    assert np.abs(np.swapaxes(bind[:, :3, :3], 1, 2) - R).max() < 1e-12
    rest_world = np.array(skel_query(stage).ComputeJointWorldTransforms(UsdGeom.XformCache(), True))
    assert np.abs(rest_world - bind).max() < 1e-9


def test_quaternion_signs_unrolled(stage):
    rot = rotations_track(stage)
    norms = np.linalg.norm(rot, axis=-1)
    assert np.abs(norms - 1).max() < 1e-6
    dots = np.sum(rot[1:] * rot[:-1], axis=-1)
    assert dots.min() >= 0.0


def test_unroll_quaternion_signs_and_quat_from_matrix():
    a = np.linspace(0, 3 * math.pi, 40)  # a spin about z through 540 deg
    R = np.zeros((40, 3, 3))
    R[:, 0, 0] = R[:, 1, 1] = np.cos(a)
    R[:, 0, 1], R[:, 1, 0] = -np.sin(a), np.sin(a)
    R[:, 2, 2] = 1
    q = quat_wxyz_from_matrix(R)
    want = np.stack([np.cos(a / 2), 0 * a, 0 * a, np.sin(a / 2)], axis=-1)
    assert np.allclose(np.abs(np.sum(q * want, axis=-1)), 1.0)  # same rotations
    assert np.sum(q[1:] * q[:-1], axis=-1).min() < 0  # real >= 0 flips at 180 deg
    u = unroll_quaternion_signs(q)
    assert np.allclose(u, want) or np.allclose(u, -want)
    # Gf agrees on the quaternion of a generic rotation
    from pxr import Gf

    R1 = rot_to_bvh(np.array([[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]]))
    w, x, y, z = quat_wxyz_from_matrix(R1)
    M = np.array(Gf.Matrix3d(Gf.Rotation(Gf.Quatd(w, x, y, z))))
    assert np.allclose(M.T, R1)


def test_spinning_root_is_unrolled_and_still_matches_fk(clip, tmp_path):
    """A root yawing through 540 deg: keys stay sign-continuous and poses still match FK."""
    q = clip.q.copy()
    a = np.linspace(0, 3 * math.pi, clip.frames)
    q[:, 3:7] = np.stack([0 * a, 0 * a, np.sin(a / 2), np.cos(a / 2)], axis=-1)  # xyzw about z
    spun = replace(clip, q=q)
    p = tmp_path / "spin.usdc"
    UsdExporter().write(spun, p, layers=False)
    stage = Usd.Stage.Open(str(p))
    rot = rotations_track(stage)
    assert np.sum(rot[1:] * rot[:-1], axis=-1).min() >= 0
    assert_fk_matches(stage, spun)


# ---------------------------------------------------------------------------------------
# mesh


def test_body_mesh_is_rigidly_skinned(stage, rig, clip):
    prim = stage.GetPrimAtPath(BODY)
    mesh = UsdGeom.Mesh(prim)
    assert mesh and prim.HasAPI(UsdSkel.BindingAPI)
    binding = UsdSkel.BindingAPI(prim)
    assert binding.GetSkeletonRel().GetTargets() == [Sdf.Path(SKEL)]
    points = np.array(mesh.GetPointsAttr().Get(), dtype=float)
    assert points.shape[0] > 0
    idx, w = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    assert idx.GetElementSize() == 1 and w.GetElementSize() == 1
    assert idx.GetInterpolation() == UsdGeom.Tokens.vertex
    ji = np.array(idx.Get())
    assert ji.shape == (points.shape[0],)
    assert set(ji.tolist()) == set(range(len(export_joints(rig))))  # every joint has vertices
    assert np.all(np.array(w.Get()) == 1.0)
    assert np.array_equal(np.array(binding.GetGeomBindTransformAttr().Get()), np.eye(4))
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get())
    faces = np.array(mesh.GetFaceVertexIndicesAttr().Get())
    assert np.all(counts == 3) and faces.size == 3 * counts.size and faces.max() < points.shape[0]
    # feet on the floor at bind, head at the rig's height
    assert abs(points[:, 1].min()) < 0.5 and abs(points[:, 1].max() - rig.height_m * 100) < 1.0


def test_skinned_points_follow_the_segments(stage, clip):
    """UsdSkel's own skinning at a few frames = each segment's shapes placed by FK."""
    from exporters.mesh import body_mesh

    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath(ROOT_PATH))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    sq = skel_query(stage)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    (target,) = binding.GetSkinningTargets()
    mesh = UsdGeom.Mesh(target.GetPrim())
    for f in (0, clip.frames // 2, clip.frames - 1):
        pts = mesh.GetPointsAttr().Get()
        assert target.ComputeSkinnedPoints(sq.ComputeSkinningTransforms(Usd.TimeCode(f)), pts, Usd.TimeCode(f))
        want = vec_to_bvh_cm(body_mesh(clip.rig, clip.q[f]).points_m)
        assert np.abs(np.array(pts, dtype=float) - want).max() < POS_TOL_CM


# ---------------------------------------------------------------------------------------
# analysis layers


def test_analysis_layers(stage, clip, rig):
    # everything that is not the character lives under one prim
    character = {Sdf.Path(p) for p in (ROOT_PATH, SKEL, ANIM, BODY)}
    for prim in stage.Traverse():
        if prim.GetPath() not in character:
            assert prim.GetPath().HasPrefix(Sdf.Path(ANALYSIS)), f"{prim.GetPath()} is outside {ANALYSIS}"
    analysis = stage.GetPrimAtPath(ANALYSIS)
    mode = analysis.GetAttribute("animtool:mode")
    assert mode.IsCustom() and list(mode.GetTimeSamples()) == list(range(clip.frames))
    assert [mode.Get(f) for f in range(clip.frames)] == list(clip.mode)

    push = stage.GetPrimAtPath(f"{ANALYSIS}/Push")
    assert push.IsA(UsdGeom.BasisCurves)
    force = push.GetAttribute("animtool:push:force_N")
    assert list(force.GetTimeSamples()) == list(range(clip.frames))
    vis = UsdGeom.Imageable(push).GetVisibilityAttr()
    curves = UsdGeom.BasisCurves(push)
    seg = rig.segment(clip.push.body)
    active = 0
    for f in range(clip.frames):
        want = P_INTERNAL_TO_BVH @ clip.push.force_at(f / clip.fps)
        assert np.allclose(np.array(force.Get(f)), want, atol=1e-4)
        on = bool(np.linalg.norm(want) > 0)
        active += on
        assert vis.Get(f) == (UsdGeom.Tokens.inherited if on else UsdGeom.Tokens.invisible)
        M = rig.world_placements(clip.q[f])[seg.name]
        tip = vec_to_bvh_cm(np.asarray(M.rotation) @ np.asarray(clip.push.point_m) + np.asarray(M.translation))
        assert np.abs(np.array(curves.GetPointsAttr().Get(f)[1]) - tip).max() < 1e-3
    assert active == round(clip.push.duration_s * clip.fps)

    for label, data in (("CoM", clip.com_m), ("ZMP", clip.zmp_m)):
        pts = UsdGeom.Points(stage.GetPrimAtPath(f"{ANALYSIS}/{label}"))
        assert pts, label
        got = np.array([pts.GetPointsAttr().Get(f)[0] for f in range(clip.frames)], dtype=float)
        assert np.abs(got - vec_to_bvh_cm(data)).max() < 1e-3


def test_deactivating_analysis_leaves_the_character_valid(files, clip):
    stage = Usd.Stage.Open(str(files[".usdc"]))
    stage.GetPrimAtPath(ANALYSIS).SetActive(False)
    assert not stage.GetPrimAtPath(ANALYSIS).IsActive()
    assert not validation_errors(stage)
    assert skel_query(stage)
    assert UsdSkel.Topology(UsdSkel.Skeleton(stage.GetPrimAtPath(SKEL)).GetJointsAttr().Get()).Validate()[0]
    assert_fk_matches(stage, clip, frames=[0, clip.frames - 1])
    assert UsdGeom.Mesh(stage.GetPrimAtPath(BODY)).GetPointsAttr().Get()


def test_layers_false_and_missing_paths(clip, tmp_path):
    stage = UsdExporter().build_stage(clip, layers=False)
    assert not stage.GetPrimAtPath(ANALYSIS)
    # no push, no CoM, a ZMP that is undefined on some frames (flight)
    zmp = clip.zmp_m.copy()
    zmp[5:8] = np.nan
    bare = replace(clip, push=None, com_m=None, zmp_m=zmp)
    stage = UsdExporter().build_stage(bare)
    assert not stage.GetPrimAtPath(f"{ANALYSIS}/Push") and not stage.GetPrimAtPath(f"{ANALYSIS}/CoM")
    pts = UsdGeom.Points(stage.GetPrimAtPath(f"{ANALYSIS}/ZMP"))
    vis = [pts.GetVisibilityAttr().Get(f) for f in range(clip.frames)]
    assert vis[5:8] == [UsdGeom.Tokens.invisible] * 3 and vis[4] == vis[8] == UsdGeom.Tokens.inherited
    assert np.all(np.isfinite(np.array([pts.GetPointsAttr().Get(f)[0] for f in range(clip.frames)])))
    assert not validation_errors(stage)


# ---------------------------------------------------------------------------------------
# names


def test_names_mapping(clip, rig, tmp_path):
    names = {s.name: f"mixamorig:{s.name}" for s in export_joints(rig)}
    p = tmp_path / "mixamo.usda"
    UsdExporter().write(clip, p, names=names)
    stage = Usd.Stage.Open(str(p))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(SKEL))
    joints = [str(j) for j in skel.GetJointsAttr().Get()]
    assert joints[0] == "mixamorig_Hips" and joints[1] == "mixamorig_Hips/mixamorig_Spine"
    for j in joints:
        assert all(Sdf.Path.IsValidIdentifier(part) for part in j.split("/")), j
    exported = export_joints(rig)
    assert list(skel.GetJointNamesAttr().Get()) == [names[s.name] for s in exported]
    assert UsdSkel.Topology(joints).Validate()[0]
    index = {s.name: i for i, s in enumerate(exported)}
    assert list(skel_query(stage).GetTopology().GetParentIndices()) == [
        -1 if s.parent is None else index[s.parent] for s in exported]
    assert list(UsdSkel.Animation(stage.GetPrimAtPath(ANIM)).GetJointsAttr().Get()) == joints
    assert not validation_errors(stage)
    assert_fk_matches(stage, clip, frames=[0, clip.frames - 1])


def test_names_that_clash_after_sanitising_get_suffixes(clip):
    stage = UsdExporter().build_stage(clip, names={"LeftArm": "1Arm", "RightArm": "2Arm", "Head": "Left Leg"},
                                      layers=False)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(SKEL))
    leaves = [str(j).rsplit("/", 1)[-1] for j in skel.GetJointsAttr().Get()]
    assert len(set(leaves)) == len(leaves)
    assert Tf.MakeValidIdentifier("1Arm") in leaves and Tf.MakeValidIdentifier("1Arm") + "_2" in leaves
    assert "Left_Leg" in leaves
    assert {"1Arm", "2Arm", "Left Leg"} <= set(skel.GetJointNamesAttr().Get())


@pytest.mark.parametrize("names, message", [
    ({"Tail": "x"}, "unknown rig joint"),
    ({"Spine": "Hips"}, "used for both"),
    ({"Head": "  "}, "empty"),
])
def test_bad_names(clip, tmp_path, names, message):
    with pytest.raises(OutputError, match=message):
        UsdExporter().write(clip, tmp_path / "x.usda", names=names)


# ---------------------------------------------------------------------------------------
# files


def test_extension_picks_the_format(files):
    assert files[".usda"].read_bytes().startswith(b"#usda 1.0")
    assert files[".usdc"].read_bytes().startswith(b"PXR-USDC")


def test_bad_extension(clip, tmp_path):
    with pytest.raises(OutputError, match=r"\.usda or \.usdc"):
        UsdExporter().write(clip, tmp_path / "x.usdz")
    assert not list(tmp_path.iterdir())


def test_failed_write_leaves_the_old_file_and_no_temp(clip, tmp_path):
    p = tmp_path / "keep.usdc"
    UsdExporter().write(clip, p)
    before = p.read_bytes()
    q = clip.q.copy()
    q[3, 0] = np.nan
    with pytest.raises(OutputError, match="frame 3"):
        UsdExporter().write(replace(clip, q=q), p)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["keep.usdc"]
    with pytest.raises(OutputError, match="cannot write"):
        UsdExporter().write(clip, tmp_path / "missing" / "x.usda")
    # overwrite works and leaves one file
    UsdExporter().write(clip, p, layers=False)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["keep.usdc"]
    assert not Usd.Stage.Open(str(p)).GetPrimAtPath(ANALYSIS)


def test_exporter_protocol():
    from exporters import Exporter

    ex = UsdExporter()
    assert isinstance(ex, Exporter) and ex.name == "usd" and ex.extensions == (".usda", ".usdc")


def test_pyproject_registers_the_entry_point():
    eps = tomllib.loads((PROJECT / "pyproject.toml").read_text())["project"]["entry-points"]["animtool.exporters"]
    assert eps.get("usd") == "exporters.usd:UsdExporter", "pyproject.toml does not register the USD exporter"


def test_import_does_not_load_pxr():
    code = "import sys, exporters.usd, exporters.mesh; sys.exit(1 if 'pxr' in sys.modules else 0)"
    env = dict(os.environ, PYTHONPATH=str(PROJECT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", code], cwd=PROJECT, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr or "importing exporters.usd imported pxr"

"""Blender imports our BVH and USD files and puts every joint where we do.

Needs a Python with PyPI's ``bpy`` (``tools/blender_venv.sh`` makes ``.venv-blender``; or
set ``ANIMTOOL_BLENDER_PYTHON``). ``tests/blender_probe.py`` runs in that Python (a
subprocess) and reports bone heads in Blender's world: Z up, metres, the file's Y-up
``(x, y, z)`` [cm] becoming ``(x, -z, y) / 100``; see the probe's docstring for the
importer settings. Frames: file frame i is Blender frame 1 + i for the BVH
(``frame_start=1``) and time code i = Blender frame i for the USD.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from animtool.conventions import vec_to_bvh_cm

pytestmark = pytest.mark.blender

PROJECT = Path(__file__).resolve().parents[1]
PROBE = PROJECT / "tests" / "blender_probe.py"
BLENDER_TOL_M = 1e-3        # 1 mm
BVH_VS_USD_TOL_CM = 0.01    # 0.1 mm
PROBE_TIMEOUT_S = 50


def blender_python() -> Path | None:
    """``$ANIMTOOL_BLENDER_PYTHON`` if set, else ``.venv-blender/bin/python`` if present."""
    env = os.environ.get("ANIMTOOL_BLENDER_PYTHON")
    p = Path(env) if env else PROJECT / ".venv-blender" / "bin" / "python"
    return p if p.is_file() and os.access(p, os.X_OK) else None


def blender_axes_m(v_cm: np.ndarray) -> np.ndarray:
    """Y-up file coordinates [cm] -> Blender world (Z up) [m]: (x, y, z) -> (x, -z, y) / 100."""
    v = np.asarray(v_cm, dtype=float)
    return np.stack([v[..., 0], -v[..., 2], v[..., 1]], axis=-1) / 100.0


def fk_positions_cm(rig, q: np.ndarray) -> np.ndarray:
    """(F, J, 3) exported joint world positions [cm], stage/BVH axes, from Pinocchio (a
    toe joint: its foot's placement applied to the ball line's point on the sole)."""
    from exporters.skeleton import export_joints

    joints = export_joints(rig)
    out = np.empty((q.shape[0], len(joints), 3))
    for f, qf in enumerate(q):
        P = rig.world_placements(qf)
        out[f] = [vec_to_bvh_cm(np.asarray(P[j.segment.name].act(j.offset_m) if j.toe else P[j.name].translation))
                  for j in joints]
    return out


def joint_names(rig) -> list[str]:
    from exporters.skeleton import export_joints

    return [j.name for j in export_joints(rig)]


@pytest.fixture(scope="module")
def bpy_python() -> Path:
    p = blender_python()
    if p is None:
        pytest.skip("no Python with bpy: run tools/blender_venv.sh (makes .venv-blender) "
                    "or set ANIMTOOL_BLENDER_PYTHON")
    return p


@pytest.fixture(scope="module", params=["planted", "fall"])
def clip(request, run_of, rig, standing):
    """A planted clip, and a fall (simulated on MuJoCo after the generator's fall decision)."""
    from dataclasses import replace

    from animtool.generate import generate
    from animtool.presets import load_preset

    if request.param == "planted":
        return run_of("push-behind-30Ns", duration_s=0.5).clip
    fall = generate(rig, replace(load_preset("push-right-120Ns"), strategies=()), standing, duration_s=1.5).clip
    assert "falling" in fall.mode and fall.frames == 46
    return fall


@pytest.fixture(scope="module")
def exported(clip, tmp_path_factory):
    from exporters.bvh import BvhExporter
    from exporters.usd import UsdExporter

    d = tmp_path_factory.mktemp("blender")
    bvh, usd = d / "clip.bvh", d / "clip.usdc"
    BvhExporter().write(clip, bvh)
    UsdExporter().write(clip, usd)
    return bvh, usd


@pytest.fixture(scope="module")
def sample_frames(clip) -> list[int]:
    return [0, clip.frames // 2, clip.frames - 1]


@pytest.fixture(scope="module")
def probe(bpy_python, exported, sample_frames, tmp_path_factory) -> dict:
    bvh, usd = exported
    out = tmp_path_factory.mktemp("probe") / "result.json"
    cmd = [str(bpy_python), str(PROBE), "--bvh", str(bvh), "--usd", str(usd),
           "--frames", ",".join(map(str, sample_frames)), "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=PROBE_TIMEOUT_S, cwd=out.parent)
    result = json.loads(out.read_text()) if out.exists() else {}
    assert r.returncode == 0 and "error" not in result, (
        f"probe failed ({r.returncode}): {result.get('error', '')}\n{r.stderr[-3000:]}")
    return result


def _check_armature(found: dict, rig, clip, sample_frames, first_frame: int, what: str) -> None:
    assert found["armature_count"] == 1, what
    from exporters.skeleton import export_joints

    joints = export_joints(rig)
    assert found["bone_count"] == 17 == len(joints), what  # 15 segments, 2 toe joints
    assert found["bones"] == [j.name for j in joints], what
    assert found["parents"] == {j.name: j.parent for j in joints}, what
    start, end = found["frame_range"]
    assert (start, end) == (first_frame, first_frame + clip.frames - 1), f"{what}: frame range {start}..{end}"
    assert found["nonzero_rotation_keys"] > 0, f"{what}: every rotation key is 0 (FORMATS.md silent failure)"
    want = blender_axes_m(fk_positions_cm(rig, clip.q[sample_frames]))
    worst = 0.0
    for k, s in enumerate(found["samples"]):
        assert s["clip_frame"] == sample_frames[k] and s["blender_frame"] == first_frame + sample_frames[k]
        got = np.array([s["heads_m"][n] for n in joint_names(rig)])
        worst = max(worst, float(np.abs(got - want[k]).max()))
    assert worst < BLENDER_TOL_M, f"{what}: bone heads differ from our FK by up to {worst * 1000:.4f} mm"


def test_blender_imports_bvh(probe, rig, clip, sample_frames):
    _check_armature(probe["bvh"], rig, clip, sample_frames, first_frame=1, what="BVH")


def test_blender_imports_usd(probe, rig, clip, sample_frames):
    usd = probe["usd"]
    _check_armature(usd, rig, clip, sample_frames, first_frame=0, what="USD")
    (body,) = [m for m in usd["meshes"] if m["name"] == "Body"]
    arm_mods = [m for m in body["modifiers"] if m["type"] == "ARMATURE"]
    assert arm_mods and arm_mods[0]["object"] == usd["object"], body["modifiers"]
    assert set(joint_names(rig)) <= set(body["vertex_groups"])
    from exporters.mesh import body_mesh

    assert body["vertex_count"] == body_mesh(rig, rig.tpose_q).vertex_count


def test_bvh_and_usd_agree_through_our_readers(exported, clip, rig):
    """bvhio (BVH) and pxr (USD) joint world positions agree at every frame [cm]."""
    bvhio = pytest.importorskip("bvhio")
    from pxr import Usd, UsdGeom, UsdSkel

    bvh, usd = exported
    root = bvhio.readAsHierarchy(str(bvh))
    layout = root.layout()
    assert [j.Name for j, _, _ in layout] == joint_names(rig)
    stage = Usd.Stage.Open(str(usd))
    query = UsdSkel.Cache().GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton")))
    assert query
    worst = 0.0
    for f in range(clip.frames):
        root.loadPose(f)
        from_bvh = np.array([list(j.PositionWorld) for j, _, _ in layout], dtype=float)
        M = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(f)), False))
        worst = max(worst, float(np.abs(M[:, 3, :3] - from_bvh).max()))
    assert worst < BVH_VS_USD_TOL_CM, f"BVH and USD differ by up to {worst} cm"

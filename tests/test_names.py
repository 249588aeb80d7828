"""Output naming schemes (``generate --names``): each round-trips, BVH and USD alike."""

import numpy as np
import pytest

from animtool.bvh import read_bvh, rig_q_from_bvh
from animtool.cli import _names_for
from animtool.retarget import list_maps, load_map, output_names
from exporters.bvh import BvhExporter
from exporters.usd import UsdExporter

SCHEMES = ["humanik", "mixamo", "unreal", "smpl", "daz", "cmu_asf"]


def test_every_scheme_is_shipped():
    shipped = {m if isinstance(m, str) else m[0] for m in list_maps()}
    assert set(SCHEMES) <= shipped


@pytest.mark.parametrize("scheme", SCHEMES)
def test_scheme_round_trips(scheme, rig, default_run, tmp_path):
    clip = default_run.clip
    from exporters.skeleton import export_joints

    joints = export_joints(rig)
    names = output_names(load_map(scheme, rig), rig)
    assert len(set(names.values())) == len(joints)  # the segments and the toe joints
    bvh_names = _names_for(BvhExporter(), names)
    BvhExporter().write(clip, tmp_path / "c.bvh", names=bvh_names)
    m = read_bvh(tmp_path / "c.bvh")
    assert m.joint_names == [bvh_names[s.name] for s in joints]
    Q = rig_q_from_bvh(rig, m, names=bvh_names)  # map back
    for i in (0, clip.frames // 3, clip.frames - 1):
        A, B = rig.world_placements(clip.q[i]), rig.world_placements(Q[i])
        for n in A:
            assert np.abs(A[n].homogeneous - B[n].homogeneous).max() < 1e-6
    # USD: valid tokens, the scheme's names kept as jointNames, same motion
    from pxr import Usd, UsdSkel

    UsdExporter().write(clip, tmp_path / "c.usda", names=names)
    stage = Usd.Stage.Open(str(tmp_path / "c.usda"))
    skel = next(UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    assert list(skel.GetJointNamesAttr().Get()) == [names[s.name] for s in joints]
    topo = UsdSkel.Topology(skel.GetJointsAttr().Get())
    assert topo.Validate()[0]
    q = UsdSkel.Cache().GetSkelQuery(skel)
    assert q
    from pxr import UsdGeom

    i = clip.frames // 2
    W = q.ComputeJointWorldTransforms(UsdGeom.XformCache(i), False)
    from animtool.conventions import vec_to_bvh_cm

    P = rig.world_placements(clip.q[i])
    for k, s in enumerate(joints):
        want = P[s.name].translation if not s.toe else P[s.segment.name].act(s.offset_m)
        assert np.allclose(np.array(W[k].ExtractTranslation()), vec_to_bvh_cm(want), atol=1e-3)


def test_a_map_missing_a_segment_is_refused(tmp_path, rig):
    from animtool.retarget import NameMapError

    bad = tmp_path / "partial.yaml"
    bad.write_text("name: partial\ndescription: x\njoints:\n  Hips: [pelvis]\n")
    with pytest.raises(NameMapError, match="names no joint for rig segment"):
        output_names(load_map(bad, rig), rig)

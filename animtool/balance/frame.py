"""Per-frame numeric quantities from Pinocchio: everything the QP's parameters need.

Computed once per simulation step at the given ``q, v`` (internal frame, metres):
centroidal momentum matrix and its drift, CoM and its velocity, sole-frame Jacobians
and acceleration drifts, the push force and its moment about the CoM, the support
polygon. The QP never calls Pinocchio itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..conventions import GRAVITY_VECTOR
from ..contact import (  # noqa: F401 - the contact geometry, also read from here by the QP pieces and the audit
    FootDown,
    FootRef,
    FootSettle,
    SUPPORT_HEIGHT_M,
    convex_hull_ccw,
    hind_outline_local,
    part_below,
    polygon_edges,
    settle_onto_floor,
    signed_distance_inside,
    sole_local_bent,
    sole_outline_local,
    sole_points_at,
    sole_points_world,
    supporting_part,
    toe_extension_rad,
    toes_bend,
)


@dataclass
class FrameQuantities:
    """Numeric quantities at one step (world frame, SI units).

    Attributes:
        t_s: time [s]. q, v: configuration and velocity.
        mass_kg: total mass. com_m, vcom_mps: CoM position and velocity.
        Ag: (6, nv) centroidal momentum matrix, rows (linear [kg m/s], angular [kg m^2/s]
            about the CoM). hdot_drift: (6,) the momentum rate at qdd = 0, so hdot = Ag qdd + hdot_drift.
        foot_J: (6 k, nv) sole-frame Jacobians (LOCAL_WORLD_ALIGNED, linear then angular)
            of the planted feet; foot_drift: (6 k,) their acceleration at qdd = 0;
            foot_err: (6 k,) pose error against the references (position [m], rotation
            vector [rad], world axes); foot_vel: (6 k,) their velocity relative to the
            references' (zero for a foot held still); ``foot_drift`` is likewise less the
            references' acceleration (a foot turning down, :class:`FootDown`).
        push_force_N: (3,) push force; push_point_m: (3,) where it acts;
            push_moment_com_Nm: (3,) its moment about the CoM.
        edges: (n, 3) support polygon half-planes a x + b y + c >= 0 with (a, b) unit
            inward normals [m]; support_xy: (m, 2) the polygon's vertices.
    """

    t_s: float
    q: np.ndarray
    v: np.ndarray
    mass_kg: float
    com_m: np.ndarray
    vcom_mps: np.ndarray
    Ag: np.ndarray
    hdot_drift: np.ndarray
    foot_J: np.ndarray
    foot_drift: np.ndarray
    foot_err: np.ndarray
    foot_vel: np.ndarray
    push_force_N: np.ndarray
    push_point_m: np.ndarray
    push_moment_com_Nm: np.ndarray
    edges: np.ndarray
    support_xy: np.ndarray

    @property
    def gravity(self) -> np.ndarray:
        return GRAVITY_VECTOR


class FrameComputer:
    """Computes :class:`FrameQuantities` with one reusable Pinocchio data."""

    def __init__(self, rig):
        import pinocchio as pin

        self.pin = pin
        self.rig = rig
        self.model = rig.model
        self.data = rig.model.createData()
        self.mass = rig.total_mass()
        self._push_frame = {}
        self._support_cache: dict = {}
        self._support_exact: tuple | None = None  # (the placements' bytes, the kept polygon)

    def compute(self, t_s: float, q: np.ndarray, v: np.ndarray, feet: list[FootRef], push,
                push_force_N) -> FrameQuantities:
        pin = self.pin
        model, data = self.model, self.data
        # Ag from computeCentroidalMap; the drift as the momentum rate at qdd = 0. (The
        # dAg of computeCentroidalMapTimeVariation misses the bias of composite joints in
        # pin 4.1: tests/test_balance.py checks the drift against pin.centerOfMass.)
        pin.computeCentroidalMap(model, data, q)
        Ag = np.array(data.Ag)
        com = np.array(data.com[0])
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, np.zeros(model.nv))
        hdot_drift = np.concatenate([data.dhg.linear, data.dhg.angular])
        vcom = Ag[:3] @ v / self.mass
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, data)  # (from the placements just computed)
        pin.updateFramePlacements(model, data)
        LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        J_rows, drift, err, vel = [], [], [], []
        refs = []
        for f in feet:
            ref, v_ref, a_ref = f.at(t_s)
            refs.append((f.name, ref))
            J = pin.getFrameJacobian(model, data, f.frame_id, LWA)
            acc = pin.getFrameClassicalAcceleration(model, data, f.frame_id, LWA)
            M = data.oMf[f.frame_id]
            e_pos = M.translation - ref.translation
            e_rot = pin.log3(M.rotation @ ref.rotation.T)
            J_rows.append(J)
            drift.append(np.concatenate([acc.linear, acc.angular]) - a_ref)
            err.append(np.concatenate([e_pos, e_rot]))
            vel.append(J @ v - v_ref)
        nv = model.nv
        foot_J = np.vstack(J_rows) if J_rows else np.zeros((0, nv))
        cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)  # noqa: E731
        # support polygon of the planted feet: where they are held (their references;
        # the Baumgarte rows keep them there to well below 0.1 mm), computed once per set
        hull, edges = self._support(refs)
        # push
        F = np.asarray(push_force_N, dtype=float)
        if push is not None:
            seg = self.rig.segment(push.body)
            Mb = data.oMf[self.rig.frame_id(seg.name)]
            r = Mb.act(np.asarray(push.point_m, dtype=float))
        else:
            r = com.copy()
        d = r - com
        mom = np.array([d[1] * F[2] - d[2] * F[1], d[2] * F[0] - d[0] * F[2], d[0] * F[1] - d[1] * F[0]])
        return FrameQuantities(t_s=t_s, q=q, v=v, mass_kg=self.mass, com_m=com, vcom_mps=vcom, Ag=Ag,
                               hdot_drift=hdot_drift, foot_J=foot_J, foot_drift=cat(drift), foot_err=cat(err),
                               foot_vel=cat(vel), push_force_N=F, push_point_m=r, push_moment_com_Nm=mom,
                               edges=edges, support_xy=hull)

    def _support(self, refs: list[tuple[str, object]]) -> tuple[np.ndarray, np.ndarray]:
        """The support polygon of feet held at ``refs`` ((name, placement)): of each sole
        the part within :data:`SUPPORT_HEIGHT_M` of its lowest point (all of a flat sole).

        Kept for the last set of placements: the same placements to 1e-9 (rounded) give
        the kept polygon; exactly the same ones (most steps: feet held still) are
        recognised from their bytes without rounding."""
        exact = tuple((name, M.homogeneous.tobytes()) for name, M in refs)
        if self._support_exact is not None and self._support_exact[0] == exact:
            return self._support_exact[1]
        key = tuple((name, tuple(np.round(M.translation, 9)), tuple(np.round(M.rotation.ravel(), 9)))
                    for name, M in refs)
        cached = self._support_cache.get(key)
        if cached is None:
            pts = [supporting_part(self.rig, name, M) for name, M in refs]
            hull = convex_hull_ccw(np.vstack(pts)) if pts else np.zeros((0, 2))
            edges = polygon_edges(hull) if len(hull) >= 3 else np.zeros((0, 3))
            cached = (hull, edges)
            self._support_cache = {key: cached}
        self._support_exact = (exact, cached)
        return cached

    def foot_refs(self, q: np.ndarray, names: list[str] | None = None) -> list[FootRef]:
        """References that hold the named feet (default: all contact segments) where they are at ``q``."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, q)
        out = []
        for seg in self.rig.feet:
            if names is not None and seg.name not in names:
                continue
            fid = self.rig.sole_frame(seg)
            out.append(FootRef(seg.name, fid, self.data.oMf[fid].copy()))
        return out

"""Per-frame numeric quantities from Pinocchio: everything the QP's parameters need.

Computed once per simulation step at the given ``q, v`` (internal frame, metres):
centroidal momentum matrix and its drift, CoM and its velocity, sole-frame Jacobians
and acceleration drifts, the push force and its moment about the CoM, the support
polygon. The QP never calls Pinocchio itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..conventions import GRAVITY_VECTOR


SUPPORT_HEIGHT_M = 0.005
"""A held sole supports where it is within this of its own lowest point [m]: a flat sole
all over, a foot held on its heel or toe along a strip by that edge (at 10 deg about 3 cm
deep). Half the audit's contact height (``AuditLimits.contact_height_m``, 1 cm above the
floor), so what the generator leans on the audit counts as support wherever the foot's
lowest point is within 5 mm of the floor."""


def _rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rodrigues: the rotation by ``angle_rad`` about the unit ``axis``. (``pin.exp3``
    is the same rotation; swapped in, its last-bit rounding differences changed 11 of the
    72 walking-table rows (final speeds, fall reasons) and turned one 30 Ns push from still
    to moving: the table is that sensitive, so the clips stay as they were.)"""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1.0 - math.cos(angle_rad)) * (K @ K)


@dataclass
class FootDown:
    """A held foot turning down flat about its low edge (a foot on its heel at a walk's
    takeover: foot slap): the sole placement ``oM0`` turned about ``axis`` (unit, world)
    through ``pivot_m`` (world) by ``angle_rad`` and lowered by ``drop_m`` (the pivot's
    height: the edge ends on the floor), both times a minimum-jerk ramp from 0 at
    ``t0_s`` to 1 at ``t0_s + duration_s``, at rest at both ends. The pivot (the heel
    edge) moves only down."""

    oM0: object
    pivot_m: np.ndarray
    axis: np.ndarray
    angle_rad: float
    t0_s: float
    duration_s: float
    drop_m: float = 0.0

    def at(self, t_s: float) -> tuple[object, np.ndarray, np.ndarray]:
        """(placement (pin.SE3), velocity (6,), classical acceleration (6,)) of the sole
        frame at ``t_s``: linear at its origin then angular, world axes."""
        import pinocchio as pin

        tau = min(max((t_s - self.t0_s) / self.duration_s, 0.0), 1.0)
        m = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        dm = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / self.duration_s
        ddm = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / self.duration_s ** 2
        R = _rotation(self.axis, self.angle_rad * m)
        ez = np.array([0.0, 0.0, 1.0])
        r = R @ (self.oM0.translation - self.pivot_m)  # pivot -> origin, turned
        o = self.pivot_m - m * self.drop_m * ez + r
        w = self.axis * self.angle_rad * dm
        al = self.axis * self.angle_rad * ddm
        v = np.cross(w, r) - dm * self.drop_m * ez
        a = np.cross(al, r) + np.cross(w, np.cross(w, r)) - ddm * self.drop_m * ez
        return pin.SE3(R @ self.oM0.rotation, o), np.concatenate([v, w]), np.concatenate([a, al])


@dataclass
class FootSettle:
    """A landed sole coming down onto the floor: the placement ``oM0`` (on the floor)
    raised by ``height_m`` x (1 - s)^3, s = (t - ``t0_s``) / ``duration_s`` in [0, 1]:
    from the touchdown height at the touchdown's downward speed ``3 height_m /
    duration_s`` to rest on the floor, never below it (the cubic's velocity and
    acceleration are zero at the floor)."""

    oM0: object
    height_m: float
    t0_s: float
    duration_s: float

    def at(self, t_s: float) -> tuple[object, np.ndarray, np.ndarray]:
        """(placement (pin.SE3), velocity (6,), classical acceleration (6,)) at ``t_s``."""
        import pinocchio as pin

        s = min(max((t_s - self.t0_s) / self.duration_s, 0.0), 1.0)
        h, T = self.height_m, self.duration_s
        o = self.oM0.translation + np.array([0.0, 0.0, h * (1.0 - s) ** 3])
        v = np.zeros(6)
        a = np.zeros(6)
        v[2] = -3.0 * h * (1.0 - s) ** 2 / T
        a[2] = 6.0 * h * (1.0 - s) / T ** 2
        return pin.SE3(self.oM0.rotation, o), v, a


def settle_onto_floor(oMfloor, height_m: float, down_speed_mps: float, t0_s: float,
                      omega_per_s: float) -> FootSettle | None:
    """The :class:`FootSettle` of a sole landing ``height_m`` above its place on the floor
    at ``down_speed_mps`` (> 0 downwards), or None when the held foot's vertical rows, a
    PD whose fastest decay rate is ``omega_per_s`` (``sqrt(kp)`` critically damped), stop
    it above the floor on their own (``down_speed_mps <= omega_per_s * height_m``). Faster,
    those rows overshoot it: a sole touching down 3.3 mm up at 0.5 m/s under
    kp 1600 / kd 80 went 2.1 mm under the floor (the audit's depth limit is 2 mm; CMU 07_03
    mid-stance pushed from the front, 120 Ns). The cubic takes 3 height / speed (at most
    3 / omega, 75 ms at the default gains) and decelerates at 2/3 speed^2 / height at
    first (50 m/s^2 there)."""
    if not (height_m > 0.0 and down_speed_mps > omega_per_s * height_m):
        return None
    return FootSettle(oM0=oMfloor, height_m=float(height_m), t0_s=float(t0_s),
                      duration_s=3.0 * float(height_m) / float(down_speed_mps))


@dataclass
class FootRef:
    """Where a planted foot must stay: the sole frame's world placement (pin.SE3), or,
    with ``down``, the placement it is turning down to flat (:class:`FootDown`) or
    coming down onto the floor along (:class:`FootSettle`)."""

    name: str
    frame_id: int
    oMref: object
    down: FootDown | FootSettle | None = None

    def at(self, t_s: float) -> tuple[object, np.ndarray, np.ndarray]:
        """(placement, velocity (6,), classical acceleration (6,)) of the reference at ``t_s``."""
        if self.down is None:
            return self.oMref, _ZERO6, _ZERO6
        return self.down.at(t_s)


_ZERO6 = np.zeros(6)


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


def convex_hull_ccw(points_xy: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise, no repeated vertex."""
    P = sorted({(float(x), float(y)) for x, y in np.asarray(points_xy)[:, :2]})
    if len(P) < 3:
        return np.array(P)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    for p in reversed(P):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def part_below(outline: np.ndarray, height_m: float) -> np.ndarray:
    """The part of a planar outline (n, 3) (world, in its order: a sole) that lies below
    ``height_m``: the polygon clipped by the plane z = height_m, edges crossing it cut
    where they cross, as (m, 2) floor points. A flat sole on the floor gives its whole
    outline; a foot tilted onto its heel or toe the strip along that edge (empty if no
    point is below)."""
    P = np.asarray(outline, dtype=float)
    n = len(P)
    out = []
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        a_in, b_in = a[2] <= height_m, b[2] <= height_m
        if a_in:
            out.append(a[:2])
        if a_in != b_in:  # the edge crosses the plane: where it does
            t = (height_m - a[2]) / (b[2] - a[2])
            out.append((a + t * (b - a))[:2])
    return np.array(out).reshape(-1, 2)


def toes_bend(seg) -> bool:
    """Whether a segment's toes bend (a ball line and ``toe_max_rad`` > 0: a contact
    segment with ``toe_extension_max_deg``); else its sole is one rigid plate."""
    return seg.ball_x_m is not None and seg.toe_max_rad > 0.0


def sole_outline_local(seg) -> tuple[np.ndarray, np.ndarray]:
    """The sole outline in the sole frame, (n, 3) at z = 0, in its (ccw) order, with the
    points where it crosses the ball line (x = ``ball_x_m``) inserted when the toes bend
    (``toe_max_rad`` > 0), and the (n,) mask of the toes' points (in front of that line).
    Cached on the segment."""
    cached = getattr(seg, "_outline_cache", None)
    if cached is not None:
        return cached
    P = [np.array([p[0], p[1], 0.0]) for p in seg.sole_m]
    bend = toes_bend(seg)
    out, toe = [], []
    n = len(P)
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        out.append(a)
        toe.append(bool(bend and a[0] > seg.ball_x_m + 1e-9))
        if bend and (a[0] - seg.ball_x_m) * (b[0] - seg.ball_x_m) < 0.0:
            t = (seg.ball_x_m - a[0]) / (b[0] - a[0])
            out.append(a + t * (b - a))
            toe.append(False)
    res = (np.array(out), np.array(toe, dtype=bool))
    object.__setattr__(seg, "_outline_cache", res)
    return res


def hind_outline_local(seg) -> np.ndarray:
    """(m, 3) the sole points (sole frame, z = 0) that bound how low a foot reaches: the
    whole outline, or where the toes bend the outline up to the ball (bent toes are never
    lower than the ball line within their range)."""
    P, toe = sole_outline_local(seg)
    return P[~toe]


def toe_extension_rad(seg, R: np.ndarray) -> float:
    """How far the toes of a foot whose sole frame has rotation ``R`` (world) are
    extended at the ball [rad]: a foot pitched toe-down keeps them level (flat on the
    floor when the ball is on it), up to ``toe_max_rad``; toe-up, or a rigid sole, 0."""
    if not toes_bend(seg):
        return 0.0
    phi = math.atan2(-float(R[2, 0]), float(R[2, 2]))
    return min(max(phi, 0.0), seg.toe_max_rad)


def sole_local_bent(seg, phi_rad: float) -> np.ndarray:
    """(n, 3) the outline of :func:`sole_outline_local` in the sole frame with the toes
    extended by ``phi_rad`` about the ball line (x = ``ball_x_m``, z = 0)."""
    P, toe = sole_outline_local(seg)
    if phi_rad == 0.0 or not toe.any():
        return P
    Q = P.copy()
    dx = P[toe, 0] - seg.ball_x_m
    Q[toe, 0] = seg.ball_x_m + dx * math.cos(phi_rad)
    Q[toe, 2] = dx * math.sin(phi_rad)
    return Q


def sole_points_at(seg, R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(n, 3) a contact segment's sole outline in the world for its sole frame's world
    rotation ``R`` and origin ``p``, the toes bent as :func:`toe_extension_rad` says (the
    order of :func:`sole_outline_local`)."""
    return sole_local_bent(seg, toe_extension_rad(seg, R)) @ np.asarray(R).T + np.asarray(p)


def sole_points_world(rig, foot: str, oMsole) -> np.ndarray:
    """(n, 3) the foot's sole outline in the world at a sole placement (:func:`sole_points_at`)."""
    return sole_points_at(rig.segment(foot), np.asarray(oMsole.rotation), np.asarray(oMsole.translation))


def supporting_part(rig, foot: str, oMsole) -> np.ndarray:
    """(m, 2) the part of a sole held at ``oMsole`` that the generator lets support:
    within :data:`SUPPORT_HEIGHT_M` of its lowest point."""
    P = sole_points_world(rig, foot, oMsole)
    return part_below(P, float(P[:, 2].min()) + SUPPORT_HEIGHT_M)


def polygon_edges(hull_ccw: np.ndarray) -> np.ndarray:
    """Half-planes (a, b, c), unit inward normal, of a counter-clockwise polygon."""
    rows = []
    n = len(hull_ccw)
    for i in range(n):
        p0, p1 = hull_ccw[i], hull_ccw[(i + 1) % n]
        d = p1 - p0
        L = float(np.hypot(*d))
        if L < 1e-12:
            continue
        nx, ny = -d[1] / L, d[0] / L  # left normal = inward for ccw
        rows.append((nx, ny, -(nx * p0[0] + ny * p0[1])))
    return np.array(rows)


def signed_distance_inside(edges: np.ndarray, p_xy: np.ndarray) -> float:
    """Distance [m] of a point inside a convex polygon (negative outside; exact inside,
    a lower bound on the distance outside)."""
    return float(np.min(edges[:, 0] * p_xy[0] + edges[:, 1] * p_xy[1] + edges[:, 2]))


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

    def compute(self, t_s: float, q: np.ndarray, v: np.ndarray, feet: list[FootRef], push, push_force_N) -> FrameQuantities:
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
        pin.computeJointJacobians(model, data, q)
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
        the part within :data:`SUPPORT_HEIGHT_M` of its lowest point (all of a flat sole)."""
        key = tuple((name, tuple(np.round(M.translation, 9)), tuple(np.round(M.rotation.ravel(), 9)))
                    for name, M in refs)
        cached = self._support_cache.get(key)
        if cached is None:
            pts = [supporting_part(self.rig, name, M) for name, M in refs]
            hull = convex_hull_ccw(np.vstack(pts)) if pts else np.zeros((0, 2))
            edges = polygon_edges(hull) if len(hull) >= 3 else np.zeros((0, 3))
            cached = (hull, edges)
            self._support_cache = {key: cached}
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

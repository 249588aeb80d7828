"""The rig: a frozen description of the body and its Pinocchio model.

A rig file (``rigs/*.yaml``) lists segments (rigid bodies) parent-first with their joint
axes, ranges, masses and shapes as fractions of height and mass; :func:`load_rig` scales
them to ``height_m``/``mass_kg``, computes inertias from the shapes with trimesh and
builds a Pinocchio model with a free-flyer root.

Pinocchio layout: joint 1 is the free-flyer of the root segment (q: xyz + quaternion
xyzw, v: linear + angular velocity in the root's local frame); every other segment has
one joint, a revolute hinge or a composite of three hinges ("ball joint" in the
paper's sense) whose angles are ``q[seg.idx_q : seg.idx_q + seg.nq]`` in the order of
``seg.axes``. Joint placements carry no rotation, so ``q`` at zero angles is the rest
T-pose. Frames: one BODY frame per segment (same name), ``<Foot>_sole`` (the sole
origin under the ankle, on the floor at rest) for contact segments and ``<Seg>_end`` for
end sites.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from . import paths
from .conventions import axis_rotation
from .errors import PoseError, RigError, choices
from .yamlio import Lines, as_number, as_vector, check_keys, load_yaml

AXIS_VECTORS = {
    "x": np.array([1.0, 0.0, 0.0]),
    "y": np.array([0.0, 1.0, 0.0]),
    "z": np.array([0.0, 0.0, 1.0]),
}
SIGNED_AXES = {s + a for a in "xyz" for s in ("", "-")}

_SEGMENT_KEYS = {"parent", "offset_h", "mass_fraction", "com_h", "joint", "shapes", "end_site_h",
                 "sole_h", "sole_z_h", "ball_x_h", "toe_extension_max_deg", "contact", "mirror_of"}
_JOINT_KEYS = {"axes", "range_deg"}
_SHAPE_KEYS = {"capsule": {"type", "a_h", "b_h", "radius_h"},
               "ellipsoid": {"type", "center_h", "radii_h"},
               "box": {"type", "center_h", "size_h"}}
_TOP_KEYS = {"name", "description", "height_m", "mass_kg", "segments", "poses", "shoes", "extends"}
_SHOE_KEYS = {"heel_m", "toe_m", "description"}
_POSE_KEYS = {"description", "angles_deg", "stand"}
_STAND_KEYS = {"com_ahead_of_ankle_m"}


def signed_axis(name: str) -> np.ndarray:
    """``'-x'`` -> (-1, 0, 0)."""
    return -AXIS_VECTORS[name[1]] if name.startswith("-") else AXIS_VECTORS[name]


def mirror_axis(name: str) -> str:
    """Mirror across the sagittal (x-z) plane: x and z flip sense, y keeps it."""
    base = name.lstrip("-")
    if base == "y":
        return name
    return base if name.startswith("-") else "-" + base


@dataclass(frozen=True)
class Shape:
    """A primitive in the segment frame [m]: capsule (a, b, radius), ellipsoid, box."""

    kind: str
    params: dict[str, Any]

    def mesh(self):
        """A trimesh mesh of this shape in the segment frame."""
        import trimesh

        if self.kind == "capsule":
            a, b, r = np.asarray(self.params["a"]), np.asarray(self.params["b"]), float(self.params["radius"])
            axis = b - a
            length = float(np.linalg.norm(axis))
            m = trimesh.creation.capsule(height=max(length, 1e-6), radius=r, count=[16, 16])
            # trimesh's capsule is along z, centred at the origin
            T = np.eye(4)
            if length > 1e-9:
                T[:3, :3] = _rotation_z_to(axis / length)
            T[:3, 3] = (a + b) / 2
            m.apply_transform(T)
            return m
        if self.kind == "ellipsoid":
            m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
            m.apply_scale(np.asarray(self.params["radii"]))
            m.apply_translation(np.asarray(self.params["center"]))
            return m
        if self.kind == "box":
            m = trimesh.creation.box(extents=np.asarray(self.params["size"]))
            m.apply_translation(np.asarray(self.params["center"]))
            return m
        raise ValueError(self.kind)


def _rotation_z_to(u: np.ndarray) -> np.ndarray:
    """A rotation taking +z onto unit vector u."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, u)
    c = float(np.dot(z, u))
    if np.linalg.norm(v) < 1e-9 or c < -1.0 + 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1.0 / (1.0 + c))


@dataclass(frozen=True)
class Segment:
    """One rigid body and the joint that carries it (all in metres, kg, radians).

    ``offset_m``: the joint origin in the parent segment's frame at rest.
    ``axes``: hinge axis names in the segment frame, applied in order (R = R0 R1 R2);
    empty for the free-flyer root. ``lower_rad``/``upper_rad``: per-axis range.
    ``com_m``, ``inertia_kgm2``: CoM in the segment frame, inertia about the CoM.
    ``sole_m``: for contact segments, the sole outline (N, 2) in the segment frame's
    x-y plane, counter-clockwise, at height ``sole_z_m`` below the joint.
    """

    name: str
    parent: str | None
    offset_m: np.ndarray
    axes: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    mass_kg: float
    com_m: np.ndarray
    inertia_kgm2: np.ndarray
    shapes: tuple[Shape, ...]
    end_site_m: np.ndarray | None
    sole_m: np.ndarray | None
    sole_z_m: float
    contact: bool
    ball_x_m: float | None = None
    """Contact segments: x of the ball of the foot (the metatarsal heads) in the segment
    frame [m]: the line a foot rolls about at heel-off (the toes bend, they are no lever)."""
    toe_max_rad: float = 0.0
    """Contact segments: how far the toes (the sole in front of ``ball_x_m``, massless)
    extend at the ball [rad]: a foot pitched toe-down keeps them level up to this angle,
    beyond it they turn with the foot (:func:`animtool.balance.frame.toe_extension_rad`).
    0: one rigid plate."""
    joint_id: int = -1
    idx_q: int = -1
    idx_v: int = -1

    @property
    def nq(self) -> int:
        return len(self.axes)

    @property
    def is_root(self) -> bool:
        return self.parent is None


@dataclass(frozen=True)
class PoseSpec:
    """A named start pose: joint angles [deg] by segment, optionally a standing solve."""

    name: str
    description: str
    angles_deg: dict[str, list[float]]
    com_ahead_of_ankle_m: float | None


@dataclass(frozen=True)
class Rig:
    """A loaded rig. Frozen: build a new one to change height or mass."""

    name: str
    description: str
    height_m: float
    mass_kg: float
    source: str
    segments: tuple[Segment, ...]
    poses: dict[str, PoseSpec] = field(repr=False)
    model: Any = field(repr=False)

    # ----- names -------------------------------------------------------------------
    @cached_property
    def _by_name(self) -> dict[str, Segment]:
        return {s.name: s for s in self.segments}

    @property
    def segment_names(self) -> list[str]:
        return [s.name for s in self.segments]

    def segment(self, name: str) -> Segment:
        """The segment called ``name``; an unknown name lists the rig's segments."""
        try:
            return self._by_name[name]
        except KeyError:
            raise RigError(f"rig {self.name!r} has no body {name!r}; bodies: "
                           f"{', '.join(self.segment_names)}") from None

    @property
    def root(self) -> Segment:
        return self.segments[0]

    @property
    def feet(self) -> tuple[Segment, ...]:
        """Contact segments (left first), whose soles make the support polygon."""
        return tuple(s for s in self.segments if s.contact)

    def require_contacts(self) -> None:
        """Raise :class:`RigError` naming the contact segment the balance generator lacks.

        The generator stands on two feet and steps with either (the step's ``foot:
        left|right``): it needs a contact segment on each side, one whose name starts with
        ``Left`` and one with ``Right``; with only one foot the support polygon is one sole
        and no step can be planned (a rig without its ``RightFoot`` balanced on the left
        sole alone, failed at 0 s and still wrote its clip)."""
        names = [f.name for f in self.feet]
        sides = {"left": [n for n in names if n.lower().startswith("left")],
                 "right": [n for n in names if n.lower().startswith("right")]}
        if len(names) >= 2 and not (sides["left"] or sides["right"]):
            return  # two feet named otherwise: the generator tells them apart by name order
        for side, other in (("left", "right"), ("right", "left")):
            if not sides[side]:
                have = sides[other][0] if sides[other] else (names[0] if names else None)
                want = (side.capitalize() + have[len(other):]) if have and sides[other] else f"a {side} foot"
                raise RigError(f"rig {self.name!r} has no {side} contact segment: the generator needs {want} "
                               f"(with contact: true) beside {have}; contact segments: {choices(names)}",
                               path=self.source)

    @property
    def joints(self) -> tuple[Segment, ...]:
        """All segments but the root (those with hinge angles)."""
        return self.segments[1:]

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_dof(self) -> int:
        """Number of joint DOF without the free-flyer (34 for the paper's model)."""
        return sum(s.nq for s in self.joints)

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise RigError(f"rig {self.name!r} has no frame {name!r}")
        return self.model.getFrameId(name)

    def sole_frame(self, foot: Segment | str) -> int:
        seg = self.segment(foot) if isinstance(foot, str) else foot
        return self.frame_id(f"{seg.name}_sole")

    # ----- limits --------------------------------------------------------------------
    @cached_property
    def lower_q(self) -> np.ndarray:
        """Lower joint limits over q (the free-flyer's entries are -inf)."""
        lo = np.full(self.nq, -np.inf)
        for s in self.joints:
            lo[s.idx_q:s.idx_q + s.nq] = s.lower_rad
        return lo

    @cached_property
    def upper_q(self) -> np.ndarray:
        hi = np.full(self.nq, np.inf)
        for s in self.joints:
            hi[s.idx_q:s.idx_q + s.nq] = s.upper_rad
        return hi

    # ----- configurations ------------------------------------------------------------
    def q_from_angles(self, angles_rad: dict[str, np.ndarray], root_xyz_m=(0.0, 0.0, 0.0),
                      root_quat_xyzw=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
        """A configuration from per-segment angles (missing segments at zero)."""
        q = np.zeros(self.nq)
        q[0:3] = root_xyz_m
        q[3:7] = root_quat_xyzw
        for name, a in angles_rad.items():
            s = self.segment(name)
            a = np.asarray(a, dtype=float).reshape(-1)
            if a.size != s.nq:
                raise PoseError(f"{name} has {s.nq} angle(s) ({', '.join(s.axes)}), got {a.size}")
            q[s.idx_q:s.idx_q + s.nq] = a
        return q

    def angles(self, q: np.ndarray, name: str) -> np.ndarray:
        s = self.segment(name)
        return np.asarray(q)[s.idx_q:s.idx_q + s.nq]

    @cached_property
    def tpose_q(self) -> np.ndarray:
        """The rest pose: T-pose with the soles on the floor."""
        return self._place_on_floor(self.q_from_angles({}))

    def pose_names(self) -> list[str]:
        return list(self.poses)

    def pose_q(self, name: str) -> np.ndarray:
        """The configuration of a named pose; an unknown name lists the poses."""
        if name not in self.poses:
            raise PoseError(f"rig {self.name!r} has no pose {name!r}; poses: {choices(self.poses)}")
        return self.resolve_pose(self.poses[name])

    def resolve_pose(self, spec: PoseSpec) -> np.ndarray:
        """Angles from the spec, then (if asked) the standing solve, then on the floor."""
        ang = {n: np.radians(np.asarray(a, dtype=float)) for n, a in spec.angles_deg.items()}
        q = self.q_from_angles(ang)
        if spec.com_ahead_of_ankle_m is not None:
            q = self._solve_standing(q, spec.com_ahead_of_ankle_m)
        q = self._place_on_floor(q)
        self.check_limits(q, what=f"pose {spec.name!r}")
        return q

    def check_limits(self, q: np.ndarray, what: str, tol_rad: float = 1e-9) -> None:
        for s in self.joints:
            a = q[s.idx_q:s.idx_q + s.nq]
            for i, ax in enumerate(s.axes):
                if not (s.lower_rad[i] - tol_rad <= a[i] <= s.upper_rad[i] + tol_rad):
                    raise PoseError(
                        f"{what}: {s.name} axis {i} ({ax}) at {math.degrees(a[i]):.1f} deg is outside "
                        f"its range [{math.degrees(s.lower_rad[i]):.0f}, {math.degrees(s.upper_rad[i]):.0f}] deg")

    def _legs(self) -> list[tuple[Segment, Segment, Segment]]:
        out = []
        for foot in self.feet:
            shank = self.segment(foot.parent)
            thigh = self.segment(shank.parent)
            out.append((thigh, shank, foot))
        return out

    def _solve_standing(self, q: np.ndarray, ahead_m: float) -> np.ndarray:
        """Pitch the hips (ankles compensating, pelvis upright, soles flat) so the CoM
        stands ``ahead_m`` in front of the ankles."""
        import pinocchio as pin

        data = self.model.createData()
        legs = self._legs()

        def with_hip(h: float) -> np.ndarray:
            qq = q.copy()
            for thigh, shank, foot in legs:
                k = qq[shank.idx_q]  # knee (y axis)
                qq[thigh.idx_q] = h
                qq[foot.idx_q] = -(h + k)
            return qq

        def f(h: float) -> float:
            qq = with_hip(h)
            c = pin.centerOfMass(self.model, data, qq)
            pin.framesForwardKinematics(self.model, data, qq)
            ankle_x = np.mean([data.oMf[self.frame_id(ft.name)].translation[0] for _, _, ft in legs])
            return c[0] - ankle_x - ahead_m

        lo, hi = math.radians(-40), math.radians(30)
        flo, fhi = f(lo), f(hi)
        if flo * fhi > 0:
            raise PoseError(f"cannot stand with the CoM {ahead_m} m ahead of the ankles")
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            fm = f(mid)
            if (fm > 0) == (fhi > 0):
                hi, fhi = mid, fm
            else:
                lo, flo = mid, fm
        return with_hip(0.5 * (lo + hi))

    def _place_on_floor(self, q: np.ndarray) -> np.ndarray:
        """Translate the root so the lowest sole point is on z = 0 and the mean ankle
        position is at x = y = 0."""
        import pinocchio as pin

        q = q.copy()
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        zs, xy = [], []
        for ft in self.feet:
            M = data.oMf[self.sole_frame(ft)]
            for p in ft.sole_m:
                zs.append((M.act(np.array([p[0], p[1], 0.0])))[2])
            xy.append(data.oMf[self.frame_id(ft.name)].translation[:2])
        if zs:
            q[2] -= min(zs)
            q[0:2] -= np.mean(xy, axis=0)
        return q

    # ----- kinematics helpers -----------------------------------------------------------
    def total_mass(self) -> float:
        return float(sum(s.mass_kg for s in self.segments))

    def world_placements(self, q: np.ndarray) -> dict[str, Any]:
        """World placement (pin.SE3) of every segment frame at ``q``."""
        import pinocchio as pin

        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        return {s.name: data.oMf[self.frame_id(s.name)].copy() for s in self.segments}

    def local_rotation(self, q: np.ndarray, seg: Segment) -> np.ndarray:
        """The joint's rotation (parent frame -> segment frame) at ``q``, 3x3."""
        if seg.is_root:
            import pinocchio as pin

            return pin.Quaternion(*[q[6], q[3], q[4], q[5]]).normalized().toRotationMatrix()
        R = np.eye(3)
        for i, ax in enumerate(seg.axes):
            R = R @ _axis_rot(ax, q[seg.idx_q + i])
        return R

    def sole_polygon_world(self, q: np.ndarray, data=None) -> dict[str, np.ndarray]:
        """Each foot's sole outline in world x-y [m] at ``q`` (feet assumed flat)."""
        import pinocchio as pin

        data = data if data is not None else self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        out = {}
        for ft in self.feet:
            M = data.oMf[self.sole_frame(ft)]
            pts = np.array([M.act(np.array([p[0], p[1], 0.0])) for p in ft.sole_m])
            out[ft.name] = pts
        return out


def _axis_rot(name: str, angle: float) -> np.ndarray:
    if name.startswith("-"):
        return axis_rotation(name[1], -angle)
    return axis_rotation(name, angle)


# ---------------------------------------------------------------------------------------
# loading


def list_rigs() -> list[tuple[str, str]]:
    """(name, description) of every rig shipped in ``rigs/``."""
    out = []
    for p in sorted(paths.rigs_dir().glob("*.yaml"), key=lambda p: p.stem):
        try:
            data, _ = load_yaml(p)
            out.append((p.stem, str(data.get("description", "")) if isinstance(data, dict) else ""))
        except Exception:  # noqa: BLE001 - listing must not die on one bad file
            out.append((p.stem, "(unreadable)"))
    return out


def resolve_rig_path(rig: str | Path) -> Path:
    """A rig name (``humanoid``) or a path to a YAML file."""
    p = Path(rig)
    if p.suffix in (".yaml", ".yml") or p.exists() or "/" in str(rig):
        return p
    cand = paths.rigs_dir() / f"{rig}.yaml"
    if not cand.exists():
        names = [n for n, _ in list_rigs()]
        raise RigError(f"unknown rig {rig!r}; shipped rigs: {choices(names)} (or give a .yaml path)")
    return cand


def load_rig(rig: str | Path = "humanoid", *, height_m: float | None = None,
             mass_kg: float | None = None) -> Rig:
    """Load and build a rig, optionally rescaled to ``height_m``/``mass_kg``."""
    path = resolve_rig_path(rig)
    data, lines = load_yaml(path)
    data = _resolve_extends(data, lines, path, depth=0)
    return build_rig(data, lines, height_m=height_m, mass_kg=mass_kg)


def _resolve_extends(data: Any, lines: Lines, path: Path, depth: int) -> Any:
    """``extends: <rig>``: start from that rig's data; top-level keys given here replace
    the base's (``segments`` and ``poses`` merge by name)."""
    if not isinstance(data, dict) or "extends" not in data:
        return data
    if depth > 4:
        raise RigError("extends chain is too deep (more than 4)", path=lines.path, line=lines.of("extends"))
    base_name = data["extends"]
    if not isinstance(base_name, str):
        raise RigError("extends must be a rig name or path", path=lines.path, line=lines.of("extends"))
    base_path = resolve_rig_path(base_name if "/" in base_name or base_name.endswith(".yaml")
                                 else base_name)
    if base_path.resolve() == Path(path).resolve():
        raise RigError("a rig cannot extend itself", path=lines.path, line=lines.of("extends"))
    base, base_lines = load_yaml(base_path)
    base = _resolve_extends(base, base_lines, base_path, depth + 1)
    if not isinstance(base, dict):
        raise RigError("the extended rig is not a mapping", path=str(base_path))
    merged = dict(base)
    for k, v in data.items():
        if k == "extends":
            continue
        if k in ("segments", "poses") and isinstance(v, dict) and isinstance(base.get(k), dict):
            merged[k] = {**base[k], **v}
        else:
            merged[k] = v
    return merged


def build_rig(data: Any, lines: Lines, *, height_m: float | None = None, mass_kg: float | None = None) -> Rig:
    """A :class:`Rig` from a rig file's data (``lines`` for the errors' lines), rescaled to
    ``height_m`` / ``mass_kg`` when given. Raises :class:`RigError` at the offending line."""
    H, M = _rig_size(data, lines, height_m, mass_kg)
    resolved = _resolve_mirrors(data["segments"], lines)
    order = _segment_order(resolved, lines)
    protos, mass_sum = [], 0.0
    for n in order:
        raw, where = resolved[n]
        proto = _segment_proto(n, raw, where, H, lines)
        mass_sum += proto["mass_fraction"]
        protos.append(proto)
    if abs(mass_sum - 1.0) > 0.02:
        raise RigError(f"mass fractions sum to {mass_sum:.4f}, expected 1 (+-0.02)", path=lines.path,
                       line=lines.of("segments"))
    segments = []
    for p in protos:
        mass = M * p.pop("mass_fraction") / mass_sum
        inertia = _shape_inertia(p["shapes"], mass)
        segments.append(Segment(mass_kg=mass, inertia_kgm2=inertia, **p))
    if sum(1 for s in segments if s.contact) < 1:
        raise RigError("a rig needs at least one contact segment (a foot with contact: true)", path=lines.path)
    segments = _with_shoes(segments, data.get("shoes"), lines)
    poses = _poses(data.get("poses") or {}, lines, {s.name: s for s in segments})
    model, segments = _build_model(segments)
    return Rig(name=str(data["name"]), description=str(data.get("description", "")), height_m=H,
               mass_kg=M, source=lines.path, segments=tuple(segments), poses=poses, model=model)


def _rig_size(data: Any, lines: Lines, height_m: float | None, mass_kg: float | None) -> tuple[float, float]:
    """(height [m], mass [kg]): the file's, or the rescaling's (checked to human ranges)."""
    E = RigError
    check_keys(data, _TOP_KEYS, lines, error=E)
    for key in ("name", "height_m", "mass_kg", "segments"):
        if key not in data:
            raise E(f"missing key {key!r}", path=lines.path, line=lines.of())
    H = as_number(data["height_m"], lines, "height_m", positive=True, error=E)
    M = as_number(data["mass_kg"], lines, "mass_kg", positive=True, error=E)
    if height_m is not None:
        if not (math.isfinite(height_m) and 0.5 <= height_m <= 2.5):
            raise E(f"--height must be between 0.5 and 2.5 m, got {height_m}")
        H = float(height_m)
    if mass_kg is not None:
        if not (math.isfinite(mass_kg) and 10 <= mass_kg <= 250):
            raise E(f"--mass must be between 10 and 250 kg, got {mass_kg}")
        M = float(mass_kg)
    return H, M


def _resolve_mirrors(segs_raw: Any, lines: Lines) -> dict[str, tuple[dict, tuple]]:
    """Segment name -> (its raw data with ``mirror_of`` resolved, the key path its lines are under)."""
    E = RigError
    check_keys(segs_raw, set(segs_raw) if isinstance(segs_raw, dict) else set(), lines, "segments", error=E)
    if not segs_raw:
        raise E("no segments", path=lines.path, line=lines.of("segments"))
    resolved: dict[str, tuple[dict, tuple]] = {}
    for name, raw in segs_raw.items():
        where = ("segments", name)
        if not isinstance(name, str) or not name.replace("_", "a").isalnum() or name[0].isdigit():
            raise E(f"segment name {name!r} must be letters, digits and _ (not starting with a digit)",
                    path=lines.path, line=lines.of(*where))
        check_keys(raw, _SEGMENT_KEYS, lines, *where, error=E)
        if "mirror_of" in raw:
            src = raw["mirror_of"]
            if src not in segs_raw or "mirror_of" in segs_raw[src]:
                raise E(f"{name}: mirror_of {src!r} is not a plain segment; segments: {choices(segs_raw)}",
                        path=lines.path, line=lines.of(*where, "mirror_of"))
            base = dict(segs_raw[src])
            base.update({k: v for k, v in raw.items() if k != "mirror_of"})
            resolved[name] = (_mirror(base, segs_raw[src], raw), ("segments", src))
        else:
            resolved[name] = (raw, where)
    return resolved


def _segment_order(resolved: dict[str, tuple[dict, tuple]], lines: Lines) -> list[str]:
    """Segment names depth-first from the one root, children in file order."""
    E = RigError
    roots = [n for n, (r, _) in resolved.items() if r.get("parent") is None]
    if len(roots) != 1:
        raise E(f"a rig needs exactly one root (a segment with parent: null), found {len(roots)}: "
                f"{', '.join(roots) or 'none'}", path=lines.path, line=lines.of("segments"))
    children: dict[str, list[str]] = {n: [] for n in resolved}
    for n, (r, where) in resolved.items():
        p = r.get("parent")
        if p is None:
            continue
        if p not in resolved:
            raise E(f"{n}: parent {p!r} is not a segment; segments: {choices(resolved)}",
                    path=lines.path, line=lines.of("segments", n, "parent"))
        children[p].append(n)
    order: list[str] = []

    def visit(n: str, depth: int) -> None:
        if n in order or depth > len(resolved):
            raise E(f"segment {n!r} is part of a parent cycle", path=lines.path, line=lines.of("segments", n))
        order.append(n)
        for c in children[n]:
            visit(c, depth + 1)

    visit(roots[0], 0)
    if len(order) != len(resolved):
        missing = sorted(set(resolved) - set(order))
        raise E(f"segments not connected to the root {roots[0]!r}: {', '.join(missing)}",
                path=lines.path, line=lines.of("segments", missing[0]))
    return order


def _segment_proto(n: str, raw: dict, where: tuple, H: float, lines: Lines) -> dict:
    """One segment's fields (lengths scaled by the height ``H`` [m]) and its mass fraction."""
    E = RigError
    parent = raw.get("parent")
    offset = np.array(as_vector(raw.get("offset_h", [0, 0, 0]), 3, lines, *where, "offset_h", error=E)) * H
    if "mass_fraction" not in raw:
        raise E(f"{n}: missing mass_fraction", path=lines.path, line=lines.of(*where))
    mf = as_number(raw["mass_fraction"], lines, *where, "mass_fraction", error=E)
    if mf <= 0:
        raise E(f"{n}: mass_fraction must be > 0, got {raw['mass_fraction']!r}", path=lines.path,
                line=lines.of(*where, "mass_fraction"))
    com = np.array(as_vector(raw.get("com_h", [0, 0, 0]), 3, lines, *where, "com_h", error=E)) * H
    if parent is not None:
        axes, lo, hi = _joint_axes_and_range(n, raw, where, lines)
    elif "joint" in raw:
        raise E(f"{n}: the root has a free-flyer joint; remove 'joint'", path=lines.path,
                line=lines.of(*where, "joint"))
    else:
        axes, lo, hi = (), np.zeros(0), np.zeros(0)
    shapes = tuple(_shape(s, H, lines, *where, "shapes", i) for i, s in enumerate(raw.get("shapes") or []))
    if not shapes:
        raise E(f"{n}: needs at least one shape (for its inertia and mesh)", path=lines.path,
                line=lines.of(*where))
    end = raw.get("end_site_h")
    end_m = np.array(as_vector(end, 3, lines, *where, "end_site_h", error=E)) * H if end is not None else None
    contact = bool(raw.get("contact", False))
    sole = _sole(n, raw, where, H, lines) if contact else {"sole_m": None, "sole_z_m": 0.0, "ball_x_m": None,
                                                            "toe_max_rad": 0.0}
    return dict(name=n, parent=parent, offset_m=offset, axes=axes, lower_rad=lo, upper_rad=hi,
                mass_fraction=mf, com_m=com, shapes=shapes, end_site_m=end_m, contact=contact, **sole)


def _joint_axes_and_range(n: str, raw: dict, where: tuple, lines: Lines) -> tuple[tuple[str, ...], np.ndarray,
                                                                                  np.ndarray]:
    """A joint's axes and its range [rad] (lower, upper per axis)."""
    E = RigError
    if "joint" not in raw:
        raise E(f"{n}: missing joint (axes and range_deg)", path=lines.path, line=lines.of(*where))
    j = check_keys(raw["joint"], _JOINT_KEYS, lines, *where, "joint", error=E)
    ax = j.get("axes")
    if not isinstance(ax, list) or not 1 <= len(ax) <= 3 or any(a not in SIGNED_AXES for a in ax):
        raise E(f"{n}: joint.axes must be 1 to 3 of {choices(SIGNED_AXES)}, got {ax!r}",
                path=lines.path, line=lines.of(*where, "joint", "axes"))
    axes = tuple(ax)
    if any(a.lstrip("-") == b.lstrip("-") for a, b in zip(axes, axes[1:])):
        raise E(f"{n}: joint.axes {ax!r} repeats an axis in a row (a degenerate joint)",
                path=lines.path, line=lines.of(*where, "joint", "axes"))
    rng = j.get("range_deg")
    if not isinstance(rng, list) or len(rng) != len(axes):
        raise E(f"{n}: joint.range_deg needs one [min, max] per axis ({len(axes)})",
                path=lines.path, line=lines.of(*where, "joint", "range_deg"))
    lo_l, hi_l = [], []
    for i, r in enumerate(rng):
        a, b = as_vector(r, 2, lines, *where, "joint", "range_deg", i, error=E)
        if not a < b:
            raise E(f"{n}: joint range {r!r} must have min < max", path=lines.path,
                    line=lines.of(*where, "joint", "range_deg", i))
        lo_l.append(math.radians(a))
        hi_l.append(math.radians(b))
    return axes, np.array(lo_l), np.array(hi_l)


def _sole(n: str, raw: dict, where: tuple, H: float, lines: Lines) -> dict:
    """A contact segment's sole outline [m], sole height [m], ball line [m] and toe range [rad]."""
    E = RigError
    pts = raw.get("sole_h")
    if not isinstance(pts, list) or len(pts) < 3:
        raise E(f"{n}: a contact segment needs sole_h with at least 3 points", path=lines.path,
                line=lines.of(*where))
    sole = np.array([as_vector(p, 2, lines, *where, "sole_h", i, error=E) for i, p in enumerate(pts)]) * H
    sole = _convex_ccw(sole)
    sole_z = as_number(raw.get("sole_z_h", 0.0), lines, *where, "sole_z_h", error=E) * H
    if "ball_x_h" in raw:
        ball_x = as_number(raw["ball_x_h"], lines, *where, "ball_x_h", error=E) * H
        if not float(sole[:, 0].min()) < ball_x < float(sole[:, 0].max()):
            raise E(f"{n}: ball_x_h must lie inside the sole's length", path=lines.path,
                    line=lines.of(*where, "ball_x_h"))
    else:  # no figure given: three quarters of the way from the heel to the toe tip
        ball_x = float(sole[:, 0].min() + 0.75 * (sole[:, 0].max() - sole[:, 0].min()))
    toe_max = as_number(raw.get("toe_extension_max_deg", 0.0), lines, *where, "toe_extension_max_deg",
                        nonneg=True, error=E)
    if toe_max > 90.0:
        raise E(f"{n}: toe_extension_max_deg must lie in [0, 90]", path=lines.path,
                line=lines.of(*where, "toe_extension_max_deg"))
    return {"sole_m": sole, "sole_z_m": sole_z, "ball_x_m": ball_x, "toe_max_rad": math.radians(toe_max)}


def _with_shoes(segments: list[Segment], shoes: Any, lines: Lines) -> list[Segment]:
    """The contact segments' soles lengthened by the ``shoes`` section's heel and toe [m]."""
    if shoes is None:
        return segments
    E = RigError
    check_keys(shoes, _SHOE_KEYS, lines, "shoes", error=E)
    heel = as_number(shoes.get("heel_m", 0.0), lines, "shoes", "heel_m", nonneg=True, error=E)
    toe = as_number(shoes.get("toe_m", 0.0), lines, "shoes", "toe_m", nonneg=True, error=E)
    if heel > 0.05 or toe > 0.05:
        raise E("shoe allowances above 5 cm are not a shoe", path=lines.path, line=lines.of("shoes"))
    from dataclasses import replace as _replace

    return [_replace(s, sole_m=_shod(s.sole_m, heel, toe)) if s.contact else s for s in segments]


def _neg(x: Any) -> Any:
    """-x for a number (or a number written as a string, YAML 1.1's 1e9); anything else
    unchanged, for the validation that follows to report at its line."""
    if isinstance(x, bool):
        return x
    if isinstance(x, (int, float)):
        return -x
    if isinstance(x, str):
        try:
            return -float(x)
        except ValueError:
            return x
    return x


def _mirror_vec(v: Any, n: int = 3) -> Any:
    """y negated in a list of ``n`` coordinates; anything malformed is left as it is."""
    if isinstance(v, list) and len(v) == n:
        return [v[0], _neg(v[1])] + list(v[2:])
    return v


def _mirror(base: dict, src_raw: dict, own: dict) -> dict:
    out = dict(base)
    for key in ("offset_h", "com_h", "end_site_h"):
        if key in src_raw and key not in own:
            out[key] = _mirror_vec(src_raw[key])
    if "joint" in src_raw and "joint" not in own and isinstance(src_raw["joint"], dict):
        j = dict(src_raw["joint"])
        if isinstance(j.get("axes"), list):
            j["axes"] = [mirror_axis(a) if isinstance(a, str) and a in SIGNED_AXES else a for a in j["axes"]]
        out["joint"] = j
    if "shapes" in src_raw and "shapes" not in own and isinstance(src_raw["shapes"], list):
        shapes = []
        for sh in src_raw["shapes"]:
            s2 = dict(sh) if isinstance(sh, dict) else sh
            if isinstance(s2, dict):
                for k in ("a_h", "b_h", "center_h"):
                    if k in s2:
                        s2[k] = _mirror_vec(s2[k])
            shapes.append(s2)
        out["shapes"] = shapes
    if "sole_h" in src_raw and "sole_h" not in own and isinstance(src_raw["sole_h"], list):
        out["sole_h"] = [_mirror_vec(p, 2) for p in src_raw["sole_h"]]
    return out


SHAPE_EXTENT_MAX_H = 1.0
"""A segment's shape reaches at most this far from its joint, and is at most this big, in
body heights (the humanoid's reach 0.25): beyond it a number is a typo (a capsule 1e99
heights long gave an inertia Pinocchio rejects)."""


def _shape(raw: Any, H: float, lines: Lines, *where) -> Shape:
    E = RigError
    if not isinstance(raw, dict) or raw.get("type") not in _SHAPE_KEYS:
        raise E(f"shape must be a mapping with type one of {choices(_SHAPE_KEYS)}", path=lines.path,
                line=lines.of(*where))
    kind = raw["type"]
    check_keys(raw, _SHAPE_KEYS[kind], lines, *where, error=E)
    shape = _shape_of(kind, raw, H, lines, *where)
    for key, val in shape.params.items():
        extent_h = float(np.max(np.abs(val))) / H
        if extent_h > SHAPE_EXTENT_MAX_H:
            raise E(f"{key}_h of a {kind} is {extent_h:g} body heights; a segment's shapes "
                    f"lie within {SHAPE_EXTENT_MAX_H:g} body height of its joint", path=lines.path,
                    line=lines.of(*where))
    return shape


def _shape_of(kind: str, raw: dict, H: float, lines: Lines, *where) -> Shape:
    E = RigError
    if kind == "capsule":
        r = as_number(raw.get("radius_h"), lines, *where, "radius_h", positive=True, error=E)
        return Shape(kind, {"a": np.array(as_vector(raw.get("a_h"), 3, lines, *where, "a_h", error=E)) * H,
                            "b": np.array(as_vector(raw.get("b_h"), 3, lines, *where, "b_h", error=E)) * H,
                            "radius": r * H})
    if kind == "ellipsoid":
        radii = as_vector(raw.get("radii_h"), 3, lines, *where, "radii_h", error=E)
        if min(radii) <= 0:
            raise E("ellipsoid radii must be > 0", path=lines.path, line=lines.of(*where))
        center = np.array(as_vector(raw.get("center_h"), 3, lines, *where, "center_h", error=E)) * H
        return Shape(kind, {"center": center, "radii": np.array(radii) * H})
    size = as_vector(raw.get("size_h"), 3, lines, *where, "size_h", error=E)
    if min(size) <= 0:
        raise E("box size must be > 0", path=lines.path, line=lines.of(*where))
    return Shape(kind, {"center": np.array(as_vector(raw.get("center_h"), 3, lines, *where, "center_h", error=E)) * H,
                        "size": np.array(size) * H})


def _shape_inertia(shapes: tuple[Shape, ...], mass_kg: float) -> np.ndarray:
    """Inertia [kg m^2] of the union of shapes at uniform density, scaled to ``mass_kg``,
    about the shapes' own centroid (used about the tabulated CoM)."""
    meshes = [s.mesh() for s in shapes]
    vol = sum(m.volume for m in meshes)
    c = sum(m.center_mass * m.volume for m in meshes) / vol
    I = np.zeros((3, 3))
    for m in meshes:
        # inertia of each piece about its own centroid at unit density, shifted to c
        Im = m.moment_inertia  # density 1
        d = m.center_mass - c
        I += Im + m.volume * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return I * (mass_kg / vol)


def _shod(sole: np.ndarray, heel_m: float, toe_m: float) -> np.ndarray:
    """The outsole of a shoe on this foot: the rearmost outline points moved back by
    ``heel_m``, the foremost forward by ``toe_m`` [m]."""
    out = sole.copy()
    xmin, xmax = sole[:, 0].min(), sole[:, 0].max()
    out[np.isclose(sole[:, 0], xmin, atol=1e-9), 0] -= heel_m
    out[np.isclose(sole[:, 0], xmax, atol=1e-9), 0] += toe_m
    return out


def _convex_ccw(pts: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    P = sorted(map(tuple, np.asarray(pts, dtype=float)))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(P):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _poses(raw: Any, lines: Lines, segs: dict[str, Segment]) -> dict[str, PoseSpec]:
    E = RigError
    if not isinstance(raw, dict):
        raise E("poses must be a mapping", path=lines.path, line=lines.of("poses"))
    out = {}
    for name, p in raw.items():
        where = ("poses", name)
        check_keys(p, _POSE_KEYS, lines, *where, error=E)
        angles = p.get("angles_deg") or {}
        check_keys(angles, set(segs), lines, *where, "angles_deg", what="body", error=E)
        ang = {}
        for seg, vals in angles.items():
            s = segs[seg]
            if s.parent is None:
                raise E(f"pose {name}: the root {seg} has no joint angles", path=lines.path,
                        line=lines.of(*where, "angles_deg", seg))
            ang[seg] = as_vector(vals, len(s.axes), lines, *where, "angles_deg", seg, error=E)
        stand = p.get("stand")
        ahead = None
        if stand is not None:
            check_keys(stand, _STAND_KEYS, lines, *where, "stand", error=E)
            ahead = as_number(stand.get("com_ahead_of_ankle_m", 0.0), lines, *where, "stand",
                              "com_ahead_of_ankle_m", error=E)
        out[name] = PoseSpec(name=name, description=str(p.get("description", "")), angles_deg=ang,
                             com_ahead_of_ankle_m=ahead)
    return out


def _build_model(segments: list[Segment]):
    """Pinocchio model: free-flyer root, composite hinge joints, one body frame each."""
    import pinocchio as pin
    from dataclasses import replace

    model = pin.Model()
    model.name = "animtool"
    joint_of: dict[str, int] = {}
    frame_of: dict[str, int] = {}
    out = []
    for s in segments:
        if s.is_root:
            jm = pin.JointModelFreeFlyer()
            parent_joint, placement = 0, pin.SE3.Identity()
        else:
            parent_joint = joint_of[s.parent]
            placement = pin.SE3(np.eye(3), s.offset_m)
            if len(s.axes) == 1:
                jm = pin.JointModelRevoluteUnaligned(signed_axis(s.axes[0]))
            else:
                jm = pin.JointModelComposite()
                for ax in s.axes:
                    jm.addJoint(pin.JointModelRevoluteUnaligned(signed_axis(ax)))
        jid = model.addJoint(parent_joint, jm, placement, s.name)
        joint_of[s.name] = jid
        model.appendBodyToJoint(jid, pin.Inertia(s.mass_kg, s.com_m, s.inertia_kgm2), pin.SE3.Identity())
        prev = frame_of.get(s.parent, 0)
        fid = model.addFrame(pin.Frame(s.name, jid, prev, pin.SE3.Identity(), pin.FrameType.BODY))
        frame_of[s.name] = fid
        if s.contact:
            model.addFrame(pin.Frame(f"{s.name}_sole", jid, fid, pin.SE3(np.eye(3), np.array([0, 0, s.sole_z_m])),
                                     pin.FrameType.OP_FRAME))
        if s.end_site_m is not None:
            model.addFrame(pin.Frame(f"{s.name}_end", jid, fid, pin.SE3(np.eye(3), s.end_site_m),
                                     pin.FrameType.OP_FRAME))
        out.append(replace(s, joint_id=jid, idx_q=model.joints[jid].idx_q, idx_v=model.joints[jid].idx_v))
    for s in out:
        if not s.is_root:
            model.lowerPositionLimit[s.idx_q:s.idx_q + s.nq] = s.lower_rad
            model.upperPositionLimit[s.idx_q:s.idx_q + s.nq] = s.upper_rad
    return model, out

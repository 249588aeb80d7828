"""What the recovery layer needs of a rig: the LIPM height, the soles, the legs as capsules.

:meth:`StepBody.from_rig` reads the rig once (Pinocchio for the standing CoM); everything
after it is numpy on the few numbers kept here. The figures derived from the rig, each with
its reason:

* ``com_height_m``: the CoM height of the rig's ``standing`` pose (its T-pose when it has
  none): the linear inverted pendulum's constant height, ``omega = sqrt(g / z)``.
* ``reach_m``: how far a landing sole centre may lie from the swinging foot's natural
  place beside the stance foot, ``2 (thigh + shank) sin(hip extension limit)``. At the end
  of a longest step both knees are straight, the trailing thigh at the end of its extension
  range (the rig's hip range, 30 deg for the AAOS adult, with the pelvis upright), the
  leading leg at the same angle on the other side of the vertical (the symmetric stance
  lowers the hips the least for a given span: ``(thigh + shank) (1 - cos 30 deg)``, 11 cm
  on the 1.70 m rig). Each leg leans from under its own hip, so the disk is centred a hip
  width aside of the stance foot. The same 30 deg bounds the hip's adduction (a crossover)
  in the rig; abduction (a side step) reaches 45 deg, so one angle serves every direction.
  0.835 m on the default rig (0.49 body heights).
* ``stance_width_m``: the natural distance between the feet's centres, the distance
  between the hip joint centres (the legs vertical under the hips; 0.17 m on the default
  rig, the 17 cm between heel centres of preferred stance, McIlroy & Maki 1997, Clin
  Biomech 12:66).
* The legs' capsules: each leg is a thigh (hip -> knee), a shank (knee -> ankle) and a
  foot (heel -> toe, at the height of its own radius), with the radii of the rig's
  capsule shapes (the foot's: half the sole's width).

Units: metres, radians; world frame x forward, y left, z up, the floor at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..conventions import GRAVITY_MPS2
from ..errors import RigError
from .geometry import centroid, convex_hull, inscribed_radius, rot2


@dataclass(frozen=True)
class FootShape:
    """One foot: its sole outline in the sole frame (origin on the floor under the ankle,
    x along the foot) and the points a capsule of the foot runs between [m]."""

    name: str
    side: float
    """+1 for a foot on the body's left (y > 0 at rest), -1 on its right."""
    sole_local_m: np.ndarray
    centre_local_m: np.ndarray
    """The sole's area centroid in the sole frame (x, y) [m]: a foot's placement point."""
    heel_local_m: np.ndarray
    toe_local_m: np.ndarray
    radius_m: float
    """Half the sole's width: the foot capsule's radius and the height of its axis [m]."""
    hip_local_m: np.ndarray
    """The hip joint centre in the pelvis frame (from the mid-hip point) [m]."""

    def sole_world(self, origin_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
        """The sole outline on the floor for a sole origin and heading [m], (n, 2)."""
        return np.asarray(origin_xy, dtype=float) + self.sole_local_m @ rot2(yaw_rad).T

    def centre_world(self, origin_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
        return np.asarray(origin_xy, dtype=float) + rot2(yaw_rad) @ self.centre_local_m

    def origin_for_centre(self, centre_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
        """The sole origin that puts the sole's centre at ``centre_xy`` [m]."""
        return np.asarray(centre_xy, dtype=float) - rot2(yaw_rad) @ self.centre_local_m


@dataclass(frozen=True)
class StepBody:
    """The rig as the recovery layer sees it (see the module docstring for each figure)."""

    rig_name: str
    mass_kg: float
    com_height_m: float
    gravity_mps2: float
    feet: tuple[FootShape, FootShape]
    """Left first."""
    thigh_m: float
    shank_m: float
    ankle_height_m: float
    thigh_radius_m: float
    shank_radius_m: float
    hip_extension_rad: float
    hip_below_com_m: float
    """How far the hip joint centres sit below the CoM at standing [m] (the pelvis rides
    at the LIPM height less this)."""
    standing_com_xy_m: np.ndarray
    """The standing CoM's floor point with the sole origins at ``standing_feet_xy_m`` [m]."""
    standing_feet_xy_m: tuple[np.ndarray, np.ndarray]

    @property
    def omega_per_s(self) -> float:
        """The LIPM's natural frequency sqrt(g / z) [1/s]."""
        return math.sqrt(self.gravity_mps2 / self.com_height_m)

    @property
    def leg_m(self) -> float:
        """Hip-to-ankle length of a straight leg [m]."""
        return self.thigh_m + self.shank_m

    @property
    def reach_m(self) -> float:
        """Radius of a step's landing disk about the swinging foot's natural place [m]."""
        return 2.0 * self.leg_m * math.sin(self.hip_extension_rad)

    @property
    def stance_width_m(self) -> float:
        """Natural distance between the feet's centres across the body [m]: the hip width."""
        return float(np.linalg.norm(self.feet[0].hip_local_m - self.feet[1].hip_local_m))

    @property
    def foot_radius_m(self) -> float:
        """Radius of the largest disk about a sole's centre inside the sole [m] (the CoP
        region Koolen et al. 2012 give a foot)."""
        return min(inscribed_radius(f.sole_local_m, f.centre_local_m) for f in self.feet)

    def foot(self, name: str) -> FootShape:
        for f in self.feet:
            if f.name == name:
                return f
        raise RigError(f"no foot {name!r}; feet: {', '.join(f.name for f in self.feet)}")

    def other(self, name: str) -> FootShape:
        return self.feet[1] if self.feet[0].name == name else self.feet[0]

    @classmethod
    def from_rig(cls, rig, pose: str | None = None) -> StepBody:
        """Read a two-legged rig (each foot's parent the shank, its parent the thigh on the root)."""
        import pinocchio as pin

        feet = rig.feet
        if len(feet) != 2:
            raise RigError(f"rig {rig.name!r}: the recovery layer needs two feet, found {len(feet)}")
        name = pose or ("standing" if "standing" in rig.poses else None)
        q = rig.pose_q(name) if name else rig.tpose_q
        data = rig.model.createData()
        com = pin.centerOfMass(rig.model, data, q)
        places = rig.world_placements(q)
        shapes, hips, thighs, shanks, exts, ankles = [], [], [], [], [], []
        for ft in feet:
            shank = rig.segment(ft.parent)
            thigh = rig.segment(shank.parent)
            if not rig.segment(thigh.parent).is_root:
                raise RigError(f"{ft.name}: the recovery layer needs the thigh {thigh.name} on the root")
            sole = convex_hull(np.asarray(ft.sole_m, dtype=float))
            c = centroid(sole)
            ymid = 0.5 * (sole[:, 1].min() + sole[:, 1].max())
            r = 0.5 * float(sole[:, 1].max() - sole[:, 1].min())
            side = 1.0 if thigh.offset_m[1] > 0 else -1.0
            shapes.append(FootShape(name=ft.name, side=side, sole_local_m=sole, centre_local_m=c,
                                    heel_local_m=np.array([sole[:, 0].min() + r, ymid]),
                                    toe_local_m=np.array([sole[:, 0].max() - r, ymid]), radius_m=r,
                                    hip_local_m=np.asarray(thigh.offset_m, dtype=float)))
            hips.append(places[thigh.name].translation)
            thighs.append((float(-shank.offset_m[2]), _capsule_radius(thigh)))
            shanks.append((float(-ft.offset_m[2]), _capsule_radius(shank)))
            ax = thigh.axes[0] if thigh.axes else ""
            if ax == "y":
                exts.append(float(thigh.upper_rad[0]))
            elif ax == "-y":
                exts.append(float(-thigh.lower_rad[0]))
            else:
                raise RigError(f"{thigh.name}: the recovery layer needs the hip's first axis along y, got {ax!r}")
            ankles.append(float(-ft.sole_z_m))
        if shapes[0].side < 0:
            shapes.reverse()
            feet = feet[::-1]
        feet_xy = tuple(np.asarray(places[f.name].translation[:2], dtype=float) for f in feet)
        return cls(rig_name=rig.name, mass_kg=rig.total_mass(), com_height_m=float(com[2]),
                   gravity_mps2=GRAVITY_MPS2, feet=(shapes[0], shapes[1]),
                   thigh_m=min(t[0] for t in thighs), shank_m=min(s[0] for s in shanks),
                   ankle_height_m=min(ankles), thigh_radius_m=max(t[1] for t in thighs),
                   shank_radius_m=max(s[1] for s in shanks), hip_extension_rad=min(exts),
                   hip_below_com_m=float(com[2] - np.mean([h[2] for h in hips])),
                   standing_com_xy_m=np.asarray(com[:2], dtype=float), standing_feet_xy_m=feet_xy)


def _capsule_radius(seg) -> float:
    radii = [float(s.params["radius"]) for s in seg.shapes if s.kind == "capsule"]
    if not radii:
        raise RigError(f"{seg.name}: the recovery layer models the legs as capsules; this segment has none")
    return max(radii)

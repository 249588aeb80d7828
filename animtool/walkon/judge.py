"""Contact kinematics of a clip judged as ``animtool check`` judges them.

The slide is the audit's (:func:`animtool.audit.sole_slide` over
:func:`animtool.audit.bearing_points`, its limits from
:class:`animtool.audit.AuditLimits`), on the soles' full outlines with the toes bent as
the rig bends them; the contacts are the ones given (the engine's masks), so a foot the
engine holds is judged for every frame it says it is down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ContactFigures:
    """Largest slide of a bearing sole point within one contact [m] (and which foot and
    frames), the deepest sole point below the floor [m] (0 when none is)."""

    slide_max_m: float
    slide_where: tuple[str, int, int] | None
    penetration_m: float


def contact_figures(rig, Q: np.ndarray, contacts: np.ndarray) -> ContactFigures:
    """Slide and penetration of the frames ``Q`` (F, nq) with feet ``contacts`` (F, n_feet)."""
    import pinocchio as pin

    from ..audit import AuditLimits, bearing_points, sole_slide
    from ..balance.frame import sole_points_world

    lim = AuditLimits()
    d = rig.model.createData()
    feet = [f.name for f in rig.feet]
    pts = {f: [] for f in feet}
    for q in Q:
        pin.framesForwardKinematics(rig.model, d, q)
        for f in feet:
            pts[f].append(sole_points_world(rig, f, d.oMf[rig.sole_frame(f)]))
    best, where, pen = 0.0, None, 0.0
    for j, f in enumerate(feet):
        P = np.array(pts[f])
        pen = max(pen, float(-P[:, :, 2].min()))
        s, run = sole_slide(P, bearing_points(P, np.asarray(contacts)[:, j], 0.5 * lim.contact_height_m,
                                              lim.bearing_band_m))
        if s > best:
            best, where = s, (f, int(run[0]), int(run[1]))
    return ContactFigures(best, where, max(pen, 0.0))

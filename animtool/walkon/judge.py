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


@dataclass(frozen=True)
class CapturedFramesVerdict:
    """``animtool check``'s verdict on the walk-on frames of a clip (the blend into the
    captured walk and the walk itself): their contact kinematics only, by the audit's own
    measures and limits, since their dynamics are the captured walk's, not the rig's.

    Attributes:
        first, last: the judged frames (``last`` exclusive).
        slide_max_m, penetration_max_m: the audit's foot slide and sole depth there [m].
        violations: one line per limit exceeded.
    """

    first: int
    last: int
    slide_max_m: float
    penetration_max_m: float
    violations: tuple[str, ...]

    @property
    def clean(self) -> bool:
        return not self.violations

    def as_dict(self) -> dict:
        return {"clean": self.clean, "frames": [self.first, self.last], "foot_slide_max_m": self.slide_max_m,
                "penetration_max_m": self.penetration_max_m, "violations": list(self.violations)}


def judge_captured_frames(rig, Q: np.ndarray, fps: float, first: int) -> CapturedFramesVerdict:
    """Contact kinematics of frames ``first`` to the end of ``Q`` (F, nq): the audit
    (:func:`animtool.audit.audit_clip`, contacts from the soles' heights and speeds as it
    finds them) on that range, of which only the foot slide and the sole depth count
    (:class:`animtool.audit.AuditLimits`: 1 mm, 2 mm)."""
    from ..audit import AuditLimits, audit_clip

    lim = AuditLimits()
    F = len(Q)
    first = max(1, int(first))
    # the audit's slide reaches one frame before its first judged frame: judging from
    # first + 1 spans exactly frames first .. F - 1
    res = audit_clip(rig, np.asarray(Q, dtype=float), fps, None, limits=lim, frame_range=(first + 1, F))
    s = res.summary
    slide, pen = float(s["foot_slide_max_m"]), float(s["penetration_max_m"])
    out = []
    if slide > lim.foot_slide_m:
        out.append(f"walk-on frames: foot slides {slide * 1000:.2f} mm while down "
                   f"(limit {lim.foot_slide_m * 1000:.1f} mm)")
    if pen > lim.penetration_m:
        out.append(f"walk-on frames: sole {pen * 1000:.1f} mm below the floor "
                   f"(limit {lim.penetration_m * 1000:.0f} mm)")
    return CapturedFramesVerdict(first, F - 1, slide, pen, tuple(out))

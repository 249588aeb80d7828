"""Typed records of a reaction: its events, its steps and its summary figures, and the one
place each is turned into the report's JSON (the keys are the report's, see FORMATS).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import Enum


class EventKind(str, Enum):
    """What happened at an event's time (the report's ``events[].kind``)."""

    PUSH_START = "push_start"
    PUSH_END = "push_end"
    PLANTED_INFEASIBLE = "planted_infeasible"
    """Planted balance has no solution (its ``constraint`` names the row that failed)."""
    SINGLE_SUPPORT = "single_support"
    """The start has one foot down: the other one's step is under way."""
    LIFTOFF = "liftoff"
    TOUCHDOWN = "touchdown"
    HANDBACK = "handback"
    """The step is over: planted balance again on the new stance."""
    STEP_NOT_ENOUGH = "step_not_enough"
    """The step just taken cannot stop the body: the trailing foot steps next."""
    STEP_IMPOSSIBLE = "step_impossible"
    """No step is possible yet; planted balance holds and the step is planned again."""
    FAILED_SWING = "failed_swing"
    """An impossible first step shown as far as its swing goes (until ``until_s``)."""
    FALL = "fall"
    """The generator's fall decision: no step can save the body."""
    IMPACT = "impact"
    """A body lands on the floor during the fall (``body``, its contact point's downward
    ``speed_mps`` just before, the ``peak_force_N`` of the floor on it while it stays down)."""
    REST = "rest"
    """The fallen body is still: every segment's CoM slower than 1 cm/s from here on."""


_EVENT_FIELDS = ("frame", "constraint", "foot", "reason", "until_s", "support_area_m2", "stance_roll_deg", "body",
                 "speed_mps", "peak_force_N")


@dataclass
class Event:
    """One event of a reaction; the optional fields are written only when set."""

    kind: EventKind
    time_s: float
    frame: int | None = None
    constraint: str | None = None
    foot: str | None = None
    reason: str | None = None
    until_s: float | None = None
    support_area_m2: float | None = None
    stance_roll_deg: float | None = None
    body: str | None = None
    speed_mps: float | None = None
    peak_force_N: float | None = None
    given: tuple[str, ...] = ()
    """The optional fields this event carries (written even when None, as a fall's reason
    may be)."""

    @classmethod
    def of(cls, kind: EventKind, time_s: float, **kw) -> "Event":
        """An event with exactly the fields ``kw`` (in the order the report lists them)."""
        unknown = set(kw) - set(_EVENT_FIELDS)
        if unknown:
            raise TypeError(f"unknown event fields {sorted(unknown)}")
        return cls(kind, time_s, given=tuple(kw), **kw)

    def as_dict(self) -> dict:
        out = {"kind": self.kind.value, "time_s": self.time_s}
        for name in self.given:
            out[name] = getattr(self, name)
        return out


@dataclass
class StepRecord:
    """One planned step: the plan's figures, and those measured on the body at touchdown.

    ``leg_ratio`` is measured on the clip at touchdown (alpha_c / theta_c); the
    ``planned_*`` figures are the planner's; ``capture_point_in_sole_m`` the capture
    point's distance inside the landed sole (negative: outside)."""

    foot: str
    rule: str
    candidates: list
    pivot_m: list[float]
    planned_landing_m: list[float] | None
    leg_fraction: float
    landing_rule: str
    tolerance_note: str | None
    liftoff_s: float | None = None
    touchdown_s: float | None = None
    landing_position_m: list[float] | None = None
    leg_ratio: float | None = None
    touchdown: dict = field(default_factory=dict)
    """The figures measured at touchdown beyond the two above (capture point in the sole,
    theta_c, alpha_c, the planned leg ratio)."""

    def as_dict(self) -> dict:
        out = {"foot": self.foot, "liftoff_s": self.liftoff_s, "touchdown_s": self.touchdown_s,
               "landing_position_m": self.landing_position_m, "leg_ratio": self.leg_ratio, "rule": self.rule,
               "candidates": self.candidates, "pivot_m": self.pivot_m, "planned_landing_m": self.planned_landing_m,
               "leg_fraction": self.leg_fraction, "landing_rule": self.landing_rule,
               "tolerance_note": self.tolerance_note}
        out.update(self.touchdown)
        return out

    def __getitem__(self, key: str):
        return self.as_dict()[key]

    def get(self, key: str, default=None):
        return self.as_dict().get(key, default)


@dataclass
class Metrics:
    """Summary figures of a clip (the report's ``metrics``).

    ``foot_slide_max_m``: the largest horizontal drift of any sole point while it stays on
    the floor (within 1 mm), over every run of frames it does; ``final_com_speed_mps``
    from the last three frames; ``step_zmp_margin_min_m`` only when a step was taken;
    ``zmp_margin_min_m`` over the frames of planted balance (None: none), the fall's frames
    having no ZMP in a sole support."""

    zmp_margin_min_m: float | None
    com_drop_max_m: float
    com_horizontal_excursion_max_m: float
    foot_slide_max_m: float
    final_com_speed_mps: float
    final_com_offset_m: float
    step_zmp_margin_min_m: float | None = None

    def as_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if out["step_zmp_margin_min_m"] is None:
            del out["step_zmp_margin_min_m"]
        return out

    def __getitem__(self, key: str):
        return self.as_dict()[key]

    def get(self, key: str, default=None):
        return self.as_dict().get(key, default)


"""Where a reaction starts: :class:`Start`, made from a pose (standing) or from a walk's
takeover (:func:`animtool.walking.walk_start`).

A start says everything the generator needs beyond the rig and the preset: the state at
the takeover, which feet are down, the pose the upper body returns to after a step, the
resolved push, the foot a moving body steps with first, and how long the foot in the air
has left to swing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import InputError
from .push import PushSpec


class StartError(InputError):
    """The reaction cannot start from this state (no foot on the floor, a step setting that
    names no foot of the rig)."""


@dataclass(frozen=True)
class Start:
    """The state a reaction starts from, and what it keeps of the motion before it.

    Attributes:
        t_s: the start's time [s] (the clip's frame 0; the push's times are absolute).
        q, v: configuration and velocity at ``t_s``.
        push: the resolved push.
        q_rest: the pose whose upper body the posture returns to after a step.
        feet_down: the feet on the floor (None: every foot of the rig;
            one foot: single support, the other foot's step is continued at once).
        prefer_foot: the foot planned first for the first step (a walker's trailing
            foot, about to swing); None: the planner's rules.
        first_swing_s: the time left [s] to the airborne foot's heel strike in the source
            motion (a takeover late in a swing); :func:`first_swing_time` bounds it.
        in_motion: the body is already moving (a walk): no reaction time before the first
            step (``step.reaction_time_s`` is for a body standing still), and a strategy's
            ``first_foot`` picks between the trailing and the leading foot.
        pose_name: what the report calls the start (``standing``, ``walk:FILE@T``).
        fps, duration_s: the clip's rate [Hz] and the reaction's length [s] when the start
            fixes them (a walk's frame rate; the clip after the takeover); None: the preset's.
        lead_in: the motion before the start, if any (:class:`animtool.walking.WalkLeadIn`):
            its ``finish(rig, result)`` puts its frames before the reaction's.
    """

    t_s: float
    q: np.ndarray
    v: np.ndarray
    push: PushSpec
    q_rest: np.ndarray
    feet_down: tuple[str, ...] | None = None
    prefer_foot: str | None = None
    first_swing_s: float | None = None
    in_motion: bool = False
    pose_name: str = "standing"
    fps: float | None = None
    duration_s: float | None = None
    lead_in: object | None = None

    def step_for(self, step, base):
        """The step settings a reaction from this start runs with for strategy ``step``
        (``base``: the preset's own step section), or None when that strategy does not
        apply to this start: a ``first_foot`` strategy needs a moving body in double support
        (the trailing or the leading foot), and picks that foot."""
        sp = replace(step, reaction_time_s=0.0) if self.in_motion else step
        if step.first_foot != "rules":
            if self.in_motion and self.prefer_foot is not None and step.foot == "auto":
                down = list(self.feet_down or ())
                first = self.prefer_foot if step.first_foot == "trailing" else \
                    next(f for f in down if f != self.prefer_foot)
                sp = replace(sp, foot=foot_side(first))
            elif step is not base:
                return None
        return sp

    def prefer_for(self, step) -> str | None:
        """The foot planned first with ``step``: the start's preferred foot while the step
        settings leave the foot to the planner (``foot: auto``)."""
        return self.prefer_foot if step.foot == "auto" else None


def first_swing_time(start: Start, step) -> float | None:
    """The first step's swing time [s] for a takeover late in a swing
    (``StepParams.late_swing_s``, ``min_swing_s``): the time to the foot in the air's own
    heel strike in the source motion, at least ``min_swing_s`` and at most ``t_step_s``
    (a late swing is never longer than a full one); None (``t_step_s``) in double support,
    when the heel strike is further off or the source has none left."""
    left = start.first_swing_s
    if left is None or step.late_swing_s <= 0.0 or left >= step.late_swing_s:
        return None
    return min(max(left, step.min_swing_s), step.t_step_s)


def foot_side(foot: str) -> str:
    """``left`` or ``right`` for a foot segment's name (the step parameters' ``foot``)."""
    return "left" if foot.lower().startswith("left") else "right"


def standing_start(rig, preset, q: np.ndarray, pose_name: str = "standing") -> Start:
    """A start from a pose at rest: zero velocity, both feet down, the preset's push
    resolved on that pose, the pose itself as the rest pose."""
    from .presets import resolve_push

    q = np.asarray(q, dtype=float)
    return Start(t_s=0.0, q=q, v=np.zeros(rig.model.nv), push=resolve_push(preset, rig, q), q_rest=q,
                 pose_name=pose_name)

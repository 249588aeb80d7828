"""Gait events of a retargeted walk, and the moment a walk push happens by default.

A push timed by a fixed clock time lands at a different moment of the gait in every
clip, and on a walk that starts from rest it can land before the walk has begun. A push
timed by a gait event lands at the same moment of the gait cycle in every clip. The
default is the mid-stance (the middle of the single support: the body passes over the
stance foot, the other foot swings) of the first stance once the walk has reached its
speed.

"Reached its speed": a stance whose mean pelvis speed (horizontal distance the root
travels between its heel strike and toe-off, over that time) is at least
:data:`SPEED_REACHED_FRACTION` of the walk's steady speed, the median of the stances'
speeds (robust to the slower first steps of gait initiation and to a walk that slows
down at its end).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

SPEED_REACHED_FRACTION = 0.9
"""A stance at this fraction of the walk's steady speed or more counts as at speed. Gait
initiation reaches the steady speed within the first one or two steps (Brenière & Do
1986; Jian et al. 1993); 90 % is the usual criterion for the end of the initiation in
those measurements, and leaves the stride-to-stride variation of steady walking (a few
per cent) above it."""


@dataclass(frozen=True)
class StanceSpeed:
    """A complete stance's timing and its mean pelvis speed [m/s]."""

    foot: str
    heel_strike_s: float
    toe_off_s: float
    mid_stance_s: float
    speed_mps: float


@dataclass(frozen=True)
class PushMoment:
    """When a walk push starts and why.

    Attributes:
        time_s: the push start [s] in the clip's time (frame 0 of the walk at 0).
        event: ``mid_stance`` (a gait event), ``given`` (``--at``) or ``preset`` (the
            preset's ``push.start_s``: no stance at the walk's speed was found).
        foot: the stance foot at the event (None unless ``event`` is a gait event).
        stance_speed_mps: that stance's mean pelvis speed [m/s] (None otherwise).
        steady_speed_mps: the walk's steady speed [m/s] (None without complete stances).
        how: one line saying which moment it is.
    """

    time_s: float
    event: str
    foot: str | None = None
    stance_speed_mps: float | None = None
    steady_speed_mps: float | None = None
    how: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def stance_speeds(walk) -> list[StanceSpeed]:
    """Each complete stance of ``walk`` (:class:`animtool.retarget.RetargetResult`) with its
    mean pelvis speed: the horizontal distance the root travels from heel strike to
    toe-off over that time [m/s], in time order."""
    out = []
    xy = np.asarray(walk.q)[:, :2]
    for s in sorted((s for s in walk.stances if s.complete), key=lambda s: s.heel_strike_s):
        i0, i1 = walk.frame_at(s.heel_strike_s), walk.frame_at(s.toe_off_s)
        dt = (i1 - i0) / walk.fps
        if dt <= 0:
            continue
        v = float(np.linalg.norm(xy[i1] - xy[i0]) / dt)
        out.append(StanceSpeed(foot=s.foot, heel_strike_s=float(s.heel_strike_s), toe_off_s=float(s.toe_off_s),
                               mid_stance_s=float(s.mid_stance_s), speed_mps=v))
    return out


def first_mid_stance_at_speed(walk, latest_s: float | None = None) -> PushMoment | None:
    """The mid-stance of the first complete stance at the walk's speed (see the module
    docstring), no later than ``latest_s`` [s]; None when there is none."""
    speeds = stance_speeds(walk)
    if not speeds:
        return None
    steady = float(np.median([s.speed_mps for s in speeds]))
    if not math.isfinite(steady) or steady <= 0.0:
        return None
    for s in speeds:
        if s.speed_mps >= SPEED_REACHED_FRACTION * steady and (latest_s is None or s.mid_stance_s <= latest_s):
            return PushMoment(time_s=s.mid_stance_s, event="mid_stance", foot=s.foot, stance_speed_mps=s.speed_mps,
                              steady_speed_mps=steady,
                              how=f"mid-stance of {s.foot}, the first stance at the walk's speed "
                                  f"({s.speed_mps:.2f} of {steady:.2f} m/s)")
    return None


def choose_push_time(walk, at_s: float | None, preset_start_s: float) -> PushMoment:
    """The push start for a walk: ``at_s`` when given (``--at``), else
    :func:`first_mid_stance_at_speed` (inside the walk, two frames before its end as the
    generator needs), else the preset's ``push.start_s``."""
    if at_s is not None:
        return PushMoment(time_s=float(at_s), event="given", how="given by --at")
    latest = (walk.frames - 1) / walk.fps - 3.0 / walk.fps
    m = first_mid_stance_at_speed(walk, latest_s=latest)
    if m is not None:
        return m
    return PushMoment(time_s=float(preset_start_s), event="preset",
                      how="the preset's push.start_s (no complete stance at the walk's speed)")

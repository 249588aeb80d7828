"""The falling phase of the machine (:mod:`animtool.phases`): the body on MuJoCo from the
generator's fall decision to the clip's end.

:class:`Falling` has the phases' one method, ``advance(state) -> Advance``. Its first call
simulates the whole fall (:func:`~animtool.falling.fall.simulate_fall`) from the state it is
given (``q``, ``v`` carried over from the phase that fell) to the clip's last frame, at the
clip's own frame times (``start.t_s + j * substeps * dt``); every call then hands the
machine the next frame, with the impacts and the rest that happened since the previous one
as events. ``v`` of the frames it hands over is the frame-to-frame difference
(``pinocchio.difference`` over the frame interval), the last frame's MuJoCo's own.
The ZMP is undefined once a body other than a foot bears load (no support polygon of the
soles): the frames' ZMP is NaN in the clip (the USD analysis shows it invisible there), never
in the report.
"""

from __future__ import annotations

import math

import numpy as np

from ..phases import Advance
from ..records import Event, EventKind
from ..state import State
from .fall import FallParams, FallSegment, simulate_fall

TIME_TOL_S = 1e-9


class Falling:
    """The fall on MuJoCo's contact engine, one clip frame per ``advance`` (module docstring).

    ``run``: the :class:`~animtool.generate.Reaction` (its clock, push, rig and clip
    settings); ``direction``: the CoM's horizontal direction of motion at the fall (unit,
    world; zero: :func:`simulate_fall` chooses, from the push)."""

    name = "falling"

    def __init__(self, run, s: State, direction: np.ndarray | None, params: FallParams | None = None):
        self.run = run
        self.direction = direction
        self.params = params
        self.segment: FallSegment | None = None
        self.k_frames: np.ndarray | None = None  # the simulation step of each frame
        self.j = 0
        self.t_last = s.t
        self.v = None

    def _direction_xy(self):
        d = self.direction
        if d is None or not float(np.linalg.norm(np.asarray(d)[:2])) > 0:
            return None
        return np.asarray(d, dtype=float)[:2]

    def _simulate(self, s: State) -> None:
        import time

        r = self.run
        t0 = time.perf_counter()
        j0 = r.k // r.substeps + 1
        self.k_frames = np.arange(j0, r.n_frames) * r.substeps
        times = r.start.t_s + self.k_frames * r.dt
        self.segment = simulate_fall(r.rig, s.t, s.q, s.v, push=r.push, until_s=float(times[-1]),
                                     fps=r.clip_cfg.fps, direction_xy=self._direction_xy(), params=self.params,
                                     times_s=times)
        r.fall_segment = self.segment
        r.fall_wall_s = time.perf_counter() - t0
        self.t_last = s.t
        self.q_last = s.q

    def _events(self, t0: float, t1: float) -> list[Event]:
        """The impacts and the rest in ``(t0, t1]``."""
        seg = self.segment
        out = [Event.of(EventKind.IMPACT, i.time_s, body=i.body, speed_mps=round(i.speed_mps, 4),
                        peak_force_N=round(i.peak_force_N, 2))
               for i in seg.impacts if t0 < i.time_s <= t1 + TIME_TOL_S]
        if seg.rest_time_s is not None and seg.fall_time_s is not None and t0 < seg.rest_time_s <= t1 + TIME_TOL_S:
            out.append(Event.of(EventKind.REST, seg.rest_time_s))
        return out

    def advance(self, s: State) -> Advance:
        import pinocchio as pin

        if self.segment is None:
            self._simulate(s)
        r, seg, j = self.run, self.segment, self.j
        q = seg.q[j]
        t1 = float(seg.times_s[j])
        if j == seg.frames - 1:
            v = np.asarray(seg.v_end, dtype=float)
        else:
            v = pin.difference(r.model, self.q_last, q) / (t1 - self.t_last)
        events = self._events(self.t_last if j else -math.inf, t1)  # (a foot down at the fall's start: its landing)
        ticks = int(self.k_frames[j]) - r.k
        self.j += 1
        self.t_last, self.q_last = t1, q
        r.last_zmp = np.full(3, math.nan)
        return Advance(State(t1, q.copy(), v), ticks, events)


def falling_phase(params: FallParams | None = None):
    """The ``falling`` slot's factory, ``(reaction, state, direction) -> Falling``."""

    def make(run, s: State, direction):
        return Falling(run, s, direction, params)

    return make

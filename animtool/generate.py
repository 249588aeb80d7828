"""The one orchestrator: rig + start pose + push spec -> Clip and report.

Per simulation step, one of the modes moves the body (``q`` and ``v`` continuous across
the switches, integrated with ``pinocchio.integrate``):

* mode 1, planted (:mod:`animtool.balance`): the balance QP; when it has no solution the
  switch time, frame and constraint are recorded and
* mode 2, a step (:mod:`animtool.stepping`) is planned from that state and run: the
  swing (``stepping``), the landing on the spring leg (``landing``), then
* mode 1 again on the new stance (``planted``) to the end of the clip.

Outcomes: ``planted`` (mode 1 held), ``stepped`` (one step saved the fall), ``fell``
(one step cannot stop the body: the clip ends at the frame where it fails, with the
reason), ``needs_step`` (stepping switched off: the clip ends at the switch),
``stepping`` (the clip ended before the step was over).
"""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .balance.frame import FrameComputer, polygon_edges, signed_distance_inside, sole_points_world
from .balance.pieces import Context
from .balance.qp import BalanceQP, capture_point
from .clip import Clip, frame_count
from .presets import Preset, resolve_push

OUTCOMES = ("planted", "stepped", "fell", "needs_step", "stepping")
"""``stepping``: the clip ended before the step was over (make it longer)."""


@dataclass
class GenerateResult:
    """A generated clip with its outcome and metrics (the JSON report's content)."""

    clip: Clip
    outcome: str
    switch_time_s: float | None
    switch_frame: int | None
    switch_reason: str | None
    metrics: dict
    solver: dict
    events: list[dict] = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    steps: list[dict] = field(default_factory=list)
    """One entry per step: foot, liftoff_s, touchdown_s, landing_position_m, leg_ratio
    (measured on the clip at touchdown), and the plan's figures."""
    fall_time_s: float | None = None
    fall_reason: str | None = None
    walk: dict | None = None
    """A push during a walk (:mod:`animtool.walking`): the takeover and the step lengths."""
    strategy: dict | None = None
    """With the preset's ``strategies``: the one used and each one tried, in order, with its
    outcome (:func:`run_strategies`)."""

    @property
    def footsteps(self) -> int:
        """Steps that touched down."""
        return sum(1 for s in self.steps if s.get("touchdown_s") is not None)

    def report(self) -> dict:
        push = self.clip.push
        out = {
            "outcome": self.outcome,
            "switch_time_s": self.switch_time_s,
            "switch_frame": self.switch_frame,
            "switch_reason": self.switch_reason,
            "steps": self.steps,
            "footsteps": self.footsteps,
            "fall_time_s": self.fall_time_s,
            "fall_reason": self.fall_reason,
            "impulse_Ns": round(push.impulse_between_Ns(0.0, self.clip.duration_s), 6) if push is not None else 0.0,
            "fps": self.clip.fps,
            "frames": self.clip.frames,
            "duration_s": self.clip.duration_s,
            "metrics": self.metrics,
            "solver": self.solver,
            "events": self.events,
            "settings": self.settings,
            "settings_hash": settings_hash(self.settings),
        }
        if self.walk is not None:
            out["walk"] = self.walk
        if self.strategy is not None:
            out["strategy"] = self.strategy
        return out


def settings_hash(settings: dict) -> str:
    """A stable hash of the resolved settings (batch reruns skip identical jobs)."""
    blob = json.dumps(settings, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


class PlantedPhase:
    """Mode 1 on a set of planted feet: the balance QP built once, solved per step.

    ``support``: an optional function ``q -> (n, 2)`` polygon replacing the one the
    frame computer takes from the planted soles (a rolled foot supports only along its
    edge)."""

    def __init__(self, rig, fc: FrameComputer, params, solver: str, feet, ctx: Context, support=None):
        self.fc = fc
        self.feet = feet
        self.ctx = ctx
        self.support = support
        self.qp = BalanceQP(rig, params, solver=solver, n_feet=len(feet))
        self.model = rig.model

    def step(self, t: float, q: np.ndarray, v: np.ndarray, push, dt: float):
        import pinocchio as pin

        F = push.mean_force_over(t, t + dt)  # the exact impulse even where the push starts inside the step
        self.ctx.dt_s = dt
        fq = self.fc.compute(t, q, v, self.feet, push, F)
        if self.support is not None:
            hull = self.support(q)
            fq = replace(fq, edges=polygon_edges(hull), support_xy=hull)
        res = self.qp.solve(fq, self.ctx)
        if not res.success:
            self.qp.reset()
            return res, q, v
        a = res.qdd
        self.ctx.qdd_prev = a.copy()
        q = pin.integrate(self.model, q, (v + 0.5 * a * dt) * dt)
        v = v + a * dt
        return res, q, v


SETTLED_MPS = 0.02
"""A reaction has settled when it does not fall and its CoM ends slower than this [m/s]
(the walking table's "still"; :func:`run_strategies`)."""


def settled(res: GenerateResult) -> bool:
    """Did the reaction end with the body at rest (no fall, CoM slower than :data:`SETTLED_MPS`)?"""
    return res.outcome in ("planted", "stepped") and res.metrics.get("final_com_speed_mps", math.inf) < SETTLED_MPS


def run_strategies(preset: Preset, run_one: Callable[[object], "GenerateResult | None"]) -> GenerateResult:
    """Generate with ``preset.step``; when that reaction falls, ends moving or ends in the
    middle of a step, again with each of ``preset.strategies`` in turn
    (``run_one(step_params)`` runs one reaction from the same start; None: that strategy
    does not apply to it), stopping at the first that settles (:func:`settled`). Returns
    that one, else the best tried (the slowest final CoM of those that do not fall; if all
    fall, the step section's), its ``strategy`` saying which was used and what each
    gave. A reaction that settles only with the last
    step the planner allows (``step.max_steps``, more than one) tries them too, and the
    first that settles in fewer steps is kept instead (none: the step section's).

    EXTENSION: the paper's planner commits to one rule-chosen step. A person pushed mid-walk
    has a repertoire (step sooner or later, land at the capture point or farther, which
    foot) and the choice between them is where the rules are least reliable: in the
    walking table single pushes fell or recovered on millimetre changes of the start.
    Each strategy is the same physics with other step settings; none is judged by
    ``animtool check``, only by the generator's own outcome."""
    res = run_one(preset.step)
    if not preset.strategies:
        return res

    def entry(label: str, r: GenerateResult) -> dict:
        return {"strategy": label, "outcome": r.outcome, "steps": r.footsteps,
                "final_com_speed_mps": round(float(r.metrics.get("final_com_speed_mps", math.nan)), 4),
                "fall_reason": r.fall_reason}

    def rank(r: GenerateResult) -> tuple:
        if r.outcome == "fell":
            return (1, 0.0)  # every fall ties: the step section's is kept
        return (0, float(r.metrics.get("final_com_speed_mps", math.inf)))

    tried = [entry("step", res)]
    best, used = res, "step"
    # (no step taken, or stepping off: not a strategy's matter; a clip that ends mid-step
    # has not settled: a body that stood after its step and drifted off its support)
    unsettled = res.outcome in ("fell", "stepped", "stepping") and not settled(res)
    # stopped only by the last step the planner allows: a strategy that stops the body in
    # fewer steps is kept instead (people regain balance within two steps, Hof 2010)
    last_step = settled(res) and res.footsteps >= preset.step.max_steps > 1
    if unsettled or last_step:
        for label, sp in preset.strategies:
            r = run_one(sp)
            if r is None:  # not applicable to this start (StepParams.first_foot)
                continue
            tried.append(entry(label, r))
            better = (settled(r) and r.footsteps < best.footsteps) if last_step else rank(r) < rank(best)
            if better:
                best, used = r, label
            if settled(r) and (better or unsettled):
                break
    best.strategy = {"used": used, "tried": tried}
    return best


def generate(rig, preset: Preset, q_start: np.ndarray, **kw) -> GenerateResult:
    """Run the generator from ``q_start`` (:func:`generate_once`, the same arguments) with
    the preset's step settings and, if that reaction falls, ends moving or stops only with
    the planner's last step, its ``strategies`` (:func:`run_strategies`)."""

    def run_one(sp):
        if sp.first_foot != "rules" and sp is not preset.step:
            return None  # a walker's first foot: not a standing start's choice
        return generate_once(rig, replace(preset, step=sp), q_start, **kw)

    return run_strategies(preset, run_one)


def generate_once(rig, preset: Preset, q_start: np.ndarray, *, solver: str | None = None,
                  duration_s: float | None = None, fps: float | None = None,
                  progress: Callable[[float], None] | None = None, pose_name: str = "standing",
                  stepping: bool | None = None, v_start: np.ndarray | None = None, t0_s: float = 0.0,
                  feet_down: list[str] | None = None, q_rest: np.ndarray | None = None,
                  push=None, prefer_foot: str | None = None, first_swing_s: float | None = None) -> GenerateResult:
    """Run the generator from ``q_start`` (a standing start: zero velocity, both feet down).

    ``stepping``: override the preset's ``step.enabled`` (False: the clip ends where
    planted balance fails, outcome ``needs_step``; the threshold search uses this).

    Taking over a motion (a walk, :mod:`animtool.walking`): ``v_start`` the velocity at
    ``q_start``, ``t0_s`` its time (the clip's frame 0; the push's times are absolute),
    ``feet_down`` the feet on the floor (one: single support, the other foot's step is
    continued by mode 2 at once), ``q_rest`` the pose whose upper body the posture
    returns to after a step (default ``q_start``), ``push`` a resolved push spec
    (default: the preset's at ``q_start``), ``prefer_foot`` the foot planned first for the
    first step (a walker's trailing foot; :func:`~animtool.stepping.planner.plan_step`'s
    ``prefer``), ``first_swing_s`` the swing time of a single-support takeover's step
    (default ``step.t_step_s``; :func:`animtool.walking.late_swing_time`)."""
    import pinocchio as pin

    from .stepping.planner import heel_down, plan_step
    from .stepping.runner import StepRunner

    clip_cfg = preset.clip
    if duration_s is not None or fps is not None:
        clip_cfg = replace(clip_cfg, **({"duration_s": duration_s} if duration_s is not None else {}),
                           **({"fps": fps} if fps is not None else {}))
    solver = solver or preset.solver
    params = preset.balance
    step_params = preset.step
    do_step = step_params.enabled if stepping is None else bool(stepping)
    push = resolve_push(preset, rig, q_start) if push is None else push
    q_rest = q_start if q_rest is None else np.asarray(q_rest, dtype=float)
    n_frames = frame_count(clip_cfg.duration_s, clip_cfg.fps)
    sub = clip_cfg.substeps
    dt = clip_cfg.dt_s
    pe = clip_cfg.planted_every  # mode 1 advances this many simulation steps at a time
    model = rig.model
    mass = rig.total_mass()

    fc = FrameComputer(rig)
    feet = fc.foot_refs(q_start, list(feet_down) if feet_down is not None else None)
    if not feet:
        raise ValueError("no foot on the floor at the start")
    # a foot taken over on its heel (a walk just after heel strike) comes down flat
    feet = [heel_down(rig, f, t0_s) for f in feet]
    airborne = None  # single support: the foot in the air steps at once (mode 2)
    if len(feet) < len(rig.feet):
        airborne = next(f.name for f in rig.feet if f.name not in {r.name for r in feet})
    data = model.createData()
    com0 = pin.centerOfMass(model, data, q_start)
    ctx = Context(q_ref=q_start.copy(), com_ref_m=com0.copy(), dt_s=dt, params=params)
    planted = PlantedPhase(rig, fc, params, solver, feet, ctx)

    q = q_start.copy()
    v = np.zeros(model.nv) if v_start is None else np.asarray(v_start, dtype=float).copy()
    Q = [q.copy()]
    modes = ["planted"]
    com_path = [com0.copy()]
    zmp_path = [np.array([com0[0], com0[1], 0.0])]
    margins, solve_times, step_margins = [], [], []
    events = [{"kind": "push_start", "time_s": push.start_s}, {"kind": "push_end", "time_s": push.end_s}]
    outcome, switch_t, switch_f, reason = "planted", None, None, None
    fall_t, fall_reason = None, None
    steps: list[dict] = []
    mode = "planted"
    plan = runner = None
    last_zmp = zmp_path[0]
    retry = None  # {"from_s", "at_s"}: the first step was impossible; mode 1 holds, the step is retried
    failed: list = []  # [until when [s], why]: an impossible step shown as far as it goes (show_failed)

    def fall_now(t_s: float, why: str) -> None:
        nonlocal outcome, fall_t, fall_reason
        outcome, fall_t, fall_reason = "fell", t_s, why
        events.append({"kind": "fall", "time_s": t_s, "reason": why})

    def shown_to(t_s: float) -> str:
        """The fall's reason at ``t_s`` for an impossible step shown as far as it went."""
        return f"{failed[1]} (the swing under way shown to {t_s:.3f} s)"

    def begin_step(t_s: float, q_s: np.ndarray, v_s: np.ndarray, sp, prefer: str | None = None,
                   held: dict | None = None, show_failed: bool = False, wait: bool = False) -> bool:
        """Plan and start a step at ``t_s`` (mode 2); False (the fall recorded) if none is possible.
        ``show_failed``: an impossible step whose rollout kept the ZMP in the stance foot for
        a while runs that far, and the fall comes there (``StepParams.show_failed_swing``).
        ``wait``: an impossible step is recorded as ``step_impossible`` instead of a fall
        (the caller goes on in mode 1 and plans it again, ``StepParams.retry_step_s``)."""
        nonlocal plan, runner, mode
        plan = plan_step(rig, sp, t_s=t_s, q=q_s, v=v_s, zmp_m=last_zmp, push=push, mass_kg=mass, dt_s=dt,
                         q_ref=q_rest, balance=params, solver=solver,
                         landing_rule=sp.first_step_landing if not steps else sp.next_step_landing, prefer=prefer,
                         held=held)
        steps.append({"foot": plan.swing, "liftoff_s": None, "touchdown_s": None, "landing_position_m": None,
                      "leg_ratio": None, "rule": plan.rule, "candidates": plan.tried,
                      "pivot_m": [round(float(x), 4) for x in plan.pivot_m],
                      "planned_landing_m": None if plan.landing_m is None else
                      [round(float(x), 4) for x in plan.landing_m],
                      "leg_fraction": round(plan.leg_fraction, 3), "landing_rule": plan.landing_rule,
                      "tolerance_note": plan.tolerance_note})
        if plan.swing_path is None:  # the step itself is impossible: the body falls now
            why = plan.reason if len(steps) == 1 else \
                f"{_steps_word(len(steps) - 1)} did not stop the body, and the next is impossible: {plan.reason}"
            if wait:
                steps.pop()
                events.append({"kind": "step_impossible", "time_s": t_s, "reason": why})
                return False
            if show_failed and plan.failed_swing is not None:
                # the first step, impossible: its swing runs as far as the stance foot can
                # hold the body (StepParams.show_failed_swing)
                lost_s, shown = plan.failed_swing_lost_s, plan.failed_swing
                runner = StepRunner(rig, shown, step_params, params, q_ref=q_rest, com_ref_m=com0,
                                    push=push, dt_s=dt, solver=solver, frame_computer=fc)
                runner.ctx.qdd_prev = planted.ctx.qdd_prev
                plan, mode = shown, "stepping"
                # (to the loss, or up to its touchdown: the step is impossible, it does not land)
                failed[:] = [min(float(lost_s), shown.t_touchdown_s - dt), why]
                events.append({"kind": "failed_swing", "time_s": t_s, "foot": shown.swing,
                               "until_s": round(float(lost_s), 6)})
                return True
            fall_now(t_s, why)
            return False
        runner = StepRunner(rig, plan, step_params, params, q_ref=q_rest, com_ref_m=com0, push=push, dt_s=dt,
                            solver=solver, frame_computer=fc)
        runner.ctx.qdd_prev = planted.ctx.qdd_prev  # the step's end-of-step rows linearise about it
        mode = "stepping"
        steps[-1]["liftoff_s"] = round(t_s, 6)
        events.append({"kind": "liftoff", "time_s": t_s, "foot": plan.swing})
        return True

    def next_step(t_s: float) -> bool:
        """A later step from the current state: the trailing foot (the last step's stance)
        is planned first; with ``step.foot: auto`` the other foot steps instead when only
        its step can stop the body (a second side step by the same foot: a side shuffle
        needs the trailing foot beside it first, a crossover is not planned)."""
        sp = step_params if step_params.foot == "auto" else replace(step_params, foot=foot_side(plan.stance))
        held = None  # from a landing: the foot just landed stays where it is held (on the floor)
        if mode == "landing" and runner is not None and runner.landed_ref is not None:
            held = {plan.swing: runner.landed_ref.oMref}
        return begin_step(t_s, q, v, sp, prefer=plan.stance, held=held)

    t_wall = time.perf_counter()
    n_sim = (n_frames - 1) * sub
    done = False
    k = 0
    while k < n_sim and not done:
        t = t0_s + k * dt
        adv = 1
        if mode == "planted":
            # (after a step the body is still moving fast: mode 1 runs at the step's rate)
            n_pl = pe if runner is None else 1
            adv = n_pl if k % n_pl == 0 and k + n_pl <= n_sim else 1
            if airborne is not None and runner is None:
                res = None  # single support: no planted phase to try
            else:
                # no step before the reaction time: until then only the QP's own rows count;
                # nor while a first step that was impossible waits for its retry
                planted.ctx.capture_check = ((runner is not None or t >= push.start_s + step_params.reaction_time_s)
                                             and (retry is None or t >= retry["at_s"] - 1e-9))
                res, q_new, v_new = planted.step(t, q, v, push, adv * dt)
                solve_times.append(res.solve_time_s)
            if res is not None and res.success:
                margins.append(res.zmp_margin_m)
                last_zmp = res.zmp_m.copy()
                q, v = q_new, v_new
            elif runner is None and (switch_t is None or retry is not None):
                why_planted = "single_support" if res is None else (res.violated or res.solver_status)
                if switch_t is None:
                    switch_t, switch_f, reason = t, k // sub, why_planted
                    events.append({"kind": "planted_infeasible" if res is not None else "single_support",
                                   "time_s": t, "frame": switch_f, "constraint": reason})
                    if not do_step:
                        outcome, done = "needs_step", True
                        continue
                sp = step_params
                if airborne is not None:  # the leg in the air is the one that steps
                    sp = replace(step_params, foot=foot_side(airborne))
                    if first_swing_s is not None:
                        sp = replace(sp, t_step_s=float(first_swing_s))
                # no step possible yet, but mode 1 on both feet still has a solution (only the
                # capture point is out): it goes on, and the step is planned again soon (a step
                # that waits is not shown failing)
                retry_ok = why_planted == "capture_point_in_support" and step_params.retry_step_s > 0.0
                if begin_step(t, q, v, sp, prefer=prefer_foot if airborne is None else None,
                              show_failed=step_params.show_failed_swing, wait=retry_ok):
                    continue
                if retry_ok:
                    retry = retry or {"from_s": t}
                    retry["at_s"] = t + step_params.retry_step_s
                    continue  # (this simulation step again, without the capture check)
                if retry is not None:
                    fall_reason = (f"{fall_reason} (no step was possible from {retry['from_s']:.3f} s; planted "
                                   f"balance held until {t:.3f} s, then {why_planted})")
                    events[-1]["reason"] = fall_reason
                done = True
                continue
            else:
                why = res.violated or res.solver_status
                if len(steps) < step_params.max_steps:
                    # planted balance lost on the new stance: the trailing foot steps next
                    events.append({"kind": "planted_infeasible", "time_s": t, "frame": k // sub, "constraint": why})
                    if next_step(t):
                        continue
                    done = True
                    continue
                outcome, fall_t, done = "fell", t, True
                fall_reason = (f"{_steps_word(len(steps))} cannot stop the body: planted balance lost on the new "
                               f"stance ({why})")
                events.append({"kind": "fall", "time_s": t, "reason": fall_reason})
                continue
        else:
            if failed and t >= failed[0] - 1e-9:  # an impossible step shown as far as its rollout went
                fall_now(t, shown_to(t))
                done = True
                continue
            q, v, st, sres = runner.step(t, q, v)
            solve_times.append(sres.solve_time_s)
            if not sres.success:
                why = (f"during the {st.phase} no motion keeps the ZMP in the support "
                       f"({st.violated or sres.solver_status})")
                if failed:
                    why = shown_to(t)
                if (st.phase == "landing" and step_params.step_when_landing_fails
                        and len(steps) < step_params.max_steps):
                    # both feet down and no motion holds the ZMP in their support: the
                    # trailing foot steps now (StepParams.step_when_landing_fails)
                    events.append({"kind": "step_not_enough", "time_s": t, "reason": why})
                    if not next_step(t):
                        done = True
                    continue
                outcome, fall_t, done, fall_reason = "fell", t, True, why
                events.append({"kind": "fall", "time_s": t, "reason": fall_reason})
                continue
            last_zmp = st.zmp_m
            step_margins.append(st.zmp_margin_m)
            t1 = t + dt
            if failed and t1 >= plan.t_touchdown_s - 1e-9:  # an impossible step does not land
                fall_now(t1, shown_to(t1))
                done = True
                continue
            if mode == "stepping" and t1 >= plan.t_touchdown_s - 1e-9:
                mode = "landing"
                steps[-1]["touchdown_s"] = round(t1, 6)
                events.append({"kind": "touchdown", "time_s": t1, "foot": plan.swing})
                steps[-1].update(_touchdown_figures(rig, q, v, plan))
            second = (plan.fall_time_s is not None and mode == "landing" and len(steps) < step_params.max_steps
                      and t1 >= min(plan.t_touchdown_s + step_params.double_support_s, plan.fall_time_s) - 1e-9)
            why_next = plan.reason
            if (not second and mode == "landing" and len(steps) < step_params.max_steps
                    and step_params.next_step_capture_out_m is not None
                    and abs(t1 - (plan.t_touchdown_s + step_params.double_support_s)) < 0.5 * dt):
                # the landing's pendulum may call the body stoppable with the capture point
                # well out of the new support (hand-back slack); after the double support the
                # trailing foot steps if it is further out than next_step_capture_out_m
                pin.centerOfMass(model, data, q, v)
                xi = capture_point(np.array(data.com[0]), np.array(data.vcom[0]))
                out = -signed_distance_inside(polygon_edges(runner.support(q, True)), xi)
                if out > step_params.next_step_capture_out_m:
                    second = True
                    why_next = f"the capture point is {out * 100:.1f} cm outside the new support"
            if second:
                # this step cannot stop the body: after a short double support (or at once
                # if the pendulum says the body is lost sooner) the trailing foot steps
                # (Hof 2010: recovery within two steps)
                events.append({"kind": "step_not_enough", "time_s": t1, "reason": why_next})
                if not next_step(t1):
                    done = True
            elif plan.fall_time_s is not None and t1 >= plan.fall_time_s - 1e-9:
                outcome, fall_t, fall_reason, done = "fell", t1, plan.reason, True
                events.append({"kind": "fall", "time_s": t1, "reason": plan.reason})
            elif (mode == "landing" and plan.t_handback_s is not None and t1 >= plan.t_handback_s - 1e-9
                  and runner.roll_at_rest(t1)):
                # back to mode 1 on the new stance: both soles where they are now
                # (a foot still a few mm up or a degree off level comes down flat onto the
                # floor about its low edge, planner.heel_down, as at a walk's takeover)
                new_feet = [heel_down(rig, r, t1) for r in
                            settled_on_the_floor(rig, fc.foot_refs(q, [plan.stance, plan.swing]),
                                                 step_params.flat_roll_rad)]
                q_ref = q.copy()
                up = _upper_q_indices(rig)
                q_ref[up] = q_rest[up]
                pin.centerOfMass(model, data, q, v)
                c_now, cv_now = np.array(data.com[0]), np.array(data.vcom[0])
                hull = runner.support(q, True)
                # the CoM comes to rest over its capture point, kept well inside the new support
                from .stepping.planner import nearest_inside

                s_ref = nearest_inside(hull, capture_point(c_now, cv_now), step_params.rest_inset_m)
                # eq. 9's knee/ankle symmetry assumes side-by-side feet: not on a stepped stance
                # the capture point may still be out (the step's slack): the QP, not the
                # pendulum's bound, decides from here (a fall if it finds no solution)
                post = replace(params, symmetry=False, require_capture_point_in_support=False,
                               max_com_drop_m=max(params.max_com_drop_m, step_params.lunge_max_com_drop_m),
                               foot_kp_per_s2=step_params.foot_kp_per_s2, foot_kd_per_s=step_params.foot_kd_per_s,
                               foot_kd_vertical_per_s=step_params.foot_kd_vertical_per_s,
                               w_trunk_upright=step_params.w_trunk_upright_after_step,
                               trunk_yaw_kd_per_s=step_params.trunk_yaw_kd_per_s)
                # the CoM height law pulls back up towards the standing height (out of the
                # lunge), as far as the stance width lets it (step.rise_fraction)
                z_ref = c_now[2] + step_params.rise_fraction * max(0.0, com0[2] - c_now[2])
                ctx = Context(q_ref=q_ref, com_ref_m=np.array([s_ref[0], s_ref[1], z_ref]), dt_s=dt, params=post)
                planted = PlantedPhase(rig, fc, post, solver, new_feet, ctx, support=lambda _q, _h=hull: _h)
                ctx.qdd_prev = runner.ctx.qdd_prev
                mode = "planted"
                outcome = "stepped"
                events.append({"kind": "handback", "time_s": t1, "support_area_m2": round(_area(hull), 5),
                               "stance_roll_deg": round(math.degrees(runner.roll if runner.rolling else 0.0), 2)})
        k += adv
        if k % sub == 0:
            frame = k // sub
            Q.append(q.copy())
            modes.append(mode)
            com_path.append(pin.centerOfMass(model, data, q).copy())
            zmp_path.append(np.asarray(last_zmp, dtype=float).copy())
            if progress is not None:
                progress(frame / (n_frames - 1))
    if runner is not None and mode != "planted" and outcome != "fell":
        outcome = "stepping"  # the clip ended before the step was over
    wall = time.perf_counter() - t_wall
    Qa = np.array(Q)
    clip = Clip(rig=rig, fps=clip_cfg.fps, q=Qa, mode=modes, events=events, push=push,
                com_m=np.array(com_path), zmp_m=np.array(zmp_path), name=preset.name)
    metrics = clip_metrics(rig, Qa, clip_cfg.fps, com0, feet, margins)
    if step_margins:
        metrics["step_zmp_margin_min_m"] = float(np.nanmin(step_margins))
    st_ = np.array(solve_times) if solve_times else np.zeros(1)
    solver_info = {"name": solver, "steps": len(solve_times), "median_solve_ms": float(np.median(st_) * 1e3),
                   "p95_solve_ms": float(np.percentile(st_, 95) * 1e3), "wall_s": wall,
                   "sim_dt_s": dt, "qp": planted.qp.describe()}
    settings = {"preset": preset.resolved_dict(push), "rig": {"name": rig.name, "height_m": rig.height_m,
                                                                "mass_kg": rig.mass_kg},
                "pose": pose_name, "solver": solver, "clip": {"duration_s": clip_cfg.duration_s, "fps": clip_cfg.fps,
                                                              "sim_hz": clip_cfg.sim_hz,
                                                              "planted_hz": clip_cfg.planted_hz},
                "stepping": do_step}
    return GenerateResult(clip=clip, outcome=outcome, switch_time_s=switch_t, switch_frame=switch_f,
                          switch_reason=reason, metrics=metrics, solver=solver_info, events=events,
                          settings=settings, steps=steps, fall_time_s=fall_t, fall_reason=fall_reason)


# generate takes exactly generate_once's arguments (help() and batch.generator_takes_clip read them)
generate.__signature__ = inspect.signature(generate_once).replace(return_annotation="GenerateResult")


def settled_on_the_floor(rig, refs, flat_roll_rad: float):
    """Foot references with each flat foot's set level on the floor (its heading kept,
    z = 0); a rolled foot as it is. Flat: tilted less than ``flat_roll_rad``, or not on an
    edge (its whole sole within ``SUPPORT_HEIGHT_M`` of its lowest point, supporting all
    over). Mode 1 holds its feet at their references: handed over a landed foot that was
    still settling a few millimetres up (the step's contact rows are damped three times
    critical, so the last millimetres go slowly), it held it there for good, its sole
    hovering at the audit's contact height (`push-front-30Ns`: 4.4 mm for 2 s, read as a
    4 mm slide); a foot tilted 0.4 deg (more than ``flat_roll_rad``, less than an edge)
    was still held 4.7 mm up for 2.7 s (CMU 16_15 pushed from the front after heel
    strike, 30 Ns)."""
    from .stepping.planner import level_on_the_floor, on_an_edge, sole_tilt

    for r in refs:
        if sole_tilt(r.oMref) < flat_roll_rad or not on_an_edge(rig, r.name, r.oMref):
            r.oMref = level_on_the_floor(r.oMref)
    return refs


def foot_side(foot: str) -> str:
    """``left`` or ``right`` for a foot segment's name (the step parameters' ``foot``)."""
    return "left" if foot.lower().startswith("left") else "right"


def _steps_word(n: int) -> str:
    return "one step" if n == 1 else f"{n} steps"


def _upper_q_indices(rig) -> np.ndarray:
    from .stepping.upper_body import upper_body_indices

    return upper_body_indices(rig) + 1


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _touchdown_figures(rig, q: np.ndarray, v: np.ndarray, plan) -> dict:
    """The step's figures measured on the body at touchdown: the landing point (the
    landed sole's origin), the tilt theta_c (stance leg -> CoM) and the leg opening
    alpha_c (CoM -> landing point), both in the vertical plane the body falls in (as the
    planner's rule: :func:`~animtool.stepping.planner.landing_point`), their ratio."""
    import pinocchio as pin

    from .stepping.ipm import tilt_direction
    from .stepping.planner import fall_plane_tilt

    data = rig.model.createData()
    c = pin.centerOfMass(rig.model, data, q, v)
    vc = np.array(data.vcom[0])
    pin.framesForwardKinematics(rig.model, data, q)
    land = data.oMf[rig.sole_frame(plan.swing)].translation.copy()
    vh = np.array([vc[0], vc[1], 0.0])
    u = vh / np.linalg.norm(vh) if np.linalg.norm(vh) > 0.05 else tilt_direction(c, plan.pivot_m)
    theta = fall_plane_tilt(c, plan.tilt_pivot_m, u)
    alpha = -fall_plane_tilt(c, land, u)
    # the capture point's distance inside the landed sole (negative: outside it)
    from .balance.frame import convex_hull_ccw, polygon_edges, signed_distance_inside
    from .stepping.planner import sole_points_world

    sole = convex_hull_ccw(sole_points_world(rig, plan.swing, data.oMf[rig.sole_frame(plan.swing)])[:, :2])
    xi = c[:2] + vc[:2] / math.sqrt(9.81 / max(float(c[2]), 0.1))
    return {"landing_position_m": [round(float(x), 4) for x in land],
            "capture_point_in_sole_m": round(float(signed_distance_inside(polygon_edges(sole), xi)), 4),
            "leg_ratio": round(alpha / theta, 4) if theta > 1e-9 else None,
            "theta_c_deg": round(math.degrees(theta), 3), "alpha_c_deg": round(math.degrees(alpha), 3),
            "planned_leg_ratio": round(plan.alpha_c_rad / plan.theta_c_rad, 4) if plan.theta_c_rad > 0 else None}


def clip_metrics(rig, Q: np.ndarray, fps: float, com0: np.ndarray, feet, margins: list[float]) -> dict:
    """Summary figures of a clip, from its frames (positions) and the QPs' ZMP.

    ``foot_slide_max_m``: the largest horizontal drift of any sole point while it stays
    on the floor (within 1 mm), over every run of frames it does: a planted foot's
    drift, zero for a foot rolling over its edge, and a foot that steps counts afresh
    where it lands. (``feet`` is kept for the signature; the figure needs no references.)"""
    import pinocchio as pin

    model = rig.model
    data = model.createData()
    com = np.array([pin.centerOfMass(model, data, q) for q in Q])
    pts = {f.name: [] for f in rig.feet}
    for q in Q:
        pin.framesForwardKinematics(model, data, q)
        for f in rig.feet:
            pts[f.name].append(sole_points_world(rig, f.name, data.oMf[rig.sole_frame(f)]))
    slide = 0.0
    for name, P in pts.items():
        P = np.array(P)  # (frames, points, 3)
        on = P[:, :, 2] < 1e-3
        for j in range(P.shape[1]):
            i = 0
            while i < len(P):
                if on[i, j]:
                    k = i
                    while k < len(P) and on[k, j]:
                        k += 1
                    d = np.linalg.norm(P[i:k, j, :2] - P[i, j, :2], axis=1)
                    slide = max(slide, float(d.max()))
                    i = k
                else:
                    i += 1
    if len(com) >= 3:
        v_end = (com[-1] - com[-3]) * fps / 2.0
    else:
        v_end = np.zeros(3)
    return {
        "zmp_margin_min_m": float(min(margins)) if margins else math.nan,
        "com_drop_max_m": float(max(0.0, com0[2] - com[:, 2].min())),
        "com_horizontal_excursion_max_m": float(np.max(np.linalg.norm(com[:, :2] - com0[:2], axis=1))),
        "foot_slide_max_m": slide,
        "final_com_speed_mps": float(np.linalg.norm(v_end)),
        "final_com_offset_m": float(np.linalg.norm(com[-1, :2] - com0[:2])),
    }

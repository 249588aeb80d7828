"""The one orchestrator: rig + start pose + push spec -> Clip and report.

Mode 1 (planted feet) runs the balance QP every simulation step; when it has no
solution the time, frame and constraint are recorded and the outcome is
``needs_step`` (stepping, mode 2, comes in a later module); the clip then ends at that
frame.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .balance.frame import FrameComputer
from .balance.pieces import Context
from .balance.qp import BalanceQP
from .clip import Clip, frame_count
from .presets import Preset, resolve_push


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

    def report(self) -> dict:
        push = self.clip.push
        return {
            "outcome": self.outcome,
            "switch_time_s": self.switch_time_s,
            "switch_frame": self.switch_frame,
            "switch_reason": self.switch_reason,
            "impulse_Ns": round(push.impulse_Ns, 6) if push is not None else 0.0,
            "fps": self.clip.fps,
            "frames": self.clip.frames,
            "duration_s": self.clip.duration_s,
            "metrics": self.metrics,
            "solver": self.solver,
            "events": self.events,
            "settings": self.settings,
            "settings_hash": settings_hash(self.settings),
        }


def settings_hash(settings: dict) -> str:
    """A stable hash of the resolved settings (batch reruns skip identical jobs)."""
    blob = json.dumps(settings, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def generate(rig, preset: Preset, q_start: np.ndarray, *, solver: str | None = None,
             duration_s: float | None = None, fps: float | None = None,
             progress: Callable[[float], None] | None = None, pose_name: str = "standing") -> GenerateResult:
    """Run the balance generator from a standing start ``q_start`` (zero velocity)."""
    import pinocchio as pin

    clip_cfg = preset.clip
    if duration_s is not None or fps is not None:
        from dataclasses import replace

        clip_cfg = replace(clip_cfg, **({"duration_s": duration_s} if duration_s is not None else {}),
                           **({"fps": fps} if fps is not None else {}))
    solver = solver or preset.solver
    params = preset.balance
    push = resolve_push(preset, rig, q_start)
    n_frames = frame_count(clip_cfg.duration_s, clip_cfg.fps)
    sub = clip_cfg.substeps
    dt = clip_cfg.dt_s
    model = rig.model

    fc = FrameComputer(rig)
    feet = fc.foot_refs(q_start)
    qp = BalanceQP(rig, params, solver=solver, n_feet=len(feet))
    data = model.createData()
    com0 = pin.centerOfMass(model, data, q_start)
    ctx = Context(q_ref=q_start.copy(), com_ref_m=com0.copy(), dt_s=dt, params=params)

    q, v = q_start.copy(), np.zeros(model.nv)
    Q = [q.copy()]
    modes = ["planted"]
    com_path = [com0.copy()]
    zmp_path = [np.array([com0[0], com0[1], 0.0])]
    margins, solve_times = [], []
    events = [{"kind": "push_start", "time_s": push.start_s}, {"kind": "push_end", "time_s": push.end_s}]
    outcome, switch_t, switch_f, reason = "planted", None, None, None
    last = None
    t_wall = time.perf_counter()
    for frame in range(1, n_frames):
        for s in range(sub):
            t = ((frame - 1) * sub + s) * dt
            F = push.force_at(t)
            fq = fc.compute(t, q, v, feet, push, F)
            res = qp.solve(fq, ctx)
            solve_times.append(res.solve_time_s)
            if not res.success:
                outcome, switch_t, switch_f = "needs_step", t, frame - 1
                reason = res.violated or res.solver_status
                qp.reset()
                break
            margins.append(res.zmp_margin_m)
            a = res.qdd
            q = pin.integrate(model, q, (v + 0.5 * a * dt) * dt)
            v = v + a * dt
            last = res
        if outcome != "planted":
            events.append({"kind": "planted_infeasible", "time_s": switch_t, "frame": switch_f,
                           "constraint": reason})
            break
        Q.append(q.copy())
        modes.append("planted")
        com_path.append(pin.centerOfMass(model, data, q).copy())
        zmp_path.append(last.zmp_m.copy())
        if progress is not None:
            progress(frame / (n_frames - 1))
    wall = time.perf_counter() - t_wall
    Qa = np.array(Q)
    clip = Clip(rig=rig, fps=clip_cfg.fps, q=Qa, mode=modes, events=events, push=push,
                com_m=np.array(com_path), zmp_m=np.array(zmp_path), name=preset.name)
    metrics = clip_metrics(rig, Qa, clip_cfg.fps, com0, feet, margins)
    st = np.array(solve_times) if solve_times else np.zeros(1)
    solver_info = {"name": solver, "steps": len(solve_times), "median_solve_ms": float(np.median(st) * 1e3),
                   "p95_solve_ms": float(np.percentile(st, 95) * 1e3), "wall_s": wall,
                   "sim_dt_s": dt, "qp": qp.describe()}
    settings = {"preset": preset.resolved_dict(push), "rig": {"name": rig.name, "height_m": rig.height_m,
                                                                "mass_kg": rig.mass_kg},
                "pose": pose_name, "solver": solver, "clip": {"duration_s": clip_cfg.duration_s, "fps": clip_cfg.fps,
                                                              "sim_hz": clip_cfg.sim_hz}}
    return GenerateResult(clip=clip, outcome=outcome, switch_time_s=switch_t, switch_frame=switch_f,
                          switch_reason=reason, metrics=metrics, solver=solver_info, events=events,
                          settings=settings)


def clip_metrics(rig, Q: np.ndarray, fps: float, com0: np.ndarray, feet, margins: list[float]) -> dict:
    """Summary figures of a planted clip, from its frames (positions) and the QP's ZMP."""
    import pinocchio as pin

    model = rig.model
    data = model.createData()
    com = np.array([pin.centerOfMass(model, data, q) for q in Q])
    slide = 0.0
    for q in Q:
        pin.framesForwardKinematics(model, data, q)
        for f in feet:
            slide = max(slide, float(np.linalg.norm(data.oMf[f.frame_id].translation - f.oMref.translation)))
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

"""The largest impulse held without a step (the paper's fig. 11), by bisection.

Pushes of fixed duration and direction, varying force; "held" means the planted QP
stays feasible over the whole clip. The bracket is searched first from ``start_Ns``
upwards in steps, then bisected to ``tol_Ns``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from .generate import generate
from .presets import Preset, load_preset


@dataclass
class ThresholdResult:
    """``threshold_Ns``: midpoint of the final bracket; ``held_Ns``: the largest impulse
    that held; ``failed_Ns``: the smallest that needed a step. ``trials``: every run."""

    from_: str
    duration_s: float
    threshold_Ns: float
    held_Ns: float
    failed_Ns: float
    trials: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"from": self.from_, "duration_s": self.duration_s, "threshold_Ns": self.threshold_Ns,
                "held_Ns": self.held_Ns, "failed_Ns": self.failed_Ns, "trials": self.trials}


def held(rig, q0, preset: Preset, impulse_Ns: float, duration_s: float, solver: str | None = None) -> dict:
    from dataclasses import replace

    push = dict(preset.push)
    push["force_N"] = impulse_Ns / duration_s
    push["duration_s"] = duration_s
    p = replace(preset, push=push)
    res = generate(rig, p, q0, solver=solver, stepping=False)  # held or not: no need to step
    return {"impulse_Ns": round(impulse_Ns, 4), "force_N": round(push["force_N"], 4), "outcome": res.outcome,
            "switch_time_s": res.switch_time_s, "reason": res.switch_reason,
            "final_com_speed_mps": res.metrics["final_com_speed_mps"]}


def find_threshold(rig, q0, *, from_: str = "behind", duration_s: float = 0.1, preset: str | Preset = "push-behind-30Ns",
                   overrides: tuple[str, ...] = (), tol_Ns: float = 0.5, start_Ns: float = 20.0, step_Ns: float = 10.0,
                   max_Ns: float = 150.0, solver: str | None = None,
                   progress: Callable[[dict], None] | None = None) -> ThresholdResult:
    base = preset if isinstance(preset, Preset) else load_preset(preset, list(overrides) + [f"from={from_}"])
    trials: list[dict] = []

    def run(J: float) -> bool:
        t = held(rig, q0, base, J, duration_s, solver)
        trials.append(t)
        if progress:
            progress(t)
        return t["outcome"] == "planted"

    lo, hi = 0.0, None
    J = start_Ns
    while J <= max_Ns:
        if run(J):
            lo = J
            J += step_Ns
        else:
            hi = J
            break
    if hi is None:
        return ThresholdResult(from_, duration_s, max_Ns, lo, float("inf"), trials)
    if lo == 0.0:
        J = hi / 2
        while J > tol_Ns:
            if run(J):
                lo = J
                break
            hi = J
            J /= 2
    while hi - lo > tol_Ns:
        mid = 0.5 * (lo + hi)
        if run(mid):
            lo = mid
        else:
            hi = mid
    return ThresholdResult(from_, duration_s, 0.5 * (lo + hi), lo, hi, trials)

"""Pushes from behind of growing impulse: the README's planted / stepped / fell sweep.

    python examples/step_sweep.py [--out examples/out] [--jobs 2]

300 N from 0.2 s at the lower back (the shipped ``push-behind-120Ns`` preset), the
duration set for each impulse (40 to 240 Ns). For each clip: the outcome, each step
(foot, lift-off, touchdown, landing point, leg ratio), the final CoM speed and the
independent audit's verdict (``animtool check``'s :func:`animtool.audit.audit_clip` on
the 30 fps frames; ``--method rnea`` for the other way of recomputing the wrench). For
the stepped clips also the posture: at the switch (trunk flexion, hips behind the CoM,
arm elevation, fig. 15's planted reaction) and after touchdown (the trunk's largest
flexion and when, the trunk and the arms at the end). Writes ``step_sweep.json`` and
prints both tables. The preset lists the walk preset's strategies: a reaction that falls is
generated again with each (a fall here is four reactions). About 4 minutes with ``--jobs 1``
(4.3 min alone, 10 min beside other work).
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

IMPULSES_NS = (40, 42, 44, 50, 55, 60, 80, 100, 120, 140, 150, 160, 180, 200, 240)
FORCE_N = 300.0


def run(args) -> dict:
    impulse_ns, method, sets = args
    import math

    import numpy as np
    import pinocchio as pin

    from animtool.audit import audit_clip
    from animtool.generate import generate
    from animtool.presets import load_preset
    from animtool.rig import load_rig

    rig = load_rig()
    q0 = rig.pose_q("standing")
    preset = load_preset("push-behind-120Ns", [f"push.duration_s={round(impulse_ns / FORCE_N, 5)}", *sets])
    r = generate(rig, preset, q0)
    rep = r.report()
    a = audit_clip(rig, r.clip.q, r.clip.fps, r.clip.push, method=method)
    row = {"impulse_Ns": rep["impulse_Ns"], "outcome": rep["outcome"],
           "steps": [{k: s.get(k) for k in ("foot", "liftoff_s", "touchdown_s", "landing_position_m", "leg_ratio")}
                     for s in rep.get("steps") or []],
           "fall_reason": rep.get("fall_reason"), "final_com_speed_mps": a.summary["final_com_speed_mps"],
           "check_method": method, "check_clean": a.clean, "check_violations": a.violations,
           "strategy": (rep.get("strategy") or {}).get("used", "step"),
           "strategies_tried": len((rep.get("strategy") or {}).get("tried", [])) or 1}
    if rep["outcome"] == "stepped":
        Q, fps = r.clip.q, r.clip.fps
        deg = lambda q, n, i=0: math.degrees(rig.angles(q, n)[i] - rig.angles(q0, n)[i])  # noqa: E731
        k = r.switch_frame
        c = pin.centerOfMass(rig.model, rig.model.createData(), Q[k])
        td = int(round(rep["steps"][0]["touchdown_s"] * fps))
        trunk = [deg(q, "Spine") for q in Q[td:]]
        arms = max(abs(deg(Q[-1], n, i)) for n in ("LeftArm", "RightArm") for i in range(3))
        d = rig.model.createData()
        pin.framesForwardKinematics(rig.model, d, Q[-1])
        up = d.oMf[rig.frame_id(rig.root.name)].rotation[2, 2]  # the pelvis's z axis, vertical part
        row["posture"] = {"switch_trunk_deg": deg(Q[k], "Spine"), "switch_hips_behind_com_m": float(c[0] - Q[k][0]),
                          "switch_arm_up_deg": deg(Q[k], "LeftArm", 1),
                          "after_touchdown_trunk_max_deg": max(trunk),
                          "after_touchdown_trunk_max_s": (td + int(np.argmax(trunk))) / fps,
                          "end_trunk_deg": trunk[-1], "end_arms_max_deg": arms,
                          "end_pelvis_from_upright_deg": math.degrees(math.acos(max(-1.0, min(1.0, up))))}
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "examples" / "out"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--method", choices=("momentum", "rnea"), default="momentum", help="the audit's wrench")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a preset override for every clip, e.g. step.w_trunk_upright_after_step=0")
    a = ap.parse_args(argv)
    with ProcessPoolExecutor(max(1, a.jobs)) as ex:
        rows = list(ex.map(run, [(j, a.method, tuple(a.sets)) for j in IMPULSES_NS]))
    print(f"{'impulse':>8}  {'outcome':8} {'steps (foot: landing m, leg ratio)':40} {'final':>9}  {'kept (runs)':22} check")
    for r in rows:
        st = ", ".join(f"{s['foot']}: {s['landing_position_m'][0]:.2f}, {s['leg_ratio']:.2f}" for s in r["steps"]
                       if s["touchdown_s"] is not None and s["leg_ratio"] is not None)
        chk = "clean" if r["check_clean"] else "; ".join(r["check_violations"])
        kept = f"{r['strategy']} ({r['strategies_tried']})"
        print(f"{r['impulse_Ns']:7.1f}  {r['outcome']:8} {st:40} {r['final_com_speed_mps'] * 100:6.2f} cm/s  {kept:22} {chk}")
    print(f"\n{'impulse':>8}  at the switch: trunk, hips behind CoM, arm up | after touchdown: trunk max (at), "
          f"trunk at the end, arms at the end (deg, m from the start pose), pelvis from upright at the end (deg)")
    for r in rows:
        if "posture" in r:
            p = r["posture"]
            print(f"{r['impulse_Ns']:7.1f}  {p['switch_trunk_deg']:5.1f} {p['switch_hips_behind_com_m']:6.3f} "
                  f"{p['switch_arm_up_deg']:5.1f} | {p['after_touchdown_trunk_max_deg']:5.1f} "
                  f"({p['after_touchdown_trunk_max_s']:.2f} s) {p['end_trunk_deg']:5.1f} {p['end_arms_max_deg']:5.1f} "
                  f"{p['end_pelvis_from_upright_deg']:5.1f}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "step_sweep.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / 'step_sweep.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Pushes from behind of growing impulse: the README's planted / stepped / fell sweep.

    python examples/step_sweep.py [--out examples/out] [--jobs 2]

300 N from 0.2 s at the lower back (the shipped ``push-behind-120Ns`` preset), the
duration set for each impulse (40 to 240 Ns). For each clip: the outcome, each step
(foot, lift-off, touchdown, landing point, leg ratio), the final CoM speed and the
independent audit's verdict (``animtool check``'s :func:`animtool.audit.audit_clip` on
the 30 fps frames). Writes ``step_sweep.json`` and prints a table. About 2 minutes on
2 cores.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

IMPULSES_NS = (40, 42, 44, 50, 60, 80, 100, 120, 140, 150, 160, 180, 200, 240)
FORCE_N = 300.0


def run(impulse_ns: float) -> dict:
    from animtool.audit import audit_clip
    from animtool.generate import generate
    from animtool.presets import load_preset
    from animtool.rig import load_rig

    rig = load_rig()
    preset = load_preset("push-behind-120Ns", [f"push.duration_s={round(impulse_ns / FORCE_N, 5)}"])
    r = generate(rig, preset, rig.pose_q("standing"))
    rep = r.report()
    a = audit_clip(rig, r.clip.q, r.clip.fps, r.clip.push)
    return {"impulse_Ns": rep["impulse_Ns"], "outcome": rep["outcome"],
            "steps": [{k: s.get(k) for k in ("foot", "liftoff_s", "touchdown_s", "landing_position_m", "leg_ratio")}
                      for s in rep.get("steps") or []],
            "fall_reason": rep.get("fall_reason"), "final_com_speed_mps": a.summary["final_com_speed_mps"],
            "check_clean": a.clean, "check_violations": a.violations}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "examples" / "out"))
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    with ProcessPoolExecutor(max(1, a.jobs)) as ex:
        rows = list(ex.map(run, IMPULSES_NS))
    print(f"{'impulse':>8}  {'outcome':8} {'steps (foot: landing m, leg ratio)':40} {'final':>9}  check")
    for r in rows:
        st = ", ".join(f"{s['foot']}: {s['landing_position_m'][0]:.2f}, {s['leg_ratio']:.2f}" for s in r["steps"]
                       if s["touchdown_s"] is not None and s["leg_ratio"] is not None)
        chk = "clean" if r["check_clean"] else "; ".join(r["check_violations"])
        print(f"{r['impulse_Ns']:7.1f}  {r['outcome']:8} {st:40} {r['final_com_speed_mps'] * 100:6.2f} cm/s  {chk}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "step_sweep.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / 'step_sweep.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

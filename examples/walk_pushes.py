"""Pushes from behind during the three CMU walks, at three gait phases: the README's table.

    python examples/walk_pushes.py [--out examples/out]

For each clip in ../shared/data/mocap (skipped when absent) and each moment of the left
foot's stance (heel strike + 50 ms, mid-stance, toe-off - 50 ms), the shipped
``walk-push-behind-120Ns`` preset at 0.1 s (30 Ns) and 0.4 s (120 Ns): outcome, steps
taken, final CoM speed, the fall's reason. Writes ``walk_pushes.json`` and prints a table
with the count of pushes that end still, then the README's fig. 16 figures for the shipped
preset on CMU 16_15 (step lengths, the opposite arm, the second step, the audit after the
push).

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CLIPS = ("cmu_16_15_walk_daz43", "cmu_07_03_walk_daz43", "cmu_05_01_walk_daz43")
MOMENTS = ("after_heel_strike", "mid_stance", "before_toe_off")
DURATIONS_S = (0.1, 0.4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "examples" / "out"))
    a = ap.parse_args(argv)

    from animtool import paths
    from animtool.presets import load_preset
    from animtool.quiet import silence_stdout
    from animtool.rig import load_rig
    from animtool.walking import generate_from_walk, load_walk

    shared = paths.shared_dir()
    if shared is None:
        print("../shared is absent (set ANIMTOOL_SHARED): no mocap clips", file=sys.stderr)
        return 0
    rig = load_rig()
    rows = []
    with silence_stdout():
        for stem in CLIPS:
            walk = load_walk(rig, shared / "data" / "mocap" / f"{stem}.bvh", fps=30.0)
            for moment in MOMENTS:
                at = walk.push_time(moment, "left", nth=1 if moment == "after_heel_strike" else 0)
                for d in DURATIONS_S:
                    res = generate_from_walk(rig, load_preset("walk-push-behind-120Ns", [f"push.duration_s={d}"]),
                                             walk, at_s=at, source=stem)
                    rep = res.report()
                    rows.append({"clip": stem, "moment": moment, "impulse_Ns": round(rep["impulse_Ns"], 3),
                                 "at_s": round(at, 4), "outcome": rep["outcome"], "feet_down": rep["walk"]["feet_down"],
                                 "steps": sum(1 for s in rep["steps"] if s.get("touchdown_s") is not None),
                                 "final_com_speed_mps": round(rep["metrics"]["final_com_speed_mps"], 4),
                                 "fall_reason": rep["fall_reason"]})
                    r = rows[-1]
                    print(f"{stem:22s} {moment:18s} {r['impulse_Ns']:5.0f} Ns {r['outcome']:8s} "
                          f"{r['steps']} step(s)  {(r['fall_reason'] or '')[:60]}", flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for J in sorted({r["impulse_Ns"] for r in rows}):
        sel = [r for r in rows if r["impulse_Ns"] == J]
        print(f"{J:.0f} Ns: {sum(r['outcome'] == 'stepped' for r in sel)} of {len(sel)} end still after stepping")
    fig16 = _fig16(rig, shared / "data" / "mocap" / "cmu_16_15_walk_daz43.bvh")
    (out / "walk_pushes.json").write_text(json.dumps({"table": rows, "fig16": fig16}, indent=2) + "\n")
    print(f"fig. 16 (CMU 16_15, left mid-stance, the shipped preset): {fig16['outcome']}; "
          f"{fig16['stepping_foot']} step {fig16['pushed_step_length_m']:.2f} m (walk "
          f"{fig16['unperturbed_step_length_m']:.2f} m); left arm {fig16['arm_forward_deg']:.0f} deg forward by "
          f"touchdown (walk {fig16['arm_forward_walk_deg']:.0f} deg)")
    if fig16.get("second_step") is not None:
        s2 = fig16["second_step"]
        print(f"  second step at {s2['liftoff_s']:.3f} s ({s2['why']}): CoM {s2['com_speed_forward_mps']:.2f} m/s "
              f"forward, {s2['com_speed_side_mps']:+.2f} m/s sideways, {s2['com_beside_stance_m'] * 100:.0f} cm "
              f"beside the stance foot")
    print(f"  fall: {fig16['fall_reason']}")
    print(f"  check on the frames after the push: {'; '.join(fig16['check_after_push']) or 'clean'}")
    print(f"wrote {out / 'walk_pushes.json'}")
    return 0


def _fig16(rig, path) -> dict:
    """The shipped preset on one clip: step lengths, the opposite arm, the second step."""
    import math

    import numpy as np

    from animtool.audit import audit_clip
    from animtool.presets import load_preset
    from animtool.quiet import silence_stdout
    from animtool.walking import generate_from_walk, load_walk

    with silence_stdout():
        walk = load_walk(rig, path, fps=30.0)
        r = generate_from_walk(rig, load_preset("walk-push-behind-120Ns"), walk, at_s=walk.push_time("mid_stance", "left"),
                               source=path.stem)
    rep, wk = r.report(), r.walk
    st = rep["steps"]
    i = wk["takeover_frame"]
    k = i + int(round((st[0]["touchdown_s"] - wk["takeover_s"]) * walk.fps))
    arm = lambda Q, f: math.degrees(rig.angles(Q[f], "LeftArm")[0])  # noqa: E731 (negative: forward)
    out = {"outcome": rep["outcome"], "stepping_foot": wk["stepping_foot"],
           "pushed_step_length_m": wk["pushed_step_length_m"], "unperturbed_step_length_m": wk["unperturbed_step_length_m"],
           "arm_forward_deg": arm(r.clip.q, i) - arm(r.clip.q, k), "arm_forward_walk_deg": arm(walk.q, i) - arm(walk.q, k),
           "fall_reason": rep["fall_reason"], "second_step": None,
           "check_after_push": audit_clip(rig, r.clip.q, r.clip.fps, r.clip.push,
                                          frame_range=(i + 1, r.clip.frames - 1)).violations}
    if len(st) > 1 and st[1]["liftoff_s"] is not None:
        j = int(round((st[1]["liftoff_s"] - wk["takeover_s"]) * walk.fps)) + i
        v = np.gradient(r.clip.com_m, 1.0 / r.clip.fps, axis=0)[j]
        u = np.array(r.clip.push.force_vector_N[:2]) / np.linalg.norm(r.clip.push.force_vector_N[:2])  # the heading
        n = np.array([-u[1], u[0]])
        stance = np.array(st[0]["landing_position_m"][:2])
        why = next((e["reason"] for e in rep["events"] if e["kind"] == "step_not_enough"), "")
        out["second_step"] = {"liftoff_s": st[1]["liftoff_s"], "why": why, "com_speed_forward_mps": float(v[:2] @ u),
                              "com_speed_side_mps": float(v[:2] @ n),
                              "com_beside_stance_m": float((r.clip.com_m[j, :2] - stance) @ n)}
    return out


if __name__ == "__main__":
    raise SystemExit(main())

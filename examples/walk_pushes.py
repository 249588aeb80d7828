"""Pushes from behind during the three CMU walks, at three gait phases: the README's table.

    python examples/walk_pushes.py [--out examples/out]

For each clip in ../shared/data/mocap (skipped when absent) and each moment of the left
foot's stance (heel strike + 50 ms, mid-stance, toe-off - 50 ms), the shipped
``walk-push-behind-120Ns`` preset at 0.1 s (30 Ns) and 0.4 s (120 Ns): outcome, steps
taken, final CoM speed, the fall's reason. Writes ``walk_pushes.json`` and prints a table
with the count of pushes that end still.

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
    (out / "walk_pushes.json").write_text(json.dumps(rows, indent=2) + "\n")
    for J in sorted({r["impulse_Ns"] for r in rows}):
        sel = [r for r in rows if r["impulse_Ns"] == J]
        print(f"{J:.0f} Ns: {sum(r['outcome'] == 'stepped' for r in sel)} of {len(sel)} end still after stepping")
    print(f"wrote {out / 'walk_pushes.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

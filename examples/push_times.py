"""One walk pushed at many moments: does every push give a reaction, and does it pass `check`?

    python examples/push_times.py [--clip cmu_16_15_walk_daz43] [--from right] [--impulse 120]
                                  [--start 0.1] [--end 1.45] [--every 2] [--set key=value ...]

The walking table (``walk_pushes.py``) pushes at three gait phases; this pushes the same
walk every ``--every`` frames from ``--start`` to ``--end`` s (the shipped
``walk-push-behind-120Ns`` preset, 300 N for impulse / 300 s, from the side the pusher
stands on) and prints one line per push: the contact state at the takeover, the outcome,
the steps that landed, how many frames the generator made after the takeover, whether
the first step had to wait (``step_impossible`` events) or an impossible swing was shown
(``failed_swing``), and ``animtool check``'s verdict on the frames after the takeover
(:func:`animtool.audit.audit_clip`). Pass ``--set strategies=[]`` to judge the `step`
settings alone (about 30 s a push; with the strategies a fall is generated again with each).

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clip", default="cmu_16_15_walk_daz43", help="a walk in ../shared/data/mocap (its stem)")
    ap.add_argument("--from", dest="side", default="right", choices=("behind", "front", "left", "right"))
    ap.add_argument("--impulse", type=float, default=120.0, help="the push's impulse [N s] at 300 N")
    ap.add_argument("--start", type=float, default=0.1, help="first push time in the walk [s]")
    ap.add_argument("--end", type=float, default=1.45, help="last push time in the walk [s]")
    ap.add_argument("--every", type=int, default=2, help="push every this many frames of the walk")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="a preset override, key=value")
    a = ap.parse_args(argv)

    from animtool import paths
    from animtool.audit import audit_clip
    from animtool.presets import load_preset
    from animtool.quiet import silence_stdout
    from animtool.rig import load_rig
    from animtool.walking import generate_from_walk, load_walk

    shared = paths.shared_dir()
    path = None if shared is None else shared / "data" / "mocap" / f"{a.clip}.bvh"
    if path is None or not path.exists():
        print(f"skipped: {a.clip}.bvh is not available (../shared/data/mocap; set ANIMTOOL_SHARED)")
        return 0
    if a.every < 1 or a.impulse <= 0 or a.end < a.start:
        print("error: --every must be >= 1, --impulse > 0 and --end >= --start", file=sys.stderr)
        return 2
    rig = load_rig()
    with silence_stdout():
        walk = load_walk(rig, path, fps=30.0)
    sets = [f"push.duration_s={a.impulse / 300.0:g}", f"push.from={a.side}", *a.sets]
    preset = load_preset("walk-push-behind-120Ns", sets)
    first, last = int(round(a.start * walk.fps)), int(round(a.end * walk.fps))
    counts = {"pushes": 0, "still": 0, "fell": 0, "no frame": 0, "check fails": 0}
    print(f"{a.clip}, {a.impulse:g} Ns from {a.side}, every {a.every} frames from {a.start:g} to {a.end:g} s")
    for i in range(first, last + 1, a.every):
        at = i / walk.fps
        if not 0.0 < at < (walk.frames - 3) / walk.fps:
            continue
        with silence_stdout():
            res = generate_from_walk(rig, preset, walk, at_s=at, source=a.clip)
        rep = res.report()
        k = rep["walk"]["takeover_frame"]
        n = res.clip.frames - 1 - k
        kinds = [e["kind"] for e in rep["events"]]
        verdict = "-"
        if n >= 1:
            au = audit_clip(rig, res.clip.q, res.clip.fps, res.clip.push, frame_range=(k + 1, res.clip.frames - 1))
            verdict = "clean" if au.clean else au.violations[0]
            counts["check fails"] += not au.clean
        still = res.outcome in ("planted", "stepped") and rep["metrics"]["final_com_speed_mps"] < 0.02
        counts["pushes"] += 1
        counts["still"] += still
        counts["fell"] += res.outcome == "fell"
        counts["no frame"] += n == 0
        feet = "+".join(f[0] for f in rep["walk"]["feet_down"])
        notes = ", ".join(f"{kinds.count(x)} {x}" for x in ("step_impossible", "failed_swing") if x in kinds)
        print(f"{at:6.3f} s  {feet:3s}  {res.outcome:8s}{' still' if still else '      '}  steps {res.footsteps}  "
              f"frames {n:3d}  {notes or '-':20s}  check: {verdict}  {(rep['fall_reason'] or '')[:70]}", flush=True)
    print(", ".join(f"{v} {k}" for k, v in counts.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

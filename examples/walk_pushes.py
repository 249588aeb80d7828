"""Pushes during the three CMU walks, at three gait phases, from four sides: docs/validation.md's table.

    python examples/walk_pushes.py [--out examples/out] [--jobs 2] [--from behind,front,left,right]
                                   [--set step.key=value ...] [--clips DIR] [--fig16-only]

For each clip in ../shared/data/mocap (skipped when absent), each moment of the left
foot's stance (heel strike + 50 ms, mid-stance, toe-off - 50 ms) and each side the
pusher stands on, the shipped ``walk-push-behind-120Ns`` preset (300 N) for 0.1 s (30 Ns)
and 0.4 s (120 Ns): outcome, steps taken, final CoM speed, the fall's reason and the
independent audit of the frames after the push (``animtool check``'s
:func:`animtool.audit.audit_clip`). Writes ``walk_pushes.json`` and prints the table with,
per side and impulse, how many end still and how many of those pass the audit and what
fails the audit in the others, then the
fig. 16 figures for the shipped preset on CMU 16_15 (step lengths, the opposite
arm, the second step, the audit after the push), and draws the table as ``walk_pushes.png``
(one cell per push, coloured by the outcome, a star where one of the preset's strategies
stopped the body; needs ``animtool[plots]``). About 30 minutes on 2 cores (174 reactions;
the two halves ``--from behind,front`` and ``--from left,right`` side by side with ``--jobs 1``
14 and 26 minutes: a push that falls is generated again with each strategy;
``--set strategies=[]``: 72 reactions, about 7 minutes).

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CLIPS = ("cmu_16_15_walk_daz43", "cmu_07_03_walk_daz43", "cmu_05_01_walk_daz43")
MOMENTS = ("after_heel_strike", "mid_stance", "before_toe_off")
DURATIONS_S = (0.1, 0.4)
from animtool.generate import SETTLED_MPS as STILL_MPS  # noqa: E402  (after the path above)
# a clip ends still when its final CoM speed is below this [m/s]: the generator's own
# "settled" (its strategies stop at the first reaction that ends so)
END_TILT_DEG = 10.0
"""A foot tilted more than this in the last frame is counted as left on an edge (its toe or
its heel) [deg]."""

_WALKS: dict = {}


def _run(job) -> dict:
    """One push: (clip stem, moment, side, duration, preset overrides) -> the table's row."""
    stem, moment, side, dur, sets, clips = job
    from animtool import paths
    from animtool.audit import audit_clip
    from animtool.presets import load_preset
    from animtool.quiet import silence_stdout
    from animtool.rig import load_rig
    from animtool.walking import generate_from_walk, load_walk

    rig = load_rig()
    with silence_stdout():
        if stem not in _WALKS:
            _WALKS[stem] = load_walk(rig, paths.shared_dir() / "data" / "mocap" / f"{stem}.bvh", fps=30.0)
        walk = _WALKS[stem]
        at = walk.push_time(moment, "left", nth=1 if moment == "after_heel_strike" else 0)
        res = generate_from_walk(rig, load_preset("walk-push-behind-120Ns", [f"push.duration_s={dur}",
                                                                             f"push.from={side}", *sets]),
                                 walk, at_s=at, source=stem)
    rep = res.report()
    i = rep["walk"]["takeover_frame"]
    if clips:
        # the reaction's configurations, for judging the same motion again (``--clips``)
        import numpy as np

        Path(clips).mkdir(parents=True, exist_ok=True)
        np.savez_compressed(Path(clips) / f"{stem[4:9]}_{moment}_{side}_{rep['impulse_Ns']:.0f}Ns.npz",
                            q=res.clip.q, fps=res.clip.fps, takeover_frame=i,
                            report=json.dumps(rep, default=str))
    audit = (audit_clip(rig, res.clip.q, res.clip.fps, res.clip.push, frame_range=(i + 1, res.clip.frames - 1))
             if res.clip.frames > i + 2 else None)
    import math

    import pinocchio as pin

    from animtool.contact import sole_tilt

    d = rig.model.createData()
    pin.framesForwardKinematics(rig.model, d, res.clip.q[-1])
    # the most tilted foot in the last frame [deg], and the edge it stands on (toe or heel)
    from animtool.contact import low_edge_ahead

    tilt, foot = max((math.degrees(sole_tilt(d.oMf[rig.sole_frame(f)])), f.name) for f in rig.feet)
    on = "toe" if low_edge_ahead(rig, foot, d.oMf[rig.sole_frame(foot)]) else "heel"
    return {"clip": stem, "moment": moment, "from": side, "impulse_Ns": round(rep["impulse_Ns"], 3),
            "at_s": round(at, 4), "outcome": rep["outcome"], "feet_down": rep["walk"]["feet_down"],
            "steps": rep["footsteps"],
            "final_com_speed_mps": round(rep["metrics"]["final_com_speed_mps"], 4),
            "fall_reason": rep["fall_reason"], "check": None if audit is None else audit.violations,
            "end_foot_tilt_deg": round(tilt, 1), "end_foot_on": on,
            "strategy": (rep.get("strategy") or {}).get("used", "step"),
            "strategies_tried": len((rep.get("strategy") or {}).get("tried", [None]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "examples" / "out"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--from", dest="sides", default="behind,front,left,right",
                    help="comma-separated sides the pusher stands on")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="override a preset value for every push (e.g. step.w_yaw_momentum=0)")
    ap.add_argument("--clips", metavar="DIR", default=None,
                    help="also keep each push's configurations and report in DIR (one .npz per push)")
    ap.add_argument("--fig16-only", action="store_true", help="only the fig. 16 figures of the shipped preset")
    a = ap.parse_args(argv)

    from animtool import paths
    from animtool.rig import load_rig

    shared = paths.shared_dir()
    if shared is None:
        print("../shared is absent (set ANIMTOOL_SHARED): no mocap clips", file=sys.stderr)
        return 0
    sides = [x.strip() for x in a.sides.split(",") if x.strip()]
    jobs = [] if a.fig16_only else [(c, m, s, d, tuple(a.sets), a.clips) for c in CLIPS for m in MOMENTS for s in sides
                                     for d in DURATIONS_S]
    rows = []
    with ProcessPoolExecutor(max(1, a.jobs)) as ex:
        for r in ex.map(_run, jobs):
            rows.append(r)
            still = r["outcome"] != "fell" and r["final_com_speed_mps"] < STILL_MPS
            verdict = "-" if r["check"] is None else ("clean" if not r["check"] else "; ".join(r["check"])[:70])
            print(f"{r['clip'][4:9]} {r['moment']:17s} {r['from']:6s} {r['impulse_Ns']:4.0f} Ns {r['outcome']:8s} "
                  f"{r['steps']} step(s) {'still' if still else '     '}  check: {verdict}  "
                  + (f"[{r['strategy']}] " if r["strategy"] != "step" else "")
                  + f"{(r['fall_reason'] or '')[:70]}", flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for side in sides:
        for J in sorted({r["impulse_Ns"] for r in rows}):
            sel = [r for r in rows if r["impulse_Ns"] == J and r["from"] == side]
            still = [r for r in sel if r["outcome"] != "fell" and r["final_com_speed_mps"] < STILL_MPS]
            clean = [r for r in still if r["check"] == []]
            print(f"from {side:6s} {J:3.0f} Ns: {len(still)} of {len(sel)} end still, {len(clean)} of them "
                  f"pass the check; {sum(r['outcome'] == 'fell' for r in sel)} fall")
    still = [r for r in rows if r["outcome"] != "fell" and r["final_com_speed_mps"] < STILL_MPS]
    tilted = [r for r in still if r["end_foot_tilt_deg"] > END_TILT_DEG]
    parts = []
    for on in ("toe", "heel"):
        t = [r["end_foot_tilt_deg"] for r in tilted if r["end_foot_on"] == on]
        if t:
            parts.append(f"{len(t)} on a {on}, {min(t):.0f}-{max(t):.0f} deg")
    print(f"{len(tilted)} of the {len(still)} that end still end on a foot tilted more than {END_TILT_DEG:g} deg"
          + (f" ({'; '.join(parts)})" if parts else ""))
    kinds = {"ZMP": "ZMP outside", "slide": "slides", "sole under the floor": "below the floor",
             "swing clearance": "clears the floor", "joint range": "beyond its range", "friction": "friction"}
    failed = [r for r in still if r["check"]]
    if failed:
        n = {k: sum(any(m in v for v in r["check"]) for r in failed) for k, m in kinds.items()}
        print(f"{len(failed)} of the {len(still)} that end still fail the check: "
              + ", ".join(f"{k} {c}" for k, c in n.items() if c))
    other = [r for r in still if r["strategy"] != "step"]
    if other:
        print(f"{len(other)} of the {len(still)} that end still with one of the preset's strategies: "
              + ", ".join(f"{sum(r['strategy'] == s for r in other)} {s}" for s in sorted({r['strategy'] for r in other})))
    n_runs = sum(r["strategies_tried"] for r in rows)
    print(f"{n_runs} reactions generated for {len(rows)} pushes (strategies tried after a fall or a moving end)")
    fig16 = _fig16(load_rig(), shared / "data" / "mocap" / "cmu_16_15_walk_daz43.bvh", a.sets)
    (out / "walk_pushes.json").write_text(json.dumps({"table": rows, "fig16": fig16}, indent=2) + "\n")
    print(f"fig. 16 (CMU 16_15, left mid-stance, the shipped preset): {fig16['outcome']}, final CoM speed "
          f"{fig16['final_com_speed_mps'] * 100:.1f} cm/s; {fig16['stepping_foot']} step "
          f"{fig16['pushed_step_length_m']:.2f} m (walk {fig16['unperturbed_step_length_m']:.2f} m); left arm "
          f"{fig16['arm_forward_deg']:.0f} deg forward by touchdown (walk {fig16['arm_forward_walk_deg']:.0f} deg), "
          f"{fig16['arm_forward_after_deg']:.0f} deg 0.1 s after it (walk {fig16['arm_forward_after_walk_deg']:.0f} deg); "
          f"trunk up to {fig16['trunk_max_deg']:.0f} deg from upright (at {fig16['trunk_max_s']:.2f} s), "
          f"back within 20 deg by {fig16['trunk_back_s']} s, {fig16['trunk_end_deg']:.0f} deg at the end")
    if fig16.get("second_step") is not None:
        s2 = fig16["second_step"]
        print(f"  second step at {s2['liftoff_s']:.3f} s ({s2['why']}): CoM {s2['com_speed_forward_mps']:.2f} m/s "
              f"forward, {s2['com_speed_side_mps']:+.2f} m/s sideways, {s2['com_beside_stance_m'] * 100:.0f} cm "
              f"beside the stance foot; lands {s2['landing_ahead_m']:.2f} m ahead of it, the capture point "
              f"{s2['capture_point_in_sole_m'] * 100:.1f} cm inside the landed sole")
    if fig16["fall_reason"]:
        print(f"  fall: {fig16['fall_reason']}")
    print(f"  check on the frames after the push: {'; '.join(fig16['check_after_push']) or 'clean'}")
    png = _plot_table(rows, out / "walk_pushes.png") if rows else None
    print(f"wrote {out / 'walk_pushes.json'}" + (f" and {png}" if png else ""))
    return 0


OUTCOME_COLOURS = {"still, check clean": "#2e9d49", "still, check fails": "#a6d96a",
                   "moving at the end": "#fdae61", "fell": "#d7301f"}
"""The picture's colour for each outcome (:func:`_verdict`)."""


def _verdict(r) -> str:
    if r["outcome"] == "fell":
        return "fell"
    if r["final_com_speed_mps"] >= STILL_MPS:
        return "moving at the end"
    return "still, check clean" if r["check"] == [] else "still, check fails"


def _plot_table(rows, path: Path):
    """The table as a picture: one cell per push (rows: clip x gait phase, columns: side x
    impulse), coloured by the outcome, with the number of steps taken; None without
    matplotlib (``animtool[plots]``)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Patch
    except ImportError:
        print("matplotlib is absent (pip install 'animtool[plots]'): no picture", file=sys.stderr)
        return None
    clips = [c for c in CLIPS if any(r["clip"] == c for r in rows)]
    sides = [s for s in ("behind", "front", "left", "right") if any(r["from"] == s for r in rows)]
    imps = sorted({r["impulse_Ns"] for r in rows})
    ylab = [f"{c[4:9]} {m.replace('_', ' ')}" for c in clips for m in MOMENTS]
    xlab = [f"{s}\n{j:.0f} Ns" for s in sides for j in imps]
    fig, ax = plt.subplots(figsize=(1.1 * len(xlab) + 2.5, 0.45 * len(ylab) + 1.6))
    for r in rows:
        y = clips.index(r["clip"]) * len(MOMENTS) + MOMENTS.index(r["moment"])
        x = sides.index(r["from"]) * len(imps) + imps.index(r["impulse_Ns"])
        ax.add_patch(plt.Rectangle((x, y), 0.95, 0.9, color=OUTCOME_COLOURS[_verdict(r)]))
        used = r.get("strategy", "step") != "step" and r["outcome"] != "fell"
        ax.text(x + 0.475, y + 0.45, f"{r['steps']}" + ("*" if used else ""), ha="center", va="center", fontsize=8)
    ax.set_xlim(0, len(xlab))
    ax.set_ylim(len(ylab), 0)
    ax.set_xticks([i + 0.475 for i in range(len(xlab))], xlab, fontsize=8)
    ax.set_yticks([i + 0.45 for i in range(len(ylab))], ylab, fontsize=8)
    ax.tick_params(length=0)
    for spine in ax.spines.values():
        spine.set_visible(False)
    still = sum(_verdict(r).startswith("still") for r in rows)
    clean = sum(_verdict(r) == "still, check clean" for r in rows)
    ax.set_title(f"300 N pushes during three CMU walks: {still} of {len(rows)} end still, {clean} of them pass "
                 f"animtool check (numbers: steps taken; *: with one of the preset's strategies)", fontsize=9)
    ax.legend(handles=[Patch(color=c, label=k) for k, c in OUTCOME_COLOURS.items()], loc="upper center",
              bbox_to_anchor=(0.5, -0.08), ncol=4, fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fig16(rig, path, sets=()) -> dict:
    """The shipped preset on one clip: step lengths, the opposite arm, the second step."""
    import math

    import numpy as np

    from animtool.audit import audit_clip
    from animtool.presets import load_preset
    from animtool.quiet import silence_stdout
    from animtool.walking import generate_from_walk, load_walk

    with silence_stdout():
        walk = load_walk(rig, path, fps=30.0)
        r = generate_from_walk(rig, load_preset("walk-push-behind-120Ns", list(sets)), walk, at_s=walk.push_time("mid_stance", "left"),
                               source=path.stem)
    rep, wk = r.report(), r.walk
    st = rep["steps"]
    i = wk["takeover_frame"]
    k = i + int(round((st[0]["touchdown_s"] - wk["takeover_s"]) * walk.fps))
    arm = lambda Q, f: math.degrees(rig.angles(Q[f], "LeftArm")[0])  # noqa: E731 (negative: forward)
    from animtool.retarget import rig_world_rotations

    # the trunk's tilt from upright [deg] after the push, its largest and at the end
    trunk = np.degrees(np.arccos(np.clip(rig_world_rotations(rig, r.clip.q[i:])["Spine"][:, 2, 2], -1.0, 1.0)))
    out = {"outcome": rep["outcome"], "stepping_foot": wk["stepping_foot"],
           "pushed_step_length_m": wk["pushed_step_length_m"], "unperturbed_step_length_m": wk["unperturbed_step_length_m"],
           "arm_forward_deg": arm(r.clip.q, i) - arm(r.clip.q, k), "arm_forward_walk_deg": arm(walk.q, i) - arm(walk.q, k),
           # ... and 0.1 s after touchdown (the arm's swing peaks in the landing)
           "arm_forward_after_deg": arm(r.clip.q, i) - arm(r.clip.q, min(k + 3, r.clip.frames - 1)),
           "arm_forward_after_walk_deg": arm(walk.q, i) - arm(walk.q, min(k + 3, len(walk.q) - 1)),
           "trunk_max_deg": float(trunk.max()), "trunk_max_s": float(i + int(np.argmax(trunk))) / walk.fps,
           "trunk_end_deg": float(trunk[-1]),
           # back within 20 deg of upright after its largest tilt [s] (None: not by the end)
           "trunk_back_s": next(((i + k) / walk.fps for k in range(int(np.argmax(trunk)), len(trunk))
                                 if trunk[k] < 20.0), None),
           "fall_reason": rep["fall_reason"], "second_step": None,
           "final_com_speed_mps": rep["metrics"]["final_com_speed_mps"],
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
                              "com_beside_stance_m": float((r.clip.com_m[j, :2] - stance) @ n),
                              "landing_ahead_m": (float((np.array(st[1]["landing_position_m"][:2]) - stance) @ u)
                                                  if st[1].get("landing_position_m") else float("nan")),
                              "capture_point_in_sole_m": st[1].get("capture_point_in_sole_m", float("nan"))}
    return out


if __name__ == "__main__":
    raise SystemExit(main())

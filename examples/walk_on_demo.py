"""Walk on from a perturbed walk state, without the generator: match, blend, continue.

    python examples/walk_on_demo.py [--walk cmu_16_15_walk_daz43] [--out /tmp/walkon] [--variants]

A frame of a CMU walk (``../shared/data/mocap``) stands for "after a recovery": its root
moved 10 cm sideways toward the stance foot (the planted feet held), its velocity at 60 %
(:func:`animtool.walkon.perturb.perturbed_state`). From four gait phases the walk-on
(:func:`animtool.walkon.blend.walk_on`) matches a cycle frame, blends into it and walks on
for 3 s. Printed per run: the matched frame, the blend's times, the speed and heading
over the last 0.5 s against the walk's, the largest slide and sole depth in the blended
frames, the largest joint speed against the walk's. ``--variants`` adds the time-scaled
(0.8, 1.3, 1.6 times as fast) and mirrored walks. Writes ``walk_on_demo.png`` (one blend:
the root path from above with the feet's planted spots, and each joint's peak speed in
the blended frames against the walk's own maximum) and ``walk_on_demo.json``.

"The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217."
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

PHASES = (0.05, 0.3, 0.55, 0.8)


def run(rig, walk, label: str, rows: list, keep: list) -> None:
    from animtool.walkon.blend import walk_on
    from animtool.walkon.cycle import extract_cycle
    from animtool.walkon.judge import contact_figures
    from animtool.walkon.kin import joint_speeds
    from animtool.walkon.perturb import perturbed_state

    c = extract_cycle(rig, walk, straight=True)
    a, _ = c.walk_frames
    for ph in PHASES:
        st, down = perturbed_state(rig, walk, a + round(ph * c.period_frames), t_s=1.0)
        wo = walk_on(rig, c, st, down, 4.0, walk.fps)
        nb = wo.modes.count("blend")
        cf = contact_figures(rig, wo.q[:nb + 1], wo.contacts[:nb + 1])
        names, sp = joint_speeds(rig, wo.q[:nb + 1], wo.fps)
        ratio = sp.max(axis=0) / c.speed_max
        w = round(0.5 * wo.fps)
        d = wo.q[-1, :2] - wo.q[-1 - w, :2]
        travel = math.degrees(math.remainder(math.atan2(d[1], d[0]) - wo.heading_before_rad, 2 * math.pi))
        row = {"walk": label, "phase": ph, "feet_down": down, **wo.report(),
               "speed_ratio": round(wo.speed_end_mps / wo.speed_before_mps, 4),
               "travel_heading_last_0_5_s_deg": round(travel, 2),
               "slide_max_mm": round(cf.slide_max_m * 1000, 3), "below_floor_mm": round(cf.penetration_m * 1000, 3),
               "joint_speed_over_walk_max": round(float(ratio.max()), 3),
               "fastest_joint": names[int(np.argmax(ratio))]}
        rows.append(row)
        print(f"{label:28s} phase {ph:4.2f} {'+'.join(f[0] for f in down):3s} frame {wo.matched_frame:2d} "
              f"blend {wo.blend_start_s:.2f}-{wo.blend_end_s:.2f} s | speed {row['speed_ratio']:.2f}x "
              f"heading {travel:+5.1f} deg (stride {math.degrees(wo.heading_end_rad - wo.heading_before_rad):+.1f}) | "
              f"slide {row['slide_max_mm']:.2f} mm below {row['below_floor_mm']:.2f} mm | "
              f"joint speed {row['joint_speed_over_walk_max']:.2f}x ({row['fastest_joint']})")
        if not keep:
            keep.append((c, wo, names, sp.max(axis=0), label, ph))


def picture(rig, keep, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from animtool.walkon.kin import Kin

    c, wo, names, peak, label, ph = keep[0]
    kin = Kin(rig)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    nb = wo.modes.count("blend")
    ax1.plot(wo.q[:nb + 1, 0], wo.q[:nb + 1, 1], "-", color="tab:orange", lw=2, label="root, blend")
    ax1.plot(wo.q[nb:, 0], wo.q[nb:, 1], "-", color="tab:blue", lw=2, label="root, looped walk")
    ax1.plot(wo.q[0, 0], wo.q[0, 1], "ko", label="state (after the recovery)")
    for j, f in enumerate(wo.feet):
        pts = np.array([kin.sole(q, f).translation for q, down in zip(wo.q, wo.contacts[:, j]) if down])
        ax1.plot(pts[:, 0], pts[:, 1], ".", ms=4, color="tab:green" if j == 0 else "tab:red", label=f"{f} down")
    yc = float(np.mean(wo.q[:, 1]))
    ax1.set_ylim(yc - 0.35, yc + 0.35)  # the sway is centimetres: stretched sideways
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("y [m]")
    ax1.set_title(f"{label}, phase {ph}: root path from above")
    ax1.legend(fontsize=8, loc="lower right")
    x = np.arange(len(names))
    ax2.bar(x - 0.2, peak, 0.4, label="blended frames, peak")
    ax2.bar(x + 0.2, c.speed_max, 0.4, label="the walk's maximum")
    ax2.set_xticks(x)
    ax2.set_xticklabels(names, rotation=70, fontsize=7)
    ax2.set_ylabel("speed [rad/s; m/s for root_linear]")
    ax2.set_title("joint speeds in the blend against the walk's")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from animtool import paths
    from animtool.rig import load_rig
    from animtool.walking import load_walk
    from animtool.walkon.variants import mirrored, time_scaled

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--walk", default="cmu_16_15_walk_daz43")
    ap.add_argument("--out", default="/tmp/walkon")
    ap.add_argument("--variants", action="store_true")
    a = ap.parse_args(argv)
    shared = paths.shared_dir()
    if shared is None:
        print("../shared is absent (set ANIMTOOL_SHARED)", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rig = load_rig()
    walk = load_walk(rig, shared / "data" / "mocap" / f"{a.walk}.bvh", fps=30.0)
    rows: list = []
    keep: list = []
    run(rig, walk, a.walk, rows, keep)
    if a.variants:
        for f in (0.8, 1.3, 1.6):
            run(rig, time_scaled(walk, f), f"{a.walk} x{f:g}", rows, keep)
        run(rig, mirrored(rig, walk), f"{a.walk} mirrored", rows, keep)
    picture(rig, keep, out / "walk_on_demo.png")
    (out / "walk_on_demo.json").write_text(json.dumps(rows, indent=1, allow_nan=False) + "\n")
    print(f"wrote {out / 'walk_on_demo.png'} and {out / 'walk_on_demo.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

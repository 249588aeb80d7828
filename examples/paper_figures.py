"""Reproduce the paper's fig. 11 (no-step limits) and figs. 12-13 (the A_theta study).

    python examples/paper_figures.py [--out examples/out] [--jobs 2] [--set balance.key=value ...]

Writes ``paper_figures.json`` (every figure quoted in docs/validation.md) and ``paper_figures.png``
(limits against the humans' trials; CoM paths and shoulder motion for three shoulder
weights), and prints a table. About 2-3 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

# Table 3 of the paper: human trials (impulse [Ns], stepped?)
HUMANS = {
    "behind": [(29.4, False), (35.9, False), (54.7, True), (43.5, True), (38.4, False)],
    "front": [(29.1, False), (39.0, True), (34.0, False), (44.5, False), (47.8, True), (36.7, True)],
}
PAPER_MODEL = {"behind": "unstable from ~35 Ns, none at 40 Ns", "front": "unstable from ~30 Ns"}
SHOULDER_WEIGHTS = (1.5, 0.15, 0.015)


def _threshold(args):
    preset, frm, overrides = args
    from animtool.rig import load_rig
    from animtool.threshold import find_threshold

    rig = load_rig()
    q0 = rig.pose_q("standing")
    r = find_threshold(rig, q0, from_=frm, preset=preset, overrides=tuple(overrides), tol_Ns=0.5)
    return {"preset": preset, "from": frm, "overrides": overrides, **r.as_dict()}


def _style(args):
    w, overrides = args
    from animtool.generate import generate
    from animtool.presets import load_preset
    from animtool.rig import load_rig

    rig = load_rig()
    q0 = rig.pose_q("standing")
    ov = list(overrides) + [f"balance.effort_weights={{LeftArm: {w}, RightArm: {w}}}"]
    res = generate(rig, load_preset("push-behind-30Ns", ov), q0)
    sh = rig.segment("LeftArm")
    sp = rig.segment("Spine")
    dq_sh = np.degrees(res.clip.q[:, sh.idx_q] - q0[sh.idx_q])
    # fig. 14's features on this clip (docs/validation.md, "The paper's figures 12-14")
    from animtool.audit import audit_clip

    Q = res.clip.q
    after = (res.clip.times_s > 0.2) & (res.clip.times_s < 1.2)
    knee = np.degrees(Q[:, rig.segment("LeftLeg").idx_q])
    P = [rig.world_placements(q) for q in Q]
    hips_x = np.array([p["Hips"].translation[0] for p in P])
    chest_x = np.array([p["Head"].translation[0] for p in P])
    aud = audit_clip(rig, Q, res.clip.fps, res.clip.push).summary
    fig14 = {"knee_start_deg": float(knee[0]), "knee_min_deg": float(knee[after].min()),
             "spine_peak_deg": float(np.degrees(Q[after, sp.idx_q].max() - q0[sp.idx_q])),
             "hips_back_m": float(hips_x[0] - hips_x.min()), "chest_forward_m": float(chest_x.max() - chest_x[0]),
             "com_drop_m": aud["com_drop_max_m"], "final_com_speed_mps": aud["final_com_speed_mps"],
             "joints_at_end_max_deg": float(np.degrees(np.abs(Q[-1, 7:] - q0[7:]).max()))}
    return {"shoulder_weight": w, "outcome": res.outcome, "com_m": res.clip.com_m.tolist(), "fig14": fig14,
            "t_s": res.clip.times_s.tolist(), "shoulder_deg": dq_sh.tolist(),
            "shoulder_peak_deg": float(np.max(np.abs(dq_sh))),
            "shoulder_mean_abs_deg": float(np.mean(np.abs(dq_sh))),
            "spine_peak_deg": float(np.degrees(np.max(np.abs(res.clip.q[:, sp.idx_q] - q0[sp.idx_q]))))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--out", default="examples/out")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    ov = a.overrides
    thr_jobs = [("push-behind-30Ns", f, ov) for f in ("behind", "front")] + \
               [("paper", f, []) for f in ("behind", "front")] + \
               [("push-behind-30Ns", "behind", ov + [f"balance.effort_weights={{LeftArm: {w}, RightArm: {w}}}"])
                for w in (1.5, 0.015)]
    with ProcessPoolExecutor(a.jobs) as ex:
        thr = list(ex.map(_threshold, thr_jobs))
        style = list(ex.map(_style, [(w, ov) for w in SHOULDER_WEIGHTS]))
    by = {(t["preset"], t["from"], json.dumps(t["overrides"])): t for t in thr}
    default = {f: by[("push-behind-30Ns", f, json.dumps(ov))] for f in ("behind", "front")}
    paper = {f: by[("paper", f, "[]")] for f in ("behind", "front")}
    th_by_w = {0.15: default["behind"]["threshold_Ns"]}
    for w in (1.5, 0.015):
        key = ("push-behind-30Ns", "behind", json.dumps(ov + [f"balance.effort_weights={{LeftArm: {w}, RightArm: {w}}}"]))
        th_by_w[w] = by[key]["threshold_Ns"]
    com = {s["shoulder_weight"]: np.array(s["com_m"]) for s in style}
    n = min(len(c) for c in com.values())
    com_spread = max(float(np.max(np.linalg.norm(com[w][:n] - com[0.15][:n], axis=1))) for w in SHOULDER_WEIGHTS)
    result = {
        "overrides": ov,
        "thresholds_Ns": {f: {"default": default[f]["threshold_Ns"], "default_held": default[f]["held_Ns"],
                              "default_failed": default[f]["failed_Ns"], "paper_literal": paper[f]["threshold_Ns"]}
                          for f in ("behind", "front")},
        "humans": HUMANS, "paper_model": PAPER_MODEL,
        "a_theta": {"threshold_behind_Ns": {str(k): v for k, v in th_by_w.items()},
                    "threshold_spread_Ns": max(th_by_w.values()) - min(th_by_w.values()),
                    "com_path_spread_m": com_spread,
                    "shoulder_peak_deg": {str(s["shoulder_weight"]): s["shoulder_peak_deg"] for s in style},
                    "shoulder_mean_abs_deg": {str(s["shoulder_weight"]): s["shoulder_mean_abs_deg"] for s in style},
                    "spine_peak_deg": {str(s["shoulder_weight"]): s["spine_peak_deg"] for s in style}},
        "fig14_default": next(s["fig14"] for s in style if s["shoulder_weight"] == 0.15),
        "wall_s": time.perf_counter() - t0,
    }
    (out / "paper_figures.json").write_text(json.dumps(result, indent=2))
    _plot(result, style, out / "paper_figures.png")
    T = result["thresholds_Ns"]
    print(f"{'':18s}{'behind':>10s}{'front':>10s}")
    print(f"{'animtool default':18s}{T['behind']['default']:10.1f}{T['front']['default']:10.1f}")
    print(f"{'paper, literal':18s}{T['behind']['paper_literal']:10.1f}{T['front']['paper_literal']:10.1f}")
    print(f"{'humans held/step':18s}{'38.4/43.5':>10s}{'34.0/36.7':>10s}")
    A = result["a_theta"]
    for w in SHOULDER_WEIGHTS:
        print(f"A_shoulder {w:<6g} threshold {A['threshold_behind_Ns'][str(w)]:5.1f} Ns  shoulder peak "
              f"{A['shoulder_peak_deg'][str(w)]:5.1f} deg, mean {A['shoulder_mean_abs_deg'][str(w)]:5.1f} deg, "
              f"spine peak {A['spine_peak_deg'][str(w)]:5.1f} deg")
    print(f"CoM paths within {A['com_path_spread_m'] * 100:.2f} cm; thresholds within {A['threshold_spread_Ns']:.2f} Ns")
    f14 = result["fig14_default"]
    print(f"fig. 14 (30 Ns, default): knee {f14['knee_start_deg']:.1f} -> {f14['knee_min_deg']:.1f} deg, back bends "
          f"{f14['spine_peak_deg']:.1f} deg, hips back {f14['hips_back_m'] * 100:.1f} cm, chest forward "
          f"{f14['chest_forward_m'] * 100:.1f} cm, CoM drop {f14['com_drop_m'] * 100:.1f} cm, final "
          f"{f14['final_com_speed_mps'] * 100:.2f} cm/s, joints within {f14['joints_at_end_max_deg']:.1f} deg at the end")
    print(f"wrote {out / 'paper_figures.json'} and {out / 'paper_figures.png'} ({result['wall_s']:.0f} s)")
    return 0


def _plot(result, style, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.2))
    ax = axs[0]
    for row, f in enumerate(("behind", "front")):
        y = 1 - row
        T = result["thresholds_Ns"][f]
        ax.barh(y, T["default"], height=0.35, color="C0", alpha=0.6, label="animtool held" if row == 0 else None)
        ax.text(T["default"] + 0.5, y + 0.22, f"{T['default']:.1f}", color="C0", fontsize=9)
        ax.plot([T["paper_literal"]] * 2, [y - 0.25, y + 0.25], "k--", label="paper's equations, literal" if row == 0 else None)
        for J, stepped in HUMANS[f]:
            ax.plot(J, y, "rx" if stepped else "go", ms=9, mew=2)
    ax.plot([], [], "go", label="human held")
    ax.plot([], [], "rx", label="human stepped")
    ax.set_yticks([1, 0], ["from behind", "from front"])
    ax.set_xlabel("impulse [Ns] (0.1 s pushes)")
    ax.set_title("Fig. 11: largest impulse without a step")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2)
    ax.set_xlim(0, 60)
    ax.set_ylim(-0.6, 1.6)
    for s in style:
        t = np.array(s["t_s"])
        c = np.array(s["com_m"])
        axs[1].plot(t, c[:, 0] * 100, label=f"A_shoulder = {s['shoulder_weight']:g}")
        axs[2].plot(t, s["shoulder_deg"], label=f"A_shoulder = {s['shoulder_weight']:g}")
    axs[1].set_title("Fig. 13: CoM forward position, 30 Ns from behind")
    axs[1].set_xlabel("t [s]")
    axs[1].set_ylabel("CoM x [cm]")
    axs[1].legend(fontsize=8)
    axs[2].set_title("Fig. 12: shoulder rotation (+: windmill forward)")
    axs[2].set_xlabel("t [s]")
    axs[2].set_ylabel("shoulder [deg] from start")
    axs[2].legend(fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    raise SystemExit(main())

"""How the retargeted walks move side to side, against their source: the foot lock's cost.

    python examples/walk_sway.py [--fps 30]

For each CMU walk in ../shared/data/mocap (skipped when absent) the clip is retargeted
twice at ``--fps``: with the foot lock (what ``animtool retarget`` and ``generate --clip``
use) and without it (the source's bone directions and scaled root path, its feet skating).
Per version: the legs' direction error against the source (p95, the retarget's own
diagnostics), the CoM's side-to-side sway (peak to peak, trend removed), its sideways
speed and acceleration (p95, the CoM low-passed at 5 Hz and differenced), and, on the
single-support frames, how far the linear-pendulum ZMP (``c - z c'' / (g + z''``) lies
beside the stance sole (0 inside it; median and p90). Without the lock the ZMP stays at
or under the stance sole (the source moves like a person); with it the root takes the
source's foot skate (a few cm sideways per stance) and the sideways accelerations that
adds put the ZMP a median 5-11 cm beside the sole (30 fps): the walker a push
starts from sways 1.7-2.5 times as fast as its source (speed p95).

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

CLIPS = ("cmu_16_15_walk_daz43", "cmu_07_03_walk_daz43", "cmu_05_01_walk_daz43")
LEGS = ("LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg")


def sway_figures(rig, result, fps: float) -> dict:
    """Side-to-side figures of one retargeted clip (:class:`animtool.retarget.RetargetResult`)."""
    import numpy as np
    import pinocchio as pin

    from animtool.audit import lowpass_zero_phase
    from animtool.balance.frame import sole_points_world

    m = rig.model
    d = m.createData()
    Q = result.q
    C = lowpass_zero_phase(np.array([pin.centerOfMass(m, d, q).copy() for q in Q]), fps, 5.0)
    V = np.gradient(C, axis=0) * fps
    A = np.gradient(V, axis=0) * fps
    u = C[-1, :2] - C[0, :2]
    u = u / np.linalg.norm(u)
    n = np.array([-u[1], u[0]])  # the walker's left
    k = np.arange(len(Q))
    inner = slice(3, len(Q) - 3)
    y = C[:, :2] @ n
    y_detr = y[inner] - np.polyval(np.polyfit(k[inner], y[inner], 2), k[inner])
    zmp = C[:, :2] - C[:, 2:3] * A[:, :2] / (9.81 + A[:, 2:3])
    beside = []
    for f in range(3, len(Q) - 3):
        down = np.flatnonzero(result.contacts[f])
        if down.size != 1:
            continue
        foot = rig.feet[int(down[0])].name
        pin.framesForwardKinematics(m, d, Q[f])
        s = sole_points_world(rig, foot, d.oMf[rig.sole_frame(foot)])[:, :2] @ n
        z = float(zmp[f] @ n)
        beside.append(max(0.0, z - s.max(), s.min() - z))
    beside = np.array(beside) if beside else np.zeros(1)
    de = result.diagnostics.get("direction_error_deg") or {}
    return {"legs_p95_deg": max((de[s]["p95"] for s in LEGS if s in de), default=0.0),
            "sway_ptp_cm": 100 * float(np.ptp(y_detr)),
            "side_speed_p95_mps": float(np.percentile(np.abs(V[inner, :2] @ n), 95)),
            "side_acc_p95_mps2": float(np.percentile(np.abs(A[inner, :2] @ n), 95)),
            "zmp_beside_sole_p50_cm": 100 * float(np.median(beside)),
            "zmp_beside_sole_p90_cm": 100 * float(np.percentile(beside, 90))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fps", type=float, default=30.0)
    a = ap.parse_args(argv)

    from animtool import paths
    from animtool.bvh import read_bvh
    from animtool.quiet import silence_stdout
    from animtool.retarget import retarget
    from animtool.rig import load_rig

    shared = paths.shared_dir()
    if shared is None:
        print("../shared is absent (set ANIMTOOL_SHARED): no mocap clips", file=sys.stderr)
        return 0
    rig = load_rig()
    print(f"{'clip':6s} {'foot lock':9s} {'legs p95':>8s} {'sway':>7s} {'speed p95':>9s} {'acc p95':>8s} "
          f"{'ZMP beside the stance sole p50 / p90':>36s}")
    for stem in CLIPS:
        motion = read_bvh(shared / "data" / "mocap" / f"{stem}.bvh")
        for lock in (False, True):
            with silence_stdout():
                r = retarget(rig, motion, "daz", fps=a.fps, foot_lock=lock)
            f = sway_figures(rig, r, a.fps)
            print(f"{stem[4:9]:6s} {'on' if lock else 'off':9s} {f['legs_p95_deg']:6.2f} d {f['sway_ptp_cm']:5.1f}cm "
                  f"{f['side_speed_p95_mps']:6.2f}m/s {f['side_acc_p95_mps2']:5.1f}m/s2 "
                  f"{f['zmp_beside_sole_p50_cm']:20.1f} / {f['zmp_beside_sole_p90_cm']:.1f} cm", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

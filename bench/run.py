"""animtool benchmarks: figures printed as a table and written to bench/results.json.

    python bench/run.py [--quick] [--out bench/results.json]

Measured, side by side in one run (medians and p95 over the frames of a 3 s clip at the
default simulation rate):
  * per planted step: Pinocchio (matrices), packing the parameters, the CasADi solve,
    for qpoases, ipopt and osqp; the whole step;
  * the floor: the same QP matrices of the same steps solved directly by quadprog and daqp;
  * the plain way: the same QP written with casadi.Opti and solved by IPOPT each step;
  * whole clips: real-time factor of the 30 Ns planted clip (and the 120 Ns clip and a
    walking push when those modes exist); CLI start-up; default `animtool generate`;
  * scale: a 3 s against a 12 s clip, peak memory of the 12 s clip (own process);
  * batch throughput with 1 and 2 worker processes.
Timings are wall-clock on whatever else the machine is doing: run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

TARGETS = {
    "planted_step_over_floor": 2.5,
    "opti_over_ours": 10.0,
    "planted_realtime": 15.0,
    "stepped_realtime": 5.0,
    "walk_push_realtime": 5.0,
    "help_s": 0.3,
    "generate_s": 3.0,
    "scale_12_over_3": 4.5,
    "peak_mb_12s": 500.0,
    "jobs2_over_jobs1": 1.7,
}


def med(xs):
    return float(statistics.median(xs)) if xs else float("nan")


def p95(xs):
    return float(np.percentile(xs, 95)) if xs else float("nan")


# ----------------------------------------------------------------------------- recording
def record_planted_states(rig, preset):
    """Run the 30 Ns planted clip once and keep every step's (t, q, v, push force)."""
    import pinocchio as pin

    from animtool.balance.frame import FrameComputer
    from animtool.balance.pieces import Context
    from animtool.balance.qp import BalanceQP
    from animtool.presets import resolve_push

    q0 = rig.pose_q("standing")
    push = resolve_push(preset, rig, q0)
    dt = preset.clip.dt_s
    n = int(round(preset.clip.duration_s / dt))
    fc = FrameComputer(rig)
    feet = fc.foot_refs(q0)
    qp = BalanceQP(rig, preset.balance, "qpoases")
    ctx = Context(q_ref=q0.copy(), com_ref_m=pin.centerOfMass(rig.model, rig.model.createData(), q0), dt_s=dt,
                  params=preset.balance)
    q, v = q0.copy(), np.zeros(rig.nv)
    states = []
    for k in range(n):
        t = k * dt
        F = push.force_at(t)
        states.append((t, q.copy(), v.copy(), F))
        res = qp.solve(fc.compute(t, q, v, feet, push, F), ctx)
        if not res.success:
            break
        q = pin.integrate(rig.model, q, (v + 0.5 * res.qdd * dt) * dt)
        v = v + res.qdd * dt
    return states, push, feet, ctx


def planted_breakdown(rig, preset, states, push, feet, ctx, solver):
    """Per-step times [ms] of our pipeline for one solver, on the recorded states."""
    from animtool.balance.frame import FrameComputer
    from animtool.balance.qp import BalanceQP

    fc = FrameComputer(rig)
    qp = BalanceQP(rig, preset.balance, solver)
    t0, q0, v0, F0 = states[0]
    qp.solve(fc.compute(t0, q0, v0, feet, push, F0), ctx)  # warm-up (first call sets the solver up)
    t_pin, t_pack, t_solve, t_total = [], [], [], []
    for t, q, v, F in states:
        a = time.perf_counter()
        fq = fc.compute(t, q, v, feet, push, F)
        b = time.perf_counter()
        p, lbg, ubg, lbx, ubx = qp.pack(fq, ctx)
        c = time.perf_counter()
        qp.solver(x0=np.zeros(rig.nv), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        d = time.perf_counter()
        t_pin.append((b - a) * 1e3)
        t_pack.append((c - b) * 1e3)
        t_solve.append((d - c) * 1e3)
    for t, q, v, F in states:  # the whole step as the generator runs it
        a = time.perf_counter()
        qp.solve(fc.compute(t, q, v, feet, push, F), ctx)
        t_total.append((time.perf_counter() - a) * 1e3)
    return {"pinocchio_ms": [med(t_pin), p95(t_pin)], "pack_ms": [med(t_pack), p95(t_pack)],
            "solve_ms": [med(t_solve), p95(t_solve)], "step_total_ms": [med(t_total), p95(t_total)]}


def qp_data_function(qp):
    """H, c, A, b of the built QP as a function of the parameters (f = x'Hx/2 + c'x,
    g = A x + b): the same matrices the CasADi solver sees."""
    import casadi as ca

    x = qp.S.x
    H, c = ca.hessian(qp.f_sym, x)
    c0 = ca.substitute(ca.gradient(qp.f_sym, x), x, ca.DM.zeros(x.shape))
    A = ca.jacobian(qp.g_sym, x)
    b0 = ca.substitute(qp.g_sym, x, ca.DM.zeros(x.shape))
    return ca.Function("qp_data", [qp.p_sym], [H, c0, A, b0])


def floor_and_opti(rig, preset, states, push, feet, ctx, n_opti):
    """The same steps' QPs solved by quadprog and daqp (matrices prepared outside the
    timing), and by casadi.Opti + IPOPT built each step."""
    import casadi as ca

    from animtool.balance.frame import FrameComputer
    from animtool.balance.qp import BalanceQP

    fc = FrameComputer(rig)
    qp = BalanceQP(rig, preset.balance, "qpoases")
    t0, q0, v0, F0 = states[0]
    qp.solve(fc.compute(t0, q0, v0, feet, push, F0), ctx)  # warm-up
    data = qp_data_function(qp)
    out = {"quadprog_ms": [], "daqp_ms": [], "opti_ipopt_ms": [], "max_dx": 0.0}
    try:
        import quadprog
    except ImportError:
        quadprog = None
    try:
        import daqp
    except ImportError:
        daqp = None
    for i, (t, q, v, F) in enumerate(states):
        fq = fc.compute(t, q, v, feet, push, F)
        p, lbg, ubg, lbx, ubx = qp.pack(fq, ctx)
        H, c, A, b = (np.array(m) for m in data(p))
        c, b = c.ravel(), b.ravel()
        H = 0.5 * (H + H.T)
        lo, hi = lbg - b, ubg - b
        ref = np.array(qp.solver(x0=np.zeros(rig.nv), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)["x"]).ravel()
        if quadprog is not None:
            eq = np.isclose(lo, hi)
            rows, rhs = [A[eq]], [lo[eq]]
            fin_lo = ~eq & np.isfinite(lo)
            fin_hi = ~eq & np.isfinite(hi)
            rows += [A[fin_lo], -A[fin_hi]]
            rhs += [lo[fin_lo], -hi[fin_hi]]
            I = np.eye(rig.nv)
            bl, bu = np.isfinite(lbx), np.isfinite(ubx)
            rows += [I[bl], -I[bu]]
            rhs += [lbx[bl], -ubx[bu]]
            C = np.vstack(rows).T.copy()
            bb = np.concatenate(rhs)
            s = time.perf_counter()
            x = quadprog.solve_qp(H, -c, C, bb, int(eq.sum()))[0]
            out["quadprog_ms"].append((time.perf_counter() - s) * 1e3)
            out["max_dx"] = max(out["max_dx"], float(np.abs(x - ref).max()))
        if daqp is not None:
            Ad = np.ascontiguousarray(A)
            bu = np.concatenate([np.where(np.isfinite(ubx), ubx, 1e30), np.where(np.isfinite(hi), hi, 1e30)])
            bl = np.concatenate([np.where(np.isfinite(lbx), lbx, -1e30), np.where(np.isfinite(lo), lo, -1e30)])
            sense = np.zeros(len(bu), dtype=np.int32)
            sense[rig.nv:][np.isclose(lo, hi)] = 5  # equality
            s = time.perf_counter()
            daqp.solve(np.ascontiguousarray(H), c, Ad, bu, bl, sense)
            out["daqp_ms"].append((time.perf_counter() - s) * 1e3)
        if i < n_opti:
            s = time.perf_counter()
            opti = ca.Opti()
            xv = opti.variable(rig.nv)
            opti.minimize(0.5 * ca.mtimes([xv.T, H, xv]) + ca.dot(c, xv))
            gx = ca.mtimes(A, xv)
            for j in range(len(lo)):
                if np.isclose(lo[j], hi[j]):
                    opti.subject_to(gx[j] == lo[j])
                else:
                    if np.isfinite(lo[j]):
                        opti.subject_to(gx[j] >= lo[j])
                    if np.isfinite(hi[j]):
                        opti.subject_to(gx[j] <= hi[j])
            fin = np.isfinite(lbx) & np.isfinite(ubx)
            opti.subject_to(opti.bounded(lbx[fin], xv[np.flatnonzero(fin).tolist()], ubx[fin]))
            opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
            opti.solve()
            out["opti_ipopt_ms"].append((time.perf_counter() - s) * 1e3)
    return {"quadprog_ms": [med(out["quadprog_ms"]), p95(out["quadprog_ms"])],
            "daqp_ms": [med(out["daqp_ms"]), p95(out["daqp_ms"])],
            "opti_ipopt_ms": [med(out["opti_ipopt_ms"]), p95(out["opti_ipopt_ms"])],
            "quadprog_vs_qpoases_max_dx": out["max_dx"], "opti_steps": len(out["opti_ipopt_ms"])}


# ------------------------------------------------------------------------------ clips
def clip_realtime(rig, preset_name, overrides=(), clip=None, repeats=1):
    from animtool.generate import generate
    from animtool.presets import load_preset

    preset = load_preset(preset_name, list(overrides))
    q0 = rig.pose_q("standing")
    best = None
    for _ in range(repeats):
        s = time.perf_counter()
        res = generate(rig, preset, q0)
        wall = time.perf_counter() - s
        best = wall if best is None else min(best, wall)
    return {"preset": preset_name, "overrides": list(overrides), "outcome": res.outcome,
            "clip_s": res.clip.duration_s, "wall_s": best, "realtime_x": res.clip.duration_s / best}


def walk_realtime(rig, repeats=1):
    """The walking push (walk-push-behind-120Ns on CMU 16_15, left mid-stance): the
    generated part's seconds per wall second (retargeting excluded, timed apart)."""
    from animtool import paths
    from animtool.presets import load_preset
    from animtool.walking import generate_from_walk, load_walk

    shared = paths.shared_dir()
    src = shared / "data" / "mocap" / "cmu_16_15_walk_daz43.bvh" if shared else None
    if src is None or not src.exists():
        return {"preset": "walk-push-behind-120Ns", "outcome": "n/a (../shared absent)", "clip_s": float("nan"),
                "wall_s": float("nan"), "realtime_x": float("nan")}
    s = time.perf_counter()
    walk = load_walk(rig, src, fps=30.0)
    t_retarget = time.perf_counter() - s
    at = walk.push_time("mid_stance", "left")
    best = None
    for _ in range(repeats):
        s = time.perf_counter()
        res = generate_from_walk(rig, load_preset("walk-push-behind-120Ns"), walk, at_s=at)
        wall = time.perf_counter() - s
        best = wall if best is None else min(best, wall)
    gen_s = res.clip.duration_s - res.walk["takeover_s"]
    return {"preset": "walk-push-behind-120Ns", "outcome": res.outcome, "clip_s": gen_s, "wall_s": best,
            "realtime_x": gen_s / best, "retarget_s": t_retarget}


def cli_times(repeats=5):
    env = dict(os.environ, PYTHONPATH=str(ROOT), NO_COLOR="1")
    exe = [sys.executable, "-m", "animtool"]
    helps = []
    for _ in range(repeats):
        s = time.perf_counter()
        subprocess.run(exe + ["--help"], capture_output=True, env=env, check=True)
        helps.append(time.perf_counter() - s)
    gens = []
    with tempfile.TemporaryDirectory() as d:
        for i in range(3):
            s = time.perf_counter()
            subprocess.run(exe + ["generate", "-o", f"{d}/c{i}", "-q"], capture_output=True, env=env, check=True)
            gens.append(time.perf_counter() - s)
    return {"help_s": med(helps), "generate_default_s": med(gens)}


def peak_memory_12s():
    code = ("import resource, sys; sys.path.insert(0, %r)\n"
            "from animtool.rig import load_rig; from animtool.presets import load_preset\n"
            "from animtool.generate import generate\n"
            "r = load_rig(); generate(r, load_preset('push-behind-30Ns', ['clip.duration_s=12']), r.pose_q('standing'))\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)") % str(ROOT)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(r.stdout.strip().splitlines()[-1]) / 1024.0


def _one_job(args):
    preset, overrides = args
    from animtool.generate import generate
    from animtool.presets import load_preset
    from animtool.rig import load_rig

    r = load_rig()
    return generate(r, load_preset(preset, list(overrides)), r.pose_q("standing")).outcome


def batch_throughput(n_jobs=6):
    """Jobs per second for the same 6 planted clips with 1 and 2 worker processes."""
    from concurrent.futures import ProcessPoolExecutor

    jobs = [("push-behind-30Ns", [f"force_N={250 + 10 * i}"]) for i in range(n_jobs)]
    out = {}
    for workers in (1, 2):
        s = time.perf_counter()
        with ProcessPoolExecutor(workers) as ex:
            list(ex.map(_one_job, jobs))
        out[f"jobs{workers}_per_s"] = n_jobs / (time.perf_counter() - s)
    out["speedup"] = out["jobs2_per_s"] / out["jobs1_per_s"]
    return out


# ------------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="animtool benchmarks")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results.json"))
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats (a smoke run)")
    a = ap.parse_args(argv)

    from animtool.presets import load_preset
    from animtool.rig import load_rig

    from animtool.quiet import silence_stdout

    t_start = time.perf_counter()
    with silence_stdout():  # qpOASES prints a licence banner when a solver is created
        res = _measure(a, load_rig, load_preset)
    res["wall_s"] = time.perf_counter() - t_start
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2))
    _print(res)
    print(f"wrote {a.out} ({res['wall_s']:.0f} s)", file=sys.stderr)
    return 0


def _measure(a, load_rig, load_preset) -> dict:
    rig = load_rig()
    preset = load_preset("push-behind-30Ns")
    print("recording the planted clip's states ...", file=sys.stderr)
    states, push, feet, ctx = record_planted_states(rig, preset)
    if a.quick:
        states = states[::8]
    res = {"machine": {"python": platform.python_version(), "platform": platform.platform(),
                       "cpus": os.cpu_count(), "processor": platform.processor() or platform.machine()},
           "sim_dt_s": preset.clip.dt_s, "steps": len(states)}
    res["planted"] = {}
    for solver in ("qpoases", "daqp", "ipopt", "osqp"):
        print(f"planted steps with {solver} ...", file=sys.stderr)
        res["planted"][solver] = planted_breakdown(rig, preset, states, push, feet, ctx, solver)
    print("floor (quadprog, daqp) and Opti + IPOPT ...", file=sys.stderr)
    res["floor"] = floor_and_opti(rig, preset, states, push, feet, ctx, n_opti=20 if a.quick else 60)
    print("whole clips ...", file=sys.stderr)
    clips = [clip_realtime(rig, "push-behind-30Ns", repeats=1 if a.quick else 3)]
    clips.append(clip_realtime(rig, "push-behind-120Ns"))
    clips.append(walk_realtime(rig))
    res["clips"] = clips
    res["scale"] = {"3s": clip_realtime(rig, "push-behind-30Ns")["wall_s"],
                    "12s": clip_realtime(rig, "push-behind-30Ns", ["clip.duration_s=12"])["wall_s"]}
    res["scale"]["ratio"] = res["scale"]["12s"] / res["scale"]["3s"]
    res["scale"]["peak_mb_12s"] = peak_memory_12s()
    print("CLI ...", file=sys.stderr)
    res["cli"] = cli_times(repeats=3 if a.quick else 5)
    print("batch throughput ...", file=sys.stderr)
    res["batch"] = batch_throughput(4 if a.quick else 6)

    q = res["planted"]["qpoases"]
    floor = res["floor"]["quadprog_ms"][0]
    checks = {
        "planted_step_over_floor": (q["step_total_ms"][0] / floor, "<="),
        "opti_over_ours": (res["floor"]["opti_ipopt_ms"][0] / q["step_total_ms"][0], ">="),
        "planted_realtime": (clips[0]["realtime_x"], ">="),
        "stepped_realtime": (clips[1]["realtime_x"] if clips[1]["outcome"] == "stepped" else float("nan"), ">="),
        "walk_push_realtime": (clips[2]["realtime_x"], ">="),
        "help_s": (res["cli"]["help_s"], "<="),
        "generate_s": (res["cli"]["generate_default_s"], "<="),
        "scale_12_over_3": (res["scale"]["ratio"], "<="),
        "peak_mb_12s": (res["scale"]["peak_mb_12s"], "<="),
        "jobs2_over_jobs1": (res["batch"]["speedup"], ">="),
    }
    res["targets"] = {k: {"value": v, "target": f"{op} {TARGETS[k]}",
                          "met": bool(v <= TARGETS[k] if op == "<=" else v >= TARGETS[k]) if v == v else None}
                      for k, (v, op) in checks.items()}
    return res


def _print(res):
    print(f"per planted step, {res['steps']} steps at dt = {res['sim_dt_s'] * 1000:.2f} ms (median / p95, ms)")
    print(f"  {'solver':10s}{'pinocchio':>16s}{'pack':>16s}{'solve':>16s}{'step total':>16s}")
    for s, r in res["planted"].items():
        print(f"  {s:10s}" + "".join(f"{r[k][0]:9.3f} /{r[k][1]:6.3f}" for k in
                                     ("pinocchio_ms", "pack_ms", "solve_ms", "step_total_ms")))
    f = res["floor"]
    print(f"  floor: quadprog {f['quadprog_ms'][0]:.3f} / {f['quadprog_ms'][1]:.3f}, daqp {f['daqp_ms'][0]:.3f} / "
          f"{f['daqp_ms'][1]:.3f}; Opti + IPOPT {f['opti_ipopt_ms'][0]:.2f} / {f['opti_ipopt_ms'][1]:.2f} "
          f"({f['opti_steps']} steps); quadprog vs qpOASES |dx| <= {f['quadprog_vs_qpoases_max_dx']:.1e}")
    print("  (TSID, C++: 0.05-0.42 ms per 60-variable QP, its own benchmarks; not run here)")
    for c in res["clips"]:
        print(f"clip {c['preset']:22s} {c['outcome']:10s} {c['clip_s']:.2f} s in {c['wall_s']:.2f} s: "
              f"{c['realtime_x']:.1f} x real time")
    s = res["scale"]
    print(f"scale: 3 s clip {s['3s']:.2f} s, 12 s clip {s['12s']:.2f} s (x{s['ratio']:.2f}); "
          f"peak memory 12 s clip {s['peak_mb_12s']:.0f} MB")
    print(f"cli: --help {res['cli']['help_s']:.3f} s, default generate {res['cli']['generate_default_s']:.2f} s")
    b = res["batch"]
    print(f"batch: {b['jobs1_per_s']:.2f} jobs/s with 1 worker, {b['jobs2_per_s']:.2f} with 2 (x{b['speedup']:.2f})")
    print("targets:")
    for k, t in res["targets"].items():
        mark = {True: "met", False: "NOT met", None: "n/a"}[t["met"]]
        print(f"  {k:26s} {t['value']:10.3f}  target {t['target']:8s} {mark}")


if __name__ == "__main__":
    raise SystemExit(main())

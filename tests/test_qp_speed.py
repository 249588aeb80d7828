"""The balance QP's fast path: compiled QP data, the direct solvers, the compile cache.

All on real frames of the default rig (Pinocchio's matrices, the shipped balance pieces):
the compiled function and CasADi's own evaluator give the same dense QP; the direct
solver's answer satisfies the QP's optimality (KKT) conditions, checked from the arrays
with multipliers recovered independently; a second construction loads the cached library.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from animtool.balance import compiled
from animtool.balance.compiled import DenseFunction
from animtool.balance.frame import FrameComputer
from animtool.balance.params import BalanceParams
from animtool.balance.pieces import Context
from animtool.balance.qp import BalanceQP
from animtool.balance.solvers import make_solver
from animtool.push import PushSpec


def _pushed_frame(rig, q0, force_N=(300.0, 0.0, 0.0), steps=40, dt=1 / 240):
    """(FrameQuantities, Context) after ``steps`` planted steps under a push from behind at
    the hips (the ZMP row binds at the front edge by then)."""
    params = BalanceParams()
    fc = FrameComputer(rig)
    feet = fc.foot_refs(q0)
    push = PushSpec(force_vector_N=tuple(force_N), start_s=0.0, duration_s=1.0, body="Hips",
                    point_m=(-0.11, 0.0, 0.07))
    ctx = Context(q_ref=q0.copy(), com_ref_m=pin.centerOfMass(rig.model, rig.model.createData(), q0), dt_s=dt,
                  params=params)
    qp = BalanceQP(rig, params, solver="daqp")
    q, v = q0.copy(), np.zeros(rig.nv)
    for k in range(steps):
        res = qp.solve(fc.compute(k * dt, q, v, feet, push, push.force_at(k * dt)), ctx)
        assert res.success, res.violated
        ctx.qdd_prev = res.qdd.copy()
        q = pin.integrate(rig.model, q, (v + 0.5 * res.qdd * dt) * dt)
        v = v + res.qdd * dt
    t = steps * dt
    return fc.compute(t, q, v, feet, push, push.force_at(t)), ctx


@pytest.fixture(scope="module")
def frame(rig, standing):
    return _pushed_frame(rig, standing)


def test_compiled_and_casadi_evaluator_give_the_same_qp(rig, frame):
    fq, ctx = frame
    qp = BalanceQP(rig, BalanceParams(), solver="daqp")
    if not qp.data.wait():
        pytest.skip(f"no compiled path here: {qp.data.error}")
    arrays = qp.qp_arrays(fq, ctx)  # compiled
    ref = qp.data.evaluate_uncompiled()  # CasADi's evaluator on the same packed data
    qp_unc = BalanceQP(rig, BalanceParams(), solver="daqp", compile=False)
    assert not qp_unc.data.compiled
    unc = qp_unc.qp_arrays(fq, ctx)
    for k in ("H", "c", "A", "lbA", "ubA", "lbx", "ubx"):
        a, b = arrays[k], unc[k]
        fin = np.isfinite(a)
        assert np.array_equal(fin, np.isfinite(b)), k
        assert np.abs(a[fin] - b[fin]).max(initial=0.0) <= 1e-12 * (1.0 + np.abs(b[fin]).max(initial=0.0)), k
    assert np.allclose(np.nan_to_num(qp.data.out, posinf=1e300, neginf=-1e300),
                       np.nan_to_num(ref, posinf=1e300, neginf=-1e300), rtol=0.0, atol=1e-12)
    # the arrays are the QP the pieces define: H and c from CasADi's own derivatives of the cost
    x = ca.SX(qp.S.x)
    H_sym = ca.Function("H", [qp.p_sym], [ca.hessian(qp.f_sym, x)[0]])
    p, *_ = qp.pack(fq, ctx)
    assert np.allclose(np.array(H_sym(p)), arrays["H"], rtol=1e-12, atol=1e-12)
    g0 = np.array(qp._g_fun(np.zeros(rig.nv), p)).ravel()
    A_num = np.array(ca.Function("A", [x, qp.p_sym], [ca.jacobian(qp.g_sym, x)])(np.zeros(rig.nv), p))
    assert np.allclose(A_num, arrays["A"], rtol=1e-12, atol=1e-12)
    lbg = qp.pack(fq, ctx)[1]
    fin = np.isfinite(lbg)
    assert np.allclose(arrays["lbA"][fin], (lbg - g0)[fin], rtol=1e-12, atol=1e-9)


def _kkt(H, c, A, lbA, ubA, lbx, ubx, x, act_tol=1e-7):
    """Largest stationarity residual with multipliers fitted on the active set by least
    squares, their worst wrong sign, and the worst bound violation: the optimality
    conditions of min 1/2 x'Hx + c'x s.t. lbA <= Ax <= ubA, lbx <= x <= ubx."""
    nv = len(x)
    C = np.vstack([np.eye(nv), A])
    lo, hi = np.concatenate([lbx, lbA]), np.concatenate([ubx, ubA])
    r = C @ x
    scale = act_tol * (1.0 + np.abs(np.where(np.isfinite(lo), lo, 0.0)))
    at_lo = np.isfinite(lo) & (r - lo <= scale)
    at_hi = np.isfinite(hi) & (hi - r <= scale)
    eq = at_lo & at_hi
    act = at_lo | at_hi
    grad = H @ x + c
    # grad + C_act' mu = 0: mu <= 0 at a lower bound, >= 0 at an upper one, free for an equality
    mu, *_ = np.linalg.lstsq(C[act].T, -grad, rcond=None)
    stationarity = float(np.abs(grad + C[act].T @ mu).max()) / (1.0 + float(np.abs(grad).max()))
    sign = np.where(eq[act], 0.0, np.where(at_lo[act], np.maximum(mu, 0.0), np.maximum(-mu, 0.0)))
    wrong_sign = float(sign.max(initial=0.0)) / (1.0 + float(np.abs(mu).max(initial=0.0)))
    with np.errstate(invalid="ignore"):
        viol = float(np.nanmax(np.concatenate([np.maximum(lo - r, 0.0), np.maximum(r - hi, 0.0)])))
    return stationarity, wrong_sign, viol, int(act.sum())


@pytest.mark.parametrize("solver", ["daqp", "qpoases"])
def test_the_direct_solvers_answer_is_the_qps_optimum(rig, frame, solver):
    fq, ctx = frame
    qp = BalanceQP(rig, BalanceParams(), solver=solver)
    res = qp.solve(fq, ctx)
    assert res.success
    arr = {k: getattr(qp, k) for k in ("H", "c", "A", "lbA", "ubA")}
    stat, wrong, viol, n_act = _kkt(arr["H"], arr["c"], arr["A"], arr["lbA"], arr["ubA"], qp.lbx_qp, qp.ubx_qp,
                                    res.qdd)
    assert n_act > qp.describe()["rows_by_piece"]["feet_fixed"]  # more than the equalities bind
    assert stat < 1e-8, stat
    assert wrong < 1e-8, wrong
    assert viol < 1e-6, viol
    # the numpy residual check of the result agrees: every row within its tolerance
    assert res.residual_max <= 1.0 and res.violated is None


def test_daqp_and_qpoases_agree_on_the_same_arrays(rig, frame):
    fq, ctx = frame
    qp = BalanceQP(rig, BalanceParams(), solver="daqp")
    qp.qp_arrays(fq, ctx)
    args = (qp.H, qp.c, qp.A, qp.lbA, qp.ubA, qp.lbx_qp, qp.ubx_qp, np.zeros(rig.nv))
    xa, oka, _ = make_solver("daqp", rig.nv, qp.n_rows).solve(*args)
    xb, okb, _ = make_solver("qpoases", rig.nv, qp.n_rows).solve(*args)
    assert oka and okb
    assert np.abs(xa - xb).max() < 1e-7 * (1.0 + np.abs(xb).max())


def _small_function(k: float):
    """A function of its own for each test (a library is loaded once per process)."""
    z = ca.SX.sym("z", 5)
    return ca.Function("animtool_test_f", [z], [ca.vertcat(z[0] * z[1] + ca.sin(z[2]), z[3] / (k + z[4] ** 2),
                                                           ca.exp(z[4]) - z[0])])


def test_the_compile_cache_is_reused(tmp_path, monkeypatch):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("ANIMTOOL_CACHE_DIR", str(tmp_path))
    n0 = len(compiled.COMPILES)
    f1 = DenseFunction(_small_function(1.0))
    assert len(compiled.COMPILES) == n0 + 1 and not f1.compiled  # compiling in the background
    f1.z[:] = [0.3, -1.2, 0.7, 2.0, -0.4]
    unc = f1().copy()  # CasADi's evaluator meanwhile
    assert f1.wait(), f1.error
    assert np.allclose(f1(), unc, rtol=0.0, atol=1e-15)
    lib = f1.path
    mtime = lib.stat().st_mtime_ns
    f2 = DenseFunction(_small_function(1.0))  # the same function built again
    assert f2.compiled and f2.path == lib
    assert len(compiled.COMPILES) == n0 + 1 and lib.stat().st_mtime_ns == mtime
    assert sorted(p.name for p in tmp_path.iterdir()) == [lib.name]  # no build folder or lock left


def test_the_balance_qp_loads_its_compiled_data_from_the_cache(rig):
    first = BalanceQP(rig, BalanceParams(), solver="daqp")
    if not first.data.wait():
        pytest.skip(f"no compiled path here: {first.data.error}")
    n = len(compiled.COMPILES)
    again = BalanceQP(rig, BalanceParams(), solver="daqp")
    assert again.data.compiled and again.data.key == first.data.key
    assert len(compiled.COMPILES) == n


def test_without_a_compiler_the_casadi_evaluator_gives_the_numbers(tmp_path, monkeypatch):
    monkeypatch.setenv("ANIMTOOL_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compiled, "compiler", lambda: None)
    f = DenseFunction(_small_function(2.0))
    assert not f.compiled and not f.wait() and "compiler" in f.error
    f.z[:] = [0.3, -1.2, 0.7, 2.0, -0.4]
    z = f.z
    assert np.allclose(f(), [z[0] * z[1] + np.sin(z[2]), z[3] / (2 + z[4] ** 2), np.exp(z[4]) - z[0]],
                       rtol=1e-15, atol=1e-15)
    assert not any(tmp_path.iterdir())


def test_a_failing_compile_falls_back_silently(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ANIMTOOL_CACHE_DIR", str(tmp_path))
    bad = tmp_path / "cc"
    bad.write_text("#!/bin/sh\necho 'broken compiler' >&2\nexit 1\n")
    bad.chmod(0o755)
    monkeypatch.setattr(compiled, "compiler", lambda: str(bad))
    f = DenseFunction(_small_function(3.0))
    f.z[:] = 1.0
    assert not f.wait() and "broken compiler" in f.error
    assert np.isfinite(f()).all()
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_a_damaged_library_is_not_used_and_is_compiled_again(tmp_path, monkeypatch):
    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("ANIMTOOL_CACHE_DIR", str(tmp_path))
    fun = _small_function(4.0)
    probe = DenseFunction(fun, compile=False)
    probe.path.parent.mkdir(parents=True, exist_ok=True)
    probe.path.write_bytes(b"not a shared library")
    f = DenseFunction(fun)
    assert not f.compiled and "OSError" in f.error and not probe.path.exists()
    f.z[:] = 0.5
    assert np.isfinite(f()).all()
    again = DenseFunction(fun)  # compiles it anew
    assert again.wait() and again.path.exists()

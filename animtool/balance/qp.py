"""The planted-feet balance QP: built once with CasADi, evaluated as compiled code per step.

``BalanceQP(rig, params, solver)`` sums the pieces of :mod:`animtool.balance.pieces`
symbolically, once; their parameters are the per-step matrices (the QP's structure is
fixed, only numbers change). ``solve(fq, ctx)`` packs one step's parameters and bounds
into a preallocated vector, evaluates the dense QP from it in one call of a compiled
CasADi function (:mod:`animtool.balance.compiled`), calls the solver directly on those
arrays (:mod:`animtool.balance.solvers`; DAQP by default) and decides feasibility from
the solver status AND an independent residual check of every row against its bounds on
the same arrays; it returns a :class:`BalanceResult`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import PresetError, SolverError, choices
from .compiled import DenseFunction
from .frame import FrameQuantities, signed_distance_inside
from .solvers import make_solver
from .params import BalanceParams
from .pieces import Context, Cost, Piece, Rows, Symbols, centroidal_fill, default_pieces, joint_accel_bounds

SOLVERS = ("qpoases", "daqp", "ipopt", "osqp")


@dataclass
class BalanceResult:
    """One step's solution.

    Attributes:
        status: ``solved``, ``infeasible`` (no planted solution: a step is needed) or
            ``failed`` (the solver broke down; treated as infeasible by the caller).
        qdd: (nv,) accelerations (the last iterate when not solved).
        zmp_m: (3,) ZMP on the floor from the solution's ground wrench [m].
        zmp_margin_m: signed distance of the ZMP inside the real (unshrunk) support [m].
        ground_force_N: (3,) ground reaction force.
        com_acc_mps2: (3,) CoM acceleration.
        residual_max: largest bound violation over all rows, in units of each row's tol.
        violated: the piece with the largest violation (``None`` when feasible).
        solver_status: the solver's own return status string.
        solve_time_s: wall time of the solver call [s].
    """

    status: str
    qdd: np.ndarray
    zmp_m: np.ndarray
    zmp_margin_m: float
    ground_force_N: np.ndarray
    com_acc_mps2: np.ndarray
    residual_max: float
    violated: str | None
    solver_status: str
    solve_time_s: float
    objective: float = math.nan
    residuals: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "solved"


class BalanceQP:
    """Mode 1 QP over qdd. Build once per clip (``reset`` drops the solver's warm start).

    The pieces' costs and rows are summed once, symbolically, and turned into one
    function of the packed step data ``z = [p, lbg, ubg, lbx, ubx]`` (parameters, row
    bounds, variable bounds) whose output holds the dense QP

        min 1/2 x' H x + c' x + f0   s.t.  lbA <= A x <= ubA,  lbx <= x <= ubx

    (``A = dg/dx``, ``lbA = lbg - g(0)``) plus the ground wrench and CoM acceleration as
    linear maps of ``x``. That function runs as compiled C where a compiler is present
    (:class:`~animtool.balance.compiled.DenseFunction`, cached across runs), else through
    CasADi. The solver is called directly on those arrays, and the residual check,
    objective and wrench are computed from the same arrays with numpy.
    """

    def __init__(self, rig, params: BalanceParams, solver: str = "daqp", n_feet: int | None = None,
                 pieces: list[Piece] | None = None, compile: bool = True):
        import casadi as ca

        if solver not in SOLVERS:
            raise SolverError(f"unknown solver {solver!r}; valid: {choices(SOLVERS)}")
        self.ca = ca
        self.rig = rig
        self.params = params
        self.solver_name = solver
        n_feet = len(rig.feet) if n_feet is None else n_feet
        self.pieces = pieces if pieces is not None else default_pieces(rig, params, n_feet)
        S = Symbols(rig, ca)
        self.S = S
        f = 0
        g_rows = []
        self.row_slices: list[tuple[Piece, slice, float]] = []
        n = 0
        for piece in self.pieces:
            out = piece.build(S)
            if isinstance(out, Cost):
                f = f + out.expr
            elif isinstance(out, Rows):
                g_rows.append(out.expr)
                self.row_slices.append((piece, slice(n, n + out.n), out.tol))
                n += out.n
            else:  # pragma: no cover
                raise TypeError(f"{piece.name}.build returned {type(out).__name__}")
        self.n_rows = n
        # per row: its piece's tolerance; where each piece's rows start (the residual check)
        self._row_tol = np.concatenate([np.full(sl.stop - sl.start, tol) for _, sl, tol in self.row_slices]) \
            if self.row_slices else np.zeros(0)
        self._row_starts = np.array([sl.start for _, sl, _ in self.row_slices], dtype=int)
        self.p_sym = ca.vertcat(*[ca.vec(sym) for _, _, sym in S.params])
        self.g_sym = ca.vertcat(*g_rows)
        self.f_sym = f
        self._p_layout = [(name, shape) for name, shape, _ in S.params]
        self.n_params = int(self.p_sym.numel())
        # numeric evaluators of the symbols themselves (tests, tools; the step uses the arrays)
        self._g_fun = ca.Function("g", [S.x, self.p_sym], [self.g_sym])
        self._aux = ca.Function("aux", [S.x, self.p_sym], [S.F, S.M, S.cdd])
        self._build_data(compile)
        self._views()
        self._fill_pieces = [(piece, next((sl for p, sl, _ in self.row_slices if p is piece), None))
                             for piece in self.pieces]
        self._filled_once = False
        self._solver = make_solver(solver, S.nv, self.n_rows)
        self._x_prev = np.zeros(S.nv)
        # per-joint speed bounds (velocity indices, limits); an unknown joint is a RigError
        iv_lim, v_lim = [], []
        for name, vmax in params.joint_speed_limits_rad_s.items():
            seg = rig.segment(name)
            if seg.is_root:
                raise PresetError(f"balance.joint_speed_limits_rad_s: {name} is the root, not a joint; joints: "
                                  f"{', '.join(j.name for j in rig.joints)}")
            if math.isfinite(float(vmax)):
                iv_lim += list(range(seg.idx_v, seg.idx_v + seg.nq))
                v_lim += [float(vmax)] * seg.nq
        w_root = float(params.root_angular_speed_rad_s)
        if math.isfinite(w_root):  # the free-flyer's angular velocity (its own axes): v[3:6]
            iv_lim += [3, 4, 5]
            v_lim += [w_root] * 3
        self._speed_iv = np.array(iv_lim, dtype=int)
        self._speed_lim = np.array(v_lim, dtype=float)
        self._joint_iq = np.concatenate([np.arange(s.idx_q, s.idx_q + s.nq) for s in rig.joints])
        self._joint_iv = np.concatenate([np.arange(s.idx_v, s.idx_v + s.nq) for s in rig.joints])
        self.lbx = np.full(S.nv, -np.inf)
        self.ubx = np.full(S.nv, np.inf)

    # ------------------------------------------------------------------ building
    def _build_data(self, compile: bool) -> None:
        """The QP's arrays as one function of the packed step data (see the class docstring).

        The function is identified by the pieces' own expressions (cost, rows, wrench) and
        the source of :meth:`_data_function` that derives the arrays from them: with its
        library in the cache the derivatives are never formed here."""
        import inspect

        ca, S = self.ca, self.S
        nv, nr = S.nv, self.n_rows
        source = ca.Function("animtool_qp_source", [S.x, self.p_sym], [self.f_sym, self.g_sym, S.F, S.M, S.cdd])
        try:
            derivation = inspect.getsource(BalanceQP._data_function)
        except OSError:  # no source shipped: its byte code, constants and names
            code = BalanceQP._data_function.__code__
            derivation = f"{code.co_code.hex()} {code.co_consts!r} {code.co_names!r}"
        identity = (source.serialize() + derivation).encode()
        n_in = self.n_params + 2 * nr + 2 * nv
        n_out = nv * nv + nv + (nr + 9) * nv + (nr + 9) + 2 * nr + 2 * nv + 1
        self.data = DenseFunction(self._data_function, compile=compile,
                                  spec=("animtool_qp_data", n_in, n_out, identity))

    def _data_function(self):
        """``z = [p, lbg, ubg, lbx, ubx]`` -> ``[vec(H'), c, vec(J'), r0, lbA, ubA, lbx, ubx, f0]``
        with ``J``, ``r0`` the linear map of the rows then F, M, cdd (``lin = J x + r0``)."""
        ca, S = self.ca, self.S
        x, nv, nr = S.x, S.nv, self.n_rows
        lbg, ubg = ca.SX.sym("lbg", nr), ca.SX.sym("ubg", nr)
        lbx, ubx = ca.SX.sym("lbx", nv), ca.SX.sym("ubx", nv)
        x0 = ca.DM.zeros(nv)
        f = ca.SX(self.f_sym)
        H = ca.hessian(f, x)[0]
        c = ca.substitute(ca.gradient(f, x), x, x0)
        f0 = ca.substitute(f, x, x0)
        lin = ca.vertcat(self.g_sym, S.F, S.M, S.cdd)  # rows, then the wrench and cdd: all linear in x
        J = ca.jacobian(lin, x)
        if ca.depends_on(H, x) or ca.depends_on(J, x):
            raise SolverError("the balance pieces do not form a QP (a cost above quadratic or a nonlinear row)")
        r0 = ca.substitute(lin, x, x0)
        b0 = r0[:nr]
        out = ca.vertcat(ca.vec(ca.densify(H).T), c, ca.vec(ca.densify(J).T), r0, lbg - b0, ubg - b0,
                         lbx, ubx, f0)
        z = ca.vertcat(self.p_sym, lbg, ubg, lbx, ubx)
        return ca.Function("animtool_qp_data", [z], [ca.densify(out)])

    def _views(self) -> None:
        """Views on the packed input and on the output (fixed arrays: their addresses never change)."""
        S = self.S
        nv, nr = S.nv, self.n_rows
        zb, ob = self.data.z, self.data.out
        # views on the input: each parameter block (column-major, as ca.vec lays it), the bounds
        self._p_views = {}
        o = 0
        for name, (r, k) in self._p_layout:
            self._p_views[name] = zb[o:o + r * k].reshape(k, r).T if k > 1 else zb[o:o + r]
            o += r * k
        self._z_p = zb[:o]
        self._z_lbg, self._z_ubg = zb[o:o + nr], zb[o + nr:o + 2 * nr]
        self._z_lbx, self._z_ubx = zb[o + 2 * nr:o + 2 * nr + nv], zb[o + 2 * nr + nv:o + 2 * nr + 2 * nv]
        # views on the output
        nl = nr + 9
        k = 0

        def take(size, shape=None):
            nonlocal k
            v = ob[k:k + size]
            k += size
            return v.reshape(shape) if shape else v

        self.H = take(nv * nv, (nv, nv))
        self.c = take(nv)
        self._J = take(nl * nv, (nl, nv))
        self._r0 = take(nl)
        self.lbA, self.ubA = take(nr), take(nr)
        self.lbx_qp, self.ubx_qp = take(nv), take(nv)
        self._f0 = take(1)
        self.A = self._J[:nr]

    def reset(self) -> None:
        """Drop the solver's internal state (qpOASES hot-starts from its last working
        set; after an infeasible solve that state misleads the next problem)."""
        self._solver.reset()
        self._x_prev = np.zeros(self.S.nv)

    def describe(self) -> dict:
        """The built problem, inspectable without solving."""
        return {"solver": self.solver_name, "variables": self.S.nv, "rows": self.n_rows,
                "parameters": self.n_params,
                "pieces": [p.name for p in self.pieces],
                "rows_by_piece": {p.name: s.stop - s.start for p, s, _ in self.row_slices}}

    # ------------------------------------------------------------------ solving
    def _pack_into(self, fq: FrameQuantities, ctx: Context) -> None:
        """Fill the packed step data (parameters, row bounds, variable bounds) in place."""
        views = self._p_views
        filled = set() if not self._filled_once else None
        for name, value in centroidal_fill(fq).items():
            self._put(name, value, views, filled)
        for piece, sl in self._fill_pieces:
            fill = piece.fill(fq, ctx)
            for name, value in fill.params.items():
                self._put(name, value, views, filled)
            if sl is not None:
                self._z_lbg[sl] = fill.lb
                self._z_ubg[sl] = fill.ub
        if filled is not None:
            missing = [name for name in views if name not in filled]
            if missing:
                raise ValueError(f"parameters never filled: {', '.join(missing)}")
            self._filled_once = True
        lbx, ubx = self.variable_bounds(fq, ctx)
        self._z_lbx[:] = lbx
        self._z_ubx[:] = ubx

    @staticmethod
    def _put(name, value, views, filled) -> None:
        view = views[name]
        shape = np.shape(value)
        if shape != view.shape:
            if int(np.prod(shape)) != view.size:
                raise ValueError(f"parameter {name}: expected {view.shape}, got {shape}")
            value = np.reshape(value, view.shape)
        view[...] = value
        if filled is not None:
            filled.add(name)

    def pack(self, fq: FrameQuantities, ctx: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Parameter vector, row bounds and variable bounds for one step (copies)."""
        self._pack_into(fq, ctx)
        return (self._z_p.copy(), self._z_lbg.copy(), self._z_ubg.copy(), self._z_lbx.copy(),
                self._z_ubx.copy())

    def qp_arrays(self, fq: FrameQuantities, ctx: Context) -> dict[str, np.ndarray]:
        """The dense QP of one step (copies): H, c, A, lbA, ubA, lbx, ubx (see the class docstring)."""
        self._pack_into(fq, ctx)
        self.data()
        return {"H": self.H.copy(), "c": self.c.copy(), "A": self.A.copy(), "lbA": self.lbA.copy(),
                "ubA": self.ubA.copy(), "lbx": self.lbx_qp.copy(), "ubx": self.ubx_qp.copy()}

    def variable_bounds(self, fq: FrameQuantities, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        """Joint accelerations that keep every joint within its range (braking bound)."""
        rig = self.rig
        lbx = np.full(rig.nv, -np.inf)
        ubx = np.full(rig.nv, np.inf)
        iq, iv = self._joint_iq, self._joint_iv
        lb, ub = joint_accel_bounds(fq.q[iq], fq.v[iv], rig.lower_q[iq], rig.upper_q[iq],
                                    ctx.params.joint_brake_rad_s2, ctx.dt_s,
                                    approach_s=ctx.params.joint_limit_approach_s)
        amax = ctx.params.max_joint_accel_rad_s2
        if math.isfinite(amax):  # human joint accelerations (kept within the range bounds)
            lb2, ub2 = np.maximum(lb, -amax), np.minimum(ub, amax)
            ok = lb2 <= ub2
            lb, ub = np.where(ok, lb2, lb), np.where(ok, ub2, ub)
        vmax = ctx.params.max_joint_speed_rad_s
        if math.isfinite(vmax):  # joint speeds stay human: |v + a dt| <= vmax (braking back if above)
            ub = np.minimum(ub, (vmax - fq.v[iv]) / ctx.dt_s)
            lb = np.maximum(lb, (-vmax - fq.v[iv]) / ctx.dt_s)
            bad = lb > ub
            lb, ub = np.where(bad, np.minimum(lb, ub), lb), np.where(bad, np.maximum(lb, ub), ub)
        lbx[iv], ubx[iv] = lb, ub
        if self._speed_iv.size:  # per-joint top speeds: |v + a dt| <= limit (braking back if above)
            k, vm = self._speed_iv, self._speed_lim
            ub_s = np.minimum(ubx[k], (vm - fq.v[k]) / ctx.dt_s)
            lb_s = np.maximum(lbx[k], (-vm - fq.v[k]) / ctx.dt_s)
            bad = lb_s > ub_s
            lbx[k] = np.where(bad, np.minimum(lb_s, ub_s), lb_s)
            ubx[k] = np.where(bad, np.maximum(lb_s, ub_s), ub_s)
        return lbx, ubx

    def solve(self, fq: FrameQuantities, ctx: Context) -> BalanceResult:
        self._pack_into(fq, ctx)
        self.data()
        lbx, ubx = self.lbx_qp, self.ubx_qp
        t0 = time.perf_counter()
        x, ok_status, status_str = self._solver.solve(self.H, self.c, self.A, self.lbA, self.ubA, lbx, ubx,
                                                      self._x_prev)
        dt = time.perf_counter() - t0
        n = self.n_rows
        lin = self._J @ x + self._r0  # the rows at x, then F, M, cdd
        g, F, M, cdd = lin[:n], lin[n:n + 3], lin[n + 3:n + 6], lin[n + 6:n + 9]
        f_val = float(0.5 * x @ (self.H @ x) + self.c @ x + self._f0[0])
        res = self.check(x, None, self._z_lbg, self._z_ubg, lbx, ubx, g=g)
        feasible = ok_status and res["max"] <= 1.0 and np.all(np.isfinite(x))
        zmp = zmp_from_wrench(fq.com_m, F, M)
        margin = signed_distance_inside(fq.edges, zmp[:2]) if len(fq.edges) else -math.inf
        violated = None if feasible else res["worst"]
        if feasible and ctx.params.require_com_over_support and len(fq.edges):
            if signed_distance_inside(fq.edges, fq.com_m[:2]) < 0.0:
                feasible, violated = False, "com_over_support"
        if feasible and ctx.params.require_capture_point_in_support and ctx.capture_check and len(fq.edges):
            xi = capture_point(fq.com_m, fq.vcom_mps)
            if signed_distance_inside(fq.edges, xi) < ctx.params.capture_point_margin_m:
                feasible, violated = False, "capture_point_in_support"
        if feasible:
            self._x_prev = x
            status = "solved"
        else:
            status = "infeasible" if np.all(np.isfinite(x)) else "failed"
        return BalanceResult(status=status, qdd=x, zmp_m=zmp, zmp_margin_m=margin, ground_force_N=F,
                             com_acc_mps2=cdd, residual_max=float(res["max"]),
                             violated=violated, solver_status=status_str,
                             solve_time_s=dt, objective=f_val, residuals=res["by_piece"])

    def check(self, x, p, lbg, ubg, lbx, ubx, g=None) -> dict:
        """Independent residual check: every row and bound, in units of its tolerance
        (``g``: the rows at ``x`` if already evaluated)."""
        if g is None:
            g = np.array(self._g_fun(x, p)).ravel()
        # vectorised over all rows (same figures as a loop over the pieces)
        ref = np.where(np.isfinite(lbg), lbg, np.where(np.isfinite(ubg), ubg, 0.0))
        with np.errstate(invalid="ignore"):
            viol = np.maximum(np.maximum(lbg - g, g - ubg), 0.0) / (self._row_tol * (1.0 + np.abs(ref)))
        per = np.maximum.reduceat(viol, self._row_starts) if viol.size else np.zeros(0)
        by_piece = {piece.name: float(v) for (piece, _, _), v in zip(self.row_slices, per)}
        worst, worst_v = None, 0.0
        if per.size and float(per.max()) > 0.0:
            i = int(np.argmax(per))
            worst, worst_v = self.row_slices[i][0].name, float(per[i])
        tol_x = 1e-6 * (1.0 + np.abs(np.where(np.isfinite(lbx), lbx, 0.0)))
        vx = np.maximum(np.maximum(lbx - x, x - ubx), 0.0) / tol_x
        v = float(np.max(vx))
        by_piece["joint_limits"] = v
        if v > worst_v:
            worst, worst_v = "joint_limits", v
        return {"max": worst_v, "worst": worst, "by_piece": by_piece}


def capture_point(com_m: np.ndarray, vcom_mps: np.ndarray, g_mps2: float = 9.81) -> np.ndarray:
    """The linear pendulum's capture point on the floor [m] (x, y): ``c + c_dot / omega``,
    ``omega = sqrt(g / c_z)``: where the ZMP would have to jump to bring the CoM to rest."""
    omega = math.sqrt(g_mps2 / max(float(com_m[2]), 0.1))
    return np.asarray(com_m[:2], dtype=float) + np.asarray(vcom_mps[:2], dtype=float) / omega


def zmp_from_wrench(com: np.ndarray, F: np.ndarray, M_com: np.ndarray) -> np.ndarray:
    """ZMP on the floor z = 0 from the ground force F [N] and its moment about the CoM [N m]
    (eqs. 5-6 in this frame): the point where the horizontal ground moment vanishes."""
    if F[2] <= 1e-9:
        return np.array([math.nan, math.nan, 0.0])
    px = com[0] - (M_com[1] + com[2] * F[0]) / F[2]
    py = com[1] + (M_com[0] - com[2] * F[1]) / F[2]
    return np.array([px, py, 0.0])

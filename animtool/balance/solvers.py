"""QP solvers called directly on one step's dense arrays.

Each solver takes ``min 1/2 x' H x + c' x  s.t.  lbA <= A x <= ubA, lbx <= x <= ubx``
(numpy arrays; ``-inf`` / ``inf`` for a free side; a row with ``lbA == ubA`` is an
equality) and the previous step's solution (a starting point for the solvers that take
one), and returns ``(x, success, status string)``. ``reset()`` drops any warm start.

* ``qpoases``: qpOASES through CasADi's ``conic`` interface on the fixed dense sparsity,
  hot-started from the previous step's working set (the QP changes little between
  4 ms steps, so a hot start takes a few active-set changes);
* ``daqp``: the ``daqp`` package's dual active-set solver where it is installed, else
  CasADi's DAQP plugin;
* ``osqp``: OSQP through ``conic`` (tight tolerances, polished);
* ``ipopt``: IPOPT through ``conic``'s NLP plugin (an interior point: slow, a reference).
"""

from __future__ import annotations

import numpy as np

from ..quiet import silence_stdout


class ConicSolver:
    """A CasADi ``conic`` (one plugin) on dense ``H`` (nv, nv) and ``A`` (nr, nv)."""

    def __init__(self, plugin: str, opts: dict, nv: int, nr: int):
        self.plugin, self.opts, self.nv, self.nr = plugin, opts, nv, nr
        self.reset()

    def reset(self) -> None:
        import casadi as ca

        sp = {"h": ca.Sparsity.dense(self.nv, self.nv), "a": ca.Sparsity.dense(self.nr, self.nv)}
        with silence_stdout():  # qpOASES prints its licence banner when an instance is created
            self.f = ca.conic("balance_qp", self.plugin, sp, dict(self.opts))
        self._fresh = True

    def solve(self, H, c, A, lbA, ubA, lbx, ubx, x_prev) -> tuple[np.ndarray, bool, str]:
        x0 = np.clip(x_prev, np.where(np.isfinite(lbx), lbx, -1e6), np.where(np.isfinite(ubx), ubx, 1e6))
        args = {"h": H, "g": c, "a": A, "lba": lbA, "uba": ubA, "lbx": lbx, "ubx": ubx, "x0": x0}
        if self._fresh:  # the first call may create the C solver's state (and print)
            with silence_stdout():
                sol = self.f.call(args)
            self._fresh = False
        else:
            sol = self.f.call(args)
        stats = self.f.stats()
        return np.asarray(sol["x"]).ravel(), bool(stats.get("success", False)), str(stats.get("return_status", ""))


class DaqpSolver:
    """The ``daqp`` package on the arrays (bounds first, then the rows; equality rows
    marked), cold-started: DAQP's dual active set needs no warm start on these QPs (a
    solve takes a few dozen iterations from the unconstrained minimum)."""

    INF = 1e30
    """DAQP's own infinity: a bound at or beyond it is absent."""

    def __init__(self, nv: int, nr: int):
        import daqp

        self.daqp = daqp
        self.nv = nv
        self._bu = np.empty(nv + nr)
        self._bl = np.empty(nv + nr)
        self._sense = np.zeros(nv + nr, dtype=np.int32)

    def reset(self) -> None:
        pass

    def solve(self, H, c, A, lbA, ubA, lbx, ubx, x_prev) -> tuple[np.ndarray, bool, str]:
        nv = self.nv
        bu, bl, sense = self._bu, self._bl, self._sense
        np.minimum(ubx, self.INF, out=bu[:nv])
        np.minimum(ubA, self.INF, out=bu[nv:])
        np.maximum(lbx, -self.INF, out=bl[:nv])
        np.maximum(lbA, -self.INF, out=bl[nv:])
        sense[:] = 0
        sense[bu == bl] = 5  # equality
        x, _, flag, _ = self.daqp.solve(H, c, A, bu, bl, sense)
        return np.asarray(x), flag in (1, 2), DAQP_STATUS.get(flag, f"exitflag {flag}")


DAQP_STATUS = {1: "OPTIMAL", 2: "SOFT_OPTIMAL", -1: "INFEASIBLE", -2: "CYCLING", -3: "UNBOUNDED",
               -4: "ITERLIMIT", -5: "NONCONVEX", -6: "OVERDETERMINED_INITIAL"}


def make_solver(name: str, nv: int, nr: int):
    """The solver called ``name`` for QPs of ``nv`` variables and ``nr`` rows."""
    if name == "qpoases":
        return ConicSolver("qpoases", {"printLevel": "none", "error_on_fail": False, "sparse": False,
                                       "enableRegularisation": True}, nv, nr)
    if name == "daqp":
        try:
            return DaqpSolver(nv, nr)
        except ImportError:
            return ConicSolver("daqp", {"error_on_fail": False}, nv, nr)
    if name == "osqp":
        return ConicSolver("osqp", {"error_on_fail": False,
                                    "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                                             "max_iter": 20000, "polish": True}}, nv, nr)
    if name == "ipopt":
        return ConicSolver("nlpsol", {"error_on_fail": False, "nlpsol": "ipopt",
                                      "nlpsol_options": {"print_time": False,
                                                         "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                                                   "max_iter": 500}}}, nv, nr)
    raise ValueError(f"unknown solver {name!r}")

"""IPOPT through CasADi for least squares, and IPOPT's status turned into SolverError.

Both estimators minimise ``0.5 |r(z)|^2`` under bounds, r the (scaled) residuals (for the drive
with the regulariser appended). The residual r(z) and its Jacobian J come from Python functions
(forward runs and sensitivities of the model); IPOPT gets them through CasADi callbacks: the
objective, its gradient ``J^T r`` and the Gauss-Newton Hessian ``J^T J`` (optionally damped), the
Jacobian evaluated once per iterate and cached.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from neuromech.errors import SolverError

#: IPOPT statuses accepted as a solution.
ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: The estimators' objectives are NRMSE^2 / 2 (~1e-6 .. 1e-3): scaled so that IPOPT's absolute
#: tolerances mean something (an objective of 0.5 at a 1 % NRMSE).
OBJ_SCALE = 1e4

IPOPT_DEFAULTS = {
    "ipopt.obj_scaling_factor": OBJ_SCALE,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.max_iter": 200,
    "ipopt.tol": 1e-8,
    "ipopt.acceptable_tol": 1e-5,
    "ipopt.acceptable_iter": 5,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.linear_solver": "mumps",
}


#: Barrier settings for a start close to the solution (the estimators start from a simulated,
#: feasible trajectory): a small initial barrier keeps knots at their bounds (E = 0 at rest).
WARM = {
    "ipopt.mu_init": 1e-6,
    "ipopt.bound_push": 1e-9,
    "ipopt.bound_frac": 1e-9,
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_bound_frac": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
}


#: Drive estimator: stop once the objective changes by less than 1e-3 (relative) over two
#: iterations at a nearly optimal point. Measured on GM_30 (0-36 s): 10 iterations instead of 26,
#: the drive moving by 0.16 % MVC RMS (1.5 % at most at one knot) against the 26-iteration point.
STOP = {
    "ipopt.tol": 1e-7,
    "ipopt.acceptable_tol": 1e-3,
    "ipopt.acceptable_iter": 2,
    "ipopt.acceptable_obj_change_tol": 1e-3,
}


def solve(solver: ca.Function, what: str, **kw) -> tuple[dict, dict]:
    """Call ``solver``; returns (solution as numpy arrays, stats). Raises SolverError carrying
    IPOPT's return status and the last iterate when IPOPT does not accept its point."""
    t0 = time.perf_counter()
    sol = solver(**kw)
    stats = dict(solver.stats())
    stats["wall_s"] = time.perf_counter() - t0
    out = {k: np.asarray(v.full()).ravel() for k, v in sol.items()}
    status = stats.get("return_status", "unknown")
    if status not in ACCEPTED or not np.all(np.isfinite(out["x"])):
        raise SolverError(f"{what}: IPOPT stopped after {stats.get('iter_count', '?')} iterations",
                          status=status, last_iterate=out["x"])
    return out, stats


# ----------------------------------------------------------------------------- small least squares

class _Cache:
    """(r, J) of the last point asked for: IPOPT asks for the gradient and the Hessian at the same
    iterate, both from one Jacobian. ``n_r``: residual-only evaluations (line-search trials)."""

    def __init__(self, r_fun, rj_fun):
        self.r_fun, self.rj_fun = r_fun, rj_fun
        self.z, self.r, self.J = None, None, None
        self.n_eval = self.n_r = 0

    def get(self, z):
        z = np.asarray(z, float).ravel()
        if self.z is None or not np.array_equal(z, self.z):
            self.r, self.J = self.rj_fun(z)
            self.z = z.copy()
            self.n_eval += 1
        return self.r, self.J

    def residual(self, z):
        z = np.asarray(z, float).ravel()
        if self.z is not None and np.array_equal(z, self.z):
            return self.r
        self.n_r += 1
        return self.r_fun(z)


class _GradF(ca.Callback):
    def __init__(self, name: str, cache: _Cache, n: int):
        ca.Callback.__init__(self)
        self.cache, self.n = cache, n
        self.construct(name, {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x", "p")[i]

    def get_name_out(self, i):
        return ("f", "grad_f_x")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1) if i == 0 else ca.Sparsity.dense(0, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1) if i == 0 else ca.Sparsity.dense(self.n, 1)

    def eval(self, arg):
        r, J = self.cache.get(arg[0])
        return [ca.DM(0.5 * float(r @ r)), ca.DM(J.T @ r)]


class _HessGN(ca.Callback):
    """lam_f (J^T J + delta I), delta = ``damping`` x the mean diagonal of J^T J: a Levenberg-
    Marquardt damping of the Hessian approximation only (the objective, hence the optimum, is
    unchanged), which bounds the steps along directions the data do not see. (A damping adapted
    to the line search, as in Levenberg-Marquardt, was tried: no fewer iterations.)
    """

    def __init__(self, name: str, cache: _Cache, n: int, damping: float = 0.0):
        ca.Callback.__init__(self)
        self.cache, self.n, self.damping = cache, n, damping
        self.construct(name, {})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("x", "p", "lam_f", "lam_g")[i]

    def get_name_out(self, i):
        return "triu_hess_gamma_x_x"

    def get_sparsity_in(self, i):
        return (ca.Sparsity.dense(self.n, 1), ca.Sparsity.dense(0, 1), ca.Sparsity.dense(1, 1),
                ca.Sparsity.dense(0, 1))[i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.upper(self.n)

    def eval(self, arg):
        _, J = self.cache.get(arg[0])
        H = J.T @ J
        if self.damping > 0:
            H[np.diag_indices_from(H)] += self.damping * max(float(np.mean(np.diag(H))), 1e-300)
        return [ca.triu(ca.DM(float(arg[2]) * H))]


class _Residual(ca.Callback):
    def __init__(self, name: str, cache: "_Cache", n: int, m: int):
        ca.Callback.__init__(self)
        self.cache, self.n, self.m = cache, n, m
        self.construct(name, {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        return [ca.DM(self.cache.residual(arg[0]))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _ResidualJacobian(name, self.cache, self.n, self.m, opts)
        return self._jac


class _ResidualJacobian(ca.Callback):
    """d r / d z of :class:`_Residual` (inputs z and the nominal output, as CasADi asks)."""

    def __init__(self, name: str, cache: "_Cache", n: int, m: int, opts: dict):
        ca.Callback.__init__(self)
        self.cache, self.n, self.m = cache, n, m
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1) if i == 0 else ca.Sparsity.dense(self.m, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, self.n)

    def eval(self, arg):
        return [ca.DM(self.cache.get(arg[0])[1])]


def callback_least_squares_solver(name: str, n: int, m: int, r_fun, rj_fun, options: dict | None = None,
                                  damping: float = 0.0):
    """IPOPT for min 0.5 |r(z)|^2 over n variables, m residuals (bounds at call time), with r(z) and
    (r, dr/dz)(z) given as Python functions (numpy in, numpy out): the residual, its gradient
    J^T r and the Gauss-Newton Hessian J^T J, the Jacobian computed once per iterate."""
    cache = _Cache(r_fun, rj_fun)
    rcb = _Residual(f"{name}_r", cache, n, m)
    grad = _GradF(f"{name}_grad", cache, n)
    hess = _HessGN(f"{name}_hess", cache, n, damping)
    z = ca.MX.sym("z", n)
    opts = dict(IPOPT_DEFAULTS)
    opts.update({"grad_f": grad, "hess_lag": hess})
    opts.update(options or {})
    solver = ca.nlpsol(name, "ipopt", {"x": z, "p": ca.MX.sym("p", 0), "f": 0.5 * ca.sumsqr(rcb(z))}, opts)
    solver._keep = (cache, rcb, grad, hess)  # the callbacks must outlive the solver's calls
    return solver

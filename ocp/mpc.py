"""Nonlinear model predictive control of the stimulation (the closed loop's controller): the next horizon's amplitudes.

One NLP of fixed structure is built once (:class:`Predictive`) and re-solved every update with new
parameters and a warm start:

    minimise  (1/H) sum_k ((y_k - r_k) / F_ref)^2                      tracking
            + w_smooth (1/H) sum_k ((u_k - u_{k-1}) / x_max)^2         smoothness (u_{-1}: the applied one)
            + w_amplitude (1/H) sum_k u_k / x_max                      least stimulation (fatigue, charge)
    over      0 <= u_k <= x_max, k = 0..H-1 (H = horizon / step)
    given     x0 (the estimator's state now), p = (theta, s), r_k (the target's step means)

y_k is the step's mean measured force predicted by :class:`ocp.control_model.ControlModel`
chained over the horizon (single shooting: the H amplitudes are the only variables, the model's
step function is expanded to SX). Gauss-Newton Hessian (:func:`gauss_newton`); CasADi's
``sqpmethod`` with qpOASES (default), retried once by IPOPT when it fails (:class:`SolverChain`),
or IPOPT alone; every solve is bounded by iteration caps only, never by wall time, so a run does
not depend on the machine's load; the status of every solve is returned, never hidden
(docs/ocp.md has the measured times of both).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .control_model import ControlModel

#: The NMPC's optimality tolerance (the objective is O(1e-3..1): tracking errors of ~1 % of the peak)
TOL = 1e-8
#: Statuses that count as a solve (IPOPT's and sqpmethod's names).
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass
class Solution:
    u: np.ndarray          # (H,) amplitudes (mA or us)
    y: np.ndarray          # (H,) predicted mean measured force per step (N)
    status: str
    success: bool
    wall_s: float
    iterations: int = 0


def gauss_newton(v, p, R, n_g: int = 0, triu: bool = True) -> ca.Function:
    """IPOPT's ``hess_lag`` for an objective sum(R(v)^2) + (terms linear in v), no constraint
    Hessian: 2 J^T J, J = dR/dv (the exact Hessian differentiates the model twice: ~6 ms per
    iteration on the quadriceps' 20-step horizon, against well under 1 ms for J^T J)."""
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n_g)
    Jr = ca.jacobian(R, v)
    H = lam_f * 2 * ca.mtimes(Jr.T, Jr)
    return ca.Function("gn_hess", [v, p, lam_f, lam_g], [ca.triu(H) if triu else H],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x" if triu else "hess_gamma_x_x"])


#: The NLP solver of the closed loop: "sqp" (CasADi's sqpmethod, Gauss-Newton Hessian, qpOASES for
#: the QPs, :data:`QPSOL`) or "ipopt" (interior point, same Hessian).
SOLVER = "sqp"


def least_squares_solver(name: str, v, p, f, R, max_iter: int, tol: float, warm: bool = False,
                         solver: str | None = None) -> ca.Function:
    """``nlpsol`` for min f(v; p) = sum(R^2) + (linear terms) over box bounds, Gauss-Newton Hessian.
    Bounded by ``max_iter`` alone: no wall-time limit (IPOPT's ``max_wall_time`` would make the
    result depend on the machine's load)."""
    solver = solver or SOLVER
    hess = gauss_newton(v, p, R, triu=solver == "ipopt")
    if solver == "ipopt":
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
                "ipopt.tol": tol, "hess_lag": hess}
        if warm:
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-3,
                         "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6})
        return ca.nlpsol(name, "ipopt", {"x": v, "p": p, "f": f}, opts)
    opts = {"qpsol": QPSOL, "qpsol_options": QPSOL_OPTIONS,
            "hess_lag": hess, "max_iter": int(max_iter), "print_header": False, "print_iteration": False,
            "print_status": False, "print_time": False, "tol_du": tol, "tol_pr": tol, "error_on_fail": False}
    return ca.nlpsol(name, "sqpmethod", {"x": v, "p": p, "f": f}, opts)


#: sqpmethod's QP solver: qpOASES (active set, dense; CasADi's own plugin). Not CasADi's ``qrqp``:
#: under valgrind, qrqp (CasADi 3.8.1, ``casadi_qrqp_dual_blocking``) wrote 8 bytes past the end of
#: the solver's work vector in an elbow closed loop whose QPs hit their bounds, which later aborted
#: the process (``munmap_chunk(): invalid pointer``) at a random place.
QPSOL = "qpoases"
QPSOL_OPTIONS = {"printLevel": "none", "error_on_fail": False}


#: IPOPT's iterations when it retries a failed sqpmethod solve, by default (``controller.retry_max_iter``;
#: the knee and elbow examples take 50: with qpOASES their sqpmethod solves stall more often on the
#: recruitment curve's foot, and 10 left some failed). With sqpmethod's ``max_iter`` (30 by
#: default, ``controller.max_iter``) the only bound of a solve: no wall-time limit, so the same
#: config and seed give the same run whatever the machine's load. Sized so that the worst case
#: (both of an update's solves at both caps) stays within the 0.5 s update period at this 2-core
#: machine's usual load (docs/ocp.md, "Why the solver"; the summary's ``worst_case_update_s``
#: estimates it for each run). The retry rescues a solve that sqpmethod nearly had; one that needs
#: more counts as failed (the previous plan or estimates kept).
FALLBACK_MAX_ITER = 10
#: IPOPT's statuses and sqpmethod's for a solve that ended at its iteration cap.
AT_CAP = ("Maximum_Iterations_Exceeded",)


def at_cap(status: str) -> int:
    """How many of a :class:`SolverChain` status's attempts ended at their iteration cap."""
    return sum(part.split(" (")[0] in AT_CAP for part in status.split(" -> "))


class SolverChain:
    """``nlpsol``s tried in turn until one succeeds: (sqp, then IPOPT) or IPOPT alone. ``__call__``
    returns (the output of the last one tried, status text, success, iterations in all).

    With ``sqp``, a solve that fails is retried once by IPOPT (warm-started, ``fallback_max_iter``
    iterations, default :data:`FALLBACK_MAX_ITER`): measured at an unreachable target (30 % of the
    fresh maximum), sqpmethod alone ended 11 of 120 NMPC solves at max_iter while the bound was
    active. The worst case of a solve is both caps' iterations: what the caller sizes to its update
    period."""

    def __init__(self, name: str, v, p, f, R, max_iter: int, tol: float, warm: bool, solver: str | None,
                 fallback_max_iter: int | None = None):
        solver = solver or SOLVER
        self.solvers = [(solver, least_squares_solver(name, v, p, f, R, max_iter, tol, warm, solver))]
        self.caps = {solver: int(max_iter)}
        if solver == "sqp":
            fb = FALLBACK_MAX_ITER if fallback_max_iter is None else fallback_max_iter
            self.solvers.append(("ipopt", least_squares_solver(name + "_fallback", v, p, f, R, fb, tol, warm,
                                                               "ipopt")))
            self.caps["ipopt"] = int(fb)
        #: the last call's attempts: (solver, iterations, wall s) each (measured, never used to stop one)
        self.attempts: list[tuple[str, int, float]] = []

    def __call__(self, **args):
        statuses, iters = [], 0
        self.attempts = []
        for name, sol in self.solvers:
            t0 = time.perf_counter()
            out = sol(**args)
            wall = time.perf_counter() - t0
            st = sol.stats()
            n = int(st.get("iter_count", 0))
            iters += n
            self.attempts.append((name, n, wall))
            statuses.append(st["return_status"] + (f" ({name})" if statuses else ""))
            if st["return_status"] in SUCCESS:
                return out, " -> ".join(statuses), True, iters
        return out, " -> ".join(statuses), False, iters


#: The fewest iterations of an attempt whose wall time per iteration :func:`cap_report` takes as
#: the solver's pace (when a solver has none that long, all of its attempts count).
PACE_MIN_ITER = 5


def cap_report(chains: dict, updates: list[dict], period_s: float) -> dict:
    """The summary's iteration-cap fields of a closed loop: per solver chain (``chains``: name ->
    :class:`SolverChain`; ``updates`` carry ``<name>_status`` and ``<name>_attempts``), the caps, the
    attempts that ended at a cap, the slowest wall time per iteration seen, and the worst case it
    gives (every cap's iterations at that pace, plus the slowest rest of an update) against the
    update period: an estimate of the slowest update the caps allow at this run's load; and the
    same at the median pace. Measured only: no solve is stopped by wall time."""
    out: dict = {"iteration_caps": {k: dict(c.caps) for k, c in chains.items()}}
    worst = worst_median = 0.0
    for k, c in chains.items():
        out[f"{k}_attempts_at_iteration_cap"] = sum(at_cap(u[f"{k}_status"]) for u in updates)
        attempts = [a for u in updates for a in u.get(f"{k}_attempts", ()) if a[1] > 0]
        pace, pace_median = {}, {}
        for name in c.caps:
            mine = [(n, wall) for who, n, wall in attempts if who == name]
            # the pace of long attempts (a short one's is mostly its call's overhead)
            long = [wall / n for n, wall in mine if n >= PACE_MIN_ITER] or [wall / n for n, wall in mine]
            if long:
                pace[name], pace_median[name] = max(long), float(np.median(long))
        out[f"{k}_iteration_time_max_s"] = pace
        out[f"{k}_iteration_time_median_s"] = pace_median
        out[f"{k}_iterations_max"] = {name: max((n for who, n, _ in attempts if who == name), default=0)
                                      for name in c.caps}
        # a solver the run never called (the retry, when nothing failed) at its chain's slowest pace
        worst += sum(cap * pace.get(name, max(pace.values(), default=0.0)) for name, cap in c.caps.items())
        worst_median += sum(cap * pace_median.get(name, max(pace_median.values(), default=0.0))
                            for name, cap in c.caps.items())
    rests = [u["solve_s"] - sum(u.get(f"{k}_s", 0.0) for k in chains) for u in updates]
    rest = max(max(rests, default=0.0), 0.0)
    out["worst_case_update_s"] = worst + rest
    out["worst_case_over_period"] = out["worst_case_update_s"] / period_s
    # the same at the median pace (and the median rest): what the caps allow at the run's usual speed
    out["worst_case_median_pace_s"] = worst_median + (max(float(np.median(rests)), 0.0) if rests else 0.0)
    out["worst_case_median_pace_over_period"] = out["worst_case_median_pace_s"] / period_s
    return out


class Predictive:
    """The NMPC's NLP for ``model`` over ``n_steps`` steps (built once)."""

    def __init__(self, model: ControlModel, n_steps: int, force_ref_N: float, w_smooth: float = 0.02,
                 w_amplitude: float = 1e-3, max_iter: int = 100, tol: float = TOL, solver: str | None = None,
                 retry_max_iter: int | None = None):
        self.model, self.H = model, int(n_steps)
        H, xm = self.H, model.x_max
        v = ca.SX.sym("v", H)                      # u / x_max
        x0 = ca.SX.sym("x0", model.n_states)
        p = ca.SX.sym("p", 2)
        r = ca.SX.sym("r", H)
        u_prev = ca.SX.sym("u_prev")
        _, Y = model.rollout(H).expand()(x0, (v * xm).T, p)
        Y = Y.T
        du = v - ca.vertcat(u_prev / xm, v[:-1])
        # least squares + a linear term: sum(R^2) + w_amplitude mean(v)
        R = ca.vertcat((Y - r) / (force_ref_N * np.sqrt(H)), np.sqrt(w_smooth / H) * du)
        J = ca.sumsqr(R) + w_amplitude * ca.sum1(v) / H
        self._pred = ca.Function("predict", [x0, v, p], [Y])
        P = ca.vertcat(x0, p, r, u_prev)
        self.solver = SolverChain("nmpc", v, P, J, R, max_iter, tol, True, solver, retry_max_iter)
        self._lam = None

    def solve(self, x0: np.ndarray, p: np.ndarray, r: np.ndarray, u_prev: float, guess_u: np.ndarray) -> Solution:
        xm = self.model.x_max
        P = np.concatenate([x0, p, r, [u_prev]])
        args = dict(x0=np.clip(guess_u / xm, 0.0, 1.0), p=P, lbx=0.0, ubx=1.0)
        if self._lam is not None:
            args["lam_x0"] = self._lam
        t0 = time.perf_counter()
        out, status, ok, iters = self.solver(**args)
        wall = time.perf_counter() - t0
        v = np.asarray(out["x"]).ravel()
        if ok:
            self._lam = np.asarray(out["lam_x"]).ravel()
        y = np.asarray(self._pred(x0, v, p)).ravel()
        return Solution(v * xm, y, status, ok, wall, iters)

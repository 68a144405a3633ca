"""Moving-horizon estimation of the muscle's state from its measured force (the closed loop's estimator).

Every update, over the last ``n_steps`` control steps (the window), with the applied amplitudes
u_k and the measured force averaged over each step y_k:

    minimise  sum_k mask_k ((y_k - yhat_k) / sigma_y)^2                       measurements
            + ((theta - theta_prior) / sigma_theta)^2 + ((s - s_prior) / sigma_s)^2
            + ((F_0 - F_0,prior) / sigma_F)^2                                  arrival cost
    over      F_0 >= 0 (the model force at the window's start), theta (gain), s (fatigue rate factor)

yhat_k: :class:`ocp.control_model.ControlModel` run over the window from (F_0, f_0(s)), with
f_0(s) = f_hist + J (s - s_prior): the groups' fatigue at the window's start, from the whole
applied history run with s_prior (``f_hist``) and its sensitivity to s (``J``, a finite
difference over the same history). So a fatigue-rate mismatch is seen through everything the
muscle did since the start, not only inside the window: theta is the gain a fresh muscle shows,
s the rate at which it then loses it. The priors are the previous update's estimates (a random
walk: sigma_theta, sigma_s per update); ``mask_k`` = 0 before t = 0 (early windows are padded).

IPOPT on 3 variables (Gauss-Newton Hessian, :func:`ocp.mpc.gauss_newton`); a failed solve keeps the previous estimates (the caller counts it).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .control_model import ControlModel
from .mpc import SolverChain

#: Optimality tolerance (the objective is a chi-square of ~1 per measurement: 20-40 in a window)
MHE_TOL = 1e-6


@dataclass
class Estimate:
    theta: float
    s: float
    F_start_N: float
    F_end_N: float
    status: str
    success: bool
    wall_s: float
    iterations: int = 0


class Estimator:
    """The MHE's NLP over ``n_steps`` steps of ``model`` (built once)."""

    def __init__(self, model: ControlModel, n_steps: int, force_ref_N: float, sigma_y_N: float,
                 sigma_theta: float = 0.03, sigma_s: float = 0.05, sigma_F: float = 0.05,
                 bounds_theta=(0.2, 3.0), bounds_s=(0.1, 10.0), max_iter: int = 100, solver: str | None = None,
                 retry_max_iter: int | None = None):
        self.model, self.N = model, int(n_steps)
        G, N = model.n_groups, self.N
        z = ca.SX.sym("z", 3)                           # F_0 / F_ref, theta, s
        f_hist = ca.SX.sym("f_hist", G)
        jac = ca.SX.sym("jac", G)
        prior = ca.SX.sym("prior", 3)                   # same layout as z
        y = ca.SX.sym("y", N)
        u = ca.SX.sym("u", N)
        mask = ca.SX.sym("mask", N)
        f0 = f_hist + jac * (z[2] - prior[2])
        X, Yh = model.rollout(N).expand()(ca.vertcat(z[0] * force_ref_N, f0), u.T, ca.vertcat(z[1], z[2]))
        R = ca.vertcat(mask * (Yh.T - y) / sigma_y_N, (z[1] - prior[1]) / sigma_theta,
                       (z[2] - prior[2]) / sigma_s, (z[0] - prior[0]) / sigma_F)
        J = ca.sumsqr(R)
        P = ca.vertcat(f_hist, jac, prior, y, u, mask)
        self._end = ca.Function("end", [z, f_hist, jac, prior, u], [X[0, -1]])
        self.force_ref_N = force_ref_N
        self.lbx = [0.0, bounds_theta[0], bounds_s[0]]
        self.ubx = [10.0, bounds_theta[1], bounds_s[1]]
        self.solver = SolverChain("mhe", z, P, J, R, max_iter, MHE_TOL, False, solver, retry_max_iter)

    def solve(self, f_hist: np.ndarray, jac: np.ndarray, prior: tuple[float, float, float], y: np.ndarray,
              u: np.ndarray, mask: np.ndarray) -> Estimate:
        """``prior`` = (F_0 N, theta, s); ``y``, ``u``, ``mask`` (n_steps,)."""
        Fr = self.force_ref_N
        pz = np.array([prior[0] / Fr, prior[1], prior[2]])
        P = np.concatenate([f_hist, jac, pz, y, u, mask])
        t0 = time.perf_counter()
        out, status, ok, iters = self.solver(x0=np.clip(pz, self.lbx, self.ubx), p=P, lbx=self.lbx, ubx=self.ubx)
        wall = time.perf_counter() - t0
        z = np.asarray(out["x"]).ravel() if ok else pz
        F_end = float(self._end(z, f_hist, jac, pz, u))
        return Estimate(float(z[1]), float(z[2]), float(z[0] * Fr), F_end, status, ok, wall, iters)

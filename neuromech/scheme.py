"""The fixed-step integration scheme, as small CasADi SX Functions built from :mod:`mechanics`.

One step of length dt, from t_n to t_{n+1}, Strang-split between the muscle (eps_c, eps_dot) and
the units (k_c,i, F_c,i):

1. ``muscle_pre``: half kick and half drift of the strain (Stormer-Verlet),
   eps_dot_h = eps_dot + dt/2 * eps_ddot(eps, eps_dot, F_c), eps_h = eps + dt/2 * eps_dot_h.
2. ``group_step``, for every unit (or lumped group), with the strain frozen at (eps_h, eps_dot_h):
   * calcium (eq 5): the six filter states decay exactly, ``c_j <- c_j exp(-lambda_j dt)``, plus the
     exact contribution of any spike arriving inside the step (``inj``);
   * activation (eq 6) averaged over the step: with u linear between u(t_n) and u(t_{n+1}), the
     fraction of the step with u >= U_c and the integral of alpha*u are exact, so a switch inside
     a step is placed to second order instead of being rounded to the grid;
   * eq 23 is linear in (k, F) with coefficients (r, s_k, s_F, c) frozen at their step averages:
     it is advanced by its exact solution (exponential integrator), stable for any r dt.
3. ``muscle_post``: half drift, half kick with F_c(t_{n+1}) (damping implicit), and eq 21 for the
   tendon force by the trapezoidal rule with dF_c/dt = (F_c(t_{n+1}) - F_c(t_n)) / dt.

The composition is symmetric, hence second order; tests/test_simulate.py measures it.
"""
from __future__ import annotations

import casadi as ca

from . import mechanics as mech

#: Per-group parameters, in this order (the kernel's parameter table columns).
GROUP_PARAMS = ("d0", "d1", "d2", "d3", "d4", "d5", "U_r", "R", "U_c", "k_max", "F_max", "relaxed_tol")
#: Muscle parameters (kernel input), in this order.
MUSCLE_PARAMS = ("k_s1", "lam", "m", "L_c0", "eps0", "a", "b", "omega_thr", "dt")
#: Muscle state, in this order: strain, strain rate, tendon force, its rate, muscle force F_c.
MUSCLE_STATE = ("eps", "eps_dot", "F_e", "F_e_dot", "F_c")


def _mp_from(mpv) -> tuple[mech.MechanicsParams, object]:
    d = dict(zip(MUSCLE_PARAMS, ca.vertsplit(mpv)))
    return mech.MechanicsParams(d["k_s1"], d["lam"], d["m"], d["L_c0"], d["eps0"], d["a"], d["b"],
                                d["omega_thr"]), d["dt"]


def _phi1(x):
    """(1 - exp(-x)) / x, accurate near 0."""
    return ca.if_else(x > 1e-4, (1.0 - ca.exp(-x)) / ca.fmax(x, 1e-300), 1.0 - x / 2.0 + x * x / 6.0)


def active_integral(u0, u1, U_c):
    """(fraction of the step with u >= U_c, step average of alpha*u), u linear over the step."""
    on0, on1 = u0 >= U_c, u1 >= U_c
    du = ca.fmax(ca.fabs(u1 - u0), 1e-300)
    frac = ca.if_else(ca.logic_and(on0, on1), 1.0,
                      ca.if_else(on1, (u1 - U_c) / du, ca.if_else(on0, (u0 - U_c) / du, 0.0)))
    # average of u over the active part times its length
    u_lo = ca.if_else(ca.logic_and(on0, on1), u0, ca.if_else(on1, U_c, u0))
    u_hi = ca.if_else(ca.logic_and(on0, on1), u1, ca.if_else(on1, u1, U_c))
    return frac, frac * 0.5 * (u_lo + u_hi)


def group_step_function(sw: mech.Switches = mech.EXACT) -> ca.Function:
    c = ca.SX.sym("c", 6)
    inj = ca.SX.sym("inj", 6)
    k = ca.SX.sym("k")
    F = ca.SX.sym("F")
    gp = ca.SX.sym("gp", len(GROUP_PARAMS))
    mid = ca.SX.sym("mid", 2)  # eps_h, eps_dot_h
    mpv = ca.SX.sym("mp", len(MUSCLE_PARAMS))
    g = dict(zip(GROUP_PARAMS, ca.vertsplit(gp)))
    mp, dt = _mp_from(mpv)
    decay = ca.vertcat(*[g[f"d{j}"] for j in range(6)])
    u0 = g["U_r"] + g["R"] * ca.sum1(c)
    c1 = c * decay + inj
    u1 = g["U_r"] + g["R"] * ca.sum1(c1)
    _, alpha_u = active_integral(u0, u1, g["U_c"])
    u_mean = 0.5 * (u0 + u1)
    r, s_k, s_F, cc = mech.unit_linear_form(u_mean, alpha_u, F, mid[0], mid[1], g["k_max"], g["F_max"], mp, sw)
    x = r * dt
    E = ca.exp(-x)
    dphi = dt * _phi1(x)
    k_inf = s_k / ca.fmax(r, 1e-12)
    k1 = E * k + s_k * dphi
    F1 = E * F + (s_F + cc * k_inf) * dphi + cc * (k - k_inf) * dt * E
    active1 = u1 >= g["U_c"]
    relaxed1 = ca.logic_and(u1 - g["U_r"] <= g["relaxed_tol"], ca.logic_not(active1))
    return ca.Function("group_step", [c, inj, k, F, gp, mid, mpv],
                       [c1, k1, F1, active1, relaxed1],
                       ["c", "inj", "k", "F", "gp", "mid", "mp"],
                       ["c1", "k1", "F1", "active1", "relaxed1"])


def muscle_pre_function() -> ca.Function:
    mus = ca.SX.sym("mus", len(MUSCLE_STATE))
    mpv = ca.SX.sym("mp", len(MUSCLE_PARAMS))
    mp, dt = _mp_from(mpv)
    eps, v, F_c = mus[0], mus[1], mus[4]
    v_h = v + 0.5 * dt * mech.strain_acceleration(eps, v, F_c, mp)
    eps_h = eps + 0.5 * dt * v_h
    return ca.Function("muscle_pre", [mus, mpv], [ca.vertcat(eps_h, v_h)], ["mus", "mp"], ["mid"])


def muscle_post_function() -> ca.Function:
    mus = ca.SX.sym("mus", len(MUSCLE_STATE))  # state at t_n
    mid = ca.SX.sym("mid", 2)
    F_c1 = ca.SX.sym("F_c1")
    mpv = ca.SX.sym("mp", len(MUSCLE_PARAMS))
    mp, dt = _mp_from(mpv)
    F_e, G, F_c0 = mus[2], mus[3], mus[4]
    eps_h, v_h = mid[0], mid[1]
    eps1 = eps_h + 0.5 * dt * v_h
    # half kick with the damping taken implicitly: v1 = v_h + dt/2 * eps_ddot(eps1, v1, F_c1)
    v1 = (v_h + 0.5 * dt * mech.strain_acceleration(eps1, 0.0, F_c1, mp)) / (1.0 + 0.5 * dt * mp.lam / mp.m)
    # eq 21 by the trapezoidal rule (linear, solved in closed form)
    F_c_dot = (F_c1 - F_c0) / dt
    acc0 = mech.tendon_acceleration(F_e, G, F_c0, F_c_dot, mp)
    acc1_pred = mech.tendon_acceleration(F_e + 0.5 * dt * G, 0.0, F_c1, F_c_dot, mp)
    G1 = (G + 0.5 * dt * (acc0 + acc1_pred)) / (1.0 + 0.5 * dt * mp.lam / mp.m + 0.25 * dt * dt * mp.k_s1 / mp.m)
    F_e1 = F_e + 0.5 * dt * (G + G1)
    return ca.Function("muscle_post", [mus, mid, F_c1, mpv], [ca.vertcat(eps1, v1, F_e1, G1, F_c1)],
                       ["mus", "mid", "F_c1", "mp"], ["mus1"])

"""Closed-loop FES on a joint: NMPC with moving-horizon estimation of a fatiguing muscle from the measured angle.

    loop = JointLoop(plant, control_model, target, JointLoopSettings(...), reach=design.reach)
    res = loop.run()                      # JointLoopResult
    res.to_csv("run.csv"); res.summary_to_json("run.json"); res.plot("run.png")

The experiment, as :mod:`ocp.closed_loop` on the isometric muscle, with the angle measured
instead of the force. The *plant* (:class:`JointPlant`) is the exact model on the skeleton
(:func:`neuromech.engine.joint.simulate_joint`, per-unit fatigue) with its own parameters (the
truth: F_max lower, fatigue faster than the controller believes) and Gaussian noise on the
measured angle. ``simulate_joint`` starts from rest, so the plant is re-run from t = 0 with the
whole applied history at every update (deterministic: the history decides the state); its cost
is the simulated muscle's, not the controller's, and is reported apart (``plant_time_total_s``).

The controller's model (:class:`JointControlModel`), one step per ``step_s`` (0.1 s):

* the muscle force F and the groups' fatigue: :class:`ocp.control_model.ControlModel` (eq 4's
  recruitment, fatigue per group, a first-order lag towards the fatigued plateau; isometric at
  the preset's rest length), its step's start, end and mean force giving F(t) inside the step
  (the quadratic through the start and the end with the step's mean);
* the angle: the muscle's torque theta F(t) k(q) R(q), k(q) the ratio of the exact model's static
  tendon force at angle q (:attr:`ocp.joint_design.JointDesign.reach`: the maximal stimulus held
  isometric at each angle of a grid, the rest length moved by the path's change) to the isometric
  plateau at the rest length (a quadratic in q fitted to the grid), R the path's moment arm;
  plus the skeleton's passive moment, into its forward dynamics
  (:class:`neuromech.model.skeleton.Skeleton`), ``sub_steps`` semi-implicit Euler steps per
  control step; the step's output is its mean angle.

State x = (F [N], f_1..f_G, q [rad], qdot [rad/s]); parameters p = (theta, s): the force gain and
the fatigue-rate factor (1 = nominal). Every ``update_period_s``:

1. MHE (:class:`JointEstimator`): over the last ``window_s`` of measured angle (mean per step) and
   applied intensities, fit F, q, qdot at the window's start, theta and s, with arrival costs on
   the previous estimates; the groups' fatigue at the window's start is the applied history run
   for the previous s plus its sensitivity to s (:class:`ocp.control_model.FatigueHistory`);
2. NMPC (:class:`JointPredictive`): over the next ``horizon_s``, minimise the mean squared angle
   error (relative to the target's range) + ``smoothness`` x the squared intensity change +
   ``least_stimulation`` x the mean intensity, 0 <= I <= i_max;
3. the first ``update_period_s`` of the plan is applied to the plant.

A failed solve does not stop the run: the shifted previous plan is applied (NMPC) or the previous
estimates kept (MHE), counted in the summary and said on stderr. Solve times (``solve_time_*``):
wall, everything the controller computes per update (the fatigue history, MHE, NMPC).
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from neuromech.engine.joint import JointMuscle, simulate_joint
from neuromech.errors import InputError, SolverError, check_int, finite_real
from neuromech.io.atomic import atomic_write_text
from neuromech.io.provenance import columns, plain, sidecar
from neuromech.io.result import finish_figure
from neuromech.io.spikes import SpikeTrains
from neuromech.io.table import TableResult
from neuromech.metrics import nrmse
from neuromech.model.anatomy import Muscle
from neuromech.model.fatigue import enabled as fatigue_enabled
from neuromech.model.recruitment import Stimulation
from neuromech.model.skeleton import Skeleton
from neuromech.parameters import TYPES, Parameters

from .closed_loop import LoopSettings, status_counts
from .control_model import ControlModel, FatigueHistory
from .joint_design import JointTarget
from .mpc import SolverChain, cap_report

#: Step of the finite difference of the fatigue history's sensitivity to s.
DS = 1e-3
#: The optimality tolerances: the estimator's objective is a chi-square of ~1 per measurement (30
#: in a 3 s window), the controller's O(1e-3..1); tighter ones (1e-6, 1e-8 as on the isometric
#: muscle) ended a fifth of the knee's sqpmethod solves at max_iter, with no better tracking.
MHE_TOL = 1e-4
NMPC_TOL = 1e-6
#: The floor of the angle's measurement sigma per step (rad): what the model gets wrong.
MODEL_SIGMA_RAD = math.radians(0.3)


def _sx(f: ca.Function) -> ca.Function:
    """An SX Function (biorbd's are MX: expanded once)."""
    return f if f.is_a("SXFunction") else f.expand()


@dataclass(frozen=True)
class JointLoopSettings(LoopSettings):
    """:class:`ocp.closed_loop.LoopSettings` on a joint: the angle's measurement noise
    (``noise_std_rad``, per output sample) and the skeleton's sub-steps per control step."""

    noise_std_rad: float = math.radians(1.0)
    sub_steps: int = 10
    sigma_q0_rad: float = math.radians(2.0)
    sigma_qdot0_rad_per_s: float = 0.5
    sigma_F: float = 0.1

    def check(self) -> None:
        super().check()
        if self.amplitude != "intensity":
            raise InputError("stimulation.amplitude", repr(self.amplitude), "intensity (on a joint)")
        if not (finite_real(self.noise_std_rad) and self.noise_std_rad >= 0):
            raise InputError("plant.noise_std_deg", f"{math.degrees(self.noise_std_rad)!r}", ">= 0 deg")
        check_int("controller.sub_steps", self.sub_steps, 1, 1000)


class JointControlModel:
    """The step ``(x, u, p) -> (x_next, q_mean)`` on the skeleton (module docstring) and its chains."""

    def __init__(self, force: ControlModel, skeleton: Skeleton, path: str, ratio_q_rad, ratio, sub_steps: int = 10):
        self.force, self.skeleton = force, skeleton
        self.x_max, self.step_s = force.x_max, force.step_s
        self.path_index = skeleton.muscle_names.index(path)
        self.ratio_coef = np.polyfit(np.asarray(ratio_q_rad, float), np.asarray(ratio, float),
                                     min(2, len(ratio_q_rad) - 1))
        G = force.n_groups
        self.n_states = 1 + G + 2
        x, u, p = ca.SX.sym("x", self.n_states), ca.SX.sym("u"), ca.SX.sym("p", 2)
        xm, ym = force.function()(x[:1 + G], u, ca.vertcat(1.0, p[1]))
        F0, F1, Fbar = x[0], xm[0], ym
        c = 6.0 * (Fbar - 0.5 * (F0 + F1))
        R_f, fd, pas = _sx(skeleton.moment_arm), _sx(skeleton.forward_dynamics), _sx(skeleton.passive_moment)
        q, qd = x[1 + G], x[2 + G]
        h, n = self.step_s / sub_steps, int(sub_steps)
        q_sum = 0
        for i in range(n):
            a = (i + 0.5) / n
            F = F0 + (F1 - F0) * a + c * a * (1 - a)
            k = ca.polyval(ca.DM(self.ratio_coef), q)
            tau = p[0] * F * k * R_f(q)[self.path_index, 0] + pas(q, qd)[0]
            qd = qd + h * fd(q, qd, tau)[0]
            q = q + h * qd
            q_sum = q_sum + q
        self._fun = ca.Function("joint_control_step", [x, u, p], [ca.vertcat(xm, q, qd), q_sum / n],
                                ["x", "u", "p"], ["x_next", "q_mean"])
        self._cache: dict = {}

    def rollout(self, n: int) -> ca.Function:
        """``(x0, U (1, n), p) -> (X (nx, n), Y (1, n))``: n steps chained (built once per n)."""
        if n not in self._cache:
            self._cache[n] = self._fun.mapaccum("rollout", int(n), [0], [0])
        return self._cache[n]

    def ratio(self, q_rad) -> np.ndarray:
        return np.polyval(self.ratio_coef, q_rad)


@dataclass
class Solution:
    u: np.ndarray
    y: np.ndarray
    status: str
    success: bool
    wall_s: float
    iterations: int = 0


class JointPredictive:
    """The NMPC's NLP over ``n_steps`` (built once; module docstring)."""

    def __init__(self, model: JointControlModel, n_steps: int, q_ref_rad: float, w_smooth: float, w_amplitude: float,
                 max_iter: int, solver: str, retry_max_iter: int | None = None):
        self.model, self.H = model, int(n_steps)
        H, xm = self.H, model.x_max
        v, x0, p = ca.SX.sym("v", H), ca.SX.sym("x0", model.n_states), ca.SX.sym("p", 2)
        r, u_prev = ca.SX.sym("r", H), ca.SX.sym("u_prev")
        _, Y = model.rollout(H).expand()(x0, (v * xm).T, p)
        Y = Y.T
        du = v - ca.vertcat(u_prev / xm, v[:-1])
        R = ca.vertcat((Y - r) / (q_ref_rad * np.sqrt(H)), np.sqrt(w_smooth / H) * du)
        J = ca.sumsqr(R) + w_amplitude * ca.sum1(v) / H
        self._pred = ca.Function("predict", [x0, v, p], [Y])
        self.solver = SolverChain("joint_nmpc", v, ca.vertcat(x0, p, r, u_prev), J, R, max_iter, NMPC_TOL, True,
                                  solver, retry_max_iter)
        self._lam = None

    def solve(self, x0, p, r, u_prev: float, guess_u) -> Solution:
        xm = self.model.x_max
        args = dict(x0=np.clip(guess_u / xm, 0.0, 1.0), p=np.concatenate([x0, p, r, [u_prev]]), lbx=0.0, ubx=1.0)
        if self._lam is not None:
            args["lam_x0"] = self._lam
        t0 = time.perf_counter()
        out, status, ok, iters = self.solver(**args)
        wall = time.perf_counter() - t0
        v = np.clip(np.asarray(out["x"]).ravel(), 0.0, 1.0)
        if ok:
            self._lam = np.asarray(out["lam_x"]).ravel()
        return Solution(v * xm, np.asarray(self._pred(x0, v, p)).ravel(), status, ok, wall, iters)


@dataclass
class Estimate:
    theta: float
    s: float
    x_end: np.ndarray          # (F, q, qdot) at the window's end
    status: str
    success: bool
    wall_s: float
    iterations: int = 0


class JointEstimator:
    """The MHE's NLP over ``n_steps`` (built once; module docstring). Variables z = (F_0 / F_ref,
    theta, s, q_0, qdot_0): the window's starting state and the parameters."""

    def __init__(self, model: JointControlModel, n_steps: int, force_ref_N: float, sigma_y_rad: float,
                 settings: JointLoopSettings, q_range_rad):
        self.model, self.N = model, int(n_steps)
        G, N, s = model.force.n_groups, self.N, settings
        z, prior = ca.SX.sym("z", 5), ca.SX.sym("prior", 5)
        f_hist, jac = ca.SX.sym("f_hist", G), ca.SX.sym("jac", G)
        y, u, mask = ca.SX.sym("y", N), ca.SX.sym("u", N), ca.SX.sym("mask", N)
        f0 = f_hist + jac * (z[2] - prior[2])
        x0 = ca.vertcat(z[0] * force_ref_N, f0, z[3], z[4])
        X, Yh = model.rollout(N).expand()(x0, u.T, ca.vertcat(z[1], z[2]))
        R = ca.vertcat(mask * (Yh.T - y) / sigma_y_rad, (z[1] - prior[1]) / s.sigma_theta,
                       (z[2] - prior[2]) / s.sigma_s, (z[0] - prior[0]) / s.sigma_F,
                       (z[3] - prior[3]) / s.sigma_q0_rad, (z[4] - prior[4]) / s.sigma_qdot0_rad_per_s)
        P = ca.vertcat(f_hist, jac, prior, y, u, mask)
        self._end = ca.Function("end", [z, f_hist, jac, prior, u], [ca.vertcat(X[0, -1], X[-2, -1], X[-1, -1])])
        self.force_ref_N = force_ref_N
        lo, hi = q_range_rad
        self.lbx = [0.0, 0.2, 0.1, lo, -20.0]
        self.ubx = [10.0, 3.0, 10.0, hi, 20.0]
        self.solver = SolverChain("joint_mhe", z, P, ca.sumsqr(R), R, s.max_iter, MHE_TOL, False, s.solver,
                                  s.retry_max_iter)

    def solve(self, f_hist, jac, prior, y, u, mask) -> Estimate:
        """``prior`` = (F_0 N, theta, s, q_0 rad, qdot_0 rad/s)."""
        pz = np.array([prior[0] / self.force_ref_N, prior[1], prior[2], prior[3], prior[4]])
        P = np.concatenate([f_hist, jac, pz, y, u, mask])
        t0 = time.perf_counter()
        out, status, ok, iters = self.solver(x0=np.clip(pz, self.lbx, self.ubx), p=P, lbx=self.lbx, ubx=self.ubx)
        wall = time.perf_counter() - t0
        z = np.asarray(out["x"]).ravel() if ok else pz
        return Estimate(float(z[1]), float(z[2]), np.asarray(self._end(z, f_hist, jac, pz, u)).ravel(), status, ok,
                        wall, iters)


class JointPlant:
    """The simulated limb: the exact model on the skeleton with its own parameters, the angle
    measured with Gaussian noise (``noise_std_rad``, seeded), optionally an added load
    (:func:`loaded_skeleton`). ``silent``: the skeleton's other muscles, not stimulated (each a
    :class:`~ocp.joint_design.DesignMuscle`-like ``name, path, muscle, params, rest_q_rad``: the
    elbow's triceps), on the skeleton in every run. Re-run from rest with the whole
    applied history at every :meth:`apply` (module docstring)."""

    def __init__(self, skeleton: Skeleton, path: str, muscle: Muscle, params: Parameters, rest_q_rad, q0_rad,
                 settings: JointLoopSettings, name: str | None = None, added_load_fraction: float = 0.0,
                 silent=()):
        self.skeleton = loaded_skeleton(skeleton, added_load_fraction)
        self.added_load_fraction = float(added_load_fraction)
        self.path, self.muscle, self.params = path, muscle, params
        self.rest_q_rad, self.q0_rad, self.settings = tuple(rest_q_rad), np.atleast_1d(q0_rad), settings
        self.name = name or path
        # the joint kernel runs fatigue in every muscle or in none: the silent ones (no discharge)
        # take the stimulated muscle's switch
        on = fatigue_enabled(params)
        self.silent = [JointMuscle(m.path, m.muscle, m.params if fatigue_enabled(m.params) == on
                                   else m.params.override({"fatigue.enabled": on}),
                                   SpikeTrains.silent(m.muscle.n_units), tuple(m.rest_q_rad), m.name) for m in silent]
        self.joint = skeleton.q_names[0]
        self.rng = np.random.default_rng(settings.seed)
        self.times, self.amps = np.zeros(0), np.zeros(0)
        self.last = None
        self.wall_s = 0.0

    def run(self, pulse_times_s, intensity_mA, duration_s: float):
        """The exact run (a JointResult) of ``duration_s`` from rest under these pulses."""
        on = np.asarray(intensity_mA) > 0
        if on.any():
            st = Stimulation.from_pulses(np.asarray(pulse_times_s)[on], params=self.params,
                                         intensity_mA=np.asarray(intensity_mA)[on])
            spikes = st.spike_trains(self.muscle, self.params)
        else:
            spikes = SpikeTrains.silent(self.muscle.n_units)
        jm = JointMuscle(self.path, self.muscle, self.params, spikes, self.rest_q_rad, self.name)
        return simulate_joint(self.skeleton, [jm, *self.silent], duration_s, self.q0_rad, output_dt_s=self.settings.output_dt_s)

    def apply(self, t0_s: float, amplitudes: np.ndarray) -> dict:
        """Stimulate from ``t0_s`` with one intensity per control step; the window's samples
        (after t0_s), their angle and the measured angle."""
        s = self.settings
        n_pulse = int(round(s.step_s * s.frequency_Hz))
        k0 = int(round(t0_s * s.frequency_Hz))
        self.times = np.concatenate([self.times, (k0 + np.arange(amplitudes.size * n_pulse)) / s.frequency_Hz])
        self.amps = np.concatenate([self.amps, np.repeat(amplitudes, n_pulse)])
        t_end = t0_s + amplitudes.size * s.step_s
        t1 = time.perf_counter()
        self.last = self.run(self.times, self.amps, t_end)
        self.wall_s += time.perf_counter() - t1
        t = np.asarray(self.last.time_s)
        w = t > t0_s + 0.5 * s.output_dt_s
        q = np.asarray(self.last[f"q_{self.joint}_rad"])[w]
        return {"time_s": t[w], "q_rad": q, "measured_rad": q + s.noise_std_rad * self.rng.standard_normal(q.size)}

    def fatigue(self, res) -> np.ndarray:
        """The share-weighted capacity lost (0 fresh) along a run of this plant."""
        m = self.muscle
        share_T = np.array([m.share[m.type_index == i].sum() for i in range(len(TYPES))])
        cols = [f"{self.name}_fatigue_{T}" for T in TYPES]
        if cols[0] not in res.series:
            return np.zeros(len(res.time_s))
        return sum(share_T[i] * np.asarray(res[c]) for i, c in enumerate(cols)) / share_T.sum()


def loaded_skeleton(skeleton: Skeleton, added_load_fraction: float) -> Skeleton:
    """``skeleton`` with its limb's gravity moment scaled by 1 + ``added_load_fraction`` (a load
    the controller does not know, e.g. an ankle weight; its inertia is not added): the forward
    dynamics with the torque ``- added_load_fraction G(q)``, G the gravity moment read from the
    skeleton's own forward dynamics (one coordinate: qddot = (tau - G(q)) / M(q) at rest, so
    G = -fd(q, 0, 0) / (fd(q, 0, 1) - fd(q, 0, 0)))."""
    if added_load_fraction == 0:
        return skeleton
    if skeleton.nq != 1:
        raise InputError("plant.added_load_fraction", f"on {skeleton.nq} coordinates", "a one-coordinate skeleton")
    fd = _sx(skeleton.forward_dynamics)
    q, qd, tau = ca.SX.sym("q", 1), ca.SX.sym("qdot", 1), ca.SX.sym("tau", 1)
    a = fd(q, 0.0, 0.0)
    G = -a / (fd(q, 0.0, 1.0) - a)
    f = ca.Function("forward_dynamics", [q, qd, tau], [fd(q, qd, tau - added_load_fraction * G)],
                    ["q", "qdot", "tau"], ["qddot"])
    return replace(skeleton, forward_dynamics=f,
                   source=f"{skeleton.source}, gravity moment x {1 + added_load_fraction:g} (an added load)")


def repeat_target(target: JointTarget, duration_s: float) -> JointTarget:
    """The target's knots tiled with period = its last knot, up to ``duration_s``."""
    period = target.end_s
    n = int(np.ceil(duration_s / period - 1e-9))
    t = np.concatenate([target.time_s[:-1] + j * period for j in range(n)] + [[n * period]])
    q = np.concatenate([target.q_rad[:-1] for _ in range(n)] + [[target.q_rad[-1]]])
    return JointTarget(t, q, target.joint, target.name)


@dataclass
class JointLoopResult(TableResult):
    time_s: np.ndarray
    series: dict
    summary: dict
    joint: str
    updates: list = field(default_factory=list)

    csv_formats = "%.9g"

    def _names(self):
        j = self.joint
        base = ["time_s", f"q_target_{j}_rad", f"q_{j}_rad", f"q_measured_{j}_rad", "intensity_mA",
                "theta_estimated", "s_estimated", "fatigue_plant"]
        return base + ([f"q_open_loop_{j}_rad"] if f"q_open_loop_{j}_rad" in self.series else [])

    def table(self) -> dict:
        return {c: self.series[c] for c in self._names()}

    def column_info(self) -> list[dict]:
        j = self.joint
        d = {"time_s": ("s", "time of the plant's output sample"),
             f"q_target_{j}_rad": ("rad", f"the target {j} angle"),
             f"q_{j}_rad": ("rad", f"the plant's {j} angle (exact model on the skeleton, noise-free)"),
             f"q_measured_{j}_rad": ("rad", "the angle + Gaussian measurement noise (what the controller sees)"),
             "intensity_mA": ("mA", "the applied intensity (every pulse of its control step)"),
             "theta_estimated": ("1", "the estimated force gain (1 = nominal)"),
             "s_estimated": ("1", "the estimated fatigue-rate factor (1 = nominal)"),
             "fatigue_plant": ("1", "the plant's true capacity lost (share-weighted, 0 = fresh)"),
             f"q_open_loop_{j}_rad": ("rad", "the plant's angle under the open-loop (design-fes) schedule repeated")}
        return columns(self._names(), {k: d[k] for k in self._names()})

    def summary_to_json(self, path, sidecar_of=None, **provenance) -> None:
        """The summary, atomically (``sidecar_of``: the run's written CSV, whose sidecar it is too)."""
        d = dict(self.summary)
        if sidecar_of is not None:
            d = {**sidecar(sidecar_of, self.column_info(), **provenance), **plain(d)}
        atomic_write_text(path, json.dumps(plain(d), indent=2, allow_nan=False) + "\n")

    def plot(self, path=None, title=None):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        s, j, sm = self.series, self.joint, self.summary
        fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
        ax[0].plot(self.time_s, np.degrees(s[f"q_measured_{j}_rad"]), color="0.8", lw=0.5, label="measured")
        ax[0].plot(self.time_s, np.degrees(s[f"q_{j}_rad"]), lw=0.9, label="plant (closed loop)")
        if f"q_open_loop_{j}_rad" in s:
            ax[0].plot(self.time_s, np.degrees(s[f"q_open_loop_{j}_rad"]), lw=0.8, alpha=0.7, label="open loop")
        ax[0].plot(self.time_s, np.degrees(s[f"q_target_{j}_rad"]), "k--", lw=1, label="target")
        ax[0].set_ylabel(f"{j} angle (deg)")
        ax[0].legend(loc="upper right", fontsize=8)
        ol = sm.get("open_loop_rmse_deg")
        ax[0].set_title(title or (f"closed loop RMSE {sm['closed_loop_rmse_deg']:.2f} deg"
                                  + (f", open loop {ol:.2f} deg" if ol is not None else "")))
        ax[1].plot(self.time_s, s["intensity_mA"], lw=0.8)
        ax[1].set_ylabel("intensity (mA)")
        ax[2].plot(self.time_s, 100 * s["fatigue_plant"], label="plant capacity lost (%)")
        ax[2].plot(self.time_s, 100 * s["theta_estimated"], "--", label="theta (%)")
        ax[2].plot(self.time_s, 100 * s["s_estimated"], ":", label="s (%)")
        ax[2].set_xlabel("time (s)")
        ax[2].legend(fontsize=8)
        return finish_figure(fig, path)


class JointLoop:
    """NMPC + MHE (:class:`JointPredictive`, :class:`JointEstimator`) on :class:`JointPlant`
    with ``model`` (:class:`JointControlModel`, the nominal parameters); ``target``: a
    :class:`ocp.joint_design.JointTarget` over the run; ``tracked``: what the controller aims at
    (the target clipped to the reachable angles, default the target)."""

    def __init__(self, plant: JointPlant, model: JointControlModel, target: JointTarget, settings: JointLoopSettings,
                 q0_rad: float, tracked: JointTarget | None = None, reach: dict | None = None, warn=None):
        settings.check()
        self.plant, self.model, self.target, self.settings = plant, model, target, settings
        self.tracked = tracked or target
        self.reach = reach or {}
        self.q0 = float(q0_rad)
        self.warn = warn or (lambda m: print(f"neuromech: warning: {m}", file=sys.stderr))
        s = settings
        self.x_max = model.x_max
        resp = model.force.response
        self.force_ref_N = max(float(resp.F_N[-1]), 1.0)
        n_sample = int(round(s.step_s / s.output_dt_s))
        sigma_y = max(s.noise_std_rad / np.sqrt(n_sample), MODEL_SIGMA_RAD)
        self.H = int(round(s.horizon_s / s.step_s))
        self.Nw = int(round(s.window_s / s.step_s))
        q_ref = max(target.range_rad, math.radians(1.0))
        self.mpc = JointPredictive(model, self.H, q_ref, s.smoothness, s.least_stimulation, s.max_iter, s.solver,
                                   s.retry_max_iter)
        self.mhe = JointEstimator(model, self.Nw, self.force_ref_N, sigma_y, s, plant.skeleton.q_range_rad[0])

    def target_means(self, k0: int, n: int, target=None) -> np.ndarray:
        s, fine = self.settings, 20
        t = (k0 * fine + np.arange(n * fine) + 0.5) * s.step_s / fine
        return (target or self.tracked)(t).reshape(n, fine).mean(axis=1)

    def first_guess(self, k0: int) -> np.ndarray:
        """A feed-forward guess: the intensity whose fresh plateau holds the target angle statically."""
        r = self.target_means(k0, self.H)
        sk, i = self.model.skeleton, self.model.path_index
        need = []
        for q in r:
            tp = float(sk.passive_moment(q, 0.0))
            a = float(sk.forward_dynamics(q, 0.0, tp))
            b = float(sk.forward_dynamics(q, 0.0, tp + 1.0)) - a
            R = float(np.asarray(sk.moment_arm(q)).ravel()[i])
            need.append(max((-a / b) / (R * self.model.ratio(q)), 0.0))
        return self.model.force.steady_amplitude(np.array(need))

    def guess(self, k0: int, plan: np.ndarray) -> np.ndarray:
        """The NMPC's starting point: the shifted previous plan, raised to the feed-forward guess
        (:meth:`first_guess`) where it is below half of it. Below the recruitment threshold the
        force does not move with the intensity: a plan resting at 0 through a rest period is a
        stationary point of the Gauss-Newton solve, which then stays at 0 through the next
        movement (the elbow, whose holds need ~10 % of the biceps' force, sat out whole
        repetitions)."""
        ff = self.first_guess(k0)
        return np.where(plan < 0.5 * ff, ff, plan)

    def run(self, progress=None) -> JointLoopResult:
        s = self.settings
        n_steps = int(round(s.duration_s / s.step_s))
        spu = s.steps_per_update
        n_upd = n_steps // spu
        G = self.model.force.n_groups
        Fk, qk, qdk = np.zeros(n_steps + 1), np.full(n_steps + 1, self.q0), np.zeros(n_steps + 1)
        th_at, s_at = np.ones(n_steps + 1), np.ones(n_steps + 1)
        hist = FatigueHistory(self.model.force, n_steps, 1.0, DS)
        plan = self.first_guess(0)
        theta, s_fat, u_prev = 1.0, 1.0, 0.0
        u_applied, y_means, windows, updates = np.zeros(0), np.zeros(0), [], []
        fail_mpc = fail_mhe = saturated = 0
        for j in range(n_upd):
            k = j * spu
            t_up = time.perf_counter()
            mhe_status, mhe_s, mhe_iter, mhe_attempts = "none (no measurement yet)", 0.0, 0, []
            if k > 0:
                lo = k - self.Nw
                pad, w0 = max(0, -lo), max(lo, 0)
                y = np.concatenate([np.full(pad, self.q0), y_means[w0:k]])
                u = np.concatenate([np.zeros(pad), u_applied[w0:k]])
                mask = np.concatenate([np.zeros(pad), np.ones(k - w0)])
                est = self.mhe.solve(hist.at(w0, s_fat), hist.jac(w0), (Fk[w0], theta, s_fat, qk[w0], qdk[w0]),
                                     y, u, mask)
                mhe_status, mhe_s, mhe_iter = est.status, est.wall_s, est.iterations
                mhe_attempts = list(self.mhe.solver.attempts)
                if est.success:
                    theta, s_fat = est.theta, est.s
                    Fk[k], qk[k], qdk[k] = est.x_end
                else:
                    fail_mhe += 1
                    self.warn(f"update {j} (t = {k * s.step_s:g} s): the estimator failed ({est.status}); "
                              "keeping the previous estimates")
            hist.follow(s_fat)
            x0 = np.concatenate([[Fk[k]], hist.at(k, s_fat), [qk[k], qdk[k]]])
            r = self.target_means(k, self.H)
            sol = self.mpc.solve(x0, np.array([theta, s_fat]), r, u_prev, self.guess(k, plan))
            solve_s = time.perf_counter() - t_up
            if sol.success:
                plan = sol.u
            else:
                fail_mpc += 1
                self.warn(f"update {j} (t = {k * s.step_s:g} s): the controller's solve failed ({sol.status}); "
                          "applying the shifted previous plan")
            apply = plan[:spu].copy()
            if np.any(apply >= self.x_max * (1 - 1e-6)):
                saturated += 1
            X, _ = self.model.rollout(spu)(x0, apply.reshape(1, -1), [theta, s_fat])
            X = np.asarray(X)
            Fk[k + 1:k + spu + 1], qk[k + 1:k + spu + 1], qdk[k + 1:k + spu + 1] = X[0], X[-2], X[-1]
            w = self.plant.apply(k * s.step_s, apply)
            windows.append(w)
            y_means = np.concatenate([y_means, w["measured_rad"].reshape(spu, -1).mean(axis=1)])
            u_applied = np.concatenate([u_applied, apply])
            u_prev = float(apply[-1])
            hist.extend(apply)
            th_at[k + 1:k + spu + 1], s_at[k + 1:k + spu + 1] = theta, s_fat
            updates.append({"time_s": k * s.step_s, "nmpc_status": sol.status, "mhe_status": mhe_status,
                            "nmpc_s": sol.wall_s, "nmpc_iterations": sol.iterations, "mhe_s": mhe_s,
                            "mhe_iterations": mhe_iter, "solve_s": solve_s, "theta": theta, "s": s_fat,
                            "nmpc_attempts": list(self.mpc.solver.attempts), "mhe_attempts": mhe_attempts})
            # shifted; its new tail the feed-forward guess (after failed solves in a row the plan
            # runs out: holding its last intensity held the elbow flexed through a rest)
            plan = np.concatenate([plan[spu:], self.first_guess(k + spu)[-spu:]])
            if progress:
                progress(j + 1, n_upd)
        res = self._result(windows, updates, u_applied, th_at, s_at, fail_mpc, fail_mhe, saturated, G)
        res.summary["fatigue_history_reruns"] = hist.full_runs
        return res

    def _result(self, windows, updates, u_applied, th_at, s_at, fail_mpc, fail_mhe, saturated, G):
        s, jn = self.settings, self.plant.joint
        t = np.concatenate([w["time_s"] for w in windows])
        last = self.plant.last
        keep = np.asarray(last.time_s) > 0.5 * s.output_dt_s
        q = np.asarray(last[f"q_{jn}_rad"])[keep]
        step_of = np.minimum(((t - 1e-9) / s.step_s).astype(int), u_applied.size - 1)
        k_of = np.minimum(step_of + 1, th_at.size - 1)
        series = {"time_s": t, f"q_target_{jn}_rad": self.target(t), f"q_{jn}_rad": q,
                  f"q_measured_{jn}_rad": np.concatenate([w["measured_rad"] for w in windows]),
                  "intensity_mA": u_applied[step_of], "theta_estimated": th_at[k_of], "s_estimated": s_at[k_of],
                  "fatigue_plant": self.plant.fatigue(last)[keep]}
        solve = np.array([u["solve_s"] for u in updates])
        statuses = status_counts(updates)
        err = series[f"q_{jn}_rad"] - series[f"q_target_{jn}_rad"]
        summary = {
            "update_period_s": s.update_period_s, "horizon_s": s.horizon_s, "step_s": s.step_s, "window_s": s.window_s,
            "sub_steps": s.sub_steps, "solver": s.solver, "duration_s": s.duration_s, "frequency_Hz": s.frequency_Hz,
            "noise_std_deg": math.degrees(s.noise_std_rad), "n_updates": len(updates), "n_groups": G,
            "solve_time_median_s": float(np.median(solve)), "solve_time_max_s": float(solve.max()),
            "nmpc_time_median_s": float(np.median([u["nmpc_s"] for u in updates])),
            "mhe_time_median_s": float(np.median([u["mhe_s"] for u in updates[1:]])) if len(updates) > 1 else 0.0,
            "solver_statuses": statuses, "failed_nmpc_solves": fail_mpc, "failed_mhe_solves": fail_mhe,
            "updates_at_max_amplitude": saturated,
            "closed_loop_rmse_deg": float(np.degrees(np.sqrt(np.mean(err ** 2)))),
            "closed_loop_nrmse": nrmse(series[f"q_target_{jn}_rad"], series[f"q_{jn}_rad"]),
            "open_loop_rmse_deg": None,
            "theta_final": float(th_at[-1]), "s_final": float(s_at[-1]),
            "fatigue_plant_final": float(series["fatigue_plant"][-1]),
            "plant_time_total_s": self.plant.wall_s, "plant_added_load_fraction": self.plant.added_load_fraction,
            "plant_method": "the exact model on the skeleton (simulate_joint, kernel), re-run from rest with the "
                            "whole applied history every update",
            "reach": self.reach,
            **cap_report({"nmpc": self.mpc.solver, "mhe": self.mhe.solver}, updates, s.update_period_s),
        }
        return JointLoopResult(t, series, summary, jn, updates)


def open_loop_joint(loop: JointLoop, res: JointLoopResult, design, period_s: float | None) -> None:
    """The open-loop baseline: ``design`` (a :class:`ocp.joint_design.JointDesign` on the nominal
    fresh model, over one target period or the whole run) solved, its schedule repeated over the
    run and applied to the plant without feedback. Adds ``open_loop_rmse_deg``, the design's status
    and time to ``res.summary`` and the angle to ``res.series``; a failed design is reported
    there (status, RMSE None) and on stderr."""
    s, jn = loop.settings, loop.plant.joint
    summary = res.summary
    span = float(period_s or s.duration_s)
    t0 = time.perf_counter()
    summary["open_loop_method"] = ("design-fes on a joint (ocp.joint_design) on the nominal fresh model, "
                                   + (f"one {span:g} s period repeated" if period_s else "the whole run"))
    try:
        d = design.solve()
    except SolverError as e:
        summary.update(open_loop_status=str(e), open_loop_design_s=time.perf_counter() - t0)
        loop.warn(f"open loop: design-fes failed ({e}); no open-loop baseline")
        return
    summary.update(open_loop_status=d.status, open_loop_design_s=time.perf_counter() - t0,
                   open_loop_design_rmse_deg=d.rmse_exact_deg)
    sched = next(iter(d.schedules.values()))
    n_rep = int(np.ceil(s.duration_s / span - 1e-9))
    times = np.concatenate([sched.time_s + j * span for j in range(n_rep)])
    vals = np.tile(sched.intensity_mA, n_rep)
    keep = times < s.duration_s - 1e-12
    r = loop.plant.run(times[keep], vals[keep], s.duration_s)
    tt = np.asarray(r.time_s)
    q = np.interp(res.time_s, tt, np.asarray(r[f"q_{jn}_rad"]))
    res.series[f"q_open_loop_{jn}_rad"] = q
    summary["open_loop_rmse_deg"] = float(np.degrees(np.sqrt(np.mean((q - res.series[f"q_target_{jn}_rad"]) ** 2))))

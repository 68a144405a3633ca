"""Stimulation design on a joint: each pulse's intensity (or pulse width) so that a joint angle
follows a target, for one muscle or several (agonist and antagonist) on a skeleton.

    design = JointDesign(skeleton, [DesignMuscle("quadriceps", "quadriceps", muscle, params, (1.047,))],
                         JointTarget.ramp_hold_return(q0, 1.047, ...), q0_rad=[1.365],
                         train=PulseTrain(120, 30.0, 0.0), objective={"tracking": 1.0, "smoothness": 1e-3})
    result = design.solve()    # JointDesignResult; raises SolverError (IPOPT's status) if IPOPT fails
    result.to_csv("schedule.csv"); result.trajectory_to_csv("traj.csv"); result.plot("design.png")

The model (:class:`ocp.model.JointSurrogate`): every muscle's ON/OFF-pool surrogate
(:class:`ocp.model.Surrogate`) with its tendons' far ends moving, coupled to the skeleton's CasADi
forward dynamics, step by step as the compiled joint kernel couples them (the skeleton's half drift
and the tendons' stretch, each muscle's step, the skeleton's kick and second half drift;
:func:`neuromech.engine.joint.joint_parts`).

Transcription: multiple shooting, one shooting interval per pulse as in the isometric design
(:mod:`ocp.design`): from one pulse's calcium arrival (pulse + tau_D) to the next, a lead interval
from 0 to the first arrival (the skeleton may move before it), and the stretch after the last
arrival in pieces no longer than an inter-pulse interval; each interval is n_sub fixed steps of
the surrogate (at most ``dt_s``; the skeleton's half steps are built for that numeric step, so
the pulse times are fixed: no timing decision on a joint). Why multiple shooting and not
collocation: the surrogate's step is the forward scheme's exponential integrator with the eq-6
crossing placed inside a step, which a collocation polynomial would have to re-type; and why not
single shooting: the lightly damped limb (the shank rings at ~1 Hz) makes the angle at 4 s a
steep function of the first pulses, while the shooting states at every pulse keep each
interval's sensitivity local. The variables are the normalised stimuli (pulses x designed
muscles) and the scaled states at every interval end (muscles, q, qdot); the constraints are the
intervals' continuity. The angle is bounded to the skeleton's declared range at every node.

Objective (weighted sum of dimensionless terms, names as in :mod:`ocp.design`):

* ``tracking``: mean over the target's span of ((q - q_target) / range)^2 at the interval ends
  (node spacing as the weight), ``range`` the target's max - min: its square root is the angle's
  NRMSE (eq 29) on the nodes;
* ``charge``, ``smoothness``: :func:`ocp.nlp.charge_term`, :func:`ocp.nlp.smoothness_term` per
  designed muscle, summed over the muscles (so co-contraction costs charge);
* ``fibre_time`` (the fatigue proxy, as in :mod:`ocp.design`): per designed muscle the recruited
  fibre fraction of each pulse (eq 3/4, the surrogate's smoothed clip) times the time to the next
  pulse (the last: the mean interval), over the horizon, summed over the muscles.

The tracking residuals are linear in the node states, so the Gauss-Newton Hessian (default,
:func:`ocp.nlp.gauss_newton_hessian`) needs no second derivative of the interval Function.

Before any work, the target is checked against the skeleton's range (one-line InputError) and
against what the muscles can hold: at every target angle, the torque that holds it still (gravity
and the passive moment, from the forward dynamics) against the static torque of the designed
muscles at their maximal stimulus (the exact model, isometric at that angle: the rest length moved
by the path's change). If part of the target is out of reach, :attr:`JointDesign.reach` says so
with the best reachable angle (and a :class:`~neuromech.errors.NeuromechWarning`); the design then
tracks the target clipped to the angles held with :data:`REACH_MARGIN` of the torque to spare (at
the very limit every pulse sits at its bound, where eq 3/4 is flat, and IPOPT did not converge in
100 iterations on the knee), the RMSEs are against the user's target and the result's summary
repeats the miss. Every designed schedule is re-simulated with the exact model on the skeleton
(:func:`neuromech.engine.joint.simulate_joint`); the result holds both angles, their RMSE in deg
and NRMSE (eq 29) against the target.
"""
from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from neuromech.engine import scheme
from neuromech.engine.joint import JointMuscle, simulate_joint
from neuromech.engine.simulate import simulate
from neuromech.errors import InputError, NeuromechWarning, PhysicalDomainError, SolverError
from neuromech.io.joint_result import JointResult
from neuromech.io.loaders import csv_columns, read_csv_rows
from neuromech.io.provenance import columns
from neuromech.io.spikes import SpikeTrains
from neuromech.io.result import finish_figure
from neuromech.io.table import TableResult, write_table
from neuromech.metrics import nrmse
from neuromech.model.anatomy import Muscle
from neuromech.model.description import describe
from neuromech.model.recruitment import Stimulation, Train
from neuromech.model.skeleton import Skeleton
from neuromech.parameters import Parameters

from .checks import check_bounds, float_array, is_finite
from .model import JointPrediction, JointSurrogate, Surrogate
from .nlp import Triplets, charge_term, gauss_newton_hessian, ipopt_options, smoothness_term
from .options import SolverOptions
from .schedule import PulseTrain, Schedule

#: The objective terms of a joint design.
JOINT_OBJECTIVES = ("tracking", "charge", "smoothness", "fibre_time")
#: IPOPT return statuses accepted as a solution.
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: Most pulses of one joint design (each a shooting interval of the coupled model).
MAX_JOINT_PULSES = 1000
#: The reachability check: angles on the target's span, train of the static runs (s), its window.
REACH_ANGLES = 9
REACH_RUN_S, REACH_WINDOW_S = 1.0, 0.25
#: The share of the static torque an out-of-reach target's clipped angles leave to spare.
REACH_MARGIN = 0.1


# ============================================================================ the target

@dataclass(frozen=True)
class JointTarget:
    """A target joint angle: knots ``time_s`` (s, strictly increasing, >= 0) and ``q_rad`` (rad,
    the skeleton's coordinate), linear between knots; ``joint``: the coordinate's name."""

    time_s: np.ndarray
    q_rad: np.ndarray
    joint: str = "knee"
    name: str = "target"

    def __post_init__(self):
        t = float_array("target.time_s", self.time_s)
        q = float_array("target.q_rad", self.q_rad)
        if t.size < 2 or t.shape != q.shape:
            raise InputError("target", f"needs >= 2 (time_s, angle) points of equal length, got {t.size} and {q.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise InputError("target", "NaN or infinite time or angle", "finite values")
        if t[0] < 0 or np.any(np.diff(t) <= 0):
            raise InputError("target.time_s", "negative or not strictly increasing", "increasing times >= 0 s")
        if np.ptp(q) == 0:
            raise InputError("target", f"a constant angle {math.degrees(q[0]):.4g} deg: the NRMSE (eq 29) "
                             "normalises by the target's range", "a target that moves")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "q_rad", q)

    @property
    def start_s(self) -> float:
        return float(self.time_s[0])

    @property
    def end_s(self) -> float:
        return float(self.time_s[-1])

    @property
    def range_rad(self) -> float:
        return float(np.ptp(self.q_rad))

    def __call__(self, t) -> np.ndarray:
        """The angle (rad) at ``t`` (linear between knots, held outside)."""
        return np.interp(t, self.time_s, self.q_rad)

    @classmethod
    def ramp_hold_return(cls, q0_rad: float, angle_rad: float, ramp_s: float, hold_s: float,
                         return_s: float | None = None, onset_s: float = 0.0, duration_s: float | None = None,
                         joint: str = "knee") -> "JointTarget":
        """From ``q0_rad`` (held until ``onset_s``) to ``angle_rad`` over ``ramp_s``, held ``hold_s``,
        back to ``q0_rad`` over ``return_s`` (default ``ramp_s``), held until ``duration_s``
        (default: the return's end)."""
        return_s = ramp_s if return_s is None else return_s
        for k, v, pos in (("ramp_s", ramp_s, True), ("return_s", return_s, True), ("hold_s", hold_s, False),
                          ("onset_s", onset_s, False)):
            if not is_finite(v) or (v <= 0 if pos else v < 0):
                raise InputError(f"target.{k}", f"{v!r}", "> 0 s" if pos else ">= 0 s")
        end = onset_s + ramp_s + hold_s + return_s
        duration_s = end if duration_s is None else duration_s
        if not is_finite(duration_s) or duration_s < end - 1e-12:
            raise InputError("target.duration_s", f"{duration_s!r} s before the return's end {end:g} s", f">= {end:g} s")
        t = np.array([0.0, onset_s, onset_s + ramp_s, onset_s + ramp_s + hold_s, end, duration_s])
        q = np.array([q0_rad, q0_rad, angle_rad, angle_rad, q0_rad, q0_rad], float)
        keep = np.concatenate([[True], np.diff(t) > 1e-12])   # onset 0, hold 0, duration = end
        return cls(t[keep], q[keep], joint, "ramp_hold_return")

    @classmethod
    def from_csv(cls, path: str | os.PathLike, joint: str) -> "JointTarget":
        """A CSV with header ``time_s,q_<joint>_rad`` (blank and ``#`` lines skipped)."""
        p = os.fspath(path)
        col = f"q_{joint}_rad"
        if not os.path.isfile(p):
            raise InputError("target.path", f"{p}: file not found", f"an existing time_s,{col} CSV")
        header, rows = read_csv_rows(p)
        if header != ["time_s", col]:
            raise InputError("target.path", f"{p}: header {','.join(header)!r}", f"time_s,{col}")
        if len(rows) < 2:
            raise InputError("target.path", f"{p}: {len(rows)} data row(s)", ">= 2 rows")
        t, q = csv_columns(p, rows, 2, ("time_s", col))
        return cls(t, q, joint, "csv")


@dataclass(frozen=True)
class DesignMuscle:
    """One muscle of a joint design: ``name`` (its columns' prefix) on the skeleton's path
    ``path``, at rest in the posture ``rest_q_rad`` (nq,) rad; ``designed``: its pulses' stimulus is
    designed (else it stays silent and follows the joint)."""

    name: str
    path: str
    muscle: Muscle
    params: Parameters
    rest_q_rad: tuple
    designed: bool = True


# ============================================================================ the design

class JointDesign:
    """A stimulation design on a joint (module docstring).

    ``skeleton``: a one-coordinate :class:`~neuromech.model.skeleton.Skeleton`; ``muscles``:
    :class:`DesignMuscle` (at least one designed); ``target``: a :class:`JointTarget`; ``q0_rad``:
    the starting posture, every muscle relaxed. Pulses: ``train`` (:class:`PulseTrain`), the same
    times for every designed muscle. ``amplitude``: "intensity" (eq 4, the default) or
    "pulse_width" (eq 3) is designed, the other fixed at ``intensity_mA`` / ``pulse_width_us``
    (default: the first muscle's maxima). ``intensity_bounds_mA`` / ``pulse_width_bounds_us``:
    bounds of the designed stimulus (default [0, max]). ``objective``: ``{name: weight}`` from
    :data:`JOINT_OBJECTIVES`. ``horizon_s``: default the target's end. ``solver``:
    :class:`SolverOptions` (``hessian``, ``max_iter``, ``tol``, ``dt_s``, ``print_level``...).
    Every input is checked here; the reachability check runs the exact model isometrically at
    :data:`REACH_ANGLES` angles (:attr:`reach`)."""

    def __init__(self, skeleton: Skeleton, muscles: Sequence[DesignMuscle], target: JointTarget, q0_rad, *,
                 train: PulseTrain, objective: Mapping | None = None, amplitude: str = "intensity",
                 intensity_bounds_mA=None, pulse_width_bounds_us=None, intensity_mA: float | None = None,
                 pulse_width_us: float | None = None, horizon_s: float | None = None,
                 solver: SolverOptions | None = None):
        t0 = time.perf_counter()
        self._set_skeleton(skeleton, muscles, q0_rad)
        self._set_stimulus(amplitude, intensity_bounds_mA, pulse_width_bounds_us, intensity_mA, pulse_width_us)
        self._set_target(target, horizon_s)
        self._set_pulses(train)
        self._set_objective(objective)
        self.solver = (solver or SolverOptions())
        if not isinstance(self.solver, SolverOptions):
            raise InputError("solver", f"expected SolverOptions, got {type(self.solver).__name__}")
        self.solver.check()
        if self.solver.hessian not in (None, "gauss-newton", "exact", "limited-memory"):
            raise InputError("solver.hessian", f"{self.solver.hessian!r}", "gauss-newton, exact, limited-memory")
        self.solver = self.solver.resolved(False)
        if self.solver.transcription != "multiple-shooting":
            raise InputError("solver.transcription", f"{self.solver.transcription!r} on a joint", "multiple-shooting")
        self.surrogate_options = self.solver.surrogate_options(self.descs[0], "F_e") if self.solver.dt_s is not None \
            else replace(self.solver, dt_s=self._default_step()).surrogate_options(self.descs[0], "F_e")
        self.reach = self._check_reach()
        self.tracked = self.target
        if not self.reach["reachable"]:
            lo, hi = math.radians(self.reach["tracked_lo_deg"]), math.radians(self.reach["tracked_hi_deg"])
            q = np.clip(self.target.q_rad, lo, hi)
            if np.ptp(q) == 0:
                raise InputError("target", f"{self.reach['message']}: no designed muscle moves the {self.joint} "
                                 "toward it", "a target the designed muscles can move the joint toward")
            self.tracked = JointTarget(self.target.time_s, q, self.joint, self.target.name)
            warnings.warn(f"{self.reach['message']}; the design tracks the target clipped to "
                          f"[{self.reach['tracked_lo_deg']:.1f}, {self.reach['tracked_hi_deg']:.1f}] deg (a {100 * REACH_MARGIN:g} % "
                          "torque margin)", NeuromechWarning,
                          stacklevel=2)
        self.check_s = time.perf_counter() - t0
        self._nlp = None

    # ------------------------------------------------------------------ the checks of __init__
    def _set_skeleton(self, skeleton, muscles, q0_rad) -> None:
        if not isinstance(skeleton, Skeleton):
            raise InputError("joint.model", f"expected a Skeleton, got {type(skeleton).__name__}")
        if skeleton.nq != 1:
            raise InputError("joint.model", f"{skeleton.nq} coordinates", "a one-coordinate skeleton (knee, elbow, pendulum)")
        self.skeleton, self.joint = skeleton, skeleton.q_names[0]
        muscles = list(muscles)
        if not muscles or not all(isinstance(m, DesignMuscle) for m in muscles):
            raise InputError("joint.muscles", f"{muscles!r}", "one DesignMuscle or more")
        if not any(m.designed for m in muscles):
            raise InputError("joint.muscles", "no muscle is stimulated", "at least one muscle without input = \"none\"")
        names = [m.name for m in muscles]
        if len(set(names)) != len(names):
            raise InputError("joint.muscles", f"names {names}", "distinct names")
        for m in muscles:
            if m.path not in skeleton.muscle_names:
                raise InputError(f"joint.muscles.{m.name}.path", f"{m.path!r} is not a muscle of {skeleton.source}",
                                 ", ".join(skeleton.muscle_names))
            if len(m.rest_q_rad) != 1 or not is_finite(float(m.rest_q_rad[0])):
                raise InputError(f"joint.muscles.{m.name}.rest_deg", f"{m.rest_q_rad!r}", "one finite angle")
        self.muscles = muscles
        self.descs = [describe(m.params) for m in muscles]
        q0 = float_array("joint.q0_deg", q0_rad)
        lo, hi = skeleton.q_range_rad[0]
        if q0.size != 1 or not np.isfinite(q0[0]) or not lo <= q0[0] <= hi:
            raise InputError("joint.q0_deg", f"{np.degrees(q0).tolist()} deg",
                             f"one angle in [{math.degrees(lo):.4g}, {math.degrees(hi):.4g}] deg (the model's range)")
        self.q0 = q0

    def _set_stimulus(self, amplitude, intensity_bounds_mA, pulse_width_bounds_us, intensity_mA, pulse_width_us) -> None:
        if amplitude not in ("intensity", "pulse_width"):
            raise InputError("decision.variables", f"{amplitude!r} on a joint", "intensity or pulse_width")
        self.amplitude = amplitude
        s = self.descs[0].stimulation
        for m, d in zip(self.muscles, self.descs):
            if (d.stimulation.i_max_mA, d.stimulation.pw_max_us) != (s.i_max_mA, s.pw_max_us):
                raise InputError(f"joint.muscles.{m.name}", "a stimulator range (i_max, pw_max) unlike the first muscle's",
                                 "the same stimulation.i_max_mA and pw_max_us for every muscle")
        self.i_max, self.pw_max = float(s.i_max_mA), float(s.pw_max_us)
        given = (("intensity_mA", intensity_bounds_mA, amplitude == "intensity"),
                 ("pulse_width_us", pulse_width_bounds_us, amplitude == "pulse_width"))
        for name, b, ok in given:
            if b is not None and not ok:
                raise InputError(f"bounds.{name}", f"given, but the design's stimulus is the {amplitude}",
                                 "bounds only for the designed stimulus")
        self.intensity_bounds = check_bounds("intensity_mA", intensity_bounds_mA, 0.0, self.i_max, "mA (stimulation.i_max_mA)")
        self.pulse_width_bounds = check_bounds("pulse_width_us", pulse_width_bounds_us, 0.0, self.pw_max,
                                               "us (stimulation.pw_max_us)")
        self.intensity_mA = self.i_max if intensity_mA is None else intensity_mA
        self.pulse_width_us = self.pw_max if pulse_width_us is None else pulse_width_us
        for name, v, hi in (("intensity_mA", self.intensity_mA, self.i_max), ("pulse_width_us", self.pulse_width_us, self.pw_max)):
            if not is_finite(v) or not 0 < v <= hi:
                raise InputError(f"pulses.{name}", f"{v!r} out of range", f"(0, {hi:g}]")
        lo, hi = self.intensity_bounds if amplitude == "intensity" else self.pulse_width_bounds
        x_max = self.i_max if amplitude == "intensity" else self.pw_max
        self.z_bounds = (lo / x_max, hi / x_max)

    def _set_target(self, target, horizon_s) -> None:
        if not isinstance(target, JointTarget):
            raise InputError("target", f"expected a JointTarget, got {type(target).__name__}")
        lo, hi = self.skeleton.q_range_rad[0]
        bad = (target.q_rad < lo - 1e-12) | (target.q_rad > hi + 1e-12)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise InputError("target", f"angle {math.degrees(target.q_rad[j]):.4g} deg at {target.time_s[j]:g} s "
                             f"outside the {self.joint}'s range",
                             f"[{math.degrees(lo):.4g}, {math.degrees(hi):.4g}] deg (the model's declared range)")
        T = target.end_s if horizon_s is None else horizon_s
        if not (is_finite(T) and T > 0) or target.end_s > T + 1e-12:
            raise InputError("horizon_s", f"{T!r}", f"> 0 s and >= the target's end {target.end_s:g} s")
        self.target, self.horizon_s = target, float(T)

    def _set_pulses(self, train) -> None:
        if not isinstance(train, PulseTrain):
            raise InputError("pulses", f"expected a PulseTrain, got {type(train).__name__}")
        n = train.n_pulses
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_JOINT_PULSES:
            raise InputError("pulses.n_pulses", f"{n!r}", f"an integer in [1, {MAX_JOINT_PULSES}]")
        if not (is_finite(train.frequency_Hz) and 0 < train.frequency_Hz <= 1000.0):
            raise InputError("pulses.frequency_Hz", f"{train.frequency_Hz!r}", "(0, 1000] Hz")
        if not (is_finite(train.onset_s) and train.onset_s >= 0):
            raise InputError("pulses.onset_s", f"{train.onset_s!r}", ">= 0 s")
        self.times = train.times()
        self.n = int(n)
        self.frequency_Hz = float(train.frequency_Hz)
        tau_D = float(self.descs[0].tau_D_s)
        if self.times[-1] + tau_D >= self.horizon_s:
            raise InputError("pulses", f"the last pulse's calcium arrives at {self.times[-1] + tau_D:g} s, not before "
                             f"the horizon {self.horizon_s:g} s", f"pulses before {self.horizon_s - tau_D:g} s "
                             "(fewer pulses or a later horizon)")

    def _set_objective(self, objective) -> None:
        obj = {"tracking": 1.0} if objective is None else objective
        if not isinstance(obj, Mapping) or not obj:
            raise InputError("objective", f"{obj!r}", ", ".join(JOINT_OBJECTIVES))
        out = {}
        for k, v in obj.items():
            if k not in JOINT_OBJECTIVES:
                raise InputError(f"objective.{k}", "unknown on a joint", ", ".join(JOINT_OBJECTIVES))
            if not (is_finite(v) and v >= 0):
                raise InputError(f"objective.{k}", f"{v!r}", "a weight >= 0")
            out[k] = float(v)
        if out.get("tracking", 0.0) <= 0:
            raise InputError("objective.tracking", f"{out.get('tracking', 0.0)!r}", "> 0 (the design tracks an angle)")
        self.objective = out

    def _default_step(self) -> float:
        """The surrogate's default step on a joint: min(3 ms, 0.5 / omega, half the Stormer-Verlet
        limit at full activation) over the muscles, omega the tendon's frequency
        (:func:`neuromech.engine.scheme.strain_omega`). The angle is a low-pass of the force: on the
        knee (3 s trains at 30 Hz, constant, ramped and random intensities) the surrogate's angle is
        within 0.66 / 0.43 / 1.34 deg RMSE of the exact model at a 1 ms step and 0.42 / 0.52 /
        0.98 deg at 3 ms, for a third of the cost."""
        dts = [3e-3]
        for d in self.descs:
            mp = d.mechanics
            dts += [0.5 / scheme.strain_omega(mp.k_s1, mp.m),
                    0.5 * scheme.VERLET_LIMIT / scheme.strain_omega(mp.k_s1, mp.m, float(d.k_max_N_per_m))]
        return float(min(dts))

    # ------------------------------------------------------------------ what the muscles can hold
    def holding_torque(self, q_rad: np.ndarray) -> np.ndarray:
        """The muscles' torque (N m) that holds each angle still: gravity and the passive moment
        balanced, from the skeleton's forward dynamics (affine in the torque)."""
        sk = self.skeleton
        out = []
        for q in np.atleast_1d(q_rad):
            tp = float(sk.passive_moment(q, 0.0))
            a = float(sk.forward_dynamics(q, 0.0, tp))
            b = float(sk.forward_dynamics(q, 0.0, tp + 1.0)) - a
            out.append(-a / b)
        return np.array(out)

    def isometric_at(self, m: int, q_rad: float) -> tuple[Parameters, float]:
        """(muscle ``m``'s parameters isometric at the angle ``q_rad``, its moment arm there in m): the
        rest length moved by the path's change, L_c_rest + L_MT(q) - L_MT(q_rest)."""
        dm = self.muscles[m]
        sk, i = self.skeleton, self.skeleton.muscle_names.index(dm.path)
        L_rest = float(np.asarray(sk.length(dm.rest_q_rad[0])).ravel()[i])
        L_c_rest = float(dm.params["mechanics"]["L_c_rest_m"])
        L = float(np.asarray(sk.length(q_rad)).ravel()[i])
        R = float(np.asarray(sk.moment_arm(q_rad)).ravel()[i])
        return dm.params.override({"mechanics.L_c_rest_m": L_c_rest + (L - L_rest)}), R

    def static_torque(self, m: int, q_rad: np.ndarray) -> np.ndarray:
        """Muscle ``m``'s torque (N m) held at each angle at its maximal stimulus (the upper bound
        of the design), the pulse rate of the design: the exact model isometric there (its rest
        length moved by the path's change), the mean tendon force over the last
        :data:`REACH_WINDOW_S` of a :data:`REACH_RUN_S` train, times the moment arm."""
        dm = self.muscles[m]
        hi = self.z_bounds[1] * (self.i_max if self.amplitude == "intensity" else self.pw_max)
        kw = {"intensity_mA": hi} if self.amplitude == "intensity" else {"pulse_width_us": hi}   # as Schedule.stimulation
        out = []
        for q in np.atleast_1d(q_rad):
            p, R = self.isometric_at(m, q)
            stim = Stimulation.from_trains([Train(0.0, REACH_RUN_S, self.frequency_Hz, **kw)], p)
            r = simulate(dm.muscle, stim.spike_trains(dm.muscle, p), p, REACH_RUN_S + 0.01, output_dt_s=1e-3)
            w = (r.time_s >= REACH_RUN_S - REACH_WINDOW_S) & (r.time_s <= REACH_RUN_S)
            out.append(R * float(np.mean(r["tendon_force_N"][w])))
        return np.array(out)

    def _check_reach(self) -> dict:
        """Whether the designed muscles can hold every target angle (module docstring): the
        torque range they give at each angle of a grid over the target's span and the start,
        the holding torque there, the best reachable angle toward each unreachable one."""
        tg = self.target
        lo, hi = min(tg.q_rad.min(), self.q0[0]), max(tg.q_rad.max(), self.q0[0])
        grid = np.linspace(lo, hi, REACH_ANGLES)
        need = self.holding_torque(grid)
        pos, neg = np.zeros(grid.size), np.zeros(grid.size)
        for m, dm in enumerate(self.muscles):
            if dm.designed:
                tq = self.static_torque(m, grid)
                pos += np.maximum(tq, 0.0)
                neg += np.minimum(tq, 0.0)
        fine = np.linspace(lo, hi, 401)
        j0 = int(np.argmin(np.abs(fine - self.q0[0])))

        def holdable(share: float) -> tuple[float, float]:
            """The contiguous run of angles around q0 held with ``share`` of the muscles' torque."""
            t_need = np.interp(fine, grid, need)
            ok = (t_need <= share * np.interp(fine, grid, pos)) & (t_need >= share * np.interp(fine, grid, neg))
            a, b = j0, j0
            while a > 0 and ok[a - 1]:
                a -= 1
            while b < fine.size - 1 and ok[b + 1]:
                b += 1
            return fine[a], fine[b]

        best_lo, best_hi = holdable(1.0)
        miss_lo, miss_hi = tg.q_rad.min() < best_lo - 1e-9, tg.q_rad.max() > best_hi + 1e-9
        # what an out-of-reach target is clipped to: the angles held with REACH_MARGIN of the
        # torque to spare (at the very limit every pulse sits at its bound, where eq 3/4 is flat)
        track_lo, track_hi = holdable(1.0 - REACH_MARGIN)
        reach = {"reachable": not (miss_lo or miss_hi), "best_lo_deg": math.degrees(best_lo),
                 "best_hi_deg": math.degrees(best_hi), "tracked_lo_deg": math.degrees(track_lo),
                 "tracked_hi_deg": math.degrees(track_hi), "grid_deg": np.degrees(grid).tolist(),
                 "holding_torque_N_m": need.tolist(), "max_torque_N_m": pos.tolist(), "min_torque_N_m": neg.tolist()}
        if not reach["reachable"]:
            far, best = (tg.q_rad.min(), best_lo) if miss_lo else (tg.q_rad.max(), best_hi)
            reach["message"] = (f"the target's {math.degrees(far):.1f} deg is out of reach: at the maximal stimulus the "
                                f"muscles hold at most {math.degrees(best):.1f} deg (static, exact model)")
        self._reach_grid = (grid, need, pos, neg)
        return reach

    # ------------------------------------------------------------------ schedules
    def x_max(self) -> float:
        return self.i_max if self.amplitude == "intensity" else self.pw_max

    def schedules_from(self, Z: np.ndarray) -> dict[str, Schedule]:
        """The designed muscles' schedules (name -> :class:`Schedule`) of normalised stimuli Z (n, K_designed)."""
        out = {}
        lo, hi = self.intensity_bounds if self.amplitude == "intensity" else self.pulse_width_bounds
        for k, dm in enumerate(m for m in self.muscles if m.designed):
            x = np.clip(Z[:, k] * self.x_max(), lo, hi)
            out[dm.name] = (Schedule(self.times, x, np.full(self.n, float(self.pulse_width_us)))
                            if self.amplitude == "intensity" else
                            Schedule(self.times, np.full(self.n, float(self.intensity_mA)), x))
        return out

    def exact(self, schedules: Mapping[str, Schedule]) -> JointResult:
        """The exact model on the skeleton (:func:`neuromech.engine.joint.simulate_joint`, the compiled
        kernel) driven by ``schedules`` (silent muscles: no spike), 1 ms samples."""
        jms = []
        for dm in self.muscles:
            if dm.designed:
                sp = schedules[dm.name].stimulation(self.amplitude, dm.params).spike_trains(dm.muscle, dm.params)
            else:
                sp = SpikeTrains.silent(dm.muscle.n_units)
            jms.append(JointMuscle(dm.path, dm.muscle, dm.params, sp, tuple(dm.rest_q_rad), dm.name))
        return simulate_joint(self.skeleton, jms, self.horizon_s, self.q0, output_dt_s=1e-3)

    # ------------------------------------------------------------------ build and solve
    def build(self) -> "JointDesign":
        """The surrogate, the NLP and IPOPT (timed in ``build_s``)."""
        t0 = time.perf_counter()
        sk = self.skeleton
        surs = [(Surrogate(dm.muscle, d, self.amplitude, self.surrogate_options), sk.muscle_names.index(dm.path),
                 tuple(dm.rest_q_rad)) for dm, d in zip(self.muscles, self.descs)]
        self.surrogate = JointSurrogate(sk, surs)
        self._nlp = _JointNLP(self, self.surrogate)
        self.build_s = time.perf_counter() - t0
        return self

    def initial_guess(self) -> np.ndarray:
        """Z (n, K_designed): the quasi-static inverse of the target: pulse j recruits the fraction
        of the muscle's static maximum that holds the target angle a rise time later (0.1 s
        after the calcium arrival), on the muscle whose torque has the needed sign."""
        grid, need, pos, neg = self._reach_grid
        t = self.times + float(self.descs[0].tau_D_s) + 0.1
        q = self.tracked(t)
        tau = np.interp(q, grid, need)
        designed = [m for m, dm in enumerate(self.muscles) if dm.designed]
        Z = np.zeros((self.n, len(designed)))
        for k, m in enumerate(designed):
            tq = self.static_torque(m, grid) if len(designed) > 1 else None
            top = np.interp(q, grid, tq) if tq is not None else np.interp(q, grid, np.where(np.abs(pos) > np.abs(neg), pos, neg))
            frac = np.where(np.sign(top) == np.sign(tau), np.abs(tau) / np.maximum(np.abs(top), 1e-9), 0.0)
            Z[:, k] = self.surrogate.surrogates[m].z_for_alpha(np.clip(frac, 0.0, 1.0), *self.z_bounds)
        return Z

    def solve(self) -> "JointDesignResult":
        """Solve, re-simulate with the exact model on the skeleton, return the
        :class:`JointDesignResult`; raises :class:`SolverError` (IPOPT's status, the last iterate's
        schedules) if IPOPT does not report success."""
        if self._nlp is None:
            self.build()
        nlp = self._nlp
        t1 = time.perf_counter()
        sol = nlp.solver(x0=nlp.v0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        solve_s = time.perf_counter() - t1
        st = nlp.solver.stats()
        status, iters = str(st.get("return_status", "unknown")), int(st.get("iter_count", 0))
        v = np.clip(np.asarray(sol["x"]).ravel(), nlp.lbx, nlp.ubx)
        Z = nlp.decode(v)
        scheds = self.schedules_from(Z)
        if status not in SUCCESS:
            raise SolverError(f"design-fes: IPOPT did not solve the joint design ({iters} iterations)", status=status,
                              last_iterate=scheds)
        return self._report(nlp, v, Z, scheds, status, iters, solve_s, float(sol["f"]))

    def _report(self, nlp, v, Z, scheds, status, iters, solve_s, objective) -> "JointDesignResult":
        t2 = time.perf_counter()
        Zfull = nlp.full_z(Z)
        pred = self.surrogate.simulate(self.times, Zfull, self.horizon_s, self.q0, self.surrogate_options.dt_max_s)
        try:
            ex = self.exact(scheds)
        except PhysicalDomainError as e:   # the design's schedule, not the user's input
            raise SolverError(f"design-fes: the designed schedule leaves the {self.joint}'s range on the exact model "
                              f"({e})", status="Exact_Model_Out_Of_Range", last_iterate=scheds) from None
        resim_s = time.perf_counter() - t2
        tg = self.target
        t = ex.time_s
        inside = (t >= tg.start_s - 1e-12) & (t <= tg.end_s + 1e-12)
        q_t = np.where(inside, tg(t), np.nan)
        q_e = np.asarray(ex[f"q_{self.joint}_rad"])
        q_p = np.interp(t, pred.time_s, pred.q_rad[:, 0])
        rmse = lambda a, b: float(np.degrees(np.sqrt(np.mean((a[inside] - b[inside]) ** 2))))  # noqa: E731
        return JointDesignResult(
            schedules=scheds, amplitude=self.amplitude, joint=self.joint, status=status, iterations=iters,
            objective=objective, terms=nlp.terms(v), time_s=t, target_rad=q_t, predicted_rad=q_p, exact_rad=q_e,
            rmse_predicted_deg=rmse(q_t, q_p), rmse_exact_deg=rmse(q_t, q_e), model_gap_deg=rmse(q_p, q_e),
            nrmse_predicted=nrmse(q_t[inside], q_p[inside]), nrmse_exact=nrmse(q_t[inside], q_e[inside]),
            reach=self.reach, build_s=self.build_s, solve_s=solve_s, resimulate_s=resim_s, check_s=self.check_s,
            exact=ex, prediction=pred,
            info={"n_variables": int(nlp.v0.size), "n_constraints": int(nlp.lbg.size), "n_intervals": nlp.N,
                  "hessian": self.solver.hessian, "dt_s": self.surrogate_options.dt_max_s,
                  "n_states": self.surrogate.n_x, "muscles": [m.name for m in self.muscles],
                  "designed": [m.name for m in self.muscles if m.designed]})


# ============================================================================ the NLP

class _JointNLP:
    """The multiple-shooting NLP of a :class:`JointDesign` (the module docstring): variables Z
    (normalised stimuli of the designed muscles, pulse-major) and the scaled states at every
    interval end; continuity constraints; tracking residuals on the nodes' angle."""

    def __init__(self, d: JointDesign, sur: JointSurrogate):
        self.d, self.sur = d, sur
        dt_max = d.surrogate_options.dt_max_s
        starts, lengths, pulse, index, n_sub = sur.plan(d.times, d.horizon_s, dt_max)
        self.N = N = starts.size
        n, nx = d.n, sur.n_x
        self.designed = [m for m, dm in enumerate(d.muscles) if dm.designed]
        Kd = len(self.designed)
        scale = sur.state_scale()
        Z0 = np.clip(d.initial_guess(), *d.z_bounds)
        x_rest, c_rest = sur.rest(d.q0)
        pred0 = sur.simulate(d.times, self.full_z(Z0), d.horizon_s, d.q0, dt_max)

        # variables: Z (n x Kd, pulse-major), X (scaled states at the ends of intervals 0..N-1)
        Zv = ca.MX.sym("z", n * Kd)
        Xv = ca.MX.sym("X", nx * N)
        v = ca.vertcat(Zv, Xv)
        iq = nx - 2 * sur.nq                    # the angle's row in x
        qlo, qhi = d.skeleton.q_range_rad[0]
        xlo, xhi = np.full((N, nx), -np.inf), np.full((N, nx), np.inf)
        xlo[:, iq], xhi[:, iq] = qlo, qhi       # the posture inside the model's range at every node
        self.lbx = np.concatenate([np.full(n * Kd, d.z_bounds[0]), xlo.ravel()])
        self.ubx = np.concatenate([np.full(n * Kd, d.z_bounds[1]), xhi.ravel()])
        X0 = np.clip(pred0.x_nodes[1:] / scale, xlo, xhi)
        self.v0 = np.concatenate([Z0.ravel(), X0.ravel()])
        Zm = ca.reshape(Zv, Kd, n)              # (Kd, n)
        X = ca.reshape(Xv, nx, N)               # scaled

        self._shares_fn = [ca.Function("w", [zs := ca.SX.sym("z")], [s.shares(zs)[0]]) for s in sur.surrogates]
        C = pred0.c_nodes                        # the calcium does not depend on any variable (fixed times)
        Sc = ca.DM(scale)
        x_start = [ca.DM(x_rest)] + [Sc * X[:, k] for k in range(N - 1)]
        # the intervals, grouped by their step (one mapped Function of the end state and its
        # Jacobian per group); the pulse before an interval's (prev) and its own (index), -1: none
        groups: dict[tuple, list[int]] = {}
        for k in range(N):
            groups.setdefault((int(n_sub[k]), float(lengths[k] / n_sub[k])), []).append(k)
        prev = [(index[k] - 1 if index[k] > 0 else -1) if pulse[k] else index[k] for k in range(N)]
        zero = ca.DM.zeros(Kd, 1)
        col = lambda j: Zm[:, j] if j >= 0 else zero   # noqa: E731
        ends, jacs = [None] * N, [None] * N
        for (ns, dt), ks in groups.items():
            f = sur.interval(ns, dt)
            fj = self._interval_jacobian(f)
            ins = (ca.horzcat(*[x_start[k] for k in ks]), ca.DM(C[ks].T), ca.horzcat(*[col(prev[k]) for k in ks]),
                   ca.horzcat(*[col(index[k]) for k in ks]), ca.DM(pulse[ks].reshape(1, -1)),
                   ca.DM([[float(prev[k] >= 0) for k in ks]]), ca.DM([[float(index[k] >= 0) for k in ks]]))
            J1 = fj.map(len(ks))(*ins)[1]
            wp = [self._shares_in(Zm, prev[k]) for k in ks]
            w = [self._shares_in(Zm, index[k]) for k in ks]
            X1 = f.map(len(ks))(ins[0], ins[1], ca.horzcat(*wp), ca.horzcat(*w), ins[4])[0]
            ncol = J1.size2() // len(ks)
            for i, k in enumerate(ks):
                ends[k], jacs[k] = X1[:, i], J1[:, i * ncol:(i + 1) * ncol]
        g = ca.vertcat(*[ends[k] / Sc - X[:, k] for k in range(N)])
        self.lbg = self.ubg = np.zeros(nx * N)
        Jg = self._constraint_jacobian(v, jacs, prev, index, scale, n * Kd)

        # objective: tracking on the node angles, charge and smoothness of each designed muscle
        t_end = starts + lengths
        tg = d.tracked         # the target, clipped to the reachable angles if it is out of reach
        span = tg.end_s - tg.start_s
        keep = np.flatnonzero((t_end >= tg.start_s - 1e-12) & (t_end <= tg.end_s + 1e-12))
        wts = np.sqrt(d.objective["tracking"] * lengths[keep] / span)
        q_nodes = X[iq, keep.tolist()].T * scale[iq]
        r = ca.DM(wts) * (q_nodes - ca.DM(tg(t_end[keep]))) / tg.range_rad
        terms = {"tracking": (ca.sumsqr(r) / d.objective["tracking"], d.objective["tracking"])}
        other = 0
        fixed = d.pulse_width_us if d.amplitude == "intensity" else d.intensity_mA
        for name in ("charge", "smoothness"):
            if name in d.objective:
                e = sum((charge_term(Zm[k, :].T, d.amplitude, fixed, d.i_max, d.pw_max) if name == "charge"
                         else smoothness_term(Zm[k, :].T)) for k in range(Kd))
                terms[name] = (e, d.objective[name])
                other = other + d.objective[name] * e
        if "fibre_time" in d.objective:
            gaps = np.diff(d.times)
            delta = ca.DM(np.append(gaps, gaps.mean() if gaps.size else d.horizon_s - d.times[0]))
            zs = ca.SX.sym("z")
            e = 0
            for k, m in enumerate(self.designed):
                a = ca.Function("alpha", [zs], [sur.surrogates[m].alpha(zs)]).map(n)(Zm[k, :])
                e = e + ca.mtimes(a, delta) / d.horizon_s
            terms["fibre_time"] = (e, d.objective["fibre_time"])
            other = other + d.objective["fibre_time"] * e
        f = ca.sumsqr(r) + other
        self._terms = ca.Function("terms", [v], [e for e, _ in terms.values()])
        self._term_names = [(k, w_) for k, (_, w_) in terms.items()]
        self._decode = ca.Function("decode", [v], [Zm.T])
        opts = ipopt_options(d.solver)
        # the adaptive barrier update: with the monotone one IPOPT stalled at mu ~ 1e-4 (the objective
        # itself ~1e-4 there) for 45 iterations on the knee to 30 deg (56 in all, against 9)
        opts["ipopt"]["mu_strategy"] = "adaptive"
        pvec = ca.MX.zeros(0, 1)
        if d.solver.hessian != "exact":   # the exact Hessian differentiates CasADi's own g twice
            opts["jac_g"] = self._jac = ca.Function("nlp_jac_g", [v, pvec], [g, Jg], ["x", "p"], ["g", "jac_g_x"])
        self._g = ca.Function("nlp_g", [v], [g])
        if d.solver.hessian == "gauss-newton":
            opts["hess_lag"] = gauss_newton_hessian(v, f, g, r, pvec)
        elif d.solver.hessian == "limited-memory":
            opts["ipopt"]["hessian_approximation"] = "limited-memory"
        self.solver = ca.nlpsol("design_fes_joint", "ipopt", {"x": v, "f": f, "g": g, "p": pvec}, opts)

    def _shares_in(self, Zm, j: int):
        """Every muscle's shares (n_w,) at pulse ``j`` (-1: none), the designed ones' of Zm (Kd, n)."""
        if j < 0:
            return ca.DM.zeros(self.sur.n_w, 1)
        parts = []
        for m, s in enumerate(self.sur.surrogates):
            parts.append(self._shares_fn[m](Zm[self.designed.index(m), j]) if m in self.designed else ca.DM.zeros(s.G, 1))
        return ca.vertcat(*parts)

    def _interval_jacobian(self, f: ca.Function) -> ca.Function:
        """An interval of the designed stimuli: (x, c, z_prev (Kd), z (Kd), pulse, prev_on, on) ->
        (x1, d x1 / d[x, z_prev, z]), the shares w(z) of each designed muscle computed inside
        (:meth:`ocp.model.Surrogate.shares`; ``prev_on`` / ``on`` = 0: no pulse yet, no shares),
        silent muscles without shares; dense."""
        sur, Kd = self.sur, len(self.designed)
        x, c = ca.SX.sym("x", sur.n_x), ca.SX.sym("c", sur.n_c)
        zp, z = ca.SX.sym("z_prev", Kd), ca.SX.sym("z", Kd)
        pulse, prev_on, on = ca.SX.sym("pulse"), ca.SX.sym("prev_on"), ca.SX.sym("on")
        wp, w = [], []
        for m, s in enumerate(sur.surrogates):
            if m in self.designed:
                k = self.designed.index(m)
                wp.append(prev_on * s.shares(zp[k])[0])
                w.append(on * s.shares(z[k])[0])
            else:
                wp.append(ca.SX.zeros(s.G)), w.append(ca.SX.zeros(s.G))
        x1 = f(x, c, ca.vertcat(*wp), ca.vertcat(*w), pulse)[0]
        J = ca.densify(ca.jacobian(x1, ca.vertcat(x, zp, z)))
        return ca.Function(f.name() + "_z", [x, c, zp, z, pulse, prev_on, on], [x1, J])

    def _constraint_jacobian(self, v, jacs, prev, index, scale, n_z: int) -> ca.MX:
        """The continuity constraints' Jacobian, assembled from the intervals' Jacobians (rows and
        columns scaled as the constraints and the states are; :class:`ocp.nlp.Triplets`)."""
        nx, N, Kd = self.sur.n_x, self.N, len(self.designed)
        trip = Triplets()
        Sc = ca.DM(scale)
        zcols = lambda j: j * Kd + np.arange(Kd)   # noqa: E731  Z is pulse-major
        for kk in range(N):
            Jk = ca.mtimes(ca.diag(1.0 / Sc), jacs[kk])
            rows = np.arange(kk * nx, (kk + 1) * nx)
            if kk >= 1:
                trip.place(rows, n_z + np.arange((kk - 1) * nx, kk * nx), ca.mtimes(Jk[:, :nx], ca.diag(Sc)))
            trip.place_diag(rows, n_z + np.arange(kk * nx, (kk + 1) * nx), -1.0)
            Jzp, Jz = Jk[:, nx:nx + Kd], Jk[:, nx + Kd:nx + 2 * Kd]
            jp, j = prev[kk], index[kk]
            if j >= 0 and jp == j:          # no pulse: the same shares before and in it
                trip.place(rows, zcols(j), Jzp + Jz)
                continue
            if jp >= 0:
                trip.place(rows, zcols(jp), Jzp)
            if j >= 0:
                trip.place(rows, zcols(j), Jz)
        return trip.matrix(nx * N, v.numel())

    def full_z(self, Z: np.ndarray) -> np.ndarray:
        """Z of the designed muscles (n, K_designed) as every muscle's (n, K), silent ones 0."""
        out = np.zeros((Z.shape[0], len(self.d.muscles)))
        out[:, self.designed] = Z
        return out

    def decode(self, v: np.ndarray) -> np.ndarray:
        return np.asarray(self._decode(v)).reshape(self.d.n, len(self.designed))

    def terms(self, v: np.ndarray) -> dict:
        vals = self._terms(v)
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        return {name: {"weight": w, "value": float(val)} for (name, w), val in zip(self._term_names, vals)}


# ============================================================================ the result

@dataclass
class JointDesignResult(TableResult):
    """A solved joint design: the designed muscles' schedules, the angles (rad) on the exact model's
    1 ms grid ``time_s``: target (NaN outside its span), the surrogate's prediction and the exact
    re-simulation; their RMSE (deg) and NRMSE (eq 29) against the target."""

    schedules: dict
    amplitude: str
    joint: str
    status: str
    iterations: int
    objective: float
    terms: dict
    time_s: np.ndarray
    target_rad: np.ndarray
    predicted_rad: np.ndarray
    exact_rad: np.ndarray
    rmse_predicted_deg: float
    rmse_exact_deg: float
    model_gap_deg: float
    nrmse_predicted: float
    nrmse_exact: float
    reach: dict
    build_s: float
    solve_s: float
    resimulate_s: float
    check_s: float
    exact: JointResult = field(repr=False, default=None)
    prediction: JointPrediction = field(repr=False, default=None)
    info: dict = field(default_factory=dict)

    csv_formats = "%.9g"

    def table(self) -> dict:
        """One row per pulse: ``time_s, intensity_mA, pulse_width_us`` (one designed muscle), or
        ``time_s`` and ``<muscle>_intensity_mA, <muscle>_pulse_width_us`` per designed muscle."""
        scheds = list(self.schedules.items())
        out = {"time_s": scheds[0][1].time_s}
        for name, s in scheds:
            pre = "" if len(scheds) == 1 else f"{name}_"
            out[f"{pre}intensity_mA"] = s.intensity_mA
            out[f"{pre}pulse_width_us"] = s.pulse_width_us
        return out

    def column_info(self) -> list[dict]:
        return columns(list(self.table()), {"time_s": ("s", "time of the pulse")})

    def sidecar_extra(self) -> dict:
        return {"design": {"status": self.status, "iterations": self.iterations, "objective": self.objective,
                           "terms": self.terms, "amplitude": self.amplitude, "joint": self.joint,
                           "rmse_predicted_deg": self.rmse_predicted_deg, "rmse_exact_deg": self.rmse_exact_deg,
                           "model_gap_deg": self.model_gap_deg, "nrmse_predicted": self.nrmse_predicted,
                           "nrmse_exact": self.nrmse_exact, "reach": {k: v for k, v in self.reach.items()},
                           "charge_nC": {k: s.charge_nC for k, s in self.schedules.items()},
                           "check_s": self.check_s, "build_s": self.build_s, "solve_s": self.solve_s,
                           "resimulate_s": self.resimulate_s, **{k: v for k, v in self.info.items()}}}

    TRAJECTORY = ("time_s", "q_target_{j}_rad", "q_{j}_rad")

    def trajectory_columns(self) -> list[str]:
        return [c.format(j=self.joint) for c in self.TRAJECTORY]

    def trajectory_to_csv(self, path: str | os.PathLike, sidecar: bool = True, **provenance) -> None:
        """``time_s, q_target_<joint>_rad, q_<joint>_rad`` (the exact re-simulation; the target empty
        outside its span), atomically; with ``sidecar`` its ``<stem>.json`` (the prediction's
        and the exact model's RMSE there)."""
        names = self.trajectory_columns()
        info = columns(names, {"time_s": ("s", "time on the exact model's output grid"),
                               names[1]: ("rad", f"the target {self.joint} angle (flexion-positive)"),
                               names[2]: ("rad", f"the {self.joint} angle of the exact model on the skeleton")})
        extra = {**self.sidecar_extra(), **(provenance.pop("extra", None) or {})}
        write_table(path, dict(zip(names, (self.time_s, self.target_rad, self.exact_rad))), info,
                    ("%.6g", "%.9g", "%.9g"), blank_nan=(names[1],), sidecar=sidecar, extra=extra, **provenance)

    def summary(self) -> str:
        ch = ", ".join(f"{k} {s.charge_nC:.4g} nC" for k, s in self.schedules.items())
        r = self.reach
        miss = (f"; WARNING: {r['message']}; the design tracked the target clipped to [{r['tracked_lo_deg']:.1f}, "
                f"{r['tracked_hi_deg']:.1f}] deg" if not r.get("reachable", True) else "")
        return (f"{self.status}, {self.iterations} iterations; build {self.build_s:.2f} s, solve {self.solve_s:.2f} s; "
                f"{next(iter(self.schedules.values())).n_pulses} pulses, charge {ch}; {self.joint} angle RMSE vs "
                f"target: predicted {self.rmse_predicted_deg:.2f} deg, exact {self.rmse_exact_deg:.2f} deg (NRMSE "
                f"{100 * self.nrmse_predicted:.2f} %, {100 * self.nrmse_exact:.2f} %; prediction vs exact "
                f"{self.model_gap_deg:.2f} deg){miss}")

    def plot(self, path: str | os.PathLike | None = None, title: str | None = None):
        """The target, predicted and exact angle (deg), and each designed muscle's pulses."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
        a0.plot(self.time_s, np.degrees(self.target_rad), "k--", lw=1.4, label="target")
        a0.plot(self.time_s, np.degrees(self.predicted_rad), "C0", lw=1.0,
                label=f"predicted (RMSE {self.rmse_predicted_deg:.2f} deg)")
        a0.plot(self.time_s, np.degrees(self.exact_rad), "C3", lw=1.0, alpha=0.85,
                label=f"exact model (RMSE {self.rmse_exact_deg:.2f} deg)")
        a0.set_ylabel(f"{self.joint} flexion (deg)")
        a0.invert_yaxis() if self.joint == "knee" else None   # extension upward
        a0.legend(fontsize=8)
        unit = "intensity (mA)" if self.amplitude == "intensity" else "pulse width (us)"
        for k, (name, s) in enumerate(self.schedules.items()):
            y = s.intensity_mA if self.amplitude == "intensity" else s.pulse_width_us
            a1.plot(s.time_s, y, "o-", color=f"C{k + 2}", ms=2, lw=0.8, label=name)
        a1.set_ylabel(unit)
        a1.set_ylim(bottom=0)
        a1.set_xlabel("time (s)")
        a1.legend(fontsize=8)
        a0.set_title(title or f"designed FES on the {self.joint}: exact-model angle RMSE {self.rmse_exact_deg:.2f} deg\n"
                     f"(IPOPT: {self.status}, {self.iterations} iterations)", fontsize=9)
        return finish_figure(fig, path, dpi=120)


# ============================================================================ config tables

#: The target shapes of a joint design's ``[target]`` table and their keys (the first ``required`` required).
TARGET_SHAPES = {"ramp_hold_return": (("angle_deg", "ramp_s", "hold_s", "return_s", "onset_s", "duration_s"), 3),
                 "points": (("time_s", "angle_deg"), 2), "csv": (("path",), 1)}


def joint_target_from_spec(spec: Mapping, base_dir: str | os.PathLike, q0_rad: float, joint: str) -> JointTarget:
    """A :class:`JointTarget` from a config table: ``shape = "ramp_hold_return"`` (``angle_deg``,
    ``ramp_s``, ``hold_s``, optional ``return_s``, ``onset_s``, ``duration_s``; from and back to the
    posture ``q0_rad``), ``"points"`` (``time_s``, ``angle_deg`` lists) or ``"csv"`` (``path``, columns
    ``time_s,q_<joint>_rad``, relative to ``base_dir``). Angles in deg (the joint's coordinate)."""
    if not isinstance(spec, Mapping):
        raise InputError("target", f"expected a table, got {spec!r}", "{ shape = ..., ... }")
    spec = dict(spec)
    shape = spec.pop("shape", None)
    if shape not in TARGET_SHAPES:
        raise InputError("target.shape", f"{shape!r} on a joint", ", ".join(TARGET_SHAPES))
    keys, required = TARGET_SHAPES[shape]
    for k in spec:
        if k not in keys:
            raise InputError(f"target.{k}", f"unknown key for shape {shape!r}", ", ".join(("shape",) + keys))
    for k in keys[:required]:
        if k not in spec:
            raise InputError(f"target.{k}", "missing", f"required for shape {shape!r}")
    if shape == "csv":
        p = spec["path"]
        if not isinstance(p, str) or not p.strip():
            raise InputError("target.path", f"expected a file path, got {p!r}")
        p = os.path.expanduser(p)
        return JointTarget.from_csv(p if os.path.isabs(p) else os.path.join(os.fspath(base_dir), p), joint)
    if shape == "points":
        for k in ("time_s", "angle_deg"):
            if not isinstance(spec[k], list) or not all(is_finite(x) for x in spec[k]):
                raise InputError(f"target.{k}", f"expected a list of numbers, got {spec[k]!r}", "[x0, x1, ...]")
        return JointTarget(spec["time_s"], np.radians(spec["angle_deg"]), joint, "points")
    for k, v in spec.items():
        if not is_finite(v):
            raise InputError(f"target.{k}", f"expected a number, got {v!r}")
    return JointTarget.ramp_hold_return(q0_rad, math.radians(spec["angle_deg"]), spec["ramp_s"], spec["hold_s"],
                                        spec.get("return_s"), spec.get("onset_s", 0.0), spec.get("duration_s"), joint)

"""Stimulation-schedule design by optimal control: the NLP, its solution, the exact re-simulation.

    design = StimulationDesign(muscle, params, target, train=PulseTrain(30, 20.0, 0.0),
                               decision=("intensity",), objective={"tracking": 1.0})
    result = design.solve()          # DesignResult; raises SolverError if IPOPT fails
    result.to_csv("schedule.csv"); result.forces_to_csv("forces.csv"); result.plot("design.png")

Decision variables: ``"intensity"`` (mA) or ``"pulse_width"`` (us) of every pulse (which one also
says whether eq 4 or eq 3 sets the recruitment), optionally with ``"timing"`` (the n - 1
inter-pulse intervals; the first pulse stays at the train's onset) or ``"frequency"`` (one common
interval); ``"timing"``/``"frequency"`` alone keep the stimulus fixed. The pulse count is fixed.

Objective: a weighted sum of dimensionless terms (``objective={name: weight}``, or ``{name:
{"weight": w, ...}}`` for the terms with settings):

* ``tracking``: mean over the target's time span of ((F - F_target) / F_ref)^2, F_ref the
  target's peak (its square root is an RMS error relative to the peak), sample by sample;
  ``{"mode": "interval_mean"}``: the same on the mean force of each inter-pulse interval (the
  ripple of an unfused contraction, which no schedule of these pulses removes, is then no error);
* ``plateau``: hold ``force_N`` on ``[t0_s, t1_s]``: the mean force of each inter-pulse interval
  (its part in the window) against the level (``force_N`` default: the target's mean there);
* ``instants``: mean of ((F(t_k) - F_k) / F_ref)^2, ``{"time_s": [...], "force_N": [...]}``
  (forces default: the target at those instants);
* ``charge``: sum of intensity x pulse width (nC) over n i_max pw_max (the largest possible);
* ``fibre_time``: recruited fibre-time, sum of alpha_j (eq 3/4) times the time to the next pulse
  (the last pulse: the mean interval), over the horizon: the mean recruited fraction (fatigue proxy);
* ``smoothness``: mean squared change of the normalised stimulus between consecutive pulses.

Constraints: per-pulse bounds on the designed stimulus, bounds on the interval (or frequency),
an optional upper bound ``force_max_N`` on the tracked force at every sample of the
surrogate (the exact re-simulation can exceed it a little: the summary then warns with its peak).

Transcription (:class:`_NLP`): multiple shooting, one shooting interval per pulse, from its calcium
arrival (pulse + tau_D) to the next, and the stretch after the last pulse in pieces no longer
than an inter-pulse interval; every interval is the same SX Function of the surrogate
(:class:`ocp.model.Surrogate`: n_sub steps of the forward scheme), ``map``-ped over the intervals.
The scaled states at the interval starts and the sampled force are variables ("lifted"); the
constraint Jacobian is assembled from one explicit Jacobian of the interval Function. IPOPT with
MUMPS. With free timing (``SolverOptions.transcription``, default "single-shooting" then) the
intervals are chained (``mapaccum``): the only variables are the stimuli and the interval lengths
(scaled by their upper bound), so every iterate is a simulation and IPOPT's line search works on
the objective itself; the first h_min of every interval keeps fixed steps (``Surrogate.interval``,
``split``). "multiple-shooting" with free timing makes the calcium filters shooting states too.

Hessian (``SolverOptions.hessian``): ``"gauss-newton"`` (default): 2 J_r^T J_r of the
least-squares residuals, which are functions of the lifted force samples, stimuli and intervals
only, plus the exact Hessian of the other terms; the constraints' curvature is left out. It needs
no second derivative of the interval Function (the expensive part: its Jacobian is ~600 k
instructions for a 50-step quadriceps interval), is positive semi-definite and exact at a
zero-residual fit, which a reachable target gives: 6-7 iterations (benchmarks/bench_ocp.py). When
the residual cannot vanish (a plateau held by an unfused contraction) it converges linearly and
may stop at "Solved_To_Acceptable_Level" (see :class:`SolverOptions`). ``"exact"``: CasADi's exact
Hessian of the Lagrangian (robust, ~10x slower to build and per iteration). ``"limited-memory"``:
IPOPT's L-BFGS.

Free timing is harder: the force depends on the pulse times through fast twitches and, in this
model, through the tendon's resonance (for the quadriceps 2 pi / sqrt(k_s1 / m) = 40 ms: the mean
force at 2.2 mA is 60 N at 25 Hz but 83 N at 20 Hz), so the problem is far from convex in the
times and has genuine local minima. What made it fail (measured, fusion_M1 with 40 units, 8 pulses
at 2.4 mA holding a 20 Hz 12-pulse train's plateau over [0.2, 0.6] s, evenly spaced: -30.6 %):

* the lifted multiple-shooting steps: IPOPT took scaled steps of 1-9 with the continuity
  constraints linearised, and the constraint violation oscillated between 0.1 and 2 (100 iterations,
  Maximum_Iterations_Exceeded, 54 s). Single shooting (above) keeps every iterate feasible.
* Gauss-Newton: the plateau of an unfused contraction is a large-residual fit, the neglected
  residual curvature dominates and the line search backtracks to 1/64 at every iteration (single
  shooting: 318 iterations, still Maximum_Iterations_Exceeded; exact Hessian: 155 iterations, 46 s).
  Free timing therefore uses L-BFGS (``hessian`` default "limited-memory" then), with stricter
  acceptance (``acceptable_iter`` 15, ``acceptable_obj_change_tol`` 1e-6: the defaults 5 and 1e-4
  stopped the tracking example after 18 iterations, worse than its warm start).
* kinks in the pulse times: finite differences of the objective along one interval (steps of 10
  us) showed its curvature jumping by up to 200 % of its mean, from |eps_dot| (rounded over only
  1e-3 /s at sharpness 100: every zero crossing of the strain rate that slides across a step
  midpoint is a kink; ``timing_sharpness`` = 10 with free timing), from the window's linear ramps
  (samples crossing their corners; now C2 ramps of ``timing_ramp`` steps), from the per-interval
  plateau residual sum(w e) / sqrt(tot), whose derivative is infinite as an interval enters the
  window (now sqrt(tot + dt)), and, less, from the exactly placed eq-6 crossing (rounded over
  ``activation_width`` U_c with free timing, :func:`neuromech.scheme.active_integral_smooth`);
  together the jitter fell 5-8 fold.
* the proximal rounds (``timing_proximal``, ``timing_rounds``: each solve adds rho |eta - eta_c|^2
  on the scaled intervals, the centre moves to the solution; "Timing_Not_Settled" if the rounds ran
  out before the largest move fell below ``timing_settle``) were a trust region for the lifted
  steps; with single shooting they are off by default (they led to a worse local minimum, -21 %
  instead of -8.7 % on the case above), with multiple shooting the weight is 0.1.

Result on that case: Solve_Succeeded after 55 iterations, solve 1.6 s, exact mean force -8.7 % (a
10 ms doublet), the plateau error on the exact model 0.0094 against 0.068 evenly spaced
(tests/test_ocp.py). examples/ocp_free_timing.py (500 units, intensities and times, tracking):
73 iterations, solve 3.7 s, tracking NRMSE 15.45 % -> 13.24 % (before: Timing_Not_Settled, 52-56
iterations, 12-19 s, 14.27 %). Warm-start free timing from a fixed-timing design.

Every solution is re-simulated with :func:`neuromech.simulate` (the exact forward model); the
result holds the optimiser's prediction and the exact force and their NRMSE (eq 29) against the
target. A failed solve raises :class:`neuromech.errors.SolverError` with IPOPT's return status and
the last iterate (a :class:`Schedule`).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from neuromech import scheme
from neuromech.anatomy import Muscle
from neuromech.errors import InputError, SolverError, check_int
from neuromech.mechanics import MechanicsParams
from neuromech.metrics import nrmse
from neuromech.parameters import Parameters
from neuromech.recruitment import MAX_TRAIN_HZ, Stimulation, recruitment_fraction
from neuromech.result import Result, atomic_write_text, finish_figure
from neuromech.simulate import simulate

from .model import Surrogate, SurrogateOptions
from .targets import Target

DECISIONS = ("intensity", "pulse_width", "timing", "frequency")
OBJECTIVES = ("tracking", "plateau", "instants", "charge", "fibre_time", "smoothness")
HESSIANS = ("gauss-newton", "exact", "limited-memory")
TRANSCRIPTIONS = ("multiple-shooting", "single-shooting")
#: Most pulses of one design, and most surrogate steps over the horizon (measured: a 600 s horizon,
#: 0.6 s typed in ms, passed 3.5 GB after 150 s; 100 pulses design in ~2 s).
MAX_DESIGN_PULSES = 2000
MAX_SURROGATE_STEPS = 2e5
#: IPOPT return statuses accepted as a solution.
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


# ============================================================================ inputs

@dataclass(frozen=True)
class PulseTrain:
    """``n_pulses`` pulses at ``onset_s + j / frequency_Hz`` (the initial guess if timing is free)."""

    n_pulses: int
    frequency_Hz: float = 20.0
    onset_s: float = 0.0

    def times(self) -> np.ndarray:
        return self.onset_s + np.arange(self.n_pulses) / self.frequency_Hz


#: Ranges of the integer solver settings (checked before any work; IPOPT reads 32-bit ints, and a
#: value past 2^31 used to wrap silently): max_iter: 1e6 iterations is hours for the largest
#: designs (IPOPT's default is 3000); acceptable_iter: IPOPT's default 15; timing_rounds: each round
#: is a whole solve; print_level: IPOPT's 0..12.
INT_RANGES = {"max_iter": (0, 10**6), "acceptable_iter": (1, 10**4), "timing_rounds": (1, 1000),
              "print_level": (0, 12)}


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT and surrogate settings.

    ``dt_s``: the surrogate's largest step; None: min(1 ms, 0.5 / omega) when tracking F_c,
    min(1 ms, 0.25 / omega) for F_e, omega = sqrt(k_s1 / m) the tendon's natural frequency (measured:
    then the surrogate's force is within ~0.5 % NRMSE of the forward model's at fixed recruitment).
    ``tol``: IPOPT's tolerance; a run also ends "Solved_To_Acceptable_Level" after
    ``acceptable_iter`` consecutive iterations with the NLP error below ``acceptable_tol``, the
    (scaled) constraint violation below 1e-2 and the objective changing by less than
    ``acceptable_obj_change_tol`` (relative): Gauss-Newton converges only linearly, or stalls a
    little above IPOPT's tolerance, when the residual cannot vanish (e.g. a plateau held by an
    unfused contraction); the exact re-simulation of every result shows what was reached.
    ``hessian``, ``transcription``, ``timing_proximal``, ``acceptable_iter``,
    ``acceptable_obj_change_tol``: None picks the default for the design (:meth:`resolved`: fixed
    timing multiple shooting, Gauss-Newton, 5, 1e-4; free timing single shooting, L-BFGS, no proximal
    term, 15, 1e-6). Free timing only: ``timing_sharpness`` replaces ``sharpness`` (|eps_dot| and
    omega), ``activation_width`` rounds the eq-6 switch (fraction of U_c; None: exact placement),
    ``timing_ramp`` is the width of the objective windows' ramps in steps (see the module docstring).
    Other settings: :class:`ocp.model.SurrogateOptions`. Integer settings and their ranges:
    :data:`INT_RANGES` (``max_iter`` [0, 1e6], ``acceptable_iter`` [1, 1e4], ``timing_rounds``
    [1, 1000], ``print_level`` [0, 12], IPOPT's own)."""

    hessian: str | None = None
    max_iter: int = 100
    tol: float = 1e-6
    acceptable_tol: float = 1e-2
    acceptable_iter: int | None = None
    acceptable_obj_change_tol: float | None = None
    print_level: int = 0
    dt_s: float | None = None
    sharpness: float = 100.0
    membership_width: float | None = None
    transfer_width: float = 0.02
    timing_proximal: float | None = None
    timing_rounds: int = 6
    timing_settle: float = 5e-3
    transcription: str | None = None
    timing_sharpness: float = 10.0
    activation_width: float | None = 0.05
    timing_ramp: float = 3.0

    def check(self) -> None:
        if self.transcription is not None and self.transcription not in TRANSCRIPTIONS:
            raise InputError("solver.transcription", f"unknown {self.transcription!r}", ", ".join(TRANSCRIPTIONS))
        if self.hessian is not None and self.hessian not in HESSIANS:
            raise InputError("solver.hessian", f"unknown {self.hessian!r}", ", ".join(HESSIANS))
        for k, (lo, hi) in INT_RANGES.items():   # IPOPT takes 32-bit ints: ranges well inside
            v = getattr(self, k)
            if v is None and k == "acceptable_iter":
                continue
            check_int(f"solver.{k}", v, lo, hi)
        for k in ("tol", "acceptable_tol", "acceptable_obj_change_tol"):
            v = getattr(self, k)
            if v is None and k == "acceptable_obj_change_tol":
                continue
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"solver.{k}", f"{v!r} <= 0 or not finite", "> 0")
        for k in ("timing_proximal", "timing_settle", "transfer_width", "sharpness", "timing_sharpness", "timing_ramp"):
            v = getattr(self, k)
            if v is None and k == "timing_proximal":
                continue
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0):
                raise InputError(f"solver.{k}", f"{v!r} < 0 or not finite", ">= 0")
        mw = self.membership_width
        if mw is not None and not (isinstance(mw, (int, float)) and not isinstance(mw, bool) and np.isfinite(mw)
                                   and 0 < mw < 1):
            raise InputError("solver.membership_width", f"{mw!r} out of range", "(0, 1) (a recruited fraction) or None")
        a = self.activation_width
        if a is not None and not (isinstance(a, (int, float)) and not isinstance(a, bool) and np.isfinite(a) and 0 < a < 1):
            raise InputError("solver.activation_width", f"{a!r} out of range", "(0, 1) or None")
        if self.dt_s is not None and not (isinstance(self.dt_s, (int, float)) and np.isfinite(self.dt_s) and 0 < self.dt_s <= 0.01):
            raise InputError("solver.dt_s", f"{self.dt_s!r} out of range", "(0, 0.01] s")

    def resolved(self, free_timing: bool) -> "SolverOptions":
        """The defaults that depend on whether the pulse times are free (None fields): fixed timing:
        multiple shooting, Gauss-Newton; free timing: single shooting, L-BFGS, no proximal term
        (multiple shooting: proximal weight 0.1)."""
        tr = self.transcription or ("single-shooting" if free_timing else "multiple-shooting")
        hs = self.hessian or ("limited-memory" if free_timing else "gauss-newton")
        px = self.timing_proximal if self.timing_proximal is not None else (0.1 if tr == "multiple-shooting" else 0.0)
        ai = self.acceptable_iter if self.acceptable_iter is not None else (15 if free_timing else 5)
        ao = self.acceptable_obj_change_tol if self.acceptable_obj_change_tol is not None else (
            1e-6 if free_timing else 1e-4)
        return replace(self, transcription=tr, hessian=hs, timing_proximal=px, acceptable_iter=ai,
                       acceptable_obj_change_tol=ao)

    def surrogate_options(self, params: Parameters, quantity: str = "F_c", free_timing: bool = False) -> SurrogateOptions:
        mp = MechanicsParams.from_parameters(params)
        omega = scheme.strain_omega(mp.k_s1, mp.m)   # the tendon's: sets the default step
        omega_max = scheme.strain_omega(mp.k_s1, mp.m, float(params["mechanics"]["k_max_N_per_m"]))  # fully active
        dt = self.dt_s
        if dt is None:
            dt = min(1e-3, (0.5 if quantity == "F_c" else 0.25) / omega, 0.5 * scheme.VERLET_LIMIT / omega_max)
        elif dt * omega >= 1.0 or dt * omega_max >= scheme.VERLET_LIMIT:  # Stormer-Verlet: unstable at omega dt = 2
            lim = min(1.0 / omega, scheme.VERLET_LIMIT / omega_max)
            raise InputError("solver.dt_s", f"{dt:g} s: omega dt = {dt * omega:.2f} for the tendon, "
                             f"{dt * omega_max:.2f} fully active (omega {omega:.0f} / {omega_max:.0f} rad/s)",
                             f"< {lim:.3g} s")
        so = SurrogateOptions(dt_max_s=float(dt), sharpness=self.timing_sharpness if free_timing else self.sharpness,
                              membership_width=self.membership_width, transfer_width=self.transfer_width,
                              activation_width=self.activation_width if free_timing else None)
        so.check()
        return so


@dataclass
class Schedule:
    """A pulse schedule: times (s), intensities (mA) and pulse widths (us), one entry per pulse."""

    time_s: np.ndarray
    intensity_mA: np.ndarray
    pulse_width_us: np.ndarray

    def __post_init__(self):
        for k in ("time_s", "intensity_mA", "pulse_width_us"):
            setattr(self, k, _float_array(f"schedule.{k}", getattr(self, k)))
        if not self.time_s.size == self.intensity_mA.size == self.pulse_width_us.size:
            raise InputError("schedule", f"{self.time_s.size} times, {self.intensity_mA.size} intensities, "
                             f"{self.pulse_width_us.size} pulse widths", "one of each per pulse")

    @property
    def n_pulses(self) -> int:
        return int(self.time_s.size)

    @property
    def charge_nC(self) -> float:
        """Total charge, sum of intensity x pulse width (mA us = nC)."""
        return float(np.sum(self.intensity_mA * self.pulse_width_us))

    def stimulation(self, amplitude: str, params: Parameters) -> Stimulation:
        """The neuromech Stimulation: the recruitment comes from eq 4 (intensity) or eq 3 (width)."""
        if amplitude == "intensity":
            return Stimulation.from_pulses(self.time_s, intensity_mA=np.clip(self.intensity_mA, 0, None), params=params)
        return Stimulation.from_pulses(self.time_s, pulse_width_us=np.clip(self.pulse_width_us, 0, None), params=params)

    COLUMNS = ("time_s", "intensity_mA", "pulse_width_us")

    def column_info(self) -> list[dict]:
        """Each column's name, unit and meaning (:func:`neuromech.provenance.columns`)."""
        from neuromech.provenance import columns

        return columns(self.COLUMNS, {"time_s": ("s", "time of the pulse")})

    def to_dataframe(self):
        """One row per pulse: ``time_s, intensity_mA, pulse_width_us`` (pandas, imported here)."""
        from neuromech.provenance import dataframe

        return dataframe({c: getattr(self, c) for c in self.COLUMNS}, self.column_info())

    def to_csv(self, path: str | os.PathLike, sidecar: bool = True, **provenance) -> None:
        """``time_s,intensity_mA,pulse_width_us``, one row per pulse, atomically; with ``sidecar``
        its ``<stem>.json`` (:func:`neuromech.provenance.write_sidecar`'s keywords)."""
        rows = "\n".join(f"{t:.9g},{i:.9g},{w:.9g}" for t, i, w in
                         zip(self.time_s, self.intensity_mA, self.pulse_width_us))
        atomic_write_text(path, ",".join(self.COLUMNS) + "\n" + rows + "\n")
        if sidecar:
            from neuromech.provenance import write_sidecar

            extra = dict(provenance.pop("extra", None) or {})
            extra.setdefault("n_pulses", self.n_pulses)
            extra.setdefault("charge_nC", self.charge_nC)
            write_sidecar(path, self.column_info(), extra=extra, **provenance)

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> "Schedule":
        from neuromech.loaders import csv_columns, read_csv_rows

        p = os.fspath(path)
        if not os.path.isfile(p):
            raise InputError("warm_start", f"{p}: file not found", "a time_s,intensity_mA,pulse_width_us CSV")
        header, rows = read_csv_rows(p)
        if header != ["time_s", "intensity_mA", "pulse_width_us"]:
            raise InputError("warm_start", f"{p}: header {','.join(header)!r}", "time_s,intensity_mA,pulse_width_us")
        if not rows:
            raise InputError("warm_start", f"{p}: no data row", ">= 1 row")
        t, i, w = csv_columns(p, rows, 3, ("time_s", "intensity_mA", "pulse_width_us"))
        return cls(t, i, w)


# ============================================================================ result

@dataclass
class DesignResult:
    """A solved design. Forces in N on the exact model's 1 ms grid ``time_s``."""

    schedule: Schedule
    amplitude: str
    quantity: str
    status: str
    iterations: int
    objective: float
    terms: dict
    time_s: np.ndarray
    target_N: np.ndarray           # NaN outside the target's time span
    predicted_N: np.ndarray        # the surrogate (the optimiser's model)
    exact_N: np.ndarray            # neuromech.simulate
    nrmse_predicted: float
    nrmse_exact: float
    model_gap: float               # NRMSE of the prediction against the exact force (eq 29; if that
    #                                 force is constant, the RMS difference over the target's range)
    max_force_N: float             # peak force under maximal stimulation (exact model)
    build_s: float
    solve_s: float
    resimulate_s: float
    exact: Result = field(repr=False, default=None)
    info: dict = field(default_factory=dict)

    FORCE_COLUMNS = ("time_s", "target_N", "predicted_N", "exact_N")

    def _design_info(self) -> dict:
        return {"design": {"status": self.status, "iterations": self.iterations, "objective": self.objective,
                           "terms": self.terms, "amplitude": self.amplitude, "quantity": self.quantity,
                           "nrmse_predicted": self.nrmse_predicted, "nrmse_exact": self.nrmse_exact,
                           "model_gap": self.model_gap, "max_force_N": self.max_force_N,
                           "build_s": self.build_s, "solve_s": self.solve_s, "resimulate_s": self.resimulate_s}}

    def to_csv(self, path: str | os.PathLike, sidecar: bool = True, **provenance) -> None:
        """The schedule: ``time_s,intensity_mA,pulse_width_us`` (and its sidecar, with the design's
        status and NRMSEs)."""
        provenance["extra"] = {**self._design_info(), **(provenance.get("extra") or {})}
        self.schedule.to_csv(path, sidecar, **provenance)

    def forces_column_info(self) -> list[dict]:
        from neuromech.provenance import columns

        return columns(self.FORCE_COLUMNS, {"time_s": ("s", "time on the exact model's output grid")})

    def forces_dataframe(self):
        """``time_s, target_N, predicted_N, exact_N`` as a pandas DataFrame (target NaN outside its span)."""
        from neuromech.provenance import dataframe

        return dataframe({"time_s": self.time_s, "target_N": self.target_N, "predicted_N": self.predicted_N,
                          "exact_N": self.exact_N}, self.forces_column_info())

    def to_dataframe(self):
        """The schedule, one row per pulse, as a pandas DataFrame (:meth:`forces_dataframe`: the forces)."""
        return self.schedule.to_dataframe()

    def forces_to_csv(self, path: str | os.PathLike, sidecar: bool = True, **provenance) -> None:
        """``time_s,target_N,predicted_N,exact_N`` (target empty outside its time span), atomically;
        with ``sidecar`` its ``<stem>.json``."""
        lines = [",".join(self.FORCE_COLUMNS)]
        for t, a, b, c in zip(self.time_s, self.target_N, self.predicted_N, self.exact_N):
            lines.append(f"{t:.6g},{'' if np.isnan(a) else f'{a:.8g}'},{b:.8g},{c:.8g}")
        atomic_write_text(path, "\n".join(lines) + "\n")
        if sidecar:
            from neuromech.provenance import write_sidecar

            extra = {**self._design_info(), **(provenance.pop("extra", None) or {})}
            write_sidecar(path, self.forces_column_info(), extra=extra, **provenance)

    def summary(self) -> str:
        s = self.schedule
        return (f"{self.status}, {self.iterations} iterations; build {self.build_s:.2f} s, solve {self.solve_s:.2f} s; "
                f"{s.n_pulses} pulses, charge {s.charge_nC:.4g} nC; NRMSE vs target: predicted "
                f"{100 * self.nrmse_predicted:.2f} %, exact {100 * self.nrmse_exact:.2f} % "
                f"(prediction vs exact {100 * self.model_gap:.2f} %)" + self._bound_note())

    def _bound_note(self) -> str:
        bound, peak = self.info.get("force_max_N"), self.info.get("exact_peak_N")
        if bound is None or peak is None or peak <= bound:
            return ""
        return (f"; WARNING: the exact force peaks at {peak:.4g} N, above the bound force_max_N = {bound:.4g} N "
                "(the bound holds on the optimiser's samples)")

    def plot(self, path: str | os.PathLike | None = None, title: str | None = None):
        """Target, predicted and exact force, and the pulses (stem plot of the stimulus)."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
        lab = "muscle force F_c" if self.quantity == "F_c" else "tendon force F_e"
        a0.plot(self.time_s, self.target_N, "k--", lw=1.4, label="target")
        a0.plot(self.time_s, self.predicted_N, "C0", lw=1.0, label=f"predicted (NRMSE {100 * self.nrmse_predicted:.1f} %)")
        a0.plot(self.time_s, self.exact_N, "C3", lw=1.0, alpha=0.85, label=f"exact model (NRMSE {100 * self.nrmse_exact:.1f} %)")
        a0.set_ylabel(f"{lab} (N)")
        a0.legend(fontsize=8)
        s = self.schedule
        y, unit = (s.intensity_mA, "intensity (mA)") if self.amplitude == "intensity" else (s.pulse_width_us, "pulse width (us)")
        a1.vlines(s.time_s, 0, y, color="C2", lw=1.2)
        a1.plot(s.time_s, y, "o", color="C2", ms=3)
        a1.set_ylabel(unit)
        a1.set_ylim(bottom=0)
        a1.set_xlabel("time (s)")
        a0.set_title(title or f"{self.status}: {s.n_pulses} pulses, {s.charge_nC:.3g} nC, {self.iterations} it, "
                     f"solve {self.solve_s:.2f} s", fontsize=9)
        return finish_figure(fig, path, dpi=120)


# ============================================================================ the design

def _finite(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and math.isfinite(x)


def _float_array(name: str, x) -> np.ndarray:
    """``x`` as a 1-D float array, or a one-line InputError naming ``name``."""
    try:
        return np.asarray(x, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(name, f"expected numbers, got {x!r}", "a list of numbers") from None


def _bounds(name: str, b, lo_allowed: float, hi_allowed: float, unit: str, lo_open: bool = False) -> tuple[float, float]:
    if b is None:
        return lo_allowed, hi_allowed
    try:
        lo, hi = b
    except (TypeError, ValueError):
        raise InputError(f"bounds.{name}", f"expected [min, max], got {b!r}", "[min, max]") from None
    if not (_finite(lo) and _finite(hi)):
        raise InputError(f"bounds.{name}", f"[{lo!r}, {hi!r}]: not finite numbers", "finite [min, max]")
    if lo > hi:
        raise InputError(f"bounds.{name}", f"min {lo:g} > max {hi:g}", "min <= max")
    bad_lo = lo <= lo_allowed if lo_open else lo < lo_allowed
    if bad_lo or hi > hi_allowed:
        br = "(" if lo_open else "["
        raise InputError(f"bounds.{name}", f"[{lo:g}, {hi:g}] outside the allowed range",
                         f"within {br}{lo_allowed:g}, {hi_allowed:g}] {unit}")
    return float(lo), float(hi)


class StimulationDesign:
    """A stimulation-schedule design problem; see the module docstring.

    ``muscle``, ``params``: the neuromech muscle and its parameters. ``target``: a
    :class:`ocp.targets.Target` (``scale="max"``: fractions of the force maximal stimulation
    produces). Pulses: ``train`` (:class:`PulseTrain`) or explicit ``time_s``. ``decision``: names
    from :data:`DECISIONS`. ``objective``: ``{name: weight}`` (names from :data:`OBJECTIVES`).
    Bounds: ``intensity_bounds_mA`` (default [0, i_max]), ``pulse_width_bounds_us`` ([0, pw_max]),
    ``interval_bounds_s`` ([0.01, 0.2]), ``frequency_bounds_Hz`` (the reciprocal of the interval
    bounds), ``force_max_N`` (None: no bound); a bound on a stimulus or interval that is not a
    decision is refused. The stimulus that is not designed is fixed at
    ``intensity_mA`` (default i_max) or ``pulse_width_us`` (default pw_max); ``amplitude`` (which of
    eq 4 / eq 3 recruits) follows from the decision, else defaults to "intensity". ``horizon_s``:
    end of the simulated time (default: the target's end). ``warm_start``: a :class:`Schedule` (or
    a CSV path) to start from. Every input is checked here, before any solve; the check of the
    target against the maximal force runs the exact model once.
    """

    def __init__(self, muscle: Muscle, params: Parameters, target: Target, *, train: PulseTrain | None = None,
                 time_s: Sequence[float] | None = None, decision: Sequence[str] = ("intensity",),
                 objective: Mapping | None = None, intensity_bounds_mA=None, pulse_width_bounds_us=None,
                 interval_bounds_s=None, frequency_bounds_Hz=None, force_max_N: float | None = None,
                 intensity_mA: float | None = None, pulse_width_us: float | None = None,
                 amplitude: str | None = None, horizon_s: float | None = None,
                 warm_start: Schedule | str | os.PathLike | None = None, solver: SolverOptions | None = None):
        t_check = time.perf_counter()
        if not isinstance(muscle, Muscle):
            raise InputError("muscle", f"expected a neuromech Muscle, got {type(muscle).__name__}")
        if not isinstance(params, Parameters):
            raise InputError("params", f"expected neuromech Parameters, got {type(params).__name__}")
        if not isinstance(target, Target):
            raise InputError("target", f"expected an ocp Target, got {type(target).__name__}")
        self.muscle, self.params = muscle, params
        s = params["stimulation"]
        self.i_max, self.pw_max = float(s["i_max_mA"]), float(s["pw_max_us"])
        self.solver = solver or SolverOptions()
        if not isinstance(self.solver, SolverOptions):
            raise InputError("solver", f"expected SolverOptions, got {type(self.solver).__name__}")
        self.solver.check()

        # -- decisions
        if isinstance(decision, str):
            decision = (decision,)
        if not isinstance(decision, (list, tuple)) or not all(isinstance(d, str) for d in decision):
            raise InputError("decision", f"expected a list of names, got {decision!r}", ", ".join(DECISIONS))
        dec = tuple(decision)
        for d in dec:
            if d not in DECISIONS:
                raise InputError("decision", f"unknown decision variable {d!r}", ", ".join(DECISIONS))
        if not dec:
            raise InputError("decision", "empty", "one or more of " + ", ".join(DECISIONS))
        if len(set(dec)) != len(dec):
            raise InputError("decision", f"repeated entries in {list(dec)}", "each name once")
        if "intensity" in dec and "pulse_width" in dec:
            raise InputError("decision", "intensity and pulse_width together: the recruitment (eq 3 or 4) "
                             "depends on one of them", "one of intensity, pulse_width")
        if "timing" in dec and "frequency" in dec:
            raise InputError("decision", "timing and frequency together", "one of timing, frequency")
        self.decision = dec
        amp_dec = "intensity" if "intensity" in dec else "pulse_width" if "pulse_width" in dec else None
        if amplitude is not None and amplitude not in ("intensity", "pulse_width"):
            raise InputError("amplitude", f"unknown {amplitude!r}", "intensity, pulse_width")
        if amp_dec and amplitude and amplitude != amp_dec:
            raise InputError("amplitude", f"{amplitude!r} but the decision designs {amp_dec!r}", amp_dec)
        self.amplitude = amp_dec or amplitude or "intensity"
        self.design_amplitude = amp_dec is not None
        self.free_timing = "timing" in dec or "frequency" in dec
        self.solver = self.solver.resolved(self.free_timing)

        # -- fixed stimulus values
        self.intensity_mA = self.i_max if intensity_mA is None else intensity_mA
        self.pulse_width_us = self.pw_max if pulse_width_us is None else pulse_width_us
        for name, v, hi, u in (("intensity_mA", self.intensity_mA, self.i_max, "mA (stimulation.i_max_mA)"),
                               ("pulse_width_us", self.pulse_width_us, self.pw_max, "us (stimulation.pw_max_us)")):
            if not _finite(v) or not 0 < v <= hi:   # 0 would stimulate (eq 3/4 use the other one) at no charge
                raise InputError(name, f"{v!r} out of range", f"(0, {hi:g}] {u}")

        # -- bounds (a bound on something that is not a decision would be silently ignored: refused)
        for name, given, applies, why in (
                ("intensity_mA", intensity_bounds_mA, self.design_amplitude and self.amplitude == "intensity",
                 "the intensity is not a decision"),
                ("pulse_width_us", pulse_width_bounds_us, self.design_amplitude and self.amplitude == "pulse_width",
                 "the pulse width is not a decision"),
                ("interval_s", interval_bounds_s, self.free_timing, "neither timing nor frequency is a decision"),
                ("frequency_Hz", frequency_bounds_Hz, "frequency" in dec, "frequency is not a decision")):
            if given is not None and not applies:
                raise InputError(f"bounds.{name}", f"given, but {why} ({', '.join(dec)})",
                                 "bounds only for the decision variables")
        if interval_bounds_s is None:
            interval_bounds_s = (0.01, 0.2)
        self.intensity_bounds = _bounds("intensity_mA", intensity_bounds_mA, 0.0, self.i_max, "mA (stimulation.i_max_mA)")
        self.pulse_width_bounds = _bounds("pulse_width_us", pulse_width_bounds_us, 0.0, self.pw_max, "us (stimulation.pw_max_us)")
        self.interval_bounds = _bounds("interval_s", interval_bounds_s, 0.0, 10.0, "s", lo_open=True)
        fb = (1.0 / self.interval_bounds[1], 1.0 / self.interval_bounds[0])
        self.frequency_bounds = _bounds("frequency_Hz", frequency_bounds_Hz, 0.0, 1e4, "Hz", lo_open=True) \
            if frequency_bounds_Hz is not None else fb
        if force_max_N is not None and not (_finite(force_max_N) and force_max_N > 0):
            raise InputError("bounds.force_max_N", f"{force_max_N!r} <= 0 or not finite", "> 0 N")
        self.force_max_N = None if force_max_N is None else float(force_max_N)

        # -- pulses
        if (train is None) == (time_s is None):
            raise InputError("pulses", "give exactly one of train or time_s", "train = PulseTrain(...) or time_s = [...]")
        if train is not None:
            if not isinstance(train, PulseTrain):
                raise InputError("pulses", f"expected a PulseTrain, got {type(train).__name__}")
            n = train.n_pulses
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_DESIGN_PULSES:
                raise InputError("pulses.n_pulses", f"{n!r} out of range or not an integer",
                                 f"an integer in [1, {MAX_DESIGN_PULSES}]")
            if not (_finite(train.frequency_Hz) and 0 < train.frequency_Hz <= MAX_TRAIN_HZ):
                raise InputError("pulses.frequency_Hz", f"{train.frequency_Hz!r} out of range", f"(0, {MAX_TRAIN_HZ:g}] Hz")
            if not (_finite(train.onset_s) and train.onset_s >= 0):
                raise InputError("pulses.onset_s", f"{train.onset_s!r} < 0", ">= 0 s")
            times0 = train.times()
        else:
            times0 = _float_array("pulses.time_s", time_s)
            if times0.size < 1:
                raise InputError("pulses.time_s", "no pulse (count 0)", ">= 1 pulse")
            if not np.all(np.isfinite(times0)) or np.any(times0 < 0):
                raise InputError("pulses.time_s", "NaN or negative pulse time", "finite times >= 0")
            if np.any(np.diff(times0) <= 0):
                raise InputError("pulses.time_s", "not strictly increasing", "increasing pulse times")
            if times0.size > MAX_DESIGN_PULSES:
                raise InputError("pulses.time_s", f"{times0.size} pulses", f"at most {MAX_DESIGN_PULSES}")
            if times0.size > 1 and np.diff(times0).min() < 1.0 / MAX_TRAIN_HZ - 1e-12:
                raise InputError("pulses.time_s", f"pulses {np.diff(times0).min():g} s apart",
                                 f">= {1.0 / MAX_TRAIN_HZ:g} s ({MAX_TRAIN_HZ:g} Hz at most, as neuromech's trains)")
        self.n = int(times0.size)
        self.times0 = times0
        self.onset_s = float(times0[0])
        if "frequency" in dec and self.n < 2:
            raise InputError("decision", "frequency needs >= 2 pulses", "n_pulses >= 2")
        if "timing" in dec and self.n < 2:
            raise InputError("decision", "timing needs >= 2 pulses", "n_pulses >= 2")
        if self.free_timing:
            d0 = np.diff(times0)
            lo, hi = ((self.interval_bounds) if "timing" in dec
                      else (1.0 / self.frequency_bounds[1], 1.0 / self.frequency_bounds[0]))
            if d0.size and (d0.min() < lo - 1e-12 or d0.max() > hi + 1e-12):
                raise InputError("pulses", f"initial intervals {d0.min():g}-{d0.max():g} s outside the bounds "
                                 f"[{lo:g}, {hi:g}] s", "a train inside the interval/frequency bounds")
            self.h_bounds = (lo, hi)

        # -- horizon and target
        self.tau_D = float(params["calcium"]["tau_D_s"])
        T = target.end_s if horizon_s is None else horizon_s
        if not (_finite(T) and T > 0):
            raise InputError("horizon_s", f"{T!r} <= 0 or not finite", "> 0 s")
        if target.end_s > T + 1e-12:
            raise InputError("target", f"ends at {target.end_s:g} s, after the horizon {T:g} s",
                             f"a target within [0, {T:g}] s")
        self.horizon_s = float(T)
        last = (times0[-1] if not self.free_timing else self.onset_s + (self.n - 1) * self.h_bounds[0]) + self.tau_D
        if last >= T:
            raise InputError("pulses", f"the last pulse's calcium arrives at {last:g} s, not before the horizon {T:g} s",
                             f"pulses before {T - self.tau_D:g} s")
        if self.free_timing and times0[-1] + self.tau_D >= T:
            raise InputError("pulses", f"the initial train's last pulse ({times0[-1]:g} s) is not before the horizon "
                             f"{T:g} s less tau_D", f"an initial train ending before {T - self.tau_D:g} s "
                             "(a higher frequency_Hz, fewer pulses or a longer horizon)")

        # the surrogate's step, and the size of the problem it makes (a typo must not be a 20 GB NLP)
        self.surrogate_options = self.solver.surrogate_options(self.params, target.quantity, self.free_timing)
        steps = self.horizon_s / self.surrogate_options.dt_max_s
        if steps > MAX_SURROGATE_STEPS:
            raise InputError("horizon_s", f"{self.horizon_s:g} s is {steps:.3g} surrogate steps of "
                             f"{self.surrogate_options.dt_max_s:g} s",
                             f"at most {MAX_SURROGATE_STEPS:.0e} steps (<= {MAX_SURROGATE_STEPS * self.surrogate_options.dt_max_s:g} s "
                             "at this step; a larger solver.dt_s or a shorter target)")

        # -- objective
        self.objective = self._check_objective(objective if objective is not None else {"tracking": 1.0}, target)

        # -- warm start
        self.warm_start = None
        if warm_start is not None:
            ws = Schedule.from_csv(warm_start) if isinstance(warm_start, (str, os.PathLike)) else warm_start
            if not isinstance(ws, Schedule):
                raise InputError("warm_start", f"expected a Schedule or a CSV path, got {type(ws).__name__}")
            if ws.n_pulses != self.n:
                raise InputError("warm_start", f"{ws.n_pulses} pulses for a design of {self.n}", f"{self.n} pulses")
            for k in ("time_s", "intensity_mA", "pulse_width_us"):
                if not np.all(np.isfinite(getattr(ws, k))):
                    raise InputError(f"warm_start.{k}", "NaN or infinite value", "finite values")
            if self.free_timing and ws.time_s[-1] + self.tau_D >= T:
                raise InputError("warm_start.time_s", f"last pulse {ws.time_s[-1]:g} s not before the horizon {T:g} s "
                                 "less tau_D", f"pulses before {T - self.tau_D:g} s")
            if not self.free_timing and not np.allclose(ws.time_s, times0, atol=1e-9):
                raise InputError("warm_start.time_s", "differs from the design's pulse times (timing is not a decision)",
                                 "the same times")
            if self.free_timing:
                d = np.diff(ws.time_s)
                lo, hi = self.h_bounds
                if abs(ws.time_s[0] - self.onset_s) > 1e-9 or np.any(d < lo - 1e-9) or np.any(d > hi + 1e-9) \
                        or ("frequency" in dec and np.ptp(d) > 1e-9):
                    raise InputError("warm_start.time_s", "onset or intervals incompatible with the design",
                                     f"onset {self.onset_s:g} s, intervals in [{lo:g}, {hi:g}] s")
            vals, (lo, hi) = ((ws.intensity_mA, self.intensity_bounds) if self.amplitude == "intensity"
                              else (ws.pulse_width_us, self.pulse_width_bounds))
            if self.design_amplitude and (np.any(~np.isfinite(vals)) or np.any(vals < lo - 1e-9) or np.any(vals > hi + 1e-9)):
                raise InputError("warm_start", f"{self.amplitude} outside the bounds [{lo:g}, {hi:g}]", "values within the bounds")
            self.warm_start = ws

        # -- the target against the maximal force (exact model), then in newtons
        self.max_force_N = self._max_stimulation_force(target.quantity)
        self.target = target.scaled(self.max_force_N)
        peak = self.target.peak_N
        if np.ptp(self.target.force_N) == 0:
            raise InputError("target", f"constant force {peak:.4g} N: the NRMSE (eq 29) normalises by the target's range",
                             "a target that varies (e.g. a rise from rest)")
        if peak > self.max_force_N * (1 + 1e-9):
            what = "all pulses at the upper bound" + (", shortest intervals" if self.free_timing else "")
            raise InputError("target", f"peak {peak:.4g} N above the {self.max_force_N:.4g} N maximal stimulation "
                             f"produces ({what}, exact model)", f"a target <= {self.max_force_N:.4g} N")
        self._resolve_force_terms()
        for name, spec in self.objective.items():
            if name in ("plateau", "instants"):
                f = np.atleast_1d(np.asarray(spec["force_N"], float))
                if f.size and f.max() > self.max_force_N * (1 + 1e-9):
                    raise InputError(f"objective.{name}.force_N", f"{f.max():.4g} N above the {self.max_force_N:.4g} N "
                                     "maximal stimulation produces (exact model)", f"<= {self.max_force_N:.4g} N")
        self.check_s = time.perf_counter() - t_check
        self._nlp = None

    # ------------------------------------------------------------------ checks
    def _check_objective(self, objective: Mapping, target: Target) -> dict:
        if not isinstance(objective, Mapping) or not objective:
            raise InputError("objective", f"expected a non-empty table of weights, got {objective!r}",
                             ", ".join(OBJECTIVES))
        out = {}
        for name, spec in objective.items():
            if name not in OBJECTIVES:
                raise InputError(f"objective.{name}", "unknown objective", ", ".join(OBJECTIVES))
            if isinstance(spec, Mapping):
                spec = dict(spec)
            else:
                spec = {"weight": spec}
            w = spec.get("weight", 1.0)
            if not (_finite(w) and w >= 0):
                raise InputError(f"objective.{name}.weight", f"{w!r} < 0 or not finite", ">= 0")
            allowed = {"plateau": ("weight", "t0_s", "t1_s", "force_N"), "instants": ("weight", "time_s", "force_N"),
                       "tracking": ("weight", "mode")}
            for k in spec:
                if k not in allowed.get(name, ("weight",)):
                    raise InputError(f"objective.{name}.{k}", "unknown key", ", ".join(allowed.get(name, ("weight",))))
            if name == "tracking" and spec.get("mode", "samples") not in ("samples", "interval_mean"):
                raise InputError("objective.tracking.mode", f"unknown {spec['mode']!r}", "samples, interval_mean")
            if name == "plateau":
                for k in ("t0_s", "t1_s"):
                    if k not in spec:
                        raise InputError(f"objective.plateau.{k}", "missing", "a time in s")
                    if not _finite(spec[k]) or spec[k] < 0:
                        raise InputError(f"objective.plateau.{k}", f"{spec[k]!r}", "a time >= 0 s")
                if not spec["t1_s"] > spec["t0_s"]:
                    raise InputError("objective.plateau.t1_s", f"{spec['t1_s']:g} <= t0_s {spec['t0_s']:g}", "> t0_s")
                if spec["t1_s"] > (self.horizon_s if hasattr(self, "horizon_s") else target.end_s) + 1e-12:
                    raise InputError("objective.plateau.t1_s", f"{spec['t1_s']:g} s after the horizon", "<= horizon")
                if "force_N" in spec and not (_finite(spec["force_N"]) and spec["force_N"] >= 0):
                    raise InputError("objective.plateau.force_N", f"{spec['force_N']!r}", ">= 0 N")
            if name == "instants":
                if "time_s" not in spec:
                    raise InputError("objective.instants.time_s", "missing", "[t0, t1, ...] s")
                t = _float_array("objective.instants.time_s", spec["time_s"])
                if t.size < 1 or not np.all(np.isfinite(t)) or np.any(t < 0) or np.any(t > self.horizon_s + 1e-12):
                    raise InputError("objective.instants.time_s", "empty, NaN or outside [0, horizon]",
                                     f"times in [0, {self.horizon_s:g}] s")
                spec["time_s"] = t
                if "force_N" in spec:
                    f = _float_array("objective.instants.force_N", spec["force_N"])
                    if f.shape != t.shape or not np.all(np.isfinite(f)) or np.any(f < 0):
                        raise InputError("objective.instants.force_N", "not one finite force >= 0 per instant",
                                         f"{t.size} forces >= 0 N")
                    spec["force_N"] = f
            spec["weight"] = float(w)
            out[name] = spec
        if not any(s["weight"] > 0 for s in out.values()):
            raise InputError("objective", "every weight is zero", "at least one weight > 0")
        return out

    def _resolve_force_terms(self) -> None:
        tg = self.target
        for name, spec in self.objective.items():
            if name == "plateau" and "force_N" not in spec:
                tt = np.linspace(spec["t0_s"], spec["t1_s"], 201)
                spec["force_N"] = float(np.mean(tg(tt)))
            if name == "instants" and "force_N" not in spec:
                spec["force_N"] = tg(spec["time_s"])

    def _upper_z(self) -> float:
        if self.design_amplitude:
            hi = self.intensity_bounds[1] if self.amplitude == "intensity" else self.pulse_width_bounds[1]
        else:
            hi = self.intensity_mA if self.amplitude == "intensity" else self.pulse_width_us
        return hi / (self.i_max if self.amplitude == "intensity" else self.pw_max)

    def _max_stimulation_force(self, quantity: str) -> float:
        """Peak force (N) of the exact model with every pulse at its upper bound (and, timing free,
        at the shortest intervals)."""
        if self.free_timing:
            times = self.onset_s + np.arange(self.n) * self.h_bounds[0]
        else:
            times = self.times0
        z = np.full(self.n, self._upper_z())
        res = self._exact(times, z)
        col = "force_N" if quantity == "F_c" else "tendon_force_N"
        return float(np.max(res[col]))

    # ------------------------------------------------------------------ helpers
    def _x_max(self) -> float:
        return self.i_max if self.amplitude == "intensity" else self.pw_max

    def schedule_from(self, times: np.ndarray, z: np.ndarray) -> Schedule:
        x = np.asarray(z, float) * self._x_max()
        if self.design_amplitude:   # IPOPT may end ~1e-8 outside its bounds: the schedule stays within them
            x = np.clip(x, *(self.intensity_bounds if self.amplitude == "intensity" else self.pulse_width_bounds))
        if self.amplitude == "intensity":
            return Schedule(np.asarray(times, float), x, np.full(x.size, float(self.pulse_width_us)))
        return Schedule(np.asarray(times, float), np.full(x.size, float(self.intensity_mA)), x)

    def _exact(self, times: np.ndarray, z: np.ndarray) -> Result:
        sched = self.schedule_from(times, np.clip(z, 0.0, 1.0))
        stim = sched.stimulation(self.amplitude, self.params)
        return simulate(self.muscle, stim.spike_trains(self.muscle, self.params), self.params, self.horizon_s,
                        output_dt_s=1e-3)

    def _z_bounds(self) -> tuple[float, float]:
        lo, hi = self.intensity_bounds if self.amplitude == "intensity" else self.pulse_width_bounds
        return lo / self._x_max(), hi / self._x_max()

    def _initial_guess(self, sur: Surrogate) -> tuple[np.ndarray, np.ndarray]:
        """(times, z): the warm start, else the quasi-static inverse of the target: the recruited
        fraction of pulse j is the target one interval later over the maximal-stimulation force then."""
        if self.warm_start is not None:
            ws = self.warm_start
            x = ws.intensity_mA if self.amplitude == "intensity" else ws.pulse_width_us
            z = np.asarray(x, float) / self._x_max()
            times = ws.time_s.copy() if self.free_timing else self.times0
            if not self.design_amplitude:
                z = np.full(self.n, self._upper_z())
            return times, z
        times = self.times0.copy()
        if not self.design_amplitude:
            return times, np.full(self.n, self._upper_z())
        lo, hi = self._z_bounds()
        full = self._exact(times, np.full(self.n, 1.0))
        col = "force_N" if self.target.quantity == "F_c" else "tendon_force_N"
        lag = np.diff(times).mean() if self.n > 1 else 0.05
        tl = times + self.tau_D + lag
        fmax = np.interp(tl, full.time_s, full[col])
        fmax = np.maximum(fmax, 0.3 * fmax.max())
        obj_force = self._guess_force(tl)
        alpha = np.clip(obj_force / fmax, 0.0, 1.0)
        z = _invert_recruitment(alpha, sur, lo, hi)
        return times, z

    def _guess_force(self, t: np.ndarray) -> np.ndarray:
        tg = self.target
        f = np.where((t >= tg.start_s) & (t <= tg.end_s), tg(t), np.nan)
        if "plateau" in self.objective:
            sp = self.objective["plateau"]
            f = np.where((t >= sp["t0_s"]) & (t <= sp["t1_s"]), sp["force_N"], f)
        if np.all(np.isnan(f)) or ("tracking" not in self.objective and "plateau" not in self.objective):
            f = np.full(t.shape, tg.peak_N) if np.all(np.isnan(f)) else f
        return np.nan_to_num(f, nan=0.0)

    # ------------------------------------------------------------------ the NLP
    def build(self) -> "StimulationDesign":
        """Build the surrogate, the NLP and the IPOPT solver (timed in ``build_s``)."""
        t0 = time.perf_counter()
        sur = self.surrogate = Surrogate(self.muscle, self.params, self.amplitude, self.surrogate_options)
        self._nlp = _NLP(self, sur)
        self.build_s = time.perf_counter() - t0
        return self

    def solve(self) -> DesignResult:
        """Solve, re-simulate with the exact model, return the :class:`DesignResult`.

        Raises :class:`SolverError` (status = IPOPT's return status, last_iterate = the last
        iterate's :class:`Schedule`) if IPOPT does not report success."""
        if self._nlp is None:
            self.build()
        nlp = self._nlp
        t1 = time.perf_counter()
        x0, p = nlp.v0, nlp.p_value.copy()
        rounds = max(1, self.solver.timing_rounds) if nlp.prox_center is not None else 1
        iters, moves = 0, []
        for k in range(rounds):
            if nlp.prox_center is not None:
                p[0] = self.solver.timing_proximal
            sol = nlp.solver(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg, p=p)
            st = nlp.solver.stats()
            status = str(st.get("return_status", "unknown"))
            iters += int(st.get("iter_count", 0))
            v = np.asarray(sol["x"]).ravel()
            if status not in SUCCESS:
                break
            if nlp.prox_center is None:
                break
            o, sz = nlp.prox_slice
            move = float(np.max(np.abs(v[o:o + sz] - p[1:]))) if sz else 0.0
            moves.append(move)
            x0, p[1:] = v, v[o:o + sz]
            if move < self.solver.timing_settle:
                break
        solve_s = time.perf_counter() - t1
        times, z = nlp.decode(np.clip(v, nlp.lbx, nlp.ubx))
        sched = self.schedule_from(times, z)
        if status not in SUCCESS:
            raise SolverError(f"design-fes: IPOPT did not solve the design ({iters} iterations; last iterate: "
                              f"{sched.n_pulses} pulses, charge {sched.charge_nC:.4g} nC)", status=status,
                              last_iterate=sched)
        if moves and moves[-1] >= self.solver.timing_settle:
            status = "Timing_Not_Settled"   # honest: the proximal rounds ran out before the times settled
        t2 = time.perf_counter()
        pred = self.surrogate.simulate(times, z, self.horizon_s, h_max_s=self.h_bounds[1] if self.free_timing else None,
                                       n_pieces=nlp.n_tail_pieces, grid=nlp.grid)
        exact = self._exact(times, z)
        resim_s = time.perf_counter() - t2
        col = "force_N" if self.target.quantity == "F_c" else "tendon_force_N"
        tgrid = exact.time_s
        y_pred = pred.at(tgrid, self.target.quantity)
        y_exact = np.asarray(exact[col])
        tg = self.target
        inside = (tgrid >= tg.start_s - 1e-12) & (tgrid <= tg.end_s + 1e-12)
        tgt = np.where(inside, tg(tgrid), np.nan)
        terms = nlp.terms(v)
        gap = _nrmse(y_exact[inside], y_pred[inside])
        if not np.isfinite(gap):   # a constant exact force (e.g. nothing recruited): relative to the target's range
            gap = float(np.sqrt(np.mean((y_pred[inside] - y_exact[inside]) ** 2)) / np.ptp(tgt[inside]))
        peak_exact = float(np.max(y_exact))
        return DesignResult(
            schedule=sched, amplitude=self.amplitude, quantity=tg.quantity, status=status, iterations=iters,
            objective=float(sol["f"]) + nlp.f_const, terms=terms, time_s=tgrid, target_N=tgt,
            predicted_N=y_pred, exact_N=y_exact,
            nrmse_predicted=_nrmse(tgt[inside], y_pred[inside]), nrmse_exact=_nrmse(tgt[inside], y_exact[inside]),
            model_gap=gap, max_force_N=self.max_force_N,
            build_s=self.build_s, solve_s=solve_s, resimulate_s=resim_s, exact=exact,
            info={"n_variables": int(nlp.v0.size), "n_constraints": int(nlp.lbg.size), "hessian": self.solver.hessian,
                  "transcription": self.solver.transcription,
                  "dt_s": self.surrogate.options.dt_max_s, "n_sub": nlp.n_sub, "n_intervals": nlp.n_intervals,
                  "n_states": self.surrogate.n_x, "types": self.surrogate.type_names,
                  "membership_width": self.surrogate.membership_width, "check_s": self.check_s,
                  "decision": list(self.decision), "timing_moves": moves,
                  "force_max_N": self.force_max_N, "exact_peak_N": peak_exact})


def _nrmse(ref: np.ndarray, sim: np.ndarray) -> float:
    """eq 29 (neuromech.metrics.nrmse), NaN for a constant reference."""
    if ref.size == 0 or np.ptp(ref) == 0:
        return float("nan")
    return nrmse(ref, sim)


def _invert_recruitment(alpha: np.ndarray, sur: Surrogate, lo: float, hi: float) -> np.ndarray:
    """Normalised stimulus z in [lo, hi] whose recruited fraction (eq 3/4) is ``alpha`` (bisection)."""
    a_lo, a_hi = np.full(alpha.shape, lo), np.full(alpha.shape, hi)
    c1, c2, c3 = sur.c123
    f = lambda z: recruitment_fraction(z, 1.0, c1, c2, c3)  # noqa: E731  eq 3/4 of z = x / x_max
    for _ in range(60):
        mid = 0.5 * (a_lo + a_hi)
        below = f(mid) < alpha
        a_lo, a_hi = np.where(below, mid, a_lo), np.where(below, a_hi, mid)
    return 0.5 * (a_lo + a_hi)


class _NLP:
    """The multiple-shooting NLP of a design (built by :meth:`StimulationDesign.build`).

    Intervals (:meth:`ocp.model.Surrogate.interval_plan`): one per pulse, from its calcium arrival
    to the next, then the stretch after the last arrival in M pieces; all share one interval
    Function of ``n_sub`` steps. Variables, in this order: z (normalised stimuli, if designed), the
    inter-pulse interval(s) (if timing is free), the scaled states X at the starts of intervals
    1.., the calcium filters C there (timing free only: otherwise they do not depend on any
    variable and are computed beforehand), and the sampled force R (divided by the target's peak)
    at every step end. Constraints: continuity of X (and C), R equal to the surrogate's force and
    (timing free) the last arrival at least one step before the horizon.

    The least-squares residuals are functions of R, z and the intervals only ("lifted"
    Gauss-Newton: the Hessian needs no derivative of the interval Function) and the force bound is
    a bound on R. The constraint Jacobian is assembled here from one explicit SX Jacobian of the
    interval Function, ``map``-ped over the intervals, and the chain rule through the shares w(z)
    (about half the time of CasADi's generic sweep over the mapped call, measured).
    """

    def __init__(self, d: StimulationDesign, sur: Surrogate):
        self.d, self.sur = d, sur
        n, G, nx, nc = d.n, sur.G, sur.n_x, sur.n_c
        T, tauD = d.horizon_s, d.tau_D
        scale = sur.state_scale()
        x_rest, c_rest = sur.rest()
        times0, z0 = d._initial_guess(sur)
        free = self.free = d.free_timing
        a0 = d.onset_s + tauD
        tg = d.target
        F_ref = tg.peak_N
        q = tg.quantity
        dt_max = sur.options.dt_max_s
        timing = "timing" in d.decision

        parts, lb, ub, init, off = [], [], [], [], {}

        def var(name, size, lo, hi, guess):
            s = ca.MX.sym(name, size)
            off[name] = (sum(p.numel() for p in parts), size)
            parts.append(s)
            lb.append(np.broadcast_to(lo, (size,)).astype(float))
            ub.append(np.broadcast_to(hi, (size,)).astype(float))
            init.append(np.broadcast_to(guess, (size,)).astype(float))
            return s

        # ---------------- decision variables and the intervals
        if d.design_amplitude:
            zlo, zhi = d._z_bounds()
            z = var("z", n, zlo, zhi, np.clip(z0, zlo, zhi))
        else:
            z = ca.DM(np.full(n, d._upper_z()))
        if free:
            hlo, hhi = d.h_bounds
            h_ref = hhi
            L_max = T - a0 - (n - 1) * hlo
            M = max(1, int(np.ceil(L_max / h_ref - 1e-9)))
            hs_ = self.h_scale = hhi   # the variables are interval / hhi (order 1, like the others)
            if timing:
                h = hs_ * var("h", n - 1, hlo / hs_, 1.0, np.clip(np.diff(times0), hlo, hhi) / hs_)
            else:
                h = ca.repmat(hs_ * var("period", 1, hlo / hs_, 1.0,
                                        np.clip(np.mean(np.diff(times0)), hlo, hhi) / hs_), n - 1, 1)
            arr = a0 + ca.vertcat(0, ca.cumsum(h)) if n > 1 else ca.DM([a0])
            L = T - arr[n - 1]
            starts = ca.vertcat(arr, arr[n - 1] + L * ca.DM(np.arange(1, M) / M))
            lengths = ca.vertcat(h, ca.repmat(L / M, M, 1))
            pulse = np.concatenate([np.ones(n), np.zeros(M - 1)])
            index = np.concatenate([np.arange(n), np.full(M - 1, n - 1)])
            # split grid: the first h_lo of every inter-pulse interval in fixed steps
            K = max(1, int(np.ceil(hlo / dt_max - 1e-9)))
            ns = K + max(1, int(np.ceil((hhi - hlo) / dt_max - 1e-9)))
            L0 = hlo
            split = np.array([1.0 if k < n - 1 else 0.0 for k in range(n - 1 + M)])
        else:
            st, ln, pulse, index, ns, M = sur.interval_plan(times0, T)
            starts, lengths, L = ca.DM(st), ca.DM(ln), None
            h_ref, K, L0 = None, 0, 0.0
            split = np.zeros(n - 1 + M)
        self.n_sub, self.n_tail_pieces, self.grid = ns, M, ((ns, K, L0) if free else None)
        N = n - 1 + M   # intervals
        self.n_intervals = N

        # ---------------- shooting states (guess: the surrogate run of the initial schedule)
        pred0 = sur.simulate(times0, np.clip(z0, 0.0, 1.0), T, h_max_s=h_ref, n_pieces=M, grid=self.grid)
        shoot = self.single_shooting = free and d.solver.transcription == "single-shooting"
        if shoot:   # single shooting: the states are expressions of (z, h), not variables
            pass
        elif N > 1:
            Xs = ca.reshape(var("X", nx * (N - 1), -np.inf, np.inf, (pred0.x_start[1:N] / scale).ravel()), nx, N - 1)
            X_start = ca.horzcat(ca.DM(x_rest / scale), Xs)
            if free:
                Cs = ca.reshape(var("C", nc * (N - 1), -np.inf, np.inf, pred0.c_start[1:N].ravel()), nc, N - 1)
                C_start = ca.horzcat(ca.DM(c_rest), Cs)
            else:
                C_start = ca.DM(pred0.c_start[:N].T)
        else:
            X_start, C_start = ca.DM(x_rest / scale), ca.DM(c_rest)
        n_samp = N * ns
        r_hi = np.inf if d.force_max_N is None else d.force_max_N / F_ref
        if not shoot:
            Rs = var("R", n_samp, -np.inf, r_hi, 0.0)
        v = ca.vertcat(*parts)
        self.lbx, self.ubx = np.concatenate(lb), np.concatenate(ub)
        v0 = np.concatenate(init)

        # ---------------- shares w(z) and their derivative
        zs = ca.SX.sym("z")
        w_s, al_s = sur.shares(zs)
        shares_d = ca.Function("shares_d", [zs], [w_s, al_s, ca.jacobian(w_s, zs)])
        Wz = shares_d.map(n)(ca.reshape(z, 1, n))
        W, alpha, dW = Wz[0], ca.reshape(Wz[1], n, 1), Wz[2]          # (G, n), (n, 1), (G, n)
        prev = [(index[k] - 1 if pulse[k] and index[k] > 0 else (-1 if pulse[k] else index[k])) for k in range(N)]
        Wp_int = ca.horzcat(*[W[:, j] if j >= 0 else ca.DM.zeros(G, 1) for j in prev])
        W_int = ca.horzcat(*[W[:, index[k]] for k in range(N)])
        Sc = ca.DM(scale)

        # ---------------- the intervals: values and Jacobians, mapped
        Fv, Fj = self._interval_jac(ns, q, free, K, L0, values_only=shoot)
        if shoot:   # chain the intervals: the force is an expression of the decision variables
            _, _, Fs = Fv.mapaccum(N)(ca.DM(x_rest), ca.DM(c_rest), Wp_int, W_int, ca.reshape(lengths, 1, N),
                                       ca.DM(pulse.reshape(1, N)), ca.DM(split.reshape(1, N)))
            F_model = ca.vec(Fs)
            Rs = F_model / F_ref
            g_parts, lbg, ubg = [L], [np.array([dt_max])], [np.array([np.inf])]
            if np.isfinite(r_hi):
                g_parts.append(Rs)
                lbg.append(np.full(n_samp, -np.inf)), ubg.append(np.full(n_samp, r_hi))
            g = ca.vertcat(*g_parts)
            self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
            self._jac_parts = None
            self.v0 = v0
        else:
            ins = (Sc * X_start, C_start, Wp_int, W_int, ca.reshape(lengths, 1, N), ca.DM(pulse.reshape(1, N)),
                   ca.DM(split.reshape(1, N)))
            X1, C1, Fs = Fv.map(N)(*ins)
            Jall = Fj.map(N)(*ins)
            n_cx = nx * (N - 1)
            n_cc = nc * (N - 1) if free else 0
            base_s = n_cx + n_cc
            g_parts = [ca.vec(X1[:, :N - 1] / Sc - X_start[:, 1:])]
            if free:
                g_parts.append(ca.vec(C1[:, :N - 1] - C_start[:, 1:]))
            F_model = ca.vec(Fs)
            g_parts.append(Rs - F_model / F_ref)
            lbg = [np.zeros(base_s + n_samp)]
            ubg = [np.zeros(base_s + n_samp)]
            if free:  # the last pulse's calcium arrives at least one step before the horizon
                g_parts.append(L)
                lbg.append(np.array([dt_max])), ubg.append(np.array([np.inf]))
            g = ca.vertcat(*g_parts)
            self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)

            vals, trip_r, trip_c = [], [], []

            def place(rows, cols, block):
                rr, cc = np.meshgrid(np.asarray(rows), np.asarray(cols), indexing="ij")
                trip_r.append(rr.ravel(order="F")), trip_c.append(cc.ravel(order="F"))
                vals.append(ca.vec(block))

            def place_diag(rows, cols, value):
                trip_r.append(np.asarray(rows)), trip_c.append(np.asarray(cols))
                vals.append(ca.DM(np.full(len(rows), float(value))))

            def col(name, k=0, size=1):
                o, _ = off[name]
                return np.arange(o + k, o + k + size)

            m_rows = nx + (nc if free else 0) + ns
            ncol = nx + (nc if free else 0) + 2 * G + (1 if free else 0)
            D = ca.diag(ca.DM(np.concatenate([1.0 / scale, np.ones(nc if free else 0), np.full(ns, -1.0 / F_ref)])))
            for k in range(N):
                Jk = ca.mtimes(D, Jall[:, k * ncol:(k + 1) * ncol])
                last = k == N - 1   # its end state is not a variable: only its samples are constraints
                rows = np.concatenate([np.arange(k * nx, (k + 1) * nx) if not last else np.zeros(0, int),
                                       (n_cx + np.arange(k * nc, (k + 1) * nc)) if (free and not last) else np.zeros(0, int),
                                       base_s + np.arange(k * ns, (k + 1) * ns)])
                if last:
                    Jk = Jk[m_rows - ns:, :]
                c0 = 0
                if k >= 1:
                    place(rows, col("X", (k - 1) * nx, nx), ca.mtimes(Jk[:, c0:c0 + nx], ca.diag(Sc)))
                c0 += nx
                if free:
                    if k >= 1:
                        place(rows, col("C", (k - 1) * nc, nc), Jk[:, c0:c0 + nc])
                    c0 += nc
                if d.design_amplitude:
                    j, jp = index[k], prev[k]
                    Jwp, Jw = Jk[:, c0:c0 + G], Jk[:, c0 + G:c0 + 2 * G]
                    if jp == j:
                        place(rows, col("z", j), ca.mtimes(Jwp + Jw, dW[:, j]))
                    else:
                        if jp >= 0:
                            place(rows, col("z", jp), ca.mtimes(Jwp, dW[:, jp]))
                        place(rows, col("z", j), ca.mtimes(Jw, dW[:, j]))
                c0 += 2 * G
                if free:
                    Jh = self.h_scale * Jk[:, c0:c0 + 1]
                    if k < n - 1:
                        place(rows, col("h", k) if timing else col("period"), Jh)
                    elif timing:   # a piece of the last stretch: length (T - a0 - sum h) / M
                        place(rows, col("h", 0, n - 1), ca.repmat(-Jh / M, 1, n - 1))
                    else:
                        place(rows, col("period"), -(n - 1) / M * Jh)
                if not last:
                    place_diag(np.arange(k * nx, (k + 1) * nx), col("X", k * nx, nx), -1.0)
                    if free:
                        place_diag(n_cx + np.arange(k * nc, (k + 1) * nc), col("C", k * nc, nc), -1.0)
            place_diag(base_s + np.arange(n_samp), col("R", 0, n_samp), 1.0)
            if free:
                rt = base_s + n_samp
                if timing:
                    place([rt], col("h", 0, n - 1), -self.h_scale * ca.DM.ones(1, n - 1))
                else:
                    place([rt], col("period"), ca.DM([[-(n - 1.0) * self.h_scale]]))
            tr, tc = np.concatenate(trip_r), np.concatenate(trip_c)
            order = np.lexsort((tr, tc))
            if np.any((np.diff(tc[order]) == 0) & (np.diff(tr[order]) == 0)):
                raise RuntimeError("duplicate Jacobian entries (internal error)")
            sp = ca.Sparsity.triplet(g.numel(), v.numel(), tr[order].tolist(), tc[order].tolist())
            Jg = ca.MX(sp, ca.vertcat(*vals)[order.tolist()])
            self._jac_parts = (v, g, Jg)

            # initial R: the samples of the initial state guesses (consistent with the surrogate run)
            oR, _ = off["R"]
            v0[oR:oR + n_samp] = np.minimum(np.asarray(ca.Function("f0", [v], [F_model])(v0)).ravel() / F_ref, r_hi)
            self.v0 = v0
        R = F_ref * Rs
        # sample times and weights: offset = A + B h and step = C + D h, per grid kind (see step_lengths)
        ABCD = []
        for sp in (0.0, 1.0):
            steps = [np.array(sur.step_lengths(ns, K, L0, hh, sp), float) for hh in (0.0, 1.0)]
            ABCD.append((np.cumsum(steps[0]), np.cumsum(steps[1]) - np.cumsum(steps[0]), steps[0], steps[1] - steps[0]))
        Sm = split.reshape(1, N)
        pick = lambda i: ca.DM(np.outer(ABCD[0][i], 1 - Sm) + np.outer(ABCD[1][i], Sm))  # noqa: E731
        hrow = ca.repmat(ca.reshape(lengths, 1, N), ns, 1)
        t_s = ca.vec(ca.repmat(ca.reshape(starts, 1, N), ns, 1) + pick(0) + pick(1) * hrow)
        dt_s = ca.vec(pick(2) + pick(3) * hrow)

        # ---------------- objective: residuals of R, z, h; other terms of z, h
        res, other, f_const = [], 0, 0.0
        self._term_exprs, self._term_consts = {}, {}
        pre_t = np.linspace(0.0, a0, 401)   # before the first arrival the muscle is at rest (F = 0)
        t_num = None if free else np.asarray(ca.evalf(t_s)).ravel()
        dt_num = None if free else np.asarray(ca.evalf(dt_s)).ravel()
        for name, spec in d.objective.items():
            wgt = spec["weight"]
            if name == "tracking" and spec.get("mode", "samples") == "samples":
                t_lo, t_hi = tg.start_s, tg.end_s
                win = t_hi - t_lo
                if free:  # sample times are symbols: interpolated target, window with short ramps
                    y = _interp_fn(tg.time_s, tg.force_N)(t_s)
                    mwin = _smooth_window(t_s, t_lo, t_hi, d.solver.timing_ramp * dt_max)   # its square weighs the sample
                    r = mwin * ca.sqrt(wgt * dt_s / win) * (R - y) / F_ref
                else:     # fixed times: only the samples inside the window are residuals
                    keep = np.flatnonzero((t_num >= t_lo - 1e-12) & (t_num <= t_hi + 1e-12))
                    Rk = R[keep.tolist()] if keep.size else ca.MX.zeros(0, 1)
                    r = ca.DM(np.sqrt(wgt * dt_num[keep] / win)) * (Rk - ca.DM(tg(t_num[keep]))) / F_ref
                pm = (pre_t >= t_lo) & (pre_t <= t_hi)
                const = _trapezoid(np.where(pm, tg(pre_t) ** 2, 0.0), pre_t) / win / F_ref ** 2
            elif name in ("tracking", "plateau"):
                # the mean force over each interval (its part inside the window) against the mean
                # target (tracking, mode "interval_mean") or the level (plateau): the ripple of an
                # unfused contraction is not a residual (no schedule of these pulses removes it)
                if name == "tracking":
                    t_lo, t_hi, level = tg.start_s, tg.end_s, None
                else:
                    t_lo, t_hi, level = spec["t0_s"], spec["t1_s"], spec["force_N"]
                win = t_hi - t_lo
                mwin = _smooth_window(t_s, t_lo, t_hi, d.solver.timing_ramp * dt_max) if free else ca.DM(
                    ((t_num >= t_lo - 1e-12) & (t_num <= t_hi + 1e-12)).astype(float))
                if level is None:
                    y = _interp_fn(tg.time_s, tg.force_N)(t_s) if free else ca.DM(tg(t_num))
                else:
                    y = level
                wm = ca.reshape(mwin * dt_s, ns, N)                   # weights per sample, per interval
                E = ca.reshape(R - y, ns, N)
                tot = ca.sum1(wm)                                    # time inside the window, per interval
                inside = list(range(N)) if free else [k for k in range(N) if float(ca.evalf(tot[k])) > 0]
                # sqrt(tot) (mean error) = sum(w e) / sqrt(tot): a finite derivative at tot = 0
                tau = dt_max if free else 1e-18
                rr = [math.sqrt(wgt / win) * ca.dot(wm[:, k], E[:, k]) / ca.sqrt(tot[k] + tau) / F_ref
                      for k in inside]
                r = ca.vertcat(*rr) if rr else ca.MX.zeros(0, 1)
                pm = (pre_t >= t_lo) & (pre_t <= t_hi)
                yp = tg(pre_t) if level is None else np.full(pre_t.size, level)
                const = _trapezoid(np.where(pm, yp, 0.0), pre_t) ** 2 / max(a0, 1e-12) / win / F_ref ** 2 \
                    if a0 > 0 else 0.0
            elif name == "instants":
                tk, fk = spec["time_s"], spec["force_N"]
                K, rr, const = tk.size, [], 0.0
                for t_k, f_k in zip(tk, fk):
                    if t_k <= a0:  # at rest: a constant
                        const += (f_k / F_ref) ** 2 / K
                        continue
                    wts = _hat(t_s - t_k, dt_max) * dt_s
                    rr.append(math.sqrt(wgt / K) * (ca.dot(wts, R) / (ca.sum1(wts) + 1e-12) - f_k) / F_ref)
                r = ca.vertcat(*rr) if rr else ca.MX.zeros(0, 1)
            else:
                if name == "charge":
                    x = z * (d.i_max if d.amplitude == "intensity" else d.pw_max)
                    fixed = d.pulse_width_us if d.amplitude == "intensity" else d.intensity_mA
                    term = ca.sum1(x) * fixed / (n * d.i_max * d.pw_max)
                elif name == "fibre_time":
                    hh = lengths[:n - 1]
                    delta = ca.vertcat(hh, ca.sum1(hh) / (n - 1)) if n > 1 else ca.DM([T - a0])
                    term = ca.dot(alpha, delta) / T
                else:  # smoothness
                    term = ca.sumsqr(z[1:] - z[:n - 1]) / (n - 1) if n > 1 else ca.DM(0)
                other = other + wgt * term
                self._term_exprs[name] = (term, wgt)
                continue
            res.append(r)
            f_const += wgt * const
            self._term_consts[name] = const
            self._term_exprs[name] = (ca.sumsqr(r) / wgt if wgt > 0 else ca.DM(0), wgt)
        r = ca.vertcat(*res) if res else ca.MX.zeros(0, 1)
        f = ca.sumsqr(r) + other
        self.prox_weight = ca.MX.sym("prox_w")
        self.prox_center = None
        if free and d.solver.timing_proximal > 0:
            # proximal term rho |eta - eta_c|^2 on the scaled intervals (a trust region for the
            # timing: the continuity constraints are far from linear in them); the outer loop of
            # solve() moves the centre eta_c to each solution, so the term vanishes at convergence
            o, sz = off["h" if timing else "period"]
            eta = v[o:o + sz]
            self.prox_center = ca.MX.sym("prox_c", sz)
            self.prox_slice = (o, sz)
            f = f + self.prox_weight * ca.sumsqr(eta - self.prox_center)
        self.f_const = float(f_const)
        pvec = ca.vertcat(self.prox_weight, self.prox_center) if self.prox_center is not None else ca.MX.zeros(0, 1)
        self.p_value = np.zeros(pvec.numel())
        if self.prox_center is not None:
            o, sz = self.prox_slice
            self.p_value[1:] = v0[o:o + sz]
        self._decode = ca.Function("decode", [v], [starts[:n] - tauD, z])
        self._terms_fn = ca.Function("terms", [v], [e for e, _ in self._term_exprs.values()])
        self.n_samples = n_samp

        opts = {"print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": d.solver.print_level, "sb": "yes", "max_iter": int(d.solver.max_iter),
                          "tol": d.solver.tol, "acceptable_tol": d.solver.acceptable_tol,
                          "acceptable_iter": int(d.solver.acceptable_iter),
                          "acceptable_obj_change_tol": d.solver.acceptable_obj_change_tol,
                          "acceptable_constr_viol_tol": 1e-2, "linear_solver": "mumps"}}
        hs = d.solver.hessian
        if not shoot:
            self.jac_g = ca.Function("nlp_jac_g", [v, pvec], [g, Jg], ["x", "p"], ["g", "jac_g_x"])
        if hs != "exact" and not shoot:   # the exact Hessian differentiates CasADi's own g twice
            opts["jac_g"] = self.jac_g
        if hs == "limited-memory":
            opts["ipopt"]["hessian_approximation"] = "limited-memory"
        elif hs == "gauss-newton":
            lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
            J = ca.jacobian(r, v)
            H = 2 * ca.mtimes(J.T, J) + ca.hessian(f - ca.sumsqr(r), v)[0]
            opts["hess_lag"] = ca.Function("gn_hess", [v, pvec, lam_f, lam_g], [ca.triu(lam_f * H)],
                                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        self.solver = ca.nlpsol("design_fes", "ipopt", {"x": v, "f": f, "g": g, "p": pvec}, opts)

    def _interval_jac(self, n_sub: int, quantity: str, free: bool, K: int = 0,
                      L0: float = 0.0, values_only: bool = False) -> tuple[ca.Function, ca.Function | None]:
        """(values, Jacobian) of one interval as the NLP needs them: values (x1, c1, F), F the
        tracked force's samples; the dense Jacobian of (x1, [c1,] F) with respect to the inputs that
        depend on variables: x, (timing free: c), w_prev, w, (timing free: the length h)."""
        F = self.sur.interval(n_sub, K, L0)
        x, c, wp, w, h, pulse, split = [ca.SX.sym(F.name_in(i), F.sparsity_in(i)) for i in range(F.n_in())]
        x1, c1, Fc, Fe = F(x, c, wp, w, h, pulse, split)
        Fq = Fc if quantity == "F_c" else Fe
        outs = [x1] + ([c1] if free else []) + [Fq]
        wrt = [x] + ([c] if free else []) + [wp, w] + ([h] if free else [])
        if values_only:
            return ca.Function(f"{F.name()}_{quantity}", [x, c, wp, w, h, pulse, split], [x1, c1, Fq]), None
        J = ca.densify(ca.jacobian(ca.vertcat(*outs), ca.vertcat(*wrt)))
        name = f"{F.name()}_{quantity}"
        ins = [x, c, wp, w, h, pulse, split]
        return ca.Function(name, ins, [x1, c1, Fq]), ca.Function(name + "_jac", ins, [J])

    def decode(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t, z = self._decode(v)
        return np.asarray(t).ravel(), np.asarray(z).ravel()

    def terms(self, v: np.ndarray) -> dict:
        vals = self._terms_fn(v)
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        return {name: {"weight": wgt, "value": float(val) + self._term_consts.get(name, 0.0)}
                for (name, (_, wgt)), val in zip(self._term_exprs.items(), vals)}


def _trapezoid(y: np.ndarray, x: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def _interp_fn(t: np.ndarray, y: np.ndarray) -> ca.Function:
    """Linear interpolation of (t, y) (held beyond the ends) as a CasADi Function."""
    tt = np.concatenate([[t[0] - 1e3], t, [t[-1] + 1e3]])
    yy = np.concatenate([[y[0]], y, [y[-1]]])
    return ca.interpolant("target", "linear", [tt], yy)


def _smooth_window(t, t0: float, t1: float, ramp: float):
    """1 on [t0, t1], 0 outside, C2 (smootherstep) ramps of ``ramp`` s just outside (CasADi):
    sample times that move with the pulse times cross no corner."""
    def ss(y):
        y = ca.fmin(ca.fmax(y, 0.0), 1.0)
        return y * y * y * (10.0 + y * (6.0 * y - 15.0))
    return ss((t - (t0 - ramp)) / ramp) * ss((t1 + ramp - t) / ramp)


def _hat(x, width: float):
    """Triangular kernel max(0, 1 - |x| / width), rounded at its corners (CasADi)."""
    return ca.fmax(0.0, 1.0 - ca.sqrt(x * x + (0.05 * width) ** 2) / width)


def constant_schedule(muscle: Muscle, params: Parameters, time_s, level_N: float, window_s: tuple[float, float],
                      horizon_s: float, amplitude: str = "intensity", quantity: str = "F_c",
                      fixed: float | None = None, tol: float = 1e-4) -> Schedule:
    """The constant-stimulus schedule (every pulse the same intensity, or the same pulse width)
    whose mean force over ``window_s`` reaches ``level_N`` in the exact model: the smallest such
    stimulus, by bisection to ``tol`` of its maximum (the mean force rises with the stimulus, in
    steps of whole units). The baseline the charge-minimising design is compared with.
    ``fixed``: the other stimulus (default its maximum). Raises InputError if even the maximum
    stimulus stays below the level."""
    s = params["stimulation"]
    hi = float(s["i_max_mA"] if amplitude == "intensity" else s["pw_max_us"])
    other = float(s["pw_max_us"] if amplitude == "intensity" else s["i_max_mA"]) if fixed is None else float(fixed)
    t = np.asarray(time_s, float)
    col = "force_N" if quantity == "F_c" else "tendon_force_N"

    def mean_force(x: float) -> float:
        sched = (Schedule(t, np.full(t.size, x), np.full(t.size, other)) if amplitude == "intensity"
                 else Schedule(t, np.full(t.size, other), np.full(t.size, x)))
        r = simulate(muscle, sched.stimulation(amplitude, params).spike_trains(muscle, params), params, horizon_s)
        m = (r.time_s >= window_s[0]) & (r.time_s <= window_s[1])
        return float(np.mean(r[col][m]))

    top = mean_force(hi)
    if top < level_N:
        raise InputError("level_N", f"{level_N:.4g} N above the {top:.4g} N a constant maximal stimulus holds",
                         f"<= {top:.4g} N")
    lo, up = 0.0, hi
    while up - lo > tol * hi:
        mid = 0.5 * (lo + up)
        lo, up = (mid, up) if mean_force(mid) < level_N else (lo, mid)
    x = up
    return (Schedule(t, np.full(t.size, x), np.full(t.size, other)) if amplitude == "intensity"
            else Schedule(t, np.full(t.size, other), np.full(t.size, x)))

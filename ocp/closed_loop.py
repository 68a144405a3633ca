"""Closed-loop FES: NMPC with moving-horizon estimation on a simulated fatiguing muscle.

    loop = ClosedLoop(plant, controller_muscle, controller_params, target, LoopSettings(...))
    res = loop.run()                       # ClosedLoopResult
    res.to_csv("run.csv"); res.summary_to_json("run.json"); res.plot("run.png")

The experiment: the *plant* (:class:`Plant`) is the exact model (:class:`neuromech.engine.stepping.Stepper`,
per-unit fatigue), with its own parameters (the truth: e.g. F_max 15 % lower, fatigue 30 %
faster than the controller believes) and measurement noise. The controller knows its nominal
parameters and the measured force only. Every ``update_period_s``:

1. the estimator (:mod:`ocp.mhe`) fits the gain theta, the fatigue-rate factor s and the force
   state to the last ``window_s`` of measured force (averaged per control step) and applied
   amplitudes;
2. the predictive controller (:mod:`ocp.mpc`) chooses the amplitudes of the next ``horizon_s``
   (one per control step ``step_s``; every pulse of a step gets it) to track the target;
3. the first ``update_period_s`` of that plan is applied to the plant, which is advanced.

The model behind both is :class:`ocp.control_model.ControlModel`. A solve that fails does not
stop the run: the shifted previous plan is applied (NMPC) or the previous estimates kept (MHE),
counted in the summary and said on stderr. Solve times (``solve_time_*``: wall, per update,
everything the controller computes from the measurements to the new plan: the fatigue history,
the MHE, the NMPC; ``nmpc_time_*`` / ``mhe_time_*``: the solver calls alone); the plant's
simulation is not part of them (in a real experiment it is the muscle). The computation delay is taken as zero: the new plan starts at the
update instant; the goal that the median solve stays under 0.15 of the update period is what
makes that assumption honest.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from neuromech.engine.simulate import simulate
from neuromech.engine.stepping import Stepper
from neuromech.errors import InputError, SolverError, check_int, finite_real
from neuromech.io.atomic import atomic_write_text
from neuromech.io.provenance import plain, sidecar
from neuromech.io.result import finish_figure
from neuromech.io.table import TableResult
from neuromech.metrics import nrmse
from neuromech.model import fatigue as fat
from neuromech.model.anatomy import Muscle
from neuromech.model.recruitment import Stimulation
from neuromech.parameters import TYPES, Parameters

from .checks import check_controller_size
from .contraction import amplitude_limit
from .control_model import ControlModel, FatigueHistory, StepResponse
from .design import StimulationDesign
from .mhe import Estimator
from .mpc import Predictive, cap_report
from .targets import Target

#: Step of the finite difference for the fatigue history's sensitivity to the rate factor s.
DS = 1e-3


def _multiple(name: str, value: float, of: float, of_name: str) -> int:
    k = value / of
    if abs(k - round(k)) > 1e-6 * max(k, 1.0) or round(k) < 1:
        raise InputError(name, f"{value:g} s is not a whole multiple of {of_name} = {of:g} s",
                         f"a whole multiple of {of:g} s")
    return int(round(k))


@dataclass(frozen=True)
class LoopSettings:
    """The experiment's timing and the controller's settings (times s, forces N)."""

    duration_s: float = 60.0
    update_period_s: float = 0.5
    horizon_s: float = 2.0
    step_s: float = 0.1
    window_s: float = 4.0
    frequency_Hz: float = 50.0
    amplitude: str = "intensity"
    pulse_width_us: float = 250.0        # the fixed stimulus (intensity designs): for the plant's pulses
    noise_std_N: float = 5.0
    seed: int = 1
    output_dt_s: float = 1e-3
    smoothness: float = 0.02
    least_stimulation: float = 1e-3
    max_groups: int = 40
    max_iter: int = 30                   # sqpmethod's (or IPOPT's) iteration cap per solve
    retry_max_iter: int = 10             # the IPOPT retry of a failed sqpmethod solve (ocp.mpc.FALLBACK_MAX_ITER)
    solver: str = "sqp"                  # "sqp" (sqpmethod + qpOASES) | "ipopt", both Gauss-Newton (ocp.mpc)
    sigma_theta: float = 0.03
    sigma_s: float = 0.05

    def check(self) -> None:
        for k in ("duration_s", "update_period_s", "horizon_s", "step_s", "window_s", "frequency_Hz", "output_dt_s"):
            v = getattr(self, k)
            if not (finite_real(v) and v > 0):
                raise InputError(f"controller.{k}" if k not in ("duration_s",) else k, f"{v!r}", "> 0")
        if self.solver not in ("sqp", "ipopt"):
            raise InputError("controller.solver", repr(self.solver), "sqp | ipopt")
        for k in ("max_iter", "retry_max_iter"):
            check_int(f"controller.{k}", getattr(self, k), 0, 10000)
        if self.amplitude not in ("intensity", "pulse_width"):
            raise InputError("stimulation.amplitude", repr(self.amplitude), "intensity | pulse_width")
        if self.frequency_Hz > 200.0:
            raise InputError("stimulation.frequency_Hz", f"{self.frequency_Hz:g}", "(0, 200] Hz")
        pulse = 1.0 / self.frequency_Hz
        if self.update_period_s < pulse - 1e-12:
            raise InputError("controller.update_period_s", f"{self.update_period_s:g} s is shorter than the pulse "
                             f"period {pulse:g} s", f">= {pulse:g} s (1 / stimulation.frequency_Hz)")
        if self.step_s < pulse - 1e-12:
            raise InputError("controller.step_s", f"{self.step_s:g} s is shorter than the pulse period {pulse:g} s",
                             f">= {pulse:g} s (1 / stimulation.frequency_Hz)")
        _multiple("controller.step_s", self.step_s, self.output_dt_s, "output_dt_s")
        _multiple("controller.step_s", self.step_s, pulse, "the pulse period 1 / stimulation.frequency_Hz")
        _multiple("controller.update_period_s", self.update_period_s, self.step_s, "controller.step_s")
        _multiple("controller.horizon_s", self.horizon_s, self.step_s, "controller.step_s")
        _multiple("controller.window_s", self.window_s, self.step_s, "controller.step_s")
        _multiple("duration_s", self.duration_s, self.update_period_s, "controller.update_period_s")
        if self.horizon_s < self.update_period_s - 1e-12:
            raise InputError("controller.horizon_s", f"{self.horizon_s:g} s < update_period_s = {self.update_period_s:g} s",
                             f"[{self.update_period_s:g}, {self.duration_s:g}] s")
        if self.horizon_s > self.duration_s + 1e-12:
            raise InputError("controller.horizon_s", f"{self.horizon_s:g} s is beyond the run ({self.duration_s:g} s)",
                             f"[{self.update_period_s:g}, {self.duration_s:g}] s")
        if not (finite_real(self.noise_std_N) and self.noise_std_N >= 0):
            raise InputError("plant.noise_std_N", f"{self.noise_std_N!r}", ">= 0 N")
        for k, lo, hi in (("smoothness", 0.0, 1e6), ("least_stimulation", 0.0, 1e6), ("sigma_theta", 1e-6, 10.0),
                          ("sigma_s", 1e-6, 10.0)):
            v = getattr(self, k)
            if not (finite_real(v) and lo <= v <= hi):
                raise InputError(f"controller.{k}", f"{v!r}", f"[{lo:g}, {hi:g}]")

    @property
    def steps_per_update(self) -> int:
        return int(round(self.update_period_s / self.step_s))


class Plant:
    """The simulated muscle: exact model, its own parameters, and noisy force measurements
    (Gaussian, ``noise_std_N``, a seeded generator: same seed, same noise)."""

    def __init__(self, muscle: Muscle, params: Parameters, settings: LoopSettings):
        if not fat.enabled(params):
            raise InputError("plant.fatigue.enabled", "false", "true (a fatiguing plant)")
        self.muscle, self.params, self.settings = muscle, params, settings
        self.stepper = Stepper(muscle, params, output_dt_s=settings.output_dt_s, chunk_s=settings.step_s)
        self.rng = np.random.default_rng(settings.seed)

    def apply(self, t0_s: float, amplitudes: np.ndarray) -> dict:
        """Stimulate from ``t0_s`` with one amplitude per control step, advance; the window's samples
        and their measured force (``measured_N``)."""
        s = self.settings
        n_pulse = int(round(s.step_s * s.frequency_Hz))
        k0 = int(round(t0_s * s.frequency_Hz))
        times = (k0 + np.arange(amplitudes.size * n_pulse)) / s.frequency_Hz
        amp = np.repeat(amplitudes, n_pulse)
        on = amp > 0
        if on.any():
            key = "intensity_mA" if s.amplitude == "intensity" else "pulse_width_us"   # eq 4 or eq 3
            st = Stimulation.from_pulses(times[on], params=self.params, **{key: amp[on]})
            self.stepper.add_spikes(st.spike_trains(self.muscle, self.params))
        w = self.stepper.advance(amplitudes.size * s.step_s)
        w["measured_N"] = w["force_N"] + s.noise_std_N * self.rng.standard_normal(w["force_N"].size)
        return w


def status_counts(updates: list[dict]) -> dict:
    """How many updates ended with each NMPC and MHE status (``"nmpc: Solve_Succeeded": 118``...):
    the summary's ``solver_statuses``."""
    statuses: dict = {}
    for u in updates:
        for key in ("nmpc_status", "mhe_status"):
            name = f"{key.split('_')[0]}: {u[key]}"
            statuses[name] = statuses.get(name, 0) + 1
    return statuses


@dataclass
class ClosedLoopResult(TableResult):
    time_s: np.ndarray
    series: dict                      # column -> (n,) on the plant's samples
    summary: dict
    settings: LoopSettings
    updates: list = field(default_factory=list)   # per update: time, statuses, solve times, estimates

    COLUMNS = ("time_s", "target_N", "force_N", "measured_N", "intensity_mA", "fatigue_estimated",
               "fatigue_plant", "theta_estimated", "s_estimated")

    def column_info(self) -> list[dict]:
        amp = "intensity_mA" if self.settings.amplitude == "intensity" else "pulse_width_us"
        d = {"time_s": ("s", "end of each output interval"), "target_N": ("N", "the target force"),
             "force_N": ("N", "the plant's muscle force (exact model, noise-free)"),
             "measured_N": ("N", "force_N + Gaussian measurement noise (what the controller sees)"),
             amp: ("mA" if amp == "intensity_mA" else "us", "the applied amplitude (every pulse of its control step)"),
             "fatigue_estimated": ("1", "the controller's estimate of the pool's force capacity lost "
                                   "(share-weighted, 0 = fresh)"),
             "fatigue_plant": ("1", "the plant's true capacity lost (share-weighted over all units)"),
             "theta_estimated": ("1", "the estimated force gain (1 = nominal)"),
             "s_estimated": ("1", "the estimated fatigue-rate factor (1 = nominal)"),
             "open_loop_force_N": ("N", "the plant's force under the open-loop (design-fes) schedule, no feedback")}
        return [{"name": k, "unit": d[k][0], "description": d[k][1]} for k in self._columns()]

    def _columns(self):
        amp = "intensity_mA" if self.settings.amplitude == "intensity" else "pulse_width_us"
        extra = ["open_loop_force_N"] if "open_loop_force_N" in self.series else []
        return [amp if c == "intensity_mA" else c for c in self.COLUMNS] + extra

    def table(self) -> dict[str, np.ndarray]:
        """The run's columns on its output grid (the amplitude's name says intensity or pulse width)."""
        return {c: self.series[c] for c in self._columns()}

    def summary_to_json(self, path, sidecar_of=None, **provenance) -> None:
        """The summary, atomically. ``sidecar_of``: the run's CSV (written), whose sidecar this file
        then is as well (its provenance and columns, :func:`neuromech.io.provenance.sidecar`, and the
        summary's keys)."""
        d = dict(self.summary)
        if sidecar_of is not None:
            d = {**sidecar(sidecar_of, self.column_info(), **provenance), **plain(d)}
        atomic_write_text(path, json.dumps(d, indent=2, allow_nan=False) + "\n")

    def plot(self, path=None):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        s = self.series
        fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
        ax[0].plot(self.time_s, s["measured_N"], color="0.8", lw=0.5, label="measured")
        ax[0].plot(self.time_s, s["force_N"], lw=0.8, label="plant force")
        ax[0].plot(self.time_s, s["target_N"], "k--", lw=1, label="target")
        if "open_loop_force_N" in s:
            ax[0].plot(self.time_s, s["open_loop_force_N"], lw=0.8, alpha=0.7, label="open loop (design-fes)")
        ax[0].set_ylabel("force (N)")
        ax[0].legend(loc="upper right", fontsize=8)
        ax[0].set_title(f"closed loop NRMSE {100 * self.summary['closed_loop_nrmse']:.1f} %"
                        + (f", open loop {100 * self.summary['open_loop_nrmse']:.1f} %"
                           if self.summary.get("open_loop_nrmse") is not None else ""))
        amp = self._columns()[4]
        ax[1].plot(self.time_s, s[amp], lw=0.8)
        ax[1].set_ylabel("intensity (mA)" if amp == "intensity_mA" else "pulse width (us)")
        # the columns are fractions (0 = fresh, 1 = no force left); drawn in %
        ax[2].plot(self.time_s, 100 * s["fatigue_plant"], label="plant (true)")
        ax[2].plot(self.time_s, 100 * s["fatigue_estimated"], "--", label="estimated by the MHE")
        ax[2].set_ylabel("force capacity lost (%)")
        ax[2].set_title("fatigue: share of the fresh pool's force capacity lost (0 % fresh, 100 % none left; "
                        "share-weighted over the units)", fontsize=9)
        ax[2].set_xlabel("time (s)")
        ax[2].legend(fontsize=8)

        return finish_figure(fig, path)


@dataclass
class _LoopState:
    """What a closed-loop run carries from update to update: the groups' fatigue history, the
    current plan (amplitudes, mA or us, one per control step of the horizon), the estimated model
    force at every step boundary (n_steps + 1, N), the estimated fatigue fraction, theta and s at
    every step boundary, what was applied and measured (one mean per control step, N), the
    estimates, the plant's windows, the updates' records and the counts of failures."""
    hist_f: FatigueHistory
    plan: np.ndarray
    F_track: np.ndarray
    est_fatigue: np.ndarray
    theta_at: np.ndarray
    s_at: np.ndarray
    u_applied: np.ndarray = field(default_factory=lambda: np.zeros(0))
    y_means: np.ndarray = field(default_factory=lambda: np.zeros(0))
    theta: float = 1.0
    s_fat: float = 1.0
    u_prev: float = 0.0
    windows: list = field(default_factory=list)
    updates: list = field(default_factory=list)
    fail_mpc: int = 0
    fail_mhe: int = 0
    saturated: int = 0


class ClosedLoop:
    """NMPC + MHE on :class:`Plant` with the nominal ``muscle`` / ``params`` (fatigue on) as the
    controller's model; ``target``: a :class:`ocp.targets.Target` in newtons."""

    def __init__(self, plant: Plant, muscle: Muscle, params: Parameters, target: Target, settings: LoopSettings,
                 response: StepResponse | None = None, warn=None):
        settings.check()

        check_controller_size(settings, muscle)   # the NLPs' size, before they are built
        if target.scale != "N":
            raise InputError("target.scale", repr(target.scale), "N (scale the target before)")
        self.plant, self.settings, self.target = plant, settings, target
        self.warn = warn or (lambda msg: print(f"neuromech: warning: {msg}", file=sys.stderr))
        s = settings
        self.response = response or StepResponse.tabulate(muscle, params, s.frequency_Hz, s.amplitude)
        self.model = ControlModel(muscle, params, self.response, s.step_s, s.amplitude, s.max_groups)
        self.x_max = amplitude_limit(params, s.amplitude)
        self.force_ref_N = max(target.peak_N, 1.0)
        n_sample = int(round(s.step_s / s.output_dt_s))
        sigma_y = max(s.noise_std_N / np.sqrt(n_sample), 0.01 * self.force_ref_N)
        self.H = int(round(s.horizon_s / s.step_s))
        self.Nw = int(round(s.window_s / s.step_s))
        # bounded by iteration caps only (max_iter, the IPOPT fallback's too), never by wall time: the
        # same config and seed give the same run whatever the machine's load; the caps are sized so
        # that the worst case stays within the update period (docs/ocp.md; the summary measures it)
        self.mpc = Predictive(self.model, self.H, self.force_ref_N, s.smoothness, s.least_stimulation, s.max_iter,
                              solver=s.solver, retry_max_iter=s.retry_max_iter)
        self.mhe = Estimator(self.model, self.Nw, self.force_ref_N, sigma_y, s.sigma_theta, s.sigma_s,
                             max_iter=s.max_iter, solver=s.solver, retry_max_iter=s.retry_max_iter)

    def target_means(self, k0: int, n: int) -> np.ndarray:
        """The target's mean over control steps k0..k0+n-1 (s.step_s each), from fine samples."""
        s = self.settings
        fine = 20
        t = (k0 * fine + np.arange(n * fine) + 0.5) * s.step_s / fine
        return self.target(t).reshape(n, fine).mean(axis=1)

    def run(self, progress=None) -> ClosedLoopResult:
        s = self.settings
        n_steps = int(round(s.duration_s / s.step_s))
        spu = s.steps_per_update
        n_upd = n_steps // spu
        F_track = np.zeros(n_steps + 1)            # the estimated model force at every step boundary
        plan = self.model.steady_amplitude(self.target_means(0, self.H))
        hist_f = FatigueHistory(self.model, n_steps, 1.0, DS)   # the groups' fatigue along the history
        st = _LoopState(hist_f, plan, F_track, np.zeros(n_steps + 1), np.ones(n_steps + 1), np.ones(n_steps + 1))
        for j in range(n_upd):
            k = j * spu
            t_update = time.perf_counter()      # the controller's whole work for this update, from here
            wall_mhe, mhe_status, mhe_iter = self._estimate(st, j, k)
            x0, r, sol = self._plan(st, k)
            wall_update = time.perf_counter() - t_update
            pred = self._take_plan(st, sol, j, k)
            self._apply(st, k, x0, r)
            st.updates.append({"time_s": k * s.step_s, "nmpc_status": sol.status, "mhe_status": mhe_status,
                               "nmpc_s": sol.wall_s, "nmpc_iterations": sol.iterations, "mhe_s": wall_mhe,
                               "mhe_iterations": mhe_iter, "solve_s": wall_update, "theta": st.theta,
                               "nmpc_attempts": list(self.mpc.solver.attempts),
                               "mhe_attempts": list(self.mhe.solver.attempts) if k > 0 else [],
                               "s": st.s_fat, "predicted_N": None if pred is None else pred[:spu].tolist()})
            st.plan = np.concatenate([st.plan[spu:], np.full(spu, st.plan[-1])])   # the shifted plan: next guess
            if progress:
                progress(j + 1, n_upd)
        res = self._result(st.windows, st.updates, st.u_applied, st.est_fatigue, st.theta_at, st.s_at,
                           st.fail_mpc, st.fail_mhe, st.saturated)
        res.summary["fatigue_history_reruns"] = hist_f.full_runs
        return res

    def _estimate(self, st: _LoopState, j: int, k: int) -> tuple[float, str, int]:
        """The MHE of update ``j`` (control step ``k``) on the window of measured means before k:
        (its wall time s, status, iterations). A success updates the estimates theta, s and the
        force at k in ``st``; a failure keeps them (with a warning)."""
        if k == 0:
            return 0.0, "none (no measurement yet)", 0
        s = self.settings
        lo = k - self.Nw
        pad = max(0, -lo)
        y = np.concatenate([np.zeros(pad), st.y_means[max(lo, 0):k]])
        u = np.concatenate([np.zeros(pad), st.u_applied[max(lo, 0):k]])
        mask = np.concatenate([np.zeros(pad), np.ones(k - max(lo, 0))])
        # the window's starting fatigue for the current s and its sensitivity to s
        w0 = max(lo, 0)
        hist_f = st.hist_f
        est = self.mhe.solve(hist_f.at(w0, st.s_fat), hist_f.jac(w0), (st.F_track[w0], st.theta, st.s_fat), y, u, mask)
        if est.success:
            st.theta, st.s_fat = est.theta, est.s
            F_now = est.F_end_N
        else:
            st.fail_mhe += 1
            self.warn(f"update {j} (t = {k * s.step_s:g} s): the estimator failed ({est.status}); "
                      "keeping the previous estimates")
            F_now = st.F_track[k]
        st.F_track[k] = F_now
        return est.wall_s, est.status, est.iterations

    def _plan(self, st: _LoopState, k: int):
        """(x0, r, the NMPC's solution): the model's state at step ``k`` (force N, then the groups'
        fatigue for the current s), the target's step means over the horizon (H,) N, and the solve."""
        st.hist_f.follow(st.s_fat)
        f_now = st.hist_f.at(k, st.s_fat)
        x0 = np.concatenate([[st.F_track[k]], f_now])
        r = self.target_means(k, self.H)
        sol = self.mpc.solve(x0, np.array([st.theta, st.s_fat]), r, st.u_prev, st.plan)
        return x0, r, sol

    def _take_plan(self, st: _LoopState, sol, j: int, k: int):
        """The NMPC solution's plan into ``st`` and its predicted force (N), or, failed, None and the
        shifted previous plan kept (with a warning)."""
        if sol.success:
            st.plan = sol.u
            return sol.y
        st.fail_mpc += 1
        self.warn(f"update {j} (t = {k * self.settings.step_s:g} s): the controller's solve failed ({sol.status}); "
                  "applying the shifted previous plan")
        return None

    def _apply(self, st: _LoopState, k: int, x0: np.ndarray, r: np.ndarray) -> None:
        """Apply the plan's first update (steps k.. of the amplitude, mA or us) to the plant and
        record in ``st`` the model's force along it, the measured means, the fatigue estimated."""
        spu = self.settings.steps_per_update
        apply = st.plan[:spu].copy()
        if np.any(apply >= self.x_max * (1 - 1e-6)) and np.any(r[:spu] > 0):
            st.saturated += 1
        # the model's force along the applied steps: the next estimate's prior
        X, _ = self.model.rollout(spu)(x0, apply.reshape(1, -1), [st.theta, st.s_fat])
        st.F_track[k + 1:k + spu + 1] = np.asarray(X)[0]
        w = self.plant.apply(k * self.settings.step_s, apply)
        st.windows.append(w)
        ym = w["measured_N"].reshape(spu, -1).mean(axis=1)
        st.y_means = np.concatenate([st.y_means, ym])
        st.u_applied = np.concatenate([st.u_applied, apply])
        st.u_prev = float(apply[-1])
        st.hist_f.extend(apply)
        st.est_fatigue[k + 1:k + spu + 1] = self.model.fatigue_fraction(
            st.hist_f.at(np.arange(k + 1, k + spu + 1), st.s_fat))
        st.theta_at[k + 1:k + spu + 1], st.s_at[k + 1:k + spu + 1] = st.theta, st.s_fat

    def _result(self, windows, updates, u_applied, est_fatigue, theta_at, s_at, fail_mpc, fail_mhe, saturated):
        s = self.settings
        cat = {k: np.concatenate([w[k] for w in windows]) for k in ("time_s", "force_N", "measured_N")}
        t = cat["time_s"]
        step_of = np.minimum(((t - 1e-9) / s.step_s).astype(int), u_applied.size - 1)
        share_T = np.array([self.plant.muscle.share[self.plant.muscle.type_index == i].sum() for i in range(4)])
        fat_plant = sum(share_T[i] * np.concatenate([w[f"fatigue_{T}"] for w in windows])
                        for i, T in enumerate(TYPES)) / share_T.sum()
        k_of = np.minimum(step_of + 1, est_fatigue.size - 1)
        amp = "intensity_mA" if s.amplitude == "intensity" else "pulse_width_us"
        series = {"time_s": t, "target_N": self.target(t), "force_N": cat["force_N"], "measured_N": cat["measured_N"],
                  amp: u_applied[step_of], "fatigue_estimated": est_fatigue[k_of], "fatigue_plant": fat_plant,
                  "theta_estimated": theta_at[k_of], "s_estimated": s_at[k_of]}
        solve = np.array([u["solve_s"] for u in updates])
        statuses = status_counts(updates)
        summary = {
            "update_period_s": s.update_period_s, "horizon_s": s.horizon_s, "step_s": s.step_s,
            "window_s": s.window_s, "solver": s.solver, "duration_s": s.duration_s, "frequency_Hz": s.frequency_Hz,
            "n_updates": len(updates),
            "solve_time_median_s": float(np.median(solve)), "solve_time_max_s": float(solve.max()),
            "nmpc_time_median_s": float(np.median([u["nmpc_s"] for u in updates])),
            "mhe_time_median_s": float(np.median([u["mhe_s"] for u in updates[1:]])) if len(updates) > 1 else 0.0,
            "solver_statuses": statuses, "failed_nmpc_solves": fail_mpc, "failed_mhe_solves": fail_mhe,
            "updates_at_max_amplitude": saturated,
            "closed_loop_nrmse": nrmse(series["target_N"], series["force_N"]),
            "ripple_nrmse": ripple_nrmse(series["target_N"], series["force_N"], s),
            "open_loop_nrmse": None,
            "theta_final": float(theta_at[-1]), "s_final": float(s_at[-1]),
            "fatigue_plant_final": float(fat_plant[-1]), "fatigue_estimated_final": float(est_fatigue[-1]),
            "tabulate_s": self.response.tabulate_s,
            **cap_report({"nmpc": self.mpc.solver, "mhe": self.mhe.solver}, updates, s.update_period_s),
        }
        return ClosedLoopResult(t, series, summary, s, updates)


def ripple_nrmse(target_N: np.ndarray, force_N: np.ndarray, settings: LoopSettings) -> float:
    """The part of the tracking NRMSE no amplitude controller at this frequency removes: the
    NRMSE (eq 29) of ``target + (F - F_bar)``, F_bar the force's moving mean over one pulse period
    (the ripple of unfused contractions)."""
    n = max(1, int(round(1.0 / (settings.frequency_Hz * settings.output_dt_s))))
    F_bar = np.convolve(force_N, np.ones(n) / n, mode="same")
    return nrmse(target_N, target_N + force_N - F_bar)


def open_loop_baseline(loop: ClosedLoop, res: ClosedLoopResult, period_s: float | None = None) -> None:
    """The open-loop baseline: the schedule design-fes (:class:`ocp.design.StimulationDesign`) makes
    once on the nominal model, applied to the same plant without feedback. design-fes's model is
    fresh (it has no fatigue), so for a repeated target (``period_s``) it designs one period and
    the schedule is repeated (measured: the whole 60 s at 50 Hz, 1500 pulses, did not fit in the
    24 GiB of the 2-core machine); else it designs the whole run. The pulses are the loop's
    (``stimulation.frequency_Hz``), where the target is above zero. Adds ``open_loop_nrmse`` and the
    design's status and time to ``res.summary`` and ``open_loop_force_N`` / the amplitude to
    ``res.series``; a failed design is reported there (status, ``open_loop_nrmse`` None) and on
    stderr, and the closed-loop result stands."""

    s = loop.settings
    span = float(period_s or s.duration_s)
    f = s.frequency_Hz
    tp = np.arange(int(np.floor(span * f + 1e-9))) / f
    on = np.maximum(loop.target(tp), loop.target(tp + 1.0 / f)) > 0
    horizon = min(span, float(tp[on][-1]) + 0.5) if on.any() else span
    knots = loop.target.time_s[loop.target.time_s < horizon - 1e-9]
    tg = Target(np.append(knots, horizon), loop.target(np.append(knots, horizon)), "F_c", "N", "target")
    nominal = loop.model.params.override({"fatigue.enabled": False})
    amp = s.amplitude
    t0 = time.perf_counter()
    summary = res.summary
    summary.update(open_loop_method="design-fes (ocp.design) on the nominal fresh model, "
                   + (f"one {span:g} s period repeated" if period_s else "the whole run"),
                   open_loop_pulses_designed=int(on.sum()))
    try:
        design = StimulationDesign(loop.model.muscle, nominal, tg, time_s=tp[on], decision=(amp,),
                                   objective={"tracking": 1.0, "smoothness": 1e-3}, horizon_s=horizon,
                                   **({"pulse_width_us": s.pulse_width_us} if amp == "intensity" else {}))
        d = design.solve()
    except SolverError as e:
        summary.update(open_loop_status=str(e), open_loop_nrmse=None, open_loop_design_s=time.perf_counter() - t0)
        loop.warn(f"open loop: design-fes failed ({e}); no open-loop baseline")
        return
    summary.update(open_loop_status=d.status, open_loop_design_s=time.perf_counter() - t0)
    n_rep = int(np.ceil(s.duration_s / span - 1e-9))
    times = np.concatenate([d.schedule.time_s + j * span for j in range(n_rep)])
    vals = np.tile(d.schedule.intensity_mA if amp == "intensity" else d.schedule.pulse_width_us, n_rep)
    keep = (times < s.duration_s - 1e-12) & (vals > 0)
    pl = loop.plant
    key = "intensity_mA" if amp == "intensity" else "pulse_width_us"
    st = Stimulation.from_pulses(times[keep], params=pl.params, **{key: vals[keep]})
    r = simulate(pl.muscle, st.spike_trains(pl.muscle, pl.params), pl.params, s.duration_s, output_dt_s=s.output_dt_s)
    F = r.force_N[1:1 + res.time_s.size]
    res.series["open_loop_force_N"] = F
    summary["open_loop_nrmse"] = nrmse(res.series["target_N"], F)

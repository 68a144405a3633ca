"""Endurance on a joint: the most repeated extensions that reach a target angle on a fatiguing muscle.

    design = JointEnduranceDesign(skeleton, DesignMuscle("quadriceps", "quadriceps", muscle, params, (1.047,)),
                                  target_rad=1.047, q0_rad=1.365, protocol=Protocol(5.0, 5.0, 1.0))
    # or a list of DesignMuscle: one designed, the others silent (designed=False: the elbow's triceps)
    res = design.solve()      # JointEnduranceResult; SolverError if no NLP solves
    res.to_csv("schedule.csv"); res.angles_to_csv("angles.csv"); res.summary_to_json("summary.json")

Definitions (constructor arguments):

* repetition j starts at j (on_s + off_s): a train of ``on_s`` at the repetition's frequency and
  amplitude (intensity, or pulse width), the amplitude ramped linearly from 0 over its first
  ``ramp_s`` (a step at the device maximum throws the lightly damped shank past full extension,
  out of the joint's range), then ``off_s`` of rest; its *mean angle* is the exact model's angle
  (1 ms samples) averaged over the plateau window [onset + settle_s, onset + on_s];
* a repetition *reaches* the target when its mean angle is at least as far from the start as the
  target, less ``tolerance_deg`` (the angle may go beyond it: a stronger contraction extends the
  knee further); the *held count* is the largest N with repetitions 1..N all reaching it, on the
  exact model on the skeleton with fatigue on (:func:`neuromech.engine.joint.simulate_joint`); a
  schedule that drives the joint out of its range ends there (that repetition is not held). The
  count within the tolerance either side (``held_within_tolerance``) is reported too.

Method. The mean angle over the plateau reaches the target when the muscle's plateau torque there
is at least the torque that holds the limb still at the target (gravity and the passive moment,
:meth:`ocp.joint_design.JointDesign.holding_torque`). So the schedule is designed by the isometric
endurance design (:class:`ocp.endurance.EnduranceDesign`: per repetition the amplitude and the
frequency, the contraction-level fatigue model, its corrections on the exact isometric model) on
the muscle isometric at the target angle (its rest length moved by the path's change,
:meth:`ocp.joint_design.JointDesign.isometric_at`), with the force target F_hold = tau_hold(q_t) /
R(q_t) x (1 + ``hold_margin``); the isometric model's plateau force is the contractile force's,
equal to the tendon's on a plateau. The isometric stage's trains are flat (no ramp): the ramp only
removes discharges, so the isometric stage is slightly pessimistic on fatigue.

Every schedule, designed and baseline, is then simulated on the skeleton with fatigue on over all
its repetitions and counted as above. The isometric stage is a proxy (the muscle held at the
target's length while the joint moves past it): with ``extend`` (default), while the designed
schedule reaches the target on the joint in every repetition, one more repetition at the maximal
amplitude and the last frequency is appended and kept if it reaches the target too. Baselines, chosen on the exact joint model:

* constant ``reference_frequency_Hz``, the lowest constant amplitude whose first repetition reaches
  the target (bisection on the joint model, to 0.1 % of the device range);
* the best constant amplitude at that frequency, on a grid of ``baseline_grid`` amplitudes from it
  to the device maximum;
* the best constant frequency, over ``baseline_frequencies_Hz`` and the reference frequency, at
  the device maximum and at the best constant amplitude above (on a light limb, the elbow, the
  maximum throws the joint out of its range at every frequency).

Before any work: a target outside the joint's range, or one the muscle cannot hold even fresh at
its maximal stimulus (static torque at the reference frequency,
:meth:`ocp.joint_design.JointDesign.static_torque`), is an :class:`~neuromech.errors.InputError`
naming the best holdable angle.
"""
from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from neuromech.engine.joint import JointMuscle, simulate_joint
from neuromech.errors import InputError, PhysicalDomainError, check_int, finite_real
from neuromech.io.atomic import atomic_write_text
from neuromech.io.provenance import columns
from neuromech.io.spikes import SpikeTrains
from neuromech.io.table import write_table
from neuromech.model.fatigue import enabled as fatigue_enabled
from neuromech.model.recruitment import MAX_TRAIN_HZ, Stimulation, Train
from neuromech.model.skeleton import Skeleton

from .contraction import Protocol, amplitude_limit
from .endurance import OK_STATUSES, ContractionSchedule, EnduranceDesign, held_count
from .joint_design import DesignMuscle, JointDesign, JointTarget
from .schedule import PulseTrain

#: Spacing of the exact joint model's samples for the plateau means (s).
OUTPUT_DT_S = 1e-3


@dataclass
class JointRun:
    """One schedule on the exact joint model: its mean angle per repetition simulated (rad), the
    held counts, and where it left the joint's range (None if it did not)."""

    amplitude: np.ndarray
    frequency_Hz: np.ndarray
    mean_angle_rad: np.ndarray
    held: int
    held_within_tolerance: int
    out_of_range: str | None = None

    def summary(self) -> dict:
        return {"held_exact_joint": self.held, "held_within_tolerance_exact_joint": self.held_within_tolerance,
                "repetitions_simulated": int(self.mean_angle_rad.size),
                "mean_angle_deg": np.degrees(self.mean_angle_rad).round(3).tolist(),
                "out_of_range": self.out_of_range}


@dataclass
class JointEnduranceResult:
    joint: str
    target_rad: float
    tolerance_deg: float
    holding_torque_N_m: float
    moment_arm_m: float
    holding_force_N: float
    target_force_N: float
    schedule: ContractionSchedule
    designed: JointRun
    baselines: dict            # name -> (JointRun, description)
    isometric: object          # the isometric stage's EnduranceResult
    times_s: dict = field(default_factory=dict)
    extended: int = 0          # repetitions appended on the joint after the isometric stage's schedule

    @property
    def best_baseline(self) -> tuple[str, JointRun]:
        return max(self.baselines.items(), key=lambda kv: kv[1][0].held)[0], \
            max(self.baselines.values(), key=lambda v: v[0].held)[0]

    def summary(self) -> dict:
        iso = self.isometric
        return {
            "joint": self.joint, "target_deg": math.degrees(self.target_rad), "tolerance_deg": self.tolerance_deg,
            "holding_torque_N_m": self.holding_torque_N_m, "moment_arm_m": self.moment_arm_m,
            "holding_force_N": self.holding_force_N, "target_force_N": self.target_force_N,
            "held_designed_exact_joint": self.designed.held,
            "held_designed_within_tolerance_exact_joint": self.designed.held_within_tolerance,
            "held_baselines_exact_joint": {k: v[0].held for k, v in self.baselines.items()},
            "repetitions_designed_isometric": int(self.schedule.onset_s.size - self.extended),
            "repetitions_appended_on_joint": self.extended,
            "gain_vs_best_baseline": ((self.designed.held / self.best_baseline[1].held - 1.0)
                                      if self.best_baseline[1].held else None),
            "designed": self.designed.summary(),
            "baselines": {k: {"description": d, **r.summary()} for k, (r, d) in self.baselines.items()},
            "isometric_stage": {"held_designed_exact_isometric": iso.held_designed,
                                "held_baseline_exact_isometric": iso.baseline["held"],
                                "model_error": iso.model_error},
            "solves": [s.__dict__ for s in iso.solves],
            "all_solves_succeeded": all(s.status in OK_STATUSES for s in iso.solves),
            "times_s": self.times_s,
        }

    def summary_line(self) -> str:
        b = ", ".join(f"{r.held} for the {d}" for r, d in self.baselines.values())
        failed = sum(s.status not in OK_STATUSES for s in self.isometric.solves)
        return (f"held {self.designed.held} repetitions to {math.degrees(self.target_rad):.1f} deg "
                f"(tolerance {self.tolerance_deg:g} deg, exact joint model) against {b}; "
                f"{len(self.isometric.solves)} solves ({failed} failed)")

    def to_csv(self, path, sidecar: bool = True, **provenance) -> None:
        """The designed schedule (:class:`ocp.endurance.ContractionSchedule`), its sidecar with the counts."""
        provenance["extra"] = {"held_designed_exact_joint": self.designed.held,
                               "held_baselines_exact_joint": {k: v[0].held for k, v in self.baselines.items()},
                               **(provenance.get("extra") or {})}
        self.schedule.to_csv(path, sidecar, **provenance)

    def angle_columns(self) -> tuple[str, ...]:
        return ("repetition", "onset_s", f"target_{self.joint}_deg", f"mean_{self.joint}_deg", "reached")

    def angles_to_csv(self, path, sidecar: bool = True, **provenance) -> None:
        """Per designed repetition: its onset, the target, the exact joint model's mean angle over the
        plateau window (empty after the run left the joint's range) and whether it reached the
        target, atomically."""
        n = self.schedule.onset_s.size
        cols = self.angle_columns()
        q = np.full(n, np.nan)        # NaN: not simulated (the run left the joint's range before)
        q[:self.designed.mean_angle_rad.size] = np.degrees(self.designed.mean_angle_rad)
        table = {cols[0]: np.arange(1, n + 1), cols[1]: self.schedule.onset_s[:n],
                 cols[2]: np.full(n, math.degrees(self.target_rad)), cols[3]: q,
                 cols[4]: (np.arange(n) < self.designed.held).astype(int)}
        info = columns(cols, {cols[0]: ("1", "repetition number, from 1"),
                              cols[1]: ("s", "first pulse of the repetition"),
                              cols[2]: ("deg", "target angle (the joint's coordinate)"),
                              cols[3]: ("deg", "exact joint model's mean angle over the plateau window, fatigue on"),
                              cols[4]: ("1", "1 if this and every earlier repetition reached the target")})
        write_table(path, table, info, ("%d", "%.6g", "%.6g", "%.6g", "%d"), blank_nan=(cols[3],), sidecar=sidecar,
                    **provenance)

    def summary_to_json(self, path) -> None:
        atomic_write_text(path, json.dumps(self.summary(), indent=2) + "\n")


class JointEnduranceDesign:
    """Repeated movements to ``target_rad`` from ``q0_rad`` by one muscle (module docstring):
    ``muscle`` is a :class:`~ocp.joint_design.DesignMuscle`, or a sequence of them with exactly one
    designed, the others silent (no stimulus: they follow the joint, their passive forces on the
    skeleton in every exact run, as the elbow's triceps). The
    isometric stage's options (``n_max``, ``amplitude``, ``amplitude_bounds``,
    ``frequency_bounds_Hz``, ``margin``, ``max_iter``, ``frequency_step_Hz``, ``n_sub``,
    ``max_groups``, ``correction_rounds``) go to :class:`ocp.endurance.EnduranceDesign`. Every
    input is checked here, with the reach check (a few exact isometric runs)."""

    def __init__(self, skeleton: Skeleton, muscle: DesignMuscle, target_rad: float, q0_rad: float,
                 protocol: Protocol | None = None, *, ramp_s: float | None = None, tolerance_deg: float = 2.0,
                 hold_margin: float = 0.02, reference_frequency_Hz: float = 30.0, baseline_grid: int = 6,
                 baseline_frequencies_Hz=(), cap_ratio: float | None = 1.05, extend: bool = True, **isometric):
        self.protocol = protocol or Protocol()
        p = self.protocol
        self.ramp_s = float(p.settle_s if ramp_s is None else ramp_s)
        muscles = [muscle] if isinstance(muscle, DesignMuscle) else list(muscle)
        if not muscles or not all(isinstance(m, DesignMuscle) for m in muscles) \
                or sum(m.designed for m in muscles) != 1:
            raise InputError("joint.muscles", f"{[getattr(m, 'name', m) for m in muscles]!r}",
                             'one designed muscle, the others silent (input = "none")')
        self.design_index = next(i for i, m in enumerate(muscles) if m.designed)
        muscle = muscles[self.design_index]
        # the joint kernel runs fatigue in every muscle or in none: a silent muscle (no discharge,
        # nothing to fatigue) takes the designed one's switch
        on = fatigue_enabled(muscle.params)
        muscles = [m if m.designed or fatigue_enabled(m.params) == on
                   else replace(m, params=m.params.override({"fatigue.enabled": on})) for m in muscles]
        if not (finite_real(self.ramp_s) and 0 <= self.ramp_s <= p.settle_s):
            raise InputError("protocol.ramp_s", f"{ramp_s!r} out of range", f"[0, settle_s = {p.settle_s:g}] s")
        if not (finite_real(tolerance_deg) and 0 <= tolerance_deg <= 30):
            raise InputError("target.tolerance_deg", f"{tolerance_deg!r} out of range", "[0, 30] deg")
        if not (finite_real(hold_margin) and 0 <= hold_margin < 1):
            raise InputError("target.hold_margin", f"{hold_margin!r} out of range", "[0, 1)")
        if not (finite_real(reference_frequency_Hz) and 0 < reference_frequency_Hz <= MAX_TRAIN_HZ):
            raise InputError("target.reference_frequency_Hz", f"{reference_frequency_Hz!r} out of range",
                             f"(0, {MAX_TRAIN_HZ:g}] Hz")
        self.baseline_grid = check_int("baseline.grid", baseline_grid, 1, 50)
        fr = baseline_frequencies_Hz
        if not (isinstance(fr, (list, tuple)) and len(fr) <= 50
                and all(finite_real(x) and 1.0 / p.on_s <= x <= MAX_TRAIN_HZ for x in fr)):
            raise InputError("baseline.frequencies_Hz", f"{fr!r} out of range",
                             f"a list of at most 50 frequencies in [{1.0 / p.on_s:g}, {MAX_TRAIN_HZ:g}] Hz")
        self.baseline_frequencies_Hz = tuple(float(x) for x in fr)
        if not (finite_real(target_rad) and finite_real(q0_rad)):
            raise InputError("target.angle_deg", f"{target_rad!r}", "a finite angle")
        self.target_rad, self.q0_rad = float(target_rad), float(q0_rad)
        if abs(self.target_rad - self.q0_rad) < math.radians(1.0):
            raise InputError("target.angle_deg", f"{math.degrees(self.target_rad):.4g} deg, within 1 deg of the "
                             f"start {math.degrees(self.q0_rad):.4g} deg", "an angle the muscle moves the joint to")
        self.tolerance_deg, self.hold_margin = float(tolerance_deg), float(hold_margin)
        if not isinstance(extend, bool):
            raise InputError("decision.extend", f"{extend!r}", "true or false")
        self.extend = extend
        self.reference_frequency_Hz = float(reference_frequency_Hz)
        self.amplitude = isometric.get("amplitude", "intensity")
        self.x_max = amplitude_limit(muscle.params, self.amplitude) if self.amplitude in ("intensity", "pulse_width") \
            else None
        # the joint's checks (range, posture, muscle) and the reach check: the JointDesign's, on a
        # ramp to the target and back (at the reference frequency, the maximal stimulus)
        tg = JointTarget.ramp_hold_return(self.q0_rad, self.target_rad, max(self.ramp_s, 0.1), p.on_s - p.settle_s,
                                          joint=skeleton.q_names[0] if isinstance(skeleton, Skeleton) else "knee")
        n = max(1, int(math.floor((tg.end_s - 0.05) * self.reference_frequency_Hz)))
        with warnings.catch_warnings():   # an out-of-reach target is refused below, not warned about
            warnings.simplefilter("ignore")
            try:
                jd = JointDesign(skeleton, muscles, tg, [self.q0_rad], train=PulseTrain(n, self.reference_frequency_Hz),
                                 amplitude=self.amplitude if self.amplitude in ("intensity", "pulse_width") else "intensity")
            except InputError as e:
                if str(e).startswith("target:"):
                    raise InputError("target.angle_deg", str(e).split(":", 1)[1].strip()) from None
                raise
        if not jd.reach["reachable"]:
            raise InputError("target.angle_deg", f"{math.degrees(self.target_rad):.4g} deg: {jd.reach['message']}",
                             f"an angle up to {jd.reach['best_lo_deg' if self.target_rad < self.q0_rad else 'best_hi_deg']:.1f}"
                             " deg (the best holdable, fresh, at the maximal stimulus)")
        self.joint_design, self.skeleton, self.muscle, self.joint = jd, skeleton, muscle, skeleton.q_names[0]
        self.muscles = muscles
        self.direction = 1.0 if self.target_rad > self.q0_rad else -1.0
        self.params_at_target, self.moment_arm_m = jd.isometric_at(self.design_index, self.target_rad)
        self.holding_torque_N_m = float(jd.holding_torque(np.array([self.target_rad]))[0])
        if self.holding_torque_N_m * self.moment_arm_m <= 0:
            raise InputError("target.angle_deg", f"{math.degrees(self.target_rad):.4g} deg needs a torque "
                             f"{self.holding_torque_N_m:.3g} N m the muscle does not pull toward",
                             "an angle the muscle holds by pulling")
        #: the static estimate of the force that holds the target (N): the holding torque over the moment arm
        self.holding_force_N = self.holding_torque_N_m / self.moment_arm_m
        self.isometric_design = EnduranceDesign(
            muscle.muscle, self.params_at_target, p, target_N=self.holding_force_N,
            reference_frequency_Hz=self.reference_frequency_Hz, baseline_grid=1, cap_ratio=cap_ratio, **isometric)
        self.n_max = self.isometric_design.n_max
        self.amplitude_bounds = self.isometric_design.amplitude_bounds

    # ------------------------------------------------------------------ the exact joint model
    def stimulation(self, amplitudes, frequencies_Hz) -> Stimulation:
        """The repetitions' pulses: one train per repetition, its amplitude ramped over ``ramp_s``."""
        p, dm = self.protocol, self.muscle
        ts, xs = [], []
        for j, (x, f) in enumerate(zip(amplitudes, frequencies_Hz)):
            t0 = j * p.period_s
            t = Train(t0, p.on_s, float(f), intensity_mA=1.0).pulse_times()
            ramp = np.minimum(1.0, (t - t0 + 1.0 / f) / self.ramp_s) if self.ramp_s > 0 else np.ones(t.size)
            ts.append(t)
            xs.append(float(x) * ramp)
        t, x = np.concatenate(ts), np.concatenate(xs)
        kw = {"intensity_mA": x} if self.amplitude == "intensity" else {"pulse_width_us": x}
        return Stimulation.from_pulses(t, params=dm.params, **kw)

    def _simulate(self, amplitudes, frequencies_Hz) -> np.ndarray:
        """Mean angle (rad) over each repetition's plateau window, exact joint model, fatigue on
        (the silent muscles without a spike)."""
        p, dm = self.protocol, self.muscle
        n = len(amplitudes)
        sp = self.stimulation(amplitudes, frequencies_Hz).spike_trains(dm.muscle, dm.params)
        T = (n - 1) * p.period_s + p.on_s + 0.01
        jms = [JointMuscle(m.path, m.muscle, m.params, sp if m.designed else SpikeTrains.silent(m.muscle.n_units),
                           tuple(m.rest_q_rad), m.name) for m in self.muscles]
        r = simulate_joint(self.skeleton, jms, T, [self.q0_rad], output_dt_s=OUTPUT_DT_S)
        q = r[f"q_{self.joint}_rad"]
        out = np.empty(n)
        for j in range(n):
            t0 = j * p.period_s
            w = (r.time_s >= t0 + p.settle_s - 1e-9) & (r.time_s <= t0 + p.on_s + 1e-9)
            out[j] = float(q[w].mean())
        return out

    def on_joint(self, amplitudes, frequencies_Hz) -> JointRun:
        """The schedule on the exact joint model (fatigue on), counted; a run leaving the joint's
        range is cut to its longest prefix that stays in it (bisection on the count)."""
        a = np.asarray(amplitudes, float)
        f = np.broadcast_to(np.asarray(frequencies_Hz, float), a.shape).copy()
        n, out = a.size, None
        try:
            q = self._simulate(a, f)
        except PhysicalDomainError as e:
            out = str(e)
            lo, hi, q = 0, n, np.empty(0)     # lo: stays in range, hi: leaves it
            while hi - lo > 1:
                mid = (lo + hi) // 2
                try:
                    q, lo = self._simulate(a[:mid], f[:mid]), mid
                except PhysicalDomainError:
                    hi = mid
            q = q[:lo]
        tol = math.radians(self.tolerance_deg)
        gap = self.direction * (q - self.target_rad)          # > 0: beyond the target
        return JointRun(a, f, q, held_count(gap, -tol), held_count(-np.abs(gap), -tol), out)

    def _held_constant(self, x: float, f: float, n_first: int = 8) -> JointRun:
        """A constant schedule on the joint: 8, 16, ... repetitions until one fails."""
        n = min(n_first, self.n_max)
        while True:
            run = self.on_joint(np.full(n, x), np.full(n, f))
            if run.held < n or n >= self.n_max:
                return run
            n = min(2 * n, self.n_max)

    def baselines(self) -> dict:
        """name -> (:class:`JointRun`, description): the module docstring's three baselines."""
        f = self.reference_frequency_Hz
        lo, hi = self.amplitude_bounds
        what, unit = ("intensity", "mA") if self.amplitude == "intensity" else ("pulse width", "us")
        first = self.on_joint([hi], [f])
        if first.held < 1 and first.out_of_range is None:
            raise InputError("target.angle_deg", f"{math.degrees(self.target_rad):.4g} deg is not reached by a first "
                             f"repetition at the maximal {what} {hi:g} {unit} and {f:g} Hz on the joint model "
                             f"(mean angle {math.degrees(first.mean_angle_rad[0]):.1f} deg)", "an angle nearer the start")

        def short(x: float) -> bool:
            """The first repetition at ``x`` stays in the range and falls short of the target."""
            r = self.on_joint([x], [f])
            return r.held < 1 and r.out_of_range is None

        while hi - lo > 1e-3 * self.x_max:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if short(mid) else (lo, mid)
        x0 = hi
        low = self._held_constant(x0, f)
        best = low
        for x in np.linspace(x0, self.amplitude_bounds[1], self.baseline_grid + 1)[1:]:
            r = self._held_constant(float(x), f)
            if r.held > best.held:
                best = r
        # at the maximal amplitude, and at the best constant one (on a light limb such as the elbow
        # the maximum throws the joint out of its range at every frequency)
        top = self.amplitude_bounds[1]
        best_f = self._held_constant(top, f)
        for x in dict.fromkeys((top, float(best.amplitude[0]))):
            for fr in self.baseline_frequencies_Hz + ((f,) if x != top else ()):
                r = self._held_constant(x, fr)
                if r.held > best_f.held:
                    best_f = r
        return {
            "lowest_constant": (low, f"constant {f:g} Hz at {x0:.3g} {unit}, the lowest {what} reaching the target "
                                     "in the first repetition"),
            "best_constant_amplitude": (best, f"best constant {what} at {f:g} Hz ({best.amplitude[0]:.3g} {unit})"),
            "best_constant_frequency": (best_f, f"best constant frequency at the maximal or the best constant {what} "
                                                f"({best_f.frequency_Hz[0]:g} Hz, {best_f.amplitude[0]:.3g} {unit})"),
        }

    # ------------------------------------------------------------------ the design
    def calibrated_force_N(self, lowest: JointRun) -> float:
        """The isometric plateau force (N, at the target's length, the exact model) of the first
        repetition of the lowest constant schedule reaching the target on the joint: the force whose
        plateau puts the joint's mean angle at the target less the tolerance."""
        return float(self.isometric_design.exact(lowest.amplitude[:1], lowest.frequency_Hz[:1])[0])

    def solve(self) -> JointEnduranceResult:
        times = {}
        t0 = time.perf_counter()
        base = self.baselines()
        times["baselines_joint_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        self.target_force_N = self.calibrated_force_N(base["lowest_constant"][0]) * (1.0 + self.hold_margin)
        self.isometric_design.target_N = self.target_force_N
        iso = self.isometric_design.solve()     # SolverError if no NLP solves
        times["isometric_design_s"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        x, f = iso.schedule.amplitude, iso.schedule.frequency_Hz
        designed = self.on_joint(x, f)
        n_iso = x.size
        # the isometric stage is a proxy: while the joint model reaches the target in every designed
        # repetition, one more at the maximal amplitude and the last frequency, kept if it reaches it too
        while self.extend and designed.held == x.size < self.n_max and designed.out_of_range is None:
            run = self.on_joint(np.append(x, self.amplitude_bounds[1]), np.append(f, f[-1]))
            if run.held < x.size + 1:
                break
            designed, x, f = run, run.amplitude, run.frequency_Hz
        times["validate_joint_s"] = time.perf_counter() - t2
        times["total_s"] = time.perf_counter() - t0
        n = x.size
        sched = ContractionSchedule(self.protocol.onsets_s(n), np.full(n, self.protocol.on_s), f, x, self.amplitude)
        return JointEnduranceResult(self.joint, self.target_rad, self.tolerance_deg, self.holding_torque_N_m,
                                    self.moment_arm_m, self.holding_force_N, self.target_force_N, sched, designed, base,
                                    iso, times, n - n_iso)

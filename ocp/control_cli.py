"""``neuromech control-fes CONFIG.toml -o run.csv --summary run.json [--plot FIG.png]``: closed-loop FES.

Registered with the ``neuromech`` command through the entry-point group ``neuromech.commands``
(``control-fes = "ocp.control_cli:register"`` in pyproject.toml). A simulated experiment
(:mod:`ocp.closed_loop`): the plant is the exact model with its own parameters and measurement
noise; NMPC + MHE on the nominal model track the target. Writes, each atomically: the run
(``-o``: ``time_s,target_N,force_N,measured_N,intensity_mA,fatigue_estimated,fatigue_plant,
theta_estimated,s_estimated``, with its sidecar), the summary (``--summary``, default
``<stem>_summary.json``) and with ``--plot`` a figure. Bad input: one line, exit code 2, before
any work. A window whose solve fails does not stop the run (stderr says so, the summary counts it).
Progress on stderr after the first 2 s (a line per stage, at most one per 5 s in the run;
``--quiet`` silences it).

Config (TOML; times s, forces N)::

    description = "free text"
    preset = "quadriceps"              # or preset_file = "muscle.toml": the controller's nominal model
    duration_s = 60.0
    [parameters]                       # nominal parameter overrides, preset layout
    [fatigue]
    enabled = true                     # required: the plant fatigues, the controller models it
    [plant]                            # the simulated truth, relative to the nominal model
    F_max_scale = 0.85                 # mechanics.F_max_N x this
    fatigue_rate_scale = 1.3           # every type's fatigue_per_discharge x this
    noise_std_N = 5.0                  # Gaussian measurement noise (per output sample)
    seed = 1
    parameters = { }                   # further plant overrides (preset layout), after the scales
    [target]                           # an ocp target (shape trapezoid | plateau | ramp | sine | points | csv)
    shape = "trapezoid"
    scale = "max"                      # "N", or fractions of the nominal fresh maximum (device maximum,
    level_N = 0.15                     #   stimulation.frequency_Hz, fatigue off)
    rise_s = 1.0
    hold_s = 3.0
    fall_s = 1.0
    duration_s = 10.0
    repeat = true                      # repeat the shape over the run (period: its duration_s)
    [stimulation]
    frequency_Hz = 50.0
    amplitude = "intensity"            # intensity (eq 4) | pulse_width (eq 3): what the controller sets
    [controller]
    update_period_s = 0.5
    horizon_s = 2.0
    step_s = 0.1                       # one amplitude per step (a whole number of pulses)
    window_s = 4.0                     # the estimator's window
    smoothness = 0.02
    least_stimulation = 1e-3
    max_groups = 40                    # fatigue states of the model
    max_iter = 30                      # iterations per solve
    retry_max_iter = 10                # the IPOPT retry of a failed sqp solve
    solver = "sqp"                     # sqp (sqpmethod + qpOASES) | ipopt; Gauss-Newton Hessian (ocp.mpc);
                                       #   iteration caps only, no wall-time limit: same config and seed, same run
    sigma_theta = 0.03                 # random-walk steps of the estimates per update
    sigma_s = 0.05
    [open_loop]
    enabled = true                     # the design-fes baseline (one target period, repeated)
    [output]
    output_dt_s = 1e-3

With a ``[joint]`` section (``model``, ``q0_deg``, one ``[joint.muscles.NAME]`` with ``rest_deg``, the
stimulated muscle; any other ``input = "none"``, silent on the plant, with its own ``preset``)
the target is an angle (design-fes on a joint's shapes, ``repeat``), the plant the exact model on
the skeleton, ``[plant] noise_std_deg`` the noise on the measured angle and ``[controller]
sub_steps`` the skeleton's steps per control step, ``[plant] added_load_fraction`` a load the
controller does not know (the limb's gravity moment x 1 + it) (:mod:`ocp.joint_control`); the run's columns
start ``time_s,q_target_<joint>_rad,q_<joint>_rad``.

``--set KEY=VALUE`` overrides any dotted key (``duration_s=20``, ``plant.noise_std_N=0``).
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from neuromech.cli.outputs import (check_distinct_outputs, check_output, check_stem_output, commit_outputs, new_folders_note)
from neuromech.cli.config import expect_table, parameters_from_config, path_values, read_toml
from neuromech.errors import InputError, check_int, finite_real

from .cli import apply_sets, config_sections, joint_inputs, one_stimulated_muscle, optional_outputs, read_command_config

TOP_KEYS = ("description", "preset", "preset_file", "duration_s", "parameters", "fatigue", "plant", "target",
            "stimulation", "controller", "open_loop", "output", "joint")
SECTIONS = {
    "plant": ("F_max_scale", "fatigue_rate_scale", "noise_std_N", "seed", "parameters"),
    "stimulation": ("frequency_Hz", "amplitude"),
    "controller": ("update_period_s", "horizon_s", "step_s", "window_s", "smoothness", "least_stimulation",
                   "max_groups", "max_iter", "retry_max_iter", "solver", "sigma_theta", "sigma_s"),
    "open_loop": ("enabled",),
    "output": ("output_dt_s",),
}
#: On a joint (a ``[joint]`` section): the angle is measured, the skeleton is sub-stepped.
JOINT_SECTIONS = {**SECTIONS,
                  "plant": ("F_max_scale", "fatigue_rate_scale", "noise_std_deg", "seed", "parameters",
                            "added_load_fraction"),
                  "controller": SECTIONS["controller"] + ("sub_steps",),
                  "joint": ("model", "q0_deg", "muscles")}


def register(subparsers) -> None:
    """Entry point of the ``neuromech.commands`` group: adds ``control-fes``."""
    p = subparsers.add_parser("control-fes", help="closed-loop FES on a simulated fatiguing muscle: NMPC + MHE (ocp)",
                              description="Run the closed-loop experiment of CONFIG.toml; write the run to -o.")
    p.add_argument("config", metavar="CONFIG.toml")
    p.add_argument("-o", "--output", required=True, metavar="RUN.csv")
    p.add_argument("--summary", metavar="RUN.json", help="the summary (default: <stem>_summary.json next to -o)")
    p.add_argument("--plot", metavar="FIG.png", help="a figure (default: none)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config key (TOML value)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


class _Progress:
    """Progress on stderr, as the estimation commands give it: silent for the first 2 s, then a
    line per stage and at most one per 5 s inside the run."""

    def __init__(self, enabled: bool):
        self.enabled, self.t0, self.last = enabled, time.perf_counter(), -1e9

    def say(self, text: str, every_s: float = 0.0) -> None:
        now = time.perf_counter()
        if self.enabled and now - self.t0 >= 2.0 and now - self.last >= every_s:
            print(f"neuromech: control-fes: {text} [{now - self.t0:.1f} s]", file=sys.stderr, flush=True)
            self.last = now


def _num(sec: dict, field: str, key: str, lo: float, hi: float, lo_open: bool = False):
    v = sec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not finite_real(v) or not (
            (v > lo if lo_open else v >= lo) and v <= hi):
        raise InputError(f"{field}.{key}", f"{v!r}", f"{'(' if lo_open else '['}{lo:g}, {hi:g}]")
    return float(v)


def _model_and_plant(params, plant: dict):
    """(the plant's parameters, the controller's Muscle, the plant's Muscle): the two anatomies
    must agree (only the physiology differs), else one line naming ``plant.parameters.anatomy``."""
    import neuromech as nm

    plant_params = _plant_parameters(params, plant)
    muscle, plant_muscle = nm.Muscle.from_parameters(params), nm.Muscle.from_parameters(plant_params)
    if plant_muscle.n_units != muscle.n_units:
        raise InputError("plant.parameters.anatomy", f"{plant_muscle.n_units} units against the model's {muscle.n_units}",
                         "the same anatomy (only the physiology differs)")
    return plant_params, muscle, plant_muscle


def _plant_parameters(nominal, plant: dict):
    """The plant's parameters: the nominal set with F_max and the fatigue rates scaled, then the
    plant's own overrides."""
    from neuromech.parameters import TYPES

    over = {}
    if "F_max_scale" in plant:
        over["mechanics.F_max_N"] = nominal["mechanics"]["F_max_N"] * _num(plant, "plant", "F_max_scale", 0.0, 10.0, True)
    if "fatigue_rate_scale" in plant:
        k = _num(plant, "plant", "fatigue_rate_scale", 0.0, 100.0, True)
        for T in TYPES:
            over[f"fatigue.{T}.fatigue_per_discharge"] = nominal["fatigue"][T]["fatigue_per_discharge"] * k
    p = nominal.override(over) if over else nominal
    extra = plant.get("parameters", {})
    if extra:
        from neuromech.parameters import flatten

        p = p.override(flatten(expect_table("plant.parameters", extra)))
    return p


def _repeat(target, duration_s: float):
    """The target's knots tiled with period = its last knot, up to ``duration_s``."""
    from .targets import Target

    period = target.end_s
    if period <= 0:
        raise InputError("target.duration_s", f"{period:g}", "> 0 to repeat")
    n = int(np.ceil(duration_s / period - 1e-9))
    t = np.concatenate([target.time_s[:-1] + j * period for j in range(n)] + [[n * period]])
    f = np.concatenate([target.force_N[:-1] for _ in range(n)] + [[target.force_N[-1]]])
    return Target(t, f, target.quantity, target.scale, target.name)


def _settings(sec: dict, duration_s: float, joint: bool = False):
    """The checked :class:`ocp.closed_loop.LoopSettings` of the config's sections
    (:class:`ocp.joint_control.JointLoopSettings` with ``joint``)."""
    from .closed_loop import LoopSettings
    from .joint_control import JointLoopSettings

    st, ctl, pl = sec["stimulation"], sec["controller"], sec["plant"]
    kw = {"duration_s": duration_s}
    if "frequency_Hz" in st:
        kw["frequency_Hz"] = _num(st, "stimulation", "frequency_Hz", 0.0, 200.0, True)
    if "amplitude" in st:
        kw["amplitude"] = st["amplitude"]           # its choices: LoopSettings.check
    for k in ("update_period_s", "horizon_s", "step_s", "window_s"):
        if k in ctl:
            kw[k] = _num(ctl, "controller", k, 0.0, 3600.0, True)
    for k in ("smoothness", "least_stimulation"):
        if k in ctl:
            kw[k] = _num(ctl, "controller", k, 0.0, 1e6)
    for k in ("sigma_theta", "sigma_s"):
        if k in ctl:
            kw[k] = _num(ctl, "controller", k, 0.0, 10.0, True)
    if "max_groups" in ctl:
        kw["max_groups"] = check_int("controller.max_groups", ctl["max_groups"], 1, 100000)
    if "max_iter" in ctl:
        kw["max_iter"] = check_int("controller.max_iter", ctl["max_iter"], 0, 10000)
    if "retry_max_iter" in ctl:
        kw["retry_max_iter"] = check_int("controller.retry_max_iter", ctl["retry_max_iter"], 0, 10000)
    if "solver" in ctl:
        kw["solver"] = ctl["solver"]
    if "noise_std_N" in pl:
        kw["noise_std_N"] = _num(pl, "plant", "noise_std_N", 0.0, 1e6)
    if "noise_std_deg" in pl:
        kw["noise_std_rad"] = np.radians(_num(pl, "plant", "noise_std_deg", 0.0, 90.0))
    if "sub_steps" in ctl:
        kw["sub_steps"] = check_int("controller.sub_steps", ctl["sub_steps"], 1, 1000)
    if "seed" in pl:
        kw["seed"] = check_int("plant.seed", pl["seed"], 0, 2 ** 63 - 1)
    if "output_dt_s" in sec["output"]:
        kw["output_dt_s"] = _num(sec["output"], "output", "output_dt_s", 0.0, 1.0, True)
    settings = (JointLoopSettings if joint else LoopSettings)(**kw)
    settings.check()
    return settings


def build_loop(raw: dict, base_dir: str | os.PathLike = ".", warn=None):
    """(ClosedLoop, open-loop settings, nominal params) from a parsed config: every check, no run."""
    from .closed_loop import ClosedLoop, Plant
    from .control_model import StepResponse
    from .targets import from_spec

    base = Path(base_dir).resolve()
    if "joint" in raw:
        return build_joint_loop(raw, base, warn=warn)
    raw, sec = config_sections(raw, TOP_KEYS, SECTIONS)
    duration, params = _duration_and_parameters(raw, base)
    plant_params, muscle, plant_muscle = _model_and_plant(params, sec["plant"])
    settings = _settings(sec, duration)
    from .checks import check_controller_size

    check_controller_size(settings, muscle)   # the NLPs' size, before they are built
    tspec = expect_table("target", raw.get("target", {}))
    if not tspec:
        raise InputError("target", "missing", "a [target] table (shape = ...)")
    tspec = dict(tspec)
    repeat = tspec.pop("repeat", False)
    if not isinstance(repeat, bool):
        raise InputError("target.repeat", f"{repeat!r}", "true or false")
    target = from_spec(tspec, base)
    if target.quantity != "F_c":
        raise InputError("target.quantity", repr(target.quantity), "F_c (the muscle force is what is measured)")
    period = target.end_s if repeat else None
    if repeat:
        target = _repeat(target, duration)
    response = StepResponse.tabulate(muscle, params, settings.frequency_Hz, settings.amplitude)
    if target.scale == "max":
        target = target.scaled(float(response.F_N[-1]))
    plant = Plant(plant_muscle, plant_params, settings)
    _check_reachable(plant_muscle, plant_params, settings, target, warn)
    loop = ClosedLoop(plant, muscle, params, target, settings, response=response, warn=warn)
    ol = expect_table("open_loop", sec["open_loop"]).get("enabled", True)
    if not isinstance(ol, bool):
        raise InputError("open_loop.enabled", f"{ol!r}", "true or false")
    return loop, {"enabled": ol, "period_s": period}, params


def _duration_and_parameters(raw: dict, base: Path):
    """The run's ``duration_s`` (checked) and the nominal parameters (fatigue on), of either loop."""
    from neuromech.model import fatigue as fat

    if "duration_s" not in raw:
        raise InputError("duration_s", "missing", "the run's length, s")
    v = raw["duration_s"]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not finite_real(v) or not 0 < v <= 3600:
        raise InputError("duration_s", f"{v!r}", "(0, 3600] s")
    params, _ = parameters_from_config(raw, base)
    if not fat.enabled(params):
        raise InputError("fatigue.enabled", "false or missing", "true (the closed loop controls a fatiguing muscle)")
    return float(v), params


def build_joint_loop(raw: dict, base: Path, warn=None):
    """(JointLoop, open-loop settings with the design, nominal params) from a parsed config with a
    ``[joint]`` section (one stimulated muscle, any other silent with input = "none", on a
    one-coordinate skeleton, the target an angle as design-fes on a joint:
    :func:`ocp.joint_design.joint_target_from_spec` with ``repeat``):
    every check, no run. The reach of the target is checked by a
    :class:`ocp.joint_design.JointDesign` on the nominal fresh model over one target period (the
    open-loop baseline's design); an unreachable target is said with the best reachable angle and
    the controller tracks it clipped to the reachable angles."""
    import warnings

    from neuromech.cli.joint_config import angles_rad, load_model
    from neuromech.errors import NeuromechWarning

    from .control_model import ControlModel, StepResponse
    from .joint_control import JointControlModel, JointLoop, JointPlant, repeat_target
    from .joint_design import DesignMuscle, JointDesign, JointTarget, joint_target_from_spec
    from .schedule import PulseTrain

    raw, sec = config_sections(raw, TOP_KEYS, JOINT_SECTIONS)
    duration, params = _duration_and_parameters(raw, base)
    jt = sec["joint"]
    if "model" not in jt:
        raise InputError("joint.model", "missing", "pendulum, a shipped model's name or a .bioMod path")
    sk = load_model(jt["model"], base)
    if sk.nq != 1:
        raise InputError("joint.model", f"{sk.nq} coordinates", "a one-coordinate skeleton (knee, elbow, pendulum)")
    q0 = angles_rad("joint.q0_deg", jt.get("q0_deg"), sk.nq)
    lo, hi = sk.q_range_rad[0]
    if not lo <= q0[0] <= hi:
        raise InputError("joint.q0_deg", f"{np.degrees(q0).tolist()} deg",
                         f"[{np.degrees(lo):.4g}, {np.degrees(hi):.4g}] deg (the model's range)")
    jms = one_stimulated_muscle(jt, sk, base, raw)
    for m in jms:
        if m.path not in sk.muscle_names:
            raise InputError(f"joint.muscles.{m.name}.path", f"{m.path!r} is not a muscle of {sk.source}",
                             ", ".join(sk.muscle_names))
    stim = next(m for m in jms if m.designed)
    silent = [m for m in jms if not m.designed]
    name, path, rest = stim.name, stim.path, tuple(float(x) for x in stim.rest_q_rad)
    plant_params, muscle, plant_muscle = _model_and_plant(params, sec["plant"])
    settings = _settings(sec, duration, joint=True)
    from .checks import check_controller_size

    check_controller_size(settings, muscle)
    tspec = dict(expect_table("target", raw.get("target", {})))
    if not tspec:
        raise InputError("target", "missing", "a [target] table (shape = ...)")
    repeat = tspec.pop("repeat", False)
    if not isinstance(repeat, bool):
        raise InputError("target.repeat", f"{repeat!r}", "true or false")
    one = joint_target_from_spec(tspec, base, float(q0[0]), sk.q_names[0])
    period = one.end_s if repeat else None
    if not repeat and one.end_s < duration - 1e-9:
        one = JointTarget(np.append(one.time_s, duration), np.append(one.q_rad, one.q_rad[-1]), one.joint, one.name)
    nominal_fresh = params.override({"fatigue.enabled": False})
    f = settings.frequency_Hz
    span = one.end_s if repeat else duration
    n_pulses = int(np.floor(span * f + 1e-9))
    with warnings.catch_warnings(record=True):   # the reach: said once, below
        warnings.simplefilter("always", NeuromechWarning)
        design = JointDesign(sk, [DesignMuscle(name, path, muscle, nominal_fresh, rest)] + silent, one, q0,
                             train=PulseTrain(n_pulses, f, 0.0), objective={"tracking": 1.0, "smoothness": 1e-2},
                             amplitude="intensity", pulse_width_us=settings.pulse_width_us)
    reach = design.reach
    if not reach["reachable"]:
        (warn or (lambda msg: print(f"neuromech: warning: {msg}", file=sys.stderr)))(
            f"target: {reach['message']}; the controller tracks the target clipped to "
            f"[{reach['tracked_lo_deg']:.1f}, {reach['tracked_hi_deg']:.1f}] deg")
    target = repeat_target(one, duration) if repeat else one
    tracked = repeat_target(design.tracked, duration) if repeat else design.tracked
    response = StepResponse.tabulate(muscle, params, f, "intensity")
    force = ControlModel(muscle, params, response, settings.step_s, "intensity", settings.max_groups)
    grid = np.radians(reach["grid_deg"])
    R = np.array([float(np.asarray(sk.moment_arm(q)).ravel()[sk.muscle_names.index(path)]) for q in grid])
    static = np.asarray(reach["max_torque_N_m"]) + np.asarray(reach["min_torque_N_m"])   # the stimulated muscle's signed torque
    ratio = static / (R * float(response.F_N[-1]))
    model = JointControlModel(force, sk, path, grid, ratio, settings.sub_steps)
    load = _num(sec["plant"], "plant", "added_load_fraction", -0.9, 10.0) if "added_load_fraction" in sec["plant"] else 0.0
    plant = JointPlant(sk, path, plant_muscle, plant_params, rest, q0, settings, name, added_load_fraction=load,
                       silent=silent)
    loop = JointLoop(plant, model, target, settings, float(q0[0]), tracked=tracked, reach=reach, warn=warn)
    ol = expect_table("open_loop", sec["open_loop"]).get("enabled", True)
    if not isinstance(ol, bool):
        raise InputError("open_loop.enabled", f"{ol!r}", "true or false")
    return loop, {"enabled": ol, "period_s": period, "design": design, "joint": True}, params


def closed_loop_from_config(path: str | os.PathLike, sets=(), warn=None):
    """``(ClosedLoop, open_loop)`` from a control-fes config file (``sets``: ``"KEY=VALUE"`` strings as
    ``--set``); ``open_loop``: ``{"enabled": bool, "period_s": float | None}`` for
    :func:`ocp.closed_loop.open_loop_baseline`. Every check, no run."""
    path = Path(path)
    raw = apply_sets(read_toml(path, "config"), sets, TOP_KEYS)
    loop, ol, _ = build_loop(raw, path.resolve().parent, warn=warn)
    return loop, ol


def _check_reachable(muscle, params, settings, target, warn) -> None:
    """Warn (not refuse) when the target's peak is above the plant's fresh plateau at the device maximum."""
    from .control_model import StepResponse

    top = StepResponse.plateau_at_max(muscle, params, settings.frequency_Hz, settings.amplitude)
    if target.peak_N > top:
        (warn or (lambda m: print(f"neuromech: warning: {m}", file=sys.stderr)))(
            f"target: peak {target.peak_N:.4g} N is above the {top:.4g} N the plant produces fresh at the device "
            f"maximum and {settings.frequency_Hz:g} Hz; the controller tracks what is reachable")


def _caps_text(sm: dict) -> str:
    """The summary line's part on the iteration caps (the solves' only bound: ocp.mpc.cap_report)."""
    return (f"{sm['nmpc_attempts_at_iteration_cap']} NMPC and {sm['mhe_attempts_at_iteration_cap']} MHE attempts "
            f"at their iteration cap (the caps' worst case {sm['worst_case_over_period']:.2f} x the period)")


def _say_joint(sm: dict, out, summary, plot, t0: float) -> None:
    """The joint run's summary line on stderr (and its warnings)."""
    if sm["updates_at_max_amplitude"]:
        print(f"neuromech: warning: the intensity was at the device maximum in {sm['updates_at_max_amplitude']} of "
              f"{sm['n_updates']} updates", file=sys.stderr)
    if not sm["reach"].get("reachable", True):
        print(f"neuromech: warning: {sm['reach']['message']}", file=sys.stderr)
    written = ", ".join(str(p) for p in (out, summary, plot) if p is not None)
    ol = sm.get("open_loop_rmse_deg")
    ol_txt = f", open loop {ol:.2f} deg" if ol is not None else ""
    print(f"neuromech control-fes: closed-loop angle RMSE {sm['closed_loop_rmse_deg']:.2f} deg{ol_txt}; "
          f"{sm['n_updates']} updates, solve median {1e3 * sm['solve_time_median_s']:.0f} ms, max "
          f"{1e3 * sm['solve_time_max_s']:.0f} ms (update period {1e3 * sm['update_period_s']:.0f} ms), "
          f"{sm['failed_nmpc_solves']} failed NMPC and {sm['failed_mhe_solves']} failed MHE solves, "
          f"{_caps_text(sm)}; wall {time.perf_counter() - t0:.1f} s -> {written}{new_folders_note()}", file=sys.stderr)


def run(args) -> int:
    from .closed_loop import open_loop_baseline
    from .joint_control import open_loop_joint

    out = check_output(Path(args.output), "-o")
    check_stem_output(out, "-o", ["--summary"] if args.summary is None else [])
    o = optional_outputs(args, out.with_suffix(""), summary="_summary.json")
    summary, plot = o["summary"], o["plot"]
    t0 = time.perf_counter()
    raw, base = read_command_config(args.config, args.set, TOP_KEYS)
    inputs = {"CONFIG": args.config, **(joint_inputs(raw, base) if isinstance(raw, dict) and "joint" in raw
                                        else path_values(raw, base, ("preset_file", "target.path")))}
    from neuromech.io.atomic import sidecar_path
    from neuromech.io.provenance import has_sidecar

    # `-o run.csv --summary run.json`: the summary is the CSV's sidecar too (one file, both contents)
    merged = has_sidecar(out) and summary.resolve() == sidecar_path(out).resolve()
    check_distinct_outputs({"-o": out, "--summary": None if merged else summary, "--plot": plot}, inputs)
    prog = _Progress(not args.quiet)
    loop, ol, params = build_loop(raw, base)
    prog.say("closed loop")
    res = loop.run(progress=lambda j, n: prog.say(f"closed loop: update {j} of {n} "
                                                   f"(t = {j * loop.settings.update_period_s:g} s)", 5.0))
    if ol["enabled"]:
        prog.say("open loop: design-fes on the nominal model, then the plant")
        if ol.get("joint"):
            open_loop_joint(loop, res, ol["design"], ol["period_s"])
        else:
            open_loop_baseline(loop, res, ol["period_s"])
    prov = dict(parameters=params, inputs=inputs)
    # one output set (neuromech.cli.main): a failed write (a full disk: exit 1) leaves none of them
    if plot is not None:
        res.plot(plot)
    if merged:
        res.to_csv(out, sidecar=False)
        res.summary_to_json(summary, sidecar_of=out, **prov)
    else:
        res.summary_to_json(summary)
        res.to_csv(out, **prov)
    commit_outputs()   # before the summary line
    sm = res.summary
    if ol.get("joint"):
        _say_joint(sm, out, summary, plot, t0)
        return 0
    if sm["updates_at_max_amplitude"]:
        print(f"neuromech: warning: the target was out of reach in {sm['updates_at_max_amplitude']} of "
              f"{sm['n_updates']} updates (amplitude at the device maximum)", file=sys.stderr)
    written = ", ".join(str(p) for p in (out, summary, plot) if p is not None)
    ol_txt = f", open loop {100 * sm['open_loop_nrmse']:.2f} %" if sm.get("open_loop_nrmse") is not None else ""
    print(f"neuromech control-fes: closed-loop NRMSE {100 * sm['closed_loop_nrmse']:.2f} %{ol_txt}; "
          f"{sm['n_updates']} updates, solve median {1e3 * sm['solve_time_median_s']:.0f} ms, max "
          f"{1e3 * sm['solve_time_max_s']:.0f} ms (update period {1e3 * sm['update_period_s']:.0f} ms), "
          f"{sm['failed_nmpc_solves']} failed NMPC and {sm['failed_mhe_solves']} failed MHE solves, "
          f"{_caps_text(sm)}; wall {time.perf_counter() - t0:.1f} s -> {written}{new_folders_note()}", file=sys.stderr)
    return 0

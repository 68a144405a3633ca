"""``neuromech design-endurance CONFIG.toml -o schedule.csv``: the most contractions holding a target.

Registered with the ``neuromech`` command through the entry-point group ``neuromech.commands``
(``design-endurance = "ocp.endurance_cli:register"`` in pyproject.toml). Writes, each atomically:
the schedule (``-o``: ``contraction,onset_s,duration_s,frequency_Hz,intensity_mA``, or
``pulse_width_us``), the exact model's plateau means (``--forces``, default
``<stem>_forces.csv``: ``contraction,onset_s,target_N,predicted_N,exact_N,held``), the summary
(``--summary``, default ``<stem>_summary.json``: held counts designed vs baseline, solver
statuses, times, model error) and, with ``--plot FIG.png``, a figure. Bad input: one line, exit
code 2, before any work; a failed solve (IPOPT's status): one line, exit code 1, nothing written.

Config (TOML; every section optional but ``preset``; method and definitions in
:mod:`ocp.endurance`)::

    description = "free text"
    preset = "quadriceps"              # or preset_file = "muscle.toml"
    [parameters]                       # neuromech parameter overrides, preset layout
    [fatigue]                          # must switch fatigue on
    enabled = true
    [protocol]
    on_s = 5.0                         # stimulation per contraction (s)
    off_s = 5.0                        # rest after it (s)
    settle_s = 1.0                     # the plateau window starts settle_s after the onset
    [target]
    fraction = 0.30                    # of the fresh maximal force (device maximum, reference frequency, fatigue off)
    reference_frequency_Hz = 50.0      # also the baseline's frequency
    [decision]
    amplitude = "intensity"            # intensity (eq 4) | pulse_width (eq 3); and the frequency, per contraction
    n_max = 40                         # largest number of contractions designed for
    [bounds]
    intensity_mA = [0.0, 3.15]         # or pulse_width_us = [0.0, 500.0]
    frequency_Hz = [10.0, 100.0]
    [solver]
    margin = 0.01                      # the model must hold (1 + margin) x the target
    max_iter = 500                     # IPOPT iterations per NLP
    max_groups = 200                   # fatigue states: groups of adjacent units of one type
    n_sub = 4                          # fatigue steps over the plateau window
    frequency_step_Hz = 5.0            # spacing of the tabulated frequencies
    correction_rounds = 3              # re-solves with the exact/model ratios of the validated schedule
    [baseline]
    grid = 6                           # constant amplitudes tried for the best-constant baseline
    frequencies_Hz = [70.0]            # also: the maximal amplitude at these constant frequencies

``--set KEY=VALUE`` overrides any dotted key (``decision.n_max=20``, ``protocol.off_s=10``).

A config with a ``[joint]`` section designs repeated movements to a target angle instead
(:func:`build_joint_endurance`, :mod:`ocp.joint_endurance`): ``-o`` the schedule (as above), the
exact joint model's mean angle per repetition (``--angles``, default ``<stem>_angles.csv``:
``repetition,onset_s,target_<joint>_deg,mean_<joint>_deg,reached``) and the summary (held counts
of the designed and baseline schedules on the exact joint model, every solve's IPOPT status)::

    preset = "quadriceps_human"
    [fatigue]
    enabled = true
    [joint]                            # as a joint simulation's: one muscle's stimulus designed
    model = "knee"
    q0_deg = [78.2]
    [joint.muscles.quadriceps]         # designed: path, rest_deg (the config's preset and fatigue)
    rest_deg = [60.0]
    # [joint.muscles.triceps]          # others silent: input = "none"; preset/preset_file/parameters: its own
    [protocol]
    on_s = 5.0
    off_s = 5.0
    settle_s = 1.0
    ramp_s = 1.0                       # each repetition's amplitude ramped from 0 (<= settle_s)
    [target]
    angle_deg = 40.0                   # the joint's coordinate (knee flexion)
    tolerance_deg = 2.0                # reached: the plateau's mean angle at most this short of the target
    hold_margin = 0.05                 # the isometric stage holds (1 + margin) x the holding force
    reference_frequency_Hz = 30.0      # the baselines' frequency and the reach check's
    [decision]                         # as above, and:
    extend = true                      # append repetitions at the maximum while the joint reaches the target
    [bounds], [solver]                 # as above
    [baseline]
    grid = 6
    frequencies_Hz = [20.0, 40.0, 50.0]
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import replace
from pathlib import Path

from neuromech.cli.outputs import (check_distinct_outputs, check_output, check_stem_output, commit_outputs, new_folders_note)
from neuromech.cli.config import parameters_from_config, path_values
from neuromech.errors import InputError

from .cli import config_sections, joint_inputs, one_stimulated_muscle, optional_outputs, read_command_config

TOP_KEYS = ("description", "preset", "preset_file", "parameters", "fatigue", "protocol", "target", "decision",
            "bounds", "solver", "baseline")
SECTIONS = {"protocol": ("on_s", "off_s", "settle_s"), "target": ("fraction", "reference_frequency_Hz"),
            "decision": ("amplitude", "n_max"), "bounds": ("intensity_mA", "pulse_width_us", "frequency_Hz"),
            "solver": ("margin", "max_iter", "max_groups", "n_sub", "frequency_step_Hz", "correction_rounds"), "baseline": ("grid", "frequencies_Hz")}


JOINT_TOP_KEYS = TOP_KEYS + ("joint",)
JOINT_SECTIONS = {**SECTIONS, "protocol": ("on_s", "off_s", "settle_s", "ramp_s"),
                  "decision": ("amplitude", "n_max", "extend"),
                  "target": ("angle_deg", "tolerance_deg", "hold_margin", "reference_frequency_Hz"),
                  "joint": ("model", "q0_deg", "muscles")}


def register(subparsers) -> None:
    """Entry point of the ``neuromech.commands`` group: adds ``design-endurance``."""
    p = subparsers.add_parser("design-endurance", help="design an FES schedule for the most contractions holding a "
                              "target on a fatiguing muscle (ocp)",
                              description="Design the per-contraction intensity and frequency of CONFIG.toml; "
                              "write the schedule to -o.")
    p.add_argument("config", metavar="CONFIG.toml")
    p.add_argument("-o", "--output", required=True, metavar="SCHEDULE.csv")
    p.add_argument("--forces", metavar="FORCES.csv", help="plateau means (default: <stem>_forces.csv next to -o)")
    p.add_argument("--summary", metavar="SUMMARY.json", help="the summary (default: <stem>_summary.json next to -o)")
    p.add_argument("--plot", metavar="FIG.png", help="a figure (default: none)")
    p.add_argument("--angles", metavar="ANGLES.csv",
                   help="a [joint] config: mean angle per repetition (default: <stem>_angles.csv next to -o)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config key (TOML value)")
    p.set_defaults(func=run)


def _num(sec: dict, section: str, key: str):
    v = sec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{section}.{key}", f"expected a number, got {v!r}", "a number")
    return v


def build_endurance(raw: dict, base_dir: str | os.PathLike = "."):
    """A checked :class:`ocp.EnduranceDesign` from a parsed config (no work done)."""
    import neuromech as nm

    from .contraction import Protocol
    from .endurance import EnduranceDesign

    base = Path(base_dir).resolve()
    raw, sec = config_sections(raw, TOP_KEYS, SECTIONS)
    params, _ = parameters_from_config(raw, base)
    muscle = nm.Muscle.from_parameters(params)
    protocol = Protocol(**{k: _num(sec["protocol"], "protocol", k) for k in sec["protocol"]})
    kw = {}
    if "fraction" in sec["target"]:
        kw["target_fraction"] = _num(sec["target"], "target", "fraction")
    if "reference_frequency_Hz" in sec["target"]:
        kw["reference_frequency_Hz"] = _num(sec["target"], "target", "reference_frequency_Hz")
    d = sec["decision"]
    amplitude = d.get("amplitude", "intensity")
    if not isinstance(amplitude, str):
        raise InputError("decision.amplitude", f"expected a name, got {amplitude!r}", "intensity | pulse_width")
    kw.update(_isometric_kw(sec, amplitude))
    if "grid" in sec["baseline"]:
        kw["baseline_grid"] = sec["baseline"]["grid"]
    if "frequencies_Hz" in sec["baseline"]:
        kw["baseline_frequencies_Hz"] = sec["baseline"]["frequencies_Hz"]
    return EnduranceDesign(muscle, params, protocol, amplitude=amplitude, **kw)


def _isometric_kw(sec: dict, amplitude: str) -> dict:
    """The isometric design's keyword arguments from [decision], [bounds] and [solver]."""
    kw = {}
    d = sec["decision"]
    if "n_max" in d:
        kw["n_max"] = d["n_max"]
    b = sec["bounds"]
    other = "pulse_width_us" if amplitude == "intensity" else "intensity_mA"
    if other in b:
        raise InputError(f"bounds.{other}", f"given with decision.amplitude = {amplitude!r}",
                         "the bound of the designed amplitude")
    amp_key = "intensity_mA" if amplitude == "intensity" else "pulse_width_us"
    if amp_key in b:
        kw["amplitude_bounds"] = b[amp_key]
    if "frequency_Hz" in b:
        kw["frequency_bounds_Hz"] = b["frequency_Hz"]
    s = sec["solver"]
    for k in ("margin", "frequency_step_Hz"):
        if k in s:
            kw[k] = _num(s, "solver", k)
    for k in ("max_iter", "max_groups", "n_sub", "correction_rounds"):
        if k in s:
            kw[k] = s[k]
    return kw


def build_joint_endurance(raw: dict, base_dir: str | os.PathLike = "."):
    """A checked :class:`ocp.joint_endurance.JointEnduranceDesign` from a parsed config with a
    ``[joint]`` section (one muscle's stimulus designed, any other silent with input = "none"; the
    reach check runs here)."""
    import math

    import neuromech as nm
    from neuromech.cli.joint_config import angles_rad, load_model

    from .contraction import Protocol
    from .joint_endurance import JointEnduranceDesign

    base = Path(base_dir).resolve()
    raw, sec = config_sections(raw, JOINT_TOP_KEYS, JOINT_SECTIONS)
    jt = sec["joint"]
    if "model" not in jt:
        raise InputError("joint.model", "missing", "pendulum, a shipped model's name or a .bioMod path")
    params, _ = parameters_from_config(raw, base)
    sk = load_model(jt["model"], base)
    q0 = angles_rad("joint.q0_deg", jt.get("q0_deg"), sk.nq)
    muscles = one_stimulated_muscle(jt, sk, base, raw)
    # the designed muscle: the config's parameters with its [fatigue]
    muscles = [replace(m, muscle=nm.Muscle.from_parameters(params), params=params) if m.designed else m for m in muscles]
    pr = sec["protocol"]
    protocol = Protocol(**{k: _num(pr, "protocol", k) for k in pr if k != "ramp_s"})
    t = sec["target"]
    if "angle_deg" not in t:
        raise InputError("target.angle_deg", "missing", "the target angle in deg (the joint's coordinate)")
    kw = {k: _num(t, "target", k) for k in ("tolerance_deg", "hold_margin", "reference_frequency_Hz") if k in t}
    if "ramp_s" in pr:
        kw["ramp_s"] = _num(pr, "protocol", "ramp_s")
    amplitude = sec["decision"].get("amplitude", "intensity")
    if not isinstance(amplitude, str):
        raise InputError("decision.amplitude", f"expected a name, got {amplitude!r}", "intensity | pulse_width")
    if "extend" in sec["decision"]:
        kw["extend"] = sec["decision"]["extend"]
    bl = sec["baseline"]
    if "grid" in bl:
        kw["baseline_grid"] = bl["grid"]
    if "frequencies_Hz" in bl:
        kw["baseline_frequencies_Hz"] = bl["frequencies_Hz"]
    return JointEnduranceDesign(sk, muscles, math.radians(_num(t, "target", "angle_deg")), float(q0[0]), protocol,
                                amplitude=amplitude, **kw, **_isometric_kw(sec, amplitude))


def _run_joint(args, out: Path, raw: dict, base: Path, t0: float) -> int:
    """``design-endurance`` on a config with a ``[joint]`` section: schedule, angles, summary."""
    if args.forces is not None or args.plot is not None:
        raise InputError("--forces" if args.forces is not None else "--plot", "not with a [joint] config",
                         "--angles ANGLES.csv, --summary SUMMARY.json")
    check_stem_output(out, "-o", [f"--{k}" for k in ("angles", "summary") if getattr(args, k, None) is None])
    stem = out.with_suffix("")
    angles = check_output(Path(args.angles) if args.angles else Path(f"{stem}_angles.csv"), "--angles")
    summary = check_output(Path(args.summary) if args.summary else Path(f"{stem}_summary.json"), "--summary")
    inputs = {"CONFIG": args.config, **joint_inputs(raw, base)}
    check_distinct_outputs({"-o": out, "--angles": angles, "--summary": summary}, inputs)
    design = build_joint_endurance(raw, base)
    res = design.solve()  # SolverError -> exit 1, nothing written
    prov = dict(parameters=design.muscle.params, inputs=inputs)
    res.angles_to_csv(angles, **prov)
    res.summary_to_json(summary)
    res.to_csv(out, **prov)
    commit_outputs()   # before the summary line
    print(f"neuromech design-endurance: {res.summary_line()}; wall {time.perf_counter() - t0:.1f} s -> {out}, "
          f"{angles}, {summary}{new_folders_note()}", file=sys.stderr)
    return 0


def run(args) -> int:
    out = check_output(Path(args.output), "-o")
    raw0, base0 = read_command_config(args.config, args.set, JOINT_TOP_KEYS)
    if isinstance(raw0, dict) and "joint" in raw0:
        return _run_joint(args, out, raw0, base0, time.perf_counter())
    if getattr(args, "angles", None) is not None:
        raise InputError("--angles", "only for a config with a [joint] section", "--forces FORCES.csv")
    check_stem_output(out, "-o", [f"--{k}" for k in ("forces", "summary") if getattr(args, k, None) is None])
    o = optional_outputs(args, out.with_suffix(""), forces="_forces.csv", summary="_summary.json")
    forces, summary, plot = o["forces"], o["summary"], o["plot"]
    t0 = time.perf_counter()
    raw, base = read_command_config(args.config, args.set, TOP_KEYS)
    check_distinct_outputs({"-o": out, "--forces": forces, "--summary": summary, "--plot": plot},
                           {"CONFIG": args.config, **path_values(raw, base, ("preset_file",))})
    design = build_endurance(raw, base)
    res = design.solve()  # SolverError -> exit 1, nothing written
    prov = dict(parameters=design.params, inputs={"CONFIG": args.config, **path_values(raw, base, ("preset_file",))})
    # one output set (neuromech.cli.main): a failed write (a full disk: exit 1) leaves none of them
    if plot is not None:
        res.plot(plot)
    res.forces_to_csv(forces, **prov)
    res.summary_to_json(summary)
    res.to_csv(out, **prov)
    commit_outputs()   # before the summary line
    written = ", ".join(str(p) for p in (out, forces, summary, plot) if p is not None)
    print(f"neuromech design-endurance: {res.summary_line()}; wall {time.perf_counter() - t0:.1f} s -> {written}"
          f"{new_folders_note()}", file=sys.stderr)
    return 0

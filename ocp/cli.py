"""``neuromech design-fes CONFIG.toml -o schedule.csv``: design a stimulation schedule.

Registered with the ``neuromech`` command through the entry-point group ``neuromech.commands``
(``design-fes = "ocp.cli:register"`` in pyproject.toml). Writes the schedule (``-o``, columns
``time_s,intensity_mA,pulse_width_us``), the forces (``--forces``, default ``<stem>_forces.csv``
next to it: ``time_s,target_N,predicted_N,exact_N``) and a figure (``--plot``, default
``<stem>.png``), each atomically. Bad input: one line, exit code 2, before any solve; a failed
solve (IPOPT's status): one line, exit code 1, nothing written.

Config (TOML; every section but ``[target]`` and ``[pulses]`` optional; times s, forces N,
intensities mA, pulse widths us, frequencies Hz)::

    description = "free text"
    preset = "quadriceps"              # a neuromech preset, or preset_file = "muscle.toml"
    horizon_s = 1.6                    # end of the simulated time (default: the target's end)
    warm_start = "previous.csv"        # optional: a schedule CSV to start from

    [parameters]                       # neuromech parameter overrides, preset layout
    anatomy = { n_units = 100 }

    [target]                           # shape: plateau | ramp | trapezoid | sine | points | csv
    shape = "points"
    quantity = "F_c"                   # F_c (muscle force) or F_e (tendon force)
    scale = "max"                      # "N", or "max": fractions of the force maximal stimulation produces
    time_s = [0.0, 0.5, 0.9, 1.1, 1.6]
    force_N = [0.0, 0.6, 0.6, 0.3, 0.3]
    # plateau: level_N, duration_s, onset_s, rise_s;  ramp: level_N, duration_s, onset_s
    # trapezoid: level_N, rise_s, hold_s, fall_s, duration_s, onset_s
    # sine: mean_N, amplitude_N, frequency_Hz, duration_s, onset_s;  csv: path (time_s,force_N)

    [pulses]                           # n_pulses + frequency_Hz (+ onset_s), or time_s = [...]
    n_pulses = 30
    frequency_Hz = 20.0
    onset_s = 0.0
    intensity_mA = 3.15                # the stimulus that is not designed (defaults: the maxima)
    pulse_width_us = 500.0

    [decision]
    variables = ["intensity"]          # intensity | pulse_width, and optionally timing | frequency

    [objective]                        # weights of the dimensionless terms (ocp.design)
    tracking = 1.0                     # or { weight = 1.0, mode = "interval_mean" } (mean force per interval)
    charge = 0.0
    fibre_time = 0.0
    smoothness = 0.0
    # plateau = { weight = 1.0, t0_s = 0.5, t1_s = 1.5, force_N = 300.0 }
    # instants = { weight = 1.0, time_s = [0.5, 1.0], force_N = [200.0, 100.0] }

    [bounds]
    intensity_mA = [0.0, 3.15]
    pulse_width_us = [0.0, 500.0]
    interval_s = [0.01, 0.2]           # timing free
    frequency_Hz = [5.0, 100.0]        # frequency free
    force_max_N = 800.0                # upper bound on the force at every sample

    [solver]                           # ocp.SolverOptions
    hessian = "gauss-newton"           # gauss-newton | exact | limited-memory
    max_iter = 100
    tol = 1e-6
    dt_s = 1e-3                        # surrogate step (default from the tendon's frequency)
    print_level = 0

A config with a ``[joint]`` section designs for a joint angle instead (:func:`build_joint_design`,
:mod:`ocp.joint_design`): ``-o`` the schedule (one designed muscle: the columns above; several:
``time_s,<muscle>_intensity_mA,<muscle>_pulse_width_us,...``), ``--trajectory`` (default
``<stem>_trajectory.csv``) ``time_s,q_target_<joint>_rad,q_<joint>_rad`` (the exact model on the
skeleton), ``--plot``; no ``--forces``, no warm start, fixed pulse times::

    preset = "quadriceps_human"
    [joint]                            # as a joint simulation's (neuromech.cli.joint_config)
    model = "knee"
    q0_deg = [78.2]
    [joint.muscles.quadriceps]         # designed; input = "none": silent; preset/preset_file/parameters: its own
    rest_deg = [60.0]
    [target]                           # shape: ramp_hold_return | points (time_s, angle_deg) | csv (path)
    shape = "ramp_hold_return"         # from q0 to angle_deg and back (deg: the joint's coordinate)
    angle_deg = 60.0
    onset_s = 0.25
    ramp_s = 1.0
    hold_s = 1.5
    return_s = 1.0                     # default ramp_s
    duration_s = 4.0                   # default the return's end
    [pulses]                           # n_pulses, frequency_Hz, onset_s, the fixed stimulus
    [decision]                         # variables = ["intensity"] or ["pulse_width"]
    [objective]                        # tracking, charge, smoothness
    [bounds]                           # intensity_mA or pulse_width_us

``--set KEY=VALUE`` overrides any dotted key of the config (``pulses.n_pulses=10``,
``parameters.anatomy.n_units=100``, ``solver.hessian="exact"``); values are TOML.
"""
from __future__ import annotations

import copy
import os
import sys
import time
from pathlib import Path

from neuromech.cli.outputs import (check_distinct_outputs, check_output, check_plot_format, check_stem_output, commit_outputs, new_folders_note)
from neuromech.cli.config import check_keys, expect_table, parameters_from_config, path_values, read_toml
from neuromech.errors import InputError

TOP_KEYS = ("description", "preset", "preset_file", "horizon_s", "warm_start", "parameters", "target", "pulses",
            "decision", "objective", "bounds", "solver", "joint")
#: A config with a ``[joint]`` section (:func:`build_joint_design`): no warm start, no free timing.
JOINT_TOP_KEYS = ("description", "preset", "preset_file", "horizon_s", "parameters", "target", "pulses",
                  "decision", "objective", "bounds", "solver", "joint")
JOINT_MUSCLE_KEYS = ("path", "rest_deg", "preset", "preset_file", "parameters", "input")
PULSE_KEYS = ("n_pulses", "frequency_Hz", "onset_s", "time_s", "intensity_mA", "pulse_width_us")
BOUND_KEYS = ("intensity_mA", "pulse_width_us", "interval_s", "frequency_Hz", "force_max_N")
SOLVER_KEYS = ("hessian", "max_iter", "tol", "acceptable_tol", "acceptable_iter", "acceptable_obj_change_tol", "print_level", "dt_s", "sharpness",
               "membership_width", "transfer_width", "timing_proximal", "timing_rounds", "timing_settle",
               "transcription", "timing_sharpness", "activation_width", "timing_ramp")


def register(subparsers) -> None:
    """Entry point of the ``neuromech.commands`` group: adds ``design-fes``."""
    p = subparsers.add_parser("design-fes", help="design an FES schedule by optimal control (ocp)",
                              description="Design the stimulation schedule of CONFIG.toml; write it to -o.")
    p.add_argument("config", metavar="CONFIG.toml")
    p.add_argument("-o", "--output", required=True, metavar="SCHEDULE.csv")
    p.add_argument("--forces", metavar="FORCES.csv", help="the forces (default: <stem>_forces.csv next to -o)")
    p.add_argument("--plot", metavar="FIG.png", help="the figure (default: <stem>.png next to -o)")
    p.add_argument("--trajectory", metavar="TRAJ.csv",
                   help="a [joint] config: the target and exact angles (default: <stem>_trajectory.csv next to -o)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config key (TOML value)")
    p.set_defaults(func=run)


def apply_sets(raw: dict, sets, top_keys=TOP_KEYS) -> dict:
    from neuromech.parameters import parse_assignment

    raw = copy.deepcopy(raw)
    for text in sets or ():
        key, value = parse_assignment(text)
        parts = key.split(".")
        if not key or parts[0] not in top_keys:
            raise InputError(f"--set {key}", "unknown key", ", ".join(top_keys) + " (dotted)")
        d = raw
        for p in parts[:-1]:
            d = d.setdefault(p, {})
            if not isinstance(d, dict):
                raise InputError(f"--set {key}", f"{p} is not a table")
        d[parts[-1]] = value
    return raw


def optional_outputs(args, stem: Path, **defaults) -> dict:
    """The checked output paths of a command's options (``--summary``, ``--plot``...): the option's
    value, else ``<stem><suffix>`` for the names in ``defaults`` (``summary="_summary.json"``),
    else None. A figure path's format is checked too."""
    out = {}
    for name in ("forces", "summary", "plot"):
        v = getattr(args, name, None)
        if v is None and name in defaults:
            v = f"{stem}{defaults[name]}"
        out[name] = check_output(Path(v), f"--{name}") if v is not None else None
    if out["plot"] is not None:
        check_plot_format(out["plot"])
    return out


def read_command_config(path, sets, top_keys=TOP_KEYS) -> tuple[dict, Path]:
    """(the config of ``path`` with the ``--set`` assignments applied, its folder)."""
    cfg = Path(path)
    return apply_sets(read_toml(cfg, "config"), sets or (), top_keys), cfg.resolve().parent


def config_sections(raw, top_keys, sections: dict) -> tuple[dict, dict]:
    """Check a command's config table: only ``top_keys`` at the top, a string ``description``, and
    each of ``sections`` (``{name: allowed keys}``) a table of allowed keys. Returns (raw,
    ``{name: table}``, absent sections empty)."""
    raw = expect_table("config", raw)
    check_keys("", raw, top_keys)
    if not isinstance(raw.get("description", ""), str):
        raise InputError("description", f"expected a string, got {raw['description']!r}", "a string")
    sec = {}
    for name, keys in sections.items():
        sec[name] = expect_table(name, raw.get(name, {}))
        check_keys(name, sec[name], keys)
    return raw, sec


def design_inputs(raw: dict, base_dir: str | os.PathLike) -> dict:
    """The files a design config reads, resolved against ``base_dir`` (the outputs must not
    overwrite them); nothing else is checked here."""
    return path_values(raw, base_dir, ("preset_file", "warm_start", "target.path"))


def build_design(raw: dict, base_dir: str | os.PathLike = "."):
    """A :class:`ocp.StimulationDesign` from a parsed config (every check, no solve)."""
    import neuromech as nm

    from .design import StimulationDesign
    from .targets import from_spec

    base = Path(base_dir).resolve()
    raw = expect_table("config", raw)
    check_keys("", raw, tuple(k for k in TOP_KEYS if k != "joint"))   # a [joint] config: build_joint_design
    if not isinstance(raw.get("description", ""), str):
        raise InputError("description", f"expected a string, got {raw['description']!r}", "a string")
    for sec in ("target", "pulses"):
        if sec not in raw:
            raise InputError(sec, "missing section", f"a [{sec}] table")
    params, _ = parameters_from_config(raw, base)
    muscle = nm.Muscle.from_parameters(params)
    target = from_spec(expect_table("target", raw["target"]), base)
    train, time_s, fixed = _config_pulses(raw["pulses"])
    variables = _config_decision(raw)
    objective = expect_table("objective", raw.get("objective", {"tracking": 1.0}))
    bounds = expect_table("bounds", raw.get("bounds", {}))
    check_keys("bounds", bounds, BOUND_KEYS)
    solver = _config_solver(raw)
    ws = _config_warm_start(raw, base)
    horizon = raw.get("horizon_s")
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, (int, float))):
        raise InputError("horizon_s", f"expected a number, got {horizon!r}", "> 0 s")
    return StimulationDesign(
        muscle, params, target, train=train, time_s=time_s, decision=variables, objective=objective,
        intensity_mA=fixed.get("intensity_mA"), pulse_width_us=fixed.get("pulse_width_us"),
        horizon_s=horizon, warm_start=ws, solver=solver, **_config_bounds(bounds))


def _config_pulses(pulses) -> tuple:
    """(train, time_s, fixed) of the ``[pulses]`` table: a :class:`ocp.schedule.PulseTrain` (n_pulses,
    frequency_Hz default 20 Hz, onset_s default 0 s) or the explicit times (s), the other None; and
    the fixed stimulus it sets ({"intensity_mA": mA, "pulse_width_us": us}, either optional)."""
    from .schedule import PulseTrain

    pul = expect_table("pulses", pulses)
    check_keys("pulses", pul, PULSE_KEYS)
    fixed = {k: pul.pop(k) for k in ("intensity_mA", "pulse_width_us") if k in pul}
    if "time_s" in pul:
        if any(k in pul for k in ("n_pulses", "frequency_Hz", "onset_s")):
            raise InputError("pulses", "time_s together with n_pulses/frequency_Hz/onset_s", "one of the two forms")
        ts = pul["time_s"]
        if not isinstance(ts, list) or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in ts):
            raise InputError("pulses.time_s", f"expected a list of numbers, got {ts!r}", "[t0, t1, ...]")
        return None, ts, fixed
    if "n_pulses" not in pul:
        raise InputError("pulses.n_pulses", "missing", "an integer >= 1 (or time_s = [...])")
    n = pul["n_pulses"]
    if isinstance(n, bool) or not isinstance(n, int):
        raise InputError("pulses.n_pulses", f"expected an integer, got {n!r}", "an integer >= 1")
    for k in ("frequency_Hz", "onset_s"):
        v = pul.get(k, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"pulses.{k}", f"expected a number, got {v!r}", "Hz" if k == "frequency_Hz" else "s")
    return PulseTrain(n, float(pul.get("frequency_Hz", 20.0)), float(pul.get("onset_s", 0.0))), None, fixed


def _config_decision(raw: dict) -> list:
    """The names of ``[decision] variables`` (default ["intensity"]; one name alone as a list)."""
    dec = expect_table("decision", raw.get("decision", {"variables": ["intensity"]}))
    check_keys("decision", dec, ("variables",))
    variables = dec.get("variables", ["intensity"])
    if isinstance(variables, str):
        variables = [variables]
    if not isinstance(variables, list) or not all(isinstance(v, str) for v in variables):
        raise InputError("decision.variables", f"expected a list of names, got {variables!r}")
    return variables


def _config_solver(raw: dict):
    """The :class:`ocp.options.SolverOptions` of the ``[solver]`` table (its keys checked)."""
    from .options import SolverOptions

    sol = expect_table("solver", raw.get("solver", {}))
    check_keys("solver", sol, SOLVER_KEYS)
    try:
        return SolverOptions(**sol)
    except TypeError as e:  # pragma: no cover - keys checked above
        raise InputError("solver", str(e)) from None


def _config_warm_start(raw: dict, base: Path) -> Path | None:
    """The ``warm_start`` schedule's path (``~`` expanded, relative to ``base``), or None."""
    ws = raw.get("warm_start")
    if ws is not None:
        if not isinstance(ws, str):
            raise InputError("warm_start", f"expected a path, got {ws!r}")
        ws = Path(os.path.expanduser(ws))
        ws = ws if ws.is_absolute() else base / ws
    return ws


def _config_bounds(bounds: dict) -> dict:
    """The design's bound keywords of the ``[bounds]`` table: (min, max) pairs (mA, us, s, Hz) or
    None, ``force_max_N`` (N) as given; ``interval_bounds_s`` only when given (the design's default
    otherwise)."""
    def b(k):
        v = bounds.get(k)
        if v is None:
            return None
        if not isinstance(v, list) or len(v) != 2:
            raise InputError(f"bounds.{k}", f"expected [min, max], got {v!r}", "[min, max]")
        return tuple(v)

    kw = {}
    if "interval_s" in bounds:   # checked first, as before
        kw["interval_bounds_s"] = b("interval_s")
    kw.update(intensity_bounds_mA=b("intensity_mA"), pulse_width_bounds_us=b("pulse_width_us"),
              frequency_bounds_Hz=b("frequency_Hz"), force_max_N=bounds.get("force_max_N"))
    return kw


def load_design(path: str | os.PathLike, sets=()):
    """Read CONFIG.toml (with ``--set`` overrides) and return the checked design (a
    :class:`ocp.joint_design.JointDesign` for a config with a ``[joint]`` section)."""
    p = Path(path)
    raw = apply_sets(read_toml(p, "config"), sets)
    if isinstance(raw, dict) and "joint" in raw:
        return build_joint_design(raw, p.resolve().parent)
    return build_design(raw, p.resolve().parent)


def build_joint_design(raw: dict, base_dir: str | os.PathLike = "."):
    """A :class:`ocp.joint_design.JointDesign` from a parsed config with a ``[joint]`` section
    (every check, no solve): the skeleton and the posture as in a joint simulation
    (:mod:`neuromech.cli.joint_config`: ``model``, ``q0_deg``, one ``[joint.muscles.NAME]`` per
    muscle with ``rest_deg``, optionally ``path``, its own ``preset`` / ``preset_file`` and
    ``parameters``, and ``input = "none"`` for a silent muscle: every other muscle's stimulus is
    designed), an angle target (``[target]``: :func:`ocp.joint_design.joint_target_from_spec`),
    ``[pulses]`` (n_pulses, frequency_Hz, onset_s, the fixed stimulus), ``[decision] variables =
    ["intensity"]`` or ``["pulse_width"]``, ``[objective]`` (tracking, charge, smoothness),
    ``[bounds]`` (intensity_mA or pulse_width_us), ``[solver]``."""
    from neuromech.cli.joint_config import angles_rad, load_model

    from .joint_design import JointDesign, joint_target_from_spec

    base = Path(base_dir).resolve()
    raw, sec = config_sections(raw, JOINT_TOP_KEYS, {"joint": ("model", "q0_deg", "muscles"),
                                                      "bounds": ("intensity_mA", "pulse_width_us")})
    for name in ("target", "pulses"):
        if name not in raw:
            raise InputError(name, "missing section", f"a [{name}] table")
    jt = sec["joint"]
    if "model" not in jt:
        raise InputError("joint.model", "missing", "pendulum, a shipped model's name or a .bioMod path")
    sk = load_model(jt["model"], base)
    q0 = angles_rad("joint.q0_deg", jt.get("q0_deg"), sk.nq)
    mus = expect_table("joint.muscles", jt.get("muscles", {}))
    if not mus:
        raise InputError("joint.muscles", "none", "one table per muscle: [joint.muscles.NAME]")
    own = {k: raw[k] for k in ("preset", "preset_file", "parameters") if k in raw}
    muscles = joint_muscles(mus, sk, base, own)
    target = joint_target_from_spec(expect_table("target", raw["target"]), base, float(q0[0]), sk.q_names[0])
    train, time_s, fixed = _config_pulses(raw["pulses"])
    if time_s is not None:
        raise InputError("pulses.time_s", "on a joint", "n_pulses, frequency_Hz, onset_s (an evenly spaced train)")
    variables = _config_decision(raw)
    if len(variables) != 1 or variables[0] not in ("intensity", "pulse_width"):
        raise InputError("decision.variables", f"{variables!r} on a joint", '["intensity"] or ["pulse_width"]')
    objective = expect_table("objective", raw.get("objective", {"tracking": 1.0}))
    horizon = raw.get("horizon_s")
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, (int, float))):
        raise InputError("horizon_s", f"expected a number, got {horizon!r}", "> 0 s")
    b = _config_bounds(sec["bounds"])
    return JointDesign(sk, muscles, target, q0, train=train, objective=objective, amplitude=variables[0],
                       intensity_bounds_mA=b["intensity_bounds_mA"], pulse_width_bounds_us=b["pulse_width_bounds_us"],
                       intensity_mA=fixed.get("intensity_mA"), pulse_width_us=fixed.get("pulse_width_us"),
                       horizon_s=horizon, solver=_config_solver(raw))



def joint_muscles(mus: dict, skeleton, base_dir: str | os.PathLike, own: dict,
                  designed_keys: tuple = JOINT_MUSCLE_KEYS) -> list:
    """The :class:`ocp.joint_design.DesignMuscle` of a ``[joint.muscles]`` table: one per
    ``[joint.muscles.NAME]`` (``path``, ``rest_deg``, its own ``preset`` / ``preset_file`` and
    ``parameters``, ``input = "none"`` for a silent muscle, every other one's stimulus designed);
    a muscle without its own preset takes the config's (``own``: the config's keys read by
    :func:`neuromech.cli.config.parameters_from_config`). ``designed_keys``: the keys a designed
    muscle may have (a command whose designed muscle takes the config's parameters allows
    fewer)."""
    import neuromech as nm
    from neuromech.cli.joint_config import angles_rad

    from .joint_design import DesignMuscle

    base = Path(base_dir).resolve()
    muscles = []
    for name, m in mus.items():
        where = f"joint.muscles.{name}"
        m = expect_table(where, m)
        check_keys(where, m, JOINT_MUSCLE_KEYS)
        inp = m.get("input")
        if inp is not None and inp != "none":
            raise InputError(f"{where}.input", f"{inp!r}", '"none" (a silent muscle), or absent (its stimulus is designed)')
        if inp is None:
            for k in m:
                if k not in designed_keys:
                    raise InputError(f"{where}.{k}", "not for the stimulated muscle",
                                     ", ".join(designed_keys) + ' (or input = "none": a silent muscle)')
        path = m.get("path", name)
        if not isinstance(path, str):
            raise InputError(f"{where}.path", f"{path!r}", "the name of a muscle path of the model")
        rest = angles_rad(f"{where}.rest_deg", m.get("rest_deg"), skeleton.nq)
        mine = {k: m[k] for k in ("preset", "preset_file", "parameters") if k in m}
        if "parameters" in mine and not ("preset" in mine or "preset_file" in mine):
            raise InputError(f"{where}.parameters", "without the muscle's own preset",
                             "preset (or preset_file) and parameters together, or neither (the config's)")
        try:
            params, _ = parameters_from_config(mine if mine else own, base)
        except InputError as e:
            raise InputError(where, str(e)) from None
        muscles.append(DesignMuscle(name, path, nm.Muscle.from_parameters(params), params, tuple(rest), inp is None))
    return muscles

def joint_inputs(raw: dict, base_dir: str | os.PathLike) -> dict:
    """The files a joint design config reads (the outputs must not overwrite them)."""
    out = path_values(raw, base_dir, ("preset_file", "target.path"))
    jt = raw.get("joint")
    if isinstance(jt, dict):
        model = jt.get("model")
        if isinstance(model, str) and model.endswith(".bioMod"):
            out.update({f"joint.{k}": v for k, v in path_values(jt, base_dir, ("model",)).items()})
        for name, m in (jt.get("muscles") or {}).items() if isinstance(jt.get("muscles"), dict) else ():
            if isinstance(m, dict):
                out.update({f"joint.muscles.{name}.{k}": v for k, v in path_values(m, base_dir, ("preset_file",)).items()})
    return out


def one_stimulated_muscle(jt: dict, skeleton, base_dir: str | os.PathLike, raw: dict) -> list:
    """:func:`joint_muscles` of a ``[joint]`` table whose command stimulates one muscle (the
    config's preset: design-endurance and control-fes on a joint), the others silent; any other
    count is one line naming ``joint.muscles``."""
    mus = expect_table("joint.muscles", jt.get("muscles", {}))
    muscles = joint_muscles(mus, skeleton, base_dir,
                            {k: raw[k] for k in ("preset", "preset_file", "parameters") if k in raw},
                            designed_keys=("path", "rest_deg"))
    n = sum(m.designed for m in muscles)
    if n != 1:
        raise InputError("joint.muscles", f"{n} stimulated muscles",
                         'one [joint.muscles.NAME] stimulated (the config\'s preset), the others input = "none"')
    return muscles


def _run_joint(args, out: Path, raw: dict, base: Path, t0: float) -> int:
    """``design-fes`` on a config with a ``[joint]`` section: the schedule (-o), the angles
    (--trajectory) and the figure (--plot), one output set."""
    if args.forces is not None:
        raise InputError("--forces", "not with a [joint] config (its angles go to --trajectory)", "--trajectory TRAJ.csv")
    check_stem_output(out, "-o", [f"--{k}" for k in ("trajectory", "plot") if getattr(args, k, None) is None])
    stem = out.with_suffix("")
    traj = check_output(Path(args.trajectory) if args.trajectory else Path(f"{stem}_trajectory.csv"), "--trajectory")
    plot = check_output(Path(args.plot) if args.plot else Path(f"{stem}.png"), "--plot")
    check_plot_format(plot)
    inputs = {"CONFIG": args.config, **joint_inputs(raw, base)}
    check_distinct_outputs({"-o": out, "--trajectory": traj, "--plot": plot}, inputs)
    design = build_joint_design(raw, base)
    res = design.solve()  # SolverError -> exit 1, nothing written
    prov = dict(parameters=design.muscles[0].params, inputs=inputs)
    res.plot(plot)
    res.trajectory_to_csv(traj, **prov)
    res.to_csv(out, **prov)
    commit_outputs()   # before the summary line
    print(f"neuromech design-fes: {res.summary()}; wall {time.perf_counter() - t0:.1f} s -> {out}, {traj}, {plot}"
          f"{new_folders_note()}", file=sys.stderr)
    return 0


def run(args) -> int:
    out = check_output(Path(args.output), "-o")
    t0 = time.perf_counter()
    raw, base = read_command_config(args.config, args.set, TOP_KEYS)
    if isinstance(raw, dict) and "joint" in raw:
        return _run_joint(args, out, raw, base, t0)
    if getattr(args, "trajectory", None) is not None:
        raise InputError("--trajectory", "only for a config with a [joint] section", "--forces FORCES.csv")
    check_stem_output(out, "-o", [f"--{k}" for k in ("forces", "plot") if getattr(args, k, None) is None])
    stem = out.with_suffix("")
    forces = check_output(Path(args.forces) if args.forces else Path(f"{stem}_forces.csv"), "--forces")
    plot = check_output(Path(args.plot) if args.plot else Path(f"{stem}.png"), "--plot")
    check_plot_format(plot)
    check_distinct_outputs({"-o": out, "--forces": forces, "--plot": plot})
    check_distinct_outputs({"-o": out, "--forces": forces, "--plot": plot},   # before the design's own work
                           {"CONFIG": args.config, **design_inputs(raw, base)})
    design = build_design(raw, base)
    res = design.solve()  # SolverError -> exit 1, nothing written
    prov = dict(parameters=design.params, inputs={"CONFIG": args.config, **design_inputs(raw, base)})
    # one output set (neuromech.cli.main): a failed write (a full disk: exit 1) leaves none of them
    res.plot(plot)
    res.forces_to_csv(forces, **prov)
    res.to_csv(out, **prov)
    commit_outputs()   # before the summary line
    print(f"neuromech design-fes: {res.summary()}; wall {time.perf_counter() - t0:.1f} s -> {out}, {forces}, {plot}"
          f"{new_folders_note()}",
          file=sys.stderr)
    return 0

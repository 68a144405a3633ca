"""``neuromech calibrate-subject``, ``predict-force`` and ``validate-units``: real data from decomposed motor units.

    neuromech calibrate-subject REC.mat --force FORCE.csv --muscle CFG -o subject.toml [--plot FIG.png]
    neuromech predict-force REC.mat --muscle subject.toml -o force.csv [--plot FIG.png] [--duration S]
        [--force RECORDED.csv]
    neuromech validate-units REC.mat --muscle CFG -o loo.csv --spikes loo_spikes.csv
        [--unit N|mvc_percent|arbitrary] [--plateau-percent L] [--window T0:T1] [--plot FIG.png]

REC.mat: a decomposed HD-sEMG recording (``fsamp``, ``MUPulses``, ``ref_signal``). FORCE.csv:
``time_s,force_N`` (N), covering the recording's discharges (``--column NAME``: another column);
with ``--force`` the .mat's ``ref_signal`` is not read. ``predict-force`` never reads the
recording's force (its length, the record's duration, is the default ``--duration``; without
``ref_signal``, 1 s past the last discharge); its ``--force`` is a recorded force only compared
with (NRMSE printed, curve on ``--plot``). ``validate-units`` reads the force
(``ref_signal``, or ``--force``) for each left-out unit's recruitment threshold; the force's unit
does not matter to it (``--unit`` and ``--plateau-percent`` are accepted for symmetry with
``estimate-drive`` and only checked).
"""
from __future__ import annotations

import csv
import io
import sys
from pathlib import Path

import numpy as np

from neuromech.errors import InputError

from .cli import (PROG, check_distinct_paths, check_format_args, check_out, created_utc, format_args,
                  load_muscle, parse_window)


def _recording(args, need_force: bool = False):
    """The recording of ``args.recording`` (``--format``, ``--mus-directory``); its ``ref_signal``
    only where the command reads it (``need_force``)."""
    from neuromech.io.emgfile import \
        load_recording  # .mat (DEMUSE-style), .json (openhdemg emgfile), openhdemg's readers

    return load_recording(args.recording, require_force=need_force, fmt=args.format,
                          mus_directory=check_format_args(args))


def _recording_args(s) -> None:
    """REC.mat and how to read it."""
    s.add_argument("recording", metavar="REC.mat", help="decomposed HD-sEMG recording (.mat, openhdemg .json, "
                   "or a file of --format)")
    format_args(s, "REC.mat")


def _trains(rec, t1_s: float | None = None) -> list[np.ndarray]:
    from neuromech.inference.predict import recording_trains

    tr = recording_trains(rec)
    if t1_s is not None:
        tr = [a[a < t1_s] for a in tr]
    return tr


def _span(trains) -> tuple[float, float]:
    nz = [a for a in trains if a.size]
    if not nz:
        raise InputError("REC.mat", "no discharges", ">= 1 decomposed unit that fires")
    return min(a[0] for a in nz), max(a[-1] for a in nz)


def _force_csv(path: str, trains, option: str = "--force", column: str | None = None):
    """(time, force) of FORCE.csv's ``column`` (default force_N), covering the recording's discharges."""
    from neuromech.io.loaders import read_force_csv

    try:
        t, f, name = read_force_csv(path, column=column or "force_N")
    except InputError as e:
        if column is None and "not in the header" in str(e):   # name the option that picks another column
            raise InputError(option, f"{e}; name the force column in N with --column NAME") from None
        raise
    from neuromech.limits import check_record_span

    check_record_span(option, float(t[-1]), f"{path}: the force's last sample")
    lo, hi = _span(trains)
    if t[0] > lo + 1e-9 or t[-1] < hi - 1e-9:
        raise InputError(option, f"{path}: the force covers {t[0]:g}..{t[-1]:g} s, not the recording's "
                         f"discharges {lo:g}..{hi:g} s", "a force record spanning every discharge")
    return t, f


def _check_subject(spec: str) -> dict | None:
    """The ``[calibration]`` table of a subject file (None for another config); a subject file
    whose base preset is not the one it names is refused."""
    p = Path(spec)
    if not p.is_file():
        return None
    from neuromech.cli.config import read_toml

    raw = read_toml(p, "--muscle")
    cal = raw.get("calibration")
    if cal is None:
        return None
    if not isinstance(cal, dict):
        raise InputError("--muscle", f"{spec}: [calibration] is not a table")
    for kind in ("preset", "preset_file"):
        if f"base_{kind}" in cal and raw.get(kind) != cal[f"base_{kind}"]:
            raise InputError("--muscle", f"{spec}: a subject file calibrated on {kind} {cal[f'base_{kind}']!r} "
                             f"now names {kind} {raw.get(kind)!r}", f"{kind} = {cal[f'base_{kind}']!r} (recalibrate "
                             "for another muscle)")
    return cal


# ----------------------------------------------------------------------------- calibrate-subject

def _commit() -> None:
    """Land the command's output set (neuromech.cli.main) before its summary line."""
    from neuromech.io.atomic import commit_outputs

    commit_outputs()


def _calibration_contraction(args, recording: str, force_csv: str, params):
    """One contraction of calibrate-subject, read and checked before any work: (trains, time_s,
    force_N, duration_s)."""
    import argparse

    rec = _recording(argparse.Namespace(**{**vars(args), "recording": recording}))
    trains = _trains(rec)
    ft, f = _force_csv(force_csv, trains, column=args.column)
    from .subject import check_force

    ft, f = check_force(ft, f, force_csv)
    _check_plausible(trains, recording, (ft, f, force_csv, "N"), params)
    duration = float(ft[-1])
    _check_pool(params, rec)
    from neuromech.inference.limits import check_calibration, check_prediction

    check_prediction("--force", trains, params, duration)
    check_calibration("--force", trains, params, duration)
    _warn_short(trains, recording)
    return trains, ft, f, duration


def _cmd_calibrate_subject(args) -> int:
    from neuromech.io.cache import file_sha256

    from .subject import calibrate_subject_on

    recordings = [args.recording] + list(args.more_recordings)
    forces = list(args.force)
    if len(forces) != len(recordings):
        raise InputError("--force", f"{len(forces)} force file(s) for {len(recordings)} recording(s)",
                         "one --force per recording, in the same order")
    out = check_out(args.output, "-o")
    plot = check_out(args.plot, "--plot", figure=True) if args.plot else None
    for r in recordings:
        check_distinct_paths({"-o": out, "--plot": plot}, r, args.muscle, "REC.mat")
    from neuromech.cli.outputs import check_distinct_outputs

    check_distinct_outputs({"-o": out, "--plot": plot}, {f"--force {c}": c for c in forces})
    _check_subject(args.muscle)
    params, _ = load_muscle(args.muscle)
    contractions = [_calibration_contraction(args, r, c, params) for r, c in zip(recordings, forces)]
    from .progress import Progress

    # a failed fit raises SolverError: the command line's one "neuromech: error: ..." line, exit 1
    cal = calibrate_subject_on(contractions, params, fit_gain=args.fit_gain,
                               progress=Progress("calibrate-subject", enabled=not args.quiet))
    base_kind, base, overrides = _base_of(args.muscle)
    files = [{"recording": str(Path(r).resolve()), "recording_sha256": file_sha256(r),
              "force": str(Path(c).resolve()), "force_sha256": file_sha256(c), "duration_s": k[3]}
             for r, c, k in zip(recordings, forces, contractions)]
    cal.provenance = {**files[0], "muscle": str(args.muscle)}
    if len(files) > 1:   # every contraction, the first also above (what a single calibration writes)
        cal.provenance["contractions"] = [f | c for f, c in zip(files, cal.contractions)]
    cal.to_toml(out, base, base_kind, overrides)
    if plot:
        cal.plot(plot, title=f"calibration on {Path(args.recording).name}")
    _commit()
    extra = "".join(f"\n  contraction {i + 1} ({Path(r).name}): d0 {c['drive_offset_Hz']:.4g} Hz, fit NRMSE "
                    f"{100 * c['fit_nrmse']:.2f} %" for i, (r, c) in enumerate(zip(recordings, cal.contractions)))
    print(f"{PROG}: {cal.summary()}{extra}\n{PROG}: -> {out}{created_utc()}", file=sys.stderr)
    return 0


def _check_plausible(trains, source: str, force=None, params=None) -> None:
    """Refuse, before any work, discharge rates above neuromech.inference.plausible.MAX_RATE_HZ and a force
    (``(time_s, force, field, unit)``) that cannot be a contraction's (neuromech.inference.plausible:
    non-positive, no plateau above noise, a scale orders of magnitude off; in N, against the
    --muscle's F_max)."""
    from neuromech.inference.plausible import check_contraction, check_discharge_rates

    check_discharge_rates(trains, source)
    if force is not None:
        t, f, field, unit = force
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
            return   # the command's own check names the sample
        F_max = float(params["mechanics"]["F_max_N"]) if params is not None and unit == "N" else None
        check_contraction(t, f, field, unit, F_max_N=F_max)


def _check_pool(params, rec) -> None:
    """The --muscle's pool holds every decomposed unit (refused before any work)."""
    import neuromech as nm

    n = nm.Muscle.from_parameters(params).n_units
    if rec.n_decomposed > n:
        raise InputError("--muscle", f"a pool of {n} units is smaller than the recording's {rec.n_decomposed} "
                         "decomposed units", f"anatomy.n_units >= {rec.n_decomposed}")


def _base_of(spec: str) -> tuple[str, str, dict]:
    """(``preset`` | ``preset_file``, value, the config's ``[parameters]`` overrides, flat) that a
    subject file calibrated from ``spec`` names: a config's base and overrides are carried over, so
    the subject file stays a config every command reads."""
    p = Path(spec)
    if not p.exists():
        return "preset", spec, {}
    from neuromech.cli.config import read_toml
    from neuromech.parameters import flatten

    raw = read_toml(p, "--muscle")
    over = flatten(raw.get("parameters", {})) if isinstance(raw.get("parameters", {}), dict) else {}
    if "preset" in raw:
        return "preset", raw["preset"], over
    if "preset_file" in raw:
        return "preset_file", str((p.resolve().parent / raw["preset_file"]).resolve()), over
    return "preset_file", str(p.resolve()), {}     # a parameter file: it is the base


def _warn_short(trains, source: str, need: int = 1) -> None:
    """Refuse a recording with fewer than ``need`` usable units (>= MIN_DISCHARGES discharges),
    then warn, a line each, about the units that will be skipped: no warning precedes an error."""
    from neuromech.inference.reconstruction import MIN_DISCHARGES

    n_ok = sum(a.size >= MIN_DISCHARGES for a in trains)
    if n_ok < need:
        raise InputError(source, f"{n_ok} unit(s) with >= {MIN_DISCHARGES} discharges",
                         f">= {need} such unit(s)" + (" (each is predicted from the others)" if need > 1 else ""))
    for j, a in enumerate(trains):
        if a.size < MIN_DISCHARGES:
            print(f"{PROG}: warning: {source}: unit {j + 1} has {a.size} discharge(s), fewer than "
                  f"{MIN_DISCHARGES}: skipped", file=sys.stderr)


def register_calibrate_subject(subparsers) -> None:
    s = subparsers.add_parser("calibrate-subject", help="fit the subject parameters force prediction needs",
                              description="Fit F_max and the pool's drive thresholds (d0, s) so that the "
                                          "reconstructed pool of REC.mat makes the force of FORCE.csv; write a "
                                          "subject file every command takes as --muscle.")
    _recording_args(s)
    s.add_argument("more_recordings", nargs="*", metavar="REC2.mat",
                   help="more contractions of the same subject (one F_max; each its own --force, in order)")
    s.add_argument("--force", required=True, action="append", metavar="FORCE.csv",
                   help="time_s,force_N (N), one per recording in their order, on one force scale")
    s.add_argument("--column", metavar="NAME", help="the force column of FORCE.csv, in N (default: force_N)")
    s.add_argument("--muscle", required=True, metavar="CFG", help="config, parameter file or preset name")
    s.add_argument("-o", "--output", required=True, metavar="subject.toml")
    s.add_argument("--plot", metavar="FIG.png", help="recorded vs calibrated force")
    s.add_argument("--fit-gain", action="store_true",
                   help="also fit the drive gain s (one contraction pins it poorly: default eq 2's gain)")
    s.add_argument("--quiet", action="store_true", help="no progress on stderr")
    s.set_defaults(func=_cmd_calibrate_subject)


# ----------------------------------------------------------------------------- predict-force

def _recruitment_force(path: str, trains):
    """``--recruitment-force``: ``time_s,force_N`` of this contraction, checked (before any work) to
    cover every usable unit's first and last discharge with finite values there; only those
    instants are read (:mod:`neuromech.inference.placement`)."""
    from neuromech.inference.reconstruction import MIN_DISCHARGES
    from neuromech.io.loaders import read_force_csv

    t, f, _ = read_force_csv(path, column="force_N")
    inst = np.array([x[i] for x in trains if x.size >= MIN_DISCHARGES for i in (0, -1)])
    if inst.size == 0:
        return t, f
    if t[0] > inst.min() or t[-1] < inst.max():
        raise InputError("--recruitment-force", f"{path}: covers {t[0]:g}..{t[-1]:g} s, not every decomposed "
                         f"unit's first and last discharge ({inst.min():g}..{inst.max():g} s)",
                         "a force record spanning them")
    j = np.clip(np.searchsorted(t, inst), 1, t.size - 1)
    bad = ~(np.isfinite(f[j - 1]) & np.isfinite(f[j]))
    if bad.any():
        raise InputError("--recruitment-force", f"{path}: not finite at t = {inst[np.argmax(bad)]:g} s (a unit's "
                         "first or last discharge)", "finite force at every first and last discharge")
    return t, f


def _cmd_predict_force(args) -> int:
    from neuromech.inference.predict import predict_force

    out = check_out(args.output, "-o")
    plot = check_out(args.plot, "--plot", figure=True) if args.plot else None
    check_distinct_paths({"-o": out, "--plot": plot}, args.recording, args.muscle, "REC.mat")
    from neuromech.cli.outputs import check_distinct_outputs

    check_distinct_outputs({"-o": out, "--plot": plot}, {"--force": args.force,
                                                         "--recruitment-force": args.recruitment_force})
    cal = _check_subject(args.muscle)
    params, _ = load_muscle(args.muscle)
    rec = _recording(args)
    trains = _trains(rec)
    lo, hi = _span(trains)
    force = _force_csv(args.force, trains) if args.force else None   # read and checked before the work
    if force and not np.ptp(force[1]) > 0:
        raise InputError("--force", f"{args.force}: a constant force (no range for the NRMSE)", "a varying force")
    from neuromech.inference.limits import check_prediction

    from .subject_checks import prediction_duration, warn_changed_inputs

    duration = prediction_duration(args.duration, rec, hi, args.recording)
    _check_pool(params, rec)
    _check_plausible(trains, args.recording)
    check_prediction("--duration" if args.duration is not None else args.recording, trains, params, duration)
    rf = _recruitment_force(args.recruitment_force, trains) if args.recruitment_force else None
    _warn_short(trains, args.recording)
    warn_changed_inputs(cal, args.muscle)
    res, pool = predict_force(trains, params, duration, recruitment_force=rf)
    recorded = recorded_force(res, *force) if force else None
    from .cli import input_entries

    inputs = input_entries(args.recording, args.muscle, "REC.mat")
    inputs.update({k: v for k, v in (("--force", args.force), ("--recruitment-force", args.recruitment_force)) if v})
    pl = pool.placement
    res.to_csv(out, parameters=params, inputs=inputs,
               extra={"calibrated_subject": cal is not None, "n_decomposed_units": int(pool.used.size),
                      "n_reconstructed_units": int((~pool.decomposed).sum()), "duration_s": duration,
                      "placement": pl.info()}
               | ({"recorded_force_nrmse": recorded[2]} if recorded else {}))
    if plot:
        fig = res.plot(None, title=f"force predicted from {Path(args.recording).name}")
        if recorded is not None:
            overlay_recorded(fig, *recorded)
        from neuromech.io.result import finish_figure

        finish_figure(fig, plot)
    _commit()
    if cal is None:
        print(f"{PROG}: warning: --muscle {args.muscle} is not a calibrated subject file (neuromech "
              "calibrate-subject): F_max and the pool's thresholds are the preset's defaults", file=sys.stderr)
    for w in pl.warnings:
        print(f"{PROG}: warning: {w}", file=sys.stderr)
    print(f"{PROG}: predicted force from {pool.used.size} decomposed units + {int((~pool.decomposed).sum())} "
          f"reconstructed ({pl.summary()}): peak {res.force_N.max():.1f} N"
          + (f", NRMSE {100 * recorded[2]:.2f} % against {args.force} (eq 29: by its range)" if recorded else "")
          + f", wall {res.info.get('wall_s', float('nan')):.2f} s -> {out}{created_utc()}", file=sys.stderr)
    return 0


def recorded_force(res, ft, f) -> tuple[np.ndarray, np.ndarray, float]:
    """The recorded force ``(ft, f)`` (``--force``, N) on the prediction's samples within its span,
    and the prediction's NRMSE against it (eq 29: the RMS error over the recorded range)."""
    from neuromech.metrics import nrmse

    m = (res.time_s >= ft[0] - 1e-9) & (res.time_s <= ft[-1] + 1e-9)
    t = res.time_s[m]
    ref = np.interp(t, ft, f)
    return t, ref, nrmse(ref, res.force_N[m])


def overlay_recorded(fig, t, ref, e) -> None:
    """The recorded force on the force axes of predict-force's figure, labelled with the NRMSE."""
    ax = fig.axes[0]
    ax.plot(t, ref, color="m", lw=1.4, alpha=0.8, label=f"recorded (prediction NRMSE {100 * e:.1f} %)")
    ax.legend(fontsize=7, ncol=3, loc="best")


def register_predict_force(subparsers) -> None:
    s = subparsers.add_parser("predict-force", help="predict the force of a contraction from its decomposed units",
                              description="Reconstruct the whole pool from REC.mat's decomposed trains (never its "
                                          "force) and simulate it: write the simulate columns (time_s, force_N, ...). "
                                          "With --recruitment-force, the pool is placed so that the predicted force "
                                          "matches that force at each decomposed unit's first and last discharge "
                                          "(read there only).")
    _recording_args(s)
    s.add_argument("--muscle", required=True, metavar="subject.toml", help="a subject file (or any config)")
    s.add_argument("-o", "--output", required=True, metavar="force.csv")
    s.add_argument("--plot", metavar="FIG.png")
    s.add_argument("--duration", type=float, metavar="S", help="simulated time, s (default: the record's)")
    s.add_argument("--recruitment-force", metavar="FORCE.csv",
                   help="time_s,force_N of this contraction (the calibration's scale), read only at each "
                        "decomposed unit's first and last discharge: its recruitment and derecruitment "
                        "thresholds place the pool (default: spikes only)")
    s.add_argument("--force", metavar="FORCE.csv", help="recorded force to compare with, time_s,force_N (N): its "
                   "NRMSE printed and its curve on --plot (never used for the prediction)")
    s.set_defaults(func=_cmd_predict_force)


# ----------------------------------------------------------------------------- validate-units

#: loo.csv's columns (neuromech.inference.reconstruction.LeaveOneOut.COLUMNS, tested equal; not imported
#: here: the CLI registers its commands without importing the reconstruction)
LOO_COLUMNS = ("unit", "n_discharges", "nrmse_percent", "r2", "onset_error_s", "offset_error_s")


def _cmd_validate_units(args) -> int:
    from neuromech.inference.reconstruction import leave_one_out
    from neuromech.io.atomic import atomic_write_text

    out = check_out(args.output, "-o")
    spikes_out = check_out(args.spikes, "--spikes")
    plot = check_out(args.plot, "--plot", figure=True) if args.plot else None
    check_distinct_paths({"-o": out, "--spikes": spikes_out, "--plot": plot}, args.recording, args.muscle, "REC.mat")
    if args.plateau_percent is not None and not (np.isfinite(args.plateau_percent) and 0 < args.plateau_percent <= 100):
        raise InputError("--plateau-percent", f"{args.plateau_percent!r}", "(0, 100] % MVC")
    cal = _check_subject(args.muscle)
    params, _ = load_muscle(args.muscle)   # checked: the same --muscle as the other commands
    rec = _recording(args, need_force=not args.force)
    w0, w1 = parse_window(args.window)
    if w0 not in (None, 0.0):
        raise InputError("--window", f"starts at {w0:g} s", "0:T1 (the record from its start)")
    _check_pool(params, rec)   # as the other commands: the --muscle's pool holds every decomposed unit
    if args.force:
        ft, f = _force_csv(args.force, _trains(rec), column=args.column)
        end = float(ft[-1])
    else:
        ft, f = rec.time_s, rec.force
        end = rec.duration_s
    t1 = end if w1 is None else w1
    if not (t1 > 0 and t1 <= end + 1e-9):
        raise InputError("--window", f"ends at {t1:g} s", f"(0, {end:g}] s (the force's span)")
    trains = _trains(rec, t1)
    win = np.asarray(ft) <= t1 + 1e-9
    _check_plausible(trains, args.recording, (np.asarray(ft)[win], np.asarray(f)[win],
                                              args.force or f"{args.recording} (ref_signal)",
                                              "N" if args.force else "arbitrary"), params)
    from neuromech.inference.limits import check_leave_one_out

    from .subject_checks import warn_changed_inputs

    check_leave_one_out("--window" if w1 is not None else args.recording, trains, t1)
    _warn_short(trains, args.recording, need=3)
    warn_changed_inputs(cal, args.muscle)
    from neuromech.inference.reconstruction import reconstruction_settings
    st = reconstruction_settings(params)   # the drive and hysteresis options shape the predicted trains too
    loo = leave_one_out(trains, ft, f, t1, field_name=args.recording, hysteresis=st["hysteresis"],
                        delta_f_Hz=st["delta_f_Hz"], drive_roughness_s4_per_Hz2=st["drive_roughness_s4_per_Hz2"],
                        onset_transient=st["onset_transient"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(LOO_COLUMNS)
    for u, m in zip(loo.unit, loo.metrics):
        # no predicted discharge: the onset and offset errors are empty cells, not NaN
        w.writerow([int(u), m.n_discharges, f"{m.nrmse_percent:.6g}", f"{m.r2:.6g}",
                    *(f"{x:.6g}" if np.isfinite(x) else "" for x in (m.onset_error_s, m.offset_error_s))])
    sb = io.StringIO()
    ws = csv.writer(sb, lineterminator="\n")
    ws.writerow(("unit", "time_s"))
    for u, pred in zip(loo.unit, loo.predicted):
        for t in pred:
            ws.writerow((int(u), f"{t:.6f}"))
    from neuromech.io.provenance import columns, write_sidecar

    from .cli import input_entries

    prov = dict(parameters=params,
                inputs=input_entries(args.recording, args.muscle, "REC.mat") | ({"--force": args.force} if args.force else {}),
                extra={"leave_one_out": loo.summary(), "window_s": [0.0, t1]})
    atomic_write_text(out, buf.getvalue())
    write_sidecar(out, columns(LOO_COLUMNS, {"unit": ("1", "the left-out decomposed unit (file order, 1-based)")}),
                  **prov)
    atomic_write_text(spikes_out, sb.getvalue())
    write_sidecar(spikes_out, columns(("unit", "time_s"), {
        "unit": ("1", "the left-out decomposed unit (file order, 1-based)"),
        "time_s": ("s", "a discharge time predicted for it from the force and the other units")}), **prov)
    if plot:
        loo_plot(loo, plot, title=f"leave-one-out: {Path(args.recording).name}")
    _commit()
    s = loo.summary()
    print(f"{PROG}: leave-one-out on {s['n_units']} units of {Path(args.recording).name} (0-{t1:g} s): mean "
          f"nRMSE {s['mean_nrmse_percent']:.1f} % (median {s['median_nrmse_percent']:.1f} %), mean r^2 "
          f"{s['mean_r2']:.3f}, median onset error "
          f"{s['median_onset_error_s']:+.2f} s -> {out}, {spikes_out}{created_utc()}", file=sys.stderr)
    return 0


def loo_plot(loo, path, title: str | None = None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from neuromech.io.result import finish_figure

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for ax, name, label in zip(axes, ("nrmse_percent", "r2", "onset_error_s"),
                               ("nRMSE (%)", "r$^2$ (1)", "onset error (s)")):
        v = loo.column(name)
        ax.bar(np.arange(v.size) + 1, v, color="C0", label="one left-out unit")
        unit = {"nrmse_percent": " %", "onset_error_s": " s"}.get(name, "")
        for stat, f, ls in (("mean", np.nanmean, "-"), ("median", np.nanmedian, "--")):
            ax.axhline(f(v), color="C3", lw=1, ls=ls, label=f"{stat} over the units: {f(v):.3g}{unit}")
        ax.set_xlabel("unit (file order)")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.suptitle(title or "leave-one-out")
    return finish_figure(fig, path)


def register_validate_units(subparsers) -> None:
    s = subparsers.add_parser("validate-units", help="leave-one-out validation of the pool reconstruction",
                              description="For each decomposed unit, predict its discharges from the force and the "
                                          "other units (Caillet et al. 2022's validation); write loo.csv and the "
                                          "predicted trains.")
    _recording_args(s)
    s.add_argument("--muscle", required=True, metavar="CFG", help="config, parameter or subject file, or preset name")
    s.add_argument("-o", "--output", required=True, metavar="loo.csv")
    s.add_argument("--spikes", required=True, metavar="loo_spikes.csv", help="predicted trains: unit,time_s")
    s.add_argument("--force", metavar="FORCE.csv", help="time_s,force_N instead of the .mat's ref_signal")
    s.add_argument("--column", metavar="NAME", help="the force column of FORCE.csv (default: force_N)")
    s.add_argument("--unit", choices=("N", "mvc_percent", "arbitrary"), help="unit of the force (not needed)")
    s.add_argument("--plateau-percent", type=float, help="nominal plateau, %% MVC (not needed)")
    s.add_argument("--window", metavar="T0:T1", help="use the record up to T1, s, e.g. 0:36 for GM_30 (default: the whole record)")
    s.add_argument("--plot", metavar="FIG.png", help="per-unit metrics")
    s.set_defaults(func=_cmd_validate_units)

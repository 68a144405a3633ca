"""Issue 12's real-data numbers, cross-validated: ``python -m benchmarks.real_data [--out FILE]
[--figures DIR] [--set SECTION.KEY=VALUE ...]`` (needs ../shared/data; ~3 min on 2 cores).

``--set`` applies parameter overrides to the ``tibialis_caillet`` preset before anything is
calibrated, so F_max and the drive offset are identified under them (e.g. ``--set
mechanics.pi_c=normalised_saturating``, docs/paper-fidelity.md; ``--set
reconstruction.hysteresis=delta_f``, the persistent-inward-current hysteresis of
:mod:`neuromech.reconstruction`). The leave-one-out does not use the force model (only the force
at each unit's first discharge and the other units' trains): overrides leave it unchanged, except
``reconstruction.hysteresis``, ``reconstruction.delta_f_Hz``, ``reconstruction.drive_roughness_s4_per_Hz2``
and ``reconstruction.onset_transient``, which shape the left-out unit's predicted train too.

Force (NRMSE = RMSE / range of the recorded force, eq 29), each calibrated on one set of units and
the force, then predicted from units the calibration did not see (``calibrate_subject`` ->
``predict_force``):

* TA_35_D -> TA_35_H and the reverse: one contraction, two decompositions (the issue's target);
* half against half: TA_35_D's units split by recruitment order (odd / even ranks), calibrated on
  one half, predicted from the other (both ways);
* ramp-up against ramp-down: calibrated on 0-17 s of TA_35_D (ramp up, half the plateau),
  scored on the 17-34 s it never saw (the prediction runs the whole record).

For D -> H and H -> D the error is also split by phase of the recorded force (``force_phases``):
ascending ramp, plateau (from the first to the last time the force is >= 90 % of its 95th
percentile) and descending ramp, each as RMSE and mean error (predicted - recorded) over the phase,
in % of the whole record's range (so the phases are on one scale).

Discharges: the leave-one-out of Caillet et al. 2022 on TA_35_D, TA_35_H and GM_30 (0-36 s), with
their published numbers beside ours.

Force scaling (the records' force is in arbitrary units): baseline (median of the first 0.5 s)
removed, the 95th percentile set to the task's nominal level (35 % MVC) of a 600 N nominal MVC
(the tibialis preset's F_max), i.e. ``force_N = 6 * force_percent_MVC``.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

import neuromech as nm
from neuromech.loaders import load_decomposed_mat
from neuromech.parameters import parse_assignment
from neuromech.reconstruction import leave_one_out, predict_force, reconstruction_settings, recording_trains
from neuromech.result import atomic_write_text

from estimation.recording import load_force
from estimation.subject import calibrate_subject

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "decomposed-hdsemg"
NOMINAL_MVC_N = 600.0
CAILLET_2022 = {"TA_35_D": (14.2, 0.869, -0.42), "TA_35_H": (14.9, 0.856, -0.32), "GM_30": (16.7, 0.784, -0.59)}


def force_N(name: str, plateau_percent: float = 35.0):
    """(time_s, force_N) of a record under the nominal scaling of the module docstring."""
    r = load_force(DATA / f"{name}.mat").to_mvc_percent(plateau_percent=plateau_percent)
    return np.arange(r.force.size) / r.fsamp_Hz, r.force * NOMINAL_MVC_N / 100.0


def score(params, trains, t_ref, f_ref, duration, window=None) -> tuple[float, np.ndarray, np.ndarray]:
    res, _ = predict_force(trains, params, duration, output_dt_s=0.01)
    ref = np.interp(res.time_s, t_ref, f_ref)
    m = np.ones(res.time_s.size, bool) if window is None else (res.time_s >= window[0]) & (res.time_s <= window[1])
    return float(np.sqrt(np.mean((res.force_N[m] - ref[m]) ** 2)) / np.ptp(ref[m])), res.time_s, res.force_N


def phases(time_s: np.ndarray, ref: np.ndarray) -> dict[str, np.ndarray]:
    """Masks of the recorded force's ascending ramp, plateau and descending ramp (module docstring)."""
    on = np.flatnonzero(ref >= 0.9 * np.percentile(ref, 95))
    t0, t1 = time_s[on[0]], time_s[on[-1]]
    return {"ramp_up": time_s < t0, "plateau": (time_s >= t0) & (time_s <= t1), "ramp_down": time_s > t1}


def phase_errors(time_s, pred, ref) -> dict[str, dict[str, float]]:
    """Per phase: RMSE and mean error (pred - ref), both in % of the whole record's range."""
    rng = float(np.ptp(ref))
    return {k: {"rmse_percent_of_range": float(100 * np.sqrt(np.mean((pred[m] - ref[m]) ** 2)) / rng),
                "mean_error_percent_of_range": float(100 * np.mean(pred[m] - ref[m]) / rng)}
            for k, m in phases(time_s, ref).items()}


def overrides(sets) -> dict:
    """``--set SECTION.KEY=VALUE`` (repeatable) -> a flat override dict (values parsed as TOML)."""
    return dict(parse_assignment(x) for x in sets or ())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the numbers as JSON here")
    ap.add_argument("--figures", help="write the docs' figures to this folder")
    ap.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                    help="parameter override of tibialis_caillet, applied before calibration (repeatable)")
    args = ap.parse_args(argv)
    over = overrides(args.set)
    base = nm.load_preset("tibialis_caillet").override(over)   # an unknown key or value fails here
    if not DATA.is_dir():
        print(f"no data folder at {DATA}")
        return 2
    out: dict = {"machine": f"{platform.machine()} {platform.processor() or ''}, {__import__('os').cpu_count()} cores",
                 "date": time.strftime("%Y-%m-%d"), "load_average": __import__("os").getloadavg()[0], "overrides": over}
    rec = {n: load_decomposed_mat(DATA / f"{n}.mat") for n in ("TA_35_D", "TA_35_H", "GM_30")}
    tr = {n: recording_trains(r) for n, r in rec.items()}
    fr = {n: force_N(n) for n in ("TA_35_D", "TA_35_H")}
    T = rec["TA_35_D"].duration_s

    cal = {}
    for n in ("TA_35_D", "TA_35_H"):
        t0 = time.perf_counter()
        c = calibrate_subject(tr[n], *fr[n], base, T)
        cal[n] = c
        print(f"calibrated on {n}: {c.summary()}  [{time.perf_counter() - t0:.1f} s]", flush=True)
    if reconstruction_settings(base)["hysteresis"] != "none":
        from neuromech.reconstruction import estimate_delta_f
        out["delta_f_Hz"] = {}
        for n in ("TA_35_D", "TA_35_H"):
            dF = estimate_delta_f([x for x in tr[n] if x.size >= 3], T)
            out["delta_f_Hz"][n] = {"value": dF.value_Hz, "source": dF.source, "n_pairs": dF.n_pairs}
            print(f"delta F of {n}: {dF.value_Hz:.2f} Hz ({dF.source}, {dF.n_pairs} valid pairs)", flush=True)
    force, by_phase = {}, {}
    for a, b in (("TA_35_D", "TA_35_H"), ("TA_35_H", "TA_35_D")):
        e, t, f = score(cal[a].params, tr[b], *fr[b], T)
        force[f"{a} -> {b}"] = e
        by_phase[f"{a} -> {b}"] = ph = phase_errors(t, f, np.interp(t, *fr[b]))
        print(f"force: calibrated on {a}, predicted from {b}'s {len(tr[b])} units: NRMSE {100 * e:.2f} % ("
              + ", ".join(f"{k} RMSE {v['rmse_percent_of_range']:.1f}, mean {v['mean_error_percent_of_range']:+.1f}"
                          for k, v in ph.items()) + " % of range)", flush=True)
        if a == "TA_35_D":
            pred_fig = (t, f)
    # half against half (recruitment order, odd / even)
    order = np.argsort([x[0] for x in tr["TA_35_D"]])
    halves = [[tr["TA_35_D"][i] for i in order[0::2]], [tr["TA_35_D"][i] for i in order[1::2]]]
    for k in (0, 1):
        c = calibrate_subject(halves[k], *fr["TA_35_D"], base, T)
        e, _, _ = score(c.params, halves[1 - k], *fr["TA_35_D"], T)
        force[f"TA_35_D half {k} -> half {1 - k}"] = e
        print(f"force: TA_35_D half {k} -> half {1 - k}: NRMSE {100 * e:.2f} % (self-fit {100 * c.nrmse:.2f} %)", flush=True)
    # ramp up + half plateau -> the rest
    t_cut = 17.0
    early = [x[x < t_cut] for x in tr["TA_35_D"]]
    tf, ff = fr["TA_35_D"]
    keep = tf <= t_cut
    c = calibrate_subject(early, tf[keep], ff[keep], base, t_cut)
    e, _, _ = score(c.params, tr["TA_35_D"], tf, ff, T, window=(t_cut, T))
    force["TA_35_D 0-17 s -> 17-34 s"] = e
    print(f"force: TA_35_D calibrated on 0-{t_cut:g} s, scored on {t_cut:g}-{T:.0f} s: NRMSE {100 * e:.2f} %", flush=True)
    out["force_nrmse"] = force
    out["force_phases"] = by_phase
    out["calibration"] = {n: {"estimates": c.estimates, "intervals": c.intervals, "fit_nrmse": c.nrmse}
                          for n, c in cal.items()}

    loo = {}
    hyst = reconstruction_settings(base)
    for n, t1 in (("TA_35_D", None), ("TA_35_H", None), ("GM_30", 36.0)):
        r = rec[n]
        d = r.duration_s if t1 is None else t1
        trains = tr[n] if t1 is None else [x[x < t1] for x in tr[n]]
        t0 = time.perf_counter()
        L = leave_one_out(trains, r.time_s, r.force, d, hysteresis=hyst["hysteresis"], delta_f_Hz=hyst["delta_f_Hz"],
                          drive_roughness_s4_per_Hz2=hyst["drive_roughness_s4_per_Hz2"],
                          onset_transient=hyst["onset_transient"])
        s = L.summary()
        s["wall_s"] = time.perf_counter() - t0
        s["caillet_2022"] = dict(zip(("nrmse_percent", "r2", "onset_error_s"), CAILLET_2022[n]))
        loo[n] = s
        print(f"leave-one-out {n}: median nRMSE {s['median_nrmse_percent']:.1f} % (mean {s['mean_nrmse_percent']:.1f}; "
              f"Caillet's mean {CAILLET_2022[n][0]}), "
              f"mean r^2 {s['mean_r2']:.3f} ({CAILLET_2022[n][1]}), median onset {s['median_onset_error_s']:+.2f} s "
              f"({CAILLET_2022[n][2]:+.2f}), {s['wall_s']:.1f} s", flush=True)
        if n == "TA_35_D":
            loo_fig = L
    out["leave_one_out"] = loo
    if args.out:
        atomic_write_text(args.out, json.dumps(out, indent=2) + "\n")
    if args.figures:
        _figures(Path(args.figures), pred_fig, fr["TA_35_H"], force["TA_35_D -> TA_35_H"], loo_fig)
    return 0


def _figures(folder: Path, pred, ref, e, loo) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from neuromech.result import finish_figure

    folder.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(ref[0], ref[1], "k", lw=1.0, label="recorded (nominal N)")
    ax.plot(pred[0], pred[1], "C3", lw=1.0, label=f"predicted from TA_35_H's 21 units (NRMSE {100 * e:.1f} %)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("force (N)")
    ax.set_title("calibrated on TA_35_D, predicted blind from the other decomposition")
    ax.legend(frameon=False, loc="lower center")
    finish_figure(fig, folder / "real_predicted_force.png")

    from neuromech.metrics import discharge_rate_grid, smoothed_rate

    rec = load_decomposed_mat(DATA / "TA_35_D.mat")
    trains = recording_trains(rec)
    g = discharge_rate_grid(rec.duration_s, 0.005)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    order = np.argsort([m.nrmse_percent for m in loo.metrics])
    for ax, j in zip(axes, (order[len(order) // 2], order[-1])):
        ax.plot(g, smoothed_rate(trains[j], g), "k", lw=1.0, label="recorded")
        ax.plot(g, smoothed_rate(loo.predicted[j], g), "C0", lw=1.0, label="predicted (left out)")
        m = loo.metrics[j]
        ax.set_title(f"TA_35_D unit {loo.unit[j]}: nRMSE {m.nrmse_percent:.1f} %, r$^2$ {m.r2:.2f}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("smoothed discharge rate (Hz)")
    axes[0].legend(frameon=False)
    finish_figure(fig, folder / "real_leave_one_out.png")


if __name__ == "__main__":
    raise SystemExit(main())

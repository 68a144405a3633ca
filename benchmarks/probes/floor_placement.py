"""What the cross-level stress test's "threshold floor" decomposition lacks, piece by piece:
``python -m benchmarks.probes.floor_placement [--truth excitation|force] [--out FILE.json]``
(~5 min on 2 cores, by load).

The synthetic truth, decompositions and calibration of ``benchmarks/cross_level.py`` (default
options; ``spread`` and ``threshold_floor``, calibrated on 35 %). For each level the pool's first
threshold ``P`` (drive Hz) from:

* ``ramp_onset``: the calibrated subject's spikes-only placement (what ``predict-force`` does);
* ``oracle``: the truth's, ``median_k(theta_k - s RTE_k)`` over the decomposed units (their drive
  thresholds and their TRUE eq-1 thresholds): no method can know it, it bounds what a placement
  alone can reach;
* ``drive_line``: the straight line fitted to the common drive over the units' ramp window,
  evaluated at the contraction's onset (right if the excitation ramps linearly from the onset);
* ``spacing``: the decomposed thresholds fitted as ``P + s RTE(i0 + k step)`` (k = 0, 1, ...: the
  units evenly spaced in recruitment order over a stretch of eq 1's exponential distribution;
  three parameters, least squares from a grid of starts);
  ``size_biased`` is included for this one (its units are not evenly spaced).

and the predicted force's NRMSE / plateau error at: the method's P with the scheme's calibrated
F_max (``cal``), the oracle's P with the ``spread`` calibration's F_max (``Fspread``), and each P
with the spread's F_max and ``reconstruction.ramp_down = "mirror"`` (``Fspread_mirror``). Also the
F_max that least squares gives the floor decomposition's 35 % record under the oracle's P and the
mirror (``floor_fmax_at_oracle_N``).
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from scipy.optimize import least_squares

import neuromech as nm
from benchmarks import cross_level as cl
from estimation.subject import calibrate_subject
from neuromech.engine.simulate import simulate
from neuromech.inference.placement import _finish, place_pool, placed_pool, ramp_window
from neuromech.inference.reconstruction import pool_drive
from neuromech.io.atomic import atomic_write_text
from neuromech.model.description import describe
from neuromech.model.recruitment import thresholds


def drive_line_start(pd, onset_s: float) -> float:
    """The common drive's straight line over the units' ramp window, at ``onset_s`` (Hz)."""
    t1, tp = ramp_window(pd)
    d = pd.drive
    m = (d.time_s >= t1) & (d.time_s <= tp) & np.isfinite(d.drive_Hz)
    a, b = np.polyfit(d.time_s[m], d.drive_Hz[m], 1)
    return float(a * onset_s + b)


def spacing_start(pd, rte: np.ndarray) -> float:
    """P of the fit ``theta_(k) = P + s RTE(i0 + k step)`` to the sorted drive thresholds (Hz)."""
    s = pd.gain_Hz_per_percent
    th = np.sort(pd.drive.recruit_Hz)
    k = np.arange(th.size)
    idx = np.arange(rte.size, dtype=float)
    best = None
    for i0 in (0, 50, 100, 150, 200, 250, 300):
        for step in (1, 3, 6, 10):
            r = least_squares(lambda q: th - q[0] - s * np.interp(q[1] + k * q[2], idx, rte),
                              [th[0], i0, step], bounds=([-50, 0, 0.05], [50, rte.size - 1, 40]))
            if best is None or r.cost < best.cost:
                best = r
    return float(best.x[0])


def run(pd, params, P: float, onset: float, t, f) -> dict:
    muscle = nm.Muscle.from_parameters(params)
    pool = placed_pool(pd, _finish(pd, "probe", P, 0.0, onset, 0, []))
    res = simulate(muscle, pool.spikes, describe(params), cl.DURATION_S, output_dt_s=cl.OUTPUT_DT_S)
    s = cl.scores(np.asarray(res.time_s), np.asarray(res.force_N), t, f)
    return {"nrmse_percent": round(s["nrmse_percent"], 2), "plateau_error_percent": round(s["plateau_mean_error_percent"], 1),
            "_y": np.interp(t, np.asarray(res.time_s), np.asarray(res.force_N))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--truth", choices=cl.TRUTHS, default="excitation")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    p = nm.load_preset("tibialis_caillet")
    muscle = nm.Muscle.from_parameters(p)
    v = p["voluntary"]
    rte = thresholds(muscle.n_units, v["a"], v["RR_percent"])
    curve = cl.force_curve(p, muscle) if args.truth == "force" else None
    data = {}
    for L in cl.LEVELS:
        drv = None if curve is None else cl.force_tracking_drive(curve, cl.steady_force(curve, L))
        data[L] = cl.truth(p, muscle, L, drv)
    cals = {}
    for scheme in ("spread", "threshold_floor"):
        idx = cl.select(data[cl.CALIBRATION_LEVEL][0], muscle, scheme, cl.CALIBRATION_LEVEL, rte)
        spikes, t, f = data[cl.CALIBRATION_LEVEL]
        cals[scheme] = calibrate_subject([spikes.unit(int(i)) for i in idx], t, f, p, cl.DURATION_S).params
        print(f"[{scheme}] F_max {cals[scheme]['mechanics']['F_max_N']:.1f} N, d0 "
              f"{cals[scheme]['reconstruction']['drive_offset_Hz']:.2f} Hz", flush=True)
    F_spread = float(cals["spread"]["mechanics"]["F_max_N"])
    out = {"truth": args.truth, "calibrations": {k: {"F_max_N": float(c["mechanics"]["F_max_N"]),
                                                      "drive_offset_Hz": float(c["reconstruction"]["drive_offset_Hz"])}
                                                  for k, c in cals.items()}, "levels": {}}
    for scheme in ("spread", "size_biased", "threshold_floor"):
        params = cals["spread" if scheme == "size_biased" else scheme]
        onset = float(params["reconstruction"]["contraction_onset_s"])
        pf = params.override({"mechanics.F_max_N": F_spread})
        pfm = pf.override({"reconstruction.ramp_down": "mirror"})
        cm = nm.Muscle.from_parameters(params)
        rows = {}
        for L in cl.LEVELS:
            spikes, t, f = data[L]
            idx = cl.select(spikes, muscle, scheme, L, rte)
            trains = [spikes.unit(int(i)) for i in idx]
            pd = pool_drive(trains, cm, params, cl.DURATION_S)
            pdm = pool_drive(trains, cm, pfm, cl.DURATION_S)
            s = pd.gain_Hz_per_percent
            Ps = {"ramp_onset": place_pool(pd, cm, params, cl.DURATION_S).pool_start_Hz,
                  "oracle": float(np.median(pd.drive.recruit_Hz - s * rte[idx[pd.used]])),
                  "drive_line": drive_line_start(pd, onset), "spacing": spacing_start(pd, rte)}
            row = {"P_Hz": {k: round(x, 2) for k, x in Ps.items()},
                   "P_error_Hz": {k: round(x - Ps["oracle"], 2) for k, x in Ps.items() if k != "oracle"}}
            if scheme != "size_biased":
                row["cal"] = {k: run(pd, params, Ps[k], onset, t, f) for k in ("ramp_onset", "oracle")}
                row["Fspread"] = {"oracle": run(pd, pf, Ps["oracle"], onset, t, f)}
                row["Fspread_mirror"] = {k: run(pdm, pfm, x, onset, t, f) for k, x in Ps.items()}
                if scheme == "threshold_floor" and L == cl.CALIBRATION_LEVEL:
                    y = row["Fspread_mirror"]["oracle"]["_y"]
                    out["floor_fmax_at_oracle_N"] = float(F_spread * np.dot(y, f) / np.dot(y, y))
                for grp in ("cal", "Fspread", "Fspread_mirror"):
                    for r in row[grp].values():
                        r.pop("_y")
            rows[f"{L:g}"] = row
            print(scheme, L, json.dumps(row), flush=True)
        out["levels"][scheme] = rows
    out["floor_fmax_at_oracle_N"] = out.get("floor_fmax_at_oracle_N")
    out["wall_s"] = time.perf_counter() - t_start
    out["date"] = time.strftime("%Y-%m-%d")
    out["load_average"] = os.getloadavg()[0]
    print(f"floor F_max by least squares at the oracle P with the mirror, 35 %: {out['floor_fmax_at_oracle_N']:.1f} N "
          f"(spread calibration {F_spread:.1f} N); wall {out['wall_s']:.0f} s")
    if args.out:
        atomic_write_text(args.out, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Predict a real muscle from its decomposed motor units: calibrate -> predict -> validate.

    python examples/real_data_prediction.py [OUT] [DATA]

DATA: the folder of the decomposed recordings (default ../shared/data/decomposed-hdsemg beside
the project). The records' force is in amplifier units: it is written to OUT/TA_35_D_force.csv and
OUT/TA_50_force.csv in N on one common scale (TA_35's plateau, its 95th percentile above the
baseline, = 210 N, and the same N per amplifier unit for TA_50: a nominal scale, not an MVC;
docs/real-data.md). Then, as a user would:

    neuromech calibrate-subject TA_35_D.mat --force TA_35_D_force.csv --muscle tibialis_caillet -o subject.toml
    neuromech predict-force TA_35_H.mat --muscle subject.toml -o predicted_H.csv --plot predicted_H.png
    neuromech predict-force TA_50.mat --muscle subject.toml -o predicted_50.csv
    neuromech predict-force TA_50.mat --muscle subject.toml -o predicted_50_rf.csv --recruitment-force TA_50_force.csv
    neuromech validate-units TA_35_D.mat --muscle subject.toml -o loo.csv --spikes loo_spikes.csv --plot loo.png

and prints each predicted force's NRMSE against the recorded one (eq 29). ~1 min on 2 cores.
"""
import sys
from pathlib import Path

import numpy as np

from neuromech.cli import main as neuromech
from neuromech.metrics import nrmse

from estimation.recording import load_force

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
data = Path(sys.argv[2]) if len(sys.argv) > 2 else Path(__file__).resolve().parents[2] / "shared" / "data" / "decomposed-hdsemg"
out.mkdir(parents=True, exist_ok=True)

# the force in N on one scale: baseline (median of the first 0.5 s) removed, TA_35's 95th percentile = 210 N
def baseline_removed(name):
    r = load_force(data / f"{name}.mat")
    t = np.arange(r.force.size) / r.fsamp_Hz
    return t, r.force - np.median(r.force[t < 0.5])


scale = 210.0 / np.percentile(baseline_removed("TA_35_D")[1], 95)    # N per amplifier unit
forces = {}
for name in ("TA_35_D", "TA_50"):
    t, f = baseline_removed(name)
    forces[name] = (t, scale * f)
    np.savetxt(out / f"{name}_force.csv", np.c_[t, scale * f], delimiter=",", header="time_s,force_N",
               comments="", fmt="%.6f")
force_csv = out / "TA_35_D_force.csv"

steps = [
    ["calibrate-subject", str(data / "TA_35_D.mat"), "--force", str(force_csv), "--muscle", "tibialis_caillet",
     "-o", str(out / "subject.toml"), "--plot", str(out / "calibration.png"), "--quiet"],
    ["predict-force", str(data / "TA_35_H.mat"), "--muscle", str(out / "subject.toml"),
     "-o", str(out / "predicted_H.csv"), "--plot", str(out / "predicted_H.png")],
    ["predict-force", str(data / "TA_50.mat"), "--muscle", str(out / "subject.toml"), "-o", str(out / "predicted_50.csv")],
    ["predict-force", str(data / "TA_50.mat"), "--muscle", str(out / "subject.toml"), "-o", str(out / "predicted_50_rf.csv"),
     "--recruitment-force", str(out / "TA_50_force.csv")],
    ["validate-units", str(data / "TA_35_D.mat"), "--muscle", str(out / "subject.toml"),
     "-o", str(out / "loo.csv"), "--spikes", str(out / "loo_spikes.csv"), "--plot", str(out / "loo.png")],
]
for argv in steps:
    code = neuromech(argv)
    if code:
        raise SystemExit(f"neuromech {argv[0]} exited {code}")

for csv, name, what in (("predicted_H.csv", "TA_35_D", "TA_35_H's 21 units (the other decomposition)"),
                        ("predicted_50.csv", "TA_50", "TA_50's 14 units (another level), spikes only"),
                        ("predicted_50_rf.csv", "TA_50", "TA_50's 14 units, with --recruitment-force")):
    pred = np.genfromtxt(out / csv, delimiter=",", names=True)
    ref = np.interp(pred["time_s"], *forces[name])
    print(f"force predicted from {what}, calibrated on TA_35_D's 32: NRMSE {100 * nrmse(ref, pred['force_N']):.1f} %")

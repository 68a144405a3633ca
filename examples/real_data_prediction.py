"""Predict a real muscle from its decomposed motor units (issue 12): calibrate -> predict -> validate.

    python examples/real_data_prediction.py [OUT] [DATA]

DATA: the folder of the decomposed recordings (default ../shared/data/decomposed-hdsemg beside
the project). The records' force is in arbitrary units: it is written to OUT/TA_35_D_force.csv in N
under a nominal scaling (plateau = 35 % of a 600 N MVC, docs/real-data.md). Then, as a user would:

    neuromech calibrate-subject TA_35_D.mat --force TA_35_D_force.csv --muscle tibialis_caillet -o subject.toml
    neuromech predict-force TA_35_H.mat --muscle subject.toml -o predicted_H.csv --plot predicted_H.png
    neuromech validate-units TA_35_D.mat --muscle subject.toml -o loo.csv --spikes loo_spikes.csv --plot loo.png

and prints the predicted force's NRMSE against the recorded one (eq 29). ~15 s on 2 cores.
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

# the force in N: baseline removed, 95th percentile = 35 % MVC, nominal MVC 600 N
rec = load_force(data / "TA_35_D.mat").to_mvc_percent(plateau_percent=35)
t = np.arange(rec.force.size) / rec.fsamp_Hz
force_csv = out / "TA_35_D_force.csv"
np.savetxt(force_csv, np.c_[t, 6.0 * rec.force], delimiter=",", header="time_s,force_N", comments="", fmt="%.6f")

steps = [
    ["calibrate-subject", str(data / "TA_35_D.mat"), "--force", str(force_csv), "--muscle", "tibialis_caillet",
     "-o", str(out / "subject.toml"), "--plot", str(out / "calibration.png"), "--quiet"],
    ["predict-force", str(data / "TA_35_H.mat"), "--muscle", str(out / "subject.toml"),
     "-o", str(out / "predicted_H.csv"), "--plot", str(out / "predicted_H.png")],
    ["validate-units", str(data / "TA_35_D.mat"), "--muscle", str(out / "subject.toml"),
     "-o", str(out / "loo.csv"), "--spikes", str(out / "loo_spikes.csv"), "--plot", str(out / "loo.png")],
]
for argv in steps:
    code = neuromech(argv)
    if code:
        raise SystemExit(f"neuromech {argv[0]} exited {code}")

pred = np.genfromtxt(out / "predicted_H.csv", delimiter=",", names=True)
ref = np.interp(pred["time_s"], t, 6.0 * rec.force)
print(f"force predicted from TA_35_H's 21 units, calibrated on TA_35_D's 32: NRMSE {100 * nrmse(ref, pred['force_N']):.1f} %")

"""Voluntary contractions at 10-100 % MVC, hill vs twitch model on the same trains (Fig 12-14).

    python examples/voluntary_contractions.py [out_dir] [levels...]   # default ./out, 10 20 ... 100

Each level: 0.5 s rest, 1 s ramp up, 3 s plateau, 1 s ramp down (seed 0). A 500-unit per-unit run
takes about half a second. Writes voluntary_<level>.png per level and prints the plateau numbers.
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import neuromech as nm
from neuromech.metrics import normalise_by_max, nrmse, plateau_stats

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
out.mkdir(parents=True, exist_ok=True)
levels = [float(x) for x in sys.argv[2:]] or [10.0 * k for k in range(1, 11)]

p = nm.load_preset("fusion_M1")
muscle = nm.Muscle.from_parameters(p)
print("level  hill mean/std (N)  twitch mean/std (N)  k_c (N/m)  strain   NRMSE(shape)")
for level in levels:
    drive = nm.Drive.ramp_plateau_ramp(level, 1.0, 3.0, 1.0, onset_s=0.5, rest_after_s=0.5)
    spikes = nm.voluntary_spike_trains(muscle, drive, p, drive.end_s, seed=0)
    hill = nm.simulate(muscle, spikes, p, drive.end_s, dt_s=1e-4, output_dt_s=1e-3)
    tw = nm.simulate_twitch(muscle, spikes, p, drive.end_s, dt_s=1e-3)   # same 1 ms grid
    h, w = plateau_stats(hill, 2.0, 4.5), plateau_stats(tw, 2.0, 4.5)
    k = plateau_stats(hill, 2.0, 4.5, "stiffness_N_per_m").mean
    eps = plateau_stats(hill, 2.0, 4.5, "strain").mean
    shape_err = nrmse(normalise_by_max(tw.force_N), normalise_by_max(hill.force_N))   # eq 29, twitch = reference
    print(f"{level:5.0f}  {h.mean:7.2f} / {h.std:5.2f}    {w.mean:7.2f} / {w.std:5.2f}     "
          f"{k:9.4g}   {eps:.4f}   {100 * shape_err:5.2f} %")
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(tw.time_s, tw.force_N, "C0", lw=0.8, label="twitch")
    ax.plot(hill.time_s, hill.force_N, "C3", lw=0.8, label="hill")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("force (N)")
    ax.set_title(f"M1, {level:g} % MVC")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"voluntary_{level:g}.png", dpi=120)
    plt.close(fig)

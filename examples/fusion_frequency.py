"""Tetani of muscles M1 and M2 at 5, 20, 50 and 100 Hz, every unit recruited (paper Fig 7-9).

    python examples/fusion_frequency.py [out_dir]          # default ./out

The first pulse comes at 1/f; statistics over the last second of 2 s. Writes fusion_frequency.png.
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import neuromech as nm
from neuromech.metrics import plateau_stats, ripple

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
out.mkdir(parents=True, exist_ok=True)

fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
for ax, (name, preset) in zip(axes, (("M1", "fusion_M1"), ("M2", "fusion_M2"))):
    p = nm.load_preset(preset)
    muscle = nm.Muscle.from_parameters(p)
    for f in (5.0, 20.0, 50.0, 100.0):
        train = nm.Train(onset_s=1.0 / f, duration_s=2.0 - 1.0 / f, frequency_Hz=f, intensity_mA=3.15)
        spikes = nm.Stimulation.from_trains([train], p).spike_trains(muscle, p)
        res = nm.simulate(muscle, spikes, p, duration_s=2.0)   # lumped: a handful of groups, fast
        mean, _ = plateau_stats(res, 1.0, 2.0)
        per_type = {t: res.window(1.0, 2.0)[f"force_{t}_N"].mean() for t in nm.TYPES}
        print(f"{name} {f:5.0f} Hz: plateau {mean:6.1f} N, ripple {ripple(res.window(1.0, 2.0).force_N):.3f}, "
              + ", ".join(f"{t} {v:5.1f}" for t, v in per_type.items()))
        ax.plot(res.time_s, res.force_N, lw=0.8, label=f"{f:g} Hz")
    ax.set_title(f"{name} (hill model)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=8)
axes[0].set_ylabel("force (N)")
fig.tight_layout()
fig.savefig(out / "fusion_frequency.png", dpi=120)

"""The fusion protocol with the twitch model (eq 27-28) next to the hill model (paper Fig 10-11).

    python examples/twitch_comparison.py [out_dir]         # default ./out

Both models get the same spike trains. Writes twitch_vs_hill.png.
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import neuromech as nm

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
out.mkdir(parents=True, exist_ok=True)

p = nm.load_preset("fusion_M2")
muscle = nm.Muscle.from_parameters(p)
freqs = (5.0, 20.0, 50.0, 100.0, 200.0)
means = {"hill": [], "twitch": []}
for f in freqs:
    train = nm.Train(onset_s=1.0 / f, duration_s=2.0 - 1.0 / f, frequency_Hz=f, intensity_mA=3.15)
    spikes = nm.Stimulation.from_trains([train], p).spike_trains(muscle, p)
    hill = nm.simulate(muscle, spikes, p, duration_s=2.0)
    tw = nm.simulate_twitch(muscle, spikes, p, duration_s=2.0, dt_s=1e-3)
    means["hill"].append(hill.window(1.0, 2.0).force_N.mean())
    means["twitch"].append(tw.window(1.0, 2.0).force_N.mean())
    print(f"{f:5.0f} Hz: hill {means['hill'][-1]:7.1f} N   twitch {means['twitch'][-1]:7.1f} N")
for m in means:
    print(f"{m}: force ratio 100/50 Hz = {means[m][3] / means[m][2]:.2f}, 200/100 Hz = {means[m][4] / means[m][3]:.2f}")

fig, ax = plt.subplots(figsize=(6, 4))
ax.plot(freqs, means["hill"], "o-C3", label="hill")
ax.plot(freqs, means["twitch"], "o-C0", label="twitch")
ax.axhline(p["mechanics"]["F_max_N"], color="0.5", ls=":", label="F_max")
ax.set_xscale("log")
ax.set_xlabel("stimulation frequency (Hz)")
ax.set_ylabel("plateau mean force (N)")
ax.set_title("M2: the twitch model does not saturate")
ax.legend()
fig.tight_layout()
fig.savefig(out / "twitch_vs_hill.png", dpi=120)

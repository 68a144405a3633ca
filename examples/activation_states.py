"""Activation states alpha/beta/gamma of muscle M1 during a 50 % MVC contraction (eq 6-8, Fig 5).

    python examples/activation_states.py [out_dir]         # default ./out

Writes activation_states.png and activation_50pct.csv (every Result column).
"""
import sys
from pathlib import Path

import neuromech as nm

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
out.mkdir(parents=True, exist_ok=True)

p = nm.load_preset("fusion_M1")
muscle = nm.Muscle.from_parameters(p)
drive = nm.Drive.ramp_plateau_ramp(50.0, ramp_up_s=1.0, plateau_s=3.0, ramp_down_s=1.0, onset_s=0.5,
                                   rest_after_s=0.5)
spikes = nm.voluntary_spike_trains(muscle, drive, p, drive.end_s, seed=0)
res = nm.simulate(muscle, spikes, p, drive.end_s, output_dt_s=1e-3)

plateau = res.window(2.0, 4.5)
for col in ("active_fraction", "relaxing_fraction", "relaxed_fraction"):
    print(f"{col:18s}: plateau mean {plateau[col].mean():.4f}, max over the run {res[col].max():.4f}")
res.to_csv(out / "activation_50pct.csv")
res.plot(out / "activation_states.png", title="M1, 50 % MVC")   # force, k_c, strain, states

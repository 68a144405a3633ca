"""FES design, example 3 of issue 4: free pulse times.

    python examples/ocp_free_timing.py [out_dir] [preset]       # default ./out, fusion_M1

A fixed 20 Hz train of 20 pulses at a constant intensity holds a mean force F over [t0, t1]
(exact model). With 14 pulses (30 % fewer) over the same span, two designs hold the same mean force
per inter-pulse interval over that window at the least charge (objective plateau + 0.02 charge):
the intensities alone (pulses evenly spread), then the intensities and the pulse times (intervals
10-100 ms, warm-started from the first). Prints both, the chosen times, and writes the free-timing
schedule, forces and figure.
"""
import sys
import time
from pathlib import Path

import numpy as np

import neuromech as nm
import ocp

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
out.mkdir(parents=True, exist_ok=True)
preset = sys.argv[2] if len(sys.argv) > 2 else "fusion_M1"
p = nm.load_preset(preset)
muscle = nm.Muscle.from_parameters(p)

T, t0, t1, I0 = 1.0, 0.3, 1.0, 2.0
n_fixed, n_free = 20, 14
ref = nm.Stimulation.from_pulses(np.arange(n_fixed) / 20.0, intensity_mA=np.full(n_fixed, I0), params=p)
res_ref = nm.simulate(muscle, ref.spike_trains(muscle, p), p, T)
level = float(res_ref.window(t0, t1).force_N.mean())
print(f"{preset}: fixed 20 Hz, {n_fixed} pulses at {I0} mA: mean force {level:.2f} N over [{t0}, {t1}] s, "
      f"charge {n_fixed * I0 * 500:.0f} nC")

target = ocp.Target.plateau(level, duration_s=T, rise_s=t0)
span = (n_fixed - 1) / 20.0
objective = {"plateau": {"weight": 1.0, "t0_s": t0, "t1_s": t1, "force_N": level}, "charge": 0.02}
common = dict(objective=objective, pulse_width_us=500.0)
train = ocp.PulseTrain(n_free, (n_free - 1) / span, 0.0)     # the 14 pulses spread over the same span
t = time.perf_counter()
fixed = ocp.StimulationDesign(muscle, p, target, train=train, **common).solve()
print(f"fixed timing ({n_free} pulses, {train.frequency_Hz:.1f} Hz): {fixed.summary()}")
free = ocp.StimulationDesign(muscle, p, target, train=train, decision=["intensity", "timing"],
                             interval_bounds_s=(0.01, 0.1), warm_start=fixed.schedule, **common).solve()
print(f"free timing  ({n_free} pulses): {free.summary()} (wall {time.perf_counter() - t:.1f} s for both)")
for name, r in (("fixed", fixed), ("free", free)):
    ex = r.exact.window(t0, t1).force_N
    obj = sum(v["value"] * v["weight"] for v in r.terms.values())
    print(f"{name:>5}: objective {obj:.5f} (surrogate), exact mean force {ex.mean():.2f} N "
          f"({100 * (ex.mean() / level - 1):+.1f} % of the 20 Hz train's), charge {r.schedule.charge_nC:.0f} nC")
print("free timing, pulse times (s):", np.round(free.schedule.time_s, 4).tolist())
print("intervals (ms):", np.round(1e3 * np.diff(free.schedule.time_s), 1).tolist())
print("intensities (mA):", np.round(free.schedule.intensity_mA, 3).tolist())
free.to_csv(out / "ocp_free_timing_schedule.csv")
free.forces_to_csv(out / "ocp_free_timing_forces.csv")
free.plot(out / "ocp_free_timing.png")

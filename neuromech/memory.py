"""Memory needed by a run, estimated before any work (issue 13, class 6, first step).

Today a run holds every spike (the voluntary generator's (unit, time) pairs, then the simulation's
per-spike filter increments, sorted): measured on this project's machine (fusion_M1, 4000 and
20000 units, 10 s at 50 % MVC: 0.37 and 1.8 million spikes), ~80 bytes per spike to generate the
trains and ~110 more to simulate them. A run whose estimate exceeds what the machine has free is
refused with the estimate and how to shrink it, instead of dying with a MemoryError (or the
kernel's OOM killer) minutes in. Streaming the per-spike work, so that memory grows with the
units and the outputs only, is not done yet.
"""
from __future__ import annotations

from .errors import InputError

#: Measured bytes per spike (see the module doc).
BYTES_PER_SPIKE_GENERATE = 80.0
BYTES_PER_SPIKE_SIMULATE = 110.0
#: Share of the available memory a run may plan to use.
USABLE = 0.8


def available_bytes() -> float | None:
    """``MemAvailable`` of /proc/meminfo (Linux), None where unknown (no check then)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_memory(field: str, n_spikes: float, what: str, shrink: str, simulate: bool = True,
                 generate: bool = False) -> None:
    """One-line InputError naming ``field`` when ``n_spikes`` spikes would need more than
    :data:`USABLE` of the available memory; ``shrink`` says how to make the run smaller."""
    need = n_spikes * ((BYTES_PER_SPIKE_GENERATE if generate else 0.0) + (BYTES_PER_SPIKE_SIMULATE if simulate else 0.0))
    have = available_bytes()
    if have is None or need <= USABLE * have:
        return
    raise InputError(field, f"{what}: ~{n_spikes:.3g} spikes need ~{need / 1e9:.3g} GB, more than "
                     f"{USABLE:.0%} of the {have / 1e9:.3g} GB of memory available", shrink)

"""Limits on recordings and on the work the real-data commands may start, checked before any work
from the inputs alone (docs/robustness.md, "Real-data commands").

Each check raises a one-line :class:`~neuromech.errors.InputError` naming the field and the
allowed range. The sizes are estimates of what the work would hold or take, made from the
recording's discharge times, the pool's size and the requested duration, never from a partial run:

* a recording: its sampling rate in :data:`FSAMP_RANGE_HZ`, and every discharge and force sample
  within :data:`MAX_RECORD_S` of its start (:func:`check_fsamp`, :func:`check_record_span`);
* a reconstructed pool (``predict-force``, ``calibrate-subject``, ``simulate`` with ``input.pool =
  "reconstructed"``): the drive fit's arrays must fit in memory, the pool's trains take at most
  :data:`MAX_POOL_GRID` unit-samples to build, and an upper bound of the pool's spikes must fit in
  memory (:func:`check_pool`);
* ``validate-units``: each of the m units is predicted from the m - 1 others, so its work grows
  with m^2 x the record's grid samples, at most :data:`MAX_LOO_WORK` (:func:`check_leave_one_out`);
* ``calibrate-subject``: pool units x duration at most :data:`MAX_CALIBRATION_WORK`
  (:func:`check_calibration`);
* an openhdemg emgfile: at most :data:`MAX_EMGFILE_BYTES` of JSON, read (decompressed) or
  written (estimated from its samples and units, :func:`check_emgfile_size`).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .errors import InputError, at_most, finite_real

#: Sampling rate of a decomposed EMG recording, Hz: surface HD-EMG amplifiers sample at 1-10 kHz
#: (2048 Hz for the recordings here), intramuscular EMG up to ~100 kHz; below 1 kHz the EMG's
#: band (up to ~500 Hz) is not sampled. Outside it a recording's times are off by orders of
#: magnitude (a sampling period typed for the rate, ms for s).
FSAMP_RANGE_HZ = (1e3, 1e5)
#: Longest recording, s (83 min): the forward model's output at 1 ms stops at
#: ``neuromech.result.MAX_SAMPLES`` = 5e6 samples, and no single contraction lasts longer.
MAX_RECORD_S = 5000.0
#: The drive fit's grid step (``neuromech.reconstruction.GRID_DT_S``, not imported: the CLI checks
#: without importing the reconstruction).
GRID_DT_S = 0.01
#: Bytes per decomposed unit and grid sample of the drive fit: the smoothed rates and their
#: temporaries (float64, ~4 arrays of m x T) and the activity mask.
DRIVE_BYTES_PER_CELL = 40.0
#: Most unit-samples of the reconstructed units' trains: each unit's rate is evaluated over the
#: whole grid (measured ~5e-8 s a unit-sample: 1e9 is ~1 min; the tibialis' 400 units over
#: MAX_RECORD_S are 2e8).
MAX_POOL_GRID = 1e9
#: Drive extrapolation around the decomposed discharges (``reconstruction.FALL_S``): beyond, nothing fires.
FALL_S = 3.0
#: Most work of a leave-one-out validation: units^2 x grid samples (10 ms). Measured ~1e-6 s a
#: unit^2-sample on one core (100 units over 20 s: 19 s): 5e7 is ~1 min (120 units over 34 s, 68
#: over 107 s); TA_35_H (21 units, 34 s) is 1.5e6, GM_30 (27 units, 107 s) 7.8e6.
MAX_LOO_WORK = 5e7
#: Most pool units x seconds of a calibration: each forward run takes ~7 ms a simulated second for
#: the tibialis' 400 units (TA_35_D: 28 runs over 34 s in 4.7-9.6 s), and the fit makes 30-300 of
#: them; 2.4e5 is the 400 units over 600 s (10 min, longer than any calibration contraction).
MAX_CALIBRATION_WORK = 2.4e5
#: Most bytes of an emgfile's JSON once decompressed (512 MiB: a 64-channel RAW_SIGNAL of ~3 min
#: at 2048 Hz, ~18 bytes a value); a gzip that expands past it is refused while it is read, not
#: after. What we write stays below it (:func:`check_emgfile_size`).
MAX_EMGFILE_BYTES = 1 << 29
#: Bytes an emgfile we write takes per sample: 2 per unit in BINARY_MUS_FIRING (``0,``), and the
#: sample's REF_SIGNAL row and index entries (~48).
EMGFILE_BYTES_PER_SAMPLE = 48.0
EMGFILE_BYTES_PER_CELL = 2.0


def check_fsamp(field: str, fs, key: str = "fsamp") -> float:
    """``fs`` (Hz) as a float in :data:`FSAMP_RANGE_HZ`, else a one-line InputError naming ``field``
    (and the file's ``key``: ``fsamp`` of a .mat, ``FSAMP`` of an emgfile)."""
    lo, hi = FSAMP_RANGE_HZ
    allowed = f"[{lo:g}, {hi:g}] Hz (HD-sEMG: ~2048 Hz)"
    if not finite_real(fs):
        raise InputError(field, f"{key} = {str(fs)[:40]} is not a finite number", allowed)
    if not lo <= float(fs) <= hi:
        raise InputError(field, f"{key} = {float(fs):g} Hz", allowed)
    return float(fs)


def check_record_span(field: str, end_s: float, what: str) -> None:
    """``what`` (e.g. "the last discharge") at ``end_s`` s lies within :data:`MAX_RECORD_S`."""
    if not (math.isfinite(end_s) and end_s <= MAX_RECORD_S):
        raise InputError(field, f"{what} at {end_s:.4g} s", f"a record of at most {MAX_RECORD_S:g} s "
                         "(times in s; a wrong fsamp, or ms?)")


def check_duration(field: str, duration_s) -> float:
    """A run's duration (s) of a recording: finite, > 0 and at most :data:`MAX_RECORD_S`."""
    if not (finite_real(duration_s) and 0 < duration_s <= MAX_RECORD_S):
        raise InputError(field, f"{duration_s!r}", f"(0, {MAX_RECORD_S:g}] s")
    return float(duration_s)


def _need_bytes(field: str, need: float, what: str, shrink: str) -> None:
    from .memory import USABLE, available_bytes

    have = available_bytes()
    if have is not None and need > USABLE * have:
        raise InputError(field, f"{what}: ~{need / 1e9:.3g} GB, more than {USABLE:.0%} of the "
                         f"{have / 1e9:.3g} GB of memory available", shrink)


def _usable_trains(trains: Sequence) -> list[np.ndarray]:
    from .reconstruction import MIN_DISCHARGES

    return [np.asarray(a, dtype=float) for a in trains if np.asarray(a).size >= MIN_DISCHARGES]


def check_pool(field: str, trains: Sequence, params, duration_s: float, n_units: int | None = None) -> None:
    """Refuse a pool reconstruction (``neuromech.reconstruction.reconstruct_pool``) of ``trains``
    (discharge times, s) into the pool of ``params`` over ``duration_s`` whose arrays, building
    work or spikes (an upper bound: every reconstructed unit at its peak rate wherever the drive
    is defined) exceed the limits of this module; ``field`` names what to shorten."""
    from .recruitment import peak_rates, thresholds

    if not (finite_real(duration_s) and duration_s > 0):
        return   # the reconstruction's own check names the problem
    used = _usable_trains(trains)
    if not used:
        return
    n = int(n_units) if n_units is not None else _pool_size(params)
    T = max(1.0, float(duration_s) / GRID_DT_S)
    m = len(used)
    _need_bytes(field, DRIVE_BYTES_PER_CELL * m * T, f"the drive fit of {m} units over {duration_s:g} s",
                "a shorter record or fewer decomposed units")
    free = max(n - m, 0)
    if free * T > MAX_POOL_GRID:
        raise InputError(field, f"{free} reconstructed units over {duration_s:g} s are {free * T:.3g} unit-samples "
                         f"of {GRID_DT_S:g} s to build", f"at most {MAX_POOL_GRID:.0e} (a duration <= "
                         f"{at_most(MAX_POOL_GRID / max(free, 1) * GRID_DT_S)} s, or fewer units)")
    v = params["voluntary"]
    rte = thresholds(n, v["a"], v["RR_percent"])
    pfr = np.maximum(peak_rates(rte, v["PFR_1_Hz"], v["PFRD_Hz"]), 0.0)
    lo = min(float(a[0]) for a in used)
    hi = max(float(a[-1]) for a in used)
    span = min(float(duration_s), hi - lo + 2 * FALL_S)
    bound = float(np.sort(pfr)[::-1][:free].sum()) * span + sum(a.size for a in used)
    from .memory import check_memory

    check_memory(field, bound, f"the reconstructed pool of {n} units over {duration_s:g} s (at most)",
                 "a shorter run or fewer units")


def _pool_size(params) -> int:
    from .anatomy import Muscle

    return Muscle.from_parameters(params).n_units


def check_prediction(field: str, trains: Sequence, params, duration_s: float, dt_s: float | None = None,
                     output_dt_s: float = 1e-3) -> None:
    """Every check of a force prediction from ``trains`` before any work: the time grid of the
    forward run (``neuromech.simulate.check_times``: steps and samples) and :func:`check_pool`."""
    from .simulate import check_times

    dt = float(params["simulation"]["dt_s"]) if dt_s is None else dt_s
    check_times(duration_s, dt, output_dt_s)
    check_pool(field, trains, params, duration_s)


def check_leave_one_out(field: str, trains: Sequence, duration_s: float) -> None:
    """Refuse a leave-one-out validation whose work (usable units^2 x grid samples) exceeds
    :data:`MAX_LOO_WORK`, and whose drive fits would not fit in memory."""
    if not (finite_real(duration_s) and duration_s > 0):
        return   # the validation's own checks name the problem
    used = _usable_trains(trains)
    m = len(used)
    T = max(1.0, float(duration_s) / GRID_DT_S)
    work = m * m * T
    if work > MAX_LOO_WORK:
        most = int(math.sqrt(MAX_LOO_WORK / T))
        raise InputError(field, f"{m} units over {duration_s:g} s: {work:.3g} unit^2-samples of leave-one-out work",
                         f"at most {MAX_LOO_WORK:.0e}: <= {most} units over this record, or a shorter "
                         f"--window (<= {at_most(MAX_LOO_WORK / (m * m) * GRID_DT_S)} s for {m} units)")
    _need_bytes(field, DRIVE_BYTES_PER_CELL * m * T, f"the drive fits of {m} units over {duration_s:g} s",
                "a shorter --window")


def check_calibration(field: str, trains: Sequence, params, duration_s: float) -> None:
    """Refuse a calibration (``calibrate-subject``) whose forward runs would take hours: pool units
    x duration at most :data:`MAX_CALIBRATION_WORK` (the fit runs the forward model 30-300 times)."""
    n = _pool_size(params)
    work = n * float(duration_s)
    if work > MAX_CALIBRATION_WORK:
        raise InputError(field, f"a calibration of {n} units over {duration_s:g} s ({work:.3g} unit-s)",
                         f"at most {MAX_CALIBRATION_WORK:.3g} unit-s: <= {at_most(MAX_CALIBRATION_WORK / n)} s "
                         f"for {n} units (one contraction; times in s, not ms)")


def check_emgfile_size(field: str, n_samples: float, n_units: int) -> None:
    """An emgfile of ``n_samples`` samples and ``n_units`` units stays within
    :data:`MAX_EMGFILE_BYTES` (so that :func:`neuromech.emgfile.read_emgfile` reads it back, and
    openhdemg, which holds BINARY_MUS_FIRING as 8 bytes a cell, can load it)."""
    m = max(int(n_units), 1)
    need = float(n_samples) * (EMGFILE_BYTES_PER_SAMPLE + EMGFILE_BYTES_PER_CELL * m)
    if need > MAX_EMGFILE_BYTES:
        most = MAX_EMGFILE_BYTES / (EMGFILE_BYTES_PER_SAMPLE + EMGFILE_BYTES_PER_CELL * m)
        raise InputError(field, f"an emgfile of {n_samples:.4g} samples x {m} units: ~{need / 2**20:.4g} MiB of JSON",
                         f"at most {MAX_EMGFILE_BYTES / 2**20:g} MiB: <= {most:.4g} samples for {m} units "
                         "(a shorter run, or fewer units)")

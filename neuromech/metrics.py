"""Scalar measures of force profiles: NRMSE (eq 29), plateau statistics, ripple and fusion index.

All functions take plain arrays (any unit; the result is in the same unit, or dimensionless where
stated) or a :class:`~neuromech.result.Result` plus a column name. Windows are closed intervals
``[t0_s, t1_s]`` in seconds, as :meth:`Result.window`.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .errors import InputError

__all__ = ["nrmse", "PlateauStats", "plateau_stats", "window_values", "ripple", "fusion_index",
           "normalise_by_max", "is_monotonic"]


def _as_1d(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if a.size == 0:
        raise InputError(name, "empty array", ">= 1 sample")
    if not np.all(np.isfinite(a)):
        raise InputError(name, "NaN or infinite value", "finite values")
    return a


def nrmse(reference, simulated) -> float:
    """Normalised root-mean-square error of eq 29 (dimensionless; x100 for %).

    ``sqrt(mean((reference - simulated)^2)) / (max(reference) - min(reference))``: the RMS error
    is divided by the range of the *reference* (the paper's measured force F-hat), so the result
    is not symmetric in its arguments. Both arrays must have the same length (same time grid).
    Raises :class:`InputError` if the reference is constant (zero range).
    """
    ref = _as_1d(reference, "reference")
    sim = _as_1d(simulated, "simulated")
    if ref.shape != sim.shape:
        raise InputError("simulated", f"{sim.size} samples for a reference of {ref.size}",
                         "the same time grid as the reference")
    span = float(ref.max() - ref.min())
    if span <= 0.0:
        raise InputError("reference", "constant (max - min = 0): NRMSE undefined", "a varying profile")
    return float(np.sqrt(np.mean((ref - sim) ** 2)) / span)


def window_values(data, t0_s: float, t1_s: float, column: str = "force_N") -> np.ndarray:
    """Samples of ``column`` with ``t0_s <= time <= t1_s``.

    ``data``: a Result (``column`` picks the series) or a pair ``(time_s, values)`` of arrays.
    """
    if hasattr(data, "series"):
        t, v = np.asarray(data.series["time_s"]), np.asarray(data.series[column])
    else:
        try:
            t, v = (np.asarray(a, dtype=float) for a in data)
        except (TypeError, ValueError):
            raise InputError("data", "expected a Result or a (time_s, values) pair") from None
        if t.shape != v.shape:
            raise InputError("data", "time_s and values differ in length")
    if not t1_s >= t0_s:
        raise InputError("t1_s", f"{t1_s:g} < t0_s = {t0_s:g}", f">= {t0_s:g}")
    m = (t >= t0_s) & (t <= t1_s)
    if not m.any():
        raise InputError("t0_s", f"no sample in [{t0_s:g}, {t1_s:g}] s",
                         f"a window inside [{t.min():g}, {t.max():g}] s")
    return v[m]


class PlateauStats(NamedTuple):
    """Mean and (population) standard deviation over a window, in the unit of the column."""

    mean: float
    std: float


def plateau_stats(data, t0_s: float, t1_s: float, column: str = "force_N") -> PlateauStats:
    """``(mean, std)`` of ``column`` over ``[t0_s, t1_s]`` (see :func:`window_values`)."""
    v = window_values(data, t0_s, t1_s, column)
    return PlateauStats(float(v.mean()), float(v.std()))


def ripple(values) -> float:
    """Peak-to-peak ripple relative to the mean, ``(max - min) / mean`` (dimensionless).

    0 for a perfectly fused (flat) tetanus; above 1 for separate twitches. NaN if the mean is 0
    (no force at all).
    """
    v = _as_1d(values, "values")
    mean = float(v.mean())
    return float((v.max() - v.min()) / mean) if mean != 0.0 else float("nan")


def fusion_index(values) -> float:
    """Degree of fusion ``1 - (max - min) / max`` in [0, 1] for a non-negative force.

    1 = completely fused (no dip between pulses), 0 = the force falls back to zero between
    pulses. NaN if the force is zero throughout.
    """
    v = _as_1d(values, "values")
    peak = float(v.max())
    return float(1.0 - (peak - v.min()) / peak) if peak > 0.0 else float("nan")


def normalise_by_max(values) -> np.ndarray:
    """``values / max(values)`` (the paper normalises force profiles by their maximum)."""
    v = _as_1d(values, "values")
    peak = float(np.max(np.abs(v)))
    if peak == 0.0:
        raise InputError("values", "all zero: cannot normalise by the maximum", "a non-zero profile")
    return v / peak


def is_monotonic(values, increasing: bool = True, strict: bool = True) -> bool:
    """Whether a sequence rises (or falls) from each element to the next."""
    d = np.diff(np.asarray(values, dtype=float))
    if not increasing:
        d = -d
    return bool(np.all(d > 0) if strict else np.all(d >= 0))

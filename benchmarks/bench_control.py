"""Benchmark of closed-loop FES (NMPC + MHE): ``python -m benchmarks.bench_control``.

    python -m benchmarks.bench_control [--config CONFIG.toml] [--quick] [--out FILE.json] [--set KEY=VALUE ...]

Runs ``neuromech control-fes CONFIG`` as a child process; by default the isometric example
``examples/configs/control_fes_quadriceps.toml`` (60 s
of 5 s on / 5 s off trapezoids at 15 % of the fresh maximum on the 3250-unit quadriceps, plant F_max
15 % lower and fatigue 30 % faster than the controller's model, 5 N noise; the open-loop baseline
designed by design-fes) and reports, from its summary, against these goals:

* tracking: closed-loop NRMSE (eq 29, target vs the plant's noise-free force) <= 5 % and <= half
  the open loop's; the ripple part (``ripple_nrmse``: what no amplitude controller at 50 Hz
  removes) for reference;
* real time: median solve (NMPC + MHE per update, wall) <= 0.15 x the update period, max <= 1 x;
* faults: failed NMPC / MHE solves, the statuses.

A config with a ``[joint]`` section (``--config examples/configs/control_knee_extension.toml``:
the seated knee, 78.2 -> 60 -> 78.2 deg every 6 s for 60 s, the exact model on the skeleton as
the plant) is reported against the joint loop's goals: closed-loop angle RMSE <= 3 deg and <= half
the open loop's, the same real-time goals, the failed solves.

Both report the iteration caps (the solves' only bound: no wall-time limit, so the same config
and seed give the same run), the attempts that ended at a cap and the caps' estimated worst case
against the update period (:func:`ocp.mpc.cap_report`). Also the command's own wall and CPU time
(the plant's simulation and the open-loop design are in it, not in the solve times) and the load
average before and after. ``--quick``: 2 s, no open loop.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path

from benchmarks import run_command

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "examples" / "configs" / "control_fes_quadriceps.toml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(CONFIG), help="the control-fes config (default: the isometric example)")
    ap.add_argument("--quick", action="store_true", help="2 s, no open loop (a smoke test)")
    ap.add_argument("--out", help="write the numbers as JSON")
    ap.add_argument("--csv", help="keep the run's CSV there (to compare runs: same config and seed, same bytes)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="passed to control-fes")
    a = ap.parse_args(argv)
    sets = list(a.set)
    if a.quick:
        sets += ["duration_s=2", "controller.horizon_s=1.0", "open_loop.enabled=false"]
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as d:
        out, summ = Path(d) / "run.csv", Path(d) / "run.json"
        args = [sys.executable, "-m", "neuromech.cli", "control-fes", str(a.config), "-o", str(out), "--summary",
                str(summ)]
        for s in sets:
            args += ["--set", s]
        timing = run_command(args)
        s = json.loads(summ.read_text())
        if a.csv:
            shutil.copyfile(out, a.csv)
    load1 = os.getloadavg()
    if "closed_loop_rmse_deg" in s:
        res = joint_numbers(s, timing, load0, load1, sets, a.config)
    else:
        res = isometric_numbers(s, timing, load0, load1, sets)
    if a.out:
        from neuromech.io.atomic import atomic_write_text

        atomic_write_text(a.out, json.dumps(res, indent=2) + "\n")
    return 0


def _machine() -> str:
    return f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}"


#: The summary's iteration-cap fields (ocp.mpc.cap_report), copied into both benchmarks' JSON.
CAP_KEYS = ("iteration_caps", "nmpc_attempts_at_iteration_cap", "mhe_attempts_at_iteration_cap",
            "nmpc_iteration_time_max_s", "mhe_iteration_time_max_s", "nmpc_iteration_time_median_s",
            "mhe_iteration_time_median_s", "nmpc_iterations_max", "mhe_iterations_max", "worst_case_update_s",
            "worst_case_over_period", "worst_case_median_pace_s", "worst_case_median_pace_over_period")


def _caps_line(s: dict) -> str:
    return (f"  iteration caps {s['iteration_caps']}: attempts at a cap NMPC {s['nmpc_attempts_at_iteration_cap']}, "
            f"MHE {s['mhe_attempts_at_iteration_cap']}; the caps' worst case {1e3 * s['worst_case_update_s']:.0f} ms "
            f"({s['worst_case_over_period']:.2f} x period) at the slowest pace per iteration seen, "
            f"{1e3 * s['worst_case_median_pace_s']:.0f} ms ({s['worst_case_median_pace_over_period']:.2f} x) at the median")


def joint_numbers(s: dict, timing: dict, load0, load1, sets: list, config) -> dict:
    """The joint loop's numbers (its summary's fields) against its goals, printed."""
    period = s["update_period_s"]
    res = {
        "config": str(Path(config).resolve().relative_to(ROOT)) if Path(config).resolve().is_relative_to(ROOT)
        else str(config),
        "machine": _machine(), "load_before": load0, "load_after": load1, "command_wall_s": timing["wall_s"],
        "command_cpu_s": timing["cpu_s"], "peak_MB": timing["peak_MB"], "sets": sets,
        **{k: s.get(k) for k in ("duration_s", "update_period_s", "horizon_s", "n_updates", "n_groups",
                                 "closed_loop_rmse_deg", "open_loop_rmse_deg", "closed_loop_nrmse",
                                 "solve_time_median_s", "solve_time_max_s", "nmpc_time_median_s",
                                 "mhe_time_median_s", "failed_nmpc_solves", "failed_mhe_solves", "solver_statuses",
                                 "theta_final", "s_final", "fatigue_plant_final", "updates_at_max_amplitude",
                                 "plant_time_total_s", "fatigue_history_reruns", "open_loop_design_s",
                                 "open_loop_status") + CAP_KEYS},
        "median_over_period": s["solve_time_median_s"] / period, "max_over_period": s["solve_time_max_s"] / period,
    }
    ol = s.get("open_loop_rmse_deg")
    res["goals"] = {"rmse<=3deg": s["closed_loop_rmse_deg"] <= 3.0,
                    "rmse<=half_open_loop": None if ol is None else s["closed_loop_rmse_deg"] <= 0.5 * ol,
                    "median<=0.15_period": res["median_over_period"] <= 0.15, "max<=period": res["max_over_period"] <= 1.0}
    print(f"closed loop on a joint ({res['config']}; {s['duration_s']:g} s, {s['n_updates']} updates of {period:g} s, "
          f"horizon {s['horizon_s']:g} s) on {res['machine']}, load {load0[0]:.2f} -> {load1[0]:.2f}")
    print(f"  angle RMSE closed {s['closed_loop_rmse_deg']:.2f} deg, open {'-' if ol is None else f'{ol:.2f} deg'}")
    print(f"  solve median {1e3 * s['solve_time_median_s']:.1f} ms ({res['median_over_period']:.3f} x period; NMPC "
          f"{1e3 * s['nmpc_time_median_s']:.1f} ms, MHE {1e3 * s['mhe_time_median_s']:.1f} ms), max "
          f"{1e3 * s['solve_time_max_s']:.1f} ms ({res['max_over_period']:.3f} x period)")
    print(f"  failed solves: NMPC {s['failed_nmpc_solves']}, MHE {s['failed_mhe_solves']}; statuses {s['solver_statuses']}")
    print(_caps_line(s))
    print(f"  estimates: theta {s['theta_final']:.3f}, s {s['s_final']:.3f}; plant capacity lost "
          f"{s['fatigue_plant_final']:.3f}; the plant's re-runs {s['plant_time_total_s']:.0f} s")
    print(f"  command wall {timing['wall_s']:.1f} s, CPU {timing['cpu_s']:.1f} s, peak {timing['peak_MB']:.0f} MB; goals {res['goals']}")
    return res


def isometric_numbers(s: dict, timing: dict, load0, load1, sets: list) -> dict:
    """The isometric loop's numbers against its goals, printed."""
    period = s["update_period_s"]
    res = {
        "machine": _machine(),
        "load_before": load0, "load_after": load1, "command_wall_s": timing["wall_s"], "command_cpu_s": timing["cpu_s"],
        "peak_MB": timing["peak_MB"], "sets": sets,
        **{k: s[k] for k in ("duration_s", "update_period_s", "horizon_s", "n_updates", "closed_loop_nrmse",
                             "open_loop_nrmse", "ripple_nrmse", "solve_time_median_s", "solve_time_max_s",
                             "nmpc_time_median_s", "mhe_time_median_s", "failed_nmpc_solves", "failed_mhe_solves",
                             "solver_statuses", "theta_final", "s_final", "fatigue_plant_final",
                             "fatigue_estimated_final", "updates_at_max_amplitude")},
        "fatigue_history_reruns": s.get("fatigue_history_reruns"),
        "open_loop_design_s": s.get("open_loop_design_s"),
        **{k: s.get(k) for k in CAP_KEYS},
        "median_over_period": s["solve_time_median_s"] / period, "max_over_period": s["solve_time_max_s"] / period,
    }
    ol = s.get("open_loop_nrmse")
    res["goals"] = {"nrmse<=5%": s["closed_loop_nrmse"] <= 0.05,
                    "nrmse<=half_open_loop": None if ol is None else s["closed_loop_nrmse"] <= 0.5 * ol,
                    "median<=0.15_period": res["median_over_period"] <= 0.15, "max<=period": res["max_over_period"] <= 1.0}
    print(f"closed loop ({s['duration_s']:g} s, {s['n_updates']} updates of {period:g} s, horizon {s['horizon_s']:g} s) "
          f"on {res['machine']}, load {load0[0]:.2f} -> {load1[0]:.2f}")
    print(f"  NRMSE closed {100 * s['closed_loop_nrmse']:.2f} %, open "
          f"{'-' if ol is None else f'{100 * ol:.2f} %'}, ripple part {100 * s['ripple_nrmse']:.2f} %")
    print(f"  solve median {1e3 * s['solve_time_median_s']:.1f} ms ({res['median_over_period']:.3f} x period; NMPC "
          f"{1e3 * s['nmpc_time_median_s']:.1f} ms, MHE {1e3 * s['mhe_time_median_s']:.1f} ms), max "
          f"{1e3 * s['solve_time_max_s']:.1f} ms ({res['max_over_period']:.3f} x period)")
    print(f"  failed solves: NMPC {s['failed_nmpc_solves']}, MHE {s['failed_mhe_solves']}; statuses {s['solver_statuses']}")
    print(_caps_line(s))
    print(f"  estimates: theta {s['theta_final']:.3f} (plant 0.85), s {s['s_final']:.3f} (plant 1.3); capacity lost "
          f"plant {s['fatigue_plant_final']:.3f}, estimated {s['fatigue_estimated_final']:.3f}")
    print(f"  command wall {timing['wall_s']:.1f} s, CPU {timing['cpu_s']:.1f} s, peak {timing['peak_MB']:.0f} MB; goals {res['goals']}")
    return res


if __name__ == "__main__":
    sys.exit(main())

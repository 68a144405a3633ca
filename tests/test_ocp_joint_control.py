"""Closed-loop FES on a joint (ocp.joint_control, `neuromech control-fes` with a [joint] section):
the MHE + NMPC loop on the exact model on a skeleton tracks an angle target under a mismatch
(F_max, fatigue rate) and noise on the measured angle, better than the repeated open-loop
schedule; the outputs are written together; bad input is one line before any work (an angle
outside the joint's range: exit 2; a target out of reach: a warning with the best reachable
angle). The pendulum skeleton needs no biorbd; the knee test is marked ``extras``."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from neuromech.cli import main
from ocp.mpc import FALLBACK_MAX_ITER

CONFIG = """description = "pendulum knee, closed loop"
preset = "quadriceps"
duration_s = 6.0
[fatigue]
enabled = true
[joint]
model = "pendulum"
q0_deg = [0.0]
[joint.muscles.quadriceps]
rest_deg = [0.0]
[plant]
F_max_scale = 0.85
fatigue_rate_scale = 1.3
noise_std_deg = 1.0
seed = 1
[target]
shape = "ramp_hold_return"
angle_deg = 20.0
onset_s = 0.2
ramp_s = 0.5
hold_s = 1.0
return_s = 0.5
duration_s = 3.0
repeat = true
[stimulation]
frequency_Hz = 30.0
[controller]
update_period_s = 0.5
horizon_s = 1.5
step_s = 0.1
window_s = 3.0
sub_steps = 5
max_groups = 20
"""


def test_the_closed_loop_on_the_pendulum_tracks_and_beats_the_open_loop(tmp_path, capsys):
    cfg = tmp_path / "pend.toml"
    cfg.write_text(CONFIG)
    out, summ = tmp_path / "run.csv", tmp_path / "run.json"
    assert main(["control-fes", str(cfg), "-o", str(out), "--summary", str(summ), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "closed-loop angle RMSE" in err
    head = out.read_text().splitlines()[0].split(",")
    assert head[:3] == ["time_s", "q_target_knee_rad", "q_knee_rad"]
    d = json.loads(summ.read_text())
    for k in ("update_period_s", "solve_time_median_s", "solve_time_max_s", "open_loop_rmse_deg",
              "closed_loop_rmse_deg", "failed_nmpc_solves", "failed_mhe_solves"):
        assert k in d
    assert d["n_updates"] == 12
    assert d["closed_loop_rmse_deg"] < 3.5
    assert d["closed_loop_rmse_deg"] < d["open_loop_rmse_deg"]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[0] == 6000
    assert np.degrees(data[:, 2]).max() > 15.0           # the limb moves


def test_two_runs_give_the_same_bytes_even_through_the_ipopt_fallback(tmp_path):
    """Same config and seed, same CSV bit for bit: the solves are bounded by iteration caps only
    (no wall-time limit). sqpmethod allowed 2 iterations, so most solves go on to the IPOPT
    fallback, some to its cap too; the run's summary counts them."""
    cfg = tmp_path / "short.toml"
    cfg.write_text(CONFIG.replace("duration_s = 6.0", "duration_s = 2.0", 1)
                   .replace("[controller]", "[open_loop]\nenabled = false\n[controller]")
                   .replace("max_groups = 20", "max_groups = 20\nmax_iter = 2"))
    runs = []
    for name in ("a", "b"):
        out, summ = tmp_path / f"{name}.csv", tmp_path / f"{name}.json"
        assert main(["control-fes", str(cfg), "-o", str(out), "--summary", str(summ), "--quiet"]) == 0
        runs.append((out.read_bytes(), json.loads(summ.read_text())))
    (a, sa), (b, sb) = runs
    assert a == b
    assert sa["nmpc_attempts_at_iteration_cap"] > 0 and sa["iteration_caps"]["nmpc"] == {"sqp": 2, "ipopt": FALLBACK_MAX_ITER}
    assert any("(ipopt)" in k for k in sa["solver_statuses"])
    for k in ("solver_statuses", "failed_nmpc_solves", "failed_mhe_solves", "closed_loop_rmse_deg",
              "nmpc_attempts_at_iteration_cap", "mhe_attempts_at_iteration_cap", "theta_final", "s_final"):
        assert sa[k] == sb[k], k
    assert sa["worst_case_update_s"] > 0 and "Maximum_WallTime_Exceeded" not in json.dumps(sa)


def test_an_added_load_on_the_plant_only_weighs_on_the_limb():
    from neuromech.model.skeleton import pendulum

    from ocp.joint_control import loaded_skeleton

    sk = pendulum(q_range_rad=(-math.pi / 2, math.pi / 2))
    heavy = loaded_skeleton(sk, 0.2)
    for q in (0.2, 0.7):
        a0 = float(sk.forward_dynamics(q, 0.0, 0.0))
        assert math.isclose(float(heavy.forward_dynamics(q, 0.0, 0.0)), 1.2 * a0, rel_tol=1e-9)
    assert loaded_skeleton(sk, 0.0) is sk


def test_a_target_outside_the_range_is_one_line_exit_2(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(CONFIG.replace("angle_deg = 20.0", "angle_deg = 120.0"))
    assert main(["control-fes", str(cfg), "-o", str(tmp_path / "r.csv"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "outside the knee's range" in err[0]
    assert not (tmp_path / "r.csv").exists()


def test_an_unreachable_target_is_said_with_the_best_reachable_angle(tmp_path, capsys):
    cfg = tmp_path / "far.toml"
    cfg.write_text(CONFIG.replace("angle_deg = 20.0", "angle_deg = 85.0").replace("duration_s = 6.0", "duration_s = 1.0")
                   .replace("[controller]", "[open_loop]\nenabled = false\n[controller]").replace(
                       "horizon_s = 1.5", "horizon_s = 1.0").replace("window_s = 3.0", "window_s = 1.0"))
    assert main(["control-fes", str(cfg), "-o", str(tmp_path / "r.csv"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "out of reach" in err and "at most" in err


@pytest.mark.extras
def test_the_knee_example_config_builds():
    pytest.importorskip("biorbd_casadi")
    from pathlib import Path

    from ocp.control_cli import closed_loop_from_config

    root = Path(__file__).resolve().parents[1]
    loop, ol = closed_loop_from_config(root / "examples/configs/control_knee_extension.toml",
                                       ["duration_s=6.0", "open_loop.enabled=false"])
    assert loop.plant.joint == "knee" and ol["period_s"] == 6.0
    assert math.isclose(loop.settings.update_period_s, 0.5)
    res = loop.run()
    assert res.summary["closed_loop_rmse_deg"] < 3.0


@pytest.mark.extras
def test_the_elbow_example_with_its_silent_triceps_tracks_one_flexion():
    """The elbow example (biceps stimulated, triceps input = "none" on the plant), one 6 s
    repetition with 100 biceps units; a plan resting at 0 mA is not the NMPC's starting point
    when the target needs force (below the recruitment threshold the Gauss-Newton solve cannot
    leave it)."""
    pytest.importorskip("biorbd_casadi")
    from pathlib import Path

    from ocp.control_cli import closed_loop_from_config

    root = Path(__file__).resolve().parents[1]
    loop, ol = closed_loop_from_config(root / "examples/configs/control_elbow_flexion.toml",
                                       ["duration_s=6.0", "open_loop.enabled=false", "parameters.anatomy.n_units=100"])
    assert loop.plant.joint == "elbow" and [m.name for m in loop.plant.silent] == ["triceps"]
    k_hold = int(round(2.0 / loop.settings.step_s))               # the hold: 1.25-2.75 s
    g = loop.guess(k_hold, np.zeros(loop.H))
    assert np.all(g[:5] > 1.0)                                    # mA: the feed-forward, not the dead zone
    res = loop.run()
    assert res.summary["closed_loop_rmse_deg"] < 3.0
    q = np.degrees(res.table()["q_elbow_rad"])
    assert 65.0 < q.max() < 85.0                                  # the flexion to 70 deg happened


@pytest.mark.extras
def test_the_elbow_config_with_two_stimulated_muscles_is_one_line_exit_2(tmp_path, capsys):
    pytest.importorskip("biorbd_casadi")
    from pathlib import Path

    cfg = Path(__file__).resolve().parents[1] / "examples/configs/control_elbow_flexion.toml"
    head, tri = cfg.read_text().split("[joint.muscles.triceps]")
    text = head + "[joint.muscles.triceps]" + "\n".join(x for x in tri.splitlines()
                                                        if not x.startswith(("preset", "input")))
    bad = tmp_path / "c.toml"
    bad.write_text(text)
    assert main(["control-fes", str(bad), "-o", str(tmp_path / "r.csv"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2 stimulated muscles" in err[0]
    assert not (tmp_path / "r.csv").exists()

"""FES design on a joint (ocp.joint_design, `neuromech design-fes` with a [joint] section): the
joint surrogate follows the exact model on the skeleton, a design tracks an angle target and its
exact re-simulation stays within a bound, the outputs are written together, and bad input is one
line before any work (an angle outside the joint's range: exit 2; a target out of reach: a
warning and the best reachable angle; a failed solve: IPOPT's status, exit 1). The pendulum
skeleton needs no biorbd; the knee tests are marked ``extras`` (the joint extra)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import neuromech as nm
import ocp
from neuromech.cli import main
from neuromech.errors import NeuromechWarning
from neuromech.engine.joint import JointMuscle, simulate_joint
from neuromech.model.skeleton import pendulum
from ocp.joint_design import DesignMuscle, JointDesign, JointTarget
from ocp.model import JointSurrogate, Surrogate
from ocp.options import SolverOptions

CONFIG = """description = "pendulum knee: raise 20 deg and back"
preset = "quadriceps"
[joint]
model = "pendulum"
q0_deg = [0.0]
[joint.muscles.quadriceps]
rest_deg = [0.0]
[target]
shape = "ramp_hold_return"
angle_deg = 20.0
onset_s = 0.1
ramp_s = 0.4
hold_s = 0.4
return_s = 0.4
duration_s = 1.4
[pulses]
n_pulses = 41
frequency_Hz = 30.0
pulse_width_us = 250.0
[objective]
tracking = 1.0
smoothness = 1e-2
"""

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def quad():
    p = nm.load_preset("quadriceps")
    return p, nm.Muscle.from_parameters(p)


def test_the_joint_surrogate_follows_the_exact_model_on_the_pendulum(quad):
    p, m = quad
    sk = pendulum(q_range_rad=(-math.pi / 2, math.pi / 2))
    so = SolverOptions(dt_s=3e-3).surrogate_options(p, "F_e")
    js = JointSurrogate(sk, [(Surrogate(m, p, options=so), 0, (0.0,))])
    times = 0.1 + np.arange(30) / 30.0
    mA = np.linspace(1.2, 1.8, 30)
    pred = js.simulate(times, (mA / 3.15)[:, None], 1.5, [0.0], so.dt_max_s)
    sp = ocp.Schedule(times, mA, np.full(30, 250.0)).stimulation("intensity", p).spike_trains(m, p)
    ex = simulate_joint(sk, [JointMuscle("quadriceps", m, p, sp, (0.0,))], 1.5, [0.0], output_dt_s=1e-3)
    q_e = np.degrees(ex["q_knee_rad"])
    q_p = np.degrees(np.interp(ex.time_s, pred.time_s, pred.q_rad[:, 0]))
    assert q_e.max() > 10.0                                   # the limb moves
    assert np.sqrt(np.mean((q_e - q_p) ** 2)) < 0.05 * np.ptp(q_e)


def test_a_design_on_the_pendulum_tracks_and_its_exact_resimulation_is_close(tmp_path, capsys):
    cfg = tmp_path / "pend.toml"
    cfg.write_text(CONFIG)
    out, traj = tmp_path / "s.csv", tmp_path / "traj.csv"
    assert main(["design-fes", str(cfg), "-o", str(out), "--trajectory", str(traj)]) == 0
    err = capsys.readouterr().err
    assert "knee angle RMSE vs target" in err
    head = traj.read_text().splitlines()[0]
    assert head == "time_s,q_target_knee_rad,q_knee_rad"
    t, q_t, q = np.genfromtxt(traj, delimiter=",", skip_header=1, filling_values=np.nan).T
    inside = ~np.isnan(q_t)
    rmse_deg = math.degrees(np.sqrt(np.mean((q[inside] - q_t[inside]) ** 2)))
    assert rmse_deg < 1.5                                      # measured 0.61 deg on a 20 deg movement
    assert out.read_text().splitlines()[0] == "time_s,intensity_mA,pulse_width_us"
    side = json.loads(traj.with_suffix(".json").read_text())
    assert abs(side["design"]["rmse_exact_deg"] - rmse_deg) < 0.05
    assert (tmp_path / "s.png").stat().st_size > 0


def test_the_fatigue_term_trades_tracking_for_less_recruited_fibre_time(tmp_path, capsys):
    """objective.fibre_time (the fatigue proxy) on a joint: weighted, the design recruits less
    fibre-time than the tracking-only design, and tracks a little worse; both terms are reported."""
    runs = {}
    for w in (0.0, 0.3):
        cfg = tmp_path / f"pend{w}.toml"
        cfg.write_text(CONFIG.replace("smoothness = 1e-2", f"smoothness = 1e-2\nfibre_time = {w}"))
        out = tmp_path / f"s{w}.csv"
        assert main(["design-fes", str(cfg), "-o", str(out), "--trajectory", str(tmp_path / f"t{w}.csv")]) == 0
        runs[w] = json.loads((tmp_path / f"t{w}.json").read_text())["design"]
    capsys.readouterr()
    lo, hi = runs[0.0]["terms"], runs[0.3]["terms"]
    assert hi["fibre_time"]["value"] < 0.9 * lo["fibre_time"]["value"], (lo, hi)
    assert hi["tracking"]["value"] > lo["tracking"]["value"]


@pytest.mark.parametrize("edit, field, code", [
    (("angle_deg = 20.0", "angle_deg = 95.0"), "target", 2),                     # outside [-90, 90] deg
    (("q0_deg = [0.0]", "q0_deg = [100.0]"), "joint.q0_deg", 2),
    (('shape = "ramp_hold_return"', 'shape = "sine"'), "target.shape", 2),
    (("[joint.muscles.quadriceps]", "[joint.muscles.quadriceps]\ninput = \"train\""), "joint.muscles.quadriceps.input", 2),
    (("n_pulses = 41", "n_pulses = 43"), "pulses", 2),                            # after the horizon
    (("smoothness = 1e-2", "smoothness = 1e-2\nplateau = 1.0"), "objective.plateau", 2),
])
def test_bad_joint_design_input_is_one_line_and_writes_nothing(tmp_path, capsys, edit, field, code):
    cfg = tmp_path / "pend.toml"
    cfg.write_text(CONFIG.replace(*edit))
    out = tmp_path / "s.csv"
    assert main(["design-fes", str(cfg), "-o", str(out)]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"error: {field}" in err[0], err
    assert not out.exists() and not (tmp_path / "s_trajectory.csv").exists()


def test_a_failed_solve_names_ipopts_status_and_writes_nothing(tmp_path, capsys):
    cfg = tmp_path / "pend.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "s.csv"
    assert main(["design-fes", str(cfg), "-o", str(out), "--set", "solver.max_iter=1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Maximum_Iterations_Exceeded" in err[0]
    assert not out.exists()


def test_a_target_out_of_reach_is_said_with_the_best_reachable_angle(quad):
    p, m = quad
    sk = pendulum(q_range_rad=(-math.pi / 2, math.pi / 2))
    tg = JointTarget.ramp_hold_return(0.0, math.radians(80.0), 0.4, 0.4, 0.4, 0.1, 1.4)
    with pytest.warns(NeuromechWarning, match=r"80.0 deg is out of reach: .* at most \d+\.\d deg"):
        d = JointDesign(sk, [DesignMuscle("quadriceps", "quadriceps", m, p, (0.0,))], tg, [0.0],
                        train=ocp.PulseTrain(41, 30.0, 0.0), pulse_width_us=250.0)
    assert not d.reach["reachable"] and 20.0 < d.reach["best_hi_deg"] < 80.0
    # the reachable 20 deg target is not flagged
    tg20 = JointTarget.ramp_hold_return(0.0, math.radians(20.0), 0.4, 0.4, 0.4, 0.1, 1.4)
    d20 = JointDesign(sk, [DesignMuscle("quadriceps", "quadriceps", m, p, (0.0,))], tg20, [0.0],
                      train=ocp.PulseTrain(41, 30.0, 0.0), pulse_width_us=250.0)
    assert d20.reach["reachable"]


def test_trajectory_is_only_for_a_joint_config(tmp_path, capsys):
    out = tmp_path / "s.csv"
    code = main(["design-fes", str(ROOT / "examples" / "configs" / "design_fes_quadriceps.toml"), "-o", str(out), "--trajectory",
                 str(tmp_path / "t.csv")])
    assert code == 2 and "--trajectory" in capsys.readouterr().err


@pytest.mark.extras
def test_the_knee_example_meets_its_target(tmp_path, capsys):
    pytest.importorskip("biorbd_casadi")
    out, traj = tmp_path / "schedule.csv", tmp_path / "traj.csv"
    assert main(["design-fes", "examples/configs/design_knee_extension.toml", "-o", str(out),
                 "--trajectory", str(traj)]) == 0
    side = json.loads(traj.with_suffix(".json").read_text())["design"]
    assert side["reach"]["reachable"]
    assert side["rmse_exact_deg"] <= 3.0                       # the target; measured 0.35 deg
    assert side["model_gap_deg"] < 1.5
    assert traj.read_text().splitlines()[0] == "time_s,q_target_knee_rad,q_knee_rad"

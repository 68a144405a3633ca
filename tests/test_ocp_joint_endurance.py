"""Endurance on a joint (ocp.joint_endurance, `neuromech design-endurance` with a [joint] section):
on the analytic pendulum with a reduced fatiguing muscle, the designed schedule, re-simulated here
with neuromech.simulate_joint directly, reaches the target angle for more repetitions than every
constant baseline; the outputs are written together; bad input (a target outside the joint's
range, or beyond what the fresh muscle holds) is one line, exit 2, before any solve; a failed
solve is IPOPT's status, exit 1, nothing written. The knee test is marked ``extras`` (the joint
extra)."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import neuromech as nm
from neuromech.cli import main
from neuromech.engine.joint import JointMuscle, simulate_joint
from neuromech.errors import InputError
from neuromech.model.skeleton import pendulum
from ocp.contraction import Protocol
from ocp.joint_design import DesignMuscle
from ocp.joint_endurance import JointEnduranceDesign

SMALL = {"fatigue.enabled": True,
         "anatomy.submuscles": [{"name": "Q", "n_units": 120, "mean_innervation_ratio": 1000.0}]}
PROTOCOL = Protocol(on_s=2.0, off_s=2.0, settle_s=0.5)
ANGLE_DEG = 42.0
ISO = dict(n_max=20, correction_rounds=1, frequency_bounds_Hz=(20.0, 80.0), frequency_step_Hz=15.0, max_groups=40)

# the config's pendulum is undamped (it rings through the rests): the command's outputs are tested
# on it, the design's gain on the damped pendulum above
CONFIG = """description = "pendulum: repeated raises to 35 deg"
preset = "quadriceps"
[parameters]
anatomy.submuscles = [{ name = "Q", n_units = 120, mean_innervation_ratio = 1000.0 }]
[fatigue]
enabled = true
[joint]
model = "pendulum"
q0_deg = [0.0]
[joint.muscles.quadriceps]
rest_deg = [0.0]
[protocol]
on_s = 2.0
off_s = 2.0
settle_s = 0.5
ramp_s = 0.5
[target]
angle_deg = 35.0
tolerance_deg = 2.0
reference_frequency_Hz = 30.0
[decision]
n_max = 8
[bounds]
intensity_mA = [0.0, 2.6]
frequency_Hz = [20.0, 80.0]
[solver]
frequency_step_Hz = 15.0
max_groups = 40
[baseline]
grid = 2
frequencies_Hz = [50.0]
"""


def _small():
    p = nm.load_preset("quadriceps").override(SMALL)
    return p, nm.Muscle.from_parameters(p)


def _design(angle_deg: float, **kw) -> JointEnduranceDesign:
    p, m = _small()
    sk = pendulum(q_range_rad=(-math.pi / 2, math.pi / 2), damping_N_m_s_per_rad=0.5)
    return JointEnduranceDesign(sk, DesignMuscle("quadriceps", "quadriceps", m, p, (0.0,)), math.radians(angle_deg),
                                0.0, PROTOCOL, tolerance_deg=2.0, reference_frequency_Hz=30.0, baseline_grid=2,
                                baseline_frequencies_Hz=(50.0,), **ISO, **kw)


@pytest.fixture(scope="module")
def solved():
    d = _design(ANGLE_DEG)
    return d, d.solve()


def test_the_design_reaches_the_angle_more_often_than_every_constant_baseline(solved, tmp_path):
    d, res = solved
    assert res.isometric.solves and all(s.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
                                        for s in res.isometric.solves if s.hold_ratio >= 1.0)
    best = max(r.held for r, _ in res.baselines.values())
    assert res.designed.held > best >= 1
    # the schedule CSV, re-simulated here with neuromech directly (ramped trains), gives the same angles
    res.to_csv(tmp_path / "s.csv")
    rows = list(csv.DictReader(open(tmp_path / "s.csv")))
    amps = np.array([float(r["intensity_mA"]) for r in rows])
    freqs = np.array([float(r["frequency_Hz"]) for r in rows])
    dm = d.muscle
    sp = d.stimulation(amps, freqs).spike_trains(dm.muscle, dm.params)
    n = len(rows)
    run = simulate_joint(d.skeleton, [JointMuscle("quadriceps", dm.muscle, dm.params, sp, (0.0,))],
                         (n - 1) * PROTOCOL.period_s + PROTOCOL.on_s + 0.01, [0.0], output_dt_s=1e-3)
    q = np.degrees(run["q_knee_rad"])
    mean = [q[(run.time_s >= j * 4.0 + 0.5 - 1e-9) & (run.time_s <= j * 4.0 + 2.0 + 1e-9)].mean() for j in range(n)]
    np.testing.assert_allclose(mean, np.degrees(res.designed.mean_angle_rad), atol=1e-6)
    held = next((j for j, v in enumerate(mean) if v < ANGLE_DEG - 2.0), n)
    assert held == res.designed.held
    # the static holding force (the holding torque over the moment arm) and the isometric stage's
    # target: the isometric plateau of the lowest constant baseline's first repetition, plus the margin
    assert res.holding_force_N == pytest.approx(3.5 * 9.81 * 0.25 * math.sin(math.radians(ANGLE_DEG)) / 0.04)
    low = res.baselines["lowest_constant"][0]
    assert res.target_force_N == pytest.approx(d.calibrated_force_N(low) * 1.02)


def test_the_command_writes_the_schedule_angles_and_summary(tmp_path, capsys):
    cfg = tmp_path / "e.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "e.csv"
    assert main(["design-endurance", str(cfg), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "repetitions to 35.0 deg" in err
    s = json.loads((tmp_path / "e_summary.json").read_text())
    assert s["held_designed_exact_joint"] >= 1 and set(s["held_baselines_exact_joint"]) == {
        "lowest_constant", "best_constant_amplitude", "best_constant_frequency"}
    assert s["solves"] and all("status" in v for v in s["solves"])
    angles = list(csv.DictReader(open(tmp_path / "e_angles.csv")))
    assert list(angles[0]) == ["repetition", "onset_s", "target_knee_deg", "mean_knee_deg", "reached"]
    assert sum(int(r["reached"]) for r in angles) == s["held_designed_exact_joint"]
    assert s["repetitions_designed_isometric"] + s["repetitions_appended_on_joint"] == len(angles)
    rows = out.read_text().splitlines()
    assert rows[0] == "contraction,onset_s,duration_s,frequency_Hz,intensity_mA" and len(rows) == len(angles) + 1
    assert max(float(r.split(",")[4]) for r in rows[1:]) <= 2.6 + 1e-9


@pytest.mark.parametrize("angle, what", [(100.0, "range"), (80.0, "hold at most")])
def test_a_target_out_of_range_or_out_of_reach_is_refused_before_any_solve(tmp_path, capsys, angle, what):
    cfg = tmp_path / "e.toml"
    cfg.write_text(CONFIG.replace("angle_deg = 35.0", f"angle_deg = {angle}"))
    assert main(["design-endurance", str(cfg), "-o", str(tmp_path / "e.csv")]) == 2
    err = capsys.readouterr().err
    assert "target.angle_deg" in err and what in err
    assert not (tmp_path / "e.csv").exists() and not (tmp_path / "e_summary.json").exists()
    with pytest.raises(InputError, match="ramp_s"):
        _design(35.0, ramp_s=1.0)          # longer than settle_s


@pytest.mark.extras
def test_the_knee_reach_check_and_one_repetition_on_the_exact_model():
    pytest.importorskip("biorbd_casadi")
    from neuromech.model.biomod import load_skeleton

    p = nm.load_preset("quadriceps_human").override({"fatigue.enabled": True})
    m = nm.Muscle.from_parameters(p)
    sk = load_skeleton("knee")
    dm = DesignMuscle("quadriceps", "quadriceps", m, p, (math.radians(60.0),))
    with pytest.raises(InputError, match="hold at most"):
        JointEnduranceDesign(sk, dm, math.radians(15.0), math.radians(78.2), Protocol(5.0, 5.0, 1.0))
    d = JointEnduranceDesign(sk, dm, math.radians(40.0), math.radians(78.2), Protocol(5.0, 5.0, 1.0))
    assert d.holding_torque_N_m < 0 and d.moment_arm_m < 0 < d.holding_force_N
    run = d.on_joint([3.15], [30.0])        # fresh, maximal, ramped: extends past 40 deg, in range
    assert run.out_of_range is None and run.held == 1
    assert math.degrees(run.mean_angle_rad[0]) < 40.0


def test_a_failed_solve_is_ipopts_status_exit_1_and_nothing_written(tmp_path, capsys):
    cfg = tmp_path / "e.toml"
    cfg.write_text(CONFIG)
    out = tmp_path / "e.csv"
    assert main(["design-endurance", str(cfg), "-o", str(out), "--set", "solver.max_iter=1",
                 "--set", "solver.correction_rounds=0"]) == 1
    err = capsys.readouterr().err
    assert "Maximum_Iterations_Exceeded" in err
    assert not out.exists() and not (tmp_path / "e_summary.json").exists() and not (tmp_path / "e_angles.csv").exists()


@pytest.mark.extras
def test_the_elbow_example_with_its_silent_triceps_outlasts_the_constant_schedules():
    """The elbow example's config (biceps designed, triceps input = "none"), shortened: 100 biceps
    units, 3 s up / 3 s rest, at most 6 repetitions, a 6-point baseline grid, a coarser isometric
    stage (20 groups, 15 Hz table steps, one correction round); ~13 s at load 6 on 2 cores."""
    pytest.importorskip("biorbd_casadi")
    from pathlib import Path

    from neuromech.cli.config import read_toml
    from ocp.cli import apply_sets
    from ocp.endurance_cli import JOINT_TOP_KEYS, build_joint_endurance

    cfg = Path(__file__).resolve().parents[1] / "examples/configs/endurance_elbow_flexion.toml"
    raw = apply_sets(read_toml(cfg, "config"), ["parameters.anatomy.n_units=100", "protocol.on_s=3.0",
                                                "protocol.off_s=3.0", "decision.n_max=6", "baseline.grid=6",
                                                "baseline.frequencies_Hz=[50.0]", "solver.max_groups=20",
                                                "solver.frequency_step_Hz=15.0", "solver.correction_rounds=1",
                                                "bounds.frequency_Hz=[20.0, 80.0]"],
                     JOINT_TOP_KEYS)
    d = build_joint_endurance(raw, cfg.parent)
    assert [(m.name, m.designed) for m in d.muscles] == [("biceps", True), ("triceps", False)]
    assert d.holding_torque_N_m > 0 and d.moment_arm_m > 0          # flexion: the biceps pulls up
    res = d.solve()
    held = res.summary()["held_baselines_exact_joint"]
    assert res.designed.held > max(held["best_constant_amplitude"], held["best_constant_frequency"])
    assert res.designed.out_of_range is None
    q = np.degrees(res.designed.mean_angle_rad[:res.designed.held])
    assert np.all(q >= 58.0) and np.all(q < 110.0)                   # reached, not thrown to the range (143 deg)


@pytest.mark.extras
def test_the_elbow_config_with_two_stimulated_muscles_or_a_bad_input_is_refused():
    pytest.importorskip("biorbd_casadi")
    from pathlib import Path

    from neuromech.cli.config import read_toml
    from ocp.endurance_cli import build_joint_endurance

    cfg = Path(__file__).resolve().parents[1] / "examples/configs/endurance_elbow_flexion.toml"
    raw = read_toml(cfg, "config")
    tri = raw["joint"]["muscles"]["triceps"]
    del tri["input"]
    with pytest.raises(InputError, match="triceps.preset: not for the stimulated muscle"):
        build_joint_endurance(raw, cfg.parent)     # a stimulated muscle takes the config's preset
    del tri["preset"]
    with pytest.raises(InputError, match="2 stimulated muscles"):
        build_joint_endurance(raw, cfg.parent)
    tri["input"] = "stimulation"
    with pytest.raises(InputError, match="triceps.input"):
        build_joint_endurance(raw, cfg.parent)

import casadi as ca
import numpy as np
import pytest

from conftest import nrmse
from neuromech import mechanics as mech
from neuromech.anatomy import Muscle
from neuromech.parameters import load_preset
from neuromech.recruitment import Stimulation, Train
from neuromech.reference import simulate_reference

MP = mech.MechanicsParams.from_parameters(load_preset("fusion_M1"))


def test_force_length_eq25():
    assert float(mech.force_length(0.1, 0.54)) == pytest.approx(np.exp(-0.01 / 0.54))
    assert float(mech.force_length(0.0, 0.54)) == 1.0


def test_rest_strain():
    assert MP.eps0 == pytest.approx((0.100 - 0.0918) / 0.0918)


def test_held_active_unit_fixed_point_is_Fmax_fl():
    # reading Pi_c,i = u/U_c,i: with alpha = 1, eps_dot = 0 the fixed point is (k_max f_l, F_max f_l)
    for u in (10.0, 17.0, 25.0):
        eps = 0.05
        fl = float(mech.force_length(eps, MP.b))
        dk, dF = mech.unit_rhs(1e4 * fl, 30.0 * fl, u, 1.0, eps, 0.0, 1e4, 30.0, MP)
        assert abs(float(dk)) < 1e-9 and abs(float(dF)) < 1e-9


def test_velocity_term_uses_the_units_own_stiffness():
    # dF_i/dt contains omega(F_i) k_c,i L_c0 eps_dot: summed over units, k_c L_c0 eps_dot
    dk, dF = mech.unit_rhs(2000.0, 5.0, 0.0, 0.0, 0.05, -0.3, 1e4, 30.0, MP)
    fl_abs = MP.a * 0.3
    assert float(dF) == pytest.approx(-fl_abs * 5.0 + 2000.0 * MP.L_c0 * -0.3)
    _, dF0 = mech.unit_rhs(2000.0, 0.0, 0.0, 0.0, 0.05, -0.3, 1e4, 30.0, MP)
    assert float(dF0) == 0.0                              # omega(0) = 0: a silent unit stays at 0


def test_rest_is_an_equilibrium():
    f = mech.muscle_rhs_function(3, MP)
    x = np.concatenate([[MP.eps0, 0, 0, 0], np.zeros(6)])
    dx = f(x, [5, 5, 8], [0, 0, 0], [1, 1, 1], [1, 1, 1]).full()
    assert np.all(dx == 0)


def test_eq22_hand_value():
    a = float(mech.strain_acceleration(0.05, 0.1, 100.0, MP))
    expect = MP.k_s1 / MP.m * (MP.eps0 - 0.05) - 2 * 100.0 / (MP.m * MP.L_c0) - MP.lam / MP.m * 0.1
    assert a == pytest.approx(expect)


def test_smooth_switches_converge_pointwise():
    x = ca.SX.sym("x")
    prev = np.inf
    xs = np.concatenate([np.linspace(-1, -0.05, 50), np.linspace(0.05, 1, 50)])
    for s in (10.0, 100.0, 1000.0):
        sw = mech.Switches(sharpness=s)
        f = ca.Function("f", [x], [sw.step(x), sw.abs(x)])
        st, ab = (np.array(v).ravel() for v in f(xs.reshape(1, -1)))
        err = max(np.abs(st - (xs >= 0)).max(), np.abs(ab - np.abs(xs)).max())
        assert err < prev
        prev = err
    assert prev < 1e-2


def test_smoothed_model_converges_to_exact():
    p = load_preset("fusion_M1").override({"anatomy.n_units": 20})
    m = Muscle.from_parameters(p)
    sp = Stimulation.from_trains([Train(0.02, 0.3, 20, intensity_mA=3.15)], p).spike_trains(m, p)
    exact = simulate_reference(m, sp, p, 0.4)
    errs = []
    for s in (3.0, 30.0, 300.0):
        sm = simulate_reference(m, sp, p, 0.4, switches=mech.Switches(sharpness=s, F_scale_N=0.1,
                                                                        rate_scale_per_s=0.1))
        errs.append(nrmse(sm.force_N, exact.force_N))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.01

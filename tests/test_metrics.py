import numpy as np
import pytest

from neuromech.errors import InputError
from neuromech.metrics import nrmse


def test_eq29_hand_value():
    ref = np.array([0.0, 1.0, 2.0, 4.0])
    sim = np.array([0.0, 2.0, 2.0, 3.0])
    # sqrt((0 + 1 + 0 + 1) / 4) / (4 - 0)
    assert nrmse(ref, sim) == pytest.approx(np.sqrt(0.5) / 4.0)
    assert nrmse(ref, ref) == 0.0


def test_eq29_constant_reference_rejected():
    with pytest.raises(InputError):
        nrmse(np.ones(3), np.zeros(3))

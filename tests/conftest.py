import os
from pathlib import Path

import pytest



def find_data_dir() -> Path:
    """The decomposed-HD-sEMG folder: beside the repo (shared/data), or $NEUROMECH_DATA."""
    d = Path(__file__).resolve().parents[2] / "shared" / "data" / "decomposed-hdsemg"
    if d.is_dir():
        return d
    env = os.environ.get("NEUROMECH_DATA")
    if env:
        e = Path(env)
        return e / "decomposed-hdsemg" if (e / "decomposed-hdsemg").is_dir() else e
    return d


DATA = find_data_dir()


def real_mat(name: str = "TA_35_D.mat") -> Path:
    """Path of a real recording, or skip the test when the data folder is absent."""
    p = DATA / name
    if not p.is_file():
        pytest.skip(f"{name} not available (set NEUROMECH_DATA)")
    return p


def nrmse(sim, ref):
    """eq 29 with ``ref`` as the reference curve."""
    import numpy as np

    sim, ref = np.asarray(sim), np.asarray(ref)
    return float(np.sqrt(np.mean((ref - sim) ** 2)) / (ref.max() - ref.min()))


@pytest.fixture
def data_dir():
    if not DATA.is_dir():
        pytest.skip(f"data folder {DATA} absent")
    return DATA


#: A 20-unit, 0.1 s stimulated fusion_M1 run: the smallest config the command-line tests simulate.
SMALL_SIM_CONFIG = """
preset = "fusion_M1"
[parameters]
anatomy = { n_units = 20 }
[input]
kind = "stimulation"
trains = [{ onset_s = 0.02, duration_s = 0.1, frequency_Hz = 50.0, intensity_mA = 3.15 }]
[simulation]
duration_s = 0.1
"""

import os
from pathlib import Path

import pytest

DATA = Path(os.environ.get("NEUROMECH_DATA", Path(__file__).resolve().parents[2] / "shared" / "data" / "decomposed-hdsemg"))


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

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# the full CT samples: VOXPERM_CT_DIR, by default shared/data/ct beside the repository
CT_DIR = Path(os.environ.get("VOXPERM_CT_DIR", ROOT.parent / "shared" / "data" / "ct"))
BEREA = CT_DIR / "berea_200.npz"
FIBERFORM = CT_DIR / "fiberform_100.tif"
SAMPLE = ROOT / "data" / "sample_spheres.h5"


@pytest.fixture(scope="session")
def berea():
    if not BEREA.exists():
        pytest.skip(f"CT sample absent: {BEREA} (set VOXPERM_CT_DIR)")
    return np.load(BEREA)["im"]


def slit(H, n=4):
    """Periodic plane slit: H fluid layers and one solid layer normal to z."""
    im = np.ones((n, n, H + 1), dtype=bool)
    im[:, :, H] = False
    return im


def square_duct_k(w):
    """Analytic permeability (mean-velocity based) of a square duct of side w."""
    s = sum(np.tanh(m * np.pi / 2) / m**5 for m in range(1, 401, 2))
    return w * w / 12 * (1 - 192 / np.pi**5 * s)

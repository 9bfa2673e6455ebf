"""Real micro-CT samples (the folder of VOXPERM_CT_DIR; skipped, and listed, when absent)."""
import numpy as np
import pytest
from conftest import FIBERFORM

from voxperm.io import read_image
from voxperm.stokes import permeability

VOXEL = 5.345e-6


def test_berea_subcube_xyz(berea):
    """Fast case of the full-sample test below (same code path, 80^3 corner), checked
    against what must hold for any Stokes solution rather than a range of k:

    * the outlet flux and the volume-mean velocity give the same k (Darcy's law two
      ways); they differ only by the solver residual, so 1e-4 relative is loose for
      rtol 1e-6 and catches a wrong area, length or unit;
    * what flows in flows out (discrete mass conservation of the MAC scheme);
    * the Reynolds number of a 1 Pa drop across 0.4 mm of sandstone is far below 1;
    * k against the PNM of the same cube is in tests/test_pnm.py (another method).
    """
    r = permeability(berea[:80, :80, :80], VOXEL, axis="all")
    for a in "xyz":
        ax = r.axes[a]
        assert ax.percolates and ax.converged and ax.relative_residual <= 1e-6
        assert ax.k_mean_velocity_m2 == pytest.approx(ax.k_m2, rel=1e-4)
        assert ax.flux_in_m3s == pytest.approx(ax.flux_out_m3s, rel=1e-6)
        assert 0 < ax.reynolds < 1e-3


@pytest.mark.slow
def test_berea_full_xyz_isotropic(berea):
    # Berea is close to isotropic at the 1 mm scale: kx, ky, kz within 25 %.
    r = permeability(berea, VOXEL, axis="all")
    ks = np.array([r.axes[a].k_mD for a in "xyz"])
    print("Berea 200^3 k (mD) x, y, z:", ks)
    assert all(r.axes[a].converged for a in "xyz")
    assert ks.max() / ks.min() <= 1.25


def test_fiberform_tiff_threshold():
    if not FIBERFORM.exists():
        pytest.skip(f"CT sample absent: {FIBERFORM} (set VOXPERM_CT_DIR)")
    im = read_image(FIBERFORM, voxel_size=1.3e-6, threshold=90, pore="below")
    assert im.shape == (100, 100, 100)
    assert im.porosity == pytest.approx(0.833, abs=0.002)
    r = permeability(im.pore[:40, :40, :40], im.voxel_size, axis="z")
    assert r.axes["z"].converged and r.axes["z"].k_m2 > 0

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


def test_the_ct_walkthrough_takes_a_grey_stack_to_a_report(tmp_path):
    """The CT guide's script (examples/ct_walkthrough.py) on FiberForm's grey values: the
    full sample under VOXPERM_CT_DIR, else the in-repo grey 64³ sub-cube; a 32³ central
    cube is solved so the test stays short (the guide runs 64³).

    Checked against what is known without the code under test:
    * Otsu's threshold is scikit-image's (tests/test_io.py) and must fall in the valley
      between the pore and fibre modes that docs/guide/ct.md documents for FiberForm
      (grey 70-140; the sample's stated segmentation rule, grey < 90, lies in it);
    * the periodic tensor is symmetric (Onsager) to the solver tolerance: 1e-4 for rtol 1e-6;
    * k is positive along every axis of a preform of porosity about 0.8, and k_v/k_h is
      the ratio of the tensor's diagonal entries;
    * every figure is an image with content (more than one colour), not a blank canvas.
    """
    import json
    import subprocess
    import sys
    from pathlib import Path

    import matplotlib.image as mpimg

    script = Path(__file__).resolve().parents[1] / "examples" / "ct_walkthrough.py"
    out = tmp_path / "report"
    p = subprocess.run([sys.executable, str(script), "--out", str(out), "--size", "32", "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    rep = json.loads((out / "report.json").read_text())
    lo, _, hi = rep["threshold_valley"]
    assert 70 <= lo <= rep["threshold"] <= hi <= 140 and rep["threshold_in_valley"]
    assert 0.6 < rep["porosity"] < 0.95 and all(rep["percolates"].values())
    k = np.array(rep["tensor_mD"])
    assert np.all(np.diag(k) > 0)
    assert np.abs(k - k.T).max() <= 1e-4 * np.abs(k).max()
    kp = rep["k_periodic_mD"]
    assert rep["anisotropy_periodic"] == pytest.approx(kp["z"] / (0.5 * (kp["x"] + kp["y"])), rel=1e-12)
    assert sorted(rep["principal_mD"], reverse=True) == rep["principal_mD"]
    assert rep["threshold_spread"] > 0                    # a different threshold gives another k
    assert {"histogram.png", "slices.png"} <= set(rep["figures"])
    for name in rep["figures"]:
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 200 and img[..., :3].std() > 0.05, name
    assert "k_v/k_h" in (out / "report.md").read_text()

"""Pore-network comparison: snow2 + OpenPNM, voxperm pnm / compare, VTK export."""
import base64
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import openpnm  # noqa: F401  (the test extra declares both: a missing one fails the run)
import porespy  # noqa: F401

from voxperm.cli import main
from voxperm.compare import compare
from voxperm.io import read_image
from voxperm.pnm import pnm_permeability
from voxperm.stokes import permeability

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "sample_spheres.h5"


@pytest.fixture(scope="module")
def sample():
    return read_image(SAMPLE)


@pytest.fixture(scope="module")
def sample_pnm(sample):
    return pnm_permeability(sample.pore, sample.voxel_size, "all", keep_network=True)


def test_sample_xyz_finite_and_near_fd(sample, sample_pnm):
    """PNM k along x, y, z finite and positive; within a factor 1.5 of the FD value at
    the image resolution (snow2 networks on sphere packs are typically within 20-30 %
    of direct simulation; measured 79-91 mD against FD 83 mD along z)."""
    fd = permeability(sample.pore, sample.voxel_size, axis="z").axes["z"].k_m2
    for a, r in sample_pnm.axes.items():
        assert r.percolates and np.isfinite(r.k_m2) and r.k_m2 > 0, a
        assert r.pores > 50 and r.throats > r.pores
        assert r.flux_in_m3s == pytest.approx(r.flux_out_m3s, rel=1e-8)   # mass balance
    assert 1 / 1.5 < sample_pnm.axes["z"].k_m2 / fd < 1.5


def test_floating_pores_and_dead_clusters_do_not_crash(sample):
    """Isolated pores and dead-end clusters are trimmed (OpenPNM would refuse a
    clustered network); a solid layer across z gives k_z = 0 cleanly, while x and y
    still flow."""
    p = sample.pore.copy()
    p[:, :, 30:34] = False                   # a solid layer: no path along z
    p[10:14, 10:14, 31:33] = True            # a floating pore inside it
    p[40:44, 40:44, 30:32] = True            # a dead cluster hanging from below
    r = pnm_permeability(p, sample.voxel_size, "all")
    assert r.axes["z"].k_m2 == 0.0 and not r.axes["z"].percolates
    assert "does not percolate" in r.axes["z"].message
    for a in "xy":
        assert r.axes[a].percolates and r.axes[a].k_m2 > 0
        assert r.axes[a].trimmed_pores > 0
    # floating pores in an otherwise open image change nothing
    q = sample.pore.copy()
    solid = np.argwhere(~q)
    rng = np.random.default_rng(0)
    for i, j, k in solid[rng.choice(len(solid), 40, replace=False)]:
        if (~q[max(i - 1, 0):i + 2, max(j - 1, 0):j + 2, max(k - 1, 0):k + 2]).all():
            q[i, j, k] = True                # a one-voxel pore inside solid
    r2 = pnm_permeability(q, sample.voxel_size, "z")
    assert r2.axes["z"].k_m2 > 0


def test_units_scale_with_voxel_size_squared(sample):
    """k at 10 um voxels is 100 x k at 1 um by both methods (exact scaling of Stokes
    flow; 1e-6 covers the solver tolerance and float rounding)."""
    sub = sample.pore[:32, :32, :32]
    k = {}
    for h in (1e-6, 1e-5):
        k[h] = (permeability(sub, h, axis="z", rtol=1e-9).axes["z"].k_m2,
                pnm_permeability(sub, h, "z").axes["z"].k_m2)
    assert k[1e-5][0] / k[1e-6][0] == pytest.approx(100, rel=1e-6)
    assert k[1e-5][1] / k[1e-6][1] == pytest.approx(100, rel=1e-6)


def test_all_solid_and_bad_model(sample):
    from voxperm.io import ImageError
    with pytest.raises(ImageError, match="no pore voxels"):
        pnm_permeability(np.zeros((8, 8, 8), bool), 1e-6)
    with pytest.raises(ValueError, match="size-factor model"):
        pnm_permeability(sample.pore, sample.voxel_size, "z", model="bricks")


def test_cli_pnm_json_and_vtk(tmp_path, capsys):
    js = tmp_path / "pnm.json"
    rc = main(["pnm", str(SAMPLE), "--axis", "z", "--json", str(js), "--vtk", str(tmp_path / "s")])
    assert rc == 0
    d = json.loads(js.read_text())
    z = d["axes"]["z"]
    for key in ("k_m2", "k_mD", "seconds", "pores", "throats"):
        assert key in z
    assert z["k_mD"] == pytest.approx(z["k_m2"] / 9.869233e-16)
    # the network file is valid VTK XML whose arrays have the declared sizes
    root = ET.parse(tmp_path / "s_network.vtp").getroot()
    piece = root.find("PolyData/Piece")
    npts, nlines = int(piece.get("NumberOfPoints")), int(piece.get("NumberOfLines"))
    pts = base64.b64decode(piece.find("Points/DataArray").text)
    assert int(np.frombuffer(pts[:8], np.uint64)[0]) == npts * 3 * 8
    assert npts >= z["pores"] and nlines >= z["throats"]   # the whole network, trimmed pores too
    names = [a.get("Name") for a in piece.find("PointData")]
    assert "pressure_z" in names and "diameter" in names
    assert (tmp_path / "s_image.vti").exists()
    assert main(["pnm", str(tmp_path / "missing.h5")]) == 2


def test_compare_isolated_refine(sample):
    """Each method in its own process, with its own time and peak memory; with refine=2
    the FD extrapolation is the reference of the differences.  The reference and the
    differences are recomputed here from the two FD levels (Richardson with the MAC
    scheme's order 2: k + (k2 - k1) / 3) and the definition (k - k_ref) / k_ref."""
    sub = sample.pore[:24, :24, :24]
    c = compare(sub, sample.voxel_size, "z", refine=2, isolate=True)
    names = [r.method for r in c.rows]
    assert names[:3] == ["FD (MAC) x1 voxels", "FD (MAC) x2 voxels", "FD extrapolated"]
    assert names[3].startswith("PNM")
    assert c.reference == "FD extrapolated"
    k1, k2, k_ext, k_pnm = (r.k_m2 for r in c.rows)
    assert k_ext == pytest.approx(k2 + (k2 - k1) / 3, rel=1e-12)
    for r in c.rows:
        assert r.seconds > 0 and np.isfinite(r.k_m2)
        assert r.difference == pytest.approx((r.k_m2 - k_ext) / k_ext, rel=1e-12, abs=1e-15)
    assert c.ratio_pnm_fd == pytest.approx(k_pnm / k1, rel=1e-12)      # the same image
    # every isolated process holds at least the interpreter and numpy (> 50 MB resident)
    assert all(r.peak_memory_mb > 50 for r in c.rows if np.isfinite(r.peak_memory_mb))


@pytest.mark.slow
def test_berea_pnm_xyz(berea):
    """The acceptance case: snow2 + StokesFlow on Berea 200^3 along x, y and z, against
    the FD solve of the same image (another method).  Published comparisons of
    extracted networks with direct simulation on sandstones scatter by tens of per
    cent (Bultreys et al. 2016, Adv. Water Resour. 94); 1.5x either way is the
    tolerance (measured: PNM/FD 0.84 along z)."""
    pn = pnm_permeability(berea, 5.345e-6, "all")
    for a in "xyz":
        fd = permeability(berea, 5.345e-6, axis=a).axes[a].k_m2
        x = pn.axes[a]
        assert x.percolates and np.isfinite(x.k_m2), a
        assert 1 / 1.5 < x.k_m2 / fd < 1.5, (a, x.k_mD, fd / 9.869233e-16)


def test_berea_subcube_pnm_against_fd():
    """Fast case of the test above: the central 64^3 Berea sub-cube shipped in data/
    (0.34 mm, a few grains across), PNM against FD along every axis.  A network of so
    few pores is coarser than the full sample's, and snow2 networks are reported within
    about a factor 2 of direct simulation on small sandstone volumes; factor 2 is the
    tolerance.  Measured: PNM/FD 0.64 / 0.66 / 0.74 (x, y, z), consistently low, as on
    the full sample (0.84 along z)."""
    im = read_image(ROOT / "data" / "berea_64.npz")
    pn = pnm_permeability(im.pore, im.voxel_size, "all")
    fd = permeability(im.pore, im.voxel_size, axis="all")
    for a in "xyz":
        assert 0.5 < pn.axes[a].k_m2 / fd.axes[a].k_m2 < 2.0, (a, pn.axes[a].k_mD, fd.axes[a].k_mD)


def test_high_porosity_fibres_positive_k():
    """FiberForm (porosity 0.84): OpenPNM's conduit lengths go negative where large pores
    overlap; those segments are clipped to zero length (counted), so every k is positive
    and finite instead of negative (it was -6e6 mD along y before the clip)."""
    im = read_image(ROOT / "data" / "fiberform_64.npz")
    r = pnm_permeability(im.pore, im.voxel_size, "all")
    for a, x in r.axes.items():
        assert x.percolates and np.isfinite(x.k_m2) and x.k_m2 > 0, a
    assert sum(x.clipped_conduits for x in r.axes.values()) > 0


def test_render_without_pyvista_names_the_extra(tmp_path, monkeypatch):
    """Rendering needs pyvista (the viz extra, not the test extra): without it the
    error says how to install it, and the CLI exits 2."""
    import builtins

    from voxperm.errors import MissingDependencyError
    from voxperm.pnm.export import render_png

    real = builtins.__import__

    def no_pyvista(name, *a, **kw):
        if name == "pyvista" or name.startswith("pyvista."):
            raise ImportError("No module named 'pyvista'")
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_pyvista)
    with pytest.raises(MissingDependencyError, match=r"pip install -e \"\.\[viz\]\""):
        render_png(tmp_path / "x.png", np.ones((4, 4, 4), bool), 1e-6)
    assert main(["pnm", str(SAMPLE), "--axis", "z", "--png", str(tmp_path / "n.png")]) == 2


def test_cli_compare_berea_subcube(capsys):
    """voxperm compare on the Berea sub-cube of data/ (the full 200^3 case is in the
    README): both methods, their ratio and times."""
    rc = main(["compare", str(ROOT / "data" / "berea_64.npz"), "--axis", "x", "--no-isolate"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "FD (MAC)" in out and "PNM" in out and "PNM / FD" in out


def test_export_image_network_and_fd_velocity(sample, tmp_path):
    """One call writes the image with the FD velocity and pressure (.vti) and the network
    with its pore pressures (.vtp), for ParaView."""
    from voxperm.pnm.export import export_vtk

    sub = sample.pore[:24, :24, :24]
    fd = permeability(sub, sample.voxel_size, axis="z", return_fields=True)
    pn = pnm_permeability(sub, sample.voxel_size, "z", keep_network=True)
    paths = export_vtk(tmp_path / "cube", sub, sample.voxel_size, pnm=pn, fields=fd.fields)
    assert [p.name for p in paths] == ["cube_image.vti", "cube_network.vtp"]
    root = ET.parse(paths[0]).getroot()
    arrays = {a.get("Name"): a for a in root.iter("DataArray")}
    assert {"pore", "velocity_z", "pressure_z"} <= set(arrays)
    assert arrays["velocity_z"].get("NumberOfComponents") == "3"
    raw = base64.b64decode(arrays["velocity_z"].text)
    assert int(np.frombuffer(raw[:8], np.uint64)[0]) == sub.size * 3 * 8

"""What the documentation promises, each against a reference from outside the code."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE, drag_K, slit

from voxperm.cli import main
from voxperm.io import read_image
from voxperm.stokes import permeability, refine_study

ROOT = Path(__file__).resolve().parents[1]
MD = 9.869233e-16


def test_demo_value_is_what_the_readme_says(capsys):
    """`make demo` prints k ~ 83 mD along z.  References: the paper's 9 um sphere
    packing (84.33 / 81.45 mD at porosity 0.408) and Kozeny-Carman at the sample's
    porosity 0.399 (79.9 mD); a random dense pack should be within 10 % of both."""
    assert main(["solve", str(SAMPLE), "--axis", "z", "--quiet"]) == 0
    line = next(l for l in capsys.readouterr().out.splitlines() if l.startswith("z "))
    k = float(line.split()[3])
    assert round(k) == 83                                  # the README's number
    phi = read_image(SAMPLE).porosity
    kc = phi ** 3 * 9e-6 ** 2 / (180 * (1 - phi) ** 2) / MD
    assert abs(k / kc - 1) < 0.10
    assert abs(k / (0.5 * (84.33 + 81.45)) - 1) < 0.10


def test_k_does_not_depend_on_the_thread_count():
    """The smoother's blocks follow the thread count, so another count gives another
    iterate; both are solutions to rtol 1e-6, so k agrees to about that (2e-6 allowed:
    k is a flux, a linear functional of the solution)."""
    code = ("import voxperm, numba; im = voxperm.read_image(%r); "
            "r = voxperm.permeability(im.pore, im.voxel_size, axis='z'); "
            "print(numba.get_num_threads(), repr(float(r.axes['z'].k_m2)))" % str(SAMPLE))
    ks = {}
    for n in ("1", "2"):
        env = dict(os.environ, NUMBA_NUM_THREADS=n)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                             check=True).stdout.split()
        assert out[0] == n
        ks[n] = float(out[1])
    assert ks["1"] == pytest.approx(ks["2"], rel=2e-6)


@pytest.mark.parametrize("schur", ["simple", "identity"])
def test_other_schur_approximations_reach_the_same_k(schur):
    """The Schur approximation changes the preconditioner, not the discrete problem:
    every choice converges to the slit's exact discrete k, (H^2 + 2)/12 per fluid
    area (H = 8 fluid layers), to the solver tolerance."""
    H = 8
    r = permeability(slit(H), 1.0, axis="x", bc="periodic", rtol=1e-9, schur=schur)
    assert r.axes["x"].k_m2 == pytest.approx(H / (H + 1) * (H * H + 2) / 12, rel=1e-7)


def test_reynolds_number_of_the_solved_flow():
    """Re = rho q sqrt(k) / mu with q the Darcy velocity: for the periodic slit driven
    by (p_in - p_out) / L, q = k (p_in - p_out) / (mu L), all known in closed form."""
    H, h = 8, 1e-6
    mu, rho, dp = 1e-3, 1000.0, 1.0
    im = slit(H)
    r = permeability(im, h, axis="x", bc="periodic", rtol=1e-10, viscosity=mu, density=rho,
                     p_in=dp, p_out=0.0)
    k = H / (H + 1) * (H * H + 2) / 12 * h * h
    L = im.shape[0] * h
    q = k * dp / (mu * L)
    assert r.axes["x"].reynolds == pytest.approx(rho * q * np.sqrt(k) / mu, rel=1e-6)


def test_raw_file_in_c_order(tmp_path):
    """`--order C`: z fastest, as numpy's tofile() writes a C-ordered (x, y, z) array."""
    rng = np.random.default_rng(1)
    a = rng.random((5, 6, 7)) < 0.5
    a.astype(np.uint8).tofile(tmp_path / "c.raw")
    im = read_image(tmp_path / "c.raw", voxel_size=1e-6, shape="5,6,7", dtype="uint8", order="C")
    assert np.array_equal(im.pore, a)
    f = read_image(tmp_path / "c.raw", voxel_size=1e-6, shape="5,6,7", dtype="uint8", order="F")
    assert not np.array_equal(f.pore, a)                   # the order matters


def test_resolution_study_with_three_levels_observes_the_order():
    """Three levels of the square duct (upsampled, so the geometry is the same): the
    observed order is that of the MAC scheme on this geometry, 2 (the errors of the
    analytic comparison in test_analytic fall by 3.5-4 per doubling)."""
    results, est = refine_study(np.ones((6, 6, 6), bool), 1e-6, axis="x", levels=3, rtol=1e-10)
    e = est["x"]
    assert e.order_observed
    assert 1.6 < e.order < 2.4
    assert len(results) == 3


def test_corner_rule_is_the_accurate_one():
    """The method page's claim: at 32 voxels per cell and c = 0.345 the corner rule
    gives Zick & Homsy's drag within 1 % (K = 15.61 against 15.55 from their table at
    the image's c), the textbook mirror rule 6.5 % too high (K = 16.56)."""
    K = {}
    for wall in ("corner", "mirror"):
        K[wall], zh = drag_K(32, 0.343, wall=wall)
    assert abs(K["corner"] / zh - 1) < 0.01
    assert K["mirror"] / zh - 1 > 0.04


def test_rasterize_box_center_and_size_percentile(tmp_path):
    """`--box` draws exactly the box asked for; `--cube` with `--center` is centred
    there; `--voxels-per-diameter` with `--size-percentile 50` uses the median of the
    volume-equivalent diameters (computed here from the packing's volumes)."""
    from voxperm.dem.packing import read_packing

    src = ROOT / "data" / "shenhu_quick_packing.h5"
    out = tmp_path / "box.h5"
    assert main(["rasterize", str(src), "--box", "10e-6,12e-6,20e-6,22e-6,24e-6,32e-6",
                 "--voxel-size", "0.5e-6", "--no-geometric", "--out", str(out)]) == 0
    im = read_image(out)
    assert im.shape == (24, 24, 24) and np.allclose(im.origin, [10e-6, 12e-6, 20e-6])
    out2 = tmp_path / "cube.h5"
    assert main(["rasterize", str(src), "--cube", "10e-6", "--center", "30e-6,30e-6,40e-6",
                 "--voxel-size", "0.5e-6", "--no-geometric", "--out", str(out2)]) == 0
    im2 = read_image(out2)
    centre = np.asarray(im2.origin) + np.array(im2.shape) * 0.5e-6 / 2
    assert np.allclose(centre, [30e-6, 30e-6, 40e-6], atol=0.25e-6)
    out3 = tmp_path / "pct.json"
    assert main(["rasterize", str(src), "--cube", "10e-6", "--voxels-per-diameter", "4",
                 "--size-percentile", "50", "--no-geometric", "--out", str(tmp_path / "p.h5"),
                 "--json", str(out3)]) == 0
    d = (6 * read_packing(src).assembly.volume / np.pi) ** (1 / 3)
    assert json.loads(out3.read_text())["voxel_size_m"][0] == pytest.approx(np.median(d) / 4, rel=1e-9)


def test_pnm_model_choices_bracket_the_direct_solution():
    """Every offered size-factor model runs, and the two that bound the conduit shape
    bracket the FD value of the same image: cones and cylinders are narrower than
    the pore space (k below FD), cubes and cuboids wider (above)."""
    from voxperm.pnm import SIZE_FACTOR_MODELS, pnm_permeability

    im = read_image(SAMPLE)
    sub = im.pore[:40, :40, :40]
    fd = permeability(sub, im.voxel_size, axis="z").axes["z"].k_m2
    k = {m: pnm_permeability(sub, im.voxel_size, "z", model=m).axes["z"].k_m2
         for m in SIZE_FACTOR_MODELS}
    assert all(np.isfinite(v) and v > 0 for v in k.values())
    assert k["cones_and_cylinders"] < fd < k["cubes_and_cuboids"]


def test_pnm_rejects_a_2d_model_on_the_command_line(capsys):
    """The 2D models are not offered (they gave k 10^6 times too high): argparse refuses
    them, exit 2."""
    with pytest.raises(SystemExit) as e:
        main(["pnm", str(SAMPLE), "--model", "squares_and_rectangles"])
    assert e.value.code == 2


def test_rotational_drag_of_a_spinning_sphere():
    """A sphere spinning in still water slows by the Stokes torque 8 pi mu R^3 omega
    (Lamb 1932): omega(t) = omega0 exp(-t / tau), tau = I / (8 pi mu R^3).  The engine
    integrates the drag exactly over each step, so 1 % is loose."""
    from voxperm.dem import Assembly, Fluid, Material, Settings, Simulation

    R, rho, mu = 5e-6, 2650.0, 1e-3
    asm = Assembly.spheres([[0.0, 0.0, 0.0]], R, Material(kn=0.03, density=rho))
    asm.angular_velocity[:] = [0.0, 0.0, 100.0]
    sim = Simulation(asm, settings=Settings(gravity=(0.0, 0.0, 0.0), fluid=Fluid(1000.0, mu)))
    tau = 0.4 * (4 / 3 * np.pi * R ** 3 * rho) * R * R / (8 * np.pi * mu * R ** 3)
    steps = int(np.ceil(tau / sim.dt))
    sim.run(steps)
    w = sim.angular_velocity()[0, 2]
    assert w == pytest.approx(100.0 * np.exp(-sim.t / tau), rel=0.01)
    assert sim.assembly.velocity[0] == pytest.approx(np.zeros(3), abs=1e-12)


def test_readme_python_quick_start_runs(capsys, monkeypatch):
    """The README's Python block runs as written, from the repository root."""
    import re

    monkeypatch.chdir(ROOT)
    code = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4
    kz = float(lines[2].split()[0])
    assert 75 < kz < 92                                         # the demo's k along z (mD)
    assert lines[0].startswith("k_x = ") and f"k_z = {kz:.4g} mD; k_v/k_h = " in lines[0]
    ai = float(lines[1].rsplit(" ", 1)[1])
    assert f"k_v/k_h = {ai:.3f}" in lines[0] and 0.8 < ai < 1.2  # a random pack: nearly isotropic
    porosity, k = map(float, lines[3].split())
    assert 0.3 < porosity < 0.7 and k > 0

"""Extreme and degenerate images: each works or fails with a clear message."""
import numpy as np
import pytest

from voxperm.generators import random_sphere_pack, sc_sphere_array
from voxperm.io import ImageError
from voxperm.stokes import permeability
from voxperm.stokes.results import P_ATM


def channel_x(n=24, w=3):
    im = np.zeros((n, n, n), dtype=bool)
    c = n // 2
    im[:, c:c + w, c:c + w] = True
    return im


def test_one_voxel_throats_exact_discrete_value():
    # A straight one-voxel channel: the MAC solution is uniform with 8 u = dp/dx
    # (four mirror walls), so k = 1/8 voxel^2 per channel, divided by the box
    # cross-section.  Exact, so 1e-9.  The diagnostic must flag the thin channel.
    n = 16
    im = np.zeros((n, n, n), dtype=bool)
    im[:, 5, 5] = True
    im[:, 10, 3] = True
    r = permeability(im, 1.0, axis="x", rtol=1e-12).axes["x"]
    assert r.k_m2 == pytest.approx(2 * (1 / 8) / n**2, rel=1e-9)
    assert r.thin_channel_fraction == pytest.approx(1.0)
    assert "one-voxel" in r.message


def test_one_voxel_throat_between_pores():
    # Two 6x6 chambers joined by a single-voxel throat: converges, and the throat
    # controls k (well below the k of the chambers alone).
    im = np.zeros((20, 12, 12), dtype=bool)
    im[0:9, 3:9, 3:9] = True
    im[11:20, 3:9, 3:9] = True
    im[9:11, 6, 6] = True
    r = permeability(im, 1e-6, axis="x").axes["x"]
    assert r.converged and r.percolates and r.k_m2 > 0
    open_k = permeability(np.ones((20, 6, 6), bool), 1e-6, axis="x").axes["x"].k_m2
    assert r.k_m2 < 0.1 * open_k * 36 / 144


def test_porosity_003_channel_network():
    n = 32
    im = np.zeros((n, n, n), dtype=bool)
    im[:, 10:13, 10:13] = True       # through channel along x
    im[5:8, :, 20:23] = True         # dead-end branch along y, attached below
    im[5:8, 10:13, 13:20] = True     # link x channel -> branch
    rng = np.random.default_rng(0)
    iso = rng.integers(0, n, size=(400, 3))
    iso = iso[(iso[:, 1] > 24) & (iso[:, 2] < 8)]  # isolated pores far from channels
    im[iso[:, 0], iso[:, 1], iso[:, 2]] = True
    phi = im.mean()
    assert 0.02 < phi < 0.04
    r = permeability(im, 1e-6, axis="x").axes["x"]
    lone = permeability(_lone(n), 1e-6, axis="x").axes["x"]
    assert r.converged and r.connected_porosity < phi
    # the dead-end branch carries almost no flux: k within 5 % of the lone channel
    assert r.k_m2 == pytest.approx(lone.k_m2, rel=0.05)


def _lone(n):
    im = np.zeros((n, n, n), dtype=bool)
    im[:, 10:13, 10:13] = True
    return im


def test_porosity_097_dilute_spheres():
    # SC array at solid fraction 0.03 (porosity 0.97), 32 voxels per cell: the
    # drag coefficient is within 3 % of Zick & Homsy interpolated (2.008 at 0.027,
    # 2.810 at 0.064) at the image's own solid fraction.
    im = sc_sphere_array(32, 0.03)
    c = 1 - im.mean()
    k = permeability(im, 1 / 32, axis="x", bc="periodic", rtol=1e-8).axes["x"].k_m2
    a = (3 * c / (4 * np.pi)) ** (1 / 3)
    K = 2 * a * a / (9 * c * k)
    K_ref = np.exp(np.interp(c, [0.027, 0.064], np.log([2.008, 2.810])))
    assert im.mean() > 0.96
    assert K == pytest.approx(K_ref, rel=0.03)
    # and a loose random pack with walls converges
    loose = random_sphere_pack((24, 24, 24), 6, solid_fraction=0.03, seed=1)
    assert loose.mean() > 0.96
    r = permeability(loose, 1e-6, axis="z").axes["z"]
    assert r.converged and r.relative_residual <= 1e-6


def test_all_fluid_box_walls():
    r = permeability(np.ones((10, 10, 10), bool), 1e-6, axis="all")
    ks = [r.axes[a].k_m2 for a in "xyz"]
    assert np.allclose(ks, ks[0], rtol=1e-6)
    assert all(r.axes[a].converged for a in "xyz")


def test_all_fluid_periodic_is_a_clear_error():
    with pytest.raises(ImageError, match="infinite"):
        permeability(np.ones((8, 8, 8), bool), 1e-6, axis="x", bc="periodic")


def test_non_percolating_gives_zero_with_message():
    im = np.ones((12, 12, 12), bool)
    im[:, :, 6] = False
    for bc in ("walls", "periodic"):
        r = permeability(im, 1e-6, axis="z", bc=bc).axes["z"]
        assert r.k_m2 == 0 and not r.percolates and r.dofs == 0
        assert "does not percolate along z" in r.message


def test_percolates_along_x_only():
    r = permeability(channel_x(16, 2), 1e-6, axis="all")
    assert r.axes["x"].percolates and r.axes["x"].k_m2 > 0
    for a in "yz":
        assert not r.axes[a].percolates and r.axes[a].k_m2 == 0


def test_slabs_one_voxel_thick():
    slab = np.ones((1, 16, 12), bool)
    r = permeability(slab, 1e-6, axis="all")
    assert all(r.axes[a].converged and r.axes[a].k_m2 > 0 for a in "xyz")
    # same slab with its thin axis along y gives the same k on the permuted axes
    t = permeability(np.transpose(slab, (1, 0, 2)), 1e-6, axis="all", rtol=1e-11)
    r2 = permeability(slab, 1e-6, axis="all", rtol=1e-11)
    assert t.axes["x"].k_m2 == pytest.approx(r2.axes["y"].k_m2, rel=1e-8)
    assert t.axes["y"].k_m2 == pytest.approx(r2.axes["x"].k_m2, rel=1e-8)


@pytest.fixture(scope="module")
def small_pack():
    return random_sphere_pack((16, 16, 16), 6, seed=5)


def test_extreme_voxel_sizes_scale_exactly(small_pack):
    # voxel units inside: k / h^2 identical to round-off
    k = {h: permeability(small_pack, h, axis="z", rtol=1e-9).axes["z"].k_m2 for h in (1e-9, 1e-2)}
    assert k[1e-9] / 1e-18 == pytest.approx(k[1e-2] / 1e-4, rel=1e-12)


def test_extreme_viscosities_same_k(small_pack):
    r = {mu: permeability(small_pack, 1e-6, axis="z", viscosity=mu).axes["z"] for mu in (1e-5, 1e3)}
    assert r[1e-5].k_m2 == pytest.approx(r[1e3].k_m2, rel=1e-12)
    assert r[1e-5].flux_out_m3s == pytest.approx(1e8 * r[1e3].flux_out_m3s, rel=1e-12)


def test_gas_form_recovers_intrinsic_k(small_pack):
    liq = permeability(small_pack, 1e-6, axis="z").axes["z"]
    p_in, p_out = 2 * P_ATM, P_ATM
    gas = permeability(small_pack, 1e-6, axis="z", fluid="gas", p_in=p_in, p_out=p_out,
                       viscosity=1.8e-5).axes["z"]
    assert gas.k_m2 == pytest.approx(liq.k_m2, rel=1e-12)
    # eq. 8 inverted: Q0 = k A (Pin^2 - Pout^2) / (2 mu L P0)
    L, A = 16e-6, (16e-6) ** 2
    q0 = gas.k_m2 * A * (p_in**2 - p_out**2) / (2 * 1.8e-5 * L * P_ATM)
    assert gas.flux_reference_m3s == pytest.approx(q0, rel=1e-12)
    with pytest.raises(ImageError, match="absolute"):
        permeability(small_pack, 1e-6, axis="z", fluid="gas", p_in=1.0, p_out=0.0)


def test_unconverged_and_stalled_raise(small_pack):
    from voxperm.stokes import ConvergenceError

    with pytest.raises(ConvergenceError, match="did not reach rtol") as e:
        permeability(small_pack, 1e-6, axis="z", maxiter=3)
    assert e.value.info.iterations == 3 and not e.value.info.converged
    # an unattainable tolerance stagnates at round-off: caught, not looped forever
    with pytest.raises(ConvergenceError, match="stalled|did not reach"):
        permeability(small_pack, 1e-6, axis="z", rtol=1e-30, maxiter=400)


def test_stall_reports_the_residual_of_the_last_iterate(small_pack):
    # stopping on stagnation keeps the iterations done: the reported true
    # residual is that of the final iterate, not of the starting guess
    from voxperm.porespace import flowing_fluid
    from voxperm.stokes import ConvergenceError, assemble, solve_system

    s = assemble(flowing_fluid(small_pack, 2), "walls", axis=2)
    with pytest.raises(ConvergenceError, match="stalled") as e:
        solve_system(s, rtol=1e-30, stall_window=20)
    assert e.value.info.reason == "stalled"
    assert e.value.info.relative_residual < 1e-10

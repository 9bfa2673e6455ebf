"""Symmetries of the discrete problem and conservation of mass."""
import numpy as np
import pytest

from voxperm.generators import random_sphere_pack
from voxperm.stokes import assemble, permeability, solve_system
from voxperm.porespace import flowing_fluid


@pytest.fixture(scope="module")
def pack():
    return random_sphere_pack((24, 20, 28), diameter=8, seed=3)


def test_transposes_give_permuted_k(pack):
    # Exact symmetry of the stencil: only the solver tolerance (1e-11) differs.
    base = permeability(pack, 1e-6, axis="all", rtol=1e-11)
    perm = (2, 0, 1)  # new x = old z, new y = old x, new z = old y
    t = permeability(np.transpose(pack, perm), 1e-6, axis="all", rtol=1e-11)
    for new, old in zip("xyz", ["xyz"[p] for p in perm]):
        assert t.axes[new].k_m2 == pytest.approx(base.axes[old].k_m2, rel=1e-8)


def test_mirror_gives_same_k(pack):
    base = permeability(pack, 1e-6, axis="z", rtol=1e-11).axes["z"].k_m2
    for ax in range(3):
        m = permeability(np.flip(pack, axis=ax), 1e-6, axis="z", rtol=1e-11).axes["z"].k_m2
        assert m == pytest.approx(base, rel=1e-8)


def test_periodic_tensor_symmetric(pack):
    r = permeability(pack, 1e-6, axis="all", bc="periodic", rtol=1e-10)
    T = np.array(r.tensor_m2)
    assert np.all(np.diag(T) > 0)
    assert np.abs(T - T.T).max() <= 1e-6 * np.abs(T).max()
    for i, a in enumerate("xyz"):
        assert T[i, i] == pytest.approx(r.axes[a].k_m2, rel=1e-12)


def test_mass_balance_and_divergence(pack):
    rtol = 1e-9
    fl = flowing_fluid(pack, 2)
    system = assemble(fl, "walls", axis=2, wall="corner")
    x, info = solve_system(system, rtol=rtol)
    us, p = system.split(x)
    # divergence of every pressure voxel, relative to the mean flux per face
    G = [g.tocsc() for g in system.G]
    div = -sum(G[d].T @ us[d] for d in range(3))
    r = permeability(pack, 1e-6, axis="z", rtol=rtol).axes["z"]
    scale = np.abs(us[2]).mean()
    assert np.abs(div).max() <= 1e-6 * scale
    assert abs(r.flux_in_m3s - r.flux_out_m3s) <= 1e-6 * r.flux_out_m3s
    assert r.mass_balance_error <= 1e-6
    # Darcy from the outlet flux and from the mean velocity agree
    assert r.k_mean_velocity_m2 == pytest.approx(r.k_m2, rel=1e-6)


def test_unknowns_only_for_flowing_fluid():
    # isolated pores and dead clusters get no unknowns; the flowing cluster's
    # voxels each get one pressure, and only fluid-fluid faces a velocity
    im = np.zeros((10, 8, 8), bool)
    im[:, 2:5, 2:5] = True          # flowing duct along x
    im[3, 6, 6] = True              # isolated pore
    im[0:4, 6:8, 0:2] = True        # touches the inlet only
    fl = flowing_fluid(im, 0)
    s = assemble(fl, "walls", axis=0)
    n_vox = int(fl.sum())
    assert n_vox == 90 and s.n_p == n_vox
    faces_x = 11 * 9                # 9 interior + 2 boundary faces per column, 9 columns
    faces_yz = 2 * 10 * 2 * 3       # two interior faces per row along y and along z
    assert s.n_u == [faces_x, faces_yz // 2, faces_yz // 2]
    assert s.dofs == n_vox + faces_x + faces_yz


def _reference_viscous_block(fluid, bc, axis, d, h, wall):
    """The viscous block of component ``d`` face by face, straight from the rules
    in the docstring of voxperm.stokes.mac (an independent, slow reference)."""
    periodic = bc == "periodic"
    shape = fluid.shape
    fshape = list(shape)
    if not periodic:
        fshape[d] += 1
    V = float(np.prod(h))
    c = [V / h[e] ** 2 for e in range(3)]

    def voxel(idx):   # fluid state; reservoirs beyond the inlet/outlet count as fluid
        idx = list(idx)
        for e in range(3):
            if periodic:
                idx[e] %= shape[e]
            elif not 0 <= idx[e] < shape[e]:
                return e == axis
        return bool(fluid[tuple(idx)])

    def sides(f):     # the voxels below and above face f along d
        lo = list(f)
        lo[d] = f[d] - 1 if not periodic else (f[d] - 1) % shape[d]
        return voxel(lo), voxel(f)

    def inside(f):
        return periodic or all(0 <= f[e] < fshape[e] for e in range(3))

    def wrap(f):
        return tuple(f[e] % fshape[e] for e in range(3)) if periodic else tuple(f)

    faces = [f for f in np.ndindex(*fshape) if all(sides(f))]
    num = {f: i for i, f in enumerate(faces)}
    A = np.zeros((len(faces), len(faces)))
    for f, i in num.items():
        w = 0.5 if (not periodic and d == axis and f[d] in (0, fshape[d] - 1)) else 1.0
        for e in range(3):
            coef = c[d] if e == d else c[e] * w
            for s in (-1, 1):
                g = list(f)
                g[e] += s
                ok = inside(g)
                g = wrap(g)
                if ok and g in num:
                    A[i, num[g]] -= coef
                    A[i, i] += coef
                elif e == d:
                    if periodic or d != axis or ok:
                        A[i, i] += c[d]        # a solid face one step away
                elif not ok:
                    A[i, i] += 2 * coef if e != axis else 0.0   # box wall: mirror ghost
                elif wall == "mirror" or w < 1:
                    A[i, i] += 2 * coef
                else:
                    A[i, i] += coef * sum(not v for v in sides(g))
    return A


@pytest.mark.parametrize("bc", ["walls", "periodic"])
@pytest.mark.parametrize("wall", ["mirror", "corner"])
def test_viscous_rows_follow_the_documented_stencil(bc, wall):
    # The numba assembly (voxperm.stokes._kernels.viscous_rows) against a face-by-face
    # reference written from the stencil's documentation, on random images with
    # unequal spacing, along every axis; same sums, so to round-off (1e-13).
    from voxperm.porespace import percolating_fluid_periodic
    rng = np.random.default_rng(7)
    h = (1.0, 0.5, 2.0)
    for shape, phi in (((6, 5, 4), 0.75), ((1, 6, 5), 0.8), ((5, 4, 6), 1.0)):
        im = rng.random(shape) < phi
        for a in range(3):
            fl = flowing_fluid(im, a) if bc == "walls" else percolating_fluid_periodic(im, a)
            if not fl.any():
                continue
            kw = dict(axis=a) if bc == "walls" else dict(force=a)
            s = assemble(fl, bc, spacing=h, wall=wall, **kw)
            for d in range(3):
                ref = _reference_viscous_block(fl, bc, a if bc == "walls" else None, d, h, wall)
                assert s.A[d].shape == ref.shape
                np.testing.assert_allclose(s.A[d].toarray(), ref, rtol=0, atol=1e-13)

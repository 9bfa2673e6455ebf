"""The divergence product's loop holds no reference counts (see tests/test_dem_refcount.py).

Choosing one of three arrays, or a row view of a table, inside a parallel loop makes numba
count references per iteration, atomically; the divergence kernel did so per voxel (29
calls in its loop body) until its three components were written out. The kernel is
compiled afresh here (cached code cannot be inspected) and its loop body read in the IR.
"""
from __future__ import annotations

import numpy as np
from conftest import loop_refcounts

from voxperm.generators import random_sphere_pack
from voxperm.porespace import flowing_fluid
from voxperm.stokes import _matfree
from voxperm.stokes.operators import mac_operator


def _operator():
    return mac_operator(flowing_fluid(random_sphere_pack((16, 16, 16), 6, 0.5, seed=1), 2), "walls", 2)


def test_divergence_loop_holds_no_reference_counts():
    op = _operator()
    u = [np.ones(n) for n in op.n_u]
    expected = op.divergence(u)
    count, out = loop_refcounts(_matfree.divergence_apply,
                                (op._pruns, *op._fcomp[0], *op._fcomp[1], *op._fcomp[2],
                                 np.stack(op._fstride), op._coef()[1], u[0], u[1], u[2],
                                 np.empty(op.n_p)))
    np.testing.assert_array_equal(out, expected)
    assert count == 0


def test_products_reading_the_compact_grids_hold_no_reference_counts():
    # the velocity product (with the gradient fused) and the compact Laplacian look their
    # neighbours up in the pencil-compact grids: no counts in their loops either
    from voxperm.stokes import _multigrid

    op = _operator()
    c, g = op._coef()
    x = np.linspace(0.0, 1.0, op.dofs)
    u, p = op.split(x)
    expected = op.split(op.matvec(x))[0][1]
    out = np.empty(op.n_u[1])
    count, got = loop_refcounts(_matfree.viscous_apply,
                                (op._runs[1], op._fshape[1], op._fstride[1], *op._fcomp[1], op._codes[1],
                                 c, 1, u[1], out, False, *op._pcomp, op._pstride, float(g[1]), p))
    np.testing.assert_array_equal(got, expected)
    assert count == 0
    cup, diag = op.laplacian_coefficients([np.ones(n) for n in op.n_u], np.float64)
    count, got = loop_refcounts(_multigrid.laplacian_compact_apply,
                                (op._pruns, *op._pcomp, op._pstride, cup, diag, p, np.empty(op.n_p)))
    np.testing.assert_array_equal(got, op.laplacian_compact((cup, diag), p))
    assert count == 0

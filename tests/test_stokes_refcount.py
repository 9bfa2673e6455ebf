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


def test_divergence_loop_holds_no_reference_counts():
    op = mac_operator(flowing_fluid(random_sphere_pack((16, 16, 16), 6, 0.5, seed=1), 2), "walls", 2)
    u = [np.ones(n) for n in op.n_u]
    expected = op.divergence(u)
    count, out = loop_refcounts(_matfree.divergence_apply,
                                (op._pruns, op._pidp, op._pstride, op._fidp[0], op._fidp[1],
                                 op._fidp[2], np.stack(op._fstride), op._coef()[1], u[0], u[1],
                                 u[2], np.empty(op.n_p)))
    np.testing.assert_array_equal(out, expected)
    assert count == 0

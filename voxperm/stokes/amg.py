"""AMG V-cycle on a pyamg hierarchy, with parallel numba kernels.

pyamg builds the hierarchy (classical Ruge-Stuben coarsening and
interpolation); the cycle itself runs here, with block-hybrid Gauss-Seidel
smoothing and CSR products parallel over the available cores
(:mod:`voxperm.stokes._kernels`).
"""
from __future__ import annotations

import numba
import numpy as np

from . import _kernels as kern

__all__ = ["VCycle"]


class _Level:
    def __init__(self, A, P=None, R=None):
        A = A.tocsr()
        self.A = _csr(A)
        self.diag = A.diagonal().astype(np.float64)
        self.n = A.shape[0]
        self.P = None if P is None else _csr(P)
        self.R = None if R is None else _csr(R)
        self.nc = None if P is None else P.shape[1]
        self.tmp = np.empty(self.n)


def _csr(M):
    M = M.tocsr()
    return (M.indptr, M.indices, np.asarray(M.data, dtype=np.float64))


class VCycle:
    """One V(1,1) cycle: forward sweep before, backward sweep after the coarse correction.

    Parameters
    ----------
    M : sparse matrix
        SPD (or M-) matrix.
    max_coarse : int
        Size of the coarsest level, solved directly.
    """

    def __init__(self, M, max_coarse: int = 500, **rs_options):
        import pyamg

        ml = pyamg.ruge_stuben_solver(M.tocsr(), max_coarse=max_coarse, **rs_options)
        self.levels = []
        for k, lev in enumerate(ml.levels):
            if k < len(ml.levels) - 1:
                self.levels.append(_Level(lev.A, lev.P, lev.R))
            else:
                self.levels.append(_Level(lev.A))
        self._coarse_A = ml.levels[-1].A
        self._coarse = ml.coarse_solver
        self.nblocks = max(1, numba.get_num_threads())

    def __call__(self, b):
        return self._cycle(0, np.ascontiguousarray(b, dtype=np.float64))

    def _cycle(self, k, b):
        lev = self.levels[k]
        if k == len(self.levels) - 1:
            return np.asarray(self._coarse(self._coarse_A, b)).ravel()
        ip, ix, d = lev.A
        x = np.zeros(lev.n)
        kern.block_gauss_seidel(ip, ix, d, lev.diag, x, b, lev.tmp, self.nblocks, True)
        r = kern.csr_residual(ip, ix, d, x, b, np.empty(lev.n))
        rc = kern.csr_matvec(*lev.R, r, np.empty(lev.nc))
        ec = self._cycle(k + 1, rc)
        x += kern.csr_matvec(*lev.P, ec, np.empty(lev.n))
        kern.block_gauss_seidel(ip, ix, d, lev.diag, x, b, lev.tmp, self.nblocks, False)
        return x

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
    def __init__(self, A, P=None, R=None, dtype=np.float64):
        A = A.tocsr()
        self.A = _csr(A, dtype)
        self.diag = A.diagonal().astype(dtype)
        self.n = A.shape[0]
        self.P = None if P is None else _csr(P, dtype)
        self.R = None if R is None else _csr(R, dtype)
        self.nc = None if P is None else P.shape[1]
        self.tmp = np.empty(self.n, dtype)


def _csr(M, dtype=np.float64):
    M = M.tocsr()
    return (M.indptr, M.indices, np.asarray(M.data, dtype=dtype))


class VCycle:
    """V(1,1) cycles: forward sweep before, backward sweep after the coarse correction.

    Parameters
    ----------
    M : sparse matrix
        SPD (or M-) matrix.
    max_coarse : int
        Size of the coarsest level, solved directly.
    dtype : numpy dtype
        Precision of the cycle (the result is handed back as float64).
    method : {'rs', 'sa'}
        pyamg hierarchy: Ruge-Stuben or smoothed aggregation; ``options`` go to it.
    cycles : int
        Cycles per call, as a stationary iteration (still a fixed linear operator).
    nblocks : int, optional
        Row blocks of the hybrid Gauss-Seidel smoother (default: numba's
        thread count in the calling thread).  The result depends on it.
    """

    def __init__(self, M, max_coarse: int = 500, dtype=np.float64, method="rs", cycles=1,
                 nblocks=None, **options):
        import pyamg

        if method == "rs":
            ml = pyamg.ruge_stuben_solver(M.tocsr(), max_coarse=max_coarse, **options)
        else:
            ml = pyamg.smoothed_aggregation_solver(M.tocsr(), max_coarse=max_coarse, **options)
        self.dtype = np.dtype(dtype)
        self.cycles = int(cycles)
        self.levels = []
        for k, lev in enumerate(ml.levels):
            if k < len(ml.levels) - 1:
                R = lev.R if getattr(lev, "R", None) is not None else lev.P.T
                self.levels.append(_Level(lev.A, lev.P, R, self.dtype))
            else:
                self.levels.append(_Level(lev.A, dtype=self.dtype))
        self._coarse_A = ml.levels[-1].A
        self._coarse = ml.coarse_solver
        # Gauss-Seidel blocks: the caller's thread count unless given (numba's
        # count is per thread, so a hierarchy built in a worker thread must be told)
        self.nblocks = max(1, int(nblocks if nblocks is not None else numba.get_num_threads()))

    def __call__(self, b):
        b = np.ascontiguousarray(b, dtype=self.dtype)
        x = self._cycle(0, b)
        if self.cycles > 1 and len(self.levels) > 1:
            ip, ix, d = self.levels[0].A
            r = np.empty_like(b)
            for _ in range(self.cycles - 1):  # stationary iteration: still a fixed linear operator
                x += self._cycle(0, kern.csr_residual(ip, ix, d, x, b, r))
        return x.astype(np.float64, copy=False)

    def _cycle(self, k, b):
        lev = self.levels[k]
        if k == len(self.levels) - 1:
            xc = self._coarse(self._coarse_A, b.astype(np.float64))
            return np.asarray(xc, dtype=self.dtype).ravel()
        ip, ix, d = lev.A
        x = np.zeros(lev.n, self.dtype)
        kern.block_gauss_seidel(ip, ix, d, lev.diag, x, b, lev.tmp, self.nblocks, True)
        r = kern.csr_residual(ip, ix, d, x, b, np.empty(lev.n, self.dtype))
        rc = kern.csr_matvec(*lev.R, r, np.empty(lev.nc, self.dtype))
        ec = self._cycle(k + 1, rc)
        x += kern.csr_matvec(*lev.P, ec, np.empty(lev.n, self.dtype))
        kern.block_gauss_seidel(ip, ix, d, lev.diag, x, b, lev.tmp, self.nblocks, False)
        return x

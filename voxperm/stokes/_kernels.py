"""numba kernels of the solver: parallel CSR products and block Gauss-Seidel.

The smoother is a deterministic "hybrid" Gauss-Seidel: the rows are split in
contiguous blocks, one per thread; inside a block the sweep is Gauss-Seidel,
across blocks it uses the values from before the sweep (block Jacobi).  With
one block it is exactly Gauss-Seidel; results do not depend on timing.
"""
import numba as nb
import numpy as np


_FAST = {"reassoc", "contract"}
"""Row sums may be reassociated (vectorised); no flag about NaN or Inf, which
must still come out of a product."""


@nb.njit(parallel=True, cache=True, fastmath=_FAST)
def csr_matvec(indptr, indices, data, x, out):
    n = indptr.shape[0] - 1
    zero = out.dtype.type(0)  # sum in the output's precision: float32 cycles stay float32
    for i in nb.prange(n):
        s = zero
        for jj in range(indptr[i], indptr[i + 1]):
            s += data[jj] * x[indices[jj]]
        out[i] = s
    return out


@nb.njit(parallel=True, cache=True, fastmath=_FAST)
def csr_residual(indptr, indices, data, x, b, out):
    n = indptr.shape[0] - 1
    for i in nb.prange(n):
        s = b[i]
        for jj in range(indptr[i], indptr[i + 1]):
            s -= data[jj] * x[indices[jj]]
        out[i] = s
    return out


@nb.njit(parallel=True, cache=True)
def block_gauss_seidel(indptr, indices, data, diag, x, b, xold, nblocks, forward):
    """One sweep of block-hybrid Gauss-Seidel, in place on ``x``."""
    n = indptr.shape[0] - 1
    xold[:] = x
    size = (n + nblocks - 1) // nblocks
    for blk in nb.prange(nblocks):
        lo = blk * size
        hi = min(n, lo + size)
        for t in range(hi - lo):
            i = lo + t if forward else hi - 1 - t
            s = b[i]
            for jj in range(indptr[i], indptr[i + 1]):
                j = indices[jj]
                if j != i:
                    if lo <= j < hi:
                        s -= data[jj] * x[j]
                    else:
                        s -= data[jj] * xold[j]
            x[i] = s / diag[i]
    return x


@nb.njit(parallel=True, cache=True)
def saddle_matvec(a_ptr, a_idx, a_val, g_ptr, g_idx, g_val, t_ptr, t_idx, t_val, x, out):
    """``out = [[A, G], [G^T, 0]] x`` in one parallel pass (``G^T`` given as its own CSR)."""
    n_u = a_ptr.shape[0] - 1
    n = out.shape[0]
    for i in nb.prange(n):
        s = 0.0
        if i < n_u:
            for jj in range(a_ptr[i], a_ptr[i + 1]):
                s += a_val[jj] * x[a_idx[jj]]
            for jj in range(g_ptr[i], g_ptr[i + 1]):
                s += g_val[jj] * x[n_u + g_idx[jj]]
        else:
            k = i - n_u
            for jj in range(t_ptr[k], t_ptr[k + 1]):
                s += t_val[jj] * x[t_idx[jj]]
        out[i] = s
    return out


@nb.njit(parallel=True, cache=True)
def compact_rows(cols, vals):
    """CSR arrays (int32 ``indptr``, ``indices``; ``data``) of per-row tables, column -1 = none."""
    n, w = cols.shape
    indptr = np.zeros(n + 1, np.int32)
    for i in range(n):
        c = 0
        for k in range(w):
            if cols[i, k] >= 0:
                c += 1
        indptr[i + 1] = indptr[i] + c
    nnz = indptr[n]
    indices = np.empty(nnz, np.int32)
    data = np.empty(nnz, vals.dtype)
    for i in nb.prange(n):
        p = indptr[i]
        for k in range(w):
            if cols[i, k] >= 0:
                indices[p] = cols[i, k]
                data[p] = vals[i, k]
                p += 1
    return indptr, indices, data

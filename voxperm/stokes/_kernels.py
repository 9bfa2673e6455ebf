"""numba kernels of the solver: parallel CSR products and block Gauss-Seidel.

The smoother is a deterministic "hybrid" Gauss-Seidel: the rows are split in
contiguous blocks, one per thread; inside a block the sweep is Gauss-Seidel,
across blocks it uses the values from before the sweep (block Jacobi).  With
one block it is exactly Gauss-Seidel; results do not depend on timing.

Each level's matrix is held split (:func:`split_blocks`) into its diagonal,
the off-diagonal part inside the blocks and the halo between blocks, so
the sweeps have no branch per entry, and the first sweep of a cycle (from a
zero guess) and the residual after it take one pass over the matrix
(:func:`gs_forward_from_zero`).  Measured on the pressure Laplacian of Berea
200³ (1.58 M rows, float32): a V-cycle in 0.71x the time of the former
single-CSR sweep with a separate residual (median of 6 interleaved pairs;
84-130 ms against 122-192 ms on this noisy 2-core machine), 0.74x on a
velocity block.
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
def split_blocks(indptr, indices, data, nblocks):
    """Split a CSR matrix for the block-hybrid Gauss-Seidel sweeps.

    Returns ``diag``, ``mid``, ``(bp, bi, bx)`` and ``(hp, hi, hx)``: the
    diagonal; the off-diagonal entries whose column lies in the row's own
    block, as CSR with each row sorted by column, ``mid[i]`` being the first
    entry of row ``i`` right of the diagonal; and the "halo" of entries whose
    column lies in another block (block Jacobi between blocks), as CSR.
    """
    n = indptr.shape[0] - 1
    size = (n + nblocks - 1) // nblocks
    diag = np.zeros(n, data.dtype)
    bp = np.zeros(n + 1, indptr.dtype)
    hp = np.zeros(n + 1, indptr.dtype)
    for i in range(n):
        blk = i // size
        c0 = c1 = 0
        for jj in range(indptr[i], indptr[i + 1]):
            j = indices[jj]
            if j == i:
                diag[i] += data[jj]
            elif j // size != blk:
                c1 += 1
            else:
                c0 += 1
        bp[i + 1] = bp[i] + c0
        hp[i + 1] = hp[i] + c1
    bi = np.empty(bp[n], indices.dtype)
    bx = np.empty(bp[n], data.dtype)
    hi = np.empty(hp[n], indices.dtype)
    hx = np.empty(hp[n], data.dtype)
    mid = np.empty(n, indptr.dtype)
    for i in nb.prange(n):
        blk = i // size
        p0, p1 = bp[i], hp[i]
        for jj in range(indptr[i], indptr[i + 1]):
            j = indices[jj]
            if j == i:
                continue
            if j // size != blk:
                hi[p1] = j
                hx[p1] = data[jj]
                p1 += 1
            else:  # insertion into the sorted row
                q = p0
                while q > bp[i] and bi[q - 1] > j:
                    bi[q] = bi[q - 1]
                    bx[q] = bx[q - 1]
                    q -= 1
                bi[q] = j
                bx[q] = data[jj]
                p0 += 1
        m = bp[i]
        while m < bp[i + 1] and bi[m] < i:
            m += 1
        mid[i] = m
    return diag, mid, (bp, bi, bx), (hp, hi, hx)


@nb.njit(parallel=True, cache=True, fastmath=_FAST)
def gs_forward_from_zero(diag, mid, bp, bi, bx, hp, hi, hx, b, x, r, nblocks):
    """Forward block-hybrid Gauss-Seidel sweep from ``x = 0``, then the residual ``r = b - A x``.

    From a zero start only the lower part inside each block contributes to
    the sweep (the upper part and the other blocks still hold zeros), and
    the sweep leaves ``(D + L) x = b``, so the residual is ``-(U + H) x``:
    one pass over the matrix instead of a sweep and a residual.  ``x`` need
    not be cleared first.
    """
    n = diag.shape[0]
    size = (n + nblocks - 1) // nblocks
    for blk in nb.prange(nblocks):
        lo = blk * size
        hi_ = min(n, lo + size)
        for i in range(lo, hi_):
            s = b[i]
            for jj in range(bp[i], mid[i]):
                s -= bx[jj] * x[bi[jj]]
            x[i] = s / diag[i]
    zero = r.dtype.type(0)
    for i in nb.prange(n):
        s = zero
        for jj in range(mid[i], bp[i + 1]):
            s += bx[jj] * x[bi[jj]]
        for jj in range(hp[i], hp[i + 1]):
            s += hx[jj] * x[hi[jj]]
        r[i] = -s
    return x, r


@nb.njit(parallel=True, cache=True, fastmath=_FAST)
def gs_backward(diag, mid, bp, bi, bx, hp, hi, hx, b, x, h, nblocks):
    """Backward block-hybrid Gauss-Seidel sweep, in place on ``x``.

    The other blocks enter with the values from before the sweep (``h = b -
    H x`` first), so the result does not depend on thread timing.
    """
    n = diag.shape[0]
    size = (n + nblocks - 1) // nblocks
    for i in nb.prange(n):
        s = b[i]
        for jj in range(hp[i], hp[i + 1]):
            s -= hx[jj] * x[hi[jj]]
        h[i] = s
    for blk in nb.prange(nblocks):
        lo = blk * size
        hi_ = min(n, lo + size)
        for t in range(hi_ - lo):
            i = hi_ - 1 - t
            s = h[i]
            for jj in range(bp[i], bp[i + 1]):
                s -= bx[jj] * x[bi[jj]]
            x[i] = s / diag[i]
    return x


@nb.njit(parallel=True, cache=True, fastmath=_FAST)
def split_residual(diag, mid, bp, bi, bx, hp, hi, hx, x, b, out):
    """``out = b - A x`` for a matrix held as :func:`split_blocks` parts."""
    n = diag.shape[0]
    for i in nb.prange(n):
        s = b[i] - diag[i] * x[i]
        for jj in range(bp[i], bp[i + 1]):
            s -= bx[jj] * x[bi[jj]]
        for jj in range(hp[i], hp[i + 1]):
            s -= hx[jj] * x[hi[jj]]
        out[i] = s
    return out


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
def viscous_rows(base, c0, c1, c2, fshape, stride, fidp, lop, hip, w, coef_axes, d, axis,
                 periodic, mirror, cols, vals):
    """Rows of the viscous block of velocity component ``d`` (the stencil of
    :func:`voxperm.stokes.mac.assemble`, documented there), one face per row.

    ``base`` is each face's flat index in the one-cell padded face arrays
    (``fidp`` face numbers or -1, ``lop``/``hip`` fluid state of the voxels
    beside each face), ``c0, c1, c2`` its coordinates, ``fshape`` the face
    grid's shape, ``stride`` the padded strides, ``w`` the control-volume
    weights, ``coef_axes`` the coefficients ``c_e``; ``axis`` the flow axis
    (-1 when periodic).  Writes ``cols`` (column or -1) and ``vals`` (n, 7):
    slot 0 the diagonal, then the neighbours at -1 and +1 along x, y, z.  The
    diagonal is summed in that slot order, as the vectorised form did.
    """
    n = base.shape[0]
    for i in nb.prange(n):
        diag = 0.0
        cols[i, 0] = i
        slot = 1
        for e in range(3):
            coef = coef_axes[e] if e == d else coef_axes[e] * w[i]
            ce0 = c0[i] if e == 0 else (c1[i] if e == 1 else c2[i])
            for s in (-1, 1):
                nbidx = base[i] + s * stride[e]
                nb_ = fidp[nbidx]
                if nb_ >= 0:
                    cols[i, slot] = nb_
                    vals[i, slot] = -coef
                    diag += coef
                else:
                    cols[i, slot] = -1
                    vals[i, slot] = 0.0
                    ce = ce0 + s
                    inside = periodic or (ce >= 0 and ce < fshape[e])
                    if e == d:
                        if periodic or d != axis or inside:
                            diag += coef_axes[e]
                    else:
                        k = 0.0
                        if not inside:
                            if periodic or e != axis:
                                k = 2.0           # lateral box wall: mirror ghost
                        elif mirror or w[i] < 1.0:
                            k = 2.0               # mirror ghost; inlet/outlet half cells always
                                                  # (their whole side is wall)
                        else:
                            k = float((not lop[nbidx]) + (not hip[nbidx]))
                        diag += k * coef
                slot += 1
        vals[i, 0] = diag
    return cols, vals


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


_CHUNK = 8192
"""Entries per task of the basis kernels: a chunk of ``w`` stays in cache across the rows."""


@nb.njit(cache=True, inline="always")
def _bfloat16_row(V, j, lo, hi, buf):
    """Widen entries ``lo:hi`` of the bfloat16 row ``V[j]`` (uint16 patterns) into ``buf``
    (uint32, read through its float32 view): the top 16 bits of each float32."""
    for i in range(lo, hi):
        buf[i - lo] = np.uint32(V[j, i]) << np.uint32(16)


@nb.njit(cache=True, inline="always")
def _sum_chunks(part, k, h):
    """``h[j] = sum_c part[c, j]``, the chunks in order (deterministic)."""
    for j in range(k):
        s = 0.0
        for c in range(part.shape[0]):
            s += part[c, j]
        h[j] = s
    return h


@nb.njit(parallel=True, cache=True)
def basis_dot(V, k, w, h):
    """``h[:k] = V[:k] @ w`` summed in double for a float32 basis ``V`` (no upcast copy)."""
    n = w.shape[0]
    nch = (n + _CHUNK - 1) // _CHUNK
    part = np.zeros((nch, k))
    for c in nb.prange(nch):
        lo = c * _CHUNK
        hi = min(n, lo + _CHUNK)
        for j in range(k):
            s = 0.0
            for i in range(lo, hi):
                s += V[j, i] * w[i]
            part[c, j] = s
    return _sum_chunks(part, k, h)


@nb.njit(parallel=True, cache=True)
def basis_dot_bfloat16(V, k, w, h):
    """``h[:k] = V[:k] @ w`` summed in double for a bfloat16 basis ``V`` (uint16 patterns,
    the values :func:`bfloat16_store` left in the vectors it rounded)."""
    n = w.shape[0]
    nch = (n + _CHUNK - 1) // _CHUNK
    part = np.zeros((nch, k))
    for c in nb.prange(nch):
        lo = c * _CHUNK
        hi = min(n, lo + _CHUNK)
        buf = np.empty(hi - lo, np.uint32)
        val = buf.view(np.float32)
        for j in range(k):
            _bfloat16_row(V, j, lo, hi, buf)
            s = 0.0
            for i in range(lo, hi):
                s += val[i - lo] * w[i]
            part[c, j] = s
    return _sum_chunks(part, k, h)


def basis_subtract(V, k, h, w):
    """``w -= h[:k] @ V[:k]`` in double for a float32 basis ``V`` (the same
    arithmetic as adding ``-h``: negation is exact)."""
    return basis_combine(V, k, -np.asarray(h[:k], np.float64), w)


@nb.njit(parallel=True, cache=True)
def scaled_copy(w, s, out, divide):
    """``out[:] = w / s`` (``divide``) or ``w * s``, cast to ``out``'s type, in parallel.

    The GMRES basis is written by these: its pages are mapped as it grows, and
    fresh pages mapped by two threads cost about half what one thread pays on
    the reference VM (1.5-2.1 s against 3.7-4.0 s per GB, measured).
    """
    for i in nb.prange(w.shape[0]):
        out[i] = w[i] / s if divide else w[i] * s
    return out


@nb.njit(parallel=True, cache=True)
def basis_combine(Z, k, y, x):
    """``x += y[:k] @ Z[:k]`` in double, one pass over ``x`` (the GMRES update)."""
    n = x.shape[0]
    nch = (n + _CHUNK - 1) // _CHUNK
    for c in nb.prange(nch):
        lo = c * _CHUNK
        hi = min(n, lo + _CHUNK)
        for j in range(k):
            yj = y[j]
            for i in range(lo, hi):
                x[i] += yj * Z[j, i]
    return x


@nb.njit(parallel=True, cache=True)
def bfloat16_store(bits, out):
    """Round float32 values to bfloat16 (8 significant bits, to nearest even): the 16-bit
    patterns go to ``out`` and the rounded values replace the originals.

    ``bits`` is the float32 vector viewed as uint32.  NaN and infinity keep their class;
    a value above the largest bfloat16 becomes infinity."""
    for i in nb.prange(bits.shape[0]):
        b = bits[i]
        h = (b + np.uint32(0x7FFF) + ((b >> np.uint32(16)) & np.uint32(1))) >> np.uint32(16)
        if (b & np.uint32(0x7F800000)) == np.uint32(0x7F800000) and (b & np.uint32(0x7FFFFF)):
            h = (b >> np.uint32(16)) | np.uint32(0x40)          # NaN stays NaN
        out[i] = np.uint16(h)
        bits[i] = h << np.uint32(16)
    return out


@nb.njit(parallel=True, cache=True)
def basis_combine_bfloat16(Z, k, y, x):
    """``x += y[:k] @ Z[:k]`` in double for a bfloat16 basis ``Z`` (uint16 patterns), one
    pass over ``x``: the values are those :func:`bfloat16_store` left in the vectors it
    rounded, bit for bit."""
    n = x.shape[0]
    nch = (n + _CHUNK - 1) // _CHUNK
    for c in nb.prange(nch):
        lo = c * _CHUNK
        hi = min(n, lo + _CHUNK)
        buf = np.empty(hi - lo, np.uint32)
        val = buf.view(np.float32)
        for j in range(k):
            yj = y[j]
            _bfloat16_row(Z, j, lo, hi, buf)
            for i in range(lo, hi):
                x[i] += yj * val[i - lo]
    return x


@nb.njit(parallel=True, cache=True)
def norm2(x):
    """Euclidean norm of a vector, summed in double by chunks (deterministic).

    Used in the Krylov loop instead of ``np.linalg.norm``, whose BLAS call
    wakes OpenBLAS's threads; they then spin for a while and take cores from
    the numba kernels that follow (seen with ``perf`` on Berea 200³).
    """
    n = x.shape[0]
    nch = (n + _CHUNK - 1) // _CHUNK
    part = np.zeros(nch)
    for c in nb.prange(nch):
        s = 0.0
        for i in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            s += x[i] * x[i]
        part[c] = s
    s = 0.0
    for c in range(nch):
        s += part[c]
    return np.sqrt(s)


@nb.njit(cache=True)
def dense_matvec(M, b, out):
    """``out = M @ b`` for the small dense inverse of an AMG coarsest level (one thread)."""
    for i in range(M.shape[0]):
        s = 0.0
        for j in range(M.shape[1]):
            s += M[i, j] * b[j]
        out[i] = s
    return out


@nb.njit(nogil=True, cache=True)
def touch_pages(buf, start, stop, step):
    """Write a zero every ``step`` bytes of ``buf[start:stop]`` (a flat uint8 view).

    Maps the pages of an allocated, never written buffer without holding the
    GIL, so a thread can do it while another one holds the GIL (pyamg's
    set-up); the caller writes every entry before reading it.
    """
    for i in range(start, stop, step):
        buf[i] = 0


@nb.njit(cache=True)
def table_to_csr(cols, vals, out_indptr, row0):
    """Rows of a per-row table (column -1 = none) into CSR, each row sorted by column with
    repeated columns summed (the serial assembly's sparse sum does the same).

    Writes ``out_indptr[row0 + 1 : row0 + n + 1]`` as counts; returns ``(indices, data)``
    of the ``n`` rows (int64 columns).
    """
    n, w = cols.shape
    idx = np.empty(n * w, np.int64)
    dat = np.empty(n * w, vals.dtype)
    p = 0
    rc = np.empty(w, np.int64)
    rv = np.empty(w, vals.dtype)
    for i in range(n):
        m = 0
        for k in range(w):
            c = cols[i, k]
            if c < 0:
                continue
            q = m                          # insertion into the sorted row
            while q > 0 and rc[q - 1] > c:
                rc[q] = rc[q - 1]
                rv[q] = rv[q - 1]
                q -= 1
            rc[q] = c
            rv[q] = vals[i, k]
            m += 1
        start = p
        for k in range(m):
            if p > start and idx[p - 1] == rc[k]:
                dat[p - 1] += rv[k]
            else:
                idx[p] = rc[k]
                dat[p] = rv[k]
                p += 1
        out_indptr[row0 + i + 1] = p - start
    return idx[:p].copy(), dat[:p].copy()

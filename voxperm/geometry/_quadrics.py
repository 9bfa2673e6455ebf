"""numba kernels that draw quadric grains (spheres, ellipsoids) into voxel grids.

Every grain is a *quadric*: the points ``d`` (from its centre, voxel units) with
``d^T M d <= 1``.  A sphere of radius r has ``M = I / r^2``; an ellipsoid with
semi-axes ``s`` and body-to-world rotation ``R`` has ``M = R diag(1/s^2) R^T``.
``M`` is stored as its six entries ``(M00, M11, M22, M01, M02, M12)``.

For each voxel column (fixed x, y) the grain covers one interval of z, found
from the quadratic in dz, so a column is filled in one pass: the work is the
number of columns of each grain's bounding box, not its voxels.

Voxel ``(i, j, k)`` has its centre at ``(i + 0.5, j + 0.5, k + 0.5)``; a voxel
is solid when its centre is inside or on a grain.  Grains are clipped at the
grid faces (periodic images are added by the caller).
"""
import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _z_interval(M, dx, dy):
    """Roots (dz0, dz1) of the column (dx, dy) through the quadric; dz0 > dz1
    when the column misses it."""
    a = M[2]
    b = 2.0 * (M[4] * dx + M[5] * dy)
    c = M[0] * dx * dx + 2.0 * M[3] * dx * dy + M[1] * dy * dy - 1.0
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return 1.0, -1.0
    sq = np.sqrt(disc)
    return (-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)


@nb.njit(cache=True, inline="always")
def _first(lo_centre):
    """First index whose centre (index + 0.5) is >= lo_centre."""
    return int(np.ceil(lo_centre - 0.5))


@nb.njit(cache=True, inline="always")
def _last(hi_centre):
    """Last index whose centre is <= hi_centre."""
    return int(np.floor(hi_centre - 0.5))


@nb.njit(cache=True, inline="always")
def _column(M, dx, dy, cz, nz):
    """Index range ``k0..k1`` of the voxels of column (dx, dy) whose centres
    are inside the quadric centred at height ``cz`` (k1 < k0: none)."""
    z0, z1 = _z_interval(M, dx, dy)
    if z1 < z0:
        return 0, -1
    return max(_first(cz + z0), 0), min(_last(cz + z1), nz - 1)


@nb.njit(cache=True, parallel=True)
def carve(pore, centres, forms, extents):
    """Set ``pore`` False at every voxel centre inside a grain.

    ``centres`` (n, 3), ``forms`` (n, 6) and ``extents`` (n, 3, the half sizes
    of each grain's axis-aligned bounding box) are in voxel units.  Grains are
    independent; concurrent writes only ever store False.
    """
    nx, ny, nz = pore.shape
    for g in nb.prange(centres.shape[0]):
        cx, cy, cz = centres[g, 0], centres[g, 1], centres[g, 2]
        M = forms[g]
        i0 = max(_first(cx - extents[g, 0]), 0)
        i1 = min(_last(cx + extents[g, 0]), nx - 1)
        j0 = max(_first(cy - extents[g, 1]), 0)
        j1 = min(_last(cy + extents[g, 1]), ny - 1)
        for i in range(i0, i1 + 1):
            dx = i + 0.5 - cx
            for j in range(j0, j1 + 1):
                k0, k1 = _column(M, dx, j + 0.5 - cy, cz, nz)
                for k in range(k0, k1 + 1):
                    pore[i, j, k] = False
    return pore


@nb.njit(cache=True, parallel=True)
def count_solid(counts, centres, forms, extents, plane_start, plane_grains, s):
    """Partial volumes: ``counts[i, j, k]`` = number of the ``s**3`` sub-voxel
    centres of voxel (i, j, k) that lie inside at least one grain.

    ``plane_start``/``plane_grains`` (CSR) list the grains that reach each x
    plane of voxels.  Planes are independent (one sub-voxel buffer each), so
    overlapping grains are counted once: the union is exact at the sub-voxel
    level.
    """
    nx, ny, nz = counts.shape
    nys, nzs = ny * s, nz * s
    sf = float(s)
    for i in nb.prange(nx):
        a, b = plane_start[i], plane_start[i + 1]
        if a == b:
            continue
        buf = np.zeros((s, nys, nzs), dtype=np.bool_)
        for t in range(a, b):
            g = plane_grains[t]
            cx, cy, cz = centres[g, 0] * sf, centres[g, 1] * sf, centres[g, 2] * sf
            M = forms[g] / (sf * sf)
            ex, ey = extents[g, 0] * sf, extents[g, 1] * sf
            j0 = max(_first(cy - ey), 0)
            j1 = min(_last(cy + ey), nys - 1)
            for u in range(s):
                I = i * s + u
                dx = I + 0.5 - cx
                if dx * dx > ex * ex:
                    continue
                for j in range(j0, j1 + 1):
                    k0, k1 = _column(M, dx, j + 0.5 - cy, cz, nzs)
                    for k in range(k0, k1 + 1):
                        buf[u, j, k] = True
        for j in range(ny):
            for k in range(nz):
                c = 0
                for u in range(s):
                    for v in range(s):
                        for w in range(s):
                            if buf[u, j * s + v, k * s + w]:
                                c += 1
                counts[i, j, k] = c
    return counts

"""Voxel integration of the union of spheres (numba): volume and second moments."""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def union_moments(centers, radii, lo, h, shape):
    """Moments of the union of balls sampled at voxel centres.

    Each voxel inside at least one ball counts once.  Returns
    ``(count, sum_x (3), sum_xx (3, 3))`` in units of voxels; positions are
    those of voxel centres ``lo + (i + 1/2) h``.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    inside = np.zeros((nx, ny, nz), np.bool_)
    for p in range(radii.shape[0]):
        r = radii[p]
        c = centers[p]
        i0 = max(0, int(np.floor((c[0] - r - lo[0]) / h)))
        i1 = min(nx, int(np.ceil((c[0] + r - lo[0]) / h)) + 1)
        j0 = max(0, int(np.floor((c[1] - r - lo[1]) / h)))
        j1 = min(ny, int(np.ceil((c[1] + r - lo[1]) / h)) + 1)
        k0 = max(0, int(np.floor((c[2] - r - lo[2]) / h)))
        k1 = min(nz, int(np.ceil((c[2] + r - lo[2]) / h)) + 1)
        r2 = r * r
        for i in range(i0, i1):
            x = lo[0] + (i + 0.5) * h - c[0]
            for j in range(j0, j1):
                y = lo[1] + (j + 0.5) * h - c[1]
                for k in range(k0, k1):
                    z = lo[2] + (k + 0.5) * h - c[2]
                    if x * x + y * y + z * z <= r2:
                        inside[i, j, k] = True
    cnt = 0
    s1 = np.zeros(3)
    s2 = np.zeros((3, 3))
    q = np.empty(3)
    for i in range(nx):
        q[0] = lo[0] + (i + 0.5) * h
        for j in range(ny):
            q[1] = lo[1] + (j + 0.5) * h
            for k in range(nz):
                if inside[i, j, k]:
                    q[2] = lo[2] + (k + 0.5) * h
                    cnt += 1
                    for a in range(3):
                        s1[a] += q[a]
                        for b in range(3):
                            s2[a, b] += q[a] * q[b]
    return cnt, s1, s2

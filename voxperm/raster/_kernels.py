"""numba kernels for drawing spheres into voxel images (voxel-centre test)."""
import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _wrap(i, n, periodic):
    """Index ``i`` folded into ``[0, n)`` when periodic, else -1 when outside."""
    if periodic:
        return i % n
    return i if 0 <= i < n else -1


@nb.njit(cache=True)
def draw_spheres(solid, centres, radii, periodic):
    """Mark voxels whose centre lies inside any sphere (voxel units).

    Voxel (i, j, k) has its centre at (i + 0.5, j + 0.5, k + 0.5).  Only the
    voxels of each sphere's bounding box are visited; with ``periodic`` the box
    wraps around the image.
    """
    nx, ny, nz = solid.shape
    for s in range(centres.shape[0]):
        cx, cy, cz = centres[s, 0], centres[s, 1], centres[s, 2]
        r = radii[s]
        r2 = r * r
        for i in range(int(np.floor(cx - r - 0.5)), int(np.ceil(cx + r - 0.5)) + 1):
            ii = _wrap(i, nx, periodic)
            dx2 = (i + 0.5 - cx) ** 2
            if ii < 0 or dx2 > r2:
                continue
            for j in range(int(np.floor(cy - r - 0.5)), int(np.ceil(cy + r - 0.5)) + 1):
                jj = _wrap(j, ny, periodic)
                dxy2 = dx2 + (j + 0.5 - cy) ** 2
                if jj < 0 or dxy2 > r2:
                    continue
                for k in range(int(np.floor(cz - r - 0.5)), int(np.ceil(cz + r - 0.5)) + 1):
                    kk = _wrap(k, nz, periodic)
                    if kk >= 0 and dxy2 + (k + 0.5 - cz) ** 2 <= r2:
                        solid[ii, jj, kk] = True
    return solid


@nb.njit(cache=True)
def relax_overlaps(pos, radius, box, iterations, tol):
    """Push apart overlapping equal spheres in a periodic box (Jacobi sweeps).

    Returns the number of sweeps done and the final maximum overlap relative
    to the diameter.
    """
    n = pos.shape[0]
    d = 2.0 * radius
    disp = np.zeros_like(pos)
    worst = 0.0
    it = 0
    for it in range(iterations):
        disp[:] = 0.0
        worst = 0.0
        for a in range(n):
            for b in range(a + 1, n):
                dv0 = pos[b, 0] - pos[a, 0]
                dv1 = pos[b, 1] - pos[a, 1]
                dv2 = pos[b, 2] - pos[a, 2]
                dv0 -= box[0] * np.round(dv0 / box[0])
                dv1 -= box[1] * np.round(dv1 / box[1])
                dv2 -= box[2] * np.round(dv2 / box[2])
                r2 = dv0 * dv0 + dv1 * dv1 + dv2 * dv2
                if r2 < d * d:
                    r = np.sqrt(r2) + 1e-12
                    ov = d - r
                    if ov / d > worst:
                        worst = ov / d
                    f = 0.5 * ov / r
                    disp[a, 0] -= f * dv0
                    disp[a, 1] -= f * dv1
                    disp[a, 2] -= f * dv2
                    disp[b, 0] += f * dv0
                    disp[b, 1] += f * dv1
                    disp[b, 2] += f * dv2
        for a in range(n):
            for c in range(3):
                pos[a, c] = (pos[a, c] + 0.6 * disp[a, c]) % box[c]
        if worst < tol:
            break
    return it + 1, worst

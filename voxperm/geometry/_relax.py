"""numba kernel that relaxes overlaps of random sphere packs (generators)."""
import numba as nb
import numpy as np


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

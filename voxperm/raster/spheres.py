"""Rasterisation of spheres given in voxel units (generators, porosity measures)."""
from __future__ import annotations

import numpy as np

from ._draw import carve

__all__ = ["spheres_to_image"]


def spheres_to_image(shape, centres, radii, periodic: bool = False) -> np.ndarray:
    """Pore image (True = pore) of the space outside a set of spheres.

    Parameters
    ----------
    shape : tuple of 3 int
        Image shape (nx, ny, nz).
    centres : (n, 3) array
        Sphere centres in voxel units; voxel (i, j, k) spans [i, i+1) etc.
    radii : float or (n,) array
        Radii in voxel units.
    periodic : bool or 3 bools
        Wrap spheres that cross the image boundary (per axis).

    Returns
    -------
    ndarray of bool
        A voxel is solid when its centre lies inside (or on) a sphere.
    """
    shape = tuple(int(s) for s in shape)
    c = np.ascontiguousarray(np.atleast_2d(np.asarray(centres, dtype=np.float64)))
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=np.float64), (c.shape[0],)))
    per = np.broadcast_to(np.asarray(periodic, bool), (3,))
    for a in range(3):
        if not per[a]:
            continue
        n = shape[a]
        c = c.copy()
        c[:, a] = np.mod(c[:, a], n)
        lo = c[:, a] - r < 0
        hi = c[:, a] + r > n
        up, dn = c[lo].copy(), c[hi].copy()
        up[:, a] += n
        dn[:, a] -= n
        c = np.vstack([c, up, dn])
        r = np.concatenate([r, r[lo], r[hi]])
    forms = np.zeros((len(r), 6))
    forms[:, :3] = (1.0 / r ** 2)[:, None]
    pore = np.ones(shape, dtype=np.bool_)
    carve(pore, np.ascontiguousarray(c), forms, np.ascontiguousarray(np.repeat(r[:, None], 3, 1)))
    return pore

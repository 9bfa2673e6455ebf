"""Rasterisation of spheres into a binary pore image."""
from __future__ import annotations

import numpy as np

from ._kernels import draw_spheres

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
    periodic : bool
        Wrap spheres that cross the image boundary.

    Returns
    -------
    ndarray of bool
        A voxel is solid when its centre lies inside (or on) a sphere.
    """
    c = np.ascontiguousarray(np.atleast_2d(centres), dtype=np.float64)
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=np.float64), (c.shape[0],)))
    solid = np.zeros(tuple(int(s) for s in shape), dtype=np.bool_)
    draw_spheres(solid, c, r, bool(periodic))
    return ~solid

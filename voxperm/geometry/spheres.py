"""Sphere sets as ``(n, 4)`` rows ``x, y, z, r``: periodic images, the free
surface of a bed, and the pore image of their union (voxel-centre test)."""
from __future__ import annotations

import numpy as np

from ._quadrics import carve

__all__ = ["periodic_images", "wrap_into_cell", "bed_surface", "spheres_to_image"]


def wrap_into_cell(xyzr, lo, hi, periodic) -> np.ndarray:
    """Move sphere centres into the periodic cell along the periodic axes.

    Parameters
    ----------
    xyzr : array_like, shape (n, 4)
        Spheres (x, y, z, r), metres.
    lo, hi : array_like, shape (3,)
        Corners of the cell.
    periodic : sequence of 3 bool
        Which axes are periodic; the others are left as they are.

    Returns
    -------
    ndarray, shape (n, 4)
        A copy with ``lo <= x < hi`` on every periodic axis.

    Examples
    --------
    >>> round(float(wrap_into_cell([[1.2, 0.5, 0.5, 0.1]], [0, 0, 0], [1, 1, 1],
    ...                            (True, False, False))[0, 0]), 12)
    0.2
    """
    out = np.array(xyzr, float)
    for a in range(3):
        if periodic[a]:
            out[:, a] = lo[a] + (out[:, a] - lo[a]) % (hi[a] - lo[a])
    return out


def periodic_images(xyzr, lo, hi, periodic) -> np.ndarray:
    """The spheres plus their images across the periodic faces.

    Only spheres within one radius of a periodic face get an image, so a
    measure of a box near the faces sees whole grains.

    Parameters
    ----------
    xyzr : array_like, shape (n, 4)
        Spheres (x, y, z, r) inside the cell.
    lo, hi : array_like, shape (3,)
        Corners of the cell.
    periodic : sequence of 3 bool
        Which axes are periodic.

    Returns
    -------
    ndarray, shape (m, 4)
        The ``n`` spheres first, then their images (``m >= n``).

    Examples
    --------
    >>> periodic_images([[0.05, 0.5, 0.5, 0.1]], [0, 0, 0], [1, 1, 1], (True, False, False))[:, 0]
    array([0.05, 1.05])
    """
    out = np.asarray(xyzr, float)
    for a in range(3):
        if not periodic[a]:
            continue
        L = hi[a] - lo[a]
        near_lo = out[:, a] - out[:, 3] < lo[a]
        near_hi = out[:, a] + out[:, 3] > hi[a]
        up = out[near_lo].copy()
        up[:, a] += L
        dn = out[near_hi].copy()
        dn[:, a] -= L
        out = np.vstack([out, up, dn])
    return out


def bed_surface(xyzr, lo, hi, column=None) -> float:
    """Height of the free surface of a bed of spheres.

    The median, over lateral columns, of the highest sphere top in each
    column: robust to a few grains resting high.

    Parameters
    ----------
    xyzr : array_like, shape (n, 4)
        Spheres (x, y, z, r).
    lo, hi : array_like, shape (3,)
        Lateral extent of the bed (only x and y are used, and ``lo[2]`` for
        an empty bed).
    column : float, optional
        Edge of a column; default four mean radii (about two diameters).

    Returns
    -------
    float
        The surface height (``lo[2]`` when there are no spheres).

    Examples
    --------
    >>> bed_surface([[0.5, 0.5, 1.0, 0.5]], [0, 0, 0], [1, 1, 3])
    1.5
    """
    xyzr = np.asarray(xyzr, float)
    if len(xyzr) == 0:
        return float(lo[2])
    if column is None:
        column = 4.0 * float(np.mean(xyzr[:, 3]))
    nx = max(1, int((hi[0] - lo[0]) / column))
    ny = max(1, int((hi[1] - lo[1]) / column))
    ix = np.clip(((xyzr[:, 0] - lo[0]) / (hi[0] - lo[0]) * nx).astype(int), 0, nx - 1)
    iy = np.clip(((xyzr[:, 1] - lo[1]) / (hi[1] - lo[1]) * ny).astype(int), 0, ny - 1)
    top = np.full(nx * ny, -np.inf)
    np.maximum.at(top, ix * ny + iy, xyzr[:, 2] + xyzr[:, 3])
    top = top[np.isfinite(top)]
    return float(np.median(top))


def spheres_to_image(shape, centres, radii, periodic=False) -> np.ndarray:
    """Pore image (True = pore) of the space outside a set of spheres.

    Parameters
    ----------
    shape : tuple of 3 int
        Image shape (nx, ny, nz).
    centres : array_like, shape (n, 3)
        Sphere centres in voxel units; voxel (i, j, k) spans [i, i+1) etc.
    radii : float or array_like, shape (n,)
        Radii in voxel units.
    periodic : bool or sequence of 3 bool
        Wrap spheres that cross the image boundary (per axis).

    Returns
    -------
    ndarray of bool, shape ``shape``
        A voxel is solid when its centre lies inside (or on) a sphere.

    Examples
    --------
    >>> im = spheres_to_image((10, 10, 10), [[5, 5, 5]], 3.0)
    >>> bool(im[5, 5, 5]), bool(im[0, 0, 0])
    (False, True)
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

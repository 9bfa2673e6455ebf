"""Synthetic test geometries: sphere arrays and random sphere packs.

These serve validation (analytic/published results) and benchmarks; real
packings come from :mod:`voxperm.dem`.
"""
from __future__ import annotations

import numpy as np

from .errors import InputError
from .geometry import spheres_to_image

__all__ = ["sc_sphere_array", "sc_radius", "random_sphere_pack"]


def sc_radius(solid_fraction: float) -> float:
    """Sphere radius (in cell edges) of a simple-cubic array of given solid fraction.

    Parameters
    ----------
    solid_fraction : float
        In (0, pi/6] (touching spheres at pi/6; the tabulated 0.5236 counts as
        touching).

    Returns
    -------
    float

    Raises
    ------
    InputError
        For a solid fraction outside the range.

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.isclose(sc_radius(np.pi / 6), 0.5))     # touching spheres
    True
    """
    c = float(solid_fraction)
    if np.pi / 6 < c <= np.pi / 6 + 1e-4:  # tabulated 0.5236 = touching spheres
        c = np.pi / 6
    if not 0 < c <= np.pi / 6:
        raise InputError(f"SC solid fraction must be in (0, pi/6], got {c}")
    return (3 * c / (4 * np.pi)) ** (1 / 3)


def sc_sphere_array(n: int, solid_fraction: float) -> np.ndarray:
    """One periodic cell (n³ voxels) of a simple-cubic sphere array, True = pore.

    Parameters
    ----------
    n : int
        Voxels along the cell edge.
    solid_fraction : float
        Solid fraction of the array (Zick and Homsy's c).

    Returns
    -------
    ndarray of bool, shape (n, n, n)
    """
    r = sc_radius(solid_fraction) * n
    return spheres_to_image((n, n, n), [[n / 2, n / 2, n / 2]], r, periodic=True)


def random_sphere_pack(shape, diameter: float, solid_fraction: float = 0.60, seed: int = 0,
                       iterations: int = 2000, tol: float = 0.01, return_spheres: bool = False):
    """Dense random pack of equal spheres in a periodic box, True = pore.

    Spheres are placed at random and pushed apart until the largest overlap
    is below ``tol`` diameters (or ``iterations`` sweeps), then drawn with the
    voxel-centre test.  ``solid_fraction`` 0.60 gives an image porosity near
    0.40, as in natural sands and the paper's homogeneous case (0.408).

    Parameters
    ----------
    shape : tuple of 3 int
        Image shape; the box is periodic.
    diameter : float
        Sphere diameter in voxels.
    solid_fraction : float
        Target solid fraction from the sphere count (overlaps aside).
    seed : int
        Random seed (same seed, same pack).

    iterations : int
        Largest number of push-apart sweeps.
    tol : float
        Largest overlap left, in diameters.
    return_spheres : bool
        Also return the sphere centres (voxel units).

    Returns
    -------
    ndarray of bool, or (ndarray of bool, ndarray)
        The image, and the centres when ``return_spheres``.

    Raises
    ------
    InputError
        When the box is too small for one sphere.
    """
    from .geometry._relax import relax_overlaps

    box = np.asarray(shape, dtype=np.float64)
    r = diameter / 2.0
    n = int(round(solid_fraction * box.prod() / (np.pi / 6 * diameter**3)))
    if n < 1:
        raise InputError("box too small for one sphere")
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 3)) * box
    relax_overlaps(pos, r, box, iterations, tol)
    im = spheres_to_image(shape, pos, r, periodic=True)
    return (im, pos, np.full(n, r)) if return_spheres else im

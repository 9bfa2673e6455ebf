"""Measures of a packing: bed surface, interior porosity, porosity profile.

Porosity is measured on a voxel grid (voxel-centre test,
:func:`voxperm.geometry.spheres_to_image`) with at least ``voxels_per_diameter`` voxels across the
smallest pebble; the grid error is below 0.5 % of porosity at the default 12.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geometry import bed_surface, periodic_images, spheres_to_image, wrap_into_cell

__all__ = ["interior_box", "porosity_in_box", "porosity_profile", "cell_spheres", "BedMeasure",
           "measure_bed", "terminal_velocity"]


def interior_box(lo, hi, surface, margin, periodic=(False, False, False)):
    """The part of the bed at least ``margin`` from walls, floor and surface.

    There is no lateral margin on periodic axes.

    Parameters
    ----------
    lo, hi : array_like, shape (3,)
        The box between the walls (or the period).
    surface : float
        Height of the free surface (or of the top wall).
    margin : float
        Distance to keep (m).
    periodic : sequence of 3 bool
        Periodic axes.

    Returns
    -------
    blo, bhi : ndarray, shape (3,)
        Corners of the interior box.

    Raises
    ------
    InputError
        When nothing is left.
    """
    blo = np.array(lo, float).copy()
    bhi = np.array(hi, float).copy()
    for a in range(2):
        if not periodic[a]:
            blo[a] += margin
            bhi[a] -= margin
    blo[2] = lo[2] + margin
    bhi[2] = surface - margin
    if np.any(bhi <= blo):
        raise InputError(f"the bed is too small for a {margin:.3g} m margin from walls and surface")
    return blo, bhi


def cell_spheres(xyzr, lo, hi, periodic) -> np.ndarray:
    """Spheres wrapped into the periodic cell, plus their images across the
    periodic faces: what a box measure near those faces must see.

    Parameters
    ----------
    xyzr : array_like, shape (n, 4)
        Spheres and pebbles (x, y, z, r), metres.
    lo, hi : array_like, shape (3,)
        Corners of the cell.
    periodic : sequence of 3 bool
        Periodic axes; with none, ``xyzr`` is returned as it is.

    Returns
    -------
    ndarray, shape (m, 4)
    """
    xyzr = np.asarray(xyzr, float)
    if not any(periodic):
        return xyzr
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    return periodic_images(wrap_into_cell(xyzr, lo, hi, periodic), lo, hi, periodic)


def _grid(blo, bhi, h):
    n = np.maximum(1, np.round((np.asarray(bhi) - np.asarray(blo)) / h).astype(int))
    return n, (np.asarray(bhi) - np.asarray(blo)) / n


def _pore_image(xyzr, blo, bhi, h):
    xyzr = np.asarray(xyzr, float)
    r = xyzr[:, 3]
    c = xyzr[:, :3]
    sel = np.all((c + r[:, None] >= blo) & (c - r[:, None] <= bhi), axis=1)
    n, hh = _grid(blo, bhi, h)
    # anisotropic voxels are rare (rounding only); scale per axis
    cv = (c[sel] - blo) / hh
    rv = r[sel] / hh.mean()
    return spheres_to_image(tuple(n), cv, rv), hh


def porosity_in_box(xyzr, blo, bhi, voxels_per_diameter: int = 12, max_voxels: int = 8_000_000):
    """Porosity of the box ``[blo, bhi]`` on a voxel grid.

    Parameters
    ----------
    xyzr : array_like, shape (n, 4)
        Spheres and pebbles (x, y, z, r), metres.
    blo, bhi : array_like, shape (3,)
        Corners of the box.
    voxels_per_diameter : int
        Voxels across the smallest pebble (the grid error is below 0.5 % of
        porosity at 12).
    max_voxels : int
        Cap on the grid size (the voxels grow beyond it).

    Returns
    -------
    float
    """
    h = 2.0 * float(np.min(np.asarray(xyzr)[:, 3])) / voxels_per_diameter
    vol = np.prod(np.asarray(bhi) - np.asarray(blo))
    h = max(h, (vol / max_voxels) ** (1.0 / 3.0))
    im, _ = _pore_image(xyzr, blo, bhi, h)
    return float(im.mean())


def porosity_profile(xyzr, lo, hi, bins: int = 50, voxels_per_diameter: int = 8,
                     max_voxels: int = 8_000_000):
    """Porosity of horizontal slabs from ``lo[2]`` to ``hi[2]``.

    Parameters
    ----------
    xyzr : array_like, shape (n, 4)
        Spheres and pebbles (x, y, z, r), metres.
    lo, hi : array_like, shape (3,)
        The box.
    bins : int
        Number of slabs.
    voxels_per_diameter : int
        Voxels across the smallest pebble.
    max_voxels : int
        Cap on the grid size.

    Returns
    -------
    z : ndarray, shape (bins,)
        Slab centres (m).
    porosity : ndarray, shape (bins,)
    """
    h = 2.0 * float(np.min(np.asarray(xyzr)[:, 3])) / voxels_per_diameter
    vol = np.prod(np.asarray(hi) - np.asarray(lo))
    h = max(h, (vol / max_voxels) ** (1.0 / 3.0))
    im, hh = _pore_image(xyzr, np.asarray(lo, float), np.asarray(hi, float), h)
    zc = lo[2] + (np.arange(im.shape[2]) + 0.5) * hh[2]
    phi = im.mean(axis=(0, 1))
    edges = np.linspace(lo[2], hi[2], bins + 1)
    idx = np.clip(np.digitize(zc, edges) - 1, 0, bins - 1)
    cnt = np.bincount(idx, minlength=bins)
    prof = np.bincount(idx, weights=phi, minlength=bins) / np.maximum(cnt, 1)
    return 0.5 * (edges[1:] + edges[:-1]), prof


@dataclass
class BedMeasure:
    """The free surface and the interior porosity of a bed.

    Attributes
    ----------
    surface : float
        Height of the free surface (m).
    margin : float
        Distance kept from walls, floor and surface (m).
    box_lo, box_hi : ndarray, shape (3,)
        The interior box measured.
    porosity : float
        Its porosity.
    """
    surface: float
    margin: float
    box_lo: np.ndarray
    box_hi: np.ndarray
    porosity: float


def measure_bed(xyzr, lo, hi, periodic=(False, False, False), margin=None) -> BedMeasure:
    """Free surface and porosity of the bed interior.

    Parameters
    ----------
    xyzr : array_like, shape (n, 4)
        Spheres and pebbles (x, y, z, r), metres.
    lo, hi : array_like, shape (3,)
        The box (floor at ``lo[2]``).
    periodic : sequence of 3 bool
        Periodic axes (grains are wrapped and imaged).
    margin : float, optional
        Distance kept from walls, floor and surface; default two of the largest
        grain diameters, the reach of the wall-ordering effect.

    Returns
    -------
    BedMeasure
    """
    xyzr = np.asarray(xyzr, float)
    if margin is None:
        margin = 4.0 * float(np.max(xyzr[:, 3]))
    xyzr = cell_spheres(xyzr, lo, hi, periodic)
    surf = bed_surface(xyzr, lo, hi)
    blo, bhi = interior_box(lo, [hi[0], hi[1], surf], surf, margin, periodic)
    return BedMeasure(surf, margin, blo, bhi, porosity_in_box(xyzr, blo, bhi))


def terminal_velocity(weight, diameter, fluid_density, viscosity, iterations: int = 60):
    """Settling speed with Stokes drag and the Schiller-Naumann correction.

    The drag law of the engine: solves ``W = 3 pi mu d v (1 + 0.15 Re^0.687)``
    by fixed-point iteration.

    Parameters
    ----------
    weight : float or array_like
        Submerged weight (N).
    diameter : float or array_like
        Drag diameter (m).
    fluid_density : float
        kg/m³.
    viscosity : float
        Pa s.
    iterations : int
        Fixed-point iterations.

    Returns
    -------
    float or ndarray
        m/s.

    Examples
    --------
    >>> import numpy as np
    >>> d, mu = 9e-6, 1e-3                       # a 9 µm quartz grain in water
    >>> w = (2650 - 1000) * 9.81 * np.pi / 6 * d ** 3
    >>> v = terminal_velocity(w, d, 1000.0, mu)
    >>> bool(abs(v / ((2650 - 1000) * 9.81 * d ** 2 / (18 * mu)) - 1) < 1e-3)   # Stokes' law
    True
    """
    W = np.asarray(weight, float)
    d = np.asarray(diameter, float)
    v = W / (3 * np.pi * viscosity * d)
    for _ in range(iterations):
        re = fluid_density * v * d / viscosity
        v = 0.5 * v + 0.5 * W / (3 * np.pi * viscosity * d * (1 + 0.15 * re ** 0.687))
    return v

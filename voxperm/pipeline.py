"""Packing to permeability: rasterise at refined voxel sizes and solve.

:func:`solve_packing` is the geometric convergence study of a packing: the
same box is rasterised at ``h, h/2, ...`` (each image drawn from the grains,
not up-sampled, so the staircase error of the curved grain surfaces shrinks
too), solved with the MAC Stokes solver, and Richardson-extrapolated with
order 1 -- the order of that staircase error -- or, with three levels or more,
the observed order.  This module glues the raster and stokes stages; neither
imports the other.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .raster.grains import Grains, read_grains
from .raster.sample import PackingImage, image_packing
from .units import MILLIDARCY_M2

__all__ = ["PackingStudy", "solve_packing"]


@dataclass
class PackingStudy:
    """Images of one box at several voxel sizes, their results and the estimates.

    Attributes
    ----------
    images : list of PackingImage
        Coarse to fine.
    results : list of PermeabilityResult
        One per image.
    estimates : dict of str to RichardsonEstimate
        Per axis, with two or more levels.
    """

    images: list
    results: list
    estimates: dict

    @property
    def finest(self) -> PackingImage:
        return self.images[-1]

    def to_dict(self) -> dict:
        """The study as plain numbers (JSON): the box, every level and the estimates.

        Returns
        -------
        dict
        """
        levels = []
        for im, res in zip(self.images, self.results):
            levels.append(dict(voxel_size_m=list(im.raster.voxel_size), shape=list(im.raster.pore.shape),
                               porosity_image=im.raster.porosity,
                               raster_seconds=im.raster.seconds, result=res.to_dict()))
        first = self.images[0]
        out = dict(source=first.grains.source, box_lo_m=first.lo.tolist(), box_hi_m=first.hi.tolist(),
                   levels=levels, axes={})
        if first.geometric is not None:
            out["porosity_geometric"] = first.geometric.porosity
        for a, est in self.estimates.items():
            out["axes"][a] = dict(k_levels_m2=est.values, k_extrapolated_m2=est.k_extrapolated,
                                  k_extrapolated_mD=est.k_extrapolated / MILLIDARCY_M2,
                                  error_estimate=est.error_estimate, order=est.order,
                                  order_observed=est.order_observed)
        return out


def solve_packing(source, voxel_size=None, *, voxels_per_diameter=None, levels: int = 2,
                  ratio: int = 2, axis="z", stage=None, draw: str = "ellipsoid", cube=None,
                  margin: float = 0.0, center=None, box=None, scale: float = 1.0,
                  order: float | None = 1.0, **solve_kw) -> PackingStudy:
    """Permeability of a box of a packing at several voxel sizes, with its staircase error.

    The box is rasterised at ``h / ratio**i`` for ``i < levels`` from the grains
    (not by up-sampling, so the staircase error of curved grains shrinks too),
    each image is solved, and the values are Richardson-extrapolated.

    Parameters
    ----------
    source : str or Path
        Packing or stage file, or CSV grain list.
    voxel_size : float, optional
        The coarsest voxel edge h (m); or give ``voxels_per_diameter``.
    voxels_per_diameter : float, optional
        h = smallest grain diameter / this.
    levels : int
        Number of voxel sizes.
    ratio : int
        Refinement ratio between levels.
    axis : str or list
        Flow axis (axes), as for :func:`voxperm.stokes.permeability`.
    stage : int or str, optional
        Compaction stage of a stage file (default the last).
    draw : {'ellipsoid', 'pebbles'}
        How DEM ellipsoid clumps are drawn.
    cube : float, optional
        Edge of a cube (m) centred in the sample (or at ``center``).
    margin : float
        Least distance (m) from the box to walls, floor and free surface.
    center : sequence of 3 float, optional
        Centre of the cube (m).
    box : tuple of two sequences, optional
        ``(lo, hi)`` of any box instead of ``cube``.
    scale : float
        Multiplies the lengths of a CSV grain list.
    order : float or None
        Assumed convergence order with two levels (1: the staircase error of
        curved walls); with three or more levels the observed order is used.
    **solve_kw
        Passed to :func:`voxperm.stokes.permeability` (``rtol``,
        ``viscosity``, ``bc``, ...).

    Returns
    -------
    PackingStudy

    Raises
    ------
    InputError
        For ``levels < 1`` (and, from the rasteriser, a bad box or voxel size).

    Examples
    --------
    >>> study = solve_packing("data/shenhu_quick_packing.h5", voxel_size=0.8e-6,
    ...                       cube=12e-6, levels=1, axis="z")          # doctest: +SKIP
    >>> study.results[0].axes["z"].k_mD                                # doctest: +SKIP
    """
    from .stokes.refine import resolution_study

    if levels < 1:
        raise InputError(f"levels must be >= 1, got {levels}")
    grains = source if isinstance(source, Grains) else read_grains(source, stage=stage, draw=draw,
                                                                   scale=scale)
    first = image_packing(grains, voxel_size=voxel_size, voxels_per_diameter=voxels_per_diameter,
                          cube=cube, margin=margin, center=center, box=box, stage=stage, draw=draw)
    h = first.raster.voxel_size[0]
    lo, hi = first.lo, first.hi
    images = [first]
    for i in range(1, levels):
        hi_ = h / ratio ** i
        images.append(image_packing(grains, voxel_size=hi_, box=(lo, hi), margin=0.0, draw=draw,
                                    geometric=False))
    if levels == 1:
        from .stokes import permeability

        res = permeability(first.raster.pore, first.raster.voxel_size, axis=axis, **solve_kw)
        return PackingStudy(images, [res], {})
    # the finer grids cover the same box: n doubles exactly, so ratio holds
    for im in images[1:]:
        assert np.allclose(im.lo, lo) and np.allclose(im.hi, hi)
    results, estimates = resolution_study([(im.raster.pore, im.raster.voxel_size) for im in images],
                                          axis=axis, order=order, ratio=float(ratio), **solve_kw)
    return PackingStudy(images, results, estimates)

"""A packing (file or grains) to an image of one box of it, with its metrics.

:func:`image_packing` is what ``voxperm rasterize`` runs: read the grains,
choose the box (the central cube with its margin check, any box, or the whole
sample) and the voxel size, draw, and compare the image porosity with the
porosity of the same box computed from the geometry.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .draw import Raster, rasterize
from .grains import Grains, read_grains, sample_box
from .porosity import GeometricPorosity, geometric_porosity
from .subvolume import central_cube, check_box, choose_voxel_size

__all__ = ["PackingImage", "image_packing", "write_raster"]


@dataclass
class PackingImage:
    """An image of a packing box and what it was made from."""

    raster: Raster
    grains: Grains
    lo: np.ndarray
    hi: np.ndarray
    geometric: GeometricPorosity | None = None
    clearance: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """What the image is and how it was made, as plain numbers (JSON).

        Returns
        -------
        dict
            Source, shape, voxel size, origin, box, image porosity, grain counts,
            primitives drawn, time, clearances, parameters and, when computed, the
            geometric porosity with its error and the difference.
        """
        r = self.raster
        out = dict(source=self.grains.source, shape=list(r.pore.shape),
                   voxel_size_m=list(r.voxel_size), origin_m=list(r.origin),
                   box_lo_m=self.lo.tolist(), box_hi_m=self.hi.tolist(),
                   porosity_image=r.porosity, grains=self.grains.counts(),
                   quadrics_drawn=r.n_quadrics, seconds=r.seconds,
                   clearance_m=self.clearance, params=self.params)
        if self.geometric is not None:
            g = self.geometric
            out.update(porosity_geometric=g.porosity, porosity_geometric_error=g.porosity_error,
                       porosity_difference=r.porosity - g.porosity, geometric=g.to_dict())
        return out


def image_packing(source, *, voxel_size=None, voxels_per_diameter=None, percentile: float = 0.0,
                  cube=None, margin: float = 0.0, center=None, box=None, stage=None,
                  draw: str = "ellipsoid", mode: str = "centre", samples: int = 4,
                  scale: float = 1.0, geometric: bool = True, mc_samples: int = 20_000,
                  seed: int = 0) -> PackingImage:
    """Rasterise a box of a packing.

    Parameters
    ----------
    source : path or Grains
        Packing HDF5 (``stage`` selects a compaction stage), CSV grain list
        (``scale`` multiplies its lengths), or grains already read.
    voxel_size, voxels_per_diameter, percentile
        See :func:`~voxperm.raster.subvolume.choose_voxel_size`.
    cube, margin, center
        Edge of a cube centred in the sample (or at ``center``), refused when
        closer than ``margin`` to a wall or the free surface.
    box : (lo, hi), optional
        Any box instead of a cube (the margin is checked too).
    draw : {'ellipsoid', 'pebbles'}
        How DEM ellipsoid clumps are drawn.
    mode, samples
        Voxel-centre test or partial volumes (see :func:`rasterize`).
    geometric : bool
        Also compute the geometric porosity of the box.

    scale : float
        Multiplies the lengths of a CSV list.
    mc_samples : int
        Monte Carlo points of the geometric porosity.
    seed : int
        Seed of those points.

    Returns
    -------
    PackingImage

    Raises
    ------
    InputError
        When there are no grains, both ``cube`` and ``box`` are given (and,
        from the helpers, a bad box, margin or voxel size).
    """
    grains = source if isinstance(source, Grains) else read_grains(source, stage=stage, draw=draw,
                                                                   scale=scale)
    if grains.n_bodies == 0:
        raise InputError(f"{grains.source}: no grains to rasterise")
    h = choose_voxel_size(grains, voxel_size, voxels_per_diameter, percentile)
    if cube is not None and box is not None:
        raise InputError("give `cube` or `box`, not both")
    if cube is not None:
        lo, hi, clear = central_cube(grains, cube, margin, center)
    elif box is not None:
        lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
        clear = check_box(grains, lo, hi, margin)
    else:
        lo, hi, _ = sample_box(grains)
        clear = check_box(grains, lo, hi, margin)
    r = rasterize(grains, h, lo, hi, mode=mode, samples=samples)
    # the grid may round the box by up to h/2 per face: report the box drawn
    glo, ghi = r.box
    geo = geometric_porosity(grains, glo, ghi, samples=mc_samples, seed=seed) if geometric else None
    params = dict(voxel_size=h, voxels_per_diameter=voxels_per_diameter, percentile=percentile,
                  cube=cube, margin=margin, center=None if center is None else list(center),
                  box=None if box is None else [list(box[0]), list(box[1])], stage=stage,
                  draw=draw, mode=mode, samples=samples, scale=scale)
    r.attrs.update(source=grains.source, params=json.dumps(params, default=float))
    return PackingImage(r, grains, glo, ghi, geo, clear, params)


def write_raster(path, pim: PackingImage):
    """Write the image (voxperm image HDF5 layout) with its provenance.

    In partial-volume mode the ``solid_fraction`` dataset is written too.

    Parameters
    ----------
    path : str or Path
        The file (written atomically).
    pim : PackingImage

    Returns
    -------
    Path
    """
    from ..io.images import write_image

    r = pim.raster
    attrs = {"source": pim.grains.source, "rasterize": json.dumps(pim.summary(), default=float)}
    if pim.params.get("stage") is not None:
        attrs["stage"] = str(pim.params["stage"])
    extra = {"solid_fraction": r.solid_fraction} if r.solid_fraction is not None else None
    return write_image(path, r.pore, r.voxel_size, r.origin, attrs=attrs, extra=extra)

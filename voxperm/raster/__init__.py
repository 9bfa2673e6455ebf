"""From grains to voxel images (True = pore).

* :mod:`.grains` -- :class:`Grains`, the plain-array description of spheres,
  oriented ellipsoids and clumps, read from packing files (any compaction
  stage) and CSV grain lists;
* :mod:`.draw` -- :func:`rasterize`, voxel-centre or partial-volume drawing
  (numba kernels in :mod:`._draw`);
* :mod:`.subvolume` -- central cubes with a margin check, voxel-size choice;
* :mod:`.porosity` -- the porosity of a box from the geometry itself
  (exact sphere-box volumes), the reference of the image's own error;
* :func:`spheres_to_image` -- spheres given in voxel units (from :mod:`voxperm.geometry`).
"""
from ..geometry import spheres_to_image
from .draw import Raster, grid_for_box, rasterize
from .grains import Grains, GrainsError, read_grain_csv, read_grains, sample_box
from .porosity import GeometricPorosity, geometric_porosity
from .subvolume import ResolutionWarning, central_cube, check_box, choose_voxel_size

__all__ = ["Raster", "rasterize", "grid_for_box", "Grains", "GrainsError", "read_grains",
           "read_grain_csv", "sample_box", "GeometricPorosity", "geometric_porosity",
           "spheres_to_image", "ResolutionWarning", "central_cube", "check_box", "choose_voxel_size"]

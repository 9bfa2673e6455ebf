"""Geometry shared by every stage: rotations, sphere sets, quadric drawing.

This package is a leaf: it imports nothing else of voxperm.

* :mod:`.rotations` -- unit quaternions and rotation matrices (one convention:
  body to world, column ``k`` = body axis ``k``);
* :mod:`.spheres` -- periodic images, the free surface of a bed, the pore
  image of a union of spheres;
* ``_quadrics`` -- the numba kernels that fill voxel columns of quadric grains
  (used by :mod:`voxperm.raster` and by :func:`spheres_to_image`).
"""
from .rotations import matrix_to_quat, quat_multiply, quat_to_matrix
from .spheres import bed_surface, periodic_images, spheres_to_image, wrap_into_cell

__all__ = ["quat_to_matrix", "matrix_to_quat", "quat_multiply", "periodic_images", "wrap_into_cell",
           "bed_surface", "spheres_to_image"]

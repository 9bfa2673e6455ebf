"""From particles to voxel images (1 = pore).

Only sphere drawing exists so far (:func:`spheres_to_image`); ellipsoids, clumps,
sub-cubes and packing files come with the rasterisation issue.
"""
from .spheres import spheres_to_image

__all__ = ["spheres_to_image"]

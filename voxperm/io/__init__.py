"""Image input/output: HDF5, NumPy, TIFF stacks and raw files (see :mod:`voxperm.io.images`)."""
from .fields import write_fields
from .images import (ImageError, VoxelImage, atomic_path, check_pore, parse_voxel_size,
                     read_image, to_pore, write_image)

__all__ = ["ImageError", "VoxelImage", "atomic_path", "check_pore", "parse_voxel_size",
           "read_image", "to_pore", "write_image", "write_fields"]

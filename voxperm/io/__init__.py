"""Reading and writing arrays and tables: images (HDF5, NumPy, TIFF stacks, raw
files; :mod:`.images`), packings as plain arrays and CSV tables (:mod:`.packing`),
velocity and pressure fields (:mod:`.fields`), JSON results."""
from .fields import write_fields
from .images import (ImageError, VoxelImage, atomic_path, atomic_write, check_pore, otsu_threshold,
                     parse_voxel_size, read_array, read_image, threshold_range, to_pore, write_image, write_json)

__all__ = ["ImageError", "VoxelImage", "atomic_path", "atomic_write", "check_pore", "otsu_threshold", "parse_voxel_size",
           "read_array", "read_image", "threshold_range", "to_pore", "write_image", "write_json", "write_fields"]

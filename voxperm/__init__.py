"""voxperm: directional permeability of granular sediments and rocks from voxel images.

The pipeline, one package per stage (the layers import downwards only)::

    geometry, io, porespace, analysis, units    leaves: arrays, files, shapes
    dem, raster, generators                     packings; packings to images
    stokes, pnm                                 permeability: MAC Stokes, pore networks
    pipeline, study                             end-to-end runs
    cli                                         the ``voxperm`` command

The names below are the public API, used as ``import voxperm`` then
``voxperm.permeability(...)``; everything else is imported from its sub-package
(``from voxperm.stokes.memory import estimate_memory``).  Importing voxperm loads neither matplotlib, pyvista, Dask nor
PoreSpy: those load when a figure, a render, a cluster or a network is asked for.

Examples
--------
>>> import voxperm
>>> from voxperm.generators import sc_sphere_array
>>> pore = sc_sphere_array(16, 0.2)            # a periodic cell of a simple-cubic array, True = pore
>>> res = voxperm.permeability(pore, 1e-6, axis="z", bc="periodic")
>>> z = res.axes["z"]
>>> z.converged, z.relative_residual < 1e-6, round(z.k_m2 / 1e-6 ** 2 / 16 ** 2, 3)
(True, True, 0.021)

An image file: ``voxperm.read_image("scan.h5")`` gives ``.pore`` and ``.voxel_size``.
"""
from ._version import __version__
from .dem import Assembly, Material
from .dem.compaction import CompactionConfig, StageRecord, compact
from .dem.config import ConfigError, PackConfig, load_config
from .dem.packing import Packing, read_packing, write_packing
from .dem.pluviation import PackStats, PluviationResult, pluviate
from .dem.pluviation import pluviate as pack
from .io import ImageError, VoxelImage, read_image, write_image
from .io.packing import PackingError
from .pipeline import PackingStudy, solve_packing
from .pnm import PNMResult, pnm_permeability
from .raster import Grains, GrainsError, Raster, rasterize, read_grains
from .stokes import AxisResult, ConvergenceError, PermeabilityResult, Refinement, permeability, refine_study, solve_axes
from .study import StageSummary, StudyConfig, StudySummary, load_study, run_study
from .units import MILLIDARCY_M2

__all__ = ["__version__", "MILLIDARCY_M2",
           "read_image", "write_image", "VoxelImage",
           "permeability", "PermeabilityResult", "AxisResult", "Refinement", "refine_study", "solve_axes",
           "PackConfig", "load_config", "pack", "pluviate", "PluviationResult", "PackStats", "Assembly", "Material",
           "Packing", "read_packing", "write_packing",
           "CompactionConfig", "compact", "StageRecord",
           "Grains", "read_grains", "rasterize", "Raster",
           "solve_packing", "PackingStudy",
           "pnm_permeability", "PNMResult",
           "StudyConfig", "load_study", "run_study", "StudySummary", "StageSummary",
           "ImageError", "PackingError", "ConfigError", "GrainsError", "ConvergenceError"]

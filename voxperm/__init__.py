"""voxperm: directional permeability of granular sediments and rocks from voxel images.

Pipeline stages live in their own sub-packages: :mod:`voxperm.io` (images),
:mod:`voxperm.porespace` (connected pore space), :mod:`voxperm.stokes` (the MAC
Stokes solver and permeability), :mod:`voxperm.raster` (particles to images)
and :mod:`voxperm.generators` (synthetic test geometries).
"""
__version__ = "0.1.0"

MILLIDARCY_M2 = 9.869233e-16
"""One millidarcy in m²."""

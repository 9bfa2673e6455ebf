"""Discrete element method (numba): pluviation of spheres and rigid clumps.

Modules: :mod:`~voxperm.dem.shapes` (sphere, ellipsoid clump, user templates,
mass properties), :mod:`~voxperm.dem.particles` (assemblies and materials),
:mod:`~voxperm.dem.simulation` (walls, fluid, settings, the time loop),
:mod:`~voxperm.dem.timestep`, :mod:`~voxperm.dem.sampling` (Zingg shape
statistics), :mod:`~voxperm.dem.pluviation` (the scenario).  The numba kernels
live in the private modules: ``_contact`` (the contact law), ``_forces``,
``_motion`` (integrator), ``_neighbors`` (cell lists), ``_stepper`` (the loop).
"""
from . import _cache

_cache.register()     # before any kernel module is compiled (see _cache)

from .particles import Assembly, Material  # noqa: E402  (after _cache.register)
from .shapes import Shape, clump_from_pebbles, ellipsoid_clump, read_pebble_file, sphere  # noqa: E402
from .simulation import BlowUpError, Fluid, Settings, Simulation, Walls  # noqa: E402

__all__ = ["Assembly", "Material", "Shape", "sphere", "ellipsoid_clump", "clump_from_pebbles",
           "read_pebble_file", "Simulation", "Settings", "Fluid", "Walls", "BlowUpError"]

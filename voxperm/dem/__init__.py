"""Discrete element method (numba): pluviation of spheres and rigid clumps.

Modules: :mod:`~voxperm.dem.shapes` (sphere, ellipsoid clump, user templates,
mass properties), :mod:`~voxperm.dem.particles` (assemblies and materials),
:mod:`~voxperm.dem.simulation` (walls, fluid, settings, the time loop),
:mod:`~voxperm.dem.timestep`, :mod:`~voxperm.dem.sampling` (Zingg shape
statistics), :mod:`~voxperm.dem.pluviation` (the scenario).  The numba kernels
live in the private modules: ``_contact`` (the contact law), ``_forces``,
``_motion`` (integrator), ``_neighbors`` (cell lists), ``_stepper`` (the loop).
"""
import hashlib
from pathlib import Path


def _refresh_kernel_cache():
    """numba's on-disk cache checks only the source file of each cached
    function, but the kernels here inline functions of their sibling modules
    (the contact law into the force loops, ...).  Editing ``_contact.py`` would
    leave stale machine code in the other modules' caches, so the caches of
    all kernel modules are dropped together whenever any kernel source changes."""
    here = Path(__file__).parent
    srcs = sorted(here.glob("_*.py"))
    digest = hashlib.sha1(b"".join(p.read_bytes() for p in srcs)).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "voxperm_dem_kernels.sha1"
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return
        if cache.is_dir():
            for p in srcs:
                for f in list(cache.glob(p.stem + ".*.nbi")) + list(cache.glob(p.stem + ".*.nbc")):
                    f.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:      # read-only install: numba then caches elsewhere or not at all
        pass


_refresh_kernel_cache()

from .particles import Assembly, Material  # noqa: E402
from .shapes import Shape, clump_from_pebbles, ellipsoid_clump, read_pebble_file, sphere  # noqa: E402
from .simulation import BlowUpError, Fluid, Settings, Simulation, Walls  # noqa: E402

__all__ = ["Assembly", "Material", "Shape", "sphere", "ellipsoid_clump", "clump_from_pebbles",
           "read_pebble_file", "Simulation", "Settings", "Fluid", "Walls", "BlowUpError"]

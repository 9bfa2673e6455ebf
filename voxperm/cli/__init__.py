"""The ``voxperm`` command: argument parsing and printing only.

:mod:`._main` holds :func:`main` and the exit codes; each command group
registers its own subcommands: :mod:`.image` (solve, info), :mod:`.dem`
(pack, compact), :mod:`.raster` (rasterize, solve-packing), :mod:`.pnm`
(pnm, compare) and :mod:`.study` (study).
"""
from ._main import build_parser, main

__all__ = ["main", "build_parser"]

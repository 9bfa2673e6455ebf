"""``voxperm`` entry point and exit codes.

Exit codes: 0 success (a non-percolating image is a success with k = 0);
1 a bug (any exception that is not voxperm's own, shown with its traceback);
2 bad input, usage or set-up (:class:`~voxperm.errors.InputError`,
:class:`~voxperm.errors.MissingDependencyError`); 3 numerical failure (the
solver did not converge, the DEM integration blew up); 4 a DEM run did not
settle within its limits.
"""
from __future__ import annotations

import argparse
import sys

from .._version import __version__
from ..errors import VoxpermError
from . import dem, image, pnm, raster, study

GROUPS = (image, dem, raster, pnm, study)
"""Command groups, in the order ``voxperm --help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``voxperm`` with every subcommand.

    Returns
    -------
    argparse.ArgumentParser
    """
    p = argparse.ArgumentParser(prog="voxperm", description="Directional permeability of porous "
                                "media from 3D voxel images (1 = pore).")
    p.add_argument("--version", action="version", version=f"voxperm {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.register(sub)
    return p


def main(argv=None) -> int:
    """Run ``voxperm`` with ``argv`` (default ``sys.argv[1:]``).

    Parameters
    ----------
    argv : list of str, optional
        Arguments after the program name.

    Returns
    -------
    int
        The exit code (see the module docstring).
    """
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except VoxpermError as e:
        print(f"voxperm: error: {e}", file=sys.stderr)
        return e.exit_code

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
import re

from .._version import __version__
from ..errors import VoxpermError
from . import dem, image, pnm, raster, study
from ._common import say_error

GROUPS = (image, dem, raster, pnm, study)
"""Command groups, in the order ``voxperm --help`` lists them."""


# library argument -> command-line option, where the two names differ in more than
# the dashes; every other `name` in a message becomes --name
FLAGS = {"percentile": "--size-percentile", "out_dir": "--out", "levels": "--refine",
         "max_steps_per_stage": "--max-steps", "stresses_mpa": "--stress-mpa"}


def cli_message(text: str) -> str:
    """A library message for the command line: each `argument` becomes its option.

    Library errors name the arguments of the Python functions in backticks
    (``pass `voxel_size` in metres``); on the command line the same argument
    is an option (``--voxel-size``).

    Parameters
    ----------
    text : str
        The message of a :class:`~voxperm.errors.VoxpermError`.

    Returns
    -------
    str

    Examples
    --------
    >>> cli_message("pass `voxel_size` in metres, or `percentile` 0..100")
    'pass --voxel-size in metres, or --size-percentile 0..100'
    """
    return re.sub(r"`([a-z][a-z0-9_]*)`",
                  lambda m: FLAGS.get(m.group(1), "--" + m.group(1).replace("_", "-")), text)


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
        say_error(cli_message(str(e)))
        return e.exit_code

"""``voxperm`` entry point and exit codes.

Exit codes: 0 success (a non-percolating image is a success with k = 0);
1 a bug (any exception that is not voxperm's own, shown with its traceback);
2 bad input, usage or set-up (:class:`~voxperm.errors.InputError`,
:class:`~voxperm.errors.MissingDependencyError`); 3 numerical failure (the
solver did not converge, the DEM integration blew up); 4 a DEM run did not
settle within its limits; 5 out of memory; 130 interrupted (Ctrl-C): what was finished
is kept (the axes solved so far in ``--json``, the last DEM checkpoint, finished stages),
and the same command with ``--resume`` continues.
"""
from __future__ import annotations

import argparse
import re

from .._version import __version__
from ..errors import InputError, VoxpermError
from . import dem, image, pnm, raster, study, view
from ._common import say_error

GROUPS = (image, view, dem, raster, pnm, study)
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
    for cmd in sub.choices.values():
        cmd.add_argument("--threads", type=int, metavar="N",
                         help="most compute threads (default: every core; the DEM uses all or one, "
                              "whichever runs faster); results do not depend on it")
    return p


def set_threads(n) -> None:
    """Use ``n`` numba threads (None: leave the default, every core).

    Parameters
    ----------
    n : int or None

    Raises
    ------
    InputError
        For a count below 1 or above the cores numba was started with.
    """
    if n is None:
        return
    import numba

    top = numba.config.NUMBA_NUM_THREADS
    if not 1 <= n <= top:
        raise InputError(f"--threads {n} is outside 1 to {top} (the cores available): pick one in that range")
    numba.set_num_threads(n)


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
        set_threads(getattr(args, "threads", None))
        return args.func(args)
    except VoxpermError as e:
        say_error(cli_message(str(e)))
        return e.exit_code
    except KeyboardInterrupt:
        say_error(interrupted_message(args))
        return 130
    except SystemError as e:
        # Ctrl-C inside a compiled kernel: numba reports the pending KeyboardInterrupt as a
        # SystemError ("returned a result with an exception set") chained to it
        if not _caused_by_interrupt(e):
            raise
        say_error(interrupted_message(args))
        return 130


def _caused_by_interrupt(e: BaseException) -> bool:
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def interrupted_message(args) -> str:
    """The one line a command stopped by Ctrl-C ends with: what is kept and how to go on.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    str

    Examples
    --------
    >>> interrupted_message(argparse.Namespace(command="solve", json="k.json", resume=False))
    'interrupted: the axes finished so far are in k.json; continue with the same command and --resume'
    """
    json_out = getattr(args, "json", None)
    if json_out and hasattr(args, "resume") and getattr(args, "command", None) == "solve":
        return (f"interrupted: the axes finished so far are in {json_out}; continue with the same "
                "command and --resume")
    if hasattr(args, "resume"):
        return ("interrupted: finished work is kept (checkpoints, finished stages or runs); continue "
                "with the same command and --resume")
    return "interrupted: nothing finished was lost; run the command again"

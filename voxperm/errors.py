"""voxperm's error types.

Every error voxperm raises on purpose is a :class:`VoxpermError`; its message
names the argument at fault and the fix.  The command line maps them to exit
codes, one meaning each: 2 bad input or set-up, 3 numerical failure, 4 a DEM run
that did not settle, 5 out of memory during a run (an MPI rank; a solve refused
before it starts for its memory estimate is bad input, 2); any other exception is
a bug and is shown with its traceback (exit 1).
"""

__all__ = ["VoxpermError", "InputError", "MissingDependencyError", "NumericalError", "NotSettledError",
           "OutOfMemoryError"]


class VoxpermError(Exception):
    """Base of the errors voxperm raises on purpose."""

    exit_code = 2


class InputError(VoxpermError, ValueError):
    """An argument, file or configuration that cannot be used as given."""


class MissingDependencyError(VoxpermError, ImportError):
    """An optional stack (PNM, viz, study, MPI) is not installed; the message says how to install it."""


class NumericalError(VoxpermError, RuntimeError):
    """A computation failed numerically (no convergence, an unstable integration)."""

    exit_code = 3


class NotSettledError(VoxpermError, RuntimeError):
    """A DEM run stopped at its time or step limit before reaching equilibrium."""

    exit_code = 4


class OutOfMemoryError(VoxpermError, MemoryError):
    """A run ran out of memory part-way (e.g. one MPI rank); the message names where and the fix."""

    exit_code = 5

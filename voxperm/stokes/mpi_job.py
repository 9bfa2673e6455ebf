"""One PETSc solve as its own MPI job: how a study (or any script) sends a solve to N ranks.

:func:`run_mpi_solve` launches ``LAUNCHER python -m voxperm.stokes.mpi_job ARGS OUT``,
where ``LAUNCHER`` is ``mpiexec -n {ranks}`` by default and may be any command
that starts an MPI job (``srun -n {ranks}`` inside a Slurm allocation, a
cluster's ``mpirun`` wrapper).  Every rank reads its slab of the image file;
rank 0 writes the result's JSON (:meth:`~voxperm.stokes.PermeabilityResult.to_dict`).
"""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

from ..errors import InputError, NumericalError
from ..io.images import write_json

__all__ = ["run_mpi_solve", "child_env", "DEFAULT_LAUNCHER"]

DEFAULT_LAUNCHER = "mpiexec -n {ranks}"
"""The command that starts ``ranks`` MPI processes (``{ranks}`` is filled in)."""


def run_mpi_solve(image, axis, ranks: int = 2, launcher: str = DEFAULT_LAUNCHER,
                  timeout: float | None = None, **kw) -> dict:
    """Solve ``image`` along ``axis`` with the PETSc backend as an MPI job of ``ranks`` ranks.

    Parameters
    ----------
    image : str or Path
        An image file readable by slabs (``.h5``; see :mod:`voxperm.io.slabs`).
    axis : str
        Flow axis, or ``'all'``.
    ranks : int
        MPI ranks.
    launcher : str
        Command that starts the job; ``{ranks}`` is replaced by ``ranks``.  As
        root in a container Open MPI also needs ``--allow-run-as-root``.
    timeout : float, optional
        Seconds before the job is killed.
    **kw
        Keyword arguments of :func:`voxperm.stokes.petsc.petsc_permeability`
        (``bc``, ``rtol``, ``viscosity``, ``options``, ...).

    Returns
    -------
    dict
        The result in the JSON schema of ``voxperm solve --json``.

    Raises
    ------
    InputError
        For fewer than 1 rank or a launcher that cannot be started.
    NumericalError
        When the job fails (its exit code and last error line are named).
    """
    if int(ranks) < 1:
        raise InputError(f"`mpi_ranks` must be at least 1, got {ranks}")
    cmd = shlex.split(launcher.format(ranks=int(ranks)))
    env = child_env()
    with tempfile.TemporaryDirectory(prefix="voxperm-mpi-") as tmp:
        args, out = Path(tmp) / "args.json", Path(tmp) / "result.json"
        args.write_text(json.dumps(dict(image=str(image), axis=axis, **kw)))
        try:
            r = subprocess.run([*cmd, sys.executable, "-m", "voxperm.stokes.mpi_job", str(args), str(out)],
                               capture_output=True, text=True, stdin=subprocess.DEVNULL,
                               timeout=timeout, env=env)
        except FileNotFoundError:
            raise InputError(f"MPI launcher {cmd[0]!r} not found: run make mpi, or set `mpi_launcher` "
                             "to your cluster's command (e.g. \"srun -n {ranks}\")") from None
        if r.returncode != 0 or not out.exists():
            lines = [ln for ln in r.stderr.splitlines() if "error" in ln.lower()] or r.stderr.splitlines()
            raise NumericalError(f"MPI solve of {image} along {axis} on {ranks} ranks failed "
                                 f"(exit {r.returncode}): {lines[-1] if lines else 'no message'}")
        return json.loads(out.read_text())


def child_env() -> dict:
    """This process's environment for a new MPI job it starts.

    A process that initialised MPI itself (petsc4py or mpi4py import it as an
    MPI singleton) holds Open MPI's ``OMPI_``/``PMIX_``/``OPAL_`` variables; passed
    on, they make the child ``mpiexec`` think it runs inside that job.

    Returns
    -------
    dict
    """
    return {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}


def _main(argv):
    args = json.loads(Path(argv[0]).read_text())
    from .petsc import petsc_permeability

    res = petsc_permeability(args.pop("image"), axis=args.pop("axis"), **args)
    from mpi4py import MPI

    if MPI.COMM_WORLD.Get_rank() == 0:
        write_json(argv[1], res.to_dict())


if __name__ == "__main__":
    _main(sys.argv[1:])

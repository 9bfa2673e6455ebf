"""The MAC Stokes system solved by PETSc (``backend="petsc"``; ``make mpi`` installs it).

The system is the serial backend's, assembled by :func:`voxperm.stokes.mac.assemble`
(same stencil, boundary rules and unknown numbering), handed to PETSc as one AIJ
matrix, and solved by FGMRES with a ``PCFIELDSPLIT`` Schur preconditioner:

* upper block-triangular factorisation, velocity block by algebraic multigrid
  (hypre BoomerAMG where PETSc has it, else GAMG);
* the Schur complement approximated by ``selfp``, ``-G^T diag(A)^{-1} G``
  (the SIMPLE-type approximation), itself by algebraic multigrid.

FGMRES is right-preconditioned, so its residual is the true one; the true
relative residual is also recomputed after the solve.  Every PETSc option can
be changed: ``options`` (a string such as ``"-ksp_monitor -fieldsplit_0_pc_type
gamg"``) or the ``PETSC_OPTIONS`` environment variable, which PETSc reads
itself.

This version runs on one MPI rank: the image and the system are held whole by
that rank.  Distributing the image by slabs across ranks is not written yet,
and a run on more ranks is refused with a clear message.
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import InputError, MissingDependencyError
from .solver import ConvergenceError, SolveInfo

__all__ = ["petsc_available", "petsc_solve", "DEFAULT_OPTIONS"]

DEFAULT_OPTIONS = {
    "ksp_type": "fgmres",
    "ksp_gmres_restart": "100",
    "pc_type": "fieldsplit",
    "pc_fieldsplit_type": "schur",
    "pc_fieldsplit_schur_fact_type": "upper",
    "pc_fieldsplit_schur_precondition": "selfp",
    "fieldsplit_0_ksp_type": "preonly",
    "fieldsplit_1_ksp_type": "preonly",
}
"""Options set unless the caller (``options`` or ``PETSC_OPTIONS``) sets them."""


def _petsc():
    try:
        import petsc4py
        petsc4py.init()
        from petsc4py import PETSc
    except ImportError as e:
        raise MissingDependencyError(f"the PETSc backend needs petsc4py ({e}): run make mpi") from None
    return PETSc


def petsc_available() -> bool:
    """Whether petsc4py is installed (checked without importing it, so MPI is not initialised).

    Returns
    -------
    bool
    """
    import importlib.util
    try:
        return importlib.util.find_spec("petsc4py") is not None
    except (ImportError, ValueError):
        return False


def _amg(PETSc) -> str:
    """hypre BoomerAMG where this PETSc has it, else PETSc's own GAMG."""
    try:
        pc = PETSc.PC().create(comm=PETSc.COMM_SELF)
        pc.setType("hypre")
        pc.destroy()
        return "hypre"
    except PETSc.Error:
        return "gamg"


def _set_defaults(PETSc, opts, amg):
    defaults = dict(DEFAULT_OPTIONS, fieldsplit_0_pc_type=amg, fieldsplit_1_pc_type=amg)
    for k, v in defaults.items():
        if not opts.hasName(k):
            opts.setValue(k, v)


def petsc_solve(system, rtol: float = 1e-6, maxiter: int = 2000, options: str | None = None,
                label: str = ""):
    """Solve the saddle-point system of ``system`` with PETSc.

    Parameters
    ----------
    system : MacSystem
        Its matrices must still be held (not released).
    rtol : float
        Target relative residual ``||b - K x|| / ||b||``.
    maxiter : int
        Largest number of Krylov iterations.
    options : str, optional
        PETSc options for this solve, e.g. ``"-ksp_monitor -fieldsplit_0_pc_type gamg"``;
        they take precedence over :data:`DEFAULT_OPTIONS`.
    label : str
        Named in error messages (the axis).

    Returns
    -------
    x : ndarray
        The solution (velocities of the x, y, z faces, then pressures).
    info : SolveInfo
        Iterations, the true relative residual, times, and PETSc's converged
        reason as ``reason``.

    Raises
    ------
    MissingDependencyError
        Without petsc4py ("run make mpi").
    InputError
        On more than one MPI rank (not supported yet), or with released matrices.
    ConvergenceError
        When PETSc's KSP stops without converging (the reason is named).
    """
    PETSc = _petsc()
    comm = PETSc.COMM_WORLD
    if comm.getSize() > 1:
        raise InputError(f"the PETSc backend runs on one MPI rank so far (got {comm.getSize()}): "
                         "run it without mpiexec, or with -n 1")
    if system.A is None:
        raise InputError("the MAC system's matrices were released: assemble it again for PETSc")
    t0 = time.perf_counter()
    K = system.matrix().tocsr()
    K.sort_indices()
    b = system.rhs()
    n_u = int(sum(system.n_u))
    n = K.shape[0]
    opts = PETSc.Options()
    mine = _parse(options)
    before = set(opts.getAll())
    for k, v in mine:
        opts.setValue(k, v)
    _set_defaults(PETSc, opts, _amg(PETSc))
    added = set(opts.getAll()) - before          # removed again after the solve
    A = PETSc.Mat().createAIJ(size=K.shape, csr=(K.indptr.astype(PETSc.IntType),
                                                 K.indices.astype(PETSc.IntType), K.data), comm=comm)
    A.assemble()
    ksp = PETSc.KSP().create(comm=comm)
    ksp.setOperators(A)
    pc = ksp.getPC()
    pc.setType("fieldsplit")
    is_u = PETSc.IS().createStride(n_u, 0, 1, comm=comm)
    is_p = PETSc.IS().createStride(n - n_u, n_u, 1, comm=comm)
    pc.setFieldSplitIS(("0", is_u), ("1", is_p))
    ksp.setTolerances(rtol=rtol, atol=0.0, max_it=int(maxiter))
    ksp.setFromOptions()
    ksp.setUp()
    setup = time.perf_counter() - t0
    bv, xv = A.createVecs()
    bv.setArray(b)
    xv.set(0.0)
    t1 = time.perf_counter()
    ksp.solve(bv, xv)
    x = xv.getArray().copy()
    reason = ksp.getConvergedReason()
    its = ksp.getIterationNumber()
    res = float(np.linalg.norm(b - K @ x) / max(np.linalg.norm(b), 1e-300))
    name = _reason_name(PETSc, reason)
    info = SolveInfo(iterations=int(its), relative_residual=res, converged=reason > 0 and res <= 10 * rtol,
                     reason=name, setup_seconds=setup, solve_seconds=time.perf_counter() - t1,
                     dofs=int(n), schur="petsc-selfp")
    for obj in (ksp, A, bv, xv, is_u, is_p):
        obj.destroy()
    for k in added:
        opts.delValue(k)
    if reason <= 0:
        raise ConvergenceError(f"PETSc KSP stopped without converging{' along ' + label if label else ''}: "
                               f"{name} after {its} iterations (relative residual {res:.2e}, "
                               f"target {rtol:.0e}); raise `maxiter` or change the PETSc options", info)
    return x, info


def _parse(options):
    """``"-a 1 -b -c x"`` -> [("a", "1"), ("b", ""), ("c", "x")]."""
    out, toks = [], (options or "").split()
    i = 0
    while i < len(toks):
        key = toks[i]
        if not key.startswith("-"):
            raise InputError(f"PETSc option {key!r} does not start with '-': write e.g. "
                             "\"-ksp_monitor -fieldsplit_0_pc_type gamg\"")
        val = ""
        if i + 1 < len(toks) and not (toks[i + 1].startswith("-") and not _number(toks[i + 1])):
            val = toks[i + 1]
            i += 1
        out.append((key.lstrip("-"), val))
        i += 1
    return out


def _number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _reason_name(PETSc, reason):
    names = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}
    return names.get(reason, str(reason))

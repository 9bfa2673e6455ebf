"""The MAC Stokes system solved by PETSc, on one or many MPI ranks (``make mpi`` installs it).

``mpiexec -n N voxperm solve IMAGE.h5 --backend petsc`` (or
:func:`petsc_permeability` run under ``mpiexec``) splits the image into slabs
of x-layers, one per rank (:mod:`voxperm.stokes.slabs`): each rank reads only
its slab from the file, the connected pore space is found across the ranks,
and each rank assembles its rows of the serial backend's MAC system (same
stencil and boundary rules; unknowns numbered rank by rank) into one
distributed PETSc AIJ matrix.  It is solved by GMRES (restart 30) with a
``PCFIELDSPLIT`` Schur preconditioner:

* upper block-triangular factorisation, velocity block by algebraic multigrid
  (hypre BoomerAMG where PETSc has it, else GAMG);
* the Schur complement approximated by ``selfp``, ``-G^T diag(A)^{-1} G``
  (the SIMPLE-type approximation), itself by algebraic multigrid.

GMRES is right-preconditioned, so its residual is the true one (the
preconditioner is fixed: one AMG V-cycle per block; make the inner solves
iterative only together with ``-ksp_type fgmres``); the true
relative residual is also recomputed after the solve.  Every PETSc option can
be changed: ``options`` (a string such as ``"-ksp_monitor -fieldsplit_0_pc_type
gamg"``) or the ``PETSC_OPTIONS`` environment variable, which PETSc reads
itself.

Rank 0 holds the result; every rank returns it.  A rank that runs out of memory
prints its number and aborts the MPI job (the other ranks would otherwise wait
forever in the next collective call).
"""
from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import InputError, MissingDependencyError, OutOfMemoryError, VoxpermError
from ..progress import progress_bar
from ..io.images import ImageError, check_pore, parse_voxel_size, write_json
from ..io.slabs import image_layout, read_slab, split_layers
from ..porespace import AXES, axis_indices
from ..units import peak_memory_mb
from .darcy import DarcyFlow, check_positive, darcy_drive, thin_faces
from .results import (FINGERPRINT_KEYS, AxisResult, PermeabilityResult, checkpoint_json, checkpointed_axes,
                      permeability_tensor)
from .slabs import Slab, SlabNumbering, connected_slab, ghost_layers, slab_rows
from .solver import ConvergenceError, SolveInfo

__all__ = ["petsc_available", "petsc_permeability", "slab_fingerprint", "DEFAULT_OPTIONS", "RankMemoryError"]

DEFAULT_OPTIONS = {
    "ksp_type": "gmres",
    "ksp_pc_side": "right",
    "ksp_gmres_restart": "30",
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


HYPRE_OPTIONS = {"coarsen_type": "PMIS", "interp_type": "ext+i", "agg_nl": "1"}
"""BoomerAMG settings of both blocks where PETSc has hypre: PMIS coarsening with
extended+i interpolation and one level of aggressive coarsening, the settings
hypre's manual suggests for 3D problems (lower operator complexity).  Measured on
the 96³ dense pack on 2 ranks (rtol 1e-6): 27 iterations and 8.4 s against 46
and 26 s with BoomerAMG's defaults, and 12 % less memory."""


def _set_defaults(PETSc, opts, amg):
    defaults = dict(DEFAULT_OPTIONS, fieldsplit_0_pc_type=amg, fieldsplit_1_pc_type=amg)
    if amg == "hypre":
        for blk in ("0", "1"):
            defaults.update({f"fieldsplit_{blk}_pc_hypre_boomeramg_{k}": v for k, v in HYPRE_OPTIONS.items()})
    for k, v in defaults.items():
        if not opts.hasName(k):
            opts.setValue(k, v)


class RankMemoryError(OutOfMemoryError):
    """An MPI rank ran out of memory (raised on one rank; with more, the job is aborted
    with the same exit code, 5)."""


@contextmanager
def _memory_guard(mcomm, slab, what):
    """Name the rank that runs out of memory; with several ranks, abort the job."""
    try:
        yield
    except Exception as e:   # noqa: BLE001 - MemoryError, or PETSc's "out of memory" (error 55)
        if not (isinstance(e, MemoryError) or getattr(e, "ierr", None) == 55):
            raise
        msg = (f"MPI rank {slab.rank} of {slab.size} ran out of memory while {what} (its slab: "
               f"x-layers {slab.x0}:{slab.x1} of {slab.shape[0]}): run on more ranks, or on nodes "
               "with more memory per rank")
        if slab.size == 1:
            raise RankMemoryError(msg) from None
        print(f"voxperm: error: {msg}", file=sys.stderr, flush=True)
        mcomm.Abort(RankMemoryError.exit_code)


@contextmanager
def _options(PETSc, options):
    """Set ``options`` and the defaults for one solve; remove what was added afterwards."""
    opts = PETSc.Options()
    mine = _parse(options)
    before = set(opts.getAll())
    for k, v in mine:
        opts.setValue(k, v)
    _set_defaults(PETSc, opts, _amg(PETSc))
    added = set(opts.getAll()) - before
    try:
        yield opts
    finally:
        for k in added:
            opts.delValue(k)


def _read_local(image, slab, read_kw, mcomm):
    """This rank's slab of the image (an array all ranks hold, or a file read by slab);
    an input error on any rank is raised on all of them."""
    err = None
    pore = None
    with _memory_guard(mcomm, slab, "reading its slab"):
        try:
            if isinstance(image, np.ndarray):
                pore = np.ascontiguousarray(image[slab.x0:slab.x1])
            else:
                layout, source = image
                pore = read_slab(source, layout, slab.x0, slab.x1, **read_kw)
        except VoxpermError as e:
            err = (type(e), str(e))
    errs = mcomm.allgather(err)
    for e in errs:
        if e is not None:
            raise e[0](e[1])
    return pore


def _layout(image, voxel_size, read_kw):
    """Shape, voxel size and what to read, from an array or a file."""
    if isinstance(image, np.ndarray) or not isinstance(image, (str, Path)) and hasattr(image, "shape"):
        pore = check_pore(image)
        if voxel_size is None:
            raise ImageError("`voxel_size` is required with an array: pass the voxel edge in metres")
        return pore.shape, parse_voxel_size(voxel_size), pore, str(type(image).__name__)
    lay_kw = {k: read_kw.pop(k) for k in ("dataset", "shape", "dtype", "order") if k in read_kw}
    layout = image_layout(image, voxel_size=voxel_size, **lay_kw)
    if layout.voxel_size is None:
        raise ImageError(f"{layout.source} has no voxel size: pass `voxel_size` in metres")
    return layout.shape, layout.voxel_size, (layout, image), layout.source


def petsc_permeability(image, voxel_size=None, axis="z", bc: str = "walls", *,
                       viscosity: float = 1e-3, fluid: str = "liquid", p_in: float | None = None,
                       p_out: float | None = None, density: float | None = None,
                       rtol: float = 1e-6, maxiter: int = 2000, wall: str = "corner",
                       options: str | None = None, progress: bool = False,
                       checkpoint=None, resume: bool = False, log=None,
                       **read_kw) -> PermeabilityResult:
    """Directional permeability by PETSc on every rank of ``mpiexec`` (or on one process).

    Parameters
    ----------
    image : ndarray of bool, or str or Path or file object
        The image: an array every rank holds (each takes its slab), or an
        ``.h5`` file (or C-order ``.raw``) of which each rank reads only its slab.
    voxel_size : float or sequence of 3 float, optional
        Metres; required for arrays and for files that have none.
    axis, bc, viscosity, fluid, p_in, p_out, density, rtol, maxiter, wall
        As for :func:`voxperm.stokes.permeability`.
    options : str, optional
        PETSc options for this solve, e.g. ``"-ksp_monitor -fieldsplit_0_pc_type gamg"``;
        they take precedence over :data:`DEFAULT_OPTIONS` (``PETSC_OPTIONS`` works too).
    progress : bool
        A progress bar of the residual on rank 0.
    checkpoint : str or Path, optional
        JSON file that rank 0 writes after every axis (the schema of
        :meth:`PermeabilityResult.to_dict` plus ``source`` and ``fingerprint``).
    resume : bool
        Reuse the axes ``checkpoint`` holds when it was made from the same image
        and settings (a fingerprint of every x-layer, whatever the rank count).
    log : callable, optional
        Called on rank 0 with a line of text when axes are reused.
    **read_kw
        ``dataset``, ``pore_value``, ``threshold``, ``pore``, and ``shape``,
        ``dtype``, ``order`` of a ``.raw`` file.

    Returns
    -------
    PermeabilityResult
        ``backend='petsc'``, ``ranks``, ``peak_memory_per_rank_mb``; each axis
        carries PETSc's converged reason as ``solver_reason``.

    Raises
    ------
    MissingDependencyError
        Without petsc4py ("run make mpi").
    ImageError
        For a bad image, or a slab split that leaves a rank fewer than 2 layers.
    ConvergenceError
        When PETSc's KSP stops without converging (its reason is named).
    RankMemoryError
        When the only rank runs out of memory (with several, the job is aborted
        after the rank's number is printed).
    """
    unknown = set(read_kw) - {"dataset", "pore_value", "threshold", "pore", "shape", "dtype", "order"}
    if unknown:
        raise InputError(f"unknown argument(s) {sorted(unknown)} of petsc_permeability: the reading "
                         "options are dataset, pore_value, threshold, pore, shape, dtype, order")
    PETSc = _petsc()
    comm = PETSc.COMM_WORLD
    mcomm = comm.tompi4py()
    shape, vs, what, source = _layout(image, voxel_size, dict(read_kw))
    read_kw = {k: v for k, v in read_kw.items() if k in ("pore_value", "threshold", "pore")}
    slab = Slab(comm.getRank(), comm.getSize(), split_layers(shape[0], comm.getSize()), tuple(shape))
    mu = check_positive(viscosity, "viscosity", "pass `viscosity` in Pa s, e.g. 1e-3 for water")
    if bc not in ("walls", "periodic"):
        raise ImageError(f"unknown boundary condition {bc!r}: use `bc` walls or periodic")
    if fluid not in ("liquid", "gas"):
        raise ImageError(f"unknown fluid {fluid!r}: use `fluid` liquid or gas")
    p_in, p_out, drive, rho = darcy_drive(fluid, p_in, p_out, density)
    pore = _read_local(what, slab, read_kw, mcomm)
    n_pore = mcomm.allreduce(int(pore.sum()))
    n_all = int(np.prod(shape))
    if n_pore == 0:
        raise ImageError("image has no pore voxels (all solid): check `pore_value` or `threshold`")
    if bc == "periodic" and n_pore == n_all:
        raise ImageError("image has no solid voxels: with `bc` periodic the permeability is "
                         "infinite; use `bc` walls for an empty box")
    h_ref = min(vs)
    spacing = tuple(v / h_ref for v in vs)
    flow = DarcyFlow(tuple(shape), spacing, h_ref, bc, fluid, mu, rho, drive, p_out)
    axes = [AXES[a] for a in axis_indices(axis)]
    settings = dict(bc=bc, fluid=fluid, p_in=p_in, p_out=p_out, viscosity=mu, density=density,
                    rtol=rtol, schur=None, wall=wall, backend="petsc")
    fp = slab_fingerprint(pore, mcomm, shape, vs, settings) if checkpoint is not None else None
    done = checkpointed_axes(checkpoint, fp, axes) if resume and checkpoint and Path(checkpoint).exists() else {}
    if done and log is not None and slab.rank == 0:
        log(f"resuming: axes {', '.join(done)} already solved in {checkpoint}")

    def result(axes_now):
        mems = mcomm.allgather(peak_memory_mb())
        res = PermeabilityResult(shape=tuple(shape), voxel_size_m=tuple(vs), porosity=n_pore / n_all,
                                 bc=bc, axes=axes_now, peak_memory_mb=float(max(mems)), fluid=fluid,
                                 viscosity_pa_s=mu, p_in_pa=p_in, p_out_pa=p_out, backend="petsc",
                                 ranks=slab.size, peak_memory_per_rank_mb=[float(m) for m in mems])
        res.tensor_m2 = permeability_tensor(res, list(axes_now))
        if checkpoint is not None and slab.rank == 0:
            write_json(checkpoint, checkpoint_json(res, list(axes_now), str(source), fp))
        return res

    results = {}
    for name in axes:
        results[name] = done.get(name) or _solve_axis(PETSc, comm, mcomm, pore, slab, bc, AXES.index(name),
                                                      spacing, flow, wall, rtol, maxiter, options,
                                                      progress, n_all)
        res = result(dict(results))
    return res


def slab_fingerprint(pore, mcomm, shape, voxel_size, settings) -> str:
    """A fingerprint of the whole image and the settings, from every rank's layers.

    Each x-layer is hashed on the rank that holds it; the digests, in layer
    order, are hashed again, so the fingerprint does not depend on the number
    of ranks.

    Parameters
    ----------
    pore : ndarray of bool
        This rank's slab.
    mcomm : mpi4py.MPI.Comm
    shape : tuple of int
    voxel_size : sequence of 3 float
    settings : dict
        The settings that change k (as :func:`voxperm.stokes.axes.fingerprint`).

    Returns
    -------
    str
        16 hex digits.
    """
    import hashlib

    mine = b"".join(hashlib.sha256(np.packbits(layer).tobytes()).digest() for layer in pore)
    h = hashlib.sha256(b"".join(mcomm.allgather(mine)))
    h.update(repr((tuple(shape), tuple(float(v) for v in voxel_size),
                   tuple(settings.get(k) for k in FINGERPRINT_KEYS))).encode())
    return h.hexdigest()[:16]


def _solve_axis(PETSc, comm, mcomm, pore, slab, bc, a, spacing, flow, wall, rtol, maxiter,
                options, progress, n_all):
    """Connectivity, assembly, solve and measurement of one axis on every rank."""
    name = AXES[a]
    periodic = bc == "periodic"
    t0 = time.perf_counter()
    with _memory_guard(mcomm, slab, f"finding the connected pore space along {name}"):
        fluid, pinned = connected_slab(pore, slab, bc, a, mcomm)
    n_conn = mcomm.allreduce(int(fluid.sum()))
    if n_conn == 0:
        return AxisResult(axis=name, k_m2=0.0, k_mD=0.0, percolates=False, connected_porosity=0.0,
                          seconds=time.perf_counter() - t0,
                          message=f"image does not percolate along {name}: k = 0")
    with _memory_guard(mcomm, slab, f"assembling its rows along {name}"):
        ext, g_lo, _ = ghost_layers(fluid, slab, periodic, mcomm)
        ext_pin, _, _ = ghost_layers(pinned, slab, periodic, mcomm)
        num = SlabNumbering(ext, ext_pin, g_lo, slab, bc, a, mcomm)
        rows = slab_rows(num, spacing, wall=wall)
    x, info = _ksp_solve(PETSc, comm, mcomm, slab, num, rows, rtol, maxiter, options, progress,
                         name, t0)
    planes, sums, thin = _measure(mcomm, num, rows, x, a, spacing)
    m = flow.measure_sums(planes, sums, a)
    return flow.axis_result(name, m, info, n_conn / n_all, time.perf_counter() - t0, thin)


def _ksp_solve(PETSc, comm, mcomm, slab, num, rows, rtol, maxiter, options, progress, label, t0):
    """Build the distributed matrix and solve it with FGMRES + fieldsplit Schur."""
    IT = PETSc.IntType
    n, N = num.n_local, num.n_global
    n_u = int(sum(num.n_u_local))
    with _options(PETSc, options), _memory_guard(mcomm, slab, f"setting up PETSc along {label}"):
        A = PETSc.Mat().createAIJ(size=((n, N), (n, N)), comm=comm,
                                  csr=(rows.indptr.astype(IT), rows.indices.astype(IT), rows.data))
        A.assemble()
        ksp = PETSc.KSP().create(comm=comm)
        ksp.setOperators(A)
        pc = ksp.getPC()
        pc.setType("fieldsplit")
        is_u = PETSc.IS().createStride(n_u, num.start, 1, comm=comm)
        is_p = PETSc.IS().createStride(n - n_u, num.start + n_u, 1, comm=comm)
        pc.setFieldSplitIS(("0", is_u), ("1", is_p))
        ksp.setTolerances(rtol=rtol, atol=0.0, max_it=int(maxiter))
        ksp.setFromOptions()
        bar = _progress_bar(ksp, progress and slab.rank == 0, label, rtol)
        ksp.setUp()
        setup = time.perf_counter() - t0
        bv, xv = A.createVecs()
        bv.setArray(rows.rhs)
        xv.set(0.0)
        t1 = time.perf_counter()
        ksp.solve(bv, xv)
        if bar is not None:
            bar.close()
        x = xv.getArray().copy()
        rv = bv.duplicate()
        A.mult(xv, rv)
        rv.aypx(-1.0, bv)
        res = float(rv.norm() / max(bv.norm(), 1e-300))
        reason, its = ksp.getConvergedReason(), ksp.getIterationNumber()
        for obj in (ksp, A, bv, xv, rv, is_u, is_p):
            obj.destroy()
    name = _reason_name(PETSc, reason)
    info = SolveInfo(iterations=int(its), relative_residual=res, converged=reason > 0 and res <= 10 * rtol,
                     reason=name, setup_seconds=setup, solve_seconds=time.perf_counter() - t1,
                     dofs=int(N), schur="petsc-selfp")
    if reason <= 0:
        raise ConvergenceError(f"PETSc KSP stopped without converging along {label} on "
                               f"{slab.size} rank(s): {name} after {its} iterations (relative "
                               f"residual {res:.2e}, target {rtol:.0e}); raise `maxiter` or change "
                               "the PETSc options", info)
    return x, info


def _progress_bar(ksp, show, label, rtol):
    """A progress bar of -log10(residual / initial residual) towards -log10(rtol)."""
    if not show:
        return None
    goal = max(1.0, -np.log10(rtol))
    bar = progress_bar(total=round(goal, 1), desc=f"PETSc {label}", unit="decades", leave=False, fmt="{:.1f}",
                       bar_format="{desc}: {bar} {n:.1f}/{total:.1f} decades [{elapsed}, {postfix}]")
    state = {"r0": None}

    def monitor(_ksp, its, rnorm):
        if state["r0"] is None:
            state["r0"] = max(rnorm, 1e-300)
        dec = round(min(goal, max(0.0, -np.log10(max(rnorm, 1e-300) / state["r0"]))), 1)
        bar.set_postfix_str(f"it {its}", refresh=False)
        bar.update(dec - bar.n)

    ksp.setMonitor(monitor)
    return bar


def _measure(mcomm, num, rows, x, a, spacing):
    """Plane fluxes along ``a``, the weighted velocity sums and the thin-channel share,
    added up over the ranks."""
    from mpi4py import MPI

    cell_volume = float(np.prod(spacing))
    offs = np.concatenate([[0], np.cumsum(num.n_u_local)])
    us = [x[offs[d]:offs[d + 1]] for d in range(3)]
    sums = mcomm.allreduce(np.array([float((us[d] * rows.weights[d]).sum()) for d in range(3)]),
                           op=MPI.SUM)
    own = num.owned[a]
    fid = num.fid[a]
    exists = fid[own] >= 0
    u_grid = np.zeros(exists.shape)
    u_grid[exists] = us[a]
    g = cell_volume / spacing[a]
    if a == 0:
        n_planes = num.slab.shape[0] + (0 if num.periodic else 1)
        planes = np.zeros(n_planes)
        planes[num.global_layer0 + own.start:num.global_layer0 + own.stop] = u_grid.sum(axis=(1, 2)) * g
    else:
        other = tuple(e for e in range(3) if e != a)
        planes = u_grid.sum(axis=other) * g
    planes = mcomm.allreduce(planes, op=MPI.SUM)
    thin = thin_faces(fid, a, num.periodic)
    w = np.abs(us[a])
    tot = mcomm.allreduce(np.array([w[thin[own][exists]].sum(), w.sum()]), op=MPI.SUM)
    return planes, list(sums), float(tot[0] / tot[1]) if tot[1] > 0 else 0.0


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

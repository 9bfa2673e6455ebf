"""The lean Stokes solver: matrix-free MAC operators, aggregation multigrid, bounded FGMRES.

Nothing of the fine level is assembled during the solve.  The system is
:class:`~voxperm.stokes.operators.MacOperator` (about 20 B per voxel); the
preconditioner is the block upper-triangular one of
:mod:`voxperm.stokes.precond`,

    p = -S~^-1 r_p,      u = A~^-1 (r_u - G p),

with one K-cycle of :class:`~voxperm.stokes.multigrid.AggregationMG` per
velocity component for ``A~^-1`` and, for ``S~^-1`` (``schur='lsc'``, the
default), the scaled least-squares commutator
``L^-1 (G^T D^-1 A D^-1 G) L^-1`` with ``L = G^T D^-1 G`` applied
matrix-free and inverted by the same multigrid.  The fine levels' CSR rows
exist only while their first coarse level is formed.

The cycles are nonlinear (K-cycles), so the Krylov method is flexible GMRES
(:func:`voxperm.stokes.krylov.gmres` with the preconditioned vectors kept);
its restart is chosen from a memory budget of ``KRYLOV_BYTES_PER_VOXEL``
(:func:`restart_for`), and shortened to ``SHORT_RESTART`` where the machine's available
memory would not hold it (:func:`lean_workspace`).
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from .krylov import BFLOAT16, Workspace
from .multigrid import DTYPE, AggregationMG, work_vectors
from .precond import SCHUR_CHOICES

__all__ = ["LeanPreconditioner", "KRYLOV_BYTES_PER_VOXEL", "LEAN_STALL_WINDOW", "restart_for",
           "lean_workspace", "short_of_memory", "SHORT_RESTART"]

KRYLOV_BYTES_PER_VOXEL = 32
"""Memory budget of the FGMRES basis, bytes per voxel of the image, counted at 8 B a step
and unknown in single precision (float32 ``V`` and ``Z``): the bfloat16 ``V`` and ``Z`` then
hold half of it at the same restart."""

MIN_RESTART, MAX_RESTART = 5, 40
"""The range of the restart :func:`restart_for` chooses.  Not below 5: at restart 3 the lean
solve of FiberForm 100^3 along x stalled (relative residual 0.83 after 101 iterations, at
rtol 1e-6 with a bfloat16 basis and at 1e-8 with a float64 one; the assembled solver then
took over), where restart 5 converges in 58 and 72 iterations.  On the dense packs and Berea
restart 3 would hold 4 B per unknown a step less (the 256^3 pack 2131 against 2317 MB with
23 against 22 iterations), which is why the memory check still falls back to it
(``SHORT_RESTART``) rather than refuse a solve."""
SHORT_RESTART = 3
"""The shortest restart a lean solve takes where the machine's memory is short
(:func:`lean_workspace`): the restart is shortened, down to this, until the rest of the
solve fits; where that stalls (FiberForm along x does at 3), the stall rule hands the axis
to the assembled solver, which says so."""

LEAN_STALL_WINDOW = 100
"""A lean solve whose residual falls by less than 10 % over this many iterations has
stalled: :func:`~voxperm.stokes.permeability` then solves that axis with the assembled solver."""


def restart_for(dofs: int, voxels: int, single: bool = True,
                budget: float = KRYLOV_BYTES_PER_VOXEL) -> int:
    """FGMRES restart whose basis fits ``budget`` bytes per voxel.

    Each step keeps one orthonormal vector and one preconditioned vector (float64 below
    ``rtol`` 1e-6, 16 B an unknown; bfloat16 above, 4 B, counted as 8 so the restarts are
    those of a float32 basis and the bfloat16 one holds half of it).

    Parameters
    ----------
    dofs : int
        Unknowns of the system.
    voxels : int
        Voxels of the image.
    single : bool
        Single-precision basis.
    budget : float
        Bytes per voxel.

    Returns
    -------
    int
        Between ``MIN_RESTART`` (5) and ``MAX_RESTART`` (40).

    Examples
    --------
    >>> restart_for(730_000, 1_000_000)
    5
    >>> restart_for(50_000, 1_000_000)
    40
    """
    per_step = (8 if single else 16) * max(dofs, 1)
    return int(min(MAX_RESTART, max(MIN_RESTART, budget * voxels // per_step - 1)))


def short_of_memory(dofs: int, restart: int, single: bool, memory: int) -> bool:
    """Whether the rest of a lean solve, at ``restart``, needs more than ``memory`` bytes.

    What the solve allocates once the preconditioner is built: the basis (``restart + 1``
    orthonormal vectors and ``restart`` preconditioned ones, bfloat16 or float64), the
    solution (float64), the product and, with a bfloat16 basis, the float32 slot each
    preconditioned vector is formed in, with
    30 % on top for the K-cycles' coarse-level work vectors and what the allocator keeps of
    them (a 128^3 pack's solve phase: 218 MB against 168 MB of those vectors, measured).

    Parameters
    ----------
    dofs, restart : int
    single : bool
        Single-precision basis.
    memory : int
        Bytes available.

    Returns
    -------
    bool
    """
    item, work = (2, 4 + 4) if single else (8, 8)
    need = ((restart + 1) * item + restart * item + 8 + work) * dofs * 1.3
    return need > memory


def lean_workspace(dofs: int, voxels: int, single: bool = True, restart: int | None = None,
                   memory: int | None = None) -> Workspace:
    """The FGMRES basis of a lean solve (see :func:`restart_for`).

    Parameters
    ----------
    dofs, voxels : int
    single : bool
    restart : int, optional
        Overrides the budget's choice.
    memory : int, optional
        Bytes still available to the process (e.g.
        :func:`~voxperm.stokes.memory.available_memory` once the preconditioner is
        built): the restart is shortened, down to ``SHORT_RESTART``, until the rest of
        the solve fits (:func:`short_of_memory`).

    Returns
    -------
    Workspace
    """
    dt = np.float32 if single else np.float64
    m = restart_for(dofs, voxels, single) if restart is None else int(restart)
    if restart is None and memory is not None:
        while m > SHORT_RESTART and short_of_memory(dofs, m, single, memory):
            m -= 1
    return Workspace(dofs, m, z_dtype=BFLOAT16 if single else dt, v_dtype=BFLOAT16 if single else dt)


class LeanPreconditioner:
    """Block-triangular multigrid preconditioner of a :class:`~voxperm.stokes.operators.MacOperator`.

    Parameters
    ----------
    op : MacOperator
    schur : {'lsc', 'simple', 'identity'}
        Pressure Schur-complement approximation (as in :mod:`voxperm.stokes.precond`).

    Attributes
    ----------
    setup_seconds : float
    precision : str
        ``'single'``: the cycles run in float32 (:data:`~voxperm.stokes.multigrid.DTYPE`).
    """

    precision = "single"
    accepts_single = True

    def __init__(self, op, schur: str = "lsc"):
        if schur not in SCHUR_CHOICES:
            raise InputError(f"unknown Schur approximation {schur!r}: use one of {SCHUR_CHOICES}")
        t0 = time.perf_counter()
        self.op, self.schur = op, schur
        self.n_u, self.n_p = list(op.n_u), op.n_p
        self._off = np.cumsum([0] + self.n_u)
        self._work = work_vectors(max(self.n_u + [self.n_p]))
        self.dinv, self.vel = [], []
        for d in range(3):
            diag = op.diagonal(d)
            self.dinv.append((1.0 / diag).astype(DTYPE))
            self.vel.append(self._mg_velocity(d, diag) if diag.size else None)
            del diag
        self.lap, self._lcoef = None, ()
        if schur != "identity" and self.n_p:
            # single-precision coefficients (each rounded once from its double sum) and a
            # single-precision CSR for level 1 only, then dropped
            self._lcoef = op.laplacian_coefficients(self.dinv, DTYPE)
            csr = op.laplacian_matrix(self._lcoef, DTYPE)
            block, bshape = op.blocks(None)
            self.lap = AggregationMG(lambda x, out: op.laplacian_compact(self._lcoef, x, out),
                                     (1.0 / self._lcoef[1]).astype(DTYPE), csr, block, bshape, self._work)
            del csr, block
        # work vector: LSC's velocity product, then r_u - G p (LSC's three scaled gradients
        # go to the velocity part of the output, which is written only afterwards)
        self._s = np.empty(max(self.n_u), DTYPE)
        self._p = np.empty(self.n_p, DTYPE)   # L^-1 rp, then (once the gradient read it) the LSC product
        self._r32 = self._o32 = None     # a double residual's single copy (rtol < 1e-6 only)
        self.setup_seconds = time.perf_counter() - t0

    def _mg_velocity(self, d, diag):
        op = self.op
        csr = op.viscous_matrix(d, diag, DTYPE)
        block, bshape = op.blocks(d)
        return AggregationMG(lambda x, out: op.viscous(d, x, out), self.dinv[d], csr, block, bshape,
                             self._work)

    @property
    def nbytes(self) -> int:
        """Bytes held by the hierarchies, the diagonals and the work vectors."""
        n = sum(m.nbytes for m in self.vel if m is not None)
        n += 0 if self.lap is None else self.lap.nbytes
        arrs = (self.dinv + self._work + list(self._lcoef)
                + [self._s, self._p, self._r32, self._o32])
        return int(n + sum(a.nbytes for a in arrs if a is not None))

    def matvec(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The saddle-point operator (:meth:`MacOperator.matvec`).

        Parameters
        ----------
        x : ndarray
            float32 or float64.
        out : ndarray, optional
            float64, written in place.

        Returns
        -------
        ndarray
        """
        return self.op.matvec(x, out)

    def schur_inverse(self, rp: np.ndarray, out: np.ndarray, work: list | None = None) -> np.ndarray:
        """Approximate ``(G^T A^-1 G)^-1 rp`` (LSC, SIMPLE-type or scaled identity).

        Parameters
        ----------
        rp : float32 ndarray
            Pressure part of a residual.
        out : float32 ndarray
            Written in place.
        work : list of 3 float32 ndarray, optional
            Vectors of the velocity components' sizes for LSC (overwritten; default:
            new ones).

        Returns
        -------
        ndarray
        """
        if self.schur == "identity" or self.lap is None:
            return np.divide(rp, float(np.prod(self.op.spacing)), out=out)
        if self.schur == "simple":
            return self.lap(rp, out=out)
        op = self.op
        if work is None:
            work = [np.empty(n, DTYPE) for n in self.n_u]
        y = self.lap(rp, out=self._p)
        for d in range(3):
            if self.n_u[d]:
                t = op.gradient(d, y, out=work[d])
                t *= self.dinv[d]
                s = op.viscous(d, t, out=self._s[:self.n_u[d]])
                np.multiply(s, self.dinv[d], out=t)
        z = op.divergence(work, out=self._p)
        return self.lap(z, out=out)

    def apply(self, r: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Apply the preconditioner to a residual (velocities then pressures).

        The cycles run in single precision: a float64 ``r`` is rounded first and
        the result widened into a float64 ``out``.

        Parameters
        ----------
        r : ndarray
            float32 or float64.
        out : ndarray, optional
            float32 or float64; default float32.

        Returns
        -------
        ndarray
        """
        if r.dtype != DTYPE:
            if self._r32 is None:
                self._r32 = np.empty(self.op.dofs, DTYPE)
            np.copyto(self._r32, r)
            r = self._r32
        final = out
        if out is None or out.dtype != DTYPE:
            if out is not None and self._o32 is None:
                self._o32 = np.empty(self.op.dofs, DTYPE)
            out = np.empty(self.op.dofs, DTYPE) if out is None else self._o32
        off = self._off
        nu = off[-1]
        p = self.schur_inverse(r[nu:], out[nu:], work=[out[off[d]:off[d + 1]] for d in range(3)])
        np.negative(p, out=p)
        for d in range(3):
            if not self.n_u[d]:
                continue
            t = self.op.gradient(d, p, out=self._s[:self.n_u[d]])
            np.subtract(r[off[d]:off[d + 1]], t, out=t)
            self.vel[d](t, out=out[off[d]:off[d + 1]])
        if final is not None and final is not out:
            np.copyto(final, out)
            return final
        return out

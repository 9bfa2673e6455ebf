"""Preconditioners for the MAC Stokes saddle-point system ``[[A, G], [G^T, 0]]``.

The default is the block upper-triangular preconditioner

    P = [[A, G], [0, -S]],      S = G^T A^{-1} G   (pressure Schur complement)

applied as ``p = -S~^{-1} r_p``, ``u = A~^{-1} (r_u - G p)`` with

* ``A~^{-1}``: one classical AMG V-cycle per velocity component (pyamg Ruge-Stuben hierarchies,
  numba cycle, :mod:`voxperm.stokes.amg`) on the
  blocks of the viscous matrix (the three components are uncoupled);
* ``S~^{-1}``: chosen by ``schur``:

  ``'lsc'`` (default)
      the diagonally scaled least-squares commutator (w-BFBt),
      ``L^{-1} (G^T D^{-1} A D^{-1} G) L^{-1}`` with ``L = G^T D^{-1} G`` and
      ``D = diag(A)``; the first ``L^{-1}`` two V-cycles (``AMG_OPTIONS``), the
      second one (``LSC_OUTER_CYCLES``).  It tends to the
      SIMPLE approximation ``L^{-1}`` where the flow is wall-dominated (tight
      rock) and to the mass-matrix approximation in open pore space, which is
      why it is robust across both.
  ``'simple'``
      ``L^{-1}`` (``AMG_OPTIONS['lap']['cycles']`` V-cycles): good in tight
      rock, poor in open packs.
  ``'identity'``
      the scaled pressure mass matrix ``I / V``: good in open packs, poor in
      tight rock (hundreds of iterations on Berea sandstone).

The pressure Laplacian ``L`` is the hard block: its conductances ``1/D``
vary with the number of solid neighbours of each face, and pore bodies joined
by thin throats give it near-singular modes.  Strength threshold 0.1 (pyamg's
default is 0.25) and two cycles per ``L^{-1}`` took the Stokes iterations on a
128³ Berea sub-cube from 58 to 25 and on the 200³ sample along z from 63 to
35, and the solve time down by about 40 %.  The velocity cycle matters much
less (two velocity cycles: 31 instead of 32 iterations), and so does the
second ``L^{-1}`` of the LSC product (``LSC_OUTER_CYCLES``).

The cycles, and the set-up of their hierarchies, run in single precision
when ``rtol >= 1e-6`` (:func:`precision_for`): half the memory of the
hierarchies, the same iterations; the Krylov method stays in double precision
(flexible GMRES, :mod:`voxperm.stokes.krylov`).

See ``benchmarks/`` and docs/benchmarks.md for measured iteration counts.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from . import _kernels as kern
from .amg import VCycle

__all__ = ["SCHUR_CHOICES", "StokesPreconditioner", "precision_for"]

SCHUR_CHOICES = ("lsc", "simple", "identity")


AMG_OPTIONS = {"vel": {"method": "rs", "interpolation": "direct"},
               "lap": {"method": "rs", "cycles": 2, "strength": ("classical", {"theta": 0.1})}}
"""Options of the :class:`~voxperm.stokes.amg.VCycle` of the velocity and Laplacian blocks.

Ruge-Stuben rather than smoothed aggregation: on Berea 100³ and a 96³ sphere
pack it took fewer Stokes iterations (27 vs 35, 19 vs 23) for half the set-up
time; plain aggregation for the velocity block was no faster on a 192³ pack
(141 s vs 137 s).
"""


def _block_diag_csr(blocks):
    """Block-diagonal CSR matrix of square CSR blocks, without going through COO."""
    offs = np.cumsum([0] + [b.shape[0] for b in blocks])
    nnz = np.cumsum([0] + [b.nnz for b in blocks])
    indptr = np.concatenate([[0]] + [b.indptr[1:] + nnz[i] for i, b in enumerate(blocks)])
    indices = np.concatenate([b.indices + offs[i] for i, b in enumerate(blocks)])
    data = np.concatenate([b.data for b in blocks])
    return sp.csr_matrix((data, indices, indptr), shape=(offs[-1], offs[-1]))


def _arrays(M):
    return M.indptr, M.indices, np.asarray(M.data, dtype=np.float64)


LSC_OUTER_CYCLES = 1
"""Laplacian cycles of the second ``L^{-1}`` of the LSC product (the first takes
``AMG_OPTIONS['lap']['cycles']``).  Measured on Berea 200³ along z: 2 + 2 cycles
35 iterations in 82 s, 2 + 1 cycles 39 iterations in 72 s, 1 + 2 cycles 39 in 75 s,
1 + 1 cycles 46 in 90 s."""

SINGLE_PRECISION_RTOL = 1e-6
"""Smallest ``rtol`` solved with single-precision AMG cycles (see :func:`precision_for`)."""


def precision_for(rtol: float) -> str:
    """AMG cycle precision that can still reach ``rtol``.

    A single-precision cycle is a fixed operator only to ~1e-7 relative
    round-off, so right-preconditioned GMRES stalls near that level
    (measured: 4e-8 on a small pack); it halves the hierarchy's memory.

    Parameters
    ----------
    rtol : float
        Target relative residual of the solve.

    Returns
    -------
    {'single', 'double'}
        Single at ``rtol >= 1e-6``.

    Examples
    --------
    >>> precision_for(1e-6), precision_for(1e-9)
    ('single', 'double')
    """
    return "single" if rtol >= SINGLE_PRECISION_RTOL else "double"


class StokesPreconditioner:
    """Block-triangular AMG preconditioner for one :class:`~voxperm.stokes.mac.MacSystem`.

    Parameters
    ----------
    system : MacSystem
    schur : {'lsc', 'simple', 'identity'}
        Pressure Schur-complement approximation (see module docstring).
    """

    def __init__(self, system, schur: str = "lsc", precision: str = "double"):
        if precision not in ("single", "double"):
            raise InputError(f"unknown precision {precision!r}: use 'single' or 'double'")
        self.precision = precision
        dt = np.float32 if precision == "single" else np.float64
        if schur not in SCHUR_CHOICES:
            raise InputError(f"unknown Schur approximation {schur!r}: use one of {SCHUR_CHOICES}")
        self.schur = schur
        self.A = _block_diag_csr(system.A)
        self.G = sp.vstack(system.G, format="csr")
        self.GT = self.G.T.tocsr()
        self.n_u = self.A.shape[0]
        self.n_p = self.G.shape[1]
        self.Dinv = 1.0 / self.A.diagonal()
        self.cell_volume = system.cell_volume
        # The hierarchies are independent: one per velocity component (the
        # components are uncoupled) and the pressure Laplacian, built in
        # threads.  pyamg's C++ core holds the GIL (measured: two RS splittings in two
        # threads took 1.25x the time of one after the other), so only the scipy and
        # numba parts overlap: on Berea 200³ the four pyamg builds took 20 s one after
        # the other, the whole set-up 14 s in two threads.
        # Direct interpolation for the (M-matrix) viscous blocks: 1/3 of the
        # set-up of classical interpolation for ~10 % more iterations.
        comps = [a.tocsr() for a in system.A]
        nthreads = max(1, numba.get_num_threads())   # this thread's count, not the workers'
        opts = {k: dict(v, nblocks=nthreads) for k, v in AMG_OPTIONS.items()}
        self._vel_slices = np.cumsum([0] + [a.shape[0] for a in comps])
        jobs = [(lambda a=a: VCycle(a, dtype=dt, **opts["vel"]) if a.shape[0] else None)
                for a in comps]
        if schur in ("lsc", "simple") and self.n_p:
            # the Laplacian's hierarchy is the longest job (classical interpolation): first
            jobs.insert(0, lambda: VCycle(self._laplacian(), dtype=dt, **opts["lap"]))
        with ThreadPoolExecutor(max_workers=nthreads) as ex:
            built = [f.result() for f in [ex.submit(j) for j in jobs]]
        self._lap = built.pop(0) if len(built) > len(comps) else None
        self._vel_cycles = built
        # work vectors, allocated once (fresh multi-megabyte arrays cost page faults on
        # every call); they make the preconditioner not thread-safe
        self._u = np.empty(self.n_u)    # LSC's D^-1 G y, then apply's ru - G p
        self._u2 = np.empty(self.n_u)   # LSC's D^-1 A D^-1 G y
        self._p = np.empty(self.n_p)    # LSC's y = L^-1 rp
        self._p2 = np.empty(self.n_p)   # LSC's G^T D^-1 A D^-1 G y, the second L^-1's input

        self._csr = {name: _arrays(getattr(self, name)) for name in ("A", "G", "GT")}

    def _laplacian(self):
        """The SIMPLE pressure Laplacian ``L = G^T D^{-1} G``."""
        G = self.G
        DG = sp.csr_matrix((G.data * np.repeat(self.Dinv, np.diff(G.indptr)), G.indices,
                            G.indptr), shape=G.shape)
        return (self.GT @ DG).tocsr()

    def _vel(self, r, out):
        """One V-cycle per velocity component on the matching slice of ``r``, into ``out``."""
        sl = self._vel_slices
        for k, V in enumerate(self._vel_cycles):
            if V is not None:
                V(r[sl[k]:sl[k + 1]], out=out[sl[k]:sl[k + 1]])
        return out

    def _mul(self, name, x, out=None):
        """Sparse product on all cores (numba), same result as ``self.<name> @ x``."""
        ip, ix, d = self._csr[name]
        out = np.empty(ip.shape[0] - 1) if out is None else out
        return kern.csr_matvec(ip, ix, d, np.ascontiguousarray(x), out)

    def matvec(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The saddle-point operator ``[[A, G], [G^T, 0]] x`` (no assembled copy).

        Parameters
        ----------
        x : ndarray
            May be float32 (the stored vectors of flexible GMRES).
        out : ndarray, optional
            Written into when given.

        Returns
        -------
        ndarray
        """
        c = self._csr  # x may be float32 (the stored vectors of flexible GMRES)
        out = np.empty(self.n_u + self.n_p) if out is None else out
        return kern.saddle_matvec(*c["A"], *c["G"], *c["GT"], np.ascontiguousarray(x), out)

    def schur_inverse(self, rp: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Approximate ``(G^T A^{-1} G)^{-1} rp`` (LSC, SIMPLE-type or scaled identity).

        Parameters
        ----------
        rp : ndarray
            Pressure part of a residual.
        out : ndarray, optional
            Written into when given.

        Returns
        -------
        ndarray
        """
        out = np.empty(self.n_p) if out is None else out
        if self.schur == "identity" or self._lap is None:
            return np.divide(rp, self.cell_volume, out=out)
        if self.schur == "simple":
            return self._lap(rp, out=out)
        y = self._lap(rp, out=self._p)
        u = self._mul("G", y, out=self._u)
        u *= self.Dinv
        u = self._mul("A", u, out=self._u2)
        u *= self.Dinv
        return self._lap(self._mul("GT", u, out=self._p2), cycles=LSC_OUTER_CYCLES, out=out)

    def apply(self, r: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Apply the block upper-triangular preconditioner to a residual.

        Parameters
        ----------
        r : ndarray
            Velocity and pressure residual.
        out : ndarray, optional
            Written into when given.

        Returns
        -------
        ndarray
        """
        r = np.ascontiguousarray(r, dtype=np.float64)
        ru, rp = r[:self.n_u], r[self.n_u:]
        out = np.empty_like(r) if out is None else out
        p = self.schur_inverse(rp, out=out[self.n_u:])
        np.negative(p, out=p)
        ip, ix, d = self._csr["G"]
        self._vel(kern.csr_residual(ip, ix, d, p, ru, self._u), out[:self.n_u])  # A~^-1 (ru - G p)
        return out

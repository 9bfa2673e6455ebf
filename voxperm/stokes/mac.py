"""Assembly of the staggered (MAC) finite-difference Stokes system on a voxel image.

This is the place to read or change the discretisation.  The rows of the
viscous blocks are computed by the numba kernel
:func:`voxperm.stokes._kernels.viscous_rows` (one loop over faces, the rules
below in the same order); :func:`assemble` prepares its inputs and builds the
gradient blocks and right-hand sides.

Grid
----
Voxel ``(i, j, k)`` occupies ``[i, i+1] x [j, j+1] x [k, k+1]`` (in units of the
reference voxel edge).  The pressure lives at the centre of every *flowing*
fluid voxel (see :mod:`voxperm.porespace`).  Velocity component ``d`` lives on
the faces normal to ``d``; face ``i`` along ``d`` sits between voxel ``i-1`` and
voxel ``i``.  A face is an unknown only if both voxels beside it are flowing
fluid; every other face is a no-slip, no-penetration face (velocity 0).

Momentum (finite-volume form, per unit viscosity, row of face f, component d)::

    sum_e c_e * (u_f - u_nb(e))   +   g_d * (p_hi - p_lo)   =   V * f_d

with ``V`` the voxel volume, ``c_e = V / h_e**2`` the viscous coefficient of a
neighbour along ``e`` and ``g_d = V / h_d`` the face area.  Missing neighbours:

* normal direction (``e == d``): the neighbouring face is a solid face at one
  grid step, velocity 0: the diagonal gains ``c_d``.
* tangential direction (``e != d``): the neighbouring face is not fluid.
  ``wall='mirror'`` (the textbook rule) puts the wall half a step away with a
  mirrored ghost ``u_ghost = -u_f``: the diagonal gains ``2 c_e``.
  ``wall='corner'`` (the default, here and in :func:`voxperm.stokes.permeability`)
  does so only when both voxels of the neighbouring face are solid; when only
  one is (a staircase corner) the neighbour sits on the solid's surface at one
  step and the diagonal gains ``c_e``.  The corner rule puts simple-cubic
  sphere arrays within 1 % of Zick and Homsy at 32 voxels per cell, where the
  mirror rule is 6.5 % off.  The half cells of inlet/outlet faces
  always use the mirror value (their whole side is wall).

Boundary conditions
-------------------
``bc='walls'`` (flow along ``axis``): the inlet face (index 0) and outlet face
(index ``n``) of every fluid voxel of the first/last layer carry a velocity
unknown with a half control volume.  The traction condition
``-p + mu du_n/dn = -P_in`` (resp. ``-P_out``) holds there, i.e. zero viscous
flux out of the domain; tangential viscous fluxes through those planes are
zero as well.  The four lateral faces are no-slip walls (mirror ghost).
``bc='periodic'``: everything wraps; the flow is driven by a body force and one
pressure per periodic cluster is pinned to 0 (the only null space).

Continuity ``sum_d g_d (u_hi - u_lo) = 0`` in every pressure voxel is ``-G^T u``,
so the assembled system ``[[A, G], [G^T, 0]]`` is symmetric, with ``A``
block-diagonal (one SPD block per velocity component).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from . import _kernels as kern

__all__ = ["MacSystem", "assemble", "face_sides", "pressure_unknowns", "viscous_table", "gradient_table"]

WALL_RULES = ("mirror", "corner")


@dataclass
class MacSystem:
    """The assembled MAC Stokes system of one image, one boundary condition.

    Attributes
    ----------
    shape : tuple of int
        Image shape ``(nx, ny, nz)``.
    spacing : tuple of float
        Voxel edges in units of the reference edge.
    bc : str
        ``'walls'`` or ``'periodic'``.
    axis : int or None
        Flow axis for ``'walls'``; ``None`` for periodic.
    A : list of scipy.sparse.csr_matrix
        Viscous block of each velocity component (SPD).
    G : list of scipy.sparse.csr_matrix
        Gradient block of each component, ``(n_u[d], n_p)``.
    face_index : list of ndarray
        Unknown number of each face (``-1`` where the face is not an unknown);
        the face grid of component ``d`` has ``n_d + 1`` entries along ``d``
        for ``'walls'`` and ``n_d`` for ``'periodic'``.
    face_weight : list of ndarray
        Control-volume fraction of each velocity unknown (1, or 0.5 on the
        inlet/outlet faces).
    pressure_index : ndarray
        Unknown number of each voxel's pressure (``-1`` for solid, removed or
        pinned voxels).
    rhs_u : list of ndarray
        Right-hand side of the momentum rows of each component.
    """

    shape: tuple
    spacing: tuple
    bc: str
    axis: int | None
    A: list
    G: list
    face_index: list
    face_weight: list
    pressure_index: np.ndarray
    rhs_u: list
    fluid: np.ndarray = field(repr=False)

    @property
    def n_u(self):
        return [r.shape[0] for r in self.rhs_u]

    @property
    def n_p(self) -> int:
        return int((self.pressure_index >= 0).sum())

    def release_matrices(self):
        """Drop ``A`` and ``G`` (a preconditioner holds its own copies) to save memory."""
        self.A = None
        self.G = None

    @property
    def dofs(self) -> int:
        return sum(self.n_u) + self.n_p

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.spacing))

    def matrix(self) -> sp.csr_matrix:
        """The full symmetric saddle-point matrix ``[[A, G], [G^T, 0]]``.

        Returns
        -------
        scipy.sparse.csr_matrix
        """
        A = sp.block_diag(self.A, format="csr")
        G = sp.vstack(self.G, format="csr")
        return sp.bmat([[A, G], [G.T, None]], format="csr")

    def rhs(self) -> np.ndarray:
        """The right-hand side of :meth:`matrix`: the velocity forcing, zeros for continuity.

        Returns
        -------
        ndarray
        """
        return np.concatenate(self.rhs_u + [np.zeros(self.n_p)])

    def face_numbers(self, d: int) -> np.ndarray:
        """The unknown number of each face of component ``d`` (-1: none): ``face_index[d]``
        (the matrix-free operator rebuilds one grid, not three).

        Parameters
        ----------
        d : int

        Returns
        -------
        ndarray
        """
        return self.face_index[d]

    def split(self, x):
        """Split a solution vector into its velocity components and pressure.

        Parameters
        ----------
        x : ndarray
            A vector of :attr:`dofs` values.

        Returns
        -------
        u : list of 3 ndarray
            Velocities of the x, y and z faces.
        p : ndarray
            Pressures of the voxels.
        """
        out, s = [], 0
        for n in self.n_u:
            out.append(x[s:s + n])
            s += n
        return out, x[s:]


def face_sides(fluid, d, periodic, axis):
    """Fluid state of the low and high voxel of every face normal to ``d``.

    Reservoir voxels beyond the inlet/outlet faces count as fluid.

    Parameters
    ----------
    fluid : (nx, ny, nz) bool ndarray
        Flowing fluid voxels.
    d : int
        Face normal (velocity component).
    periodic : bool
        Periodic boundaries (the face grid has ``n_d`` faces along ``d``,
        else ``n_d + 1``).
    axis : int or None
        Flow axis with walls (its reservoirs count as fluid).

    Returns
    -------
    lo, hi : bool ndarray
        On the face grid of component ``d``; a face is a velocity unknown
        where both are True.
    """
    if periodic:
        hi = fluid
        lo = np.roll(fluid, 1, axis=d)
        return lo, hi
    pad = [(0, 0)] * 3
    pad[d] = (1, 1)
    reservoir = axis == d
    fp = np.pad(fluid, pad, constant_values=reservoir)
    n = fluid.shape[d]
    lo = np.take(fp, np.arange(0, n + 1), axis=d)
    hi = np.take(fp, np.arange(1, n + 2), axis=d)
    return lo, hi


def _rows_to_csr(cols, vals, ncols):
    """CSR matrix from per-row column/value tables (column -1 = no entry)."""
    if cols.size >= 2**31 or ncols >= 2**31:
        raise InputError("more than 2**31 unknowns in one block: split the image")
    indptr, indices, data = kern.compact_rows(cols, vals)
    return sp.csr_matrix((data, indices, indptr), shape=(cols.shape[0], ncols))


def assemble(fluid: np.ndarray, bc: str = "walls", axis: int | None = None,
             spacing=(1.0, 1.0, 1.0), force: int | None = None,
             p_in: float = 1.0, p_out: float = 0.0, wall: str = "corner") -> MacSystem:
    """Assemble the MAC Stokes system on the flowing fluid of an image.

    Parameters
    ----------
    fluid : (nx, ny, nz) bool ndarray
        Flowing fluid voxels (already reduced to the connected cluster(s)).
    bc : {'walls', 'periodic'}
        Boundary condition, see the module docstring.
    axis : int
        Flow axis (``bc='walls'`` only).
    spacing : sequence of 3 float
        Voxel edges in units of a reference length (non-dimensional).
    force : int
        Direction of the unit body force (``bc='periodic'`` only).
    p_in, p_out : float
        Inlet and outlet pressure (``bc='walls'``), in units of viscosity times
        reference velocity over reference length.
    wall : {'corner', 'mirror'}
        Tangential no-slip rule at solid neighbours, see module docstring.

    Returns
    -------
    MacSystem

    Raises
    ------
    InputError
        For an unknown wall rule or boundary condition, or more than 2**31
        unknowns in one block.
    """
    if wall not in WALL_RULES:
        raise InputError(f"unknown wall rule {wall!r}: use 'mirror' or 'corner'")
    periodic = bc == "periodic"
    if not periodic and bc != "walls":
        raise InputError(f"unknown boundary condition {bc!r}: use 'walls' or 'periodic'")
    fluid = np.ascontiguousarray(fluid, dtype=bool)
    shape = fluid.shape
    h = np.asarray(spacing, dtype=float)
    V = float(np.prod(h))
    c = V / h**2
    g = V / h

    pid, n_p = pressure_unknowns(fluid, periodic)
    A_list, G_list, fid_list, w_list, rhs_list = [], [], [], [], []
    for d in range(3):
        lo, hi = face_sides(fluid, d, periodic, axis)
        exists = lo & hi
        fshape = exists.shape
        fid = np.full(fshape, -1, dtype=np.int64)
        nu = int(exists.sum())
        fid[exists] = np.arange(nu)
        coords = np.nonzero(exists)  # C order: the same order as the unknown numbers
        w = np.ones(nu)
        if not periodic and d == axis:
            w[(coords[d] == 0) | (coords[d] == fshape[d] - 1)] = 0.5  # inlet/outlet half cells
        A_list.append(_viscous_block(fid, lo, hi, coords, w, c, d, axis, periodic, wall))
        G_list.append(_gradient_block(pid, n_p, coords, g[d], d, periodic))
        rhs = np.zeros(nu)
        if periodic:
            if force == d:
                rhs[:] = V * w
        elif d == axis:
            rhs[coords[d] == 0] += g[d] * p_in
            rhs[coords[d] == fshape[d] - 1] -= g[d] * p_out
        fid_list.append(fid)
        w_list.append(w)
        rhs_list.append(rhs)

    return MacSystem(shape=tuple(shape), spacing=tuple(h), bc=bc, axis=axis, A=A_list,
                     G=G_list, face_index=fid_list, face_weight=w_list, pressure_index=pid,
                     rhs_u=rhs_list, fluid=fluid)


def pressure_unknowns(fluid, periodic):
    """Pressure numbers of the fluid voxels.

    Parameters
    ----------
    fluid : (nx, ny, nz) bool ndarray
        Flowing fluid voxels.
    periodic : bool
        With periodic boundaries one voxel of each periodic cluster is pinned
        (no unknown), removing the constant null space.

    Returns
    -------
    pid : int64 ndarray
        Unknown number of each voxel's pressure, -1 for solid and pinned voxels.
    n_p : int
        Number of pressure unknowns.
    """
    pmask = fluid.copy()
    if periodic:
        from ..porespace import periodic_windings

        labels, root, _ = periodic_windings(fluid)
        flat = labels.ravel()
        r = root[flat]
        r[flat == 0] = 0
        roots, first = np.unique(r, return_index=True)
        first = first[roots > 0]
        pmask.ravel()[first] = False
    pid = np.full(fluid.shape, -1, dtype=np.int64)
    n_p = int(pmask.sum())
    pid[pmask] = np.arange(n_p)
    return pid, n_p


def _viscous_block(fid, lo, hi, coords, w, c, d, axis, periodic, wall):
    """The viscous rows of the faces normal to ``d`` as CSR (see :func:`viscous_table`)."""
    cols, vals = viscous_table(fid, lo, hi, coords, w, c, d, axis, periodic, wall)
    return _rows_to_csr(cols, vals, len(w))


def viscous_table(fid, lo, hi, coords, w, c, d, axis, periodic, wall):
    """The viscous rows of the faces at ``coords`` (numba kernel ``viscous_rows``).

    Parameters
    ----------
    fid : (mx, my, mz) int ndarray
        Face numbers of component ``d`` (-1 where the face is no unknown); the
        numbers may be global (a slab of a distributed system).
    lo, hi : bool ndarray
        Fluid state of the voxels below and above each face.
    coords : tuple of 3 int ndarray
        The faces whose rows are wanted.
    w : ndarray
        Their control-volume weights.
    c : sequence of 3 float
        Viscous coefficients ``c_e``.
    d, axis, periodic, wall
        Component, flow axis (None if periodic), boundary and wall rule.

    Returns
    -------
    cols, vals : (n, 7) ndarray
        Column (face number, -1 for none) and value of the diagonal and the six
        neighbours of each row.

    Neighbours are found through flat offsets in a one-cell padded copy of the
    face numbers (wrapped if periodic).
    """
    pad_mode = "wrap" if periodic else "constant"
    fshape = fid.shape
    nu = len(w)
    fidp = np.pad(fid, 1, mode=pad_mode, **({} if periodic else {"constant_values": -1}))
    lop = np.pad(lo, 1, mode=pad_mode).ravel()
    hip = np.pad(hi, 1, mode=pad_mode).ravel()
    fidp = fidp.ravel()
    pshape = tuple(n + 2 for n in fshape)
    stride = (pshape[1] * pshape[2], pshape[2], 1)
    base = ((coords[0] + 1) * pshape[1] + (coords[1] + 1)) * pshape[2] + (coords[2] + 1)
    cols = np.empty((nu, 7), dtype=np.int64)
    vals = np.empty((nu, 7))
    kern.viscous_rows(base, coords[0], coords[1], coords[2], np.array(fshape, np.int64),
                      np.array(stride, np.int64), fidp, lop, hip, w, np.asarray(c, float),
                      d, -1 if axis is None else int(axis), periodic, wall == "mirror",
                      cols, vals)
    cols[:, 0] = fid[coords]         # the row's own number (the kernel writes its position)
    return cols, vals


def _gradient_block(pid, n_p, coords, g, d, periodic):
    """The pressure gradient of the faces normal to ``d`` as CSR (see :func:`gradient_table`)."""
    gcols, gvals = gradient_table(pid, coords, g, d, periodic)
    return _rows_to_csr(gcols, gvals, n_p)


def gradient_table(pid, coords, g, d, periodic):
    """The pressure gradient of the faces at ``coords``: +g on the pressure above the
    face, -g below it (none outside the image: the boundary pressure is in the rhs).

    Parameters
    ----------
    pid : (nx, ny, nz) int ndarray
        Pressure numbers (-1 for none; may be global numbers of a slab).
    coords : tuple of 3 int ndarray
        Faces normal to ``d``.
    g : float
        Face area.
    d : int
        Component.
    periodic : bool

    Returns
    -------
    cols, vals : (n, 2) ndarray
        Pressure above and below each face (-1 for none) and ``+g, -g``.
    """
    shape = pid.shape
    nu = len(coords[0])
    if periodic:
        p_hi = pid[coords]
        lo_c = list(coords)
        lo_c[d] = (coords[d] - 1) % shape[d]
        p_lo = pid[tuple(lo_c)]
    else:
        pad = [(0, 0)] * 3
        pad[d] = (1, 1)
        pp = np.pad(pid, pad, constant_values=-1)
        p_lo = pp[coords]
        hi_c = list(coords)
        hi_c[d] = coords[d] + 1
        p_hi = pp[tuple(hi_c)]
    gcols = np.stack([p_hi, p_lo], axis=1)
    gvals = np.tile([g, -g], (nu, 1))
    return gcols, gvals

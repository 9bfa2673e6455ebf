"""Permeability of a voxel image from the MAC Stokes solution.

Everything is solved in voxel units (lengths in units of the smallest voxel
edge, unit viscosity, unit pressure drop or body force), so the result is
independent of the physical voxel size and viscosity to round-off; physical
units enter only in the final scaling.

Darcy forms
-----------
liquid (paper eq. 7)  ``k = Q mu L / (A (P_in - P_out))``
gas    (paper eq. 8)  ``k = 2 Q0 mu L P0 / (A (P_in^2 - P_out^2))``, P0 = 1 atm

For the gas form the isothermal ideal-gas creeping flow is solved through its
mass flux, which obeys Stokes flow driven by the potential ``P^2 / (2 P0)``;
``Q0`` is the volumetric flow at ``P0``.  Without slip (Klinkenberg) effects
both forms give the same intrinsic permeability; the gas form also reports
the flow rates the gas test would measure.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..io.images import ImageError, check_pore, parse_voxel_size
from ..porespace import AXES, axis_index, flowing_fluid, percolating_fluid_periodic
from ..errors import InputError
from ..units import MILLIDARCY_M2, peak_memory_mb
from .mac import _shift, assemble
from .precond import precision_for
from .solver import build_preconditioner, krylov_workspace, solve_system

__all__ = ["Refinement", "AxisResult", "PermeabilityResult", "permeability", "P_ATM"]

P_ATM = 101325.0
"""Reference pressure P0 of the gas form (Pa)."""


@dataclass
class Refinement:
    """A resolution study attached to an axis (``refine`` in :func:`voxperm.stokes.axes.solve_axes`).

    Attributes
    ----------
    k_extrapolated_m2, k_extrapolated_mD : float
        Richardson-extrapolated permeability.
    error_estimate : float
        Estimated relative error of the finest level.
    richardson_order : float
        Order used.
    richardson_order_observed : bool
        Whether it was observed (three or more levels) rather than assumed.
    levels_k_m2, levels_seconds, levels_dofs : list
        k, time and unknowns of each level, coarse to fine.
    """

    k_extrapolated_m2: float
    k_extrapolated_mD: float
    error_estimate: float
    richardson_order: float
    richardson_order_observed: bool
    levels_k_m2: list
    levels_seconds: list
    levels_dofs: list


OPTIONAL_AXIS_FIELDS = ("tensor_column_m2", "flux_reference_m3s", "flux_outlet_at_p_out_m3s")
"""Fields of :class:`AxisResult` that only some solves have (left out of the JSON when None)."""


@dataclass
class AxisResult:
    """Permeability along one axis, with what it cost and how accurate it is.

    Attributes
    ----------
    axis : str
    k_m2, k_mD : float
        Permeability (Darcy, from the outlet flux).
    percolates : bool
        Whether fluid connects the inlet and outlet (periodic: wraps around).
    connected_porosity : float
        Porosity of the flowing pore space.
    iterations, relative_residual, converged
        Of the linear solve (true relative residual).
    solver_reason : str
        Why the solver stopped (``converged``; with PETSc its converged reason,
        e.g. ``CONVERGED_RTOL``).
    seconds, setup_seconds : float
        Total and preconditioner set-up time.
    dofs : int
        Unknowns.
    k_mean_velocity_m2 : float
        k from the volume-mean velocity (agrees with ``k_m2`` to the residual).
    flux_in_m3s, flux_out_m3s, mass_balance_error : float
        Fluxes through the inlet and outlet and the spread of the plane fluxes.
    reynolds : float
        ``rho q sqrt(k) / mu`` of the solved flow.
    message : str
        A warning (thin channels, no percolation), or empty.
    thin_channel_fraction : float
        Share of the flux in one-voxel-wide channels.
    tensor_column_m2 : list of 3 float, optional
        Periodic solves: mean flux of each component per unit forcing (a column
        of the permeability tensor).
    flux_reference_m3s, flux_outlet_at_p_out_m3s : float, optional
        Gas form: volumetric flow at the reference pressure and at the outlet.
    refinement : Refinement, optional
        The resolution study, when one was run.
    """

    axis: str
    k_m2: float
    k_mD: float
    percolates: bool
    connected_porosity: float
    iterations: int = 0
    relative_residual: float = 0.0
    converged: bool = True
    solver_reason: str = ""
    seconds: float = 0.0
    setup_seconds: float = 0.0
    dofs: int = 0
    k_mean_velocity_m2: float = 0.0
    flux_in_m3s: float = 0.0
    flux_out_m3s: float = 0.0
    mass_balance_error: float = 0.0
    reynolds: float = 0.0
    message: str = ""
    thin_channel_fraction: float = 0.0
    tensor_column_m2: list | None = None
    flux_reference_m3s: float | None = None
    flux_outlet_at_p_out_m3s: float | None = None
    refinement: Refinement | None = None

    def to_dict(self) -> dict:
        """The axis in the JSON schema: every field but ``axis``, the refinement's
        fields at the top level, optional fields only when set.

        Returns
        -------
        dict
        """
        a = asdict(self)
        a.pop("axis")
        ref = a.pop("refinement")
        for k in OPTIONAL_AXIS_FIELDS:
            if a[k] is None:
                a.pop(k)
        if ref is not None:
            a.update(ref)
        return a

    @classmethod
    def from_dict(cls, name: str, d: dict) -> "AxisResult":
        """Rebuild an axis from its JSON form (:meth:`to_dict`).

        Parameters
        ----------
        name : str
            The axis.
        d : dict

        Returns
        -------
        AxisResult
            Keys that belong to neither it nor :class:`Refinement` are ignored.
        """
        from dataclasses import fields
        own = {f.name for f in fields(cls)} - {"axis", "refinement"}
        refk = [f.name for f in fields(Refinement)]
        ref = Refinement(**{k: d[k] for k in refk}) if all(k in d for k in refk) else None
        return cls(axis=name, refinement=ref, **{k: v for k, v in d.items() if k in own})


@dataclass
class PermeabilityResult:
    """Result of :func:`permeability`; ``to_dict()`` gives the JSON schema."""

    shape: tuple
    voxel_size_m: tuple
    porosity: float
    bc: str
    axes: dict
    tensor_m2: list | None = None
    peak_memory_mb: float = 0.0
    fluid: str = "liquid"
    viscosity_pa_s: float = 1e-3
    p_in_pa: float | None = None
    p_out_pa: float | None = None
    backend: str = "serial"
    ranks: int = 1
    peak_memory_per_rank_mb: list | None = None
    fields: dict | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """The result in the JSON schema of ``voxperm solve --json``.

        Returns
        -------
        dict
            Image and fluid settings, ``tensor_m2``, ``peak_memory_mb`` and, per
            axis, :meth:`AxisResult.to_dict`.
        """
        d = {
            "shape": list(self.shape),
            "voxel_size_m": list(self.voxel_size_m),
            "porosity": self.porosity,
            "bc": self.bc,
            "fluid": self.fluid,
            "viscosity_pa_s": self.viscosity_pa_s,
            "p_in_pa": self.p_in_pa,
            "p_out_pa": self.p_out_pa,
            "axes": {},
            "tensor_m2": self.tensor_m2,
            "peak_memory_mb": self.peak_memory_mb,
            "backend": self.backend,
            "ranks": self.ranks,
            "peak_memory_per_rank_mb": (self.peak_memory_per_rank_mb if self.peak_memory_per_rank_mb
                                        is not None else [self.peak_memory_mb]),
        }
        for name, r in self.axes.items():
            d["axes"][name] = r.to_dict()
        return d


def _check_positive(value, name, fix):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ImageError(f"{name} {value!r} is not a number: {fix}") from None
    if not (np.isfinite(v) and v > 0):
        raise ImageError(f"{name} must be positive and finite, got {value!r}: {fix}")
    return v


def _axes_list(axis):
    if isinstance(axis, str) and axis.lower() == "all":
        return [0, 1, 2]
    if isinstance(axis, (list, tuple)):
        return [axis_index(a) for a in axis]
    return [axis_index(axis)]


def _plane_fluxes(system, u, a):
    """Volumetric flux (reference units) through every face plane normal to ``a``."""
    fid = system.face_index[a]
    g = system.cell_volume / system.spacing[a]
    vals = np.where(fid >= 0, u[np.maximum(fid, 0)], 0.0)
    other = tuple(e for e in range(3) if e != a)
    return vals.sum(axis=other) * g


def thin_channel_fraction(system, u, a) -> float:
    """Fraction of the flux along ``a`` carried by faces in one-voxel-wide channels.

    A face counts as thin when, along some tangential axis, both neighbouring
    faces are missing (solid on both sides).  The MAC scheme over-predicts the
    conductance of such channels (a one-voxel square duct: k = 1/8 voxel^2
    against 0.035 for the continuum duct), so a large fraction means the image
    is too coarse for its throats.

    Parameters
    ----------
    system : MacSystem
    u : list of 3 ndarray
        Face velocities of the solution.
    a : int
        Flow axis.

    Returns
    -------
    float
        In [0, 1].
    """
    fid = system.face_index[a]
    periodic = system.bc == "periodic"
    exists = fid >= 0
    thin = np.zeros(fid.shape, dtype=bool)
    for e in range(3):
        if e == a:
            continue
        lo = _shift(fid, e, -1, periodic, -1) < 0
        hi = _shift(fid, e, 1, periodic, -1) < 0
        thin |= lo & hi
    w = np.abs(u[fid[exists]])
    tot = w.sum()
    return float(w[thin[exists]].sum() / tot) if tot > 0 else 0.0


def cell_fields(system, us, p):
    """Cell-centred velocity (nx, ny, nz, 3) and pressure (nx, ny, nz), reference units.

    The velocity of a voxel is the mean of its two faces along each axis; solid
    and removed voxels have zero velocity and NaN pressure.

    Parameters
    ----------
    system : MacSystem
    us : list of 3 ndarray
        Face velocities of the solution.
    p : ndarray
        Voxel pressures of the solution.

    Returns
    -------
    velocity : ndarray, shape (nx, ny, nz, 3)
    pressure : ndarray, shape (nx, ny, nz)
    """
    shape = system.shape
    vel = np.zeros(shape + (3,))
    for d in range(3):
        fid = system.face_index[d]
        face = np.where(fid >= 0, us[d][np.maximum(fid, 0)], 0.0)
        if system.bc == "periodic":
            vel[..., d] = 0.5 * (face + np.roll(face, -1, axis=d))
        else:
            n = shape[d]
            lo = np.take(face, np.arange(n), axis=d)
            hi = np.take(face, np.arange(1, n + 1), axis=d)
            vel[..., d] = 0.5 * (lo + hi)
    pres = np.full(shape, np.nan)
    pid = system.pressure_index
    pres[pid >= 0] = p[pid[pid >= 0]]
    if system.bc == "periodic":
        pres[system.fluid & (pid < 0)] = 0.0  # pinned voxels
    return vel, pres


def permeability(pore, voxel_size, axis="z", bc: str = "walls", *, viscosity: float = 1e-3,
                 fluid: str = "liquid", p_in: float | None = None, p_out: float | None = None,
                 density: float | None = None, rtol: float = 1e-6, maxiter: int = 2000,
                 schur: str = "lsc", wall: str = "corner", progress: bool = False,
                 return_fields: bool = False, backend: str = "serial",
                 petsc_options: str | None = None) -> PermeabilityResult:
    """Directional permeability of a binary voxel image.

    Parameters
    ----------
    pore : (nx, ny, nz) bool ndarray
        True = pore.  Axes 0, 1, 2 are x, y, z.
    voxel_size : float or sequence of 3 float
        Voxel edge(s) in metres; required.
    axis : {'x', 'y', 'z', 'all'} or int or list
        Flow axis (axes).  With ``bc='periodic'`` and ``'all'`` the full 3x3
        tensor is computed as well.
    bc : {'walls', 'periodic'}
        ``'walls'``: fixed pressure on the inlet/outlet faces, no-slip lateral
        walls (the paper's set-up).  ``'periodic'``: periodic box driven by a
        uniform body force.
    viscosity : float
        Dynamic viscosity (Pa s); affects flow rates and Reynolds number only.
    fluid : {'liquid', 'gas'}
        Darcy form, see module docstring.
    p_in, p_out : float, optional
        Inlet/outlet pressure (Pa).  Defaults: liquid 1 and 0 Pa (the paper's
        Table 1); gas 1.1 atm and 1 atm (absolute pressures).  With periodic
        BC the body force is ``(p_in - p_out) / L``.
    density : float, optional
        Fluid density for the Reynolds number (default 1000 kg/m3 for liquid,
        ideal-gas air at the mean pressure and 20 C for gas).
    rtol : float
        Target true relative residual of the linear solve.
    schur, wall
        Solver and stencil options, see :mod:`voxperm.stokes.precond` and
        :mod:`voxperm.stokes.mac`.
    return_fields : bool
        Keep cell-centred velocity (m/s) and pressure (Pa) per axis in
        ``result.fields``.
    backend : {'serial', 'petsc'}
        The solver of the same MAC system: voxperm's own (GMRES with the AMG
        block preconditioner), or PETSc's (FGMRES with a fieldsplit Schur
        preconditioner, :mod:`voxperm.stokes.petsc`; ``make mpi`` installs it).
    petsc_options : str, optional
        PETSc options for ``backend='petsc'``, e.g. ``"-ksp_monitor"``.

    Returns
    -------
    PermeabilityResult

    Notes
    -----
    The Reynolds number reported is ``rho q sqrt(k) / mu`` with ``q`` the Darcy
    velocity of the solved flow; Darcy's law holds for values well below 1.

    Raises
    ------
    ImageError
        For a bad image (not 3D, all solid; no solid with periodic boundaries),
        an unknown boundary condition or fluid, a viscosity that is not positive,
        or pressures that do not drive a flow.
    ConvergenceError
        When the solver does not reach ``rtol`` (the message names the fix).

    Examples
    --------
    >>> from voxperm.generators import sc_sphere_array
    >>> res = permeability(sc_sphere_array(16, 0.2), 1e-6, axis="z", bc="periodic")
    >>> z = res.axes["z"]
    >>> z.percolates, z.relative_residual < 1e-6
    (True, True)
    """
    pore = check_pore(pore)
    vs = parse_voxel_size(voxel_size)
    mu = _check_positive(viscosity, "viscosity", "pass `viscosity` in Pa s, e.g. 1e-3 for water")
    _check_image(pore, bc, fluid)
    p_in, p_out, drive, rho = _drive(fluid, p_in, p_out, density)
    axes = _axes_list(axis)
    h_ref = min(vs)
    spacing = tuple(v / h_ref for v in vs)
    flow = _Flow(pore.shape, spacing, h_ref, bc, fluid, mu, rho, drive, p_out)
    if backend not in ("serial", "petsc"):
        raise InputError(f"unknown backend {backend!r}: use `backend` serial or petsc")
    if backend == "petsc":
        if return_fields:
            raise InputError("fields are not gathered from the PETSc ranks: use `backend` serial "
                             "to write fields")
        from .petsc import petsc_permeability
        return petsc_permeability(pore, vs, axis=axis, bc=bc, viscosity=mu, fluid=fluid,
                                  p_in=p_in, p_out=p_out, density=density, rtol=rtol,
                                  maxiter=maxiter, wall=wall, options=petsc_options,
                                  progress=progress)
    solver = _AxisSolver(rtol, maxiter, schur, progress, reuse=bc == "periodic" and len(axes) > 1)
    results, fields = {}, {}
    tensor = np.zeros((3, 3)) if (bc == "periodic" and len(axes) == 3) else None
    for a in axes:
        name = AXES[a]
        t0 = time.perf_counter()
        conn = flowing_fluid(pore, a) if bc == "walls" else percolating_fluid_periodic(pore, a)
        if not conn.any():
            results[name] = AxisResult(
                axis=name, k_m2=0.0, k_mD=0.0, percolates=False, connected_porosity=0.0,
                seconds=time.perf_counter() - t0,
                message=f"image does not percolate along {name}: k = 0")
            continue
        if bc == "walls":
            system = assemble(conn, "walls", axis=a, spacing=spacing, wall=wall)
        else:
            system = assemble(conn, "periodic", force=a, spacing=spacing, wall=wall)
        x, info = solver.solve(system, conn.tobytes() if bc == "periodic" else None, name)
        us, p = system.split(x)
        m = flow.measure(system, us, a)
        if tensor is not None:
            tensor[:, a] = m["column"]
        results[name] = flow.axis_result(name, m, info, float(conn.sum()) / pore.size,
                                         time.perf_counter() - t0, thin_channel_fraction(system, us[a], a))
        if return_fields:
            fields[name] = flow.fields(system, us, p, m["L_ref"])
    return PermeabilityResult(shape=tuple(pore.shape), voxel_size_m=vs, porosity=float(pore.mean()),
                              bc=bc, axes=results, tensor_m2=None if tensor is None else tensor.tolist(),
                              peak_memory_mb=peak_memory_mb(), fluid=fluid, viscosity_pa_s=mu,
                              p_in_pa=p_in, p_out_pa=p_out, backend=backend,
                              fields=fields if return_fields else None)


def _check_image(pore, bc, fluid):
    if bc not in ("walls", "periodic"):
        raise ImageError(f"unknown boundary condition {bc!r}: use `bc` walls or periodic")
    if fluid not in ("liquid", "gas"):
        raise ImageError(f"unknown fluid {fluid!r}: use `fluid` liquid or gas")
    if not pore.any():
        raise ImageError("image has no pore voxels (all solid): check `pore_value` or `threshold`")
    if bc == "periodic" and pore.all():
        raise ImageError("image has no solid voxels: with `bc` periodic the permeability is "
                         "infinite; use `bc` walls for an empty box")


def _drive(fluid, p_in, p_out, density):
    """Pressures, the drive of the Darcy form (eq. 7 or 8) and the density."""
    if fluid == "liquid":
        p_in = 1.0 if p_in is None else float(p_in)
        p_out = 0.0 if p_out is None else float(p_out)
        if not p_in > p_out:
            raise ImageError(f"`p_in` ({p_in}) must exceed `p_out` ({p_out})")
        rho = 1000.0 if density is None else float(density)
        return p_in, p_out, p_in - p_out, rho
    p_in = 1.1 * P_ATM if p_in is None else float(p_in)
    p_out = P_ATM if p_out is None else float(p_out)
    if not (p_in > p_out > 0):
        raise ImageError(f"gas needs absolute pressures `p_in` > `p_out` > 0 Pa, got "
                         f"{p_in} and {p_out}")
    rho = (0.5 * (p_in + p_out) * 0.028964 / (8.314462 * 293.15)) if density is None else float(density)
    return p_in, p_out, (p_in**2 - p_out**2) / (2 * P_ATM), rho


class _AxisSolver:
    """Preconditioner and GMRES basis across the axes of one call.

    A periodic image has the same matrix for every forcing direction on the
    same cluster, so its preconditioner and basis are reused; with walls each
    axis has other unknowns and the basis is freed before the next set-up.
    """

    def __init__(self, rtol, maxiter, schur, progress, reuse):
        self.rtol, self.maxiter, self.schur, self.progress = rtol, maxiter, schur, progress
        self.reuse = reuse
        self.cache, self.ws = {}, None

    def solve(self, system, key, name):
        ts = time.perf_counter()
        precision = precision_for(self.rtol)
        if self.ws is None or self.ws.n != system.dofs:
            self.ws = None   # free the old basis before the new one is allocated
            self.ws = krylov_workspace(system.dofs, precision)
        pre = self.cache.get(key) if key is not None else None
        if pre is None:
            pre = build_preconditioner(system, self.schur, precision, self.ws)
            if key is not None and self.reuse:
                self.cache = {key: pre}
        setup = time.perf_counter() - ts
        system.release_matrices()
        x, info = solve_system(system, rtol=self.rtol, maxiter=self.maxiter, schur=self.schur,
                               preconditioner=pre, progress=self.progress, label=name,
                               workspace=self.ws)
        if key is None:   # walls: the next axis has other unknowns, so free the basis before its
            self.ws = None  # set-up; periodic: the next direction reuses it, pages already mapped
        info.setup_seconds += setup
        return x, info


class _Flow:
    """From a solution in reference units to fluxes, k and fields in SI units."""

    def __init__(self, shape, spacing, h_ref, bc, fluid, mu, rho, drive, p_out):
        self.shape, self.spacing, self.h_ref, self.bc, self.fluid = shape, spacing, h_ref, bc, fluid
        self.mu, self.rho, self.drive, self.p_out = mu, rho, drive, p_out

    def measure(self, system, us, a):
        """Plane fluxes, k by the outlet flux and by the mean velocity (reference units)."""
        planes = _plane_fluxes(system, us[a], a)
        sums = [float((us[i] * system.face_weight[i]).sum()) for i in range(3)]
        return self.measure_sums(planes, sums, a)

    def measure_sums(self, planes, weighted_sums, a):
        """:meth:`measure` from the plane fluxes along ``a`` and the weighted sums of each
        velocity component (what ranks of a distributed solve add up)."""
        shape, spacing = self.shape, self.spacing
        L_ref = shape[a] * spacing[a]
        A_ref = float(np.prod([shape[e] * spacing[e] for e in range(3) if e != a]))
        cell_volume = float(np.prod(spacing))
        V_box = int(np.prod(shape)) * cell_volume
        planes = np.asarray(planes, dtype=float)
        mean_u = weighted_sums[a] * cell_volume / V_box
        column = None
        if self.bc == "walls":
            q_in, q_out = planes[0], planes[-1]
            k_ref = q_out * L_ref / A_ref  # unit pressure drop, unit viscosity
            k_mv = mean_u * L_ref
        else:
            q_in = q_out = planes.mean()
            k_ref = mean_u  # unit body force
            k_mv = planes.mean() / A_ref
            column = [float(weighted_sums[i] * cell_volume / V_box) * self.h_ref**2 for i in range(3)]
        spread = (planes.max() - planes.min()) / max(abs(planes).max(), 1e-300)
        return dict(L_ref=L_ref, A_ref=A_ref, q_in=q_in, q_out=q_out, k_ref=k_ref, k_mv=k_mv,
                    column=column, spread=spread)

    def axis_result(self, name, m, info, cporo, seconds, thin):
        """The :class:`AxisResult` of one solved axis (``thin``: :func:`thin_channel_fraction`)."""
        h_ref, mu, drive = self.h_ref, self.mu, self.drive
        k = m["k_ref"] * h_ref**2
        # physical flow of the requested drive: Q = k A dP / (mu L)
        L_phys, A_phys = m["L_ref"] * h_ref, m["A_ref"] * h_ref**2
        scale = A_phys * drive / (mu * L_phys)
        q_darcy = k * drive / (mu * L_phys)
        gas = {}
        message = ""
        if thin > 0.25:
            message = (f"{thin:.0%} of the flow along {name} passes through one-voxel-wide "
                       "channels, where the MAC scheme over-predicts k (up to 3.6x): image at a "
                       "finer voxel size, or check the error with `refine` 2")
        if self.fluid == "gas":
            q0 = k * scale
            gas = dict(flux_reference_m3s=q0, flux_outlet_at_p_out_m3s=q0 * P_ATM / self.p_out)
        q_in, q_out = m["q_in"], m["q_out"]
        return AxisResult(
            axis=name, k_m2=k, k_mD=k / MILLIDARCY_M2, percolates=True, connected_porosity=cporo,
            iterations=info.iterations, relative_residual=info.relative_residual,
            converged=info.converged, solver_reason=info.reason, seconds=seconds,
            setup_seconds=info.setup_seconds, dofs=info.dofs,
            k_mean_velocity_m2=m["k_mv"] * h_ref**2,
            flux_in_m3s=(q_in / q_out) * k * scale if q_out else 0.0,
            flux_out_m3s=k * scale, mass_balance_error=float(m["spread"]),
            reynolds=self.rho * q_darcy * np.sqrt(k) / mu, message=message,
            thin_channel_fraction=thin, tensor_column_m2=m["column"], **gas)

    def fields(self, system, us, p, L_ref):
        """Cell-centred velocity (m/s) and pressure (Pa) of one solved axis."""
        vel, pres = cell_fields(system, us, p)
        # reference pressure scale: the drive across the box (walls) or the
        # body force times one reference length (periodic)
        p_scale = self.drive if self.bc == "walls" else self.drive / L_ref
        phi = pres * p_scale
        if self.fluid == "gas":
            phi_out = self.p_out**2 / (2 * P_ATM) if self.bc == "walls" else 0.0
            pres = np.sqrt(np.maximum(2 * P_ATM * (phi + phi_out), 0.0))
        else:
            pres = phi + (self.p_out if self.bc == "walls" else 0.0)
        return {"velocity": vel * p_scale * self.h_ref / self.mu, "pressure": pres}

"""What a permeability solve returns, and how a solution becomes one.

The typed results (:class:`AxisResult`, :class:`PermeabilityResult`,
:class:`Refinement`) and their JSON schema, the Darcy forms that turn a
solution in reference units into k and fluxes in SI units (``_Flow``; the
forms are described in :mod:`voxperm.stokes.permeability`), the diagnostics
of a solved MAC system (plane fluxes, thin channels, cell fields), and the
JSON checkpoints of several axes.  Both backends (serial and PETSc) build
their results here.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..io.images import ImageError
from ..units import MILLIDARCY_M2
from .mac import _shift

__all__ = ["Refinement", "AxisResult", "PermeabilityResult", "P_ATM", "thin_channel_fraction",
           "cell_fields", "permeability_tensor"]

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
    solver : str
        The serial solver that produced k (``'assembled'`` or ``'lean'``; empty for PETSc).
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
    solver: str = ""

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
    solver: str = "assembled"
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
            "solver": self.solver,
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
    exists = fid >= 0
    thin = thin_faces(fid, a, system.bc == "periodic")
    w = np.abs(u[fid[exists]])
    tot = w.sum()
    return float(w[thin[exists]].sum() / tot) if tot > 0 else 0.0


def thin_faces(fid, a, periodic) -> np.ndarray:
    """Faces normal to ``a`` whose neighbours on both sides along some tangential axis
    are missing (one-voxel-wide channels; see :func:`thin_channel_fraction`).

    Parameters
    ----------
    fid : int ndarray
        Face numbers of component ``a`` (-1: no unknown).
    a : int
        The component.
    periodic : bool

    Returns
    -------
    bool ndarray
        Same shape as ``fid``.
    """
    thin = np.zeros(fid.shape, dtype=bool)
    for e in range(3):
        if e != a:
            thin |= (_shift(fid, e, -1, periodic, -1) < 0) & (_shift(fid, e, 1, periodic, -1) < 0)
    return thin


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

    def axis_result(self, name, m, info, cporo, seconds, thin, solver="", note=""):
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
        if note:
            message = f"{note}; {message}" if message else note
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
            thin_channel_fraction=thin, tensor_column_m2=m["column"], solver=solver, **gas)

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


_FINGERPRINT_KEYS = ("bc", "fluid", "p_in", "p_out", "viscosity", "density", "rtol", "schur", "wall",
                     "backend", "solver")


def permeability_tensor(res: PermeabilityResult, axes) -> list | None:
    """The full tensor (m²; rows = flux, columns = forcing) of a periodic run.

    Parameters
    ----------
    res : PermeabilityResult
        A result holding each forcing direction's flux column
        (:attr:`AxisResult.tensor_column_m2`, set by periodic solves).
    axes : sequence of str
        The axes solved, in order.

    Returns
    -------
    list of list of float, or None
        None unless all three axes were solved with periodic boundaries.
    """
    if res.bc != "periodic" or list(axes) != ["x", "y", "z"]:
        return None
    cols = [res.axes[a].tensor_column_m2 for a in axes]
    if any(c is None for c in cols):
        return None
    return np.array(cols).T.tolist()


def _checkpointed(path, fp, axes) -> dict:
    """Axes a checkpoint at ``path`` holds for fingerprint ``fp`` (else {})."""
    try:
        old = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}
    if old.get("fingerprint") != fp:
        return {}
    return {a: AxisResult.from_dict(a, d) for a, d in old.get("axes", {}).items() if a in axes}


def _as_dict(res, axes, source, fp) -> dict:
    data = replace(res, axes={a: res.axes[a] for a in axes if a in res.axes}).to_dict()
    data["source"] = source
    data["fingerprint"] = fp
    return data

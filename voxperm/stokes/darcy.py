"""From a solved MAC system to Darcy permeability: the Darcy forms, fluxes and fields.

:class:`DarcyFlow` turns a solution in reference units into k, fluxes and fields in SI
units (the liquid and gas forms are described in :mod:`voxperm.stokes.permeability`);
the diagnostics of a solution (plane fluxes, one-voxel channels, cell-centred fields)
live here too.  Both backends (serial and PETSc) use them; the results they build are
the plain data of :mod:`voxperm.stokes.results`.
"""
from __future__ import annotations

import numpy as np

from ..io.images import ImageError
from ..units import MILLIDARCY_M2
from .results import P_ATM, AxisResult

__all__ = ["DarcyFlow", "darcy_drive", "check_positive", "plane_fluxes", "thin_channel_fraction",
           "thin_faces", "cell_fields", "shift_along"]


def shift_along(arr, e, s, periodic, fill):
    """``out[..., i, ...] = arr[..., i + s, ...]`` along axis ``e``.

    Parameters
    ----------
    arr : ndarray
    e : int
        Axis.
    s : int
        Shift (positive: values come from higher indices).
    periodic : bool
        Wrap around; otherwise ``fill`` where nothing comes in.
    fill : scalar

    Returns
    -------
    ndarray
    """
    if periodic:
        return np.roll(arr, -s, axis=e)
    out = np.full_like(arr, fill)
    n = arr.shape[e]
    src = [slice(None)] * arr.ndim
    dst = [slice(None)] * arr.ndim
    if s > 0:
        src[e], dst[e] = slice(s, n), slice(0, n - s)
    else:
        src[e], dst[e] = slice(0, n + s), slice(-s, n)
    out[tuple(dst)] = arr[tuple(src)]
    return out


def check_positive(value, name: str, fix: str) -> float:
    """``value`` as a positive finite float, or a one-line error naming ``name`` and the ``fix``.

    Parameters
    ----------
    value : object
    name : str
    fix : str
        What the user should pass instead.

    Returns
    -------
    float

    Raises
    ------
    ImageError
        For a value that is not a number, not finite or not positive.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ImageError(f"{name} {value!r} is not a number: {fix}") from None
    if not (np.isfinite(v) and v > 0):
        raise ImageError(f"{name} must be positive and finite, got {value!r}: {fix}")
    return v


def plane_fluxes(system, u, a) -> np.ndarray:
    """Volumetric flux (reference units) through every face plane normal to ``a``.

    Parameters
    ----------
    system : MacSystem or MacOperator
        Has ``face_numbers``, ``cell_volume`` and ``spacing``.
    u : ndarray
        Face velocities of component ``a``.
    a : int

    Returns
    -------
    ndarray
        One flux per face plane, inlet to outlet.
    """
    fid = system.face_numbers(a)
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
    fid = system.face_numbers(a)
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
            thin |= (shift_along(fid, e, -1, periodic, -1) < 0) & (shift_along(fid, e, 1, periodic, -1) < 0)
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
        fid = system.face_numbers(d)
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


def darcy_drive(fluid: str, p_in, p_out, density) -> tuple:
    """Pressures, the drive of the Darcy form and the fluid density.

    Liquid: ``p_in - p_out`` (default 1 and 0 Pa); gas: ``(p_in² - p_out²) / (2 P0)``
    with absolute pressures (default 1.1 and 1 atm) and P0 = 1 atm; the density of
    air at the mean pressure and 20 °C unless given.

    Parameters
    ----------
    fluid : {'liquid', 'gas'}
    p_in, p_out, density : float or None

    Returns
    -------
    p_in, p_out, drive, density : float

    Raises
    ------
    ImageError
        For pressures that do not drive a flow from inlet to outlet.
    """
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


class DarcyFlow:
    """From a solution in reference units to fluxes, k and fields in SI units.

    Parameters
    ----------
    shape : tuple of int
        Image shape.
    spacing : ndarray
        Voxel edges in reference units.
    h_ref : float
        The reference length (m).
    bc, fluid : str
    mu, rho, drive, p_out : float
        Viscosity, density, the Darcy form's drive (:func:`darcy_drive`) and the outlet pressure.
    """

    def __init__(self, shape, spacing, h_ref, bc, fluid, mu, rho, drive, p_out):
        self.shape, self.spacing, self.h_ref, self.bc, self.fluid = shape, spacing, h_ref, bc, fluid
        self.mu, self.rho, self.drive, self.p_out = mu, rho, drive, p_out

    def measure(self, system, us, a):
        """Plane fluxes, k by the outlet flux and by the mean velocity (reference units).

        Parameters
        ----------
        system : MacSystem or MacOperator
        us : list of 3 ndarray
            Face velocities of the solution.
        a : int
            Flow axis.

        Returns
        -------
        dict
            See :meth:`measure_sums`.
        """
        planes = plane_fluxes(system, us[a], a)
        sums = [float((us[i] * system.face_weight[i]).sum()) for i in range(3)]
        return self.measure_sums(planes, sums, a)

    def measure_sums(self, planes, weighted_sums, a):
        """:meth:`measure` from the plane fluxes along ``a`` and the weighted sums of each
        velocity component (what ranks of a distributed solve add up).

        Parameters
        ----------
        planes : sequence of float
            Flux through each face plane normal to ``a`` (:func:`plane_fluxes`).
        weighted_sums : sequence of 3 float
            Sum of each component's face velocities times their face weights.
        a : int
            Flow axis.

        Returns
        -------
        dict
            ``L_ref``, ``A_ref`` (box length and cross-section), ``q_in``, ``q_out``,
            ``k_ref`` (k by the outlet flux), ``k_mv`` (by the mean velocity), ``column``
            (periodic: the tensor column) and ``spread`` (of the plane fluxes), in
            reference units.
        """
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
        """The :class:`AxisResult` of one solved axis.

        Parameters
        ----------
        name : str
            Axis name.
        m : dict
            :meth:`measure` of the solution.
        info : SolveInfo
            The linear solve's report.
        cporo : float
            Connected porosity.
        seconds : float
        thin : float
            :func:`thin_channel_fraction`.
        solver : str
        note : str
            Joined to the message.

        Returns
        -------
        AxisResult
        """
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
        """Cell-centred velocity (m/s) and pressure (Pa) of one solved axis.

        Parameters
        ----------
        system : MacSystem
        us : list of 3 ndarray
        p : ndarray
            The solution (reference units).
        L_ref : float
            Box length along the flow axis (reference units).

        Returns
        -------
        dict
            ``velocity`` (nx, ny, nz, 3) and ``pressure`` (nx, ny, nz).
        """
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

"""The error budget of a permeability: how far the k of a voxel image can be from the k
of the material it shows.

A binary image places each solid-pore interface only to within a voxel, and its
staircase is not the surface of the grains.  Both errors act through the wall: moving
the no-slip walls of a Stokes flow by a small distance ``delta`` (positive into the
solid) changes the viscous dissipation ``D`` at fixed flux by
``dD = -integral over the walls of mu * |du/dn|**2 * delta dS`` (Hadamard's shape
derivative of the Stokes dissipation), so the permeability changes by

    d(ln k) = integral of mu |du/dn|^2 delta dS / D.

:func:`wall_sensitivity` evaluates this on the discrete solution, with ``delta`` one
voxel edge of the wall's own direction: ``S = d(ln k) / d(delta in voxels)``.  For a
slit of ``W`` voxels it is ``6 / W`` (both walls), for a tube of radius ``R`` voxels
``4 / R``; it costs one pass over the faces after the solve.

:func:`error_budget` turns it into an interval: the interface term is
``S * INTERFACE_OFFSET * k``, with ``INTERFACE_OFFSET`` the effective displacement of
the walls, in voxels, that the image leaves open.  That offset is **calibrated**: it
is the split-conformal 95 % quantile of the offsets that the centred voxelisations of a
family of periodic sphere and cylinder arrays with analytic permeabilities need, checked
on their shifted voxelisations and on random packs (``benchmarks/error_family.py``; the
table and the split are in the verification docs).  It covers both the volume the staircase
misplaces and the staircase's own drag; it is not a bound.  One-voxel channels (near
grain contacts, mostly) get a term of their own, derived rather than calibrated (see
:class:`ErrorBudget`): the best estimate ``k_best`` is k less half their flux share, and the
term is that half, so a corrected value never carries an error smaller than its
correction.  The solver term is the true relative residual of the linear solve times ``k``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..units import MILLIDARCY_M2
from ._uncertainty import wall_shear_sum

__all__ = ["INTERFACE_OFFSET", "ErrorBudget", "wall_sensitivity", "dissipation", "error_budget"]

INTERFACE_OFFSET = 0.22
"""Effective wall displacement (voxels) of the interface term; calibrated (module docstring)."""


@dataclass
class ErrorBudget:
    """The error of one permeability, by term (all half-widths, m², of the interval
    ``k_best ± error``).

    Attributes
    ----------
    k_best_m2 : float
        The best estimate: the solved k less half the flux share of its one-voxel
        channels (``k (1 - f / 2)``; the solved k where there are none).
    error_m2 : float
        Half-width of the interval: the sum of the terms.
    interface_m2 : float
        Interface position and staircase: ``wall_sensitivity * offset * k``.
    thin_channels_m2 : float
        One-voxel channels: ``f k / 2`` with ``f`` their share of the flux
        (:func:`~voxperm.stokes.darcy.thin_channel_fraction`).  The MAC scheme gives
        such a channel 1/8 voxel², 3.6 times the continuum square duct, and the
        channel the image shows may be anything from closed to about a voxel wide,
        so the true flux through them lies between none and the solved one: the
        interval's centre moves down by half of it, and the term is that half.
    solver_m2 : float
        The linear solve: relative residual times ``k``.
    wall_sensitivity : float
        ``d(ln k) / d(wall displacement in voxels)``, :func:`wall_sensitivity`.
    interface_offset_voxels : float
        The displacement used.
    """

    k_best_m2: float
    error_m2: float
    interface_m2: float
    thin_channels_m2: float
    solver_m2: float
    wall_sensitivity: float
    interface_offset_voxels: float

    @property
    def relative(self) -> float:
        """``error / k_best`` (0 for k = 0)."""
        return self.error_m2 / self.k_best_m2 if self.k_best_m2 else 0.0

    def to_dict(self) -> dict:
        """The JSON fields (mD beside m²).

        Returns
        -------
        dict
        """
        mD = MILLIDARCY_M2
        return dict(k_best_m2=self.k_best_m2, k_best_mD=self.k_best_m2 / mD,
                    error_m2=self.error_m2, error_mD=self.error_m2 / mD,
                    error_interface_mD=self.interface_m2 / mD,
                    error_thin_channels_mD=self.thin_channels_m2 / mD,
                    error_solver_mD=self.solver_m2 / mD,
                    wall_sensitivity=self.wall_sensitivity,
                    interface_offset_voxels=self.interface_offset_voxels)

    @classmethod
    def from_dict(cls, d: dict) -> "ErrorBudget | None":
        """Rebuild from :meth:`to_dict`'s keys inside an axis' JSON (None when absent).

        Parameters
        ----------
        d : dict

        Returns
        -------
        ErrorBudget or None
        """
        keys = ("k_best_m2", "error_m2", "error_interface_mD", "error_thin_channels_mD",
                "error_solver_mD", "wall_sensitivity", "interface_offset_voxels")
        if not all(k in d for k in keys):
            return None
        mD = MILLIDARCY_M2
        return cls(k_best_m2=d["k_best_m2"], error_m2=d["error_m2"],
                   interface_m2=d["error_interface_mD"] * mD,
                   thin_channels_m2=d["error_thin_channels_mD"] * mD,
                   solver_m2=d["error_solver_mD"] * mD, wall_sensitivity=d["wall_sensitivity"],
                   interface_offset_voxels=d["interface_offset_voxels"])

    def describe(self, unit: str = "mD") -> str:
        """``'83.1 ± 4.2 mD (interface 4.2, thin channels < 0.04, solver < 0.04)'``: a term
        below 1 % of the half-width is shown as an upper bound.

        Parameters
        ----------
        unit : {'mD', 'm2'}

        Returns
        -------
        str
        """
        s = 1 / MILLIDARCY_M2 if unit == "mD" else 1.0
        floor = 0.01 * self.error_m2 * s

        def term(v):
            return f"< {floor:.1g}" if v * s < floor else _fmt(v * s)
        return (f"{_fmt(self.k_best_m2 * s)} ± {_fmt(self.error_m2 * s)} {unit} "
                f"(interface {term(self.interface_m2)}, thin channels {term(self.thin_channels_m2)}, "
                f"solver {term(self.solver_m2)})")


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def dissipation(k_ref: float, L_ref: float, A_ref: float, bc: str) -> float:
    """Viscous dissipation of the solved flow in reference units (unit viscosity).

    Parameters
    ----------
    k_ref : float
        k in reference units (voxel edge²).
    L_ref, A_ref : float
        Box length along the flow and cross-section (reference units).
    bc : {'walls', 'periodic'}
        Unit pressure drop across the box, or unit body force.

    Returns
    -------
    float
        ``Q * dP``: ``k A / L`` with walls, ``k L A`` periodic.
    """
    return k_ref * A_ref / L_ref if bc == "walls" else k_ref * L_ref * A_ref


def wall_sensitivity(system, us, power: float, wall: str = "corner") -> float:
    """``d(ln k) / d(delta)``, the change of k per voxel of wall displacement, from one solution.

    Parameters
    ----------
    system : MacSystem or MacOperator
        Has ``face_numbers``, ``face_weight``, ``fluid``, ``spacing``, ``bc``.
    us : list of 3 ndarray
        Face velocities of the solution (reference units, unit viscosity).
    power : float
        Its dissipation, :func:`dissipation`.
    wall : {'corner', 'mirror'}
        The wall rule it was solved with.

    Returns
    -------
    float
        0 when the flow has no wall of the image (an empty box).

    Examples
    --------
    A slit of 20 voxels between two solid layers (continuum: 6 / W = 0.3):

    >>> import numpy as np
    >>> from voxperm.stokes.mac import assemble
    >>> from voxperm.stokes.solver import solve_system
    >>> pore = np.ones((4, 4, 22), bool); pore[:, :, [0, -1]] = False
    >>> sysm = assemble(pore, "periodic", force=0)
    >>> x, info = solve_system(sysm, rtol=1e-10)
    >>> us, p = sysm.split(x)
    >>> k = us[0].mean() * 20 / 22
    >>> round(wall_sensitivity(sysm, us, dissipation(k, 4, 4 * 22, "periodic")), 2)
    0.3
    """
    if power <= 0:
        return 0.0
    spacing = np.asarray(system.spacing, float)
    vol = float(np.prod(spacing))
    inv_h2 = 1.0 / spacing**2
    fluid = np.ascontiguousarray(system.fluid, dtype=bool)
    periodic = system.bc == "periodic"
    total = 0.0
    weights = system.face_weight               # a property on a MacOperator: once
    for d in range(3):
        if us[d].size == 0:
            continue
        total += wall_shear_sum(system.face_numbers(d), np.asarray(us[d], float), np.asarray(weights[d], float),
                                fluid, d, periodic, wall == "mirror", inv_h2)
    return float(total * vol / power)


def error_budget(k_m2: float, sensitivity: float, relative_residual: float,
                 thin_fraction: float = 0.0, offset: float = INTERFACE_OFFSET) -> ErrorBudget:
    """The interval of one k from its wall sensitivity, its one-voxel channels and its solve.

    Parameters
    ----------
    k_m2 : float
        The solved k.
    sensitivity : float
        :func:`wall_sensitivity`.
    relative_residual : float
        True relative residual of the solve.
    thin_fraction : float
        Share of the flux in one-voxel channels
        (:func:`~voxperm.stokes.darcy.thin_channel_fraction`).
    offset : float
        Wall displacement in voxels (default the calibrated ``INTERFACE_OFFSET``).

    Returns
    -------
    ErrorBudget

    Examples
    --------
    >>> b = error_budget(80e-15, 0.25, 1e-7, offset=0.2)
    >>> round(b.relative, 4), b.describe("m2")
    (0.05, '8e-14 ± 4e-15 m2 (interface 4e-15, thin channels < 4e-17, solver < 4e-17)')
    >>> round(error_budget(80e-15, 0.25, 1e-7, thin_fraction=0.1).k_best_m2, 20)   # 5 % of k down
    7.6e-14
    """
    k = abs(k_m2)
    interface = k * sensitivity * offset
    thin = 0.5 * k * thin_fraction
    solver = k * relative_residual
    return ErrorBudget(k_best_m2=float(k_m2 - np.sign(k_m2) * thin),
                       error_m2=float(interface + thin + solver),
                       interface_m2=interface, thin_channels_m2=thin, solver_m2=solver,
                       wall_sensitivity=sensitivity, interface_offset_voxels=offset)

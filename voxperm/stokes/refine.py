"""Resolution studies and Richardson extrapolation of the permeability.

Two kinds of refinement give two different error estimates:

* :func:`upsample` splits every voxel into ``f**3`` voxels.  The geometry is
  unchanged, so the study measures the discretisation error of the MAC scheme
  on *that* voxel geometry -- the right question for a CT scan.  The scheme is
  second order there (order 2 is assumed with two levels).
* Re-rasterising a packing at half the voxel size (pass the images yourself
  to :func:`resolution_study`) also captures the staircase error of curved
  grains, which is first order in the voxel size (pass ``order=1``).

With three or more levels the observed order is estimated from the last three.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..io.images import check_pore, parse_voxel_size
from ..units import MILLIDARCY_M2

__all__ = ["upsample", "richardson", "RichardsonEstimate", "resolution_study", "refine_study"]


def upsample(pore, factor: int = 2) -> np.ndarray:
    """Split each voxel into ``factor**3`` voxels of the same phase.

    Parameters
    ----------
    pore : ndarray of bool
    factor : int
        Positive integer.

    Returns
    -------
    ndarray of bool
        ``factor`` times larger along each axis.

    Raises
    ------
    InputError
        For a factor that is not a positive integer.

    Examples
    --------
    >>> import numpy as np
    >>> upsample(np.ones((2, 3, 4), bool)).shape
    (4, 6, 8)
    """
    f = int(factor)
    if f < 1:
        raise InputError(f"upsampling factor must be a positive integer, got {factor}")
    out = np.asarray(pore)
    for ax in range(3):
        out = np.repeat(out, f, axis=ax)
    return out


@dataclass
class RichardsonEstimate:
    """Richardson extrapolation of a sequence of solutions on refined grids.

    ``error_estimate`` is the estimated relative error of the finest solution,
    ``|k_finest - k_extrapolated| / |k_extrapolated|``.
    """

    k_extrapolated: float
    error_estimate: float
    order: float
    order_observed: bool
    ratio: float
    values: list = field(default_factory=list)


def richardson(values, ratio: float = 2.0, order: float | None = 2.0) -> RichardsonEstimate:
    """Richardson-extrapolate values computed at spacings ``h, h/r, h/r**2, ...``.

    Parameters
    ----------
    values : sequence of float
        Coarse to fine.
    ratio : float
        Refinement ratio between consecutive levels.
    order : float or None
        Assumed order of the error.  With three or more values the observed
        order is used when it is positive and finite (``order`` is then only
        the fallback); ``None`` requires three values.

    Returns
    -------
    RichardsonEstimate
        The extrapolated value, the error estimate of the finest value and the
        order used.

    Raises
    ------
    InputError
        With fewer than two values, or without ``order`` and no usable
        observed order.

    Examples
    --------
    >>> e = richardson([1.0 + 1.0, 1.0 + 0.25], ratio=2.0, order=2.0)   # k + C h^2
    >>> round(e.k_extrapolated, 12)
    1.0
    """
    v = [float(x) for x in values]
    if len(v) < 2:
        raise InputError("Richardson extrapolation needs at least two levels")
    p, observed = order, False
    if len(v) >= 3:
        d1, d2 = v[-2] - v[-3], v[-1] - v[-2]
        if d1 != 0 and d2 != 0 and d1 * d2 > 0:
            po = math.log(abs(d1 / d2)) / math.log(ratio)
            if np.isfinite(po) and po > 0:
                p, observed = po, True
    if p is None:
        raise InputError("order unknown: give order= or at least three levels with a monotone trend")
    fine, coarse = v[-1], v[-2]
    ext = fine + (fine - coarse) / (ratio**p - 1.0)
    err = abs(fine - ext) / abs(ext) if ext != 0 else float("inf")
    return RichardsonEstimate(k_extrapolated=ext, error_estimate=err, order=float(p),
                              order_observed=observed, ratio=float(ratio), values=v)


def resolution_study(images, axis="z", order: float | None = 1.0, ratio: float = 2.0, **kwargs):
    """Solve a sequence of images of the same sample at refined voxel sizes.

    Parameters
    ----------
    images : sequence of (pore, voxel_size)
        Coarse to fine, each ``ratio`` times finer than the previous one.
    axis, kwargs
        Passed to :func:`voxperm.stokes.permeability`.
    order : float or None
        Assumed order (1 for re-rasterised curved grains).

    Returns
    -------
    results : list of PermeabilityResult
        Coarse to fine; the finest one's axes carry ``k_extrapolated_m2``,
        ``error_estimate`` and ``richardson_order`` in their ``extra``.
    estimates : dict
        Axis name -> :class:`RichardsonEstimate`.
    """
    from .permeability import Refinement, permeability

    results = [permeability(pore, vs, axis=axis, **kwargs) for pore, vs in images]
    estimates = {}
    finest = results[-1]
    for name, r in finest.axes.items():
        ks = [res.axes[name].k_m2 for res in results]
        if not r.percolates or min(ks) <= 0:
            est = RichardsonEstimate(0.0 if not r.percolates else r.k_m2, float("nan"),
                                     float("nan"), False, ratio, ks)
        else:
            est = richardson(ks, ratio=ratio, order=order)
        estimates[name] = est
        r.refinement = Refinement(
            k_extrapolated_m2=est.k_extrapolated, k_extrapolated_mD=est.k_extrapolated / MILLIDARCY_M2,
            error_estimate=est.error_estimate, richardson_order=est.order,
            richardson_order_observed=est.order_observed, levels_k_m2=ks,
            levels_seconds=[res.axes[name].seconds for res in results],
            levels_dofs=[res.axes[name].dofs for res in results])
    return results, estimates


def refine_study(pore, voxel_size, axis="z", levels: int = 2, **kwargs):
    """Resolution study of a voxel image by upsampling (factor 2 per level).

    ``levels=2`` solves the image and its 2x up-sampled copy (8x the voxels)
    and extrapolates with the MAC scheme's order 2 (``levels=3`` estimates the
    order).  Returns the same as :func:`resolution_study`.

    Parameters
    ----------
    pore : ndarray of bool
        The image (True = pore).
    voxel_size : float or sequence of 3 float
        Metres.
    axis : str or list
        Flow axis (axes).
    levels : int
        At least 2.
    **kwargs
        Passed to :func:`voxperm.stokes.permeability`.

    Returns
    -------
    results : list of PermeabilityResult
    estimates : dict of str to RichardsonEstimate

    Raises
    ------
    InputError
        For fewer than two levels.

    Examples
    --------
    A 12³ cell of a simple-cubic array and its 2× up-sampled copy (24³):

    >>> from voxperm.generators import sc_sphere_array
    >>> results, est = refine_study(sc_sphere_array(12, 0.2), 1e-6, axis="z", levels=2)
    >>> [r.shape for r in results], 0 < est["z"].error_estimate < 1
    ([(12, 12, 12), (24, 24, 24)], True)
    """
    pore = check_pore(pore)
    vs = np.asarray(parse_voxel_size(voxel_size))
    if levels < 2:
        raise InputError("a resolution study needs at least two `levels` (2 or more)")
    images = [(upsample(pore, 2**i), tuple(vs / 2**i)) for i in range(levels)]
    return resolution_study(images, axis=axis, order=2.0, **kwargs)

"""Anisotropy of permeability per compaction stage (the paper's section 4.2).

k_h is the mean of k_x and k_y, k_v is k_z, and the anisotropy index is
AI = k_v / k_h (the paper reports 0.56 -> 0.51 for its clay-rich sediment
from 0 to 16 MPa, 0.97 for monodisperse spheres).
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .fit import piecewise_linear_fit

__all__ = ["stage_anisotropy", "principal_permeability", "relative_decrease", "anisotropy_fit"]


def stage_anisotropy(k_mD: dict) -> dict:
    """Horizontal and vertical permeability and the anisotropy index of one stage.

    k_h is the mean of k_x and k_y, k_v is k_z, AI = k_v / k_h.

    Parameters
    ----------
    k_mD : dict
        ``{'x': kx, 'y': ky, 'z': kz}`` (any one unit, e.g. mD).

    Returns
    -------
    dict
        ``kh_mD``, ``kv_mD``, ``ai`` and ``inv_ai``.  AI is NaN (not an error)
        when k_h is zero, i.e. the stage does not flow horizontally; k_v = 0 with
        k_h > 0 gives AI = 0 and 1/AI NaN.

    Raises
    ------
    InputError
        When an axis is missing.

    Examples
    --------
    >>> stage_anisotropy({"x": 20.0, "y": 30.0, "z": 12.5})["ai"]
    0.5
    """
    missing = [a for a in "xyz" if a not in k_mD]
    if missing:
        raise InputError(f"permeability along {', '.join(missing)} is missing: solve all three axes")
    kh = 0.5 * (float(k_mD["x"]) + float(k_mD["y"]))
    kv = float(k_mD["z"])
    ai = kv / kh if kh > 0 else float("nan")
    return dict(kh_mD=kh, kv_mD=kv, ai=ai, inv_ai=1.0 / ai if ai > 0 else float("nan"))


def principal_permeability(tensor) -> dict:
    """Principal permeabilities and directions of a full permeability tensor.

    A periodic solve along x, y and z gives the tensor column by column (the mean
    flux each forcing direction drives).  Onsager reciprocity makes the exact
    tensor symmetric; the discrete one is symmetric to the solver tolerance, so
    the principal values are those of the symmetric part and the skew part is
    reported as a check.

    Parameters
    ----------
    tensor : (3, 3) array_like
        k (any one unit), rows = flux, columns = forcing.

    Returns
    -------
    dict
        ``values`` (largest first), ``directions`` (3x3, column ``i`` is the unit
        vector of ``values[i]``, its largest component positive), ``asymmetry``
        (``|K - K^T| / |K|`` in the Frobenius norm) and ``dip_deg``, the angle of
        each principal direction from the horizontal x-y plane.

    Raises
    ------
    InputError
        When the tensor is not 3x3 or not finite.

    Examples
    --------
    >>> out = principal_permeability([[100.0, 0, 0], [0, 50.0, 0], [0, 0, 20.0]])
    >>> out["values"]
    [100.0, 50.0, 20.0]
    >>> out["dip_deg"]
    [0.0, 0.0, 90.0]
    """
    k = np.asarray(tensor, dtype=float)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)):
        raise InputError(f"a permeability tensor must be a finite 3x3 array, not shape {k.shape}: "
                         "solve x, y and z with periodic boundaries")
    sym = 0.5 * (k + k.T)
    norm = float(np.linalg.norm(k))
    w, v = np.linalg.eigh(sym)
    order = np.argsort(w)[::-1]
    w, v = w[order], v[:, order]
    for i in range(3):
        j = int(np.argmax(np.abs(v[:, i])))
        if v[j, i] < 0:
            v[:, i] = -v[:, i]
    dip = np.degrees(np.arcsin(np.clip(np.abs(v[2, :]), 0.0, 1.0)))
    return dict(values=[float(x) for x in w], directions=v.tolist(),
                asymmetry=float(np.linalg.norm(k - k.T) / norm) if norm > 0 else 0.0,
                dip_deg=[round(float(x), 6) + 0.0 for x in dip])


def relative_decrease(stress, k) -> list:
    """Relative decrease of ``k`` over each interval of consecutive stresses.

    Parameters
    ----------
    stress : sequence of float
        Stresses (any order; sorted here).
    k : sequence of float
        The quantity at each stress (e.g. k_h).

    Returns
    -------
    list of dict
        ``{'from_mpa', 'to_mpa', 'decrease'}`` with ``decrease = (k_i - k_j) / k_i``
        (NaN where ``k_i`` is not positive).

    Examples
    --------
    >>> round(relative_decrease([0, 3], [24.31, 13.11])[0]["decrease"], 4)   # the paper's k_h
    0.4607
    """
    s = np.asarray(stress, float)
    k = np.asarray(k, float)
    order = np.argsort(s, kind="stable")
    s, k = s[order], k[order]
    return [dict(from_mpa=float(s[i]), to_mpa=float(s[i + 1]),
                 decrease=float((k[i] - k[i + 1]) / k[i]) if k[i] > 0 else float("nan"))
            for i in range(len(s) - 1)]


def anisotropy_fit(stress, inv_ai, min_points: int = 3):
    """Piecewise-linear fit of 1/AI against stress (eq. 10 of the paper).

    Stages whose 1/AI is not finite are left out.

    Parameters
    ----------
    stress : sequence of float
        Stress of each stage (MPa).
    inv_ai : sequence of float
        1/AI of each stage.
    min_points : int
        Fewest stages in each segment.

    Returns
    -------
    PiecewiseFit
    """
    s = np.asarray(stress, float)
    v = np.asarray(inv_ai, float)
    ok = np.isfinite(s) & np.isfinite(v)
    return piecewise_linear_fit(s[ok], v[ok], min_points=min_points)

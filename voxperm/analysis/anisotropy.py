"""Anisotropy of permeability per compaction stage (the paper's section 4.2).

k_h is the mean of k_x and k_y, k_v is k_z, and the anisotropy index is
AI = k_v / k_h (the paper reports 0.56 -> 0.51 for its clay-rich sediment
from 0 to 16 MPa, 0.97 for monodisperse spheres).
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .fit import piecewise_linear_fit

__all__ = ["stage_anisotropy", "relative_decrease", "anisotropy_fit"]


def stage_anisotropy(k_mD: dict) -> dict:
    """``{'kh_mD', 'kv_mD', 'ai', 'inv_ai'}`` from ``{'x': kx, 'y': ky, 'z': kz}``.

    AI is NaN (not an error) when k_h is zero, i.e. the stage does not flow
    horizontally; k_v = 0 with k_h > 0 gives AI = 0.
    """
    missing = [a for a in "xyz" if a not in k_mD]
    if missing:
        raise InputError(f"permeability along {', '.join(missing)} is missing: solve all three axes")
    kh = 0.5 * (float(k_mD["x"]) + float(k_mD["y"]))
    kv = float(k_mD["z"])
    ai = kv / kh if kh > 0 else float("nan")
    return dict(kh_mD=kh, kv_mD=kv, ai=ai, inv_ai=1.0 / ai if ai > 0 else float("nan"))


def relative_decrease(stress, k) -> list:
    """Relative decrease ``(k_i - k_j) / k_i`` over each interval of consecutive
    stresses, as ``[{'from_mpa', 'to_mpa', 'decrease'}]``."""
    s = np.asarray(stress, float)
    k = np.asarray(k, float)
    order = np.argsort(s, kind="stable")
    s, k = s[order], k[order]
    return [dict(from_mpa=float(s[i]), to_mpa=float(s[i + 1]),
                 decrease=float((k[i] - k[i + 1]) / k[i]) if k[i] > 0 else float("nan"))
            for i in range(len(s) - 1)]


def anisotropy_fit(stress, inv_ai, min_points: int = 3):
    """Piecewise-linear fit of 1/AI against stress (eq. 10 of the paper)."""
    s = np.asarray(stress, float)
    v = np.asarray(inv_ai, float)
    ok = np.isfinite(s) & np.isfinite(v)
    return piecewise_linear_fit(s[ok], v[ok], min_points=min_points)

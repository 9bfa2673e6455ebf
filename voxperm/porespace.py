"""Pore-space preparation: which fluid voxels can carry flow.

Connectivity is face connectivity (6-neighbourhood), because fluid in the MAC
scheme only passes through voxel faces; two pores touching along an edge or a
corner are not connected.

Two notions are provided:

* :func:`flowing_fluid` for the ``walls`` boundary condition: the fluid
  connected to *both* the inlet and the outlet face of the flow axis.  Dead-end
  branches of that cluster stay (they hold stagnant fluid and pressure), while
  isolated pores and clusters touching one face only are removed.
* :func:`percolating_fluid_periodic` for the ``periodic`` boundary condition:
  the fluid of clusters that wrap around the periodic box along the forcing
  direction (non-zero winding), which is the only fluid that can carry a net
  flux.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .errors import InputError

__all__ = [
    "AXES",
    "axis_index",
    "flowing_fluid",
    "percolating_fluid_periodic",
    "PoreSpaceSummary",
    "summarize",
]

AXES = ("x", "y", "z")
_FACE_STRUCTURE = ndimage.generate_binary_structure(3, 1)


def axis_index(axis) -> int:
    """The array axis (0, 1, 2) of ``'x'``, ``'y'``, ``'z'`` or an int.

    Parameters
    ----------
    axis : str or int

    Returns
    -------
    int

    Raises
    ------
    InputError
        For anything else, with the accepted values in the message.

    Examples
    --------
    >>> axis_index("z"), axis_index(1)
    (2, 1)
    """
    if isinstance(axis, (int, np.integer)) and int(axis) in (0, 1, 2):
        return int(axis)
    if isinstance(axis, str) and axis.lower() in AXES:
        return AXES.index(axis.lower())
    raise InputError(f"unknown axis {axis!r}: use one of 'x', 'y', 'z' (array axes 0, 1, 2)")


def flowing_fluid(pore: np.ndarray, axis) -> np.ndarray:
    """Fluid connected to both the inlet and the outlet face along ``axis``.

    Parameters
    ----------
    pore : (nx, ny, nz) bool ndarray
        True where the voxel is pore (fluid).
    axis : {'x', 'y', 'z'} or int
        Flow axis; the inlet is the face at index 0, the outlet the last face.

    Returns
    -------
    ndarray of bool
        Same shape as ``pore``; all False when the image does not percolate.
    """
    a = axis_index(axis)
    labels, n = ndimage.label(pore, structure=_FACE_STRUCTURE)
    if n == 0:
        return np.zeros(pore.shape, dtype=bool)
    inlet = np.unique(np.take(labels, 0, axis=a))
    outlet = np.unique(np.take(labels, -1, axis=a))
    both = np.intersect1d(inlet[inlet > 0], outlet[outlet > 0])
    keep = np.zeros(n + 1, dtype=bool)
    keep[both] = True
    return keep[labels]


def _periodic_windings(pore: np.ndarray):
    """Label periodic clusters and find along which axes each one wraps.

    Returns ``(labels, root, wraps)`` where ``labels`` is the non-periodic
    labelling, ``root[l]`` the periodic cluster of label ``l`` and
    ``wraps[root, d]`` True when that cluster has non-zero winding along ``d``.
    """
    labels, n = ndimage.label(pore, structure=_FACE_STRUCTURE)
    # Edges between labels across each periodic face, with the shift crossed.
    edges = []
    for d in range(3):
        lo = np.take(labels, 0, axis=d)
        hi = np.take(labels, -1, axis=d)
        m = (lo > 0) & (hi > 0)
        if m.any():
            pairs = np.unique(np.stack([hi[m], lo[m]], axis=1), axis=0)
            for p, q in pairs:
                edges.append((int(p), int(q), d))
    adj = [[] for _ in range(n + 1)]
    for p, q, d in edges:
        shift = np.zeros(3, dtype=np.int64)
        shift[d] = 1
        adj[p].append((q, shift))  # going from the high face to the low face: +1 cell
        adj[q].append((p, -shift))
    root = np.zeros(n + 1, dtype=np.int64)
    offset = np.zeros((n + 1, 3), dtype=np.int64)
    seen = np.zeros(n + 1, dtype=bool)
    wraps = np.zeros((n + 1, 3), dtype=bool)
    for start in range(1, n + 1):
        if seen[start]:
            continue
        seen[start] = True
        root[start] = start
        stack = [start]
        while stack:
            p = stack.pop()
            for q, s in adj[p]:
                o = offset[p] + s
                if not seen[q]:
                    seen[q] = True
                    root[q] = start
                    offset[q] = o
                    stack.append(q)
                else:
                    wraps[start] |= o != offset[q]
    return labels, root, wraps


def percolating_fluid_periodic(pore: np.ndarray, axis=None) -> np.ndarray:
    """Fluid of the periodic clusters that wrap around the box.

    Parameters
    ----------
    pore : (nx, ny, nz) bool ndarray
        True where the voxel is pore.
    axis : {'x', 'y', 'z'}, int or None
        Keep clusters wrapping along this axis; ``None`` keeps clusters that
        wrap along any axis.

    Returns
    -------
    ndarray of bool
    """
    labels, root, wraps = _periodic_windings(pore)
    if axis is None:
        ok = wraps.any(axis=1)
    else:
        ok = wraps[:, axis_index(axis)]
    keep = ok[root]
    keep[0] = False
    return keep[labels]


@dataclass
class PoreSpaceSummary:
    """Porosity and percolation of an image along one axis."""

    axis: str
    porosity: float
    connected_porosity: float
    percolates: bool


def summarize(pore: np.ndarray, axis, bc: str = "walls") -> PoreSpaceSummary:
    """Total porosity, connected porosity and percolation along ``axis``.

    Parameters
    ----------
    pore : ndarray of bool
        The image (True = pore).
    axis : str or int
        Flow axis.
    bc : {'walls', 'periodic'}
        Walls: fluid connected to both the inlet and the outlet face;
        periodic: clusters that wrap around the box along ``axis``.

    Returns
    -------
    PoreSpaceSummary

    Raises
    ------
    InputError
        For an unknown boundary condition.
    """
    a = axis_index(axis)
    if bc == "walls":
        conn = flowing_fluid(pore, a)
    elif bc == "periodic":
        conn = percolating_fluid_periodic(pore, a)
    else:
        raise InputError(f"unknown boundary condition {bc!r}: use 'walls' or 'periodic'")
    n = pore.size
    c = int(conn.sum())
    return PoreSpaceSummary(AXES[a], float(pore.sum()) / n, c / n, c > 0)

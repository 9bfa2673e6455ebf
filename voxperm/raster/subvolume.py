"""Which box of a packing to rasterise, and at which voxel size.

The paper cuts a 30 um cube from the centre of its samples, at least 35 um
from the walls and the free surface, so that wall ordering does not enter the
permeability.  :func:`central_cube` does that and refuses cubes that come
closer than ``margin`` to a wall or to the bed surface; :func:`check_box` does
the same for any box.  :func:`choose_voxel_size` turns "N voxels per grain
diameter" into metres and warns when the thinnest grain is under 3 voxels.
"""
from __future__ import annotations

import warnings

import numpy as np

from .grains import Grains, GrainsError, sample_box

__all__ = ["central_cube", "check_box", "choose_voxel_size", "ResolutionWarning", "parse_triple",
           "parse_box"]


class ResolutionWarning(UserWarning):
    """A grain feature spans fewer voxels than the solver can resolve."""


def parse_triple(text, what="`center`") -> np.ndarray:
    """Three numbers from ``"x,y,z"`` (metres).

    Parameters
    ----------
    text : str
    what : str
        Named in error messages.

    Returns
    -------
    ndarray, shape (3,)

    Raises
    ------
    GrainsError
        When the text is not three finite numbers.

    Examples
    --------
    >>> parse_triple("60e-6,60e-6,80e-6").tolist()
    [6e-05, 6e-05, 8e-05]
    """
    try:
        vals = [float(t) for t in str(text).split(",")]
    except ValueError:
        raise GrainsError(f"{what} {text!r}: give three numbers in metres, e.g. 60e-6,60e-6,80e-6") \
            from None
    if len(vals) != 3 or not all(np.isfinite(vals)):
        raise GrainsError(f"{what} {text!r}: give three finite numbers x,y,z in metres")
    return np.array(vals)


def parse_box(text):
    """A box from ``"x0,y0,z0,x1,y1,z1"`` (metres).

    Parameters
    ----------
    text : str

    Returns
    -------
    lo, hi : ndarray, shape (3,)

    Raises
    ------
    GrainsError
        When the text is not six finite numbers with each upper value above the lower one.
    """
    try:
        vals = [float(t) for t in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) != 6 or not all(np.isfinite(vals)):
        raise GrainsError(f"`box` {text!r}: give six numbers x0,y0,z0,x1,y1,z1 in metres")
    lo, hi = np.array(vals[:3]), np.array(vals[3:])
    if np.any(hi <= lo):
        raise GrainsError(f"`box` {text!r}: each upper corner value must exceed the lower one")
    return lo, hi


def check_box(grains: Grains, lo, hi, margin: float = 0.0) -> dict:
    """Check that the box ``[lo, hi]`` keeps ``margin`` from the bounds of the sample.

    The bounds are every wall, the floor and the free surface; periodic faces
    need no margin.

    Parameters
    ----------
    grains : Grains
    lo, hi : array_like, shape (3,)
        The box (m).
    margin : float
        Least distance (m).

    Returns
    -------
    dict
        The clearance (m) to each bounded face.

    Raises
    ------
    GrainsError
        Naming the face that is too close and the fix, or the axis along which
        the box exceeds the period.
    """
    slo, shi, faces = sample_box(grains)
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    clear = {}
    for a, ax in enumerate("xyz"):
        if grains.periodic[a]:
            L = grains.hi[a] - grains.lo[a]
            if hi[a] - lo[a] > L * (1 + 1e-9):
                raise GrainsError(f"box edge along {ax} ({hi[a] - lo[a]:.4g} m) exceeds the "
                                  f"periodic length {L:.4g} m: use a smaller cube")
            continue
        for side, gap in (("-", lo[a] - slo[a]), ("+", shi[a] - hi[a])):
            name = ax + side
            clear[name] = float(gap)
            if gap < margin * (1 - 1e-9):
                what = {"wall": "wall", "surface": "free surface", "box": "packing edge"}[faces[name]]
                raise GrainsError(
                    f"the box comes {gap * 1e6:.3g} um from the {what} at {name} (margin "
                    f"{margin * 1e6:.3g} um): use a smaller `cube`, a smaller `margin`, "
                    "or move `center`")
    return clear


def central_cube(grains: Grains, edge: float, margin: float = 0.0, center=None):
    """The cube of edge ``edge`` centred in the sample (or at ``center``).

    The sample is the part of the packing box bounded by its walls and, with no
    top wall, by the free surface.

    Parameters
    ----------
    grains : Grains
    edge : float
        Cube edge (m).
    margin : float
        Least distance to the bounds of the sample (m).
    center : sequence of 3 float, optional
        Centre of the cube (m).

    Returns
    -------
    lo, hi : ndarray, shape (3,)
    clearance : dict
        As :func:`check_box`.

    Raises
    ------
    GrainsError
        For an edge that is not positive, or a cube that breaks the margin.
    """
    edge = float(edge)
    if not np.isfinite(edge) or edge <= 0:
        raise GrainsError(f"cube edge must be positive metres, got {edge}")
    slo, shi, _ = sample_box(grains)
    c = 0.5 * (slo + shi) if center is None else np.asarray(center, float)
    lo, hi = c - 0.5 * edge, c + 0.5 * edge
    return lo, hi, check_box(grains, lo, hi, margin)


def choose_voxel_size(grains: Grains, voxel_size=None, voxels_per_diameter=None,
                      percentile: float = 0.0, min_voxels: float = 3.0) -> float:
    """Voxel size in metres, given or from the grain diameters.

    Parameters
    ----------
    grains : Grains
    voxel_size : float, optional
        Used as given.
    voxels_per_diameter : float, optional
        Otherwise the ``percentile``-th percentile (0 = smallest) of the grains'
        volume-equivalent diameters divided by this.
    percentile : float
        0..100.
    min_voxels : float
        Warn (:class:`ResolutionWarning`) when the thinnest grain feature (2c of
        a plate, the smallest pebble or sphere) spans fewer voxels.

    Returns
    -------
    float

    Raises
    ------
    GrainsError
        Unless exactly one of ``voxel_size`` and ``voxels_per_diameter`` is
        given and positive, for a percentile outside 0..100, or with no grains.
    """
    if (voxel_size is None) == (voxels_per_diameter is None):
        raise GrainsError("give exactly one of `voxel_size` (metres) or `voxels_per_diameter`")
    if voxel_size is not None:
        h = float(voxel_size)
        if not np.isfinite(h) or h <= 0:
            raise GrainsError(f"`voxel_size` must be positive metres, got {voxel_size}")
    else:
        n = float(voxels_per_diameter)
        if not np.isfinite(n) or n <= 0:
            raise GrainsError(f"`voxels_per_diameter` must be positive, got {voxels_per_diameter}")
        if not 0 <= percentile <= 100:
            raise GrainsError(f"`percentile` must be within 0..100, got {percentile}")
        if grains.n_bodies == 0:
            raise GrainsError("no grains: cannot choose a voxel size from grain diameters")
        h = float(np.percentile(grains.equivalent_diameter, percentile)) / n
    t = grains.thinnest()
    if np.isfinite(t) and t / h < min_voxels:
        warnings.warn(f"the thinnest grain feature ({t * 1e6:.3g} um) spans {t / h:.2f} voxels "
                      f"(< {min_voxels:g}); use a voxel size below {t / min_voxels:.3g} m to "
                      "resolve it", ResolutionWarning, stacklevel=2)
    return h

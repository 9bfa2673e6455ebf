"""Stress and fabric of a granular assembly.

* :func:`love_weber_stress` -- average stress tensor ``sigma_ij = -(1/V) sum_c f_i l_j``
  over all contacts of all bodies (``f`` the contact force on the body, ``l`` from
  the body's centre to the contact point; compression positive).
* :func:`inclinations` -- for every non-spherical grain the inclination of its long
  axis *a* to the horizontal plane, and of its plate (the a-b plane) to the
  horizontal, i.e. of its short axis *c* to the vertical (degrees, 0..90).
  For isotropic orientations the mean long-axis inclination is pi/2 - 1 rad =
  32.7 deg and the mean plate inclination 1 rad = 57.3 deg.
* :func:`orientation_fabric` -- ``<u u^T>`` of long or short axes (trace 1; 1/3 I
  when isotropic); :func:`contact_fabric` the same for contact normals.
* :func:`fabric_summary` -- all of these per grain class, as plain numbers.
"""
from __future__ import annotations

import numpy as np

from ..geometry import quat_to_matrix

__all__ = ["love_weber_stress", "inclinations", "orientation_fabric", "contact_fabric",
           "fabric_summary", "ISOTROPIC_MEAN_INCLINATION_DEG",
           "ISOTROPIC_MEAN_PLATE_INCLINATION_DEG", "box_volume"]

ISOTROPIC_MEAN_INCLINATION_DEG = float(np.degrees(np.pi / 2 - 1))       # long axis to horizontal
ISOTROPIC_MEAN_PLATE_INCLINATION_DEG = float(np.degrees(1.0))            # plate to horizontal
ELONGATED = 2.0 / 3.0     # Zingg limits: b/a < 2/3 elongated, c/b < 2/3 flat


def _wrap(d, box, periodic):
    for a in range(3):
        if periodic[a]:
            d[:, a] -= box[a] * np.rint(d[:, a] / box[a])
    return d


def box_volume(sim) -> float:
    """Volume enclosed by the box walls (periodic axes: the period).

    Parameters
    ----------
    sim : Simulation

    Returns
    -------
    float
        m³.
    """
    lo, hi = sim.wall_box()
    return float(np.prod(hi - lo))


def love_weber_stress(sim, volume=None) -> np.ndarray:
    """Average stress tensor (Pa, compression positive) of a :class:`Simulation`.

    Sums over pebble-pebble and pebble-wall contacts, each force with its lever
    from the centre of the body it acts on.  ``volume`` defaults to the volume
    enclosed by the walls (:func:`box_volume`).

    Parameters
    ----------
    sim : Simulation
        The engine, after at least one force evaluation.
    volume : float, optional
        Averaging volume (m³).

    Returns
    -------
    ndarray, shape (3, 3)
        Symmetric stress tensor (Pa).
    """
    V = box_volume(sim) if volume is None else float(volume)
    box = sim.hi - sim.lo
    pc = sim.pair_contacts()
    s = np.zeros((3, 3))
    if len(pc["i"]):
        f = pc["force"]
        li = _wrap(pc["point"] - sim.pos[pc["bi"]], box, sim.periodic)
        lj = _wrap(pc["point"] - sim.pos[pc["bj"]], box, sim.periodic)
        s += f.T @ li - f.T @ lj
    wc = sim.wall_contacts()
    if len(wc["pebble"]):
        n = sim.walls.normal[wc["wall"]]
        p = sim.ppos[wc["pebble"]]
        r = sim.prad[wc["pebble"]]
        point = p - (r - 0.5 * wc["overlap"])[:, None] * n
        l = _wrap(point - sim.pos[wc["body"]], box, sim.periodic)
        s += wc["force"].T @ l
    s = -s / V
    return 0.5 * (s + s.T)


def _axes(quaternion):
    R = quat_to_matrix(quaternion)
    return R[:, :, 0], R[:, :, 2]          # long axis a, short axis c (space frame)


def inclinations(assembly, vertical=2):
    """Inclinations of every body's axes to the horizontal.

    Parameters
    ----------
    assembly : Assembly
        Bodies with their orientations.
    vertical : int
        The vertical axis (2 = z).

    Returns
    -------
    long_axis : ndarray, shape (N,)
        Inclination of the long axis *a* to the horizontal plane (degrees).
    plate : ndarray, shape (N,)
        Inclination of the plate plane (*a*-*b*) to the horizontal (degrees);
        both NaN for spheres.

    Examples
    --------
    >>> import numpy as np
    >>> from voxperm.dem import Assembly, Material
    >>> asm = Assembly.spheres([[0, 0, 0]], [1.0], Material(kn=1.0))
    >>> [bool(np.isnan(v[0])) for v in inclinations(asm)]
    [True, True]
    """
    a, c = _axes(assembly.quaternion)
    long_inc = np.degrees(np.arcsin(np.clip(np.abs(a[:, vertical]), 0.0, 1.0)))
    plate_inc = np.degrees(np.arccos(np.clip(np.abs(c[:, vertical]), 0.0, 1.0)))
    sph = np.asarray(assembly.is_sphere, bool)
    long_inc[sph] = np.nan
    plate_inc[sph] = np.nan
    return long_inc, plate_inc


def orientation_fabric(vectors) -> np.ndarray:
    """Orientation fabric ``<u u^T>`` of unit vectors.

    Parameters
    ----------
    vectors : array_like, shape (n, 3)
        Unit vectors (e.g. long axes).

    Returns
    -------
    ndarray, shape (3, 3)
        Trace 1; ``I/3`` for isotropic directions, zeros for no vectors.
    """
    u = np.asarray(vectors, float)
    if len(u) == 0:
        return np.full((3, 3), np.nan)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    return u.T @ u / len(u)


def contact_fabric(sim) -> np.ndarray:
    """Fabric tensor of the normals of the body-body contacts.

    Parameters
    ----------
    sim : Simulation

    Returns
    -------
    ndarray, shape (3, 3)
        :func:`orientation_fabric` of the contact normals.
    """
    return orientation_fabric(sim.pair_contacts()["normal"])


def fabric_summary(sim, bins=np.arange(0.0, 91.0, 5.0)) -> dict:
    """Per class: counts, mean inclinations and histograms, orientation fabric
    of long and short axes; overall: contact fabric, coordination number.

    ``mean_inclination_deg`` of a class is the one the paper plots: the plate
    inclination for flat classes (most grains c/b < 2/3), the long-axis
    inclination for the others; absent for spheres.
    ``mean_inclination_non_spherical_deg`` is the mean of the same measure over
    every non-spherical grain of every class (each grain counts once, so it is
    the class means weighted by their grain counts); None without such grains.

    Parameters
    ----------
    sim : Simulation
        The engine (its current state).
    bins : array_like
        Edges of the inclination histograms (degrees).

    Returns
    -------
    dict
        ``classes`` (per class name), ``mean_inclination_deg``,
        ``mean_inclination_non_spherical_deg``, ``contact_fabric``,
        ``coordination_number``.
    """
    asm = sim.assembly
    li, pi_ = inclinations(asm)
    sa = asm.semi_axes
    flat = sa[:, 2] / sa[:, 1] < ELONGATED
    out = {"classes": {}, "mean_inclination_deg": {}}
    measure = np.full(li.shape[0], np.nan)   # per grain: its class's inclination measure
    a_axes, c_axes = _axes(asm.quaternion)
    for k, name in enumerate(asm.class_names):
        sel = (asm.shape_class == k)
        if not sel.any():
            continue
        rec = {"count": int(sel.sum())}
        ns = sel & ~asm.is_sphere
        if ns.any():
            rec["mean_long_axis_inclination_deg"] = float(np.nanmean(li[ns]))
            rec["mean_plate_inclination_deg"] = float(np.nanmean(pi_[ns]))
            rec["long_axis_histogram"] = np.histogram(li[ns], bins)[0].tolist()
            rec["plate_histogram"] = np.histogram(pi_[ns], bins)[0].tolist()
            rec["long_axis_fabric"] = orientation_fabric(a_axes[ns]).tolist()
            rec["short_axis_fabric"] = orientation_fabric(c_axes[ns]).tolist()
            is_flat = flat[ns].mean() > 0.5
            rec["measure"] = "plate" if is_flat else "long_axis"
            out["mean_inclination_deg"][name] = rec["mean_plate_inclination_deg"] if is_flat \
                else rec["mean_long_axis_inclination_deg"]
            measure[ns] = pi_[ns] if is_flat else li[ns]
        out["classes"][name] = rec
    known = np.isfinite(measure)
    out["mean_inclination_non_spherical_deg"] = float(measure[known].mean()) if known.any() else None
    out["histogram_bins_deg"] = list(map(float, bins))
    out["contact_fabric"] = contact_fabric(sim).tolist()
    out["coordination_number"] = float(sim.coordination_number())
    return out

"""Grain shapes: spheres, ellipsoid-like clumps, user pebble templates.

A :class:`Shape` is a rigid body made of one or more spheres ("pebbles") given
in its *principal frame*: origin at the centre of mass, body axis 0 along the
longest dimension (smallest principal moment), axis 2 along the shortest.
Mass properties are those of the **union** of the pebbles (overlaps counted
once), computed by voxel integration, except for single spheres (exact).

Ellipsoid clumps (:func:`ellipsoid_clump`) use the medial surface of the
ellipsoid with semi-axes a >= b >= c: the maximal inscribed balls centred on
the ellipse x^2/A^2 + y^2/B^2 <= 1, A = (a^2 - c^2)/a, B = (b^2 - c^2)/b, have
radius ``c sqrt(1 - x^2/(a^2 - c^2) - y^2/(b^2 - c^2))`` and their union *is*
the ellipsoid.  Sampling that surface with more pebbles converges to the true
ellipsoid from inside; the outermost pebbles touch the tips exactly.  By
default the pebbles are then grown uniformly until the union has the
ellipsoid's volume (``fit="volume"``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from ..errors import InputError
from ._mass import union_moments

__all__ = ["Shape", "sphere", "ellipsoid_clump", "clump_from_pebbles", "read_pebble_file",
           "mass_properties", "principal_frame", "zingg_class", "ellipsoid_inertia"]


@dataclass(frozen=True)
class Shape:
    """A rigid grain shape in its principal frame (SI units, per unit density).

    Attributes
    ----------
    offsets : (P, 3) pebble centres in the body frame (m).
    radii : (P,) pebble radii (m).
    volume : volume of the pebble union (m^3).
    inertia : (3,) principal moments per unit density (m^5), ascending.
    semi_axes : (3,) a >= b >= c, the nominal ellipsoid (m); for user templates
        the half extents of the union along the principal axes.
    kind : ``"sphere"``, ``"ellipsoid"`` or ``"template"``.
    """

    offsets: np.ndarray
    radii: np.ndarray
    volume: float
    inertia: np.ndarray
    semi_axes: np.ndarray
    kind: str = "template"
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def is_sphere(self) -> bool:
        return self.kind == "sphere"

    @property
    def n_pebbles(self) -> int:
        return len(self.radii)

    @property
    def bounding_radius(self) -> float:
        return float(np.max(np.linalg.norm(self.offsets, axis=1) + self.radii))

    @property
    def equivalent_diameter(self) -> float:
        return float((6.0 * self.volume / np.pi) ** (1.0 / 3.0))


def sphere(radius: float) -> Shape:
    """A single sphere (exact mass properties).

    Parameters
    ----------
    radius : float
        m.

    Returns
    -------
    Shape

    Raises
    ------
    InputError
        For a radius that is not positive.
    """
    r = float(radius)
    if not r > 0:
        raise InputError(f"sphere radius must be positive, got {radius}")
    v = 4.0 / 3.0 * np.pi * r ** 3
    i = 0.4 * v * r * r
    return Shape(np.zeros((1, 3)), np.array([r]), v, np.array([i, i, i]),
                 np.array([r, r, r]), "sphere")


def ellipsoid_inertia(a: float, b: float, c: float):
    """Volume and principal moments per unit density of a solid ellipsoid.

    Parameters
    ----------
    a, b, c : float
        Semi-axes (m).

    Returns
    -------
    volume : float
        ``4/3 pi a b c``.
    moments : ndarray, shape (3,)
        ``V (b² + c²) / 5`` and the two others, about the a, b and c axes.

    Examples
    --------
    >>> import numpy as np
    >>> v, m = ellipsoid_inertia(1.0, 1.0, 1.0)      # the unit sphere: 2/5 m r²
    >>> bool(np.isclose(v, 4 * np.pi / 3)), bool(np.allclose(m, 0.4 * v))
    (True, True)
    """
    v = 4.0 / 3.0 * np.pi * a * b * c
    return v, np.array([v * (b * b + c * c) / 5.0, v * (a * a + c * c) / 5.0,
                        v * (a * a + b * b) / 5.0])


def _medial_points(A, B, n):
    """``n`` points on the ellipse region x^2/A^2 + y^2/B^2 <= 1: the centre and
    rings at radii k/m (the rim included), points per ring ~ its perimeter."""
    if n == 1 or A <= 0:
        return np.zeros((1, 2))
    if B <= 0.08 * A or n < 5:
        # rod-like: a line of points along the long axis, tips included
        x = np.linspace(-A, A, n)
        return np.column_stack([x, np.zeros(n)])
    centre = n % 2 == 1                      # rings hold an even number of points
    nr = n - 1 if centre else n
    m = max(1, int(round(np.sqrt(nr / 3.0))))
    s = np.arange(1, m + 1) / m
    # perimeter of each scaled ellipse (Ramanujan)
    per = np.pi * s * (3 * (A + B) - np.sqrt((3 * A + B) * (A + 3 * B)))
    w = per / per.sum() * nr
    counts = np.maximum(4, 2 * np.floor(w / 2).astype(int))
    while counts.sum() > nr and counts.max() > 4:
        counts[np.argmax(counts)] -= 2
    k = len(counts) - 1
    while counts.sum() < nr:
        counts[k] += 2
        k = (k - 1) % len(counts)
    # points at t = 2 pi (i + 1/2) / count: symmetric under x -> -x and y -> -y,
    # so the centre of mass is the origin and the principal axes are x, y, z
    pts = [np.zeros((1, 2))] if centre else []
    for si, ci in zip(s, counts):
        t = 2 * np.pi * (np.arange(ci) + 0.5) / ci
        pts.append(np.column_stack([si * A * np.cos(t), si * B * np.sin(t)]))
    return np.vstack(pts)


def ellipsoid_clump(a: float, b: float, c: float, n_pebbles: int = 20,
                    resolution: int = 48, fit: str = "volume") -> Shape:
    """Clump of pebbles approximating the ellipsoid with semi-axes a >= b >= c.

    Parameters
    ----------
    a, b, c : float
        Semi-axes (m); sorted internally, so any order is accepted.
    n_pebbles : int
        Number of pebbles.  Plates need several across their width: about
        ``3 a / c`` or more keeps the surface within ~10 % of the ellipsoid's.
    resolution : int
        Voxels along the longest dimension for the mass integration.
    fit : {'volume', 'inscribed'}
        ``"volume"`` grows every inscribed pebble by the same amount so the union
        has the ellipsoid's volume (the bumps then straddle the true surface, and
        mass and moments match within a few per cent from ~20 pebbles on);
        ``"inscribed"`` keeps the maximal inscribed balls (the clump lies inside
        the ellipsoid and is lighter).

    Returns
    -------
    Shape

    Raises
    ------
    InputError
        For semi-axes that are not positive, ``n_pebbles < 1`` or an unknown ``fit``.

    Notes
    -----
    Templates are cached by their shape ratios (to 1e-6) and scaled, so a sample
    with repeated shapes computes each only once.
    """
    a, b, c = sorted((float(a), float(b), float(c)), reverse=True)
    if not c > 0:
        raise InputError(f"ellipsoid semi-axes must be positive, got {(a, b, c)}")
    if n_pebbles < 1:
        raise InputError("n_pebbles must be >= 1")
    if fit not in ("volume", "inscribed"):
        raise InputError(f"fit must be 'volume' or 'inscribed', got {fit!r}")
    if np.isclose(a, c, rtol=1e-9):
        return sphere(a)
    unit = _unit_clump(round(b / a, 6), round(c / a, 6), int(n_pebbles), int(resolution), fit)
    return Shape(unit.offsets * a, unit.radii * a, unit.volume * a ** 3, unit.inertia * a ** 5,
                 np.array([a, b, c]), "ellipsoid",
                 {"n_pebbles": int(n_pebbles), "fit": fit, "inflation": unit.meta["inflation"] * a})


@lru_cache(maxsize=4096)
def _unit_clump(b, c, n, resolution, fit):
    a = 1.0
    A = (a * a - c * c) / a
    B = (b * b - c * c) / b
    xy = _medial_points(A, B, n)
    q = 1.0 - xy[:, 0] ** 2 / (a * a - c * c)
    if b * b - c * c > 0:
        q -= xy[:, 1] ** 2 / (b * b - c * c)
    r = c * np.sqrt(np.clip(q, 0.0, None))
    r = np.maximum(r, c * c / a)     # the rim pebbles touch the tips
    offs = np.column_stack([xy, np.zeros(len(xy))])
    grow = 0.0
    if fit == "volume" and len(r) > 1:
        v_ell = 4.0 / 3.0 * np.pi * a * b * c
        f = lambda d: mass_properties(offs, r + d, resolution)[0] - v_ell   # noqa: E731
        if f(0.0) < 0.0:
            hi = 0.25 * c
            while f(hi) < 0.0 and hi < 4.0 * c:
                hi *= 2.0
            grow = brentq(f, 0.0, hi, xtol=1e-4 * c)
        r = r + grow
    shp = _from_pebbles(offs, r, resolution, kind="ellipsoid")
    return Shape(shp.offsets, shp.radii, shp.volume, shp.inertia, np.array([a, b, c]),
                 "ellipsoid", {"inflation": grow})


def mass_properties(offsets, radii, resolution: int = 48):
    """Volume, centre of mass and inertia tensor (per unit density) of a union of balls.

    By voxel integration with ``resolution`` voxels along the longest edge of
    the union's bounding box.

    Parameters
    ----------
    offsets : array_like, shape (m, 3)
        Ball centres.
    radii : array_like, shape (m,)
        Ball radii.
    resolution : int
        Voxels along the longest bounding-box edge.

    Returns
    -------
    volume : float
    com : ndarray, shape (3,)
    inertia : ndarray, shape (3, 3)
        About the centre of mass.

    Raises
    ------
    InputError
        When the union is empty at this resolution.
    """
    offsets = np.asarray(offsets, float).reshape(-1, 3)
    radii = np.asarray(radii, float).ravel()
    lo = (offsets - radii[:, None]).min(0)
    hi = (offsets + radii[:, None]).max(0)
    h = (hi - lo).max() / int(resolution)
    shape = np.maximum(1, np.ceil((hi - lo) / h).astype(np.int64))
    cnt, s1, s2 = union_moments(offsets, radii, lo, h, shape)
    if cnt == 0:
        raise InputError("pebble union is empty at this resolution; raise resolution")
    dv = h ** 3
    vol = cnt * dv
    com = s1 / cnt
    cov = s2 / cnt - np.outer(com, com)          # second central moments (per volume)
    cov += np.eye(3) * h * h / 12.0              # each voxel's own moment
    inertia = vol * (np.trace(cov) * np.eye(3) - cov)
    return vol, com, inertia


def principal_frame(positions, radii, resolution: int = 64):
    """Shape of a union of balls in its principal frame, plus the frame.

    Parameters
    ----------
    positions : array_like, shape (m, 3)
        Ball centres (world).
    radii : array_like, shape (m,)
        Ball radii.
    resolution : int
        Voxels along the longest edge for the mass integration.

    Returns
    -------
    shape : Shape
        Pebbles in the body frame with the union's mass properties.
    com : ndarray, shape (3,)
        Centre of mass (world).
    E : ndarray, shape (3, 3)
        Rotation whose columns are the principal axes, smallest moment (long
        axis) first: the ball centres are ``com + E @ offset``.
    """
    vol, com, J = mass_properties(positions, radii, resolution)
    w, E = np.linalg.eigh(J)                     # ascending moments: long axis first
    if np.linalg.det(E) < 0:
        E[:, 2] *= -1
    body = (np.asarray(positions, float) - com) @ E
    ext = (np.abs(body) + np.asarray(radii)[:, None]).max(0)
    return Shape(body, np.asarray(radii, float).copy(), float(vol), w, ext, "template"), com, E


def _from_pebbles(offsets, radii, resolution, kind="template"):
    if kind == "ellipsoid":
        # symmetric by construction: the frame is x, y, z and the centre 0;
        # only the round-off-free diagonal of the integrated tensor is kept
        vol, com, J = mass_properties(offsets, radii, resolution)
        body = np.asarray(offsets, float)
        ext = (np.abs(body) + np.asarray(radii)[:, None]).max(0)
        return Shape(body.copy(), np.asarray(radii, float).copy(), float(vol), np.diag(J).copy(),
                     ext, kind)
    return principal_frame(offsets, radii, resolution)[0]


def clump_from_pebbles(xyzr, resolution: int = 64) -> Shape:
    """Rigid clump from a user list of pebbles; they are moved to the principal frame of their union.

    Parameters
    ----------
    xyzr : array_like, shape (m, 4)
        Rows x, y, z, r (m).
    resolution : int
        Voxels along the longest edge for the mass integration.

    Returns
    -------
    Shape

    Raises
    ------
    InputError
        For another shape of the list, non-finite values or non-positive radii.
    """
    arr = np.asarray(xyzr, float)
    if arr.ndim != 2 or arr.shape[1] != 4 or len(arr) == 0:
        raise InputError(f"pebble list must have rows x, y, z, r; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr[:, 3] <= 0):
        raise InputError("pebble list has non-finite values or non-positive radii")
    if len(arr) == 1:
        return sphere(arr[0, 3])
    return _from_pebbles(arr[:, :3], arr[:, 3], resolution)


def read_pebble_file(path, scale: float = 1.0, resolution: int = 64) -> Shape:
    """Read a clump template.

    Parameters
    ----------
    path : str or Path
        Text/CSV with columns x, y, z, r (a header line and ``#`` comments allowed).
    scale : float
        Multiplies every value (e.g. 1e-6 for µm).
    resolution : int
        Voxels along the longest edge for the mass integration.

    Returns
    -------
    Shape

    Raises
    ------
    InputError
        On a line that is not four numbers, or no rows.
    """
    path = Path(path)
    rows = []
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            if rows:
                raise InputError(f"{path}: cannot parse line {line!r}; expected x, y, z, r")
            continue   # header
    if not rows or any(len(r) != 4 for r in rows):
        raise InputError(f"{path}: expected rows of four numbers x, y, z, r")
    return clump_from_pebbles(np.array(rows) * float(scale), resolution)


def zingg_class(elongation, flatness, limit: float = 2.0 / 3.0):
    """Zingg (1935) class from b/a (elongation) and c/b (flatness).

    Parameters
    ----------
    elongation : float or array_like
        b/a.
    flatness : float or array_like
        c/b.
    limit : float
        Zingg's boundary, 2/3.

    Returns
    -------
    str or ndarray of str
        ``"spheroid"`` (equant), ``"disc"`` (plate: flat, not elongated),
        ``"rod"`` (elongated, not flat) or ``"blade"`` (both).

    Examples
    --------
    >>> zingg_class(0.9, 0.3)
    'disc'
    """
    e = np.asarray(elongation)
    f = np.asarray(flatness)
    out = np.where(e >= limit, np.where(f >= limit, "spheroid", "disc"),
                   np.where(f >= limit, "rod", "blade"))
    return out.item() if out.ndim == 0 else out

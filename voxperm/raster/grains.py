"""Grains to rasterise: spheres, oriented ellipsoids and clumps of spheres.

:class:`Grains` is the plain-array description that every source (a voxperm
packing file, any stage of a compaction file, a CSV sphere or ellipsoid list)
is turned into.  SI units, axes 0, 1, 2 = x, y, z, z up.

Each body is one of

* a sphere (``kind`` 0): ``centre``, radius ``semi_axes[:, 0]``;
* an ellipsoid (``kind`` 1): ``centre``, ``semi_axes`` a >= b >= c along the
  columns of ``rotation`` (body -> world; column 0 is the long axis);
* a clump (``kind`` 2): the union of its pebbles, rows
  ``pebble_start[b]:pebble_start[b+1]`` of ``pebbles`` (x, y, z, r, world).

DEM clumps that approximate ellipsoids can be drawn either way: as their true
ellipsoid (``draw="ellipsoid"``, what the paper's interface program does) or
as their pebbles (``draw="pebbles"``, the shape the DEM computed with).

CSV grain lists (:func:`read_grain_csv`): a header naming the columns, one
grain per line, metres (or ``scale=``)::

    x,y,z,r                          spheres
    x,y,z,a,b,c,qw,qx,qy,qz          ellipsoids: semi-axes and the unit
                                     quaternion (body -> world) whose body
                                     axis 0 carries a; qw.. optional (identity)
    x,y,z,r,body                     pebbles; rows sharing ``body`` are a clump

Other columns are ignored.  ``#`` starts a comment line.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import bed_surface, quat_to_matrix
from ..io.packing import PackingError, open_packing_group, read_packing_group, read_table

__all__ = ["Grains", "GrainsError", "read_grains", "read_grain_csv",
           "grains_from_arrays", "sample_box", "periodic_copies", "SPHERE", "ELLIPSOID", "CLUMP"]

SPHERE, ELLIPSOID, CLUMP = 0, 1, 2
_KIND_NAMES = {SPHERE: "sphere", ELLIPSOID: "ellipsoid", CLUMP: "clump"}


class GrainsError(InputError):
    """A grain list or packing cannot be rasterised as given (message names the fix)."""



@dataclass
class Grains:
    """Bodies to rasterise, with the box they were packed in.

    Attributes
    ----------
    kind : (N,) int
        0 sphere, 1 ellipsoid, 2 clump.
    centre : (N, 3) float
        Centre (of mass) in metres.
    semi_axes : (N, 3) float
        a >= b >= c (a sphere: r, r, r; a clump: its nominal half extents).
    rotation : (N, 3, 3) float
        Body-to-world rotation; column k is body axis k.
    volume : (N,) float
        Body volume (m^3); for clumps the volume of the pebble union.
    pebble_start : (N + 1,) int, pebbles : (M, 4) float
        Pebbles of the clump bodies (x, y, z, r in the world frame).
    body_class : (N,) int and class_names : list of str
        Grain class of each body.
    lo, hi : (3,) float
        The packing box; ``periodic`` (3,) bool.
    walls : (W, 2, 3) float
        Planar walls, rows (point, inward normal).
    source : str
        File (and stage) the grains came from.
    """

    kind: np.ndarray
    centre: np.ndarray
    semi_axes: np.ndarray
    rotation: np.ndarray
    volume: np.ndarray
    pebble_start: np.ndarray
    pebbles: np.ndarray
    body_class: np.ndarray = None
    class_names: list = field(default_factory=lambda: ["grain"])
    lo: np.ndarray = None
    hi: np.ndarray = None
    periodic: np.ndarray = field(default_factory=lambda: np.zeros(3, bool))
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    source: str = ""

    def __post_init__(self):
        n = len(self.kind)
        if self.body_class is None:
            self.body_class = np.zeros(n, np.int64)
        xyzr = self.bounding_spheres()
        if self.lo is None:
            self.lo = (xyzr[:, :3] - xyzr[:, 3:]).min(0) if n else np.zeros(3)
        if self.hi is None:
            self.hi = (xyzr[:, :3] + xyzr[:, 3:]).max(0) if n else np.zeros(3)
        self.lo = np.asarray(self.lo, float)
        self.hi = np.asarray(self.hi, float)
        self.periodic = np.asarray(self.periodic, bool)

    @property
    def n_bodies(self) -> int:
        return len(self.kind)

    @property
    def equivalent_diameter(self) -> np.ndarray:
        """Diameter of the sphere of each body's volume."""
        return (6.0 * self.volume / np.pi) ** (1.0 / 3.0)

    def thinnest(self) -> float:
        """Thickness of the thinnest grain feature.

        Returns
        -------
        float
            The smallest of 2c of the ellipsoids, the pebble diameters of the
            clumps and the sphere diameters (m).
        """
        t = 2.0 * self.semi_axes[self.kind != CLUMP, 2]
        if len(self.pebbles):
            t = np.concatenate([t, 2.0 * self.pebbles[:, 3]])
        return float(t.min()) if len(t) else np.inf

    def bounding_spheres(self) -> np.ndarray:
        """A sphere enclosing each body.

        Returns
        -------
        ndarray, shape (N, 4)
            x, y, z, R (m).
        """
        out = np.column_stack([self.centre, self.semi_axes[:, 0]]) if len(self.kind) \
            else np.zeros((0, 4))
        for b in np.flatnonzero(self.kind == CLUMP):
            p = self.pebbles[self.pebble_start[b]:self.pebble_start[b + 1]]
            out[b, 3] = np.max(np.linalg.norm(p[:, :3] - self.centre[b], axis=1) + p[:, 3])
        return out

    def quadrics(self):
        """The drawable primitives: spheres and ellipsoids give one quadric each, clumps one per pebble.

        Returns
        -------
        centres : ndarray, shape (Q, 3)
            m.
        forms : ndarray, shape (Q, 6)
            ``M`` of ``d^T M d <= 1`` as (M00, M11, M22, M01, M02, M12).
        extents : ndarray, shape (Q, 3)
            Half extents of the bounding boxes (m).
        body : ndarray of int, shape (Q,)
            The body of each primitive.
        """
        quad = self.kind != CLUMP
        qb = np.flatnonzero(quad)
        R = self.rotation[qb]
        s = self.semi_axes[qb].copy()
        s[self.kind[qb] == SPHERE] = s[self.kind[qb] == SPHERE, :1]
        M = np.einsum("nik,nk,njk->nij", R, 1.0 / s ** 2, R)
        ext = np.sqrt(np.einsum("nik,nk->ni", R ** 2, s ** 2))
        cb = np.flatnonzero(self.kind == CLUMP)
        counts = np.diff(self.pebble_start)[cb]
        pb = np.repeat(cb, counts)
        prow = np.concatenate([np.arange(self.pebble_start[b], self.pebble_start[b + 1])
                               for b in cb]) if len(cb) else np.zeros(0, np.int64)
        peb = self.pebbles[prow]
        Mp = np.zeros((len(peb), 3, 3))
        for k in range(3):
            Mp[:, k, k] = 1.0 / peb[:, 3] ** 2
        centres = np.vstack([self.centre[qb], peb[:, :3]])
        Mall = np.concatenate([M, Mp])
        forms = np.column_stack([Mall[:, 0, 0], Mall[:, 1, 1], Mall[:, 2, 2], Mall[:, 0, 1],
                                 Mall[:, 0, 2], Mall[:, 1, 2]])
        extents = np.vstack([ext, np.repeat(peb[:, 3:4], 3, axis=1)])
        return centres, forms, extents, np.concatenate([qb, pb])

    def counts(self) -> dict:
        """Number of bodies of each kind.

        Returns
        -------
        dict
            ``{'sphere': n, 'ellipsoid': n, 'clump': n}``.
        """
        return {_KIND_NAMES[k]: int(np.sum(self.kind == k)) for k in (SPHERE, ELLIPSOID, CLUMP)}


# -- sources ---------------------------------------------------------------------------
def grains_from_arrays(a, draw: str = "ellipsoid") -> Grains:
    """Grains of a stored packing, without building a DEM assembly.

    Parameters
    ----------
    a : PackingArrays
        As read by :func:`voxperm.io.packing.read_packing_group`.
    draw : {'ellipsoid', 'pebbles'}
        Draw DEM ellipsoid clumps as their ellipsoid or as their pebbles
        (template clumps are always pebbles).

    Returns
    -------
    Grains

    Raises
    ------
    GrainsError
        For an unknown ``draw`` or arrays that do not fit together.
    """
    if draw not in ("ellipsoid", "pebbles"):
        raise GrainsError(f"unknown draw mode {draw!r}: use 'ellipsoid' or 'pebbles'")
    try:
        b = a.bodies
        pos = np.asarray(b["position"], float)
        q = np.asarray(b["quaternion"], float)
        semi = np.asarray(b["semi_axes"], float).copy()
        is_sphere = np.asarray(b["is_sphere"]).astype(bool)
        volume = np.asarray(b["volume"], float)
        cls = np.asarray(b["shape_class"]).astype(np.int64)
        start = np.asarray(b["pebble_start"]).astype(np.int64)
        names = list(a.class_names)
        off, rad = np.asarray(a.pebble_offset, float), np.asarray(a.pebble_radius, float)
        walls = np.zeros((0, 2, 3)) if a.walls is None else \
            np.stack([a.walls["point"], a.walls["normal"]], axis=1)
        R = quat_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))
        body = np.repeat(np.arange(len(pos)), np.diff(start))
        world = pos[body] + np.einsum("mij,mj->mi", R[body], off)
    except (KeyError, ValueError, TypeError, IndexError) as e:
        raise GrainsError(f"{a.source}: corrupt packing ({e}); rewrite it with 'voxperm pack'") from None
    pebbles = np.column_stack([world, rad])
    shape_of = {c.get("name"): c.get("shape", "sphere") for c in a.config.get("class", [])}
    ellipsoid_class = np.array([shape_of.get(n) == "ellipsoid" for n in names] + [False])
    kind = np.full(len(pos), CLUMP, np.int64)
    kind[is_sphere] = SPHERE
    if draw == "ellipsoid":
        kind[~is_sphere & ellipsoid_class[np.clip(cls, 0, len(names))]] = ELLIPSOID
    # spheres: centre and radius from their one pebble
    sph = np.flatnonzero(is_sphere)
    semi[sph] = rad[start[sph]][:, None]
    clump = kind == CLUMP
    keep_peb = clump[body]
    new_start = np.zeros(len(pos) + 1, np.int64)
    np.cumsum(np.where(clump, np.diff(start), 0), out=new_start[1:])
    return Grains(kind, pos, semi, R, volume, new_start, pebbles[keep_peb], cls, names,
                  np.asarray(a.lo, float), np.asarray(a.hi, float), np.asarray(a.periodic, bool),
                  walls, a.source)


def read_grains(path, stage=None, draw: str = "ellipsoid", scale: float = 1.0) -> Grains:
    """Grains from a voxperm packing or stage file, or from a CSV grain list.

    Parameters
    ----------
    path : str or Path
        ``.h5`` packing or stage file, or ``.csv``/``.txt`` list.
    stage : int or str, optional
        Compaction stage (index or name) of a stage file; default the last.
    draw : {'ellipsoid', 'pebbles'}
        How DEM ellipsoid clumps are drawn.
    scale : float
        Multiplies the lengths of a CSV list (e.g. 1e-6 for micrometres).

    Returns
    -------
    Grains

    Raises
    ------
    GrainsError
        For a missing or corrupt file, a stage of a CSV list or of a file
        without stages, or a malformed CSV row (named by its line).

    Examples
    --------
    >>> g = read_grains("data/shenhu_quick_packing.h5")           # from the repository root
    >>> g.n_bodies, sorted(g.counts().items())
    (300, [('clump', 0), ('ellipsoid', 195), ('sphere', 105)])
    """
    path = Path(path)
    if path.suffix.lower() in (".csv", ".txt"):
        if stage is not None:
            raise GrainsError(f"{path}: a CSV list has no stages; leave `stage` out")
        return read_grain_csv(path, scale=scale)
    try:
        with open_packing_group(path, stage) as (g, label):
            arrays = read_packing_group(g, label)
    except PackingError as e:
        raise GrainsError(str(e)) from None
    return grains_from_arrays(arrays, draw)


def read_grain_csv(path, scale: float = 1.0, box=None, periodic=(False, False, False)) -> Grains:
    """Grains from a CSV list (format in the module docstring).

    Parameters
    ----------
    path : str or Path
        The list.
    scale : float
        Multiplies every length.
    box : tuple of two sequences, optional
        ``(lo, hi)`` of the sample; default the bounding box of the grains.
    periodic : sequence of 3 bool
        Periodic axes of the sample.

    Returns
    -------
    Grains

    Raises
    ------
    GrainsError
        For a header without r or a, b, c, a zero quaternion, non-positive
        semi-axes or radii; each names the line.
    """
    cols, data = read_table(path, need=("x", "y", "z"), error=GrainsError)
    data = data.copy()
    ell = all(c in cols for c in ("a", "b", "c"))
    if not ell and "r" not in cols:
        raise GrainsError(f"{path}: header needs r (spheres) or a,b,c (ellipsoids) besides x,y,z")
    length_cols = [c for c in ("x", "y", "z", "r", "a", "b", "c") if c in cols]
    for c in length_cols:
        data[:, cols.index(c)] *= scale
    xyz = data[:, [cols.index(c) for c in ("x", "y", "z")]]
    n = len(data)
    line0 = 2  # first data line (header is line 1); read_table keeps comment lines out
    if ell:
        semi = data[:, [cols.index(c) for c in ("a", "b", "c")]]
        if all(c in cols for c in ("qw", "qx", "qy", "qz")):
            q = data[:, [cols.index(c) for c in ("qw", "qx", "qy", "qz")]]
            norm = np.linalg.norm(q, axis=1)
            bad = np.flatnonzero(norm < 1e-12)
            if len(bad):
                raise GrainsError(f"{path}: grain {bad[0] + 1} has a zero quaternion")
            q = q / norm[:, None]
        else:
            q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        bad = np.flatnonzero(np.any(semi <= 0, axis=1))
        if len(bad):
            raise GrainsError(f"{path}: grain {bad[0] + 1}: semi-axes must be positive")
        R = quat_to_matrix(q)
        # sort each grain's axes so that a >= b >= c, permuting the frame alike
        order = np.argsort(-semi, axis=1, kind="stable")
        semi = np.take_along_axis(semi, order, axis=1)
        R = np.take_along_axis(R, order[:, None, :].repeat(3, axis=1), axis=2)
        kind = np.where(np.ptp(semi, axis=1) <= 1e-12 * semi[:, 0], SPHERE, ELLIPSOID)
        vol = 4.0 / 3.0 * np.pi * np.prod(semi, axis=1)
        return Grains(kind.astype(np.int64), xyz, semi, R, vol, np.zeros(n + 1, np.int64),
                      np.zeros((0, 4)), source=str(path), **_box_kw(box, periodic))
    r = data[:, cols.index("r")]
    bad = np.flatnonzero(~(r > 0))
    if len(bad):
        raise GrainsError(f"{path}: grain {bad[0] + 1} (data line {bad[0] + line0}): radius must "
                          "be positive")
    if "body" not in cols:
        return Grains(np.zeros(n, np.int64), xyz, np.repeat(r[:, None], 3, axis=1),
                      np.tile(np.eye(3), (n, 1, 1)), 4.0 / 3.0 * np.pi * r ** 3,
                      np.zeros(n + 1, np.int64), np.zeros((0, 4)), source=str(path),
                      **_box_kw(box, periodic))
    body = data[:, cols.index("body")].astype(np.int64)
    ids, inv = np.unique(body, return_inverse=True)
    order = np.argsort(inv, kind="stable")
    counts = np.bincount(inv)
    start = np.zeros(len(ids) + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    peb = np.column_stack([xyz, r])[order]
    single = counts == 1
    kind = np.where(single, SPHERE, CLUMP).astype(np.int64)
    centre = np.array([peb[start[b]:start[b + 1], :3].mean(0) for b in range(len(ids))])
    half = np.array([np.max(np.linalg.norm(peb[start[b]:start[b + 1], :3] - centre[b], axis=1)
                            + peb[start[b]:start[b + 1], 3]) for b in range(len(ids))])
    semi = np.repeat(half[:, None], 3, axis=1)
    vol = np.array([_union_volume(peb[start[b]:start[b + 1]]) for b in range(len(ids))])
    keep = np.repeat(~single, counts)
    new_start = np.zeros(len(ids) + 1, np.int64)
    np.cumsum(np.where(single, 0, counts), out=new_start[1:])
    return Grains(kind, centre, semi, np.tile(np.eye(3), (len(ids), 1, 1)), vol, new_start,
                  peb[keep], source=str(path), **_box_kw(box, periodic))


def _box_kw(box, periodic):
    if box is None:
        return dict(periodic=np.asarray(periodic, bool))
    return dict(lo=np.asarray(box[0], float), hi=np.asarray(box[1], float),
                periodic=np.asarray(periodic, bool))


def _union_volume(xyzr, samples: int = 200_000, seed: int = 0) -> float:
    """Volume of a union of spheres (Monte Carlo in the bounding box; one
    sphere exactly)."""
    if len(xyzr) == 1:
        return float(4.0 / 3.0 * np.pi * xyzr[0, 3] ** 3)
    lo = (xyzr[:, :3] - xyzr[:, 3:]).min(0)
    hi = (xyzr[:, :3] + xyzr[:, 3:]).max(0)
    rng = np.random.default_rng(seed)
    p = lo + (hi - lo) * rng.random((samples, 3))
    inside = np.zeros(samples, bool)
    for x, y, z, r in xyzr:
        inside |= (p[:, 0] - x) ** 2 + (p[:, 1] - y) ** 2 + (p[:, 2] - z) ** 2 <= r * r
    return float(np.prod(hi - lo) * inside.mean())


def periodic_copies(centres, extents, lo, hi, grains: Grains):
    """Every periodic image of each object that reaches the box ``[lo, hi]``.

    Positions are first wrapped into the periodic cell of ``grains``; the
    object itself is included.

    Parameters
    ----------
    centres : array_like, shape (n, 3)
        Object centres (m).
    extents : array_like, shape (n, 3)
        Half extents along each axis (m).
    lo, hi : array_like, shape (3,)
        The box.
    grains : Grains
        Gives the periodic cell.

    Returns
    -------
    index : ndarray of int, shape (m,)
        The object of each copy.
    shift : ndarray, shape (m, 3)
        Its displacement (m).
    """
    centres = np.asarray(centres, float)
    extents = np.asarray(extents, float)
    idx = np.arange(len(centres))
    shift = np.zeros((len(centres), 3))
    for a in range(3):
        if not grains.periodic[a]:
            continue
        L = grains.hi[a] - grains.lo[a]
        base = centres[idx, a] + shift[:, a]
        wrapped = grains.lo[a] + np.mod(base - grains.lo[a], L)
        shift[:, a] += wrapped - base
        kmin = np.ceil((lo[a] - wrapped - extents[idx, a]) / L).astype(int)
        kmax = np.floor((hi[a] - wrapped + extents[idx, a]) / L).astype(int)
        reps = np.maximum(kmax - kmin + 1, 0)
        k = np.concatenate([np.arange(a0, a0 + r) for a0, r in zip(kmin, reps)]) if len(reps) \
            else np.zeros(0, int)
        idx, shift = np.repeat(idx, reps), np.repeat(shift, reps, axis=0)
        shift[:, a] += k * L
    return idx, shift


# -- the sample: box, walls, free surface ----------------------------------------------
def sample_box(grains: Grains):
    """Where the sample is bounded.

    Parameters
    ----------
    grains : Grains

    Returns
    -------
    lo, hi : ndarray, shape (3,)
        The sample box.
    faces : dict
        ``'x-', 'x+', ... 'z+'`` to ``'periodic'``, ``'wall'``, ``'surface'``
        (the free surface of a bed, :func:`voxperm.geometry.bed_surface`) or
        ``'box'`` (the extent of the grains or box when nothing else bounds it).
    """
    lo = grains.lo.copy()
    hi = grains.hi.copy()
    faces = {}
    for a, ax in enumerate("xyz"):
        kind = "periodic" if grains.periodic[a] else "box"
        faces[ax + "-"] = faces[ax + "+"] = kind
    for point, normal in grains.walls:
        a = int(np.argmax(np.abs(normal)))
        if abs(abs(normal[a]) - 1.0) > 1e-9:
            continue
        if normal[a] > 0:
            lo[a] = point[a]
            faces["xyz"[a] + "-"] = "wall"
        else:
            hi[a] = point[a]
            faces["xyz"[a] + "+"] = "wall"
    if faces["z+"] != "wall" and grains.n_bodies:
        hi[2] = min(hi[2], bed_surface(grains.bounding_spheres(), lo, hi))
        faces["z+"] = "surface"
    return lo, hi, faces

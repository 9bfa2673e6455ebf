"""Rasterisation of grains into binary pore images (True = pore).

:func:`rasterize` draws :class:`~voxperm.raster.grains.Grains` into the box
``[lo, lo + shape * voxel_size]``:

``mode="centre"`` (default)
    A voxel is solid when its centre lies inside (or on) a grain.  Exact for
    that rule; no solid-fraction field, one byte per voxel (the output).
``mode="partial"``
    Each voxel is split into ``samples**3`` sub-voxels and the fraction of
    sub-voxel centres inside the union of grains is returned as
    ``solid_fraction``; the binary image is ``solid_fraction < threshold``
    (default 0.5) = pore.  Overlapping grains are counted once.

Grains cut by the box faces are included (their inside part only); on periodic
axes of the packing the grains' periodic images are drawn too.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..geometry._quadrics import carve, count_solid
from .grains import Grains, periodic_copies

__all__ = ["Raster", "rasterize", "grid_for_box"]


@dataclass
class Raster:
    """A rasterised box of a packing.

    Attributes
    ----------
    pore : (nx, ny, nz) bool
        True = pore.
    voxel_size : tuple of 3 float
        Metres.
    origin : tuple of 3 float
        Corner of voxel (0, 0, 0), metres.
    solid_fraction : (nx, ny, nz) float32 or None
        Partial-volume mode only.
    n_quadrics : int
        Spheres, ellipsoids and pebbles drawn (periodic images included).
    seconds : float
        Drawing time.
    attrs : dict
        Provenance (source, stage, parameters), written to the image file.
    """

    pore: np.ndarray
    voxel_size: tuple
    origin: tuple
    solid_fraction: np.ndarray | None = None
    n_quadrics: int = 0
    seconds: float = 0.0
    attrs: dict = field(default_factory=dict)

    @property
    def porosity(self) -> float:
        return float(self.pore.mean())

    @property
    def box(self):
        lo = np.asarray(self.origin, float)
        return lo, lo + np.asarray(self.pore.shape) * np.asarray(self.voxel_size)


def grid_for_box(lo, hi, voxel_size):
    """Shape and origin of a grid of ``voxel_size`` centred on the box ``[lo, hi]``.

    ``n = round(size / h)`` voxels per axis (at least 1), so the grid's centre is
    the box centre and its faces are within h/2 of the box's.

    Parameters
    ----------
    lo, hi : array_like, shape (3,)
        Box corners (m).
    voxel_size : float or sequence of 3 float
        Voxel edge (m).

    Returns
    -------
    shape : tuple of 3 int
    origin : ndarray, shape (3,)
        Corner of the grid (m).

    Examples
    --------
    >>> shape, origin = grid_for_box([0, 0, 0], [10e-6, 10e-6, 10.4e-6], 1e-6)
    >>> shape
    (10, 10, 10)
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    h = np.broadcast_to(np.asarray(voxel_size, float), (3,))
    n = np.maximum(1, np.round((hi - lo) / h).astype(np.int64))
    origin = 0.5 * (lo + hi) - 0.5 * n * h
    return tuple(int(v) for v in n), tuple(float(v) for v in origin)


def rasterize(grains: Grains, voxel_size, lo=None, hi=None, *, shape=None, origin=None,
              mode: str = "centre", samples: int = 4, threshold: float = 0.5) -> Raster:
    """Draw grains into a voxel image of the box ``[lo, hi]`` (metres).

    Parameters
    ----------
    grains : Grains
        From :func:`~voxperm.raster.grains.read_grains` or built directly.
    voxel_size : float or 3 floats
        Voxel edge (metres).
    lo, hi : 3 floats, optional
        Box to draw; the grid is centred on it (:func:`grid_for_box`).
        Default: the grains' box.  Alternatively give ``shape`` and ``origin``.
    mode : {'centre', 'partial'}
        Voxel-centre test, or partial volumes from ``samples**3`` sub-voxels.
    samples : int
        Sub-voxels per axis in partial mode (2 to 6).
    threshold : float
        Partial mode: voxels with solid fraction >= threshold are solid.

    Returns
    -------
    Raster

    Raises
    ------
    InputError
        For a voxel size that is not positive, an unknown mode, or ``samples``
        outside 2 to 6.

    Examples
    --------
    >>> import numpy as np
    >>> from voxperm.raster.grains import Grains
    >>> g = Grains(np.array([0]), np.array([[5e-6, 5e-6, 5e-6]]), np.full((1, 3), 3e-6),
    ...            np.eye(3)[None], np.array([4 / 3 * np.pi * 27e-18]), np.zeros(2, np.int64),
    ...            np.zeros((0, 4)), lo=np.zeros(3), hi=np.full(3, 10e-6))
    >>> r = rasterize(g, 0.25e-6)
    >>> bool(abs((1 - r.porosity) / (4 / 3 * np.pi * 27 / 1000) - 1) < 0.01)   # the sphere's volume
    True
    """
    h = np.broadcast_to(np.asarray(voxel_size, float), (3,)).copy()
    if not np.all(np.isfinite(h) & (h > 0)):
        raise InputError(f"voxel size must be positive metres, got {voxel_size}")
    if mode not in ("centre", "partial"):
        raise InputError(f"unknown mode {mode!r}: use 'centre' or 'partial'")
    if shape is None:
        lo = grains.lo if lo is None else lo
        hi = grains.hi if hi is None else hi
        shape, origin = grid_for_box(lo, hi, h)
    origin = np.asarray(origin if origin is not None else (0.0, 0.0, 0.0), float)
    shape = tuple(int(s) for s in shape)
    blo = origin
    bhi = origin + np.asarray(shape) * h
    t0 = time.perf_counter()
    centres, forms, extents, _ = grains.quadrics()
    idx, shift = periodic_copies(centres, extents, blo, bhi, grains)
    c = centres[idx] + shift
    e = extents[idx]
    hit = np.all((c + e >= blo) & (c - e <= bhi), axis=1)
    idx, c, e = idx[hit], c[hit], e[hit]
    # to voxel units: d_vox = d / h, so M_vox = H M H with H = diag(h)
    cv = np.ascontiguousarray((c - blo) / h)
    ev = np.ascontiguousarray(e / h)
    f = forms[idx]
    fv = np.ascontiguousarray(np.column_stack([f[:, 0] * h[0] ** 2, f[:, 1] * h[1] ** 2,
                                               f[:, 2] * h[2] ** 2, f[:, 3] * h[0] * h[1],
                                               f[:, 4] * h[0] * h[2], f[:, 5] * h[1] * h[2]]))
    sf = None
    if mode == "centre":
        pore = np.ones(shape, dtype=np.bool_)
        carve(pore, cv, fv, ev)
    else:
        s = int(samples)
        if not 2 <= s <= 6:
            raise InputError(f"samples must be 2 to 6 sub-voxels per axis, got {samples}")
        i0 = np.clip(np.floor(cv[:, 0] - ev[:, 0]).astype(np.int64), 0, shape[0] - 1)
        i1 = np.clip(np.floor(cv[:, 0] + ev[:, 0]).astype(np.int64), 0, shape[0] - 1)
        span = i1 - i0 + 1
        grain = np.repeat(np.arange(len(cv)), span)
        plane = np.repeat(i0, span) + (np.arange(span.sum()) - np.repeat(np.cumsum(span) - span, span))
        order = np.argsort(plane, kind="stable")
        start = np.zeros(shape[0] + 1, np.int64)
        np.cumsum(np.bincount(plane, minlength=shape[0]), out=start[1:])
        counts = np.zeros(shape, dtype=np.uint8)
        count_solid(counts, cv, fv, ev, start, grain[order].astype(np.int64), s)
        sf = counts.astype(np.float32) / np.float32(s ** 3)
        pore = sf < threshold
    return Raster(pore, tuple(float(v) for v in h), tuple(float(v) for v in origin), sf,
                  int(len(cv)), time.perf_counter() - t0,
                  dict(source=grains.source, mode=mode,
                       samples=int(samples) if mode == "partial" else 1))

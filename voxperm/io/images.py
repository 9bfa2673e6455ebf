"""Reading and writing 3D voxel images.

Conventions (PoreSpy's): array axes 0, 1, 2 are x, y, z; ``True`` = pore; the
voxel size is in metres, one value (cubic voxels) or three (x, y, z).

Formats read by :func:`read_image`:

``.h5``/``.hdf5``
    Dataset ``image`` (or ``dataset=``), array axes x, y, z.  Attribute
    ``voxel_size`` (metres, one float or three) on the dataset or the file,
    optional ``origin`` (metres).  This is the layout :func:`write_image` writes.
``.npy``/``.npz``
    The array; for ``.npz`` the key ``im`` or the only array in the file.
``.tif``/``.tiff`` (one multi-page file) or a folder of single-page slices
    Page (or sorted file) index = z, row = y, column = x, i.e.
    ``im[x, y, z] = stack[z, y, x]``, the usual order of CT slice stacks.
``.raw``
    Needs ``shape=(nx, ny, nz)`` and ``dtype``; ``order='F'`` (default: x
    varies fastest, as most CT software writes) or ``'C'`` (z fastest).

Binary images (two values at most): the voxels equal to ``pore_value``
(default 1) are pore.  Grey images need ``threshold=T``: with ``pore='below'``
the voxels with value < T are pore, with ``pore='above'`` those with value >= T.
"""
from __future__ import annotations

import json
import os
import re
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["ImageError", "VoxelImage", "read_image", "write_image", "to_pore", "check_pore", "otsu_threshold",
           "grey_histogram", "threshold_range", "resolve_threshold", "parse_voxel_size", "read_array"]


class ImageError(InputError):
    """A problem with an input image, described in one line with its fix."""


@dataclass
class VoxelImage:
    """A binary voxel image with its geometry.

    Attributes
    ----------
    pore : (nx, ny, nz) bool ndarray
        True = pore.
    voxel_size : tuple of 3 float
        Voxel edge along x, y, z in metres.
    origin : tuple of 3 float
        Position of the corner of voxel (0, 0, 0) in metres.
    source : str
        Where the image came from.
    attrs : dict
        Other metadata (written back to HDF5 as attributes).
    """

    pore: np.ndarray
    voxel_size: tuple
    origin: tuple = (0.0, 0.0, 0.0)
    source: str = ""
    attrs: dict = field(default_factory=dict)

    @property
    def shape(self):
        return self.pore.shape

    @property
    def porosity(self) -> float:
        return float(self.pore.mean())

    def __repr__(self) -> str:
        """Shape, voxel size, porosity and source; not the voxels.

        Examples
        --------
        >>> VoxelImage(np.ones((4, 5, 6), bool), (1e-6, 1e-6, 1e-6), source="a.h5")
        VoxelImage(shape=(4, 5, 6), voxel_size=(1e-06, 1e-06, 1e-06), porosity=1.0000, source='a.h5')
        """
        vs = tuple(float(v) for v in self.voxel_size)
        return (f"VoxelImage(shape={tuple(self.shape)}, voxel_size={vs}, porosity={self.porosity:.4f}, "
                f"source={self.source!r})")


def parse_voxel_size(value, what="voxel size") -> tuple:
    """A voxel size as three positive finite floats (metres).

    Parameters
    ----------
    value : float, sequence of float or str
        One number, three numbers, or a string ``"5e-6"`` / ``"1e-6,1e-6,2e-6"``.
    what : str
        Named in error messages.

    Returns
    -------
    tuple of 3 float

    Raises
    ------
    ImageError
        When the value is missing, not numbers, not one or three values, or
        not positive and finite.

    Examples
    --------
    >>> parse_voxel_size("1e-6,1e-6,2e-6")
    (1e-06, 1e-06, 2e-06)
    """
    if value is None:
        raise ImageError(f"no {what}: pass `voxel_size` in metres (e.g. 5.345e-6)")
    if isinstance(value, str):
        try:
            vals = [float(v) for v in value.replace(" ", "").split(",") if v]
        except ValueError:
            raise ImageError(f"{what} {value!r} is not a number: pass `voxel_size` in metres, e.g. 5.345e-6 "
                             "or 1e-6,1e-6,2e-6") from None
    else:
        vals = np.atleast_1d(np.asarray(value, dtype=float)).tolist()
    if len(vals) == 1:
        vals = vals * 3
    if len(vals) != 3:
        raise ImageError(f"{what} needs one value or three (x, y, z), got {len(vals)}: check `voxel_size`")
    if not all(np.isfinite(v) and v > 0 for v in vals):
        raise ImageError(f"{what} must be positive and finite metres, got {vals}: check `voxel_size`")
    return tuple(float(v) for v in vals)


def _check_shape(arr):
    if arr.ndim != 3:
        raise ImageError(f"image must be 3D (nx, ny, nz), got {arr.ndim}D shape {arr.shape}; "
                         "for a 2D slice make it a 1 x ny x nz volume (im[None])")
    if arr.size == 0:
        raise ImageError(f"image is empty (shape {arr.shape})")
    return arr


def check_pore(pore) -> np.ndarray:
    """Validate a pore array given directly (API use) and return it as bool.

    Parameters
    ----------
    pore : array_like
        3D bool array, or integers/floats holding only 0 and 1.

    Returns
    -------
    ndarray of bool

    Raises
    ------
    ImageError
        When the array is not 3D, not numeric, holds NaN or other values.
    """
    arr = _check_shape(np.asarray(pore))
    if arr.dtype == bool:
        return arr
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ImageError(f"image dtype {arr.dtype} is not numeric: pass a bool array (True = pore)")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise ImageError("image contains NaN or infinite values: clean or threshold it first")
    vals = np.unique(arr)
    if not np.isin(vals, (0, 1)).all():
        raise ImageError(f"image is not binary (values {_fmt_values(vals)}): pass a bool array "
                         "or threshold it (`threshold` T with `pore` below|above)")
    return arr.astype(bool)


def _fmt_values(vals, n=6):
    vals = list(vals)
    s = ", ".join(f"{v:g}" for v in vals[:n])
    return s + (f", ... ({len(vals)} distinct)" if len(vals) > n else "")


def grey_histogram(arr, bins: int = 256, max_levels: int = 1024):
    """Counts of an image's grey values: one bin per level for an integer image of fewer
    than ``max_levels`` levels, else ``bins`` equal bins between its extremes.

    Parameters
    ----------
    arr : ndarray
        Grey values (not all equal).
    bins : int
    max_levels : int

    Returns
    -------
    counts : int ndarray
    edges : float ndarray
        The low edge of each bin (the level itself for one bin per level).
    centres : float ndarray
        Each bin's centre (the level itself for one bin per level).

    Examples
    --------
    >>> counts, edges, _ = grey_histogram(np.array([3, 3, 5], np.uint8))
    >>> counts.tolist(), edges.tolist()
    ([2, 0, 1], [3.0, 4.0, 5.0])
    """
    a = np.asarray(arr)
    lo, hi = a.min(), a.max()
    if a.dtype.kind in "biu" and int(hi) - int(lo) < max_levels:
        counts = np.bincount(a.ravel().astype(np.int64) - int(lo))
        levels = np.arange(int(lo), int(hi) + 1, dtype=float)
        return counts, levels, levels
    counts, e = np.histogram(a, bins=bins, range=(float(lo), float(hi)))
    return counts, e[:-1], 0.5 * (e[:-1] + e[1:])


def otsu_threshold(arr, bins: int = 256) -> float:
    """Otsu's grey threshold: the split of the histogram that maximises the variance between
    the two classes (Otsu 1979, IEEE Trans. Syst. Man Cybern. 9, 62-66).

    The classes are ``value < T`` and ``value >= T``, as :func:`to_pore` splits them.
    Integer images of at most ``bins`` distinct levels are split between levels
    (T is a grey level); others on a ``bins``-bin histogram between their extremes.

    Parameters
    ----------
    arr : ndarray
        Grey values.
    bins : int
        Histogram bins for float images or integer images of a wider range.

    Returns
    -------
    float

    Raises
    ------
    ImageError
        For an image of fewer than two grey values.

    Examples
    --------
    >>> grey = np.repeat(np.array([40, 50, 200, 210], np.uint8), [30, 30, 40, 10])
    >>> otsu_threshold(grey)                     # pore = grey < 51: the 40s and the 50s
    51.0
    """
    a = np.asarray(arr)
    lo, hi = (a.min(), a.max()) if a.size else (0, 0)
    if not hi > lo:
        raise ImageError("the image has a single grey value: there is nothing to threshold")
    counts, edges, centres = grey_histogram(a, bins=bins, max_levels=bins)   # T candidates: edges[1:]
    w = counts.astype(float)
    c0 = np.cumsum(w)[:-1]                      # weight below candidate T = edges[1:]
    m0 = np.cumsum(w * centres)[:-1]
    total, mtot = w.sum(), (w * centres).sum()
    c1 = total - c0
    ok = (c0 > 0) & (c1 > 0)
    between = np.where(ok, c0 * c1 * (m0 / np.where(ok, c0, 1) - (mtot - m0) / np.where(ok, c1, 1)) ** 2, -1.0)
    return float(edges[1:][int(np.argmax(between))])


def threshold_range(arr, factor: float = 2.0, smooth: int = 9) -> tuple:
    """The grey values a threshold can take in the valley of a two-phase histogram.

    The histogram (smoothed over ``smooth`` levels) has a mode on each side of
    :func:`otsu_threshold`; between them, the valley is where the count stays within
    ``factor`` of its minimum.  A threshold anywhere in it is as defensible as any
    other, so the spread of k over it is an error term of the segmentation.

    Parameters
    ----------
    arr : ndarray
        Grey values (integer images: one bin per level; others: 256 bins).
    factor : float
        How far above the valley's minimum count the range reaches.
    smooth : int
        Width of the moving average, in bins.

    Returns
    -------
    (float, float, float)
        Low end, the valley's minimum, high end (thresholds as :func:`to_pore` uses them).

    Raises
    ------
    ImageError
        For an image of fewer than two grey values.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> grey = np.clip(np.r_[rng.normal(50, 15, 60000), rng.normal(180, 30, 40000)], 0, 255).astype(np.uint8)
    >>> lo, mid, hi = threshold_range(grey)
    >>> lo, mid, hi                 # otsu_threshold(grey) gives 116 here, above the valley
    (93.0, 98.0, 110.0)
    """
    a = np.asarray(arr)
    t = otsu_threshold(a)
    counts, levels, _ = grey_histogram(a)
    counts = counts.astype(float)
    k = max(1, int(smooth))
    sm = np.convolve(counts, np.ones(k) / k, mode="same")
    j = int(np.searchsorted(levels, t))
    j = min(max(j, 1), levels.size - 1)
    m0 = int(np.argmax(sm[:j]))                   # the mode below and the mode above
    m1 = j + int(np.argmax(sm[j:]))
    seg = sm[m0:m1 + 1]
    v = m0 + int(np.argmin(seg))
    inside = np.nonzero(seg <= factor * sm[v])[0] + m0
    return float(levels[inside.min()]), float(levels[v]), float(levels[inside.max()])


def resolve_threshold(arr, threshold):
    """The grey threshold ``threshold`` names for ``arr``: a number, or ``"otsu"``
    (:func:`otsu_threshold`).

    Parameters
    ----------
    arr : ndarray
    threshold : float, str or None

    Returns
    -------
    (float or None, str)
        The value and how it was chosen (``""`` for a given number).

    Raises
    ------
    ImageError
        For a string other than ``otsu`` or a threshold that is not a finite number.
    """
    if threshold is None:
        return None, ""
    if isinstance(threshold, str):
        if threshold.strip().lower() == "otsu":
            return otsu_threshold(arr), "Otsu"
        try:
            threshold = float(threshold)
        except ValueError:
            raise ImageError(f"threshold {threshold!r} is neither a number nor 'otsu'") from None
    t = float(threshold)
    if not np.isfinite(t):
        raise ImageError(f"threshold {threshold!r} is not a finite number")
    return t, ""


def reading_rule(dtype, *, pore_value=None, threshold=None, pore="below") -> str:
    """How :func:`to_pore` reads an image of ``dtype`` with these options, in words.

    Parameters
    ----------
    dtype : numpy dtype
        Of the stored array.
    pore_value, threshold, pore
        As for :func:`to_pore`.

    Returns
    -------
    str

    Examples
    --------
    >>> reading_rule(np.uint8, threshold=90)
    'pore = grey < 90'
    >>> reading_rule(np.uint8, threshold=90, pore="above"), reading_rule(bool)
    ('pore = grey >= 90', 'pore = True')
    """
    if threshold is not None:
        return f"pore = grey {'<' if pore == 'below' else '>='} {float(threshold):g}"
    if np.dtype(dtype) == bool:
        return "pore = True" if pore_value in (None, 1, True) else "pore = False"
    return f"pore = label {1 if pore_value is None else pore_value:g}"


def to_pore(arr, *, pore_value=None, threshold=None, pore="below") -> np.ndarray:
    """Turn a raw array (binary labels or grey values) into a bool pore image.

    Parameters
    ----------
    arr : ndarray
        3D array as read from a file.
    pore_value : number, optional
        Label of the pore voxels in a binary image (default 1).
    threshold : float or "otsu", optional
        Grey threshold; required for images with more than two values.  ``"otsu"``
        chooses it by :func:`otsu_threshold`.
    pore : {'below', 'above'}
        Pore is ``value < threshold`` ('below') or ``value >= threshold`` ('above').

    Returns
    -------
    ndarray of bool

    Raises
    ------
    ImageError
        For a grey image without ``threshold``, a pore value not in the image,
        non-numeric or non-finite values, or an unknown ``pore``.
    """
    arr = _check_shape(np.asarray(arr))
    if arr.dtype.kind not in "biuf":
        raise ImageError(f"image dtype {arr.dtype} is not numeric: store 0/1 labels or grey values")
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise ImageError("image contains NaN or infinite values: fix the file or mask them first")
    if threshold is not None:
        if pore not in ("below", "above"):
            raise ImageError(f"unknown `pore` {pore!r}: use 'below' or 'above'")
        t, _ = resolve_threshold(arr, threshold)
        return arr < t if pore == "below" else arr >= t
    if arr.dtype == bool:
        return arr if pore_value in (None, 1, True) else ~arr
    vals = np.unique(arr)
    if vals.size > 2:
        raise ImageError(f"image is not binary (values {_fmt_values(vals)}): for a grey CT image "
                         "pass `threshold` T with `pore` below|above")
    pv = 1 if pore_value is None else pore_value
    if pv not in vals:
        if vals.size == 1 and pore_value is None and vals[0] == 0:
            return np.zeros(arr.shape, dtype=bool)  # all solid; the solver says so
        raise ImageError(f"pore value {pv:g} not in the image (values {_fmt_values(vals)}): "
                         "pass `pore_value` with the label of the pore voxels")
    return arr == pv


def _natural_key(s):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


def open_h5(path):
    """An HDF5 file (path or binary file object) opened for reading.

    Parameters
    ----------
    path : str, Path or binary file object

    Returns
    -------
    h5py.File

    Raises
    ------
    ImageError
        When the file is not HDF5 or is corrupt.
    """
    import h5py

    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise ImageError(f"cannot read {path} as HDF5 ({e.__class__.__name__}): the file is "
                         "corrupt or not HDF5") from None


def h5_dataset(f, path, dataset):
    """The dataset ``dataset`` (default ``image``) of an open file, or a clear error.

    Parameters
    ----------
    f : h5py.File
    path : str or Path
        The file's name, for messages.
    dataset : str or None

    Returns
    -------
    h5py.Dataset

    Raises
    ------
    ImageError
        When there is no such dataset (the message lists those there are), or it is a group.
    """
    import h5py

    name = dataset or "image"
    if name not in f:
        keys = []
        f.visit(lambda k: keys.append(k) if isinstance(f[k], h5py.Dataset) else None)
        raise ImageError(f"{path} has no dataset {name!r} (datasets: {', '.join(keys) or 'none'}): "
                         "pass `dataset` NAME")
    ds = f[name]
    if not isinstance(ds, h5py.Dataset):
        raise ImageError(f"{path}:{name} is a group, not a dataset: pass `dataset` GROUP/NAME")
    return ds


def _read_h5(path, dataset):
    with open_h5(path) as f:
        ds = h5_dataset(f, path, dataset)
        name = ds.name.lstrip("/")
        try:
            arr = ds[()]
        except OSError as e:
            raise ImageError(f"cannot read dataset {name!r} of {path} ({e}): the file is corrupt") from None
        attrs = {}
        for src in (f.attrs, ds.attrs):
            for k, v in src.items():
                attrs[k] = v.tolist() if isinstance(v, np.ndarray) else v
    vs = attrs.pop("voxel_size", None)
    origin = attrs.pop("origin", None)
    return arr, vs, origin, attrs


def _read_npz(path):
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = list(z.keys())
            if "im" in keys:
                key = "im"
            elif len(keys) == 1:
                key = keys[0]
            else:
                raise ImageError(f"{path} holds several arrays ({', '.join(keys)}) and no 'im': "
                                 "save the image under the key 'im'")
            arr = z[key]
            vs = z["voxel_size"] if "voxel_size" in keys and key != "voxel_size" else None
    except ImageError:
        raise
    except Exception as e:  # zipfile.BadZipFile, ValueError, OSError
        raise ImageError(f"cannot read {path} as .npz ({e.__class__.__name__}): the file is corrupt") from None
    return arr, vs


def _read_tiff(path):
    import tifffile

    try:
        if path.is_dir():
            files = sorted([p for p in path.iterdir() if p.suffix.lower() in (".tif", ".tiff")],
                           key=lambda p: _natural_key(p.name))
            if not files:
                raise ImageError(f"folder {path} holds no .tif/.tiff slices")
            stack = np.stack([tifffile.imread(p) for p in files])
        else:
            stack = tifffile.imread(path)
    except ImageError:
        raise
    except Exception as e:
        raise ImageError(f"cannot read {path} as TIFF ({e.__class__.__name__}: {e}): the file is "
                         "corrupt or not a TIFF stack") from None
    if stack.ndim == 2:
        stack = stack[None]
    if stack.ndim != 3:
        raise ImageError(f"TIFF {path} has shape {stack.shape}: expected a stack of 2D grey slices")
    return np.ascontiguousarray(stack.transpose(2, 1, 0))


def raw_layout(path, shape, dtype, order):
    """Shape and dtype of a ``.raw`` file, checked against its size.

    Parameters
    ----------
    path : Path
    shape : str or sequence of 3 int
        ``"NX,NY,NZ"`` or a tuple.
    dtype : str or numpy dtype
    order : {'C', 'F'}

    Returns
    -------
    shape : tuple of 3 int
    dtype : numpy.dtype

    Raises
    ------
    ImageError
        For a missing or malformed shape or dtype, a size that does not match, or an
        unknown order.
    """
    if shape is None or dtype is None:
        raise ImageError(f"{path}: a .raw file needs `shape` NX,NY,NZ and `dtype` (e.g. uint8)")
    if isinstance(shape, str):
        try:
            shape = tuple(int(s) for s in shape.split(","))
        except ValueError:
            raise ImageError(f"`shape` {shape!r} is not NX,NY,NZ integers") from None
    shape = tuple(int(s) for s in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ImageError(f"`shape` needs three positive integers NX,NY,NZ, got {shape}")
    try:
        dt = np.dtype(dtype)
    except TypeError:
        raise ImageError(f"unknown `dtype` {dtype!r}: use e.g. uint8, uint16, float32") from None
    need = int(np.prod(shape)) * dt.itemsize
    have = path.stat().st_size
    if have != need:
        raise ImageError(f"{path} has {have} bytes but shape {shape} of {dt} needs {need}: "
                         "check `shape` and `dtype`")
    if order not in ("C", "F"):
        raise ImageError(f"unknown raw order {order!r}: use 'F' (x fastest) or 'C' (z fastest)")
    return shape, dt


def _read_raw(path, shape, dtype, order):
    shape, dt = raw_layout(path, shape, dtype, order)
    return np.fromfile(path, dtype=dt).reshape(shape, order=order)


def read_image(path, *, dataset=None, voxel_size=None, pore_value=None, threshold=None,
               pore="below", shape=None, dtype=None, order="F") -> VoxelImage:
    """Read a 3D image file into a :class:`VoxelImage` (formats: see the module docstring).

    Parameters
    ----------
    path : str or Path
        File (or folder of TIFF slices).
    dataset : str, optional
        HDF5 dataset name (default ``image``).
    voxel_size : float, sequence or str, optional
        Overrides (or supplies) the voxel size in metres.  Required when the
        file carries none.
    pore_value, threshold, pore
        See :func:`to_pore` (``threshold="otsu"`` chooses it from the histogram; the value
        used is kept in ``attrs["threshold"]``).
    shape, dtype, order
        For ``.raw`` files: ``NX,NY,NZ``, the dtype, and ``"F"`` (x fastest) or
        ``"C"`` (z fastest).

    Returns
    -------
    VoxelImage

    Raises
    ------
    ImageError
        With a one-line message naming the problem and the fix.

    Examples
    --------
    >>> im = read_image("data/sample_spheres.h5")        # from the repository root
    >>> im.shape, round(im.porosity, 3)
    ((64, 64, 64), 0.399)
    """
    arr, file_vs, origin, attrs = _read_stored(path, dataset, shape, dtype, order)
    vs = parse_voxel_size(voxel_size if voxel_size is not None else file_vs,
                          what="voxel size" if voxel_size is not None else
                          f"voxel size in {Path(path).name}")
    t, how = resolve_threshold(arr, threshold) if threshold is not None else (None, "")
    im = to_pore(arr, pore_value=pore_value, threshold=t, pore=pore)
    org = (0.0, 0.0, 0.0) if origin is None else tuple(float(o) for o in np.broadcast_to(origin, 3))
    rule = reading_rule(arr.dtype, pore_value=pore_value, threshold=t, pore=pore)
    attrs = dict(attrs, reading_rule=rule + (f", {how}'s threshold" if how else ""))
    if t is not None:
        attrs["threshold"] = t
    return VoxelImage(pore=np.ascontiguousarray(im), voxel_size=vs, origin=org,
                      source=str(path), attrs=attrs)


def read_array(path, *, dataset=None, shape=None, dtype=None, order="F") -> np.ndarray:
    """The array an image file stores, as stored (grey values or labels; axes x, y, z).

    For a look at the grey values before choosing a threshold (:func:`otsu_threshold`,
    :func:`voxperm.plot.histogram_figure`).

    Parameters
    ----------
    path : str or Path
    dataset, shape, dtype, order
        As for :func:`read_image`.

    Returns
    -------
    ndarray

    Raises
    ------
    ImageError
        As :func:`read_image`.

    Examples
    --------
    >>> read_array("data/sample_spheres.h5").dtype        # from the repository root
    dtype('uint8')
    """
    return _read_stored(path, dataset, shape, dtype, order)[0]


def _read_stored(path, dataset, shape, dtype, order):
    path = Path(path)
    if not path.exists():
        raise ImageError(f"no such file: {path}")
    ext = path.suffix.lower()
    file_vs, origin, attrs = None, None, {}
    if path.is_dir() or ext in (".tif", ".tiff"):
        arr = _read_tiff(path)
    elif ext in (".h5", ".hdf5"):
        arr, file_vs, origin, attrs = _read_h5(path, dataset)
    elif ext == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as e:
            raise ImageError(f"cannot read {path} as .npy ({e.__class__.__name__}): the file is corrupt") from None
    elif ext == ".npz":
        arr, file_vs = _read_npz(path)
    elif ext == ".raw":
        arr = _read_raw(path, shape, dtype, order)
    else:
        raise ImageError(f"unknown image format {ext or '(no extension)'!r} for {path}: use "
                         ".h5/.hdf5, .npy/.npz, .tif/.tiff (or a folder of them) or .raw")
    return arr, file_vs, origin, attrs


def atomic_path(path):
    """A temporary path in the same folder as ``path``, for write-then-rename.

    Parameters
    ----------
    path : str or Path
        The final file; its folder is created when missing.

    Returns
    -------
    Path
        An empty file with ordinary permissions, to be renamed onto ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # the final file gets ordinary permissions
    return Path(tmp)


@contextmanager
def atomic_write(path):
    """Write a file under a temporary name and rename it onto ``path`` on success.

    An existing file is replaced only by a complete new one; on an exception the
    temporary file is removed and the old file is left as it was.

    Parameters
    ----------
    path : str or Path
        The final file; its folder is created when missing.

    Yields
    ------
    Path
        The temporary file to write (in the same folder, so the rename is atomic).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> with atomic_write(p) as tmp:
    ...     _ = tmp.write_text("done")
    >>> p.read_text()
    'done'
    """
    path = Path(path)
    tmp = atomic_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json(path, data) -> Path:
    """Write ``data`` as indented JSON, atomically (temporary file, then rename).

    Parameters
    ----------
    path : str or Path
        The file; its folder is created when missing.
    data : object
        JSON-serialisable; numpy scalars are written as floats.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=float) + "\n")
    return path


def write_image(path, pore, voxel_size, origin=(0.0, 0.0, 0.0), attrs=None, extra=None) -> Path:
    """Write a pore image to HDF5 in the voxperm layout.

    Dataset ``image`` (uint8, 1 = pore, gzip, one chunk per x-layer), attributes ``voxel_size``
    (metres, 3 floats), ``origin`` (metres) and any ``attrs``.  The file is
    written to a temporary name and renamed, so an existing file is never left
    half-written.

    Parameters
    ----------
    path : str or Path
        The file.
    pore : array_like of bool
        The image (True = pore).
    voxel_size : float or sequence of 3 float
        Metres.
    origin : sequence of 3 float
        Corner of the image (m).
    attrs : dict, optional
        More attributes of the dataset (anything h5py stores: numbers, strings, arrays).
    extra : dict of str to ndarray, optional
        Further same-shape datasets (e.g. ``solid_fraction``).

    Returns
    -------
    Path

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "cube.h5"
    >>> _ = write_image(p, np.ones((4, 4, 4), bool), 1e-6)
    >>> read_image(p).voxel_size
    (1e-06, 1e-06, 1e-06)
    """
    import h5py

    pore = check_pore(pore)
    vs = parse_voxel_size(voxel_size)
    path = Path(path)
    with atomic_write(path) as tmp:
        with h5py.File(tmp, "w") as f:
            # one x-layer per chunk: a slab of layers (one MPI rank's part) reads only its chunks
            ds = f.create_dataset("image", data=pore.astype(np.uint8), compression="gzip",
                                  compression_opts=4, chunks=(1,) + pore.shape[1:])
            ds.attrs["voxel_size"] = np.asarray(vs)
            ds.attrs["origin"] = np.asarray(origin, dtype=float)
            ds.attrs["axes"] = "xyz"
            ds.attrs["pore_value"] = 1
            for k, v in (attrs or {}).items():
                ds.attrs[k] = v
            for k, v in (extra or {}).items():
                f.create_dataset(k, data=np.asarray(v), compression="gzip", compression_opts=4,
                                 chunks=True)
    return path

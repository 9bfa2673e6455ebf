"""Pictures of an image, its connected pore space and a solved velocity: slices (matplotlib)
and a 3D render (pyvista, off-screen to PNG).

Plain functions over arrays, in PoreSpy's conventions (axes 0, 1, 2 = x, y, z; True =
pore).  Each returns a ``matplotlib.figure.Figure`` made without pyplot, so nothing
global changes and no display is needed; :func:`save_figure` writes one atomically.
matplotlib and pyvista load only when a function here is called.

Examples
--------
>>> from voxperm.generators import sc_sphere_array
>>> fig = slice_figure(sc_sphere_array(16, 0.2), axis="z", bc="periodic")
>>> [ax.get_title() for ax in fig.axes[:3]]
['x = 8 (y-z plane)', 'y = 8 (x-z plane)', 'z = 8 (x-y plane)']
"""
from __future__ import annotations

import numpy as np

from .errors import InputError, MissingDependencyError, VoxpermError
from .io.images import atomic_write, check_pore, grey_histogram
from .porespace import AXES, flowing_fluid, percolating_fluid_periodic

__all__ = ["slice_figure", "histogram_figure", "render_3d", "save_figure", "flow_classes", "speed_of",
           "offscreen_png", "voxel_grid", "surface"]

_SOLID, _ISOLATED, _FLOWING = 0, 1, 2


def _mpl():
    try:
        from matplotlib.colors import ListedColormap
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingDependencyError("pictures need matplotlib: pip install matplotlib "
                                     "(or pip install \"voxperm[viz]\")") from None
    return Figure, ListedColormap


def flow_classes(pore, axis="z", bc="walls") -> np.ndarray:
    """Each voxel as solid (0), pore not connected from inlet to outlet (1: isolated
    clusters and clusters that touch one face only; the solver gives them no unknowns),
    or pore connected from inlet to outlet (2; dead ends on it included).

    Parameters
    ----------
    pore : (nx, ny, nz) bool ndarray
        True = pore.
    axis : {'x', 'y', 'z'}
        Flow axis.
    bc : {'walls', 'periodic'}
        Walls: connected to the inlet and outlet faces; periodic: clusters that wrap around.

    Returns
    -------
    uint8 ndarray

    Raises
    ------
    InputError
        For an unknown ``bc`` or an image that is not a 3D array.

    Examples
    --------
    >>> pore = np.zeros((3, 3, 4), bool); pore[1, 1, :] = True; pore[0, 0, 1] = True
    >>> int((flow_classes(pore, "z") == 2).sum()), int((flow_classes(pore, "z") == 1).sum())
    (4, 1)
    """
    pore = check_pore(pore)
    if bc not in ("walls", "periodic"):
        raise InputError(f"unknown bc {bc!r}: use 'walls' or 'periodic'")
    flow = flowing_fluid(pore, axis) if bc == "walls" else percolating_fluid_periodic(pore, axis)
    out = np.zeros(pore.shape, np.uint8)
    out[pore] = _ISOLATED
    out[flow] = _FLOWING
    return out


def speed_of(velocity) -> np.ndarray:
    """Velocity magnitude from cell-centred velocity ``(nx, ny, nz, 3)`` (NaN read as 0).

    Parameters
    ----------
    velocity : (nx, ny, nz, 3) ndarray
        As :func:`voxperm.io.write_fields` writes it.

    Returns
    -------
    (nx, ny, nz) float ndarray

    Raises
    ------
    InputError
        When the array is not ``(nx, ny, nz, 3)``.
    """
    v = np.asarray(velocity, float)
    if v.ndim != 4 or v.shape[-1] != 3:
        raise InputError(f"velocity must be (nx, ny, nz, 3), not {v.shape}: read it from a --fields file")
    return np.sqrt(np.nansum(v * v, axis=-1))


def _index(shape, d, index):
    i = shape[d] // 2 if index is None else int(index)
    if not 0 <= i < shape[d]:
        raise InputError(f"slice {AXES[d]} = {i} is outside the image (0 to {shape[d] - 1})")
    return i


def _plane(a, d, i):
    """The plane normal to axis ``d`` at ``i``, oriented for imshow (rows = second axis)."""
    return np.take(a, i, axis=d).T


def slice_figure(pore, *, axis="z", bc="walls", speed=None, index=None, voxel_size=None, title=None):
    """Three orthogonal slices through the image, its connected pore space and, given, the
    velocity magnitude (PoreSpy's ``show_planes``, one row per quantity).

    Parameters
    ----------
    pore : (nx, ny, nz) bool ndarray
        True = pore.
    axis : {'x', 'y', 'z'}
        Flow axis for the connected pore space.
    bc : {'walls', 'periodic'}
    speed : (nx, ny, nz) ndarray, optional
        Velocity magnitude (:func:`speed_of`); adds a row, on a log scale.
    index : int or sequence of 3 int, optional
        Slice positions along x, y, z (default: the middle).
    voxel_size : float, optional
        Adds a scale to the titles.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InputError
        For a slice outside the image or a speed field of another shape.
    MissingDependencyError
        Without matplotlib.
    """
    Figure, ListedColormap = _mpl()
    pore = check_pore(pore)
    idx = [None] * 3 if index is None else (list(index) if np.ndim(index) else [index] * 3)
    idx = [_index(pore.shape, d, idx[d]) for d in range(3)]
    classes = flow_classes(pore, axis, bc)
    rows = [("image", pore.astype(np.uint8)), ("flow", classes)]
    if speed is not None:
        speed = np.asarray(speed, float)
        if speed.shape != pore.shape:
            raise InputError(f"speed field {speed.shape} does not match the image {pore.shape}: "
                             "use the fields of this image's solve")
        rows.append(("speed", speed))
    fig = Figure(figsize=(11, 3.4 * len(rows)), layout="constrained")
    axs = fig.subplots(len(rows), 3, squeeze=False)
    bw = ListedColormap(["#3b3b3b", "#f2f2f2"])
    fl = ListedColormap(["#3b3b3b", "#e0a040", "#3a7bd5"])
    for r, (kind, a) in enumerate(rows):
        for d in range(3):
            ax = axs[r, d]
            pl = _plane(a, d, idx[d])
            u, v = [AXES[e] for e in range(3) if e != d]
            if kind == "image":
                im = ax.imshow(pl, cmap=bw, vmin=0, vmax=1, origin="lower", interpolation="nearest")
            elif kind == "flow":
                im = ax.imshow(pl, cmap=fl, vmin=0, vmax=2, origin="lower", interpolation="nearest")
            else:
                pos = a[a > 0]
                lo = float(np.percentile(pos, 1)) if pos.size else 1e-30
                hi = float(pos.max()) if pos.size else 1.0
                from matplotlib.colors import LogNorm

                masked = np.ma.masked_where(pl <= 0, pl)
                im = ax.imshow(masked, cmap="viridis", norm=LogNorm(vmin=max(lo, hi * 1e-6), vmax=hi),
                               origin="lower", interpolation="nearest")
                ax.set_facecolor("#3b3b3b")
            ax.set_xlabel(u)
            ax.set_ylabel(v)
            if r == 0:
                ax.set_title(f"{AXES[d]} = {idx[d]} ({u}-{v} plane)")
        if kind == "image":
            cb = fig.colorbar(im, ax=axs[r, :].tolist(), ticks=[0.25, 0.75], shrink=0.8)
            cb.ax.set_yticklabels(["solid", "pore"])
        elif kind == "flow":
            cb = fig.colorbar(im, ax=axs[r, :].tolist(), ticks=[1 / 3, 1, 5 / 3], shrink=0.8)
            cb.ax.set_yticklabels(["solid", "not connected", f"connected ({axis})"])
        else:
            fig.colorbar(im, ax=axs[r, :].tolist(), shrink=0.8, label="|u| (m/s)")
    head = title or ""
    if voxel_size is not None:
        head += ("; " if head else "") + f"voxel {float(np.max(voxel_size)) * 1e6:.4g} µm"
    phi = float(pore.mean())
    flow_share = float((classes == _FLOWING).sum()) / max(int(pore.sum()), 1)
    head += ("; " if head else "") + f"porosity {phi:.3f}, {flow_share:.1%} of the pore connected along {axis} ({bc})"
    fig.suptitle(head)
    return fig


def histogram_figure(grey, threshold=None, *, pore="below", title=None):
    """The grey-value histogram (log counts) with the threshold and the porosity it gives.

    Parameters
    ----------
    grey : ndarray
        Grey values.
    threshold : float, optional
        Drawn as a line; the porosity on each side is in the legend.
    pore : {'below', 'above'}
        Which side is pore.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> fig = histogram_figure(rng.normal(100, 20, 1000), threshold=100)
    >>> fig.axes[0].get_xlabel()
    'grey value'
    """
    Figure, _ = _mpl()
    g = np.asarray(grey)
    fig = Figure(figsize=(6.5, 3.6), layout="constrained")
    ax = fig.subplots()
    counts, edges, centres = grey_histogram(g)
    width = float(edges[1] - edges[0]) if edges.size > 1 else 1.0
    ax.bar(centres, counts, width=width, color="#808080")
    ax.set_yscale("log")
    ax.set_xlabel("grey value")
    ax.set_ylabel("voxels")
    if threshold is not None:
        t = float(threshold)
        phi = float((g < t).mean() if pore == "below" else (g >= t).mean())
        ax.axvline(t, color="#c03030", label=f"T = {t:g}: porosity {phi:.3f} (pore = grey "
                   f"{'<' if pore == 'below' else '>='} T)")
        ax.legend(loc="upper right")
    if title:
        ax.set_title(title)
    return fig


def save_figure(fig, path, dpi=110):
    """Write ``fig`` to ``path`` (PNG, PDF or SVG by its suffix), through a temporary file.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
    dpi : int

    Returns
    -------
    Path
    """
    from pathlib import Path

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=fmt)
    return path


def render_3d(pore, path, *, axis="z", bc="walls", speed=None, voxel_size=1.0, window=(900, 800),
              fast_share=0.2):
    """A 3D picture off-screen to a PNG (pyvista): the solid's surface in grey, the pore
    not connected from inlet to outlet in orange and, given ``speed``, the fastest pore voxels coloured
    by their speed (the preferential flow paths).

    Parameters
    ----------
    pore : (nx, ny, nz) bool ndarray
    path : str or Path
        The PNG to write.
    axis, bc
        As for :func:`flow_classes`.
    speed : (nx, ny, nz) ndarray, optional
        Velocity magnitude (:func:`speed_of`); the solid is then drawn see-through.
    voxel_size : float or sequence of 3 float
    window : (int, int)
        Pixels.
    fast_share : float
        With ``speed``: the share of the flowing voxels drawn, the fastest first.

    Returns
    -------
    Path

    Raises
    ------
    MissingDependencyError
        Without pyvista, or where VTK cannot render off-screen (no OSMesa or EGL).
    """
    classes = flow_classes(pore, axis, bc)

    def draw(pl, pv):
        grid = voxel_grid(pv, classes.shape, voxel_size, cls=classes)
        solid = grid.threshold([_SOLID - 0.5, _SOLID + 0.5], scalars="cls")
        if solid.n_cells:
            pl.add_mesh(surface(solid), color="#9a9a9a", opacity=0.25 if speed is not None else 1.0)
        iso = grid.threshold([_ISOLATED - 0.5, _ISOLATED + 0.5], scalars="cls")
        if iso.n_cells:
            pl.add_mesh(surface(iso), color="#e0a040")
        if speed is not None:
            flowing = np.asarray(speed, float)[classes == _FLOWING]
            if flowing.size:
                cut = float(np.quantile(flowing, 1.0 - float(fast_share)))
                grid.cell_data["fast"] = np.where(classes == _FLOWING, np.asarray(speed, float), -1.0).ravel(order="F")
                fast = grid.threshold([cut, float(flowing.max()) + 1e-300], scalars="fast")
                if fast.n_cells:
                    pl.add_mesh(surface(fast), scalars="fast", cmap="viridis", clim=[cut, float(flowing.max())],
                                scalar_bar_args={"title": f"|u| (m/s), fastest {fast_share:.0%}"})
        pl.add_mesh(grid.outline(), color="black")
        pl.show_axes()
        pl.camera_position = "iso"

    return offscreen_png(path, draw, window)


def voxel_grid(pv, shape, voxel_size, **cells):
    """A pyvista ``ImageData`` of one cell per voxel with the given cell arrays (x fastest).

    Parameters
    ----------
    pv : module
        pyvista.
    shape : tuple of 3 int
    voxel_size : float or sequence of 3 float
    **cells
        Name -> array of ``shape``.

    Returns
    -------
    pyvista.ImageData
    """
    grid = pv.ImageData(dimensions=np.array(shape) + 1,
                        spacing=tuple(np.broadcast_to(np.asarray(voxel_size, float), 3)))
    for name, a in cells.items():
        grid.cell_data[name] = np.asarray(a).ravel(order="F")
    return grid


def surface(mesh):
    """The outer surface of a thresholded voxel mesh (pyvista's ``dataset_surface``).

    Parameters
    ----------
    mesh : pyvista.DataSet

    Returns
    -------
    pyvista.PolyData
    """
    try:
        return mesh.extract_surface(algorithm="dataset_surface")
    except TypeError:          # pyvista before the algorithm keyword
        return mesh.extract_surface()


def offscreen_png(path, draw, window=(900, 700)):
    """Render ``draw(plotter, pyvista)`` off-screen and write the picture to ``path`` (PNG,
    through a temporary file).

    Parameters
    ----------
    path : str or Path
    draw : callable
        Adds the meshes to the plotter.
    window : (int, int)
        Pixels.

    Returns
    -------
    Path

    Raises
    ------
    MissingDependencyError
        Without pyvista (the ``viz`` extra), or when no off-screen OpenGL context can be
        made (a headless machine needs Xvfb, or a VTK built with OSMesa or EGL).
    """
    from pathlib import Path

    try:
        import pyvista as pv
    except ImportError:
        raise MissingDependencyError('3D rendering needs pyvista: pip install -e ".[viz]"') from None
    try:
        pl = pv.Plotter(off_screen=True, window_size=list(window))
        draw(pl, pv)
        img = pl.screenshot(return_img=True)
        pl.close()
    except VoxpermError:
        raise
    except Exception as e:
        raise MissingDependencyError(f"off-screen rendering failed ({e.__class__.__name__}: {e}); on a headless "
                                     "machine run under Xvfb (pyvista.start_xvfb()) or install a VTK with "
                                     "OSMesa/EGL (pip install vtk-osmesa)") from None
    from PIL import Image

    path = Path(path)
    with atomic_write(path) as tmp:
        Image.fromarray(np.asarray(img)).save(tmp, format="PNG")
    return path

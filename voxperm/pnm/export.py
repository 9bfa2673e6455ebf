"""Export for ParaView (``.vti`` image and flow field, ``.vtp`` network) and an
off-screen PNG render.

The files are written without VTK (:mod:`voxperm.io.fields`).  The PNG needs
pyvista (``viz`` extra) and an OpenGL context: on a headless Linux machine
either a virtual display (``Xvfb``; pyvista's ``start_xvfb()``) or a VTK build
with off-screen OSMesa/EGL support (the ``vtk-osmesa`` wheel, or conda's
``vtk`` with ``osmesa``).  :func:`render_png` says which is missing.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.fields import write_image_vti, write_network_vtp

__all__ = ["export_vtk", "render_png"]


def export_vtk(prefix, pore, voxel_size, origin=(0.0, 0.0, 0.0), pnm=None, fields=None) -> list:
    """Write the image, the flow and the network for ParaView.

    Parameters
    ----------
    prefix : str or Path
        Files ``PREFIX_image.vti`` and ``PREFIX_network.vtp``.
    pore : ndarray of bool
        The image (True = pore).
    voxel_size : float or sequence of 3 float
        Metres.
    origin : sequence of 3 float
        Corner of the image (m).
    pnm : PNMResult, optional
        Made with ``keep_network=True``: the network is written as points
        (pores, with diameter and the pressure of each solved axis) and lines
        (throats).
    fields : dict, optional
        ``{axis: {"velocity", "pressure"}}`` from the FD solver, written into
        the image file.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputError
        When ``pnm`` holds no network.
    """
    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for axis, fl in (fields or {}).items():
        arrays[f"velocity_{axis}"] = fl["velocity"]
        arrays[f"pressure_{axis}"] = np.nan_to_num(fl["pressure"])
    out = [write_image_vti(prefix.with_name(prefix.name + "_image.vti"), pore, voxel_size, origin, arrays)]
    if pnm is not None:
        pn = pnm.network
        if pn is None:
            raise InputError("the PNM result holds no network: call pnm_permeability(..., keep_network=True)")
        # PoreSpy's coordinates include its boundary pad: shift them into the image frame
        pad = np.array([3.0 * voxel_size[a] if f"pore.{'xyz'[a]}min" in pn else 0.0 for a in range(3)])
        pdata = {"diameter": pn["pore.diameter"], "volume": pn["pore.volume"],
                 "boundary": pn["pore.boundary"] if "pore.boundary" in pn else np.zeros(pn.Np)}
        pdata.update({f"pressure_{a}": p for a, p in pnm.pressures.items()})
        tdata = {"diameter": pn["throat.diameter"],
                 "hydraulic_size_factor": pn["throat.hydraulic_size_factors"][:, 1]
                 if np.ndim(pn["throat.hydraulic_size_factors"]) == 2 else pn["throat.hydraulic_size_factors"]}
        out.append(write_network_vtp(prefix.with_name(prefix.name + "_network.vtp"),
                                     pn["pore.coords"] - pad + np.asarray(origin), pn["throat.conns"],
                                     pdata, tdata))
    return out


def render_png(path, pore, voxel_size, network_vtp=None, size=(900, 700)) -> Path:
    """Off-screen PNG of the solid surface (and of the network, from a ``.vtp``).

    Parameters
    ----------
    path : str or Path
        The PNG.
    pore : ndarray of bool
        The image (True = pore).
    voxel_size : float or sequence of 3 float
        Metres.
    network_vtp : str or Path, optional
        A network written by :func:`export_vtk`.
    size : tuple of 2 int
        Window size in pixels.

    Returns
    -------
    Path

    Raises
    ------
    MissingDependencyError
        Without pyvista (the ``viz`` extra), or when no OpenGL context can be made (a
        headless machine needs Xvfb, or a VTK built with OSMesa or EGL); see
        :func:`voxperm.plot.offscreen_png`.
    """
    from ..plot import offscreen_png, surface, voxel_grid

    def draw(pl, pv):
        grid = voxel_grid(pv, pore.shape, voxel_size, solid=(~np.asarray(pore, bool)).astype(np.uint8))
        pl.add_mesh(surface(grid.threshold(0.5, scalars="solid")), color="tan", opacity=0.35)
        if network_vtp is not None:
            net = pv.read(str(network_vtp))
            pl.add_mesh(net, color="steelblue", line_width=2)
            r = float(np.broadcast_to(np.asarray(voxel_size, float), 3)[0])
            pl.add_mesh(net.glyph(geom=pv.Sphere(radius=r), scale=False, orient=False), color="navy")
        pl.show_axes()

    return offscreen_png(path, draw, size)

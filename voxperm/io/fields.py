"""Writing solved flow fields for ParaView: HDF5 or VTK ImageData (``.vti``).

No VTK or pyvista is needed: the ``.vti`` writer emits the XML format with
base64-encoded binary cell data.  Files are written to a temporary name and
renamed.
"""
from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from ..errors import InputError
from .images import atomic_write, open_h5

__all__ = ["write_fields", "read_velocity", "write_image_vti", "write_network_vtp"]


def _b64(arr: np.ndarray) -> str:
    raw = np.ascontiguousarray(arr).tobytes()
    return base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")


def _vtk_type(flat):
    return {"u1": "UInt8", "i8": "Int64", "f8": "Float64", "f4": "Float32"}[flat.dtype.str[1:]]


def _write_vti(path, pore, voxel_size, origin, arrays):
    nx, ny, nz = pore.shape
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
             f'<ImageData WholeExtent="0 {nx} 0 {ny} 0 {nz}" Origin="{origin[0]} {origin[1]} {origin[2]}" '
             f'Spacing="{voxel_size[0]} {voxel_size[1]} {voxel_size[2]}">',
             f'<Piece Extent="0 {nx} 0 {ny} 0 {nz}">', "<CellData>"]
    items = [("pore", pore.astype(np.uint8))] + list(arrays.items())
    for name, a in items:
        a = np.asarray(a)
        if a.ndim == 4:  # vector (nx, ny, nz, 3), x fastest
            flat = np.stack([a[..., d].ravel(order="F") for d in range(a.shape[-1])], axis=1).ravel()
            ncomp = a.shape[-1]
        else:
            flat, ncomp = a.ravel(order="F"), 1
        vtype = _vtk_type(flat)
        lines.append(f'<DataArray type="{vtype}" Name="{name}" NumberOfComponents="{ncomp}" '
                     f'format="binary">{_b64(flat)}</DataArray>')
    lines += ["</CellData>", "</Piece>", "</ImageData>", "</VTKFile>"]
    Path(path).write_text("\n".join(lines))


def write_fields(path, pore, voxel_size, fields: dict, origin=(0.0, 0.0, 0.0)) -> list:
    """Write cell-centred velocity (m/s) and pressure (Pa) of each solved axis.

    Parameters
    ----------
    path : str or Path
        ``.h5``/``.hdf5`` (one file, one group per flow axis) or ``.vti`` (one
        file per axis; with several axes the axis name is appended, e.g.
        ``flow_x.vti``).
    pore : bool ndarray
    voxel_size : sequence of 3 float
    fields : dict
        Axis name -> ``{"velocity": (nx, ny, nz, 3), "pressure": (nx, ny, nz)}``.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputError
        For a file name that ends in neither ``.h5``/``.hdf5`` nor ``.vti``.
    """
    path = Path(path)
    ext = path.suffix.lower()
    written = []
    if ext in (".h5", ".hdf5"):
        import h5py

        with atomic_write(path) as tmp:
            with h5py.File(tmp, "w") as f:
                f.create_dataset("pore", data=pore.astype(np.uint8), compression="gzip")
                f.attrs["voxel_size"] = np.asarray(voxel_size, dtype=float)
                f.attrs["origin"] = np.asarray(origin, dtype=float)
                f.attrs["axes"] = "xyz"
                for name, fl in fields.items():
                    g = f.create_group(f"flow_{name}")
                    g.create_dataset("velocity", data=fl["velocity"], compression="gzip")
                    g.create_dataset("pressure", data=fl["pressure"], compression="gzip")
                    g.attrs["units"] = "velocity m/s, pressure Pa, cell-centred"
        written.append(path)
    elif ext == ".vti":
        for name, fl in fields.items():
            p = path if len(fields) == 1 else path.with_name(f"{path.stem}_{name}{path.suffix}")
            with atomic_write(p) as tmp:
                _write_vti(tmp, pore, voxel_size, origin,
                           {"velocity": fl["velocity"], "pressure": np.nan_to_num(fl["pressure"])})
            written.append(p)
    else:
        raise InputError(f"unknown fields format {ext!r}: use .h5 or .vti")
    return written


def read_velocity(path, axis, shape=None) -> np.ndarray:
    """The cell-centred velocity ``(nx, ny, nz, 3)`` of the flow along ``axis`` from a
    fields file written by :func:`write_fields` (``.h5``).

    Parameters
    ----------
    path : str or Path
    axis : {'x', 'y', 'z'}
        The flow whose velocity is read (group ``flow_<axis>``).
    shape : tuple, optional
        The image's shape, checked against the file's.

    Returns
    -------
    ndarray

    Raises
    ------
    InputError
        For a file that is not a fields file, has no flow along ``axis`` or another shape.
    """
    path = Path(path)
    if path.suffix.lower() not in (".h5", ".hdf5"):
        raise InputError(f"{path} is not a .h5 fields file: write one with solve --fields OUT.h5")
    if not path.exists():
        raise InputError(f"no such file: {path}")
    with open_h5(path) as f:
        groups = sorted(k[5:] for k in f.keys() if k.startswith("flow_"))
        if f"flow_{axis}" not in f:
            raise InputError(f"{path} holds no flow along {axis} (it has {', '.join(groups) or 'none'}): "
                             f"solve --axis {axis} --fields {path.name}")
        v = f[f"flow_{axis}/velocity"][()]
    if shape is not None and tuple(v.shape[:3]) != tuple(shape):
        raise InputError(f"the fields in {path} are {v.shape[:3]}, the image {tuple(shape)}: use the "
                         "fields of this image's solve")
    return v


def write_image_vti(path, pore, voxel_size, origin=(0.0, 0.0, 0.0), arrays=None) -> Path:
    """Write the pore image and any same-shape cell arrays as VTK ImageData (.vti).

    Parameters
    ----------
    path : str or Path
        The file (written atomically).
    pore : ndarray of bool, shape (nx, ny, nz)
        Stored as the cell data ``pore``.
    voxel_size : sequence of 3 float
        Spacing (m).
    origin : sequence of 3 float
        Corner of the image (m).
    arrays : dict of str to ndarray, optional
        More cell data: scalars (nx, ny, nz) or vectors (nx, ny, nz, 3).

    Returns
    -------
    Path
    """
    path = Path(path)
    with atomic_write(path) as tmp:
        _write_vti(tmp, np.asarray(pore), voxel_size, origin, dict(arrays or {}))
    return path


def write_network_vtp(path, coords, conns, pore_data=None, throat_data=None) -> Path:
    """Write a pore network as VTK PolyData (.vtp).

    Parameters
    ----------
    path : str or Path
        The file (written atomically).
    coords : ndarray, shape (Np, 3)
        Pore centres: the points.
    conns : ndarray of int, shape (Nt, 2)
        Throats: lines between two pores.
    pore_data : dict of str to ndarray, optional
        Point data (one value per pore).
    throat_data : dict of str to ndarray, optional
        Cell data (one value per throat).

    Returns
    -------
    Path
    """
    coords = np.ascontiguousarray(np.asarray(coords, np.float64))
    conns = np.ascontiguousarray(np.asarray(conns, np.int64))
    npts, nlines = len(coords), len(conns)
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
             "<PolyData>",
             f'<Piece NumberOfPoints="{npts}" NumberOfVerts="0" NumberOfLines="{nlines}" '
             'NumberOfStrips="0" NumberOfPolys="0">',
             "<Points>",
             f'<DataArray type="Float64" NumberOfComponents="3" format="binary">{_b64(coords.ravel())}'
             "</DataArray>", "</Points>", "<Lines>",
             f'<DataArray type="Int64" Name="connectivity" format="binary">{_b64(conns.ravel())}</DataArray>',
             f'<DataArray type="Int64" Name="offsets" format="binary">'
             f'{_b64(np.arange(2, 2 * nlines + 1, 2, dtype=np.int64))}</DataArray>',
             "</Lines>"]
    for tag, data in (("PointData", pore_data), ("CellData", throat_data)):
        lines.append(f"<{tag}>")
        for name, a in (data or {}).items():
            a = np.asarray(a)
            a = a.astype(np.float64) if a.dtype.kind in "fbiu" and a.dtype.str[1:] not in ("f8", "f4", "i8", "u1") else a
            lines.append(f'<DataArray type="{_vtk_type(a.ravel())}" Name="{name}" format="binary">'
                         f"{_b64(a.ravel())}</DataArray>")
        lines.append(f"</{tag}>")
    lines += ["</Piece>", "</PolyData>", "</VTKFile>"]
    path = Path(path)
    with atomic_write(path) as tmp:
        tmp.write_text("\n".join(lines))
    return path

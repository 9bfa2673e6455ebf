"""Packing files (HDF5) and sphere lists (CSV).

HDF5 layout of a packing (a file, or one group of a file such as a compaction
stage ``/stages/003``)::

    attrs   format = "voxperm-packing", format_version = 1, voxperm_version,
            created (ISO time), seed, config (JSON), stats (JSON)
    bodies/ position (N,3) m, quaternion (N,4) (w,x,y,z; body -> space),
            velocity (N,3), angular_velocity (N,3) (space frame), mass (N) kg,
            volume (N) m^3, inertia (N,3) principal moments kg m^2,
            semi_axes (N,3) a >= b >= c, shape_class (N) (attr class_names),
            is_sphere, fixed, fixed_rotation, kn, ks, friction,
            rolling_friction, restitution, pebble_start (N+1)
    pebbles/ offset (M,3) body frame, radius (M)
    box     attrs lo, hi (m), periodic (3 bools)
    walls/  point, normal, velocity, kn, friction, servo, measured (attr names)
    log     JSON text: one record per logged interval
    state/  (checkpoints only) every evolving engine array, so a run resumes
            bit for bit

CSV sphere lists: a header line ``x,y,z,r`` and one sphere or pebble per row,
in metres; extra columns are allowed and ignored on import, except ``body`` (rows
with the same body id form one rigid clump).  This is what most DEM codes
(PFC ``ball list``, LIGGGHTS/LAMMPS dumps, Yade ``export.text``) can write.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .images import atomic_path

__all__ = ["Packing", "write_packing", "read_packing", "write_packing_group", "read_packing_group",
           "write_csv", "read_csv", "write_checkpoint", "read_checkpoint", "PackingError",
           "FORMAT"]

FORMAT = "voxperm-packing"
FORMAT_VERSION = 1

_BODY_FIELDS = ("position", "quaternion", "velocity", "angular_velocity", "mass", "volume",
                "inertia", "semi_axes", "shape_class", "is_sphere", "fixed", "fixed_rotation",
                "kn", "ks", "friction", "rolling_friction", "restitution")


class PackingError(ValueError):
    """A packing file or sphere list is missing, corrupt or of the wrong kind."""


@dataclass
class Packing:
    """A packing read from a file."""

    assembly: object
    lo: np.ndarray
    hi: np.ndarray
    periodic: np.ndarray
    walls: object
    config: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    log: list = field(default_factory=list)
    attrs: dict = field(default_factory=dict)
    state: dict | None = None
    source: str = ""


def _version():
    from .. import __version__
    return __version__


def write_packing_group(g, assembly, lo, hi, periodic, walls=None, config=None, stats=None,
                        log=None, state=None, seed=None):
    """Write a packing into an open h5py group ``g``."""
    g.attrs["format"] = FORMAT
    g.attrs["format_version"] = FORMAT_VERSION
    g.attrs["voxperm_version"] = _version()
    g.attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    if seed is not None:
        g.attrs["seed"] = int(seed)
    g.attrs["config"] = json.dumps(config or {})
    g.attrs["stats"] = json.dumps(stats or {}, default=float)
    b = g.create_group("bodies")
    for name in _BODY_FIELDS:
        b.create_dataset(name, data=np.asarray(getattr(assembly, name)))
    b.create_dataset("pebble_start", data=np.asarray(assembly.pebble_start, np.int64))
    b.attrs["class_names"] = json.dumps(list(assembly.class_names))
    p = g.create_group("pebbles")
    p.create_dataset("offset", data=np.asarray(assembly.pebble_offset, float))
    p.create_dataset("radius", data=np.asarray(assembly.pebble_radius, float))
    bx = g.create_group("box")
    bx.attrs["lo"] = np.asarray(lo, float)
    bx.attrs["hi"] = np.asarray(hi, float)
    bx.attrs["periodic"] = np.asarray(periodic, bool)
    if walls is not None:
        w = g.create_group("walls")
        for name in ("point", "normal", "velocity", "kn", "friction", "servo", "measured"):
            w.create_dataset(name, data=np.asarray(getattr(walls, name), float))
        w.attrs["names"] = json.dumps(list(walls.names))
    g.attrs["log"] = json.dumps(log or [], default=float)
    if state is not None:
        s = g.create_group("state")
        for k, v in state.items():
            s.create_dataset(k, data=np.asarray(v))


def read_packing_group(g, source="") -> Packing:
    """Read a packing from an open h5py group."""
    from ..dem.particles import Assembly
    from ..dem.simulation import Walls

    if g.attrs.get("format") != FORMAT or "bodies" not in g or "pebbles" not in g:
        raise PackingError(f"{source}: not a voxperm packing (no 'format = {FORMAT}' with bodies "
                           "and pebbles); write packings with 'voxperm pack' or import a CSV")
    try:
        b = g["bodies"]
        kw = {name: b[name][()] for name in _BODY_FIELDS}
        asm = Assembly(pebble_start=b["pebble_start"][()], pebble_offset=g["pebbles/offset"][()],
                       pebble_radius=g["pebbles/radius"][()],
                       class_names=json.loads(b.attrs.get("class_names", '["sphere"]')), **kw)
        bx = g["box"]
        lo, hi, per = bx.attrs["lo"], bx.attrs["hi"], bx.attrs["periodic"]
        walls = None
        if "walls" in g:
            w = g["walls"]
            walls = Walls(w["point"][()], w["normal"][()], w["velocity"][()], w["kn"][()],
                          w["friction"][()], names=json.loads(w.attrs["names"]),
                          servo=w["servo"][()] if "servo" in w else None,
                          measured=w["measured"][()] if "measured" in w else None)
        state = None
        if "state" in g:
            state = {k: g["state"][k][()] for k in g["state"]}
        attrs = {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v)
                 for k, v in g.attrs.items() if k not in ("config", "stats", "log")}
        return Packing(asm, np.array(lo, float), np.array(hi, float), np.array(per, bool), walls,
                       json.loads(g.attrs.get("config", "{}")), json.loads(g.attrs.get("stats", "{}")),
                       json.loads(g.attrs.get("log", "[]")), attrs, state, source)
    except (KeyError, ValueError, TypeError) as e:
        raise PackingError(f"{source}: corrupt packing ({e}); rewrite it with 'voxperm pack'") from None


def write_packing(path, assembly, lo, hi, periodic, walls=None, config=None, stats=None, log=None,
                  state=None, seed=None) -> Path:
    """Write a packing HDF5 file atomically (temporary file, then rename)."""
    import h5py

    path = Path(path)
    tmp = atomic_path(path)
    try:
        with h5py.File(tmp, "w") as f:
            write_packing_group(f, assembly, lo, hi, periodic, walls, config, stats, log, state, seed)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_packing(path, stage=None) -> Packing:
    """Read a packing file, or stage ``stage`` (index or name) of a staged file
    (groups under ``/stages``)."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise PackingError(f"packing file not found: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise PackingError(f"{path}: cannot open as HDF5 ({e}); is the file complete?") from None
    with f:
        if stage is None:
            if f.attrs.get("format") == FORMAT:
                return read_packing_group(f, str(path))
            if "stages" in f and len(f["stages"]):
                names = sorted(f["stages"])
                return read_packing_group(f["stages"][names[-1]], f"{path}:{names[-1]}")
            return read_packing_group(f, str(path))
        if "stages" not in f:
            raise PackingError(f"{path}: has no stages; drop --stage")
        names = sorted(f["stages"])
        key = names[int(stage)] if str(stage).lstrip("-").isdigit() and str(stage) not in names \
            else str(stage)
        if key not in f["stages"]:
            raise PackingError(f"{path}: no stage {stage!r}; stages are {', '.join(names)}")
        return read_packing_group(f["stages"][key], f"{path}:{key}")


# -- CSV -----------------------------------------------------------------------------
def write_csv(path, assembly) -> Path:
    """All spheres and pebbles as ``x,y,z,r,body,class`` rows (metres)."""
    xyzr = assembly.spheres_xyzr()
    body = assembly.pebble_body
    cls = np.asarray(assembly.shape_class)[body]
    path = Path(path)
    tmp = atomic_path(path)
    try:
        with open(tmp, "w") as fh:
            fh.write("x,y,z,r,body,class\n")
            for (x, y, z, r), bi, ci in zip(xyzr, body, cls):
                fh.write(f"{x:.10e},{y:.10e},{z:.10e},{r:.10e},{bi},{ci}\n")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_csv(path, material=None, scale: float = 1.0):
    """Import a sphere list (header with at least x, y, z, r; optional ``body``
    column groups rows into rigid clumps).  Returns an Assembly.

    ``scale`` multiplies coordinates and radii (e.g. 1e-6 for a file in µm).
    """
    from ..dem.particles import Assembly, Material
    from ..dem.shapes import principal_frame, sphere

    path = Path(path)
    if not path.is_file():
        raise PackingError(f"sphere list not found: {path}")
    with open(path) as fh:
        header = fh.readline().strip()
    cols = [c.strip().lower() for c in header.replace(";", ",").split(",")]
    need = ["x", "y", "z", "r"]
    if not all(c in cols for c in need):
        raise PackingError(f"{path}: header must name columns x,y,z,r (got {header!r})")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as e:
        raise PackingError(f"{path}: cannot parse numbers ({e})") from None
    if data.shape[0] == 0:
        raise PackingError(f"{path}: no spheres")
    if data.shape[1] != len(cols):
        raise PackingError(f"{path}: {data.shape[1]} columns but the header names {len(cols)}")
    xyzr = data[:, [cols.index(c) for c in need]] * scale
    if not np.all(np.isfinite(xyzr)) or np.any(xyzr[:, 3] <= 0):
        raise PackingError(f"{path}: non-finite values or non-positive radii")
    material = material or Material(kn=0.03)
    if "body" not in cols:
        return Assembly.spheres(xyzr[:, :3], xyzr[:, 3], material)
    body = data[:, cols.index("body")].astype(np.int64)
    shapes, centres, quats = [], [], []
    for bid in np.unique(body):
        rows = xyzr[body == bid]
        if len(rows) == 1:
            shapes.append(sphere(rows[0, 3]))
            centres.append(rows[0, :3])
            quats.append([1.0, 0, 0, 0])
            continue
        # principal frame of the union: offsets there, orientation from it
        shp, com, E = principal_frame(rows[:, :3], rows[:, 3], 64)
        shapes.append(shp)
        centres.append(com)
        quats.append(_matrix_to_quat(E))
    return Assembly.from_shapes(shapes, np.array(centres), np.array(quats), material=material)


def _matrix_to_quat(R):
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    R = np.asarray(R, float)
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q, float)
    return q / np.linalg.norm(q)


# -- checkpoints ---------------------------------------------------------------------
def write_checkpoint(path, cfg, sim, log, wall_seconds):
    """Checkpoint of a running pluviation (atomic)."""
    st = sim.state()
    st["wall_seconds"] = float(wall_seconds)
    write_packing(path, sim.assembly, sim.lo, sim.hi, sim.periodic, sim.walls, cfg.to_dict(),
                  {}, log, st, cfg.seed)


def read_checkpoint(path, cfg):
    """``(assembly, zone_top, state, log, wall_seconds)`` from a checkpoint, or
    None when there is none.  Refuses a checkpoint of another configuration."""
    path = Path(path)
    if not path.is_file():
        return None
    pk = read_packing(path)
    if pk.state is None:
        raise PackingError(f"{path}: not a checkpoint (no state group)")
    def dynamics(d):      # the stop criteria may change between runs; nothing else may
        return {k: v for k, v in d.items() if k != "stop"}
    if dynamics(json.loads(json.dumps(cfg.to_dict()))) != dynamics(pk.config):
        raise PackingError(f"{path}: checkpoint of a different configuration; "
                           "use the same config and flags, or delete the checkpoint")
    st = pk.state
    wall = float(st.pop("wall_seconds", 0.0))
    return pk.assembly, float(pk.hi[2]), st, pk.log, wall

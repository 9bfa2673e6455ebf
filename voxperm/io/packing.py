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
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .images import atomic_path

__all__ = ["Packing", "write_packing", "read_packing", "write_packing_group", "read_packing_group",
           "write_csv", "read_csv", "read_table", "open_packing_group", "write_checkpoint", "read_checkpoint", "PackingError",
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


@contextmanager
def open_packing_group(path, stage=None):
    """Open a packing file and yield ``(group, label)``: the file itself, or
    stage ``stage`` (index or name; default the last) of a staged file (groups
    under ``/stages``)."""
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
            if f.attrs.get("format") != FORMAT and "stages" in f and len(f["stages"]):
                names = sorted(f["stages"])
                yield f["stages"][names[-1]], f"{path}:{names[-1]}"
            else:
                yield f, str(path)
            return
        if "stages" not in f:
            raise PackingError(f"{path}: has no stages; drop --stage")
        names = sorted(f["stages"])
        key = str(stage)
        if key not in f["stages"]:
            try:
                key = names[int(stage)]
            except (ValueError, IndexError):
                raise PackingError(f"{path}: no stage {stage!r}; stages are {', '.join(names)} "
                                   f"(or an index 0..{len(names) - 1})") from None
        yield f["stages"][key], f"{path}:{key}"


def read_packing(path, stage=None) -> Packing:
    """Read a packing file, or stage ``stage`` (index or name) of a staged file
    (groups under ``/stages``; default the last)."""
    with open_packing_group(path, stage) as (g, label):
        return read_packing_group(g, label)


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


def read_table(path, need=("x", "y", "z", "r"), error=None):
    """Read a numeric CSV table with a header line.

    Returns ``(columns, data)``: the lower-cased column names and a float
    array (rows, columns).  Blank lines and lines starting with ``#`` are
    skipped; separators are commas (or semicolons).  A row with the wrong
    number of values or a value that is not a number raises ``error``
    (default :class:`PackingError`) naming the file, the line and the column.
    """
    error = error or PackingError
    path = Path(path)
    if not path.is_file():
        raise error(f"grain list not found: {path}")
    cols, rows = None, []
    try:
        fh = open(path, encoding="utf-8")
    except OSError as e:
        raise error(f"cannot open {path} ({e})") from None
    with fh:
        try:
            for lineno, line in enumerate(fh, 1):
                text = line.strip()
                if not text or text.startswith("#"):
                    continue
                fields = [t.strip() for t in text.replace(";", ",").split(",")]
                if cols is None:
                    cols = [c.lower() for c in fields]
                    missing = [c for c in need if c not in cols]
                    if missing:
                        raise error(f"{path}: line {lineno}: header must name the columns "
                                    f"{','.join(need)} (missing {','.join(missing)}; got {text!r})")
                    continue
                if len(fields) != len(cols):
                    raise error(f"{path}: line {lineno}: {len(fields)} values but the header "
                                f"names {len(cols)} columns")
                row = []
                for c, t in zip(cols, fields):
                    try:
                        v = float(t)
                    except ValueError:
                        raise error(f"{path}: line {lineno}: column {c!r}: {t!r} is not a "
                                    "number") from None
                    if not np.isfinite(v):
                        raise error(f"{path}: line {lineno}: column {c!r} is {t} (not finite)")
                    row.append(v)
                rows.append(row)
        except UnicodeDecodeError:
            raise error(f"{path}: not a text file (CSV with a header x,y,z,r expected)") from None
    if cols is None:
        raise error(f"{path}: empty file (CSV with a header x,y,z,r expected)")
    if not rows:
        raise error(f"{path}: no data rows after the header")
    return cols, np.array(rows, float)


def read_csv(path, material=None, scale: float = 1.0):
    """Import a sphere list (header with at least x, y, z, r; optional ``body``
    column groups rows into rigid clumps).  Returns an Assembly.

    ``scale`` multiplies coordinates and radii (e.g. 1e-6 for a file in µm).
    """
    from ..dem.particles import Assembly, Material
    from ..dem.shapes import principal_frame, sphere

    cols, data = read_table(path, need=("x", "y", "z", "r"))
    need = ["x", "y", "z", "r"]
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
    from ..dem.config import with_later_defaults
    if dynamics(with_later_defaults(cfg.to_dict())) != dynamics(with_later_defaults(pk.config)):
        raise PackingError(f"{path}: checkpoint of a different configuration; "
                           "use the same config and flags, or delete the checkpoint")
    st = pk.state
    wall = float(st.pop("wall_seconds", 0.0))
    return pk.assembly, float(pk.hi[2]), st, pk.log, wall

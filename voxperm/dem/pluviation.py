"""Pluviation: grains released above a box settle through water onto its floor.

Steps (see :func:`pluviate`):

1. Grains are drawn from the configured classes (:mod:`voxperm.dem.sampling`)
   and placed without overlap (random sequential addition of their bounding
   spheres, or of their pebbles with ``placement = "pebbles"``; random
   orientations, or lying nearly flat with ``orientation = "flat"``, for all
   classes or per class) in a release zone starting ``release_height`` above
   the floor, as tall as needed for the bounding spheres (or the grains
   themselves) to fill ``release_fraction`` of it.
2. They fall under gravity, buoyancy and drag, collide and rotate.
3. Every ``check_interval`` steps the state is logged; the run stops when
   *every grain is at rest on the bed* (:func:`grain_motion`: each grain touches
   a grain or a wall and its height changed over the last check interval at
   less than ``speed_ratio`` of its own reference speed, its terminal settling
   speed or sqrt(g d) when dry), the
   unbalanced-force ratio (mean net force on a grain, drag excluded, over the
   mean contact force) and the kinetic energy (relative to all grains moving at
   their reference speed) are below their thresholds, or when ``max_time`` is
   reached (then ``settled`` is False and :attr:`PluviationResult.motion` names
   the grains still moving).

The per-grain test is what holds for a polydisperse bed: a grain falling at its
terminal speed feels no net force, and the kinetic energy of all grains is
dominated by the largest ones (a grain's terminal kinetic energy grows as d^7
in Stokes flow), so neither sum sees fine grains still in the water column.
"""
from __future__ import annotations

import time
from pathlib import Path
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputError, NotSettledError
from ..progress import progress_bar
from ..geometry import quat_to_matrix
from .config import PackConfig
from .measure import measure_bed, terminal_velocity
from .particles import Assembly, flat_quaternions, random_quaternions, spatial_order
from .sampling import sample_grains
from .simulation import Settings, Simulation, Walls

__all__ = ["release_assembly", "make_simulation", "pluviate", "PluviationResult", "PackStats", "pack_stats",
           "packing_stats", "reference_speeds", "grain_motion", "GrainMotion", "pluviate_to_file",
           "checkpoint_path"]


def _rsa(radii, lo, hi, periodic, rng, max_tries=2000):
    """Random sequential addition of spheres in the box [lo, hi] (the z extent
    grows when a sphere cannot be placed).  Returns centres and the final top."""
    n = len(radii)
    order = np.argsort(-radii, kind="stable")
    rmax = radii.max()
    cell = 2.0 * rmax
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float).copy()
    L = hi - lo
    grid: dict = {}
    pos = np.zeros((n, 3))
    ncx = max(1, int(L[0] / cell))
    ncy = max(1, int(L[1] / cell))

    def key(p):
        return (int((p[0] - lo[0]) / L[0] * ncx) % ncx if periodic else int((p[0] - lo[0]) / cell),
                int((p[1] - lo[1]) / L[1] * ncy) % ncy if periodic else int((p[1] - lo[1]) / cell),
                int((p[2] - lo[2]) / cell))

    for i in order:
        r = radii[i]
        for tries in range(max_tries):
            top = hi[2]
            p = np.empty(3)
            for a in range(2):
                if periodic:
                    p[a] = lo[a] + rng.random() * L[a]
                else:
                    p[a] = lo[a] + r + rng.random() * max(L[a] - 2 * r, 0.0)
            p[2] = lo[2] + r + rng.random() * max(top - lo[2] - 2 * r, 0.0)
            k = key(p)
            ok = True
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        kk = ((k[0] + dx) % ncx, (k[1] + dy) % ncy, k[2] + dz) if periodic else \
                            (k[0] + dx, k[1] + dy, k[2] + dz)
                        for j in grid.get(kk, ()):
                            d = pos[j] - p
                            if periodic:
                                d[:2] -= L[:2] * np.rint(d[:2] / L[:2])
                            if d @ d < (r + radii[j]) ** 2:
                                ok = False
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[i] = p
                grid.setdefault(k, []).append(i)
                break
            if tries % 200 == 199:
                hi[2] += 0.05 * (hi[2] - lo[2]) + r      # crowded: grow the zone
        else:  # pragma: no cover - the zone grows, so this is not reached
            raise InputError("could not place the grains in the release zone: raise release_fraction "
                             "or lower n_particles")
    return pos, hi[2]


def _orientations(cfg: PackConfig, cls_idx, shapes, rng):
    """Release orientations: identity for spheres, one draw for all other
    grains unless a class sets its own mode."""
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(shapes), 1))
    ns = np.array([not s.is_sphere for s in shapes])
    modes = [(c.orientation or cfg.orientation,
              cfg.max_tilt_deg if c.max_tilt_deg is None else c.max_tilt_deg) for c in cfg.classes]
    groups = [ns] if len(set(modes)) == 1 else [ns & (cls_idx == k) for k in range(len(modes))]
    for k, sel in enumerate(groups):
        if sel.any():
            kind, tilt = modes[k]
            quat[sel] = (flat_quaternions(int(sel.sum()), rng, tilt) if kind == "flat"
                         else random_quaternions(int(sel.sum()), rng))
    return quat


def _place_pebbles(shapes, brad, quat, lo, hi, periodic, rng):
    """Random sequential addition of the oriented clumps (bounding radii
    ``brad``), tested pebble by pebble (:mod:`voxperm.dem._release`).  Returns
    centres and the zone top."""
    from ._release import rsa_clumps

    counts = np.array([s.n_pebbles for s in shapes], np.int64)
    start = np.zeros(len(shapes) + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    R = quat_to_matrix(quat)
    woff = np.concatenate([s.offsets @ R[i].T for i, s in enumerate(shapes)])
    prad = np.concatenate([s.radii for s in shapes])
    body = np.repeat(np.arange(len(shapes)), counts)
    ext = np.zeros((len(shapes), 3))
    np.maximum.at(ext, body, np.abs(woff) + prad[:, None])
    order = np.argsort(-brad, kind="stable")
    per = np.array([periodic, periodic, False])
    seed = int(rng.integers(2 ** 31 - 1))
    pos, top = rsa_clumps(order, brad, ext, start, woff, prad, np.asarray(lo, float),
                          np.asarray(hi, float), per, seed)
    return pos, float(top)


def release_assembly(cfg: PackConfig, rng=None):
    """Grains of the configuration placed in the release zone.

    ``placement = "bounding_spheres"`` (the default) places the grains by their
    bounding spheres, which then fill ``release_fraction`` of the zone, and
    orients them afterwards.  ``"pebbles"`` orients them first and places them
    by their pebbles, so the grains' own volume fills ``release_fraction``: a
    flat plate's bounding sphere is several times its volume, so the zone is
    several times lower and the fall correspondingly shorter.

    Returns ``(assembly, zone_top)``.

    Parameters
    ----------
    cfg : PackConfig
        Grain classes, box and release zone.
    rng : numpy.random.Generator, optional
        Default: seeded by ``cfg.seed``.

    Returns
    -------
    assembly : Assembly
        The grains at rest in the release zone.
    zone_top : float
        Height of the top of the zone (m).

    Raises
    ------
    InputError
        When the largest grain does not fit the box, or the grains cannot be
        placed in the zone.
    """
    rng = np.random.default_rng(cfg.seed) if rng is None else rng
    cls_idx, shapes = sample_grains(cfg.classes, cfg.n_particles, rng, base_dir=cfg.base_dir)
    rb = np.array([s.bounding_radius for s in shapes])
    lx, ly = cfg.box_size
    if not cfg.periodic and 2 * rb.max() > min(lx, ly):
        raise InputError(f"the largest grain ({2 * rb.max():.3g} m across) does not fit the box "
                         f"({lx:.3g} x {ly:.3g} m)")
    z0 = cfg.release_height
    if cfg.placement == "pebbles":
        vol = np.sum([s.volume for s in shapes])
        height = max(vol / (cfg.release_fraction * lx * ly), 2.0 * rb.max())
        quat = _orientations(cfg, cls_idx, shapes, rng)
        pos, top = _place_pebbles(shapes, rb, quat, [0.0, 0.0, z0], [lx, ly, z0 + height],
                                  cfg.periodic, rng)
    else:
        height = np.sum(4.0 / 3.0 * np.pi * rb ** 3) / (cfg.release_fraction * lx * ly)
        height = max(height, 2.0 * rb.max())
        pos, top = _rsa(rb, [0.0, 0.0, z0], [lx, ly, z0 + height], cfg.periodic, rng)
        quat = _orientations(cfg, cls_idx, shapes, rng)
    # grains numbered along a space-filling curve: memory locality in the force loops
    order = spatial_order(pos, 2.0 * rb.max())
    asm = Assembly.from_shapes([shapes[i] for i in order], pos[order], quat[order],
                               material=cfg.material, shape_class=cls_idx[order],
                               class_names=[c.name for c in cfg.classes])
    return asm, float(top)


def make_simulation(cfg: PackConfig, asm: Assembly, zone_top: float) -> Simulation:
    """The simulation of a pluviation: floor at z = 0, lateral walls (or periodic x, y), open top.

    Parameters
    ----------
    cfg : PackConfig
        Box, fluid, integration settings.
    asm : Assembly
        The released grains.
    zone_top : float
        Top of the release zone (m); the box reaches above it.

    Returns
    -------
    Simulation
    """
    lx, ly = cfg.box_size
    per = (cfg.periodic, cfg.periodic, False)
    lo = np.zeros(3)
    hi = np.array([lx, ly, zone_top])
    walls = Walls.box(lo, hi, periodic=per, top=False)
    settings = Settings(gravity=(0.0, 0.0, -cfg.gravity), fluid=cfg.fluid,
                        local_damping=cfg.local_damping, density_scaling=cfg.density_scaling,
                        safety=cfg.safety, skin=cfg.skin, contact_law=cfg.material.contact_law,
                        poisson_ratio=cfg.material.poisson_ratio)
    return Simulation(asm, walls, lo=lo, hi=hi, periodic=per, settings=settings)


def _inside_box(sim: Simulation, floor: float) -> np.ndarray:
    """Grains that did not leave the box: above ``floor``, and between the lateral walls."""
    inside = sim.pos[:, 2] >= floor
    for a in range(2):
        if not sim.periodic[a]:
            inside &= (sim.pos[:, a] >= sim.lo[a]) & (sim.pos[:, a] <= sim.hi[a])
    return inside


def reference_speeds(sim: Simulation, cfg: PackConfig) -> np.ndarray:
    """Each grain's own reference speed for the stop test.

    Parameters
    ----------
    sim : Simulation
        The engine (its grains' submerged weights and drag diameters).
    cfg : PackConfig
        Gravity and the fluid.

    Returns
    -------
    ndarray, shape (N,)
        The grain's terminal settling speed in the fluid (Stokes drag with the
        Schiller-Naumann correction, :func:`~voxperm.dem.measure.terminal_velocity`),
        or sqrt(g d) of its volume-equivalent diameter when dry (m/s).
    """
    d = sim.drag_d
    g = cfg.gravity
    if cfg.fluid is not None:
        return np.asarray(terminal_velocity(sim.weight * g, d, cfg.fluid.density, cfg.fluid.viscosity), float)
    return np.sqrt(g * d)


def _reference_ke(sim: Simulation, v_ref: np.ndarray) -> float:
    return float(np.sum(0.5 * sim.mass * v_ref * v_ref))


@dataclass
class GrainMotion:
    """Which grains are at rest on the bed (:func:`grain_motion`).

    Attributes
    ----------
    speed_ratio : ndarray, shape (N,)
        Each grain's rate of height change over the last check interval, over
        its own reference speed (:func:`reference_speeds`): 1 for a grain
        falling at its terminal speed, ``inf`` before a first interval.
    in_contact : ndarray of bool, shape (N,)
        The grain touches another grain or a wall.
    moving : ndarray of bool, shape (N,)
        Free grains inside the box that are not at rest: out of contact, or
        sinking or rising at ``speed_ratio`` or more.
    height : ndarray, shape (N,)
        Centre heights (m).
    class_index : ndarray of int, shape (N,)
        Each grain's class.
    class_names : list of str
        The names of the classes.
    """

    speed_ratio: np.ndarray
    in_contact: np.ndarray
    moving: np.ndarray
    height: np.ndarray
    class_index: np.ndarray
    class_names: list

    @property
    def n_moving(self) -> int:
        """Number of grains still moving."""
        return int(self.moving.sum())

    def describe(self, limit: int = 5) -> str:
        """One line naming the grains still moving (empty when none).

        Parameters
        ----------
        limit : int
            At most this many grains are named, highest first.

        Returns
        -------
        str
            Their number, classes and heights, and the first ``limit`` of them.
        """
        idx = np.flatnonzero(self.moving)
        if len(idx) == 0:
            return ""
        idx = idx[np.argsort(-self.height[idx])]
        free = int(np.sum(~self.in_contact[idx]))
        name = [self.class_names[c] if c < len(self.class_names) else "" for c in self.class_index]
        names = sorted({name[i] for i in idx})
        h = self.height[idx] * 1e6
        shown = ", ".join(f"#{i} {name[i]} at z = {self.height[i] * 1e6:.1f} um, "
                          f"height changing at {self.speed_ratio[i]:.2g} of its terminal speed"
                          + ("" if self.in_contact[i] else ", no contact") for i in idx[:limit])
        more = f", and {len(idx) - limit} more" if len(idx) > limit else ""
        return (f"{len(idx)} grain{'s' if len(idx) > 1 else ''} still moving ({free} out of contact; "
                f"classes {', '.join(names)}; heights {h.min():.1f}-{h.max():.1f} um): {shown}{more}")


def grain_motion(sim: Simulation, v_ref: np.ndarray, speed_ratio: float, previous_height=None,
                 interval: float = 0.0, pc=None, wc=None) -> GrainMotion:
    """The per-grain stop test: is each grain at rest on the bed?

    A grain is at rest when it touches a grain or a wall and its height
    changed over the last check interval at less than ``speed_ratio`` times its
    own reference speed (its terminal settling speed).  The height change,
    not the instantaneous speed, is tested: a grain spinning or rattling in
    its cage, or creeping sideways along a groove, does not change the bed's
    height, while one still in the water column sinks at its terminal speed.
    Fixed grains and grains that left the box (counted in
    :attr:`PackStats.lost_particles`) are never counted as moving.

    Parameters
    ----------
    sim : Simulation
        The engine at its current state.
    v_ref : ndarray, shape (N,)
        Reference speeds (:func:`reference_speeds`).
    speed_ratio : float
        Threshold on (height change / interval) / reference speed.
    previous_height : ndarray, shape (N,), optional
        Centre heights at the start of the interval; None: no interval yet
        (every free grain counts as moving).
    interval : float
        Simulated time since ``previous_height`` (s).
    pc, wc : dict, optional
        :meth:`~voxperm.dem.simulation.Simulation.pair_contacts` and
        :meth:`~voxperm.dem.simulation.Simulation.wall_contacts`, when already
        computed.

    Returns
    -------
    GrainMotion
    """
    pc = sim.pair_contacts() if pc is None else pc
    wc = sim.wall_contacts() if wc is None else wc
    n = sim.n_bodies
    touching = np.zeros(n, bool)
    touching[pc["bi"]] = True
    touching[pc["bj"]] = True
    touching[wc["body"]] = True
    z = sim.pos[:, 2].copy()
    if previous_height is None or not interval > 0:
        ratio = np.full(n, np.inf)
    else:
        rate = np.abs(z - np.asarray(previous_height, float)) / interval
        ratio = rate / np.where(v_ref > 0, v_ref, np.inf)
    moving = ~sim.fixed & _inside_box(sim, 0.0) & (~touching | ~(ratio < speed_ratio))
    return GrainMotion(speed_ratio=ratio, in_contact=touching, moving=moving, height=z,
                       class_index=sim.shape_class, class_names=list(sim.class_names))


@dataclass
class PluviationResult:
    """Outcome of :func:`pluviate`.

    Attributes
    ----------
    assembly : Assembly
        The grains where the run stopped.
    simulation : Simulation
        The engine, for further steps or :func:`pack_stats`.
    settled : bool
        Whether the stop criteria were met.
    log : list of dict
        One record per check interval (energies, contacts, ratios, grains still
        moving).
    stats : PackStats
        :func:`pack_stats` of the final state, with ``settled`` and ``seed``.
    motion : GrainMotion
        The per-grain stop test at the last check; ``motion.describe()`` names
        the grains still moving when the run did not settle.
    """

    assembly: Assembly
    simulation: Simulation
    settled: bool
    log: list = field(default_factory=list)
    stats: PackStats | None = None
    motion: GrainMotion | None = None


def _log_line(sim, cfg, v_ref, ke_ref, wall_s, previous_height, interval):
    pc = sim.pair_contacts()
    wc = sim.wall_contacts()
    e = sim.energy(pc, wc)
    mo = grain_motion(sim, v_ref, cfg.speed_ratio, previous_height, interval, pc, wc)
    ratio = pc["overlap"] / np.minimum(sim.prad[pc["i"]], sim.prad[pc["j"]])
    line = dict(step=int(sim.step), time=float(sim.t), dt=float(sim.dt), wall_seconds=float(wall_s),
                kinetic=e["kinetic"], elastic=e["elastic"], potential=e["potential"],
                kinetic_ratio=e["kinetic"] / ke_ref if ke_ref > 0 else 0.0,
                contacts=int(len(pc["i"]) + len(wc["pebble"])),
                unbalanced_ratio=float(sim.unbalanced_force_ratio(pc, wc)),
                coordination_number=float(sim.coordination_number(pc=pc)),
                max_overlap_ratio=float(ratio.max()) if len(ratio) else 0.0,
                moving_grains=mo.n_moving,
                max_speed_ratio=float(np.max(mo.speed_ratio, initial=0.0, where=np.isfinite(mo.speed_ratio))))
    return line, mo


def _at_rest(line, cfg) -> bool:
    return (line["moving_grains"] == 0 and line["unbalanced_ratio"] < cfg.unbalanced_ratio
            and line["kinetic_ratio"] < cfg.kinetic_ratio)


@dataclass
class PackStats:
    """Summary of a packing state (stored as the packing's ``stats``, JSON).

    Attributes
    ----------
    n_particles, n_pebbles : int
    class_counts : dict
        Bodies per class name.
    porosity : float or None
        Of the bed interior (None when the bed is too small for the margin;
        ``porosity_note`` says why).
    bed_surface_m, porosity_margin_m : float or None
        The free surface and the margin kept from walls, floor and surface.
    coordination_number, coordination_number_no_rattlers : float
    unbalanced_ratio, max_overlap_ratio : float
    lost_particles : int
        Grains that left the box through a wall.
    simulated_time_s, dt_s : float
    steps, seconds, particle_steps_per_second : optional
        The run's cost.
    stokes_number, terminal_velocity_m_s : float, optional
        Of the grains, when settling through a fluid.
    settled : bool, optional
        Whether the stop criteria were met (pluviations).
    moving_grains : int, optional
        Grains not at rest on the bed at the last check (pluviations,
        :func:`grain_motion`).
    seed : int, optional
    """

    n_particles: int
    n_pebbles: int
    class_counts: dict
    porosity: float | None
    coordination_number: float
    coordination_number_no_rattlers: float
    unbalanced_ratio: float
    max_overlap_ratio: float
    lost_particles: int
    simulated_time_s: float
    dt_s: float
    bed_surface_m: float | None = None
    porosity_margin_m: float | None = None
    porosity_note: str | None = None
    steps: int | None = None
    seconds: float | None = None
    particle_steps_per_second: float | None = None
    stokes_number: float | None = None
    terminal_velocity_m_s: float | None = None
    settled: bool | None = None
    moving_grains: int | None = None
    seed: int | None = None

    def to_dict(self) -> dict:
        """The statistics as plain values (JSON); unset optional fields are left out.

        Returns
        -------
        dict
        """
        return {k: v for k, v in asdict(self).items() if v is not None or k == "porosity"}


def pack_stats(sim: Simulation, cfg: PackConfig | None = None, seconds=None, steps=None) -> PackStats:
    """Summary of a packing state.

    Parameters
    ----------
    sim : Simulation
        The engine (its current state).
    cfg : PackConfig, optional
        With it, the porosity is measured from the floor at z = 0 and the
        Stokes number and terminal velocity of the grains are added.
    seconds : float, optional
        Wall time of the run.
    steps : int, optional
        Steps of the run.

    Returns
    -------
    PackStats
    """
    asm = sim.assembly
    lo, hi = sim.lo.copy(), sim.hi.copy()
    lo[2] = 0.0 if cfg is not None else lo[2]
    names = list(sim.class_names)
    counts = np.bincount(asm.shape_class, minlength=len(names))
    bed = {}
    try:
        bm = measure_bed(asm.spheres_xyzr(), lo, hi, tuple(sim.periodic))
        bed = dict(porosity=bm.porosity, bed_surface_m=bm.surface, porosity_margin_m=bm.margin)
    except ValueError as e:
        bed = dict(porosity=None, porosity_note=str(e))
    pc = sim.pair_contacts()
    max_ov = float((pc["overlap"] / np.minimum(sim.prad[pc["i"]], sim.prad[pc["j"]])).max()) \
        if len(pc["i"]) else 0.0
    inside = _inside_box(sim, lo[2])          # the others left the box through a wall
    st = PackStats(n_particles=int(sim.n_bodies), n_pebbles=int(len(sim.prad)),
                   class_counts={n: int(c) for n, c in zip(names, counts)},
                   coordination_number=float(sim.coordination_number()),
                   coordination_number_no_rattlers=float(sim.coordination_number(exclude_rattlers=True)),
                   unbalanced_ratio=float(sim.unbalanced_force_ratio()), max_overlap_ratio=max_ov,
                   lost_particles=int((~inside).sum()), simulated_time_s=float(sim.t),
                   dt_s=float(sim.dt), **bed)
    if steps is not None:
        st.steps = int(steps)
    if seconds is not None:
        st.seconds = float(seconds)
        if steps:
            st.particle_steps_per_second = float(sim.n_bodies * steps / max(seconds, 1e-12))
    if cfg is not None and cfg.fluid is not None:
        d = sim.drag_d
        v = reference_speeds(sim, cfg)
        tau = sim.mass / (3 * np.pi * cfg.fluid.viscosity * d)
        st.stokes_number = float(np.max(tau * v / d))
        st.terminal_velocity_m_s = float(np.mean(v))
    return st


def packing_stats(pk) -> PackStats:
    """:func:`pack_stats` of a stored packing (counts, bed porosity, coordination).

    Parameters
    ----------
    pk : Packing
        As read by :func:`voxperm.dem.packing.read_packing`.

    Returns
    -------
    PackStats
        Without a run's cost.
    """
    sim = Simulation(pk.assembly, pk.walls, lo=pk.lo, hi=pk.hi, periodic=pk.periodic,
                     settings=Settings())
    return pack_stats(sim)


def pluviate(cfg: PackConfig, progress: bool = True, checkpoint=None, resume: bool = False,
             on_checkpoint=None) -> PluviationResult:
    """Run a pluviation to rest.

    Parameters
    ----------
    cfg : PackConfig
        The configuration (:func:`~voxperm.dem.config.load_config`).
    progress : bool
        Show progress (a bar on a terminal, a line every 30 s elsewhere: :func:`voxperm.progress.progress_bar`).
    checkpoint : str or Path, optional
        Checkpoint file (HDF5), written every ``cfg.checkpoint_interval`` wall
        seconds at a check boundary, and with the last state when the run stops
        at ``cfg.max_time`` unsettled (a rerun with a larger ``max_time`` and
        ``resume`` goes on from there); None: no checkpoints.
    resume : bool
        Continue from ``checkpoint`` if it exists (bit for bit the same as an
        uninterrupted run).
    on_checkpoint : callable, optional
        Called as ``f(sim, log)`` after each checkpoint.

    Returns
    -------
    PluviationResult
        ``settled`` is False when ``cfg.max_time`` came first.

    Examples
    --------
    >>> from voxperm.dem.config import load_config
    >>> cfg = load_config().with_overrides(n_particles=60, max_time=0.02)
    >>> res = pluviate(cfg, progress=False)
    >>> res.stats.n_particles, res.stats.lost_particles
    (60, 0)
    """
    from .packing import read_checkpoint, write_checkpoint

    log: list = []
    sim = None
    wall0 = 0.0
    z_prev, t_prev = None, 0.0
    if resume and checkpoint is not None:
        ck = read_checkpoint(checkpoint, cfg)
        if ck is not None:
            asm, zone_top, state, log, wall0 = ck
            sim = make_simulation(cfg, asm, zone_top)
            sim.set_state(state)
            if "check_height" in state:           # the per-grain stop test's last heights
                z_prev, t_prev = np.array(state["check_height"]), float(state["check_time"])
    if sim is None:
        asm, zone_top = release_assembly(cfg)
        sim = make_simulation(cfg, asm, zone_top)
    v_ref = reference_speeds(sim, cfg)
    ke_ref = _reference_ke(sim, v_ref)
    motion = None
    bar = None
    if progress:
        bar = progress_bar(total=float(cfg.max_time), unit="s simulated (at most)", desc="pluviation",
                           fmt="{:.3g}",
                           bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated at most [{elapsed}{postfix}]")
        bar.update(sim.t)
    t_start = time.perf_counter()
    last_ck = t_start
    settled = False
    def stop_state():             # the per-grain stop test's last heights, for a resume
        return None if z_prev is None else dict(check_height=z_prev, check_time=t_prev)

    try:
        while sim.t < cfg.max_time:
            t0 = sim.t
            sim.run(cfg.check_interval)
            line, motion = _log_line(sim, cfg, v_ref, ke_ref, wall0 + time.perf_counter() - t_start,
                                     z_prev, sim.t - t_prev)
            z_prev, t_prev = motion.height, sim.t
            log.append(line)
            if bar is not None:
                bar.update(min(sim.t, cfg.max_time) - min(t0, cfg.max_time))
                bar.set_postfix(ub=f"{line['unbalanced_ratio']:.2g}", ke=f"{line['kinetic_ratio']:.2g}",
                                moving=line["moving_grains"], Z=f"{line['coordination_number']:.2f}")
            if _at_rest(line, cfg):
                settled = True
                break
            now = time.perf_counter()
            if checkpoint is not None and now - last_ck >= cfg.checkpoint_interval:
                write_checkpoint(checkpoint, cfg, sim, log, wall0 + now - t_start, extra=stop_state())
                last_ck = now
                if on_checkpoint is not None:
                    on_checkpoint(sim, log)
    finally:
        if bar is not None:
            bar.close()
    seconds = wall0 + time.perf_counter() - t_start
    if checkpoint is not None and not settled:
        write_checkpoint(checkpoint, cfg, sim, log, seconds, extra=stop_state())
    if motion is None:
        motion = grain_motion(sim, v_ref, cfg.speed_ratio, z_prev, sim.t - t_prev)
    stats = pack_stats(sim, cfg, seconds=seconds, steps=sim.step)
    stats.settled = settled
    stats.seed = cfg.seed
    stats.moving_grains = motion.n_moving
    return PluviationResult(sim.assembly, sim, settled, log, stats, motion)


def checkpoint_path(out) -> Path:
    """The checkpoint of the pluviation that writes the bed ``out``: ``NAME.ckpt.h5`` beside it.

    Parameters
    ----------
    out : str or Path
        The bed's file.

    Returns
    -------
    Path

    Examples
    --------
    >>> checkpoint_path("runs/bed.h5").as_posix()
    'runs/bed.ckpt.h5'
    """
    out = Path(out)
    return out.with_name(out.stem + ".ckpt.h5")


def pluviate_to_file(cfg: PackConfig, out, *, progress: bool = True, resume: bool = True,
                     rerun_hint: str = "raise [stop] max_time and rerun") -> PluviationResult:
    """Pluviate to rest and write the bed to ``out``, checkpointing beside it.

    The run checkpoints to :func:`checkpoint_path` (``NAME.ckpt.h5``) every
    ``cfg.checkpoint_interval`` wall seconds; with ``resume`` a rerun goes on from
    there, bit for bit as if it had not stopped.  Once the bed is written (HDF5, by
    :func:`~voxperm.dem.packing.write_packing`: temporary file and rename) the
    checkpoint is removed.  A bed that does not settle within ``cfg.max_time`` is not
    written; its last state stays in the checkpoint.

    Parameters
    ----------
    cfg : PackConfig
    out : str or Path
        The bed's file (``.h5``).
    progress : bool
        Show progress (:func:`voxperm.progress.progress_bar`).
    resume : bool
        Go on from an existing checkpoint.
    rerun_hint : str
        How the caller's user raises the time limit (ends the error message).

    Returns
    -------
    PluviationResult

    Raises
    ------
    NotSettledError
        When ``cfg.max_time`` came first (exit code 4).
    """
    from .packing import write_packing

    out = Path(out)
    ckpt = checkpoint_path(out)
    res = pluviate(cfg, progress=progress, checkpoint=ckpt, resume=resume)
    if not res.settled:
        raise NotSettledError(
            f"the pluviation of {out.name} did not settle within [stop] max_time = {cfg.max_time:g} s "
            f"simulated (unbalanced ratio {res.stats.unbalanced_ratio:.3g}; {res.motion.describe(limit=3)}); "
            f"its last state is in {ckpt}: {rerun_hint} (it continues from the checkpoint)")
    s = res.simulation
    write_packing(out, res.assembly, s.lo, s.hi, s.periodic, s.walls, cfg.to_dict(), res.stats, res.log,
                  seed=cfg.seed)
    ckpt.unlink(missing_ok=True)
    return res

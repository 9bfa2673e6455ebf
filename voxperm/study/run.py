"""The study pipeline: pluviation -> compaction -> images -> Stokes solves -> analysis.

Every intermediate lands in the study folder, and every step is skipped when
its output is already there, so a rerun (``--resume``) only computes what is
missing::

    DIR/packing.h5                 the pluviated bed (or a copy of [study] packing)
    DIR/stages.h5                  compaction stages (/stages/NNN), voxperm compact's file
    DIR/stages.json                the stage records
    DIR/images/stage_NNN.h5        the cube of each stage, following the material
                                   (:func:`material_centres`; + .json: porosities)
    DIR/solves/stage_NNN_A.json    FD permeability of stage NNN along axis A
    DIR/failures.json              the tasks that failed and why (when any did)
    DIR/summary.json, report.md, fig_*.png

The per-stage rasterisations and the (stage, axis) solves are independent
tasks.  They run on Dask (:func:`run_tasks`): an embedded
``LocalCluster`` sized to the machine by default, or the cluster at
``scheduler``; ``workers=0`` runs them in this process, one after the other.
Each solve sets the solver's thread count to ``solve_threads`` (default 1),
so a serial run and a Dask run give the same numbers bit for bit.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from ..errors import InputError, MissingDependencyError
from ..progress import progress_bar
from ..io.images import write_json

__all__ = ["run_study", "task_image", "task_solve", "run_tasks", "material_centres"]


def task_image(stages_file, stage, out, params: dict) -> str:
    """Rasterise the central cube of one stage (a task of the study).

    Parameters
    ----------
    stages_file : str
        The compaction's stage file.
    stage : int
        Stage index.
    out : str
        Image file to write (its summary goes to the same name with ``.json``).
    params : dict
        Keyword arguments of :func:`voxperm.raster.sample.image_packing`.

    Returns
    -------
    str
        ``out``.
    """
    out = Path(out)
    if out.exists() and out.with_suffix(".json").exists():
        return str(out)
    from ..raster.sample import image_packing, write_raster

    pim = image_packing(stages_file, stage=stage, **params)
    write_raster(out, pim)
    s = pim.summary()
    write_json(out.with_suffix(".json"), {k: s[k] for k in ("shape", "voxel_size_m", "box_lo_m",
                                                              "box_hi_m", "porosity_image",
                                                              "porosity_geometric", "seconds")
                                           if k in s})
    return str(out)


def task_solve(image, axis, out, params: dict, threads: int = 1, pnm: bool = False) -> str:
    """FD (and optionally PNM) permeability of an image along one axis (a task of the study).

    Parameters
    ----------
    image : str
        Image file.
    axis : str
        Flow axis.
    out : str
        JSON file to write.
    params : dict
        Keyword arguments of :func:`voxperm.stokes.permeability`; with
        ``backend='petsc'`` the solve is an MPI job of ``mpi_ranks`` ranks started
        by ``mpi_launcher`` (:func:`voxperm.stokes.mpi_job.run_mpi_solve`).
    threads : int
        numba threads of the solve (1 in Dask workers, so results do not depend
        on the scheduling).
    pnm : bool
        Also the pore-network estimate.

    Returns
    -------
    str
        ``out``.
    """
    out = Path(out)
    if out.exists():
        return str(out)
    import numba

    from ..io import read_image
    from ..stokes import permeability

    params = dict(params)
    mpi = {k: params.pop(k) for k in ("mpi_ranks", "mpi_launcher") if k in params}
    if params.get("backend") == "petsc":        # one MPI job per solve
        from ..stokes.mpi_job import DEFAULT_LAUNCHER, run_mpi_solve

        params.pop("backend")
        t = time.perf_counter()
        d = run_mpi_solve(image, axis, ranks=mpi.get("mpi_ranks", 1),
                          launcher=mpi.get("mpi_launcher", DEFAULT_LAUNCHER), **params)
        d["wall_seconds"] = time.perf_counter() - t
        im = read_image(image) if pnm else None
    else:
        im = read_image(image)
        old = numba.get_num_threads()
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
        try:
            t = time.perf_counter()
            res = permeability(im.pore, im.voxel_size, axis=axis, **params)
            d = res.to_dict()
            d["wall_seconds"] = time.perf_counter() - t
        finally:
            numba.set_num_threads(old)
    if pnm:
        from ..pnm import pnm_permeability
        d["pnm"] = pnm_permeability(im.pore, im.voxel_size, axis,
                                    viscosity=params.get("viscosity", 1e-3)).to_dict()["axes"][axis]
    d["image"] = str(image)
    write_json(out, d)
    return str(out)


def material_centres(stages_file, n_stages, edge) -> list:
    """Centre of the imaged cube at each stage, following the material.

    Stage 0's cube is centred in the sample (between the walls, the floor and
    the free surface).  At later stages it moves down with the grains it held
    at stage 0: its x, y stay, and its z shifts by their mean vertical
    displacement.  The same grains are imaged at every stress, which
    re-centring on the shrinking sample would not do (the top wall rests on
    the highest grains, not on the mean surface, so the centre jumps up at the
    first stage and the cube takes in looser material).

    Parameters
    ----------
    stages_file : str or Path
        The compaction's stage file.
    n_stages : int
        Number of stages.
    edge : float
        Cube edge (m).

    Returns
    -------
    list of ndarray
        One centre (m) per stage.
    """
    from ..raster.grains import read_grains, sample_box

    g0 = read_grains(stages_file, stage=0)
    lo, hi, _ = sample_box(g0)
    c0 = 0.5 * (lo + hi)
    inside = np.all(np.abs(g0.centre - c0) <= 0.5 * float(edge), axis=1)
    centres = [c0.tolist()]
    for i in range(1, n_stages):
        gi = read_grains(stages_file, stage=i)
        dz = float(np.mean(gi.centre[inside, 2] - g0.centre[inside, 2])) if inside.any() else 0.0
        centres.append([float(c0[0]), float(c0[1]), float(c0[2] + dz)])
    return centres


def run_tasks(jobs, scheduler=None, workers=None, progress=None):
    """Run ``jobs``, a list of ``(key, fn, args, deps)``: ``fn(*args)`` runs
    after the jobs named in ``deps``.  Returns ``(results, failures)``, dicts by
    key; a failed job's dependants are not run and are reported as failed.

    ``workers=0`` runs in this process; otherwise Dask (an embedded
    ``LocalCluster`` with ``workers`` single-threaded workers, default the CPU
    count, or the cluster at ``scheduler``).

    Parameters
    ----------
    jobs : list of tuple
        ``(key, fn, args, deps)``.
    scheduler : str, optional
        Address of a Dask scheduler.
    workers : int, optional
        Workers of the embedded cluster; 0 runs in this process.
    progress : callable, optional
        Called with each finished key.

    Returns
    -------
    results : dict
        Key -> return value.
    failures : dict
        Key -> the reason (text).

    Raises
    ------
    MissingDependencyError
        When Dask is needed but not installed.
    """
    results, failures = {}, {}
    if workers == 0 and scheduler is None:
        for key, fn, args, deps in jobs:
            bad = [d for d in deps if d in failures]
            if bad:
                failures[key] = f"skipped: {bad[0]} failed"
                continue
            try:
                results[key] = fn(*args)
            except Exception as e:
                failures[key] = f"{e.__class__.__name__}: {e}"
            if progress:
                progress(key)
        return results, failures
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise MissingDependencyError('Dask is needed for parallel studies: pip install -e ".[study]" '
                          "(or pass `workers` 0 to run the tasks one by one)") from None
    cluster = None
    if scheduler is None:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futs = {}
        for key, fn, args, deps in jobs:
            dep_futs = [futs[d] for d in deps if d in futs]
            futs[key] = client.submit(_after, fn, args, dep_futs, key=key, pure=False, retries=2)
        for fut in as_completed(list(futs.values())):
            key = fut.key
            try:
                results[key] = fut.result()
            except Exception as e:
                failures[key] = f"{e.__class__.__name__}: {e}"
            if progress:
                progress(key)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results, failures


def _after(fn, args, _deps):
    """Run ``fn(*args)``; ``_deps`` (results of earlier tasks) only order it."""
    return fn(*args)


# -- the pipeline --------------------------------------------------------------------------
def _stage_name(i):
    return f"{i:03d}"


def run_study(cfg, out_dir, *, resume: bool = False, scheduler=None, workers=None,
              progress: bool = True, log=print) -> dict:
    """Run a study into a folder: pluviation, compaction, images, solves, analysis.

    Every intermediate goes to ``out_dir`` (``packing.h5``, ``stages.h5``,
    ``images/``, ``solves/``, ``summary.json``, ``report.md``, figures), and a
    step whose output is there is skipped, so a resumed study computes only what
    is missing.

    Parameters
    ----------
    cfg : StudyConfig
        From :func:`~voxperm.study.config.load_study`.
    out_dir : str or Path
        The study folder.
    resume : bool
        Continue a study in ``out_dir`` (made with the same config).
    scheduler : str, optional
        Dask scheduler address; default an embedded ``LocalCluster``.
    workers : int, optional
        Workers of that cluster (default the CPU count; 0: no Dask).
    progress : bool
        Show progress bars.
    log : callable
        Called with a line of text per step.

    Returns
    -------
    StudySummary
        Also written to DIR/summary.json.

    Raises
    ------
    InputError
        When ``out_dir`` holds a study of another config, or any study
        without ``resume``.
    NotSettledError
        When the pluviation does not settle within its ``max_time``.

    Examples
    --------
    >>> from voxperm.study import load_study, run_study
    >>> cfg = load_study("examples/paper_homogeneous.toml", quick=True)   # doctest: +SKIP
    >>> summary = run_study(cfg, "study_quick", workers=0)                # doctest: +SKIP
    >>> [round(s.ai, 2) for s in summary.stages]                          # doctest: +SKIP
    """
    from .report import analyse, write_report

    out = Path(out_dir)
    for d in (out, out / "images", out / "solves"):
        d.mkdir(parents=True, exist_ok=True)
    _claim_folder(out, cfg, resume)
    times = {}
    t = time.perf_counter()
    pack_path = _packing_step(out, cfg, progress, log)
    times["pluviation_s"] = time.perf_counter() - t
    t = time.perf_counter()
    stages_path, records = _compaction_step(out, cfg, pack_path, progress)
    times["compaction_s"] = time.perf_counter() - t
    log(f"compaction: {len(records)} stages, {times['compaction_s']:.0f} s")
    t = time.perf_counter()
    failures = _task_step(out, cfg, stages_path, len(records), scheduler, workers, progress, log)
    times["tasks_s"] = time.perf_counter() - t
    t = time.perf_counter()
    summary = analyse(cfg, out, records)
    summary.times_s = times
    summary.failed_tasks = failures
    write_report(cfg, out, summary)
    times["analysis_s"] = time.perf_counter() - t
    write_json(out / "summary.json", summary.to_dict())
    return summary


def _study_defaults():
    """The defaults of the [study] keys, in their JSON form."""
    from dataclasses import MISSING, fields

    from .config import StudyConfig
    return json.loads(json.dumps({f.name: f.default for f in fields(StudyConfig)
                                  if f.default is not MISSING}, default=float))


def _claim_folder(out, cfg, resume):
    """Refuse a folder that holds another study (or any study without ``resume``)."""
    from ..dem.config import with_later_defaults

    cfg_json = out / "study.json"
    if cfg_json.exists() and resume:
        old = json.loads(cfg_json.read_text())
        mine = json.loads(json.dumps(cfg.to_dict(), default=float))
        theirs = old.get("config") or {}
        # [study] keys added after that study was made count as their default
        theirs = {**{k: v for k, v in _study_defaults().items() if k in mine}, **theirs}
        if isinstance(theirs.get("pack"), dict):
            theirs["pack"] = with_later_defaults(theirs["pack"])
        theirs.pop("notes", None)   # notes go to the report only: they change no result
        mine.pop("notes", None)
        if not (out / "packing.h5").exists():
            # an unfinished pluviation may go on with other stop criteria (a longer max_time)
            for c in (theirs, mine):
                if isinstance(c.get("pack"), dict):
                    c["pack"] = {k: v for k, v in c["pack"].items() if k != "stop"}
        if theirs != mine:
            raise InputError(f"{out} holds a study made with another config: use another `out_dir` "
                             "or drop `resume` to start over")
    elif cfg_json.exists() and not resume:
        raise InputError(f"{out} already holds a study: pass `resume` to continue it or choose "
                         "another `out_dir`")
    write_json(cfg_json, dict(config=cfg.to_dict()))


def _packing_step(out, cfg, progress, log):
    """DIR/packing.h5: the config's packing copied, or a pluviation run (skipped if there)."""
    from ..dem.packing import read_packing, write_packing
    from ..dem.pluviation import pluviate_to_file

    pack_path = out / "packing.h5"
    if pack_path.exists():
        return pack_path
    t = time.perf_counter()
    if cfg.packing:
        pk = read_packing(cfg.packing)
        write_packing(pack_path, pk.assembly, pk.lo, pk.hi, pk.periodic, pk.walls, pk.config,
                      pk.stats, pk.log)
        log(f"packing: copied {cfg.packing}")
        return pack_path
    # a long pluviation checkpoints (every [stop] checkpoint_interval wall seconds) and a
    # rerun continues from the checkpoint, bit for bit as if it had not stopped
    res = pluviate_to_file(cfg.pack, pack_path, progress=progress, resume=True,
                           rerun_hint="raise [stop] max_time in the config and rerun with `resume`")
    log(f"pluviation: {cfg.pack.n_particles} grains, settled={res.settled}, "
        f"{time.perf_counter() - t:.0f} s")
    return pack_path


def _compaction_step(out, cfg, pack_path, progress):
    """DIR/stages.h5 and stages.json (finished stages are kept)."""
    from ..dem.compaction import compact

    stages_path = out / "stages.h5"
    ccfg = cfg.compaction_config()
    records = compact(str(pack_path), ccfg, str(stages_path), resume=stages_path.exists(),
                      progress=progress)
    write_json(out / "stages.json", [r.to_dict() for r in records])
    return stages_path, records


def _jobs(out, cfg, stages_path, n_stages):
    """One image task per stage, one solve task per (stage, axis) after it."""
    img_params = dict(cube=cfg.cube, margin=cfg.margin, voxel_size=cfg.voxel_size,
                      voxels_per_diameter=cfg.voxels_per_diameter, draw=cfg.draw)
    solve_params = dict(rtol=cfg.rtol, viscosity=cfg.viscosity)
    if cfg.backend == "petsc":
        solve_params.update(backend="petsc", mpi_ranks=cfg.mpi_ranks, mpi_launcher=cfg.mpi_launcher)
    centres = material_centres(stages_path, n_stages, cfg.cube)
    jobs = []
    for i in range(n_stages):
        img = out / "images" / f"stage_{_stage_name(i)}.h5"
        ikey = f"image-{_stage_name(i)}"
        params = dict(img_params, center=centres[i])
        jobs.append((ikey, task_image, (str(stages_path), i, str(img), params), []))
        for a in cfg.axes:
            sj = out / "solves" / f"stage_{_stage_name(i)}_{a}.json"
            jobs.append((f"solve-{_stage_name(i)}-{a}", task_solve,
                         (str(img), a, str(sj), solve_params, cfg.solve_threads, cfg.pnm), [ikey]))
    return jobs


def _task_step(out, cfg, stages_path, n_stages, scheduler, workers, progress, log):
    """Run the image and solve tasks not done yet; failures go to DIR/failures.json."""
    jobs = _jobs(out, cfg, stages_path, n_stages)
    todo = [j for j in jobs if not _done(j)]
    log(f"tasks: {len(jobs)} ({len(jobs) - len(todo)} already done)")
    bar = None
    if progress and todo:
        bar = progress_bar(total=len(todo), unit="task", desc="images and solves")
    try:
        _, failures = run_tasks(todo, scheduler=scheduler, workers=workers,
                                progress=(lambda k: bar.update(1)) if bar else None)
    finally:
        if bar:
            bar.close()
    if failures:
        write_json(out / "failures.json", failures)
        for k, why in failures.items():
            log(f"task {k} failed: {why}")
    elif (out / "failures.json").exists():
        (out / "failures.json").unlink()
    return failures


def _done(job):
    key, fn, args, _ = job
    if fn is task_image:
        p = Path(args[2])
        return p.exists() and p.with_suffix(".json").exists()
    return Path(args[2]).exists()


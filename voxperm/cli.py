"""Command-line interface: ``voxperm solve``, ``info``, ``pack``, ``compact``,
``rasterize``, ``solve-packing``, ``pnm``, ``compare`` and ``study``.

Exit codes: 0 success (a non-percolating image is a success with k = 0),
2 bad input or usage, 3 numerical failure (the solver did not converge, the DEM
integration blew up), 4 a pluviation did not settle within its time limit.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from .units import MILLIDARCY_M2

__all__ = ["main"]


def _add_read_options(p):
    g = p.add_argument_group("reading the image")
    g.add_argument("--dataset", help="HDF5 dataset name (default: image)")
    g.add_argument("--voxel-size", help="voxel edge in metres, one value or x,y,z "
                   "(overrides the file's; required when the file has none)")
    g.add_argument("--pore-value", type=float, help="label of pore voxels in a binary image (default 1)")
    g.add_argument("--threshold", type=float, help="grey threshold for grey CT images")
    g.add_argument("--pore", choices=("below", "above"), default="below",
                   help="with --threshold: pore is value < T (below) or value >= T (above)")
    g.add_argument("--shape", help="NX,NY,NZ of a .raw file")
    g.add_argument("--dtype", help="dtype of a .raw file, e.g. uint8")
    g.add_argument("--order", choices=("F", "C"), default="F",
                   help=".raw byte order: F = x fastest (default), C = z fastest")


def _read(args):
    from .io import read_image

    pv = args.pore_value
    if pv is not None and float(pv).is_integer():
        pv = int(pv)
    return read_image(args.image, dataset=args.dataset, voxel_size=args.voxel_size,
                      pore_value=pv, threshold=args.threshold, pore=args.pore,
                      shape=args.shape, dtype=args.dtype, order=args.order)


def _write_json(path, data):
    from .io.images import atomic_path

    tmp = atomic_path(path)
    try:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=2, default=float)
            f.write("\n")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _print_table(res, im, out):
    vs = res.voxel_size_m
    vtxt = f"{vs[0]:.4g} m" if len(set(vs)) == 1 else "x".join(f"{v:.4g}" for v in vs) + " m"
    print(f"image {im.source}  shape {'x'.join(map(str, res.shape))}  voxel {vtxt}  "
          f"porosity {res.porosity:.4f}  bc {res.bc}  fluid {res.fluid}", file=out)
    refine = any("k_extrapolated_m2" in r.extra for r in res.axes.values())
    head = (f"{'axis':4} {'perc':>4} {'phi_conn':>8} {'k (mD)':>12} {'k (m2)':>11} {'iters':>5} "
            f"{'residual':>8} {'dofs':>9} {'time s':>7}")
    if refine:
        head += f" {'k_extrap (mD)':>13} {'err est':>7} {'order':>5}"
    print(head, file=out)
    for name, r in res.axes.items():
        line = (f"{name:4} {'yes' if r.percolates else 'no':>4} {r.connected_porosity:8.4f} "
                f"{r.k_mD:12.5g} {r.k_m2:11.4e} {r.iterations:5d} {r.relative_residual:8.1e} "
                f"{r.dofs:9d} {r.seconds:7.2f}")
        if refine and "k_extrapolated_m2" in r.extra:
            e = r.extra
            line += (f" {e['k_extrapolated_mD']:13.5g} {e['error_estimate']:7.2%} "
                     f"{e['richardson_order']:5.2f}")
        print(line, file=out)
    for name, r in res.axes.items():
        if r.message:
            print(r.message, file=out)
    if res.tensor_m2 is not None:
        print("permeability tensor (mD), rows = flux, columns = forcing:", file=out)
        for row in res.tensor_m2:
            print("  " + "  ".join(f"{v / MILLIDARCY_M2:12.5g}" for v in row), file=out)
    print(f"peak memory {res.peak_memory_mb:.0f} MB", file=out)


def _fingerprint(im, args) -> str:
    """Identifies an image and the solve settings, so --resume only reuses matching axes."""
    import hashlib

    h = hashlib.sha256(np.packbits(im.pore).tobytes())
    h.update(repr((im.shape, im.voxel_size, args.bc, args.fluid, args.p_in, args.p_out,
                   args.viscosity, args.density, args.rtol, args.schur, args.wall,
                   args.refine)).encode())
    return h.hexdigest()[:16]


def _axis_from_dict(name, d):
    from dataclasses import fields

    from .stokes import AxisResult

    known = {f.name for f in fields(AxisResult)} - {"axis", "extra"}
    return AxisResult(axis=name, **{k: v for k, v in d.items() if k in known},
                      extra={k: v for k, v in d.items() if k not in known})


def cmd_solve(args):
    from .stokes import permeability, refine_study

    im = _read(args)
    axes = ["x", "y", "z"] if args.axis == "all" else [args.axis]
    kw = dict(bc=args.bc, viscosity=args.viscosity, fluid=args.fluid,
              p_in=args.p_in, p_out=args.p_out, density=args.density, rtol=args.rtol,
              maxiter=args.maxiter, schur=args.schur, wall=args.wall,
              progress=not args.quiet)
    if args.refine and args.refine > 1 and args.fields:
        raise ValueError("--fields cannot be combined with --refine: solve once to write fields")
    if args.resume and not args.json:
        raise ValueError("--resume needs --json OUT (the checkpoint of finished axes)")
    fp = _fingerprint(im, args)
    done = {}
    if args.resume and Path(args.json).exists():
        try:
            old = json.loads(Path(args.json).read_text())
        except (OSError, ValueError):
            old = {}
        if old.get("fingerprint") == fp:
            done = {a: _axis_from_dict(a, d) for a, d in old.get("axes", {}).items() if a in axes}
            if done:
                print(f"resuming: axes {', '.join(done)} already solved in {args.json}")
        elif old:
            print(f"--resume: {args.json} was made from another image or other settings; "
                  "solving everything again")
    res, fields = None, {}
    for a in axes:
        if a in done:
            continue
        if args.refine and args.refine > 1:
            results, _ = refine_study(im.pore, im.voxel_size, axis=a, levels=args.refine, **kw)
            r = results[0]  # the image as given, with the extrapolation attached
            fine = results[-1].axes[a].extra
            r.axes[a].extra.update({k: v for k, v in fine.items()
                                    if k.startswith(("k_extrapolated", "error_estimate",
                                                     "richardson", "levels_"))})
            r.peak_memory_mb = max(x.peak_memory_mb for x in results)
        else:
            r = permeability(im.pore, im.voxel_size, axis=a, return_fields=bool(args.fields), **kw)
            fields.update(r.fields or {})
        if res is None:
            res = r
        else:
            res.axes.update(r.axes)
            res.peak_memory_mb = max(res.peak_memory_mb, r.peak_memory_mb)
        if args.json:  # checkpoint after every axis
            _write_json(args.json, _solve_dict(res, done, axes, im, fp))
    if res is None:  # everything came from the checkpoint
        from .stokes.permeability import PermeabilityResult, peak_memory_mb

        res = PermeabilityResult(shape=im.shape, voxel_size_m=im.voxel_size, porosity=im.porosity,
                                 bc=args.bc, axes={}, peak_memory_mb=peak_memory_mb(),
                                 fluid=args.fluid, viscosity_pa_s=args.viscosity,
                                 p_in_pa=args.p_in, p_out_pa=args.p_out)
    res.axes = {a: (done[a] if a in done else res.axes[a]) for a in axes}
    if args.bc == "periodic" and len(axes) == 3:
        cols = [res.axes[a].extra.get("tensor_column_m2") for a in axes]
        if all(c is not None for c in cols):
            res.tensor_m2 = np.array(cols).T.tolist()
    _print_table(res, im, sys.stdout)
    if args.json:
        _write_json(args.json, _solve_dict(res, {}, axes, im, fp))
    if args.fields and fields:
        from .io import write_fields

        for p in write_fields(args.fields, im.pore, im.voxel_size, fields, im.origin):
            print(f"fields written to {p}")
    return 0


def _solve_dict(res, done, axes, im, fp):
    merged = {**done, **res.axes}
    data = replace(res, axes={a: merged[a] for a in axes if a in merged}).to_dict()
    data["source"] = im.source
    data["fingerprint"] = fp
    return data


def _is_packing(path) -> bool:
    path = Path(path)
    if path.suffix.lower() not in (".h5", ".hdf5") or not path.is_file():
        return False
    import h5py
    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("format") == "voxperm-packing" or "stages" in f
    except OSError:
        return False


def cmd_pack(args):
    from .dem import BlowUpError
    from .dem.config import load_config
    from .dem.pluviation import pluviate
    from .dem.packing import write_csv, write_packing

    cfg = load_config(args.config).with_overrides(
        seed=args.seed, n_particles=args.n_particles, diameter=args.diameter,
        friction=args.friction, max_time=args.max_time,
        checkpoint_interval=args.checkpoint_interval)
    out = Path(args.out)
    ckpt = out.with_name(out.name + ".ckpt")
    if not args.quiet:
        kinds = ", ".join(f"{c.name} ({c.shape}, {c.fraction:g})" for c in cfg.classes)
        print(f"pluviation of {cfg.n_particles} grains: {kinds}; seed {cfg.seed}", file=sys.stderr)
    try:
        res = pluviate(cfg, progress=not args.quiet, checkpoint=ckpt, resume=args.resume)
    except BlowUpError as e:
        print(f"voxperm: error: {e}", file=sys.stderr)
        return 3
    sim = res.simulation
    write_packing(out, res.assembly, sim.lo, sim.hi, sim.periodic, sim.walls, cfg.to_dict(),
                  res.stats, res.log, seed=cfg.seed)
    if args.csv:
        write_csv(args.csv, res.assembly)
    if args.json:
        _write_json(args.json, res.stats)
    st = res.stats
    phi = st.get("porosity")
    print(f"{st['n_particles']} grains, {st['steps']} steps in {st['seconds']:.1f} s "
          f"({st['particle_steps_per_second'] / 1e6:.2f} M particle-steps/s); porosity "
          f"{'n/a' if phi is None else f'{phi:.4f}'}, coordination {st['coordination_number']:.2f}; "
          f"wrote {out}")
    if not res.settled:
        print(f"voxperm: error: not settled within stop.max_time = {cfg.max_time:g} s simulated "
              f"(unbalanced ratio {st['unbalanced_ratio']:.3g}); the state is in {out} and the "
              f"checkpoint {ckpt}: rerun with a larger --max-time and --resume", file=sys.stderr)
        from .dem.packing import write_checkpoint
        write_checkpoint(ckpt, cfg, sim, res.log, st["seconds"])
        return 4
    if ckpt.exists():
        ckpt.unlink()
    return 0


def _stage_table(records, out):
    names = []
    for r in records:
        for k in r.get("mean_inclination_deg", {}):
            if k not in names:
                names.append(k)
    head = (f"{'target MPa':>10} {'wall MPa':>9} {'LW zz MPa':>9} {'porosity':>8} {'d phi':>7} "
            f"{'Z':>5} " + " ".join(f"{'incl ' + n[:8]:>13}" for n in names)
            + (f" {'incl all':>13}" if names else "") + f" {'steps':>7} {'s':>6}")
    print(head, file=out)
    prev = None
    for r in records:
        dphi = "" if prev is None else f"{r['porosity'] - prev:+.4f}"
        prev = r["porosity"]
        inc = " ".join(f"{r['mean_inclination_deg'].get(n, float('nan')):13.2f}" for n in names)
        if names:   # every non-spherical grain once (records from before it: blank)
            agg = r.get("mean_inclination_non_spherical_deg")
            inc += f" {agg:13.2f}" if agg is not None else f" {'':>13}"
        print(f"{r['stress_mpa']:10.3g} {r['wall_stress_mpa']:9.4f} {r['love_weber_zz_mpa']:9.4f} "
              f"{r['porosity']:8.4f} {dphi:>7} {r['coordination_number']:5.2f} {inc} "
              f"{r['steps']:7d} {r['seconds']:6.1f}", file=out)


def cmd_compact(args):
    from .dem import BlowUpError
    from .dem.compaction import CompactionConfig, compact, parse_stresses
    from .dem.packing import read_packing

    cfg = CompactionConfig(stresses_mpa=parse_stresses(args.stress_mpa),
                           youngs_modulus=args.youngs_modulus, local_damping=args.local_damping,
                           density_scaling=args.density_scaling, tolerance=args.tolerance,
                           lateral=args.lateral, max_steps_per_stage=args.max_steps)
    pk = read_packing(args.packing, stage=args.stage)
    try:
        records = compact(pk, cfg, args.out, resume=args.resume, progress=not args.quiet)
    except BlowUpError as e:
        print(f"voxperm: error: {e}", file=sys.stderr)
        return 3
    _stage_table(records, sys.stdout)
    if args.json:
        _write_json(args.json, records)
    if args.csv_dir:
        from .dem.packing import write_csv
        d = Path(args.csv_dir)
        d.mkdir(parents=True, exist_ok=True)
        for i, r in enumerate(records):
            st = read_packing(args.out, stage=i)
            write_csv(d / f"stage_{i:03d}_{r['stress_mpa']:g}MPa.csv", st.assembly)
    if args.plot:
        from .dem.plots import plot_stages
        plot_stages(records, args.plot)
    bad = [r["stress_mpa"] for r in records if r.get("converged") is False]
    if bad:
        print(f"voxperm: error: stages {bad} MPa did not reach equilibrium within --max-steps "
              f"{args.max_steps}; their state is saved in {args.out}", file=sys.stderr)
        return 4
    return 0


def cmd_info_packing(args):
    from .dem.pluviation import pack_stats
    from .dem.simulation import Settings, Simulation
    from .dem.packing import read_packing

    pk = read_packing(args.image, stage=args.stage)
    asm = pk.assembly
    sim = Simulation(asm, pk.walls, lo=pk.lo, hi=pk.hi, periodic=pk.periodic, settings=Settings())
    st = pack_stats(sim)
    print(f"packing    {pk.source}")
    print(f"bodies     {st['n_particles']} ({st['n_pebbles']} spheres/pebbles)")
    for name, c in st["class_counts"].items():
        print(f"class      {name}: {c}")
    print(f"box        {' x '.join(f'{h - l:.4g}' for l, h in zip(pk.lo, pk.hi))} m, periodic "
          f"{''.join(a for a, p in zip('xyz', pk.periodic) if p) or 'none'}")
    phi = st.get("porosity")
    print(f"porosity   {'n/a (' + st.get('porosity_note', '') + ')' if phi is None else f'{phi:.5f}'}"
          + ("" if phi is None else f" (bed interior, {st['porosity_margin_m']:.3g} m from walls and surface)"))
    print(f"coordination {st['coordination_number']:.3f} ({st['coordination_number_no_rattlers']:.3f} without rattlers)")
    out = dict(source=pk.source, **st, seed=pk.attrs.get("seed"))
    if args.json:
        _write_json(args.json, out)
    return 0


def cmd_info(args):
    from .porespace import AXES, summarize

    if _is_packing(args.image):
        return cmd_info_packing(args)
    im = _read(args)
    vs = im.voxel_size
    print(f"image      {im.source}")
    print(f"shape      {' x '.join(map(str, im.shape))} voxels ({im.pore.size} in all)")
    print(f"voxel size {vs[0]:.6g} x {vs[1]:.6g} x {vs[2]:.6g} m")
    print(f"extent     {' x '.join(f'{n * v:.4g}' for n, v in zip(im.shape, vs))} m")
    print(f"porosity   {im.porosity:.5f}")
    out = {"source": im.source, "shape": list(im.shape), "voxel_size_m": list(vs),
           "porosity": im.porosity, "bc": args.bc, "axes": {}}
    for a in AXES:
        s = summarize(im.pore, a, bc=args.bc)
        print(f"axis {a}     percolates {'yes' if s.percolates else 'no ':3}  "
              f"connected porosity {s.connected_porosity:.5f} ({args.bc})")
        out["axes"][a] = {"percolates": s.percolates, "connected_porosity": s.connected_porosity}
    if args.json:
        _write_json(args.json, out)
    return 0


def _add_raster_options(p, voxel_required=True):
    g = p.add_argument_group("grains and box")
    g.add_argument("packing", help="packing .h5 (any stage of a compaction file) or CSV grain list "
                   "(x,y,z,r or x,y,z,a,b,c[,qw,qx,qy,qz]; metres)")
    g.add_argument("--stage", help="compaction stage: index or name (default: the last)")
    g.add_argument("--voxel-size", type=float, help="voxel edge in metres")
    g.add_argument("--voxels-per-diameter", type=float,
                   help="voxels across a grain diameter (the smallest, or --size-percentile)")
    g.add_argument("--size-percentile", type=float, default=0.0,
                   help="percentile of grain diameters for --voxels-per-diameter (default 0)")
    g.add_argument("--cube", type=float, metavar="EDGE", help="cube edge (m) centred in the sample")
    g.add_argument("--center", help="cube centre x,y,z in metres (default: the sample centre)")
    g.add_argument("--margin", type=float, default=0.0,
                   help="least distance (m) from the box to walls and free surface (default 0)")
    g.add_argument("--box", help="any box x0,y0,z0,x1,y1,z1 in metres instead of --cube")
    g.add_argument("--draw", choices=("ellipsoid", "pebbles"), default="ellipsoid",
                   help="draw DEM ellipsoid clumps as their ellipsoid (default) or their pebbles")
    g.add_argument("--scale", type=float, default=1.0,
                   help="CSV lengths are multiplied by this (e.g. 1e-6 for micrometres)")


def _raster_kw(args):
    from .raster.subvolume import parse_box, parse_triple

    return dict(voxel_size=args.voxel_size, voxels_per_diameter=args.voxels_per_diameter,
                cube=args.cube, margin=args.margin,
                center=None if args.center is None else parse_triple(args.center),
                box=None if args.box is None else parse_box(args.box), stage=args.stage,
                draw=args.draw, scale=args.scale)


def cmd_rasterize(args):
    import warnings

    from .raster.sample import image_packing, write_raster

    kw = _raster_kw(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pim = image_packing(args.packing, percentile=args.size_percentile,
                            mode="partial" if args.partial else "centre", samples=args.samples,
                            geometric=not args.no_geometric, **kw)
    for w in caught:
        print(f"voxperm: warning: {w.message}", file=sys.stderr)
    write_raster(args.out, pim)
    r = pim.raster
    sm = pim.summary()
    n = sm["grains"]
    print(f"grains     {pim.grains.source}: {n['sphere']} spheres, {n['ellipsoid']} ellipsoids, "
          f"{n['clump']} clumps ({r.n_quadrics} primitives drawn)")
    print(f"box        {' x '.join(f'{(b - a) * 1e6:.4g}' for a, b in zip(pim.lo, pim.hi))} um from "
          f"({', '.join(f'{v:.4g}' for v in pim.lo)}) m" +
          ("" if not pim.clearance else "; clearance to walls/surface "
           + ", ".join(f"{k} {v * 1e6:.3g} um" for k, v in pim.clearance.items())))
    print(f"image      {'x'.join(map(str, r.pore.shape))} voxels of {r.voxel_size[0]:.4g} m, "
          f"{args.draw} drawing, {'partial volume ' + str(args.samples) + '^3' if args.partial else 'voxel centres'}, "
          f"{r.seconds:.2f} s")
    line = f"porosity   image {r.porosity:.5f}"
    if pim.geometric is not None:
        g = pim.geometric
        line += (f", geometric {g.porosity:.5f} +- {g.porosity_error:.1e}, difference "
                 f"{r.porosity - g.porosity:+.5f}")
    print(line)
    print(f"wrote {args.out}")
    if args.json:
        _write_json(args.json, sm)
    return 0


def cmd_solve_packing(args):
    from .pipeline import solve_packing

    axes = ["x", "y", "z"] if args.axis == "all" else [args.axis]
    study = solve_packing(args.packing, levels=args.refine, axis=args.axis,
                          viscosity=args.viscosity, rtol=args.rtol, progress=not args.quiet,
                          **_raster_kw(args))
    print(f"{'level':>5} {'voxel m':>10} {'shape':>14} {'porosity':>8} " +
          " ".join(f"{'k_' + a + ' (mD)':>12}" for a in axes) + f" {'time s':>7}")
    for i, (im, res) in enumerate(zip(study.images, study.results)):
        r = im.raster
        t = sum(x.seconds for x in res.axes.values()) + r.seconds
        print(f"{i:5d} {r.voxel_size[0]:10.4g} {'x'.join(map(str, r.pore.shape)):>14} "
              f"{r.porosity:8.5f} " + " ".join(f"{res.axes[a].k_mD:12.5g}" for a in axes) + f" {t:7.1f}")
    if study.estimates:
        print(f"{'extrapolated':>40} " + " ".join(
            f"{study.estimates[a].k_extrapolated / MILLIDARCY_M2:12.5g}" for a in axes))
        print(f"{'error estimate of the finest':>40} " + " ".join(
            f"{study.estimates[a].error_estimate:12.2%}" for a in axes) +
              f"  (order {', '.join(f'{study.estimates[a].order:.2f}' for a in axes)})")
    g = study.images[0].geometric
    if g is not None:
        print(f"geometric porosity of the box {g.porosity:.5f}")
    if args.json:
        _write_json(args.json, study.to_dict())
    return 0


def cmd_pnm(args):
    from .pnm import pnm_permeability

    im = _read(args)
    res = pnm_permeability(im.pore, im.voxel_size, axis=args.axis, model=args.model,
                           viscosity=args.viscosity, keep_network=bool(args.vtk or args.png))
    print(f"image {im.source}  shape {'x'.join(map(str, im.shape))}  voxel {im.voxel_size[0]:.4g} m  "
          f"porosity {im.porosity:.4f}  PNM: snow2 + OpenPNM StokesFlow ({args.model})")
    print(f"{'axis':4} {'perc':>4} {'k (mD)':>12} {'k (m2)':>11} {'pores':>7} {'throats':>7} "
          f"{'trimmed':>7} {'extract s':>9} {'flow s':>7}")
    for name, a in res.axes.items():
        print(f"{name:4} {'yes' if a.percolates else 'no':>4} {a.k_mD:12.5g} {a.k_m2:11.4e} {a.pores:7d} "
              f"{a.throats:7d} {a.trimmed_pores:7d} {a.extraction_seconds:9.2f} {a.flow_seconds:7.2f}")
        if a.message:
            print(a.message)
    if args.json:
        d = res.to_dict()
        d["source"] = im.source
        _write_json(args.json, d)
    if args.vtk or args.png:
        import tempfile

        from .pnm.export import export_vtk, render_png
        with tempfile.TemporaryDirectory() as tmp:
            prefix = args.vtk or str(Path(tmp) / "pnm")
            paths = export_vtk(prefix, im.pore, im.voxel_size, im.origin, pnm=res)
            if args.vtk:
                for p in paths:
                    print(f"wrote {p}")
            if args.png:
                render_png(args.png, im.pore, im.voxel_size, paths[-1])
                print(f"wrote {args.png}")
    return 0


def cmd_compare(args):
    from .compare import compare

    im = _read(args)
    axes = ["x", "y", "z"] if args.axis == "all" else [args.axis]
    out = []
    for a in axes:
        c = compare(im.pore, im.voxel_size, axis=a, refine=args.refine, isolate=not args.no_isolate,
                    fd_kw=dict(rtol=args.rtol, viscosity=args.viscosity),
                    pnm_kw=dict(model=args.model, viscosity=args.viscosity))
        print(c.table())
        out.append(c.to_dict())
    if args.json:
        _write_json(args.json, dict(source=im.source, comparisons=out))
    return 0


def cmd_study(args):
    from .study import load_study, run_study

    cfg = load_study(args.config, quick=args.quick)
    summary = run_study(cfg, args.out, resume=args.resume, scheduler=args.scheduler,
                        workers=args.workers, progress=not args.quiet)
    print((Path(args.out) / "report.md").read_text())
    failed = summary.get("failed_tasks") or {}
    if failed:
        print(f"voxperm: error: {len(failed)} tasks failed (see {Path(args.out) / 'failures.json'}); "
              "rerun with --resume", file=sys.stderr)
        return 3
    return 0


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(prog="voxperm", description="Directional permeability of porous "
                                "media from 3D voxel images (1 = pore).")
    p.add_argument("--version", action="version", version=f"voxperm {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("solve", help="permeability along x, y, z by the MAC Stokes solver")
    s.add_argument("image", help=".h5/.hdf5, .npy/.npz, .tif/.tiff (or folder of slices), .raw")
    _add_read_options(s)
    s.add_argument("--axis", default="z", choices=("x", "y", "z", "all"), help="flow axis (default z)")
    s.add_argument("--bc", default="walls", choices=("walls", "periodic"),
                   help="walls: pressure inlet/outlet, no-slip sides (default); periodic: body force")
    s.add_argument("--rtol", type=float, default=1e-6, help="true relative residual target (default 1e-6)")
    s.add_argument("--maxiter", type=int, default=2000, help="maximum Krylov iterations")
    s.add_argument("--refine", type=int, default=0, metavar="N",
                   help="resolution study with N levels (2: image and its 2x up-sampled copy)")
    s.add_argument("--fluid", default="liquid", choices=("liquid", "gas"),
                   help="Darcy form: liquid (eq. 7) or gas (eq. 8, P0 = 1 atm)")
    s.add_argument("--p-in", type=float, help="inlet pressure, Pa (liquid default 1, gas 1.1 atm)")
    s.add_argument("--p-out", type=float, help="outlet pressure, Pa (liquid default 0, gas 1 atm)")
    s.add_argument("--viscosity", type=float, default=1e-3, help="dynamic viscosity, Pa s (default water)")
    s.add_argument("--density", type=float, help="density for the Reynolds number, kg/m3")
    s.add_argument("--schur", default="lsc", choices=("lsc", "simple", "identity"),
                   help="pressure Schur-complement approximation (default lsc)")
    s.add_argument("--wall", default="corner", choices=("corner", "mirror"),
                   help="tangential no-slip rule at staircase corners (default corner)")
    s.add_argument("--json", help="write the result as JSON to this file")
    s.add_argument("--fields", help="write velocity and pressure to OUT.h5 or OUT.vti")
    s.add_argument("--resume", action="store_true",
                   help="reuse the axes already solved in --json OUT (written after every axis)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_solve)

    i = sub.add_parser("info", help="shape, voxel size, porosity and percolation per axis")
    i.add_argument("image")
    _add_read_options(i)
    i.add_argument("--bc", default="walls", choices=("walls", "periodic"))
    i.add_argument("--json", help="write the summary as JSON to this file")
    i.add_argument("--stage", help="for a staged packing file: stage index or name")
    i.set_defaults(func=cmd_info)

    k = sub.add_parser("pack", help="DEM pluviation of spheres and clumps into a packing (HDF5)")
    k.add_argument("config", nargs="?", help="TOML configuration (default: the paper's homogeneous "
                   "case, 5000 spheres of 9 um)")
    k.add_argument("--out", required=True, help="packing file to write (.h5)")
    k.add_argument("--seed", type=int, help="random seed (overrides the config)")
    k.add_argument("--n-particles", type=int, help="number of grains")
    k.add_argument("--diameter", type=float, help="fixed volume-equivalent diameter, m, for all classes")
    k.add_argument("--friction", type=float, help="sliding friction coefficient")
    k.add_argument("--max-time", type=float, help="simulated seconds before giving up")
    k.add_argument("--checkpoint-interval", type=float, help="wall seconds between checkpoints")
    k.add_argument("--resume", action="store_true", help="continue from OUT.ckpt if present")
    k.add_argument("--csv", help="also write the spheres/pebbles as x,y,z,r CSV")
    k.add_argument("--json", help="write run statistics as JSON")
    k.add_argument("--quiet", action="store_true", help="no progress bar")
    k.set_defaults(func=cmd_pack)

    c = sub.add_parser("compact", help="staged compaction of a packing by a servo-controlled wall")
    c.add_argument("packing", help="packing file from 'voxperm pack' (.h5)")
    c.add_argument("--stress-mpa", default="0:16:1", help="target stresses: start:stop:step (stop "
                   "included) or a list 0,1,2 (default 0:16:1)")
    c.add_argument("--out", required=True, help="stage file to write (.h5, one group per stage)")
    c.add_argument("--stage", help="start from this stage of a staged input file")
    c.add_argument("--youngs-modulus", type=float, default=7e10,
                   help="grain modulus for the loading stiffness kn = pi E r (default 7e10, quartz)")
    c.add_argument("--lateral", choices=("fixed", "servo"), default="fixed",
                   help="lateral walls fixed (oedometric, default) or servo-controlled (isotropic)")
    c.add_argument("--tolerance", type=float, default=0.01, help="stress tolerance (default 0.01)")
    c.add_argument("--local-damping", type=float, default=0.7, help="quasi-static local damping")
    c.add_argument("--density-scaling", type=float, default=1.0, help="inertia scaling (default 1)")
    c.add_argument("--max-steps", type=int, default=400_000, help="step limit per stage")
    c.add_argument("--resume", action="store_true", help="continue after the last stage in OUT")
    c.add_argument("--json", help="write the stage list as JSON")
    c.add_argument("--csv-dir", help="write each stage's spheres/pebbles as x,y,z,r CSV here")
    c.add_argument("--plot", help="PNG of inclination and porosity vs stress (needs the viz extra)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=cmd_compact)

    r = sub.add_parser("rasterize", help="draw a packing (or a box of it) into a binary image (HDF5)")
    _add_raster_options(r)
    r.add_argument("--out", required=True, help="image file to write (.h5)")
    r.add_argument("--partial", action="store_true",
                   help="partial volumes: solid fraction from sub-voxels, thresholded at 0.5")
    r.add_argument("--samples", type=int, default=4, help="sub-voxels per axis with --partial (2-6)")
    r.add_argument("--no-geometric", action="store_true",
                   help="skip the geometric (exact) porosity of the box")
    r.add_argument("--json", help="write the summary as JSON")
    r.set_defaults(func=cmd_rasterize)

    sp = sub.add_parser("solve-packing", help="rasterise a packing at h, h/2, ... and solve: "
                        "permeability with its geometric (staircase) error estimate")
    _add_raster_options(sp)
    sp.add_argument("--axis", default="z", choices=("x", "y", "z", "all"))
    sp.add_argument("--refine", type=int, default=2, metavar="N",
                    help="number of voxel sizes h, h/2, ... (default 2; 3 estimates the order)")
    sp.add_argument("--viscosity", type=float, default=1e-3, help="Pa s (default water)")
    sp.add_argument("--rtol", type=float, default=1e-6, help="solver relative residual target")
    sp.add_argument("--json", help="write levels, k and the estimate as JSON")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=cmd_solve_packing)

    from .pnm.network import DEFAULT_MODEL, SIZE_FACTOR_MODELS
    n = sub.add_parser("pnm", help="pore-network permeability (PoreSpy snow2 + OpenPNM; pnm extra)")
    n.add_argument("image")
    _add_read_options(n)
    n.add_argument("--axis", default="z", choices=("x", "y", "z", "all"))
    n.add_argument("--model", default=DEFAULT_MODEL, choices=SIZE_FACTOR_MODELS,
                   help=f"hydraulic size-factor model (default {DEFAULT_MODEL})")
    n.add_argument("--viscosity", type=float, default=1e-3, help="Pa s (default water)")
    n.add_argument("--json", help="write the result as JSON (the schema of voxperm solve)")
    n.add_argument("--vtk", metavar="PREFIX",
                   help="write PREFIX_image.vti and PREFIX_network.vtp (with pore pressures) for ParaView")
    n.add_argument("--png", help="off-screen render of solid and network (pyvista, viz extra)")
    n.set_defaults(func=cmd_pnm)

    m = sub.add_parser("compare", help="FD (MAC Stokes) and PNM on the same image: k, difference, "
                       "time, peak memory")
    m.add_argument("image")
    _add_read_options(m)
    m.add_argument("--axis", default="z", choices=("x", "y", "z", "all"))
    m.add_argument("--refine", type=int, default=0, metavar="N",
                   help="FD resolution study with N levels; its extrapolation is the reference")
    m.add_argument("--model", default=DEFAULT_MODEL, choices=SIZE_FACTOR_MODELS)
    m.add_argument("--rtol", type=float, default=1e-6, help="FD relative residual target")
    m.add_argument("--viscosity", type=float, default=1e-3)
    m.add_argument("--no-isolate", action="store_true",
                   help="run both methods in this process (peak memory then is the shared one)")
    m.add_argument("--json", help="write the comparison as JSON")
    m.set_defaults(func=cmd_compare)

    st = sub.add_parser("study", help="the paper's study: pluviation, compaction, images, k along "
                        "x, y, z per stage, anisotropy fit, report")
    st.add_argument("config", help="study TOML (examples/paper_homogeneous.toml, paper_shenhu.toml)")
    st.add_argument("--out", required=True, help="study folder (every intermediate lands here)")
    st.add_argument("--quick", action="store_true", help="the config's reduced [quick] version")
    st.add_argument("--resume", action="store_true", help="compute only what DIR lacks")
    st.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (default: an "
                    "embedded LocalCluster)")
    st.add_argument("--workers", type=int, help="LocalCluster workers (default: CPU count; 0: run "
                    "the tasks in this process, no Dask)")
    st.add_argument("--quiet", action="store_true", help="no progress bars")
    st.set_defaults(func=cmd_study)
    return p


def main(argv=None) -> int:
    from .io import ImageError
    from .dem.config import ConfigError
    from .dem.packing import PackingError
    from .raster import GrainsError
    from .stokes import ConvergenceError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ConvergenceError as e:
        print(f"voxperm: error: {e}", file=sys.stderr)
        return 3
    except (ImageError, GrainsError, PackingError, ConfigError, ValueError, OSError, KeyError,
            ImportError, RuntimeError) as e:
        print(f"voxperm: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""How much of a bed's k_v/k_h is the imaged cube's position: cubes moved inside one bed.

The study images one cube per bed, centred in the sample (``material_centres``).  This
benchmark images the same stage of the same bed with the cube moved by a few micrometres
along x, y and z, within the margins, solves k along x, y and z in each, and prints
k_h = (k_x + k_y) / 2, k_v = k_z and k_v/k_h per position.  The spread over the positions
is the sampling scatter of one cube, to set beside the spread between seeds and the
acceptance windows (docs/paper.md).

Usage::

    python benchmarks/cube_sampling.py examples/paper_shenhu.toml STUDY/stages.h5 --stage 0 \\
        --offsets-um "0,0,0;8,0,0;-8,0,0;0,8,0;0,-8,0;0,0,8;0,0,-8" \\
        --json benchmarks/results/cube_sampling_shenhu_s4_0mpa.json
"""
from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("stages", help="a study's stages.h5, or a packing (.h5)")
    ap.add_argument("--stage", type=int, default=0)
    ap.add_argument("--offsets-um", default="0,0,0;8,0,0;-8,0,0;0,8,0;0,-8,0;0,0,8;0,0,-8")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    from voxperm.io import write_json
    from voxperm.raster.grains import GrainsError, read_grains, sample_box
    from voxperm.raster.sample import image_packing
    from voxperm.stokes import permeability
    from voxperm.study import load_study
    from voxperm.study.run import material_centres
    from voxperm.units import MILLIDARCY_M2

    cfg = load_study(a.config)
    stage = a.stage
    try:
        c0 = np.asarray(material_centres(a.stages, stage + 1, cfg.cube)[stage])
    except GrainsError:                 # a packing (no stages): its centre, as the study's stage 0
        g = read_grains(a.stages)
        lo, hi, _ = sample_box(g)
        c0, stage = 0.5 * (lo + hi), None
    offsets = [np.array([float(v) for v in o.split(",")]) * 1e-6 for o in a.offsets_um.split(";")]
    rows = []
    print(f"{'offset um':>16} {'porosity':>8} {'k_x':>7} {'k_y':>7} {'k_z':>7} {'k_v/k_h':>7} {'s':>5}")
    for off in offsets:
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pim = image_packing(a.stages, stage=stage, cube=cfg.cube, margin=cfg.margin,
                                voxel_size=cfg.voxel_size, voxels_per_diameter=cfg.voxels_per_diameter,
                                draw=cfg.draw, center=(c0 + off).tolist(), geometric=False)
        pore, vs = pim.raster.pore, pim.raster.voxel_size
        k = {ax: permeability(pore, vs, axis=ax, rtol=cfg.rtol, viscosity=cfg.viscosity).axes[ax].k_m2
             / MILLIDARCY_M2 for ax in "xyz"}
        kh = 0.5 * (k["x"] + k["y"])
        row = dict(offset_um=(off * 1e6).tolist(), porosity=float(pim.raster.porosity), k_mD=k,
                   k_h=kh, k_v=k["z"], ai=k["z"] / kh, seconds=time.perf_counter() - t)
        rows.append(row)
        o = ",".join(f"{v:g}" for v in row["offset_um"])
        print(f"{o:>16} {row['porosity']:8.4f} {k['x']:7.1f} {k['y']:7.1f} {k['z']:7.1f} "
              f"{row['ai']:7.3f} {row['seconds']:5.0f}", flush=True)
    ai = np.array([r["ai"] for r in rows])
    phi = np.array([r["porosity"] for r in rows])
    print(f"k_v/k_h over {len(rows)} positions: {ai.mean():.3f} +- {ai.std(ddof=1):.3f} "
          f"(range {ai.min():.3f} .. {ai.max():.3f}); porosity {phi.mean():.4f} +- {phi.std(ddof=1):.4f}")
    if a.json:
        write_json(a.json, dict(config=a.config, stages=a.stages, stage=stage, centre_m=c0.tolist(),
                                rows=rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())

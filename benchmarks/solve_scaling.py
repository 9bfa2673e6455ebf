"""Benchmark: solver scaling on dense random sphere packs.

Random dense packs of equal spheres (porosity ~0.40, 15 voxels per diameter,
periodic geometry) at 64³ ... 256³, solved along z with the default walls BC.
Each size runs in a fresh process, so the peak memory is that of one solve
(image generation included, it is small).  Prints dofs, iterations, set-up and
solve seconds, peak memory and k, then the fitted exponent of time vs dofs.

Targets on the 2-core reference machine: 128³ <= 30 s and <= 3 GB; 256³ <= 5 min
and <= 16 GB; time growing no faster than dofs^1.15.

    .venv/bin/python benchmarks/solve_scaling.py [--sizes 64,96,128,192,256] [--json out.json]
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

CHILD = r"""
import json, sys, time
from voxperm.generators import random_sphere_pack
from voxperm.stokes import permeability
n, schur = int(sys.argv[1]), sys.argv[2]
t = time.perf_counter()
im = random_sphere_pack((n, n, n), diameter=15.0, solid_fraction=0.60, seed=n)
tg = time.perf_counter() - t
t = time.perf_counter()
r = permeability(im, 1e-6, axis="z", schur=schur)
a = r.axes["z"]
print(json.dumps({"n": n, "porosity": r.porosity, "dofs": a.dofs, "iterations": a.iterations,
                  "setup_s": a.setup_seconds, "total_s": time.perf_counter() - t, "gen_s": tg,
                  "residual": a.relative_residual, "peak_mb": r.peak_memory_mb, "k_m2": a.k_m2}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="64,96,128,192,256")
    ap.add_argument("--schur", default="lsc")
    ap.add_argument("--json", help="also write the rows as JSON")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"dense random sphere packs, d = 15 voxels, walls BC along z, schur={args.schur}")
    print(f"{'size':>6} {'porosity':>8} {'dofs':>10} {'iters':>5} {'setup s':>8} {'solve s':>8} "
          f"{'total s':>8} {'peak MB':>8} {'k (voxel^2)':>11}")
    rows = []
    for n in sizes:
        out = subprocess.run([sys.executable, "-c", CHILD, str(n), args.schur],
                             capture_output=True, text=True)
        if out.returncode != 0:
            print(f"{n:>5}³ failed: {out.stderr.strip().splitlines()[-1]}", flush=True)
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(r)
        print(f"{n:>5}³ {r['porosity']:8.3f} {r['dofs']:10d} {r['iterations']:5d} {r['setup_s']:8.1f} "
              f"{r['total_s'] - r['setup_s']:8.1f} {r['total_s']:8.1f} {r['peak_mb']:8.0f} "
              f"{r['k_m2'] / 1e-12:11.4g}", flush=True)
    if len(rows) >= 2:
        d = np.log([r["dofs"] for r in rows])
        t = np.log([r["total_s"] for r in rows])
        slope = np.polyfit(d, t, 1)[0]
        print(f"time ~ dofs^{slope:.2f} (least squares over {len(rows)} sizes)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark: the PETSc backend on 1 and 2 MPI ranks, and what that projects for 1024³ and 2048³.

The images are the dense random sphere packs of ``solve_scaling.py`` (porosity
0.40, 15 voxels per diameter), written once as HDF5 and solved along z with
walls (rtol 1e-6, default PETSc options: FGMRES + fieldsplit Schur, selfp,
hypre BoomerAMG on both blocks).  Every run is a fresh ``mpiexec -n N`` job in
which each rank reads only its slab.  Per run: unknowns, iterations, set-up
and solve seconds, total seconds (connectivity, assembly, set-up, solve), the
peak resident memory of each rank, and bytes per voxel per rank (the largest
rank's peak over its voxels).  With one thread per rank (``OMP_NUM_THREADS=1``)
one rank uses one core and two ranks both cores of this machine.

The projection is written out as a model (see docs/performance.md):

* memory: ``M_rank = m0 + b * V / N`` with ``V`` the voxels, ``N`` the ranks,
  ``b`` the measured bytes per voxel of the largest run (slope of peak memory
  against voxels per rank) and ``m0`` the intercept (Python, PETSc, MPI);
* time: ``T = t_v * (V / N) * (it(V) / it_meas)``: work per voxel per rank times
  the iteration growth, with ``it(V) = it_meas * (V / V_meas)^g`` and ``g`` the
  exponent fitted to the measured iterations against voxels (weak scaling with
  no communication cost added, so a lower bound on a real cluster).

    .venv/bin/python benchmarks/solve_mpi.py [--sizes 128,192] [--ranks 1,2] [--json out.json]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

CHILD = r"""
import json, sys, time
import petsc4py; petsc4py.init()
from petsc4py import PETSc
from voxperm.stokes.petsc import petsc_permeability
t = time.perf_counter()
r = petsc_permeability(sys.argv[1], axis="z", rtol=1e-6)
total = time.perf_counter() - t
a = r.axes["z"]
if PETSc.COMM_WORLD.getRank() == 0:
    print(json.dumps({"ranks": r.ranks, "dofs": a.dofs, "iterations": a.iterations,
                      "setup_s": a.setup_seconds, "total_s": total, "residual": a.relative_residual,
                      "reason": a.solver_reason, "mem_mb": r.peak_memory_per_rank_mb, "k_m2": a.k_m2,
                      "porosity": r.porosity}))
"""


def run(n, ranks, path):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}
    env.update(OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    out = subprocess.run(["mpiexec", "--allow-run-as-root", "--oversubscribe", "-n", str(ranks),
                          sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, env=env)
    if out.returncode != 0:
        return None, (out.stderr.strip().splitlines() or ["no output"])[-1]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    r["n"] = n
    r["voxels"] = n**3
    r["bytes_per_voxel_per_rank"] = max(r["mem_mb"]) * 2**20 / (n**3 / ranks)
    return r, ""


def project(rows):
    """The memory and time model of the module docstring, fitted to ``rows``."""
    one = [r for r in rows if r["ranks"] == max(x["ranks"] for x in rows)]
    vpr = np.array([r["voxels"] / r["ranks"] for r in one], float)
    mem = np.array([max(r["mem_mb"]) for r in one], float) * 2**20
    if len(one) >= 2:
        b, m0 = np.polyfit(vpr, mem, 1)
    else:
        b, m0 = mem[0] / vpr[0], 0.0
    its = {r["voxels"]: r["iterations"] for r in rows if r["ranks"] == 1} or {r["voxels"]: r["iterations"] for r in one}
    v = np.array(sorted(its), float)
    g = float(np.polyfit(np.log(v), np.log([its[k] for k in sorted(its)]), 1)[0]) if len(v) >= 2 else 0.0
    ref = max(one, key=lambda r: r["voxels"])
    t_v = ref["total_s"] / (ref["voxels"] / ref["ranks"])
    out = []
    for n_img in (1024, 2048):
        V = float(n_img) ** 3
        for mem_gb in (64, 128):
            usable = 0.8 * mem_gb * 2**30              # leave 20 % of a node to the system
            ranks_per_node = 32
            per_rank = usable / ranks_per_node
            N = int(np.ceil(b * V / max(per_rank - m0, 1.0)))
            nodes = int(np.ceil(N / ranks_per_node))
            N = nodes * ranks_per_node
            it = ref["iterations"] * (V / ref["voxels"]) ** g
            T = t_v * (V / N) * it / ref["iterations"]
            out.append(dict(n=n_img, node_gb=mem_gb, ranks=N, nodes=nodes,
                            mem_per_rank_gb=(m0 + b * V / N) / 2**30, iterations=it, seconds=T))
    return dict(bytes_per_voxel=b, m0_mb=m0 / 2**20, iteration_exponent=g, seconds_per_voxel=t_v,
                ranks_per_node=32, rows=out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="128,192")
    ap.add_argument("--ranks", default="1,2")
    ap.add_argument("--json", help="also write the rows and the projection as JSON")
    args = ap.parse_args()
    from voxperm.generators import random_sphere_pack
    from voxperm.io import write_image

    sizes = [int(s) for s in args.sizes.split(",")]
    ranks = [int(s) for s in args.ranks.split(",")]
    print("dense random sphere packs, d = 15 voxels, walls BC along z, PETSc backend, rtol 1e-6")
    print(f"{'size':>6} {'ranks':>5} {'dofs':>10} {'iters':>5} {'setup s':>8} {'total s':>8} "
          f"{'peak MB per rank':>18} {'B/voxel/rank':>12} {'k (voxel^2)':>11}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            path = Path(tmp) / f"pack_{n}.h5"
            write_image(path, random_sphere_pack((n, n, n), diameter=15.0, solid_fraction=0.60, seed=n), 1e-6)
            for nr in ranks:
                r, err = run(n, nr, path)
                if r is None:
                    print(f"{n:>5}³ {nr:>5} failed: {err}", flush=True)
                    continue
                rows.append(r)
                mem = "/".join(f"{m:.0f}" for m in r["mem_mb"])
                print(f"{n:>5}³ {nr:>5} {r['dofs']:10d} {r['iterations']:5d} {r['setup_s']:8.1f} "
                      f"{r['total_s']:8.1f} {mem:>18} {r['bytes_per_voxel_per_rank']:12.0f} "
                      f"{r['k_m2'] / 1e-12:11.4g}", flush=True)
            path.unlink()
    if not rows:
        return
    for n in sizes:
        by = {r["ranks"]: r for r in rows if r["n"] == n}
        if 1 in by and 2 in by:
            print(f"{n}³: 2 ranks {by[1]['total_s'] / by[2]['total_s']:.2f}x faster than 1, iterations "
                  f"{by[2]['iterations']} vs {by[1]['iterations']} ({by[2]['iterations'] / by[1]['iterations']:.2f}x)")
    proj = project(rows)
    print(f"model: {proj['bytes_per_voxel']:.0f} bytes per voxel per rank + {proj['m0_mb']:.0f} MB per rank; "
          f"iterations ~ voxels^{proj['iteration_exponent']:.3f}; {proj['seconds_per_voxel'] * 1e6:.2f} s per "
          "million voxels per rank")
    print(f"{'image':>6} {'node GB':>7} {'nodes':>5} {'ranks':>6} {'GB/rank':>7} {'iters':>6} {'hours':>6}")
    for p in proj["rows"]:
        print(f"{p['n']:>5}³ {p['node_gb']:>7} {p['nodes']:>5} {p['ranks']:>6} {p['mem_per_rank_gb']:7.2f} "
              f"{p['iterations']:6.0f} {p['seconds'] / 3600:6.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(dict(rows=rows, projection=proj), indent=2))


if __name__ == "__main__":
    main()

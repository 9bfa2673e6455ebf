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

The projection is written out as a model (its table is in docs/benchmarks.md):

* memory per rank: ``M = m0 + b * t * n^2`` for an ``n^3`` image cut in slabs of
  ``t`` x-layers (``n / t`` ranks), with ``b`` the bytes per voxel and ``m0`` the
  fixed cost of a rank (Python, PETSc, MPI): the slope and intercept of the
  measured peak memory per rank against voxels per rank;
* iterations: constant in image size and rank count where the measurements
  say so (the fitted exponent of iterations against voxels is printed);
* time per solve: ``T = t_v * t * n^2 / E``, ``t_v`` the measured seconds per voxel
  on one rank of the largest one-rank run, ``E`` the measured parallel efficiency
  of 2 ranks on this machine (communication beyond that is not modelled);
* nodes: ranks per node = the cores of a node (64) or fewer where its memory
  (80 % of 256 GB usable) does not hold that many ranks.

Slabs need at least 2 layers per rank, so ``n / 2`` ranks at most: the model
shows where that limit bites.

    .venv/bin/python benchmarks/solve_mpi.py [--sizes 128,192] [--largest 232] [--json out.json]

    .venv/bin/python benchmarks/solve_mpi.py [--sizes 128,192] [--ranks 1,2] [--json out.json]
"""
import argparse
import json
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
    from voxperm.stokes.mpi_job import child_env

    env = child_env()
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


def project(rows, node_cores=64, node_gb=256):
    """The memory and time model of the module docstring, fitted to ``rows``."""
    pts = [(r["voxels"] / r["ranks"], max(r["mem_mb"]) * 2**20) for r in rows]
    vpr, mem = np.array(pts).T
    b, m0 = np.polyfit(vpr, mem, 1) if len(set(vpr)) >= 2 else (mem[0] / vpr[0], 0.0)
    one = [r for r in rows if r["ranks"] == 1]
    its = sorted((r["voxels"], r["iterations"]) for r in one)
    g = float(np.polyfit(np.log([v for v, _ in its]), np.log([i for _, i in its]), 1)[0]) if len(its) >= 2 else 0.0
    ref = max(one, key=lambda r: r["voxels"])
    t_v = ref["total_s"] / ref["voxels"]
    pair = [(r1, r2) for r1 in one for r2 in rows if r2["ranks"] == 2 and r2["n"] == r1["n"]]
    eff = float(np.mean([r1["total_s"] / (2 * r2["total_s"]) for r1, r2 in pair])) if pair else 1.0
    usable = 0.8 * node_gb * 2**30
    out = []
    for n in (1024, 2048):
        for t in (2, 4, 8, 16):
            N = n // t
            m = m0 + b * t * n * n
            per_node = int(min(node_cores, usable // m))
            nodes = int(np.ceil(N / per_node)) if per_node else None
            out.append(dict(n=n, layers=t, ranks=N, mem_per_rank_gb=m / 2**30, ranks_per_node=per_node,
                            nodes=nodes, iterations=ref["iterations"] * (n**3 / ref["voxels"]) ** g,
                            seconds=t_v * t * n * n / eff))
    return dict(bytes_per_voxel=float(b), m0_mb=float(m0 / 2**20), iteration_exponent=g,
                seconds_per_voxel=t_v, efficiency_2_ranks=eff, node_cores=node_cores, node_gb=node_gb,
                rows=out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="128,192")
    ap.add_argument("--ranks", default="1,2")
    ap.add_argument("--largest", type=int, help="also this size on 2 ranks only (what fits this machine)")
    ap.add_argument("--json", help="also write the rows and the projection as JSON")
    args = ap.parse_args()
    from voxperm.generators import random_sphere_pack
    from voxperm.io import write_image

    sizes = [int(s) for s in args.sizes.split(",")]
    ranks = [int(s) for s in args.ranks.split(",")]
    plan = [(n, ranks) for n in sizes] + ([(args.largest, [2])] if args.largest else [])
    print("dense random sphere packs, d = 15 voxels, walls BC along z, PETSc backend, rtol 1e-6")
    print(f"{'size':>6} {'ranks':>5} {'dofs':>10} {'iters':>5} {'setup s':>8} {'total s':>8} "
          f"{'peak MB per rank':>18} {'B/voxel/rank':>12} {'k (voxel^2)':>11}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n, rks in plan:
            path = Path(tmp) / f"pack_{n}.h5"
            write_image(path, random_sphere_pack((n, n, n), diameter=15.0, solid_fraction=0.60, seed=n), 1e-6)
            for nr in rks:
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
          f"million voxels on one rank; 2-rank efficiency {proj['efficiency_2_ranks']:.2f}")
    print(f"projection, nodes of {proj['node_cores']} cores and {proj['node_gb']} GB (80 % usable):")
    print(f"{'image':>6} {'layers':>6} {'ranks':>6} {'GB/rank':>7} {'ranks/node':>10} {'nodes':>5} "
          f"{'iters':>5} {'minutes':>7}")
    for p in proj["rows"]:
        nodes = p["nodes"] if p["nodes"] is not None else "-"
        print(f"{p['n']:>5}³ {p['layers']:>6} {p['ranks']:>6} {p['mem_per_rank_gb']:7.1f} "
              f"{p['ranks_per_node']:>10} {nodes:>5} {p['iterations']:5.0f} {p['seconds'] / 60:7.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(dict(rows=rows, projection=proj), indent=2))


if __name__ == "__main__":
    main()

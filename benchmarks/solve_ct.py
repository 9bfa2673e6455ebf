"""Benchmark: the Berea micro-CT sample (200³, 5.345 µm) along x, y, z, walls BC.

Prints dofs, iterations, set-up and solve seconds, peak memory and k for each
axis; each axis runs in a fresh process so that peak memory is per solve.
Target on the 2-core reference machine: <= 60 s per axis.

    .venv/bin/python benchmarks/solve_ct.py [--size N] [--schur lsc] [--axes zyx] [--pause 30]

On the reference VM, memory a process frees is handed back to the hypervisor
within seconds, and mapping it again costs about 3-5 s per GB instead of
0.3-0.5 (measured: 2 GB of fresh pages, 0.46 s of kernel time right after
another process freed them, 6.5 s five seconds later).  An axis run right
after another one therefore finds "warm" memory; ``--pause`` waits before
every axis so that each runs on cold memory, the slow case.
"""
import argparse
import json
import subprocess
import sys
import time
import os
from pathlib import Path

# the full sample from VOXPERM_CT_DIR, else the in-repo 64^3 sub-cube
_CT = os.environ.get("VOXPERM_CT_DIR")
BEREA = (Path(_CT) / "berea_200.npz" if _CT and (Path(_CT) / "berea_200.npz").is_file()
         else Path(__file__).resolve().parents[1] / "data" / "berea_64.npz")

CHILD = r"""
import json, sys, time, numpy as np
from voxperm.stokes import permeability
size, axis, schur = int(sys.argv[1]), sys.argv[2], sys.argv[3]
im = np.load(sys.argv[4])["im"][:size, :size, :size]
t = time.perf_counter()
r = permeability(im, 5.345e-6, axis=axis, schur=schur)
a = r.axes[axis]
print(json.dumps({"axis": axis, "dofs": a.dofs, "iterations": a.iterations, "setup_s": a.setup_seconds,
                  "total_s": time.perf_counter() - t, "residual": a.relative_residual,
                  "peak_mb": r.peak_memory_mb, "k_mD": a.k_mD, "porosity": r.porosity,
                  "connected_porosity": a.connected_porosity}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=200, help="edge of the sub-cube (default: all 200)")
    ap.add_argument("--schur", default="lsc")
    ap.add_argument("--json", help="also write the rows as JSON")
    ap.add_argument("--axes", default="xyz", help="axes in the order run (default xyz); the first "
                    "process maps fresh memory, the later ones reuse what the one before freed")
    ap.add_argument("--pause", type=float, default=0.0, help="seconds to wait before each axis "
                    "(30: every axis maps cold memory, the slow case; default 0)")
    args = ap.parse_args()
    if not BEREA.exists():
        print(f"Berea sample not found at {BEREA}; nothing to measure")
        return 0
    rows = []
    print(f"Berea {args.size}^3, voxel 5.345 um, walls BC, schur={args.schur}, "
          f"pause {args.pause:g} s before each axis")
    print(f"{'axis':4} {'dofs':>9} {'iters':>5} {'setup s':>8} {'total s':>8} {'residual':>8} "
          f"{'peak MB':>8} {'k (mD)':>9}")
    for axis in args.axes:
        time.sleep(args.pause)
        out = subprocess.run([sys.executable, "-c", CHILD, str(args.size), axis, args.schur, str(BEREA)],
                             capture_output=True, text=True, check=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        rows.append(r)
        print(f"{axis:4} {r['dofs']:9d} {r['iterations']:5d} {r['setup_s']:8.1f} {r['total_s']:8.1f} "
              f"{r['residual']:8.1e} {r['peak_mb']:8.0f} {r['k_mD']:9.1f}", flush=True)
    ks = [r["k_mD"] for r in rows]
    print(f"max/min k ratio {max(ks) / min(ks):.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

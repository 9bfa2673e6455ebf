"""Benchmark: peak resident memory of a serial solve against the estimate made before it.

Each image is solved along z in a fresh process under ``/usr/bin/time -v``
(the peak resident set of the whole process); the estimate is
:func:`voxperm.stokes.memory.estimate_memory`.  Dense random sphere packs
(d = 15 voxels) at porosity 0.40 and 0.55, walls (and one periodic), and the
Berea sample when ``VOXPERM_CT_DIR`` holds it.

    .venv/bin/python benchmarks/solve_memory.py [--json out.json]
"""
import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, sys
import numpy as np
from voxperm.generators import random_sphere_pack
from voxperm.stokes import permeability
from voxperm.stokes.memory import estimate_memory
n, sf, bc, path = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4]
im = np.load(path)["im"].astype(bool) if path else random_sphere_pack((n, n, n), diameter=15.0, solid_fraction=sf, seed=n)
est = estimate_memory(im, axis="z", bc=bc)
r = permeability(im, 1e-6, axis="z", bc=bc)
print(json.dumps(dict(voxels=int(im.size), porosity=float(im.mean()), dofs=r.axes["z"].dofs, estimate=est.bytes)))
"""

CASES = [("pack 64^3", 64, 0.60, "walls"), ("pack 96^3", 96, 0.60, "walls"), ("pack 96^3", 96, 0.60, "periodic"),
         ("pack 96^3", 96, 0.45, "walls"), ("pack 128^3", 128, 0.60, "walls"), ("pack 128^3", 128, 0.45, "walls")]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the rows as JSON")
    args = ap.parse_args()
    cases = [c + ("",) for c in CASES]
    berea = Path(os.environ.get("VOXPERM_CT_DIR", "")) / "berea_200.npz"
    if os.environ.get("VOXPERM_CT_DIR") and berea.is_file():
        cases.append(("Berea 200^3", 0, 0.0, "walls", str(berea)))
    print(f"{'image':>12} {'bc':>8} {'porosity':>8} {'unknowns':>10} {'measured GB':>11} {'estimate GB':>11} "
          f"{'est/meas':>8}")
    rows = []
    for name, n, sf, bc, path in cases:
        p = subprocess.run(["/usr/bin/time", "-v", sys.executable, "-c", CHILD, str(n), str(sf), bc, path],
                           capture_output=True, text=True)
        rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
        if p.returncode != 0 or rss is None:
            print(f"{name:>12} {bc:>8} failed: {p.stderr.strip().splitlines()[-1:]}", flush=True)
            continue
        r = json.loads(p.stdout.strip().splitlines()[-1])
        r.update(image=name, bc=bc, measured=int(rss.group(1)) * 1024)
        rows.append(r)
        print(f"{name:>12} {bc:>8} {r['porosity']:8.3f} {r['dofs']:10d} {r['measured'] / 1e9:11.3f} "
              f"{r['estimate'] / 1e9:11.3f} {r['estimate'] / r['measured']:8.3f}", flush=True)
    if args.json:
        from voxperm.io.images import write_json
        write_json(args.json, rows)


if __name__ == "__main__":
    main()

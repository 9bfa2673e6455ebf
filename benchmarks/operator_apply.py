"""Benchmark: the matrix-free MAC operator against the assembled one, in one run.

On dense random sphere packs (porosity ~0.40, d = 15 voxels, walls along z) and,
when ``VOXPERM_CT_DIR`` holds it, the Berea sample: bytes held by the operator
(matrix-free: padded int32 grids and 16-bit codes; assembled: the CSR blocks A,
G and G^T the solver's product uses), set-up seconds, and the median of 7
saddle-point products ``[[A, G], [G^T, 0]] x`` (the solver's parallel CSR kernel
against :meth:`voxperm.stokes.operators.MacOperator.matvec`), with the largest
difference of the two results relative to the largest entry.

    .venv/bin/python benchmarks/operator_apply.py [--sizes 64,128,192] [--json out.json]
"""
import argparse
import os
import time
from pathlib import Path

import numpy as np

from voxperm.generators import random_sphere_pack
from voxperm.io.images import write_json
from voxperm.porespace import flowing_fluid
from voxperm.stokes import _kernels as kern
from voxperm.stokes.mac import assemble
from voxperm.stokes.operators import mac_operator


def _csr(m):
    m = m.tocsr()
    return m.indptr, m.indices, m.data


def _bytes(*mats):
    return sum(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes for m in mats)


def _median_time(f, reps=7):
    f()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def measure(name, pore, axis=2):
    import scipy.sparse as sp

    fluid = flowing_fluid(pore, axis)
    nvox = fluid.size
    t = time.perf_counter()
    sysm = assemble(fluid, bc="walls", axis=axis)
    A = sp.block_diag(sysm.A, format="csr")
    G = sp.vstack(sysm.G, format="csr")
    GT = G.T.tocsr()
    t_asm = time.perf_counter() - t
    t = time.perf_counter()
    op = mac_operator(fluid, bc="walls", axis=axis)
    t_mf = time.perf_counter() - t
    x = np.random.default_rng(0).standard_normal(op.dofs)
    y_csr = np.empty(op.dofs)
    y_mf = np.empty(op.dofs)
    ca, cg, ct = _csr(A), _csr(G), _csr(GT)
    t_csr = _median_time(lambda: kern.saddle_matvec(*ca, *cg, *ct, x, y_csr))
    t_op = _median_time(lambda: op.matvec(x, y_mf))
    diff = float(np.max(np.abs(y_csr - y_mf)) / np.max(np.abs(y_csr)))
    return dict(image=name, shape=list(pore.shape), porosity=float(pore.mean()), dofs=op.dofs,
                assembled_bytes_per_voxel=_bytes(A, G, GT) / nvox, operator_bytes_per_voxel=op.nbytes / nvox,
                assembled_setup_s=t_asm, operator_setup_s=t_mf, assembled_matvec_s=t_csr, operator_matvec_s=t_op,
                max_rel_difference=diff)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="64,128,192")
    ap.add_argument("--json", help="also write the rows as JSON")
    args = ap.parse_args()
    images = [(f"pack {n}^3", lambda n=n: random_sphere_pack((n, n, n), diameter=15.0, solid_fraction=0.60, seed=n))
              for n in (int(s) for s in args.sizes.split(","))]
    berea = Path(os.environ.get("VOXPERM_CT_DIR", "")) / "berea_200.npz"
    if os.environ.get("VOXPERM_CT_DIR") and berea.is_file():
        images.append(("Berea 200^3", lambda: np.load(berea)["im"].astype(bool)))
    print("saddle-point product [[A, G], [G^T, 0]] x, walls along z; bytes per voxel of the image")
    print(f"{'image':>12} {'porosity':>8} {'dofs':>10} {'CSR B/vox':>9} {'free B/vox':>10} {'CSR set-up s':>12} "
          f"{'free set-up s':>13} {'CSR ms':>7} {'free ms':>7} {'speed-up':>8} {'max rel diff':>12}")
    rows = []
    for name, make in images:
        r = measure(name, make())
        rows.append(r)
        print(f"{name:>12} {r['porosity']:8.3f} {r['dofs']:10d} {r['assembled_bytes_per_voxel']:9.1f} "
              f"{r['operator_bytes_per_voxel']:10.1f} {r['assembled_setup_s']:12.2f} {r['operator_setup_s']:13.2f} "
              f"{1e3 * r['assembled_matvec_s']:7.1f} {1e3 * r['operator_matvec_s']:7.1f} "
              f"{r['assembled_matvec_s'] / r['operator_matvec_s']:8.2f} {r['max_rel_difference']:12.1e}", flush=True)
    if args.json:
        write_json(args.json, rows)


if __name__ == "__main__":
    main()

"""Example: directional permeability of the Berea micro-CT sample, with its error.

Reads berea_200.npz (True = pore, 5.345 µm voxels) from the folder ``VOXPERM_CT_DIR``
names, or the in-repo central 64³ sub-cube data/berea_64.npz without it; solves a
sub-cube along x, y, z with the paper's boundary conditions, and runs a
resolution study along z.

    VOXPERM_CT_DIR=/path/to/ct .venv/bin/python examples/solve_berea.py [--size 100]
"""
import argparse
import os
from pathlib import Path

import numpy as np

import voxperm

here = Path(__file__).resolve().parent
ap = argparse.ArgumentParser()
ap.add_argument("--size", type=int, default=100)
args = ap.parse_args()
ct = os.environ.get("VOXPERM_CT_DIR")
src = Path(ct) / "berea_200.npz" if ct else here.parent / "data" / "berea_64.npz"
im = np.load(src)["im"]
sub = im[:args.size, :args.size, :args.size]
res = voxperm.permeability(sub, 5.345e-6, axis="all")
print(f"porosity {res.porosity:.3f}")
for a, r in res.axes.items():
    print(f"k_{a} = {r.k_mD:8.1f} mD  ({r.iterations} iterations, residual {r.relative_residual:.1e}, "
          f"{r.seconds:.1f} s, {r.dofs} unknowns)")
kh = 0.5 * (res.axes["x"].k_mD + res.axes["y"].k_mD)
print(f"k_v / k_h = {res.axes['z'].k_mD / kh:.3f}")
small = sub[:64, :64, :64]  # the study solves this and its 2x up-sampled copy (8x the voxels)
results, est = voxperm.refine_study(small, 5.345e-6, axis="z", levels=2)
e = est["z"]
if not results[0].axes["z"].percolates:
    print(f"the {small.shape[0]}³ corner does not percolate along z: no resolution study")
else:
    print(f"resolution study on {small.shape[0]}³ along z: k = {e.values[0] / 9.869233e-16:.1f} -> "
          f"{e.values[1] / 9.869233e-16:.1f} mD (2x up-sampled), extrapolated "
          f"{e.k_extrapolated / 9.869233e-16:.1f} mD, error estimate of the fine value "
          f"{e.error_estimate:.1%}")

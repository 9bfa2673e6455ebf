"""Regenerate data/sample_spheres.h5, the embedded sample of `make demo`.

A periodic dense random pack of equal spheres of 9 µm diameter (the paper's
homogeneous case) drawn at 12 voxels per diameter (0.75 µm voxels) in a 64³
image.  Run: .venv/bin/python data/make_sample.py
"""
from pathlib import Path

from voxperm.generators import random_sphere_pack
from voxperm.io import write_image

here = Path(__file__).parent
im = random_sphere_pack((64, 64, 64), diameter=12.0, solid_fraction=0.60, seed=2026)
write_image(here / "sample_spheres.h5", im, 0.75e-6,
            attrs={"description": "random dense pack of 9 um spheres, 12 voxels per diameter",
                   "generator": "voxperm.generators.random_sphere_pack(seed=2026)"})
print(f"porosity {im.mean():.4f}")

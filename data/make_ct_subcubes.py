"""Make the small CT sub-cubes in data/ from the full micro-CT samples.

The samples are read from the folder the environment variable ``VOXPERM_CT_DIR`` names:

- data/berea_64.npz: Berea sandstone, voxels [68:132, 68:132, 68:132] (the central 64^3)
  of berea_200.npz (key 'im', True = pore, 5.345 um voxels).
- data/fiberform_64.npz: carbon-fibre preform, the central 64^3 ([18:82]^3) of
  fiberform_100.tif (8-bit grey, 1.3 um voxels), pore = grey < 90.
- data/fiberform_64_grey.tif: the same 64^3 voxels as grey values (uint8, zlib-compressed
  multi-page TIFF, one page per z), for the CT walkthrough (examples/ct_walkthrough.py).

Each file holds 'im' (bool, axes x, y, z, True = pore), 'voxel_size' (m) and 'note'
(where it comes from).  Run: VOXPERM_CT_DIR=/path/to/ct python data/make_ct_subcubes.py
"""
import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def main():
    if not os.environ.get("VOXPERM_CT_DIR"):
        sys.exit("set VOXPERM_CT_DIR to the folder holding berea_200.npz and fiberform_100.tif")
    CT = Path(os.environ["VOXPERM_CT_DIR"])
    from voxperm.io import read_image

    b = read_image(CT / "berea_200.npz", voxel_size=5.345e-6)
    np.savez_compressed(HERE / "berea_64.npz", im=b.pore[68:132, 68:132, 68:132],
                        voxel_size=np.array(5.345e-6),
                        note="central 64^3 of berea_200.npz (Berea sandstone)")
    f = read_image(CT / "fiberform_100.tif", voxel_size=1.3e-6, threshold=90, pore="below")
    np.savez_compressed(HERE / "fiberform_64.npz", im=f.pore[18:82, 18:82, 18:82],
                        voxel_size=np.array(1.3e-6),
                        note="central 64^3 of fiberform_100.tif (carbon-fibre "
                               "preform), pore = grey < 90")
    import tifffile

    grey = tifffile.imread(CT / "fiberform_100.tif")[18:82, 18:82, 18:82]
    tifffile.imwrite(HERE / "fiberform_64_grey.tif", grey, compression="zlib",
                     description="central 64^3 of fiberform_100.tif, 8-bit grey, 1.3 um voxels")


if __name__ == "__main__":
    main()

"""Options and helpers shared by several commands."""
from __future__ import annotations

import sys

__all__ = ["add_read_options", "read", "read_options", "say_error", "axes_of"]


def add_read_options(p):
    """Add the options that read an image (dataset, voxel size, thresholds, raw layout)."""
    g = p.add_argument_group("reading the image")
    g.add_argument("--dataset", help="HDF5 dataset name (default: image)")
    g.add_argument("--voxel-size", help="voxel edge in metres, one value or x,y,z "
                   "(overrides the file's; required when the file has none)")
    g.add_argument("--pore-value", type=float, help="label of pore voxels in a binary image (default 1)")
    g.add_argument("--threshold", help="grey threshold T of a grey CT image, or 'otsu' to choose it "
                   "from the histogram (Otsu's method; the value used is printed)")
    g.add_argument("--pore", choices=("below", "above"), default="below",
                   help="with --threshold: pore is value < T (below) or value >= T (above)")
    g.add_argument("--shape", help="NX,NY,NZ of a .raw file")
    g.add_argument("--dtype", help="dtype of a .raw file, e.g. uint8")
    g.add_argument("--order", choices=("F", "C"), default="F",
                   help=".raw byte order: F = x fastest (default), C = z fastest")


def read(args):
    """The image named by ``args.image`` with the reading options."""
    from ..io import read_image

    return read_image(args.image, voxel_size=args.voxel_size, **read_options(args))


def read_options(args) -> dict:
    """The reading options of ``args`` as keyword arguments of :func:`voxperm.io.read_image`
    (a whole-number ``--pore-value`` as an int, so it matches integer labels)."""
    pv = args.pore_value
    if pv is not None and float(pv).is_integer():
        pv = int(pv)
    return dict(dataset=args.dataset, pore_value=pv, threshold=args.threshold, pore=args.pore,
                shape=args.shape, dtype=args.dtype, order=args.order)


def say_error(text: str) -> None:
    """Print ``voxperm: error: text`` to stderr."""
    print(f"voxperm: error: {text}", file=sys.stderr)


def axes_of(choice: str) -> list:
    """``'all'`` -> x, y, z; otherwise the one axis."""
    return ["x", "y", "z"] if choice == "all" else [choice]

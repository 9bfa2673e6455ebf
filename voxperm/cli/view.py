"""``voxperm view``: slices of an image, its connected pore space and a solved velocity, the
grey histogram with its threshold, and a 3D render."""
from __future__ import annotations

from ..errors import InputError
from ._common import add_read_options, read, read_options


def register(sub) -> None:
    """Add ``view`` to the subcommands ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``voxperm`` parser.
    """
    v = sub.add_parser("view", help="pictures: slices of the image, its connected pore space and the velocity; "
                                    "grey histogram; 3D render")
    v.add_argument("image", help=".h5/.hdf5, .npy/.npz, .tif/.tiff (or folder of slices), .raw")
    add_read_options(v)
    v.add_argument("--out", default="view.png", help="the slices figure (PNG, PDF or SVG; default view.png)")
    v.add_argument("--axis", default="z", choices=("x", "y", "z"), help="flow axis (default z)")
    v.add_argument("--bc", default="walls", choices=("walls", "periodic"))
    v.add_argument("--fields", help="the .h5 written by solve --fields: adds the velocity magnitude along --axis")
    v.add_argument("--slice", help="slice positions along x,y,z (one value for all; default the middle)")
    v.add_argument("--histogram", metavar="PNG", help="also write the grey histogram with the threshold")
    v.add_argument("--render", metavar="PNG", help="also write a 3D render (needs pyvista)")
    v.set_defaults(func=_cmd_view)


def _slices(text):
    if text is None:
        return None
    try:
        vals = [int(t) for t in text.split(",")]
    except ValueError:
        raise InputError(f"--slice {text!r} is not whole numbers: give I or I,J,K") from None
    if len(vals) not in (1, 3):
        raise InputError(f"--slice takes one or three values, not {len(vals)}")
    return vals if len(vals) == 3 else vals * 3


def _cmd_view(args):
    from .. import plot
    from ..io.fields import read_velocity

    im = read(args)
    speed = None
    if args.fields:
        speed = plot.speed_of(read_velocity(args.fields, args.axis, im.pore.shape))
    fig = plot.slice_figure(im.pore, axis=args.axis, bc=args.bc, speed=speed, index=_slices(args.slice),
                            voxel_size=im.voxel_size, title=f"{im.source} ({im.attrs.get('reading_rule', '')})")
    print(f"slices written to {plot.save_figure(fig, args.out)}")
    if args.histogram:
        from ..io import read_array

        opts = read_options(args)
        grey = read_array(args.image, dataset=opts["dataset"], shape=opts["shape"], dtype=opts["dtype"],
                          order=opts["order"])
        fig = plot.histogram_figure(grey, im.attrs.get("threshold"), pore=args.pore, title=im.source)
        print(f"histogram written to {plot.save_figure(fig, args.histogram)}")
    if args.render:
        out = plot.render_3d(im.pore, args.render, axis=args.axis, bc=args.bc, speed=speed, voxel_size=im.voxel_size)
        print(f"render written to {out}")
    return 0

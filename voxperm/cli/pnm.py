"""``voxperm pnm`` and ``voxperm compare``: pore-network permeability, and FD against PNM."""
from __future__ import annotations

from pathlib import Path

from ..io import write_json
from ._common import add_read_options, axes_of, read


def register(sub) -> None:
    """Add ``pnm`` and ``compare`` to the subcommands ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``voxperm`` parser.
    """
    from ..pnm.network import DEFAULT_MODEL, SIZE_FACTOR_MODELS

    n = sub.add_parser("pnm", help="pore-network permeability (PoreSpy snow2 + OpenPNM; pnm extra)")
    n.add_argument("image")
    add_read_options(n)
    n.add_argument("--axis", default="z", choices=("x", "y", "z", "all"))
    n.add_argument("--model", default=DEFAULT_MODEL, choices=SIZE_FACTOR_MODELS,
                   help=f"hydraulic size-factor model (default {DEFAULT_MODEL})")
    n.add_argument("--viscosity", type=float, default=1e-3, help="Pa s (default water)")
    n.add_argument("--json", help="write the result as JSON (the schema of voxperm solve)")
    n.add_argument("--vtk", metavar="PREFIX",
                   help="write PREFIX_image.vti and PREFIX_network.vtp (with pore pressures) for ParaView")
    n.add_argument("--png", help="off-screen render of solid and network (pyvista, viz extra)")
    n.set_defaults(func=_cmd_pnm)

    m = sub.add_parser("compare", help="FD (MAC Stokes) and PNM on the same image: k, difference, "
                       "time, peak memory")
    m.add_argument("image")
    add_read_options(m)
    m.add_argument("--axis", default="z", choices=("x", "y", "z", "all"))
    m.add_argument("--refine", type=int, default=0, metavar="N",
                   help="FD resolution study with N levels; its extrapolation is the reference")
    m.add_argument("--model", default=DEFAULT_MODEL, choices=SIZE_FACTOR_MODELS)
    m.add_argument("--rtol", type=float, default=1e-6, help="FD relative residual target")
    m.add_argument("--viscosity", type=float, default=1e-3)
    m.add_argument("--no-isolate", action="store_true",
                   help="run both methods in this process (peak memory then is the shared one)")
    m.add_argument("--json", help="write the comparison as JSON")
    m.set_defaults(func=_cmd_compare)


def _cmd_pnm(args):
    from ..pnm import pnm_permeability

    im = read(args)
    res = pnm_permeability(im.pore, im.voxel_size, axis=args.axis, model=args.model,
                           viscosity=args.viscosity, keep_network=bool(args.vtk or args.png))
    print(f"image {im.source}  shape {'x'.join(map(str, im.shape))}  voxel {im.voxel_size[0]:.4g} m  "
          f"porosity {im.porosity:.4f}  PNM: snow2 + OpenPNM StokesFlow ({args.model})")
    print(f"{'axis':4} {'perc':>4} {'k (mD)':>12} {'k (m2)':>11} {'pores':>7} {'throats':>7} "
          f"{'trimmed':>7} {'extract s':>9} {'flow s':>7}")
    for name, a in res.axes.items():
        print(f"{name:4} {'yes' if a.percolates else 'no':>4} {a.k_mD:12.5g} {a.k_m2:11.4e} {a.pores:7d} "
              f"{a.throats:7d} {a.trimmed_pores:7d} {a.extraction_seconds:9.2f} {a.flow_seconds:7.2f}")
        if a.message:
            print(a.message)
    if args.json:
        d = res.to_dict()
        d["source"] = im.source
        write_json(args.json, d)
    if args.vtk or args.png:
        import tempfile

        from ..pnm.export import export_vtk, render_png
        with tempfile.TemporaryDirectory() as tmp:
            prefix = args.vtk or str(Path(tmp) / "pnm")
            paths = export_vtk(prefix, im.pore, im.voxel_size, im.origin, pnm=res)
            if args.vtk:
                for p in paths:
                    print(f"wrote {p}")
            if args.png:
                render_png(args.png, im.pore, im.voxel_size, paths[-1])
                print(f"wrote {args.png}")
    return 0


def _cmd_compare(args):
    from ..compare import compare

    im = read(args)
    axes = axes_of(args.axis)
    out = []
    for a in axes:
        c = compare(im.pore, im.voxel_size, axis=a, refine=args.refine, isolate=not args.no_isolate,
                    fd_kw=dict(rtol=args.rtol, viscosity=args.viscosity),
                    pnm_kw=dict(model=args.model, viscosity=args.viscosity))
        print(c.table())
        out.append(c.to_dict())
    if args.json:
        write_json(args.json, dict(source=im.source, comparisons=out))
    return 0

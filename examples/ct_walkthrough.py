"""From a grey micro-CT stack to a reported permeability tensor (docs/guide/ct.md).

Steps: the grey histogram and a threshold chosen by Otsu's method, checked against the
histogram's valley; the segmentation checked (porosity, percolation, slices); k along
x, y, z with walls and with periodic boundaries; the tensor, its principal axes and
k_v/k_h; the spread of k over the thresholds the valley allows; a short report.

Default image: FiberForm (carbon-fibre preform, 8-bit grey, 1.3 µm voxels) from the
folder ``VOXPERM_CT_DIR`` names, or its in-repo grey 64³ sub-cube without it.

    .venv/bin/python examples/ct_walkthrough.py --out ct_report [--image scan.tif --voxel-size 2e-6]
                                                [--size 64] [--quiet]

Writes into --out: histogram.png, slices.png (with the velocity along z), render.png (with
pyvista), report.json and report.md.
"""
import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import voxperm
from voxperm import plot
from voxperm.io import read_array, read_image, threshold_range, write_json
from voxperm.stokes.info import image_info

HERE = Path(__file__).resolve().parent


def default_image():
    ct = os.environ.get("VOXPERM_CT_DIR")
    if ct and (Path(ct) / "fiberform_100.tif").exists():
        return Path(ct) / "fiberform_100.tif"
    return HERE.parent / "data" / "fiberform_64_grey.tif"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--image", type=Path, default=None, help="grey stack (default: FiberForm)")
    ap.add_argument("--voxel-size", type=float, default=1.3e-6, help="metres (default FiberForm's 1.3e-6)")
    ap.add_argument("--pore", choices=("below", "above"), default="below",
                    help="pore is darker (below, default) or brighter (above) than the threshold")
    ap.add_argument("--size", type=int, default=64, help="edge of the central sub-cube solved (default 64)")
    ap.add_argument("--out", type=Path, default=Path("ct_report"))
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    say = (lambda *a: None) if args.quiet else print
    src = args.image or default_image()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    # 1. the grey values and the threshold
    full = read_array(src)
    n = min(args.size, *full.shape)
    c = [(s - n) // 2 for s in full.shape]
    grey = full[c[0]:c[0] + n, c[1]:c[1] + n, c[2]:c[2] + n]
    im = read_image(src, voxel_size=args.voxel_size, threshold="otsu", pore=args.pore)
    t = im.attrs["threshold"]
    lo, valley, hi = threshold_range(full)
    in_valley = lo <= t <= hi
    say(f"{src.name}: {im.attrs['reading_rule']}; the histogram's valley allows {lo:g} to {hi:g} "
        f"(minimum at {valley:g}){'' if in_valley else ' -- Otsu falls outside it: check the histogram'}")
    plot.save_figure(plot.histogram_figure(full, t, pore=args.pore,
                                           title=f"{src.name}: valley {lo:g}-{hi:g}"), out / "histogram.png")

    # 2. the segmentation: porosity, percolation, slices
    pore = np.ascontiguousarray(im.pore[c[0]:c[0] + n, c[1]:c[1] + n, c[2]:c[2] + n])
    info = image_info(pore, im.voxel_size, bc="walls", source=str(src))
    perc = {a: s.percolates for a, s in info.axes.items()}
    say(f"sub-cube {n}^3: porosity {info.porosity:.4f}; percolates "
        + ", ".join(f"{a} {'yes' if p else 'NO'}" for a, p in perc.items()))

    # 3. k along x, y, z: walls (a sample between a pressure drop and sealed sides) and periodic
    walls = voxperm.permeability(pore, im.voxel_size, axis="all", bc="walls", progress=not args.quiet)
    per, fields = voxperm.solve_axes(pore, im.voxel_size, ["x", "y", "z"], bc="periodic",
                                     return_fields=True, progress=not args.quiet)
    say(f"walls:    {walls.summary()}")
    say(f"periodic: {per.summary()}")
    an = per.anisotropy
    say("principal k (periodic tensor): " + ", ".join(
        f"{k:.4g} mD ({d:.0f} deg from x-y)" for k, d in zip(an["principal_mD"], an["principal_dip_deg"])))
    speed = plot.speed_of(fields["z"]["velocity"])
    fig = plot.slice_figure(pore, axis="z", bc="periodic", speed=speed, voxel_size=im.voxel_size,
                            title=f"{src.name}, {im.attrs['reading_rule']}")
    plot.save_figure(fig, out / "slices.png")
    rendered = False
    try:
        plot.render_3d(pore, out / "render.png", axis="z", bc="periodic", speed=speed, voxel_size=im.voxel_size)
        rendered = True
    except voxperm.errors.MissingDependencyError as exc:
        say(f"no 3D render: {exc}")

    # 4. the segmentation's share of the error: k_z at the two ends of the valley
    k_ends = {}
    for name, tt in (("low", lo), ("high", hi)):
        p2 = np.ascontiguousarray((grey < tt) if args.pore == "below" else (grey >= tt))
        k_ends[name] = voxperm.permeability(p2, im.voxel_size, axis="z", bc="periodic").axes["z"].k_mD
    kz = per.axes["z"].k_mD
    spread = max(abs(k_ends["low"] - kz), abs(k_ends["high"] - kz)) / kz if kz > 0 else float("nan")
    say(f"k_z over the valley's thresholds: {k_ends['low']:.4g} mD (T = {lo:g}) to {k_ends['high']:.4g} mD "
        f"(T = {hi:g}), {spread:.0%} of k_z at Otsu's")

    # 5. the report
    report = {
        "image": str(src), "sub_cube": [n, n, n], "voxel_size_m": list(im.voxel_size),
        "reading_rule": im.attrs["reading_rule"], "threshold": t, "threshold_method": "otsu",
        "threshold_valley": [lo, valley, hi], "threshold_in_valley": bool(in_valley),
        "porosity": info.porosity, "percolates": perc,
        "k_walls_mD": walls.k_mD, "k_periodic_mD": per.k_mD,
        "tensor_mD": (np.asarray(per.tensor) / voxperm.MILLIDARCY_M2).tolist(),
        "principal_mD": an["principal_mD"], "principal_directions": an["principal_directions"],
        "principal_dip_deg": an["principal_dip_deg"], "tensor_asymmetry": an["tensor_asymmetry"],
        "anisotropy_walls": walls.anisotropy["ai"], "anisotropy_periodic": an["ai"],
        "k_z_threshold_ends_mD": k_ends, "threshold_spread": spread,
        "iterations": {a: r.iterations for a, r in per.axes.items()},
        "relative_residual": {a: r.relative_residual for a, r in per.axes.items()},
        "figures": ["histogram.png", "slices.png"] + (["render.png"] if rendered else []),
        "seconds": time.perf_counter() - t_start,
    }
    write_json(out / "report.json", report)
    lines = [f"# Permeability of {src.name}", "",
             f"- Segmentation: {im.attrs['reading_rule']} (valley {lo:g}-{hi:g}); porosity "
             f"{info.porosity:.3f} on the central {n}³ voxels of {im.voxel_size[0] * 1e6:.3g} µm.",
             "- k (periodic, mD): " + ", ".join(f"{a} {k:.4g}" for a, k in per.k_mD.items())
             + f"; k_v/k_h = {an['ai']:.3f}.",
             "- k (walls, mD): " + ", ".join(f"{a} {k:.4g}" for a, k in walls.k_mD.items())
             + f"; k_v/k_h = {walls.anisotropy['ai']:.3f}.",
             "- Principal k (mD): " + ", ".join(f"{k:.4g}" for k in an["principal_mD"])
             + f"; tensor asymmetry {an['tensor_asymmetry']:.1e}.",
             f"- Threshold: k_z moves by up to {spread:.0%} over the valley's thresholds.",
             f"- Solver: true relative residual at most {max(report['relative_residual'].values()):.1e}."]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    say(f"report written to {out / 'report.md'} and {out / 'report.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

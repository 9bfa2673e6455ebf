"""Where a DEM step's time goes: each pass of the compiled time loop timed inside numba.

A copy of ``voxperm.dem._stepper.advance`` is compiled with the processor's cycle counter
read between its parts (first pass: kick, drift, pebbles, predicted velocities; neighbour
rebuild; contact forces; gather: pebble sums, walls, body sums, closing kick; the drag
factors; the checks; the automatic step), so the parts are timed where they run, with the
data as warm as it is there; a kernel called from Python pays its argument unboxing and
is timed cold. The counts are converted with the counter's rate measured over the run.

Cases: ``spheres`` (the 2000-sphere pluviation of ``dem_step_cost.py``, 5000 steps after
2000) and ``shenhu`` (the reduced Shenhu-like pluviation, 5000 steps after 30 000). Each
thread count runs in turn on the same bed (all threads, then one, then all again: the
first round compiles and is not printed).

    .venv/bin/python benchmarks/dem_pass_cost.py [--case spheres|shenhu] [--code CHECKOUT]
"""
from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import sys
import time

PARTS = {"disp2 = kick_drift_predict(": "first pass", "if 4.0 * disp2 > skin": "rebuild",
         "pair_forces(ppos": "contact forces", "gather(ppos": "gather",
         "if rebuilt or step % CHECK_EVERY == 0:": "checks", "if auto_dt and": "time step",
         "if h != h_rot or step": "drag factors"}


def timed_advance(_stepper):
    """``advance`` recompiled with cycle counts per part (keyword argument ``tim``)."""
    import numba as nb
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    @intrinsic
    def cycles(typingctx):
        def codegen(context, builder, signature, args):
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.IntType(64), []), "llvm.readcyclecounter")
            return builder.call(fn, [])
        return types.int64(), codegen

    names = list(dict.fromkeys(PARTS.values()))
    src = inspect.getsource(_stepper.advance.py_func).replace("@nb.njit(cache=True)\n", "")
    src = src.replace("final_omega=True):", "final_omega=True, tim=None):")
    out = []
    for ln in src.split("\n"):
        for key, part in PARTS.items():
            if ln.strip().startswith(key):
                ind = ln[:len(ln) - len(ln.lstrip())]
                out.append(f"{ind}_t1 = cycles(); tim[_cur] += _t1 - _t0; _t0 = _t1; "
                           f"_cur = {names.index(part) + 1}")
        out.append(ln)
    src = "\n".join(out)
    src = src.replace("    h_rot = -1.0\n", "    h_rot = -1.0\n    _t0 = cycles(); _cur = 0\n")
    src = src.replace("    if final_omega:\n", "    tim[_cur] += cycles() - _t0\n    if final_omega:\n")
    ns = dict(vars(_stepper))
    ns["cycles"] = cycles
    exec(src, ns)
    return nb.njit(ns["advance"]), ["other"] + names


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="spheres", choices=["spheres", "shenhu"])
    ap.add_argument("--code", help="the checkout to time (default: this one)")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    if a.code:
        sys.path.insert(0, a.code)
    import numba as nb
    import numpy as np

    from voxperm.dem import _stepper
    from voxperm.dem.config import PackConfig
    from voxperm.dem.pluviation import make_simulation, release_assembly
    root = a.code or str(__import__("pathlib").Path(__file__).resolve().parents[1])
    if a.case == "shenhu":
        from voxperm.study import load_study
        cfg = dataclasses.replace(load_study(root + "/examples/paper_shenhu.toml", quick=True).pack,
                                  seed=1)
        warm = 30000
    else:
        cfg = PackConfig(n_particles=2000, box_size=(90e-6, 90e-6), periodic=True,
                         release_height=10e-6, seed=1)
        warm = 2000
    sim = make_simulation(cfg, *release_assembly(cfg))
    sim.run(warm)
    adv, names = timed_advance(_stepper)
    s = sim.settings
    top = nb.get_num_threads()
    rows = []
    for rnd, nt in enumerate((top, 1, top)):
        nb.set_num_threads(nt)
        tim = np.zeros(len(names), np.int64)
        t = time.perf_counter()
        status, info, dt, tt, step, nl = adv(
            a.steps, sim.dt, sim.t, sim.step, sim._bodies(), sim._pebbles(), sim.nlist,
            sim._walls(), sim._fluid(), np.asarray(s.gravity, float), sim.lo, sim.hi,
            sim.periodic, sim.skin, sim.cell, s.safety, s.dt is None, s.max_overlap,
            s.ke_limit or 0.0, sim.contact, False, tim)
        el = time.perf_counter() - t
        sim.nlist, sim.dt, sim.t, sim.step = nl, dt, tt, step
        if rnd == 0:
            continue                      # compilation
        hz = tim.sum() / el
        row = dict(case=a.case, threads=nt, us_per_step=el / a.steps * 1e6,
                   rate=len(sim.mass) * a.steps / el, contacts=int((nl[8] > 0).sum()),
                   parts={n: tim[i] / hz / a.steps * 1e6 for i, n in enumerate(names)})
        rows.append(row)
        print(json.dumps(row))
    print(f"\n{a.case}: us per step by part ({len(sim.mass)} bodies, {a.steps} steps a round)")
    print(f"{'part':16s}" + "".join(f"{str(r['threads']) + ' thread(s)':>14s}" for r in rows))
    for n in names[1:] + ["other"]:
        print(f"{n:16s}" + "".join(f"{r['parts'][n]:14.1f}" for r in rows))
    print(f"{'step':16s}" + "".join(f"{r['us_per_step']:14.1f}" for r in rows))
    print(f"{'M body-steps/s':16s}" + "".join(f"{r['rate'] / 1e6:14.2f}" for r in rows))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()

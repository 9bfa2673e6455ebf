"""DEM throughput alone and beside a busy core, per numba threading layer.

A pluviation of 2000 spheres (the paper's 9 µm grains in water, released 10 µm above the
floor so most steps are spent in contact) runs a fixed number of steps from the same
release, in a fresh process per variant (a threading layer is chosen once per process):

- ``omp``: numba's OpenMP layer (what numba picks here by default), threads spin at barriers;
- ``omp passive``: the same with ``OMP_WAIT_POLICY=PASSIVE`` (waiting threads sleep);
- ``tbb``: Intel TBB's work-stealing scheduler;
- ``workqueue``: numba's own simple layer;
- ``omp, 1 thread``: no parallel regions to wait at.

Each variant is timed alone, beside a second process keeping one core busy (a pure-Python
spin loop, started before the timing and killed after), and as two identical runs at once
(what a study beside a solve, two Dask workers or CI meet): the rate of each. Particle-steps per second =
bodies x steps / seconds of the timed run (after a warm-up run that compiles).

    .venv/bin/python benchmarks/dem_contention.py [--steps 10000] [--bodies 2000] [--json out.json]
        [--variants "omp;tbb"] [--code /path/to/older/checkout]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CHILD = r"""
import json, sys, time
import numba
from voxperm.dem.config import PackConfig
from voxperm.dem.pluviation import make_simulation, release_assembly
n, steps = int(sys.argv[1]), int(sys.argv[2])
cfg = PackConfig(n_particles=n, box_size=(90e-6, 90e-6), periodic=True, release_height=10e-6, seed=1)
asm, top = release_assembly(cfg)
sim = make_simulation(cfg, asm, top)
sim.run(2000)                       # compile, fall, land: the timed steps are in contact
t = time.perf_counter()
sim.run(steps)
el = time.perf_counter() - t
print(json.dumps(dict(layer=numba.threading_layer(), threads=numba.get_num_threads(), seconds=el,
                      rate=n * steps / el)))
"""

VARIANTS = [("omp", {"NUMBA_THREADING_LAYER": "omp"}),
            ("omp passive", {"NUMBA_THREADING_LAYER": "omp", "OMP_WAIT_POLICY": "PASSIVE"}),
            ("tbb", {"NUMBA_THREADING_LAYER": "tbb",
                     "LD_LIBRARY_PATH": os.path.join(sys.prefix, "lib")}),  # pip's libtbb lives there
            ("workqueue", {"NUMBA_THREADING_LAYER": "workqueue"}),
            ("omp, 1 thread", {"NUMBA_THREADING_LAYER": "omp", "NUMBA_NUM_THREADS": "1"})]


def _parse(p):
    out, err = p.communicate(timeout=1800)
    if p.returncode != 0:
        return dict(error=err.strip().splitlines()[-1] if err.strip() else f"exit {p.returncode}")
    return json.loads(out.strip().splitlines()[-1])


def run(env_extra, n, steps, busy):
    """``busy``: None (alone), "spin" (a Python loop on one core) or "twin" (two of these runs
    at once: the rate is their mean)."""
    env = dict(os.environ, **env_extra)
    spinner = None
    if busy == "spin":
        spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        time.sleep(0.5)
    start = lambda: subprocess.Popen([sys.executable, "-c", CHILD, str(n), str(steps)], env=env,  # noqa: E731
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        procs = [start() for _ in range(2 if busy == "twin" else 1)]
        res = [_parse(p) for p in procs]
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    bad = [r for r in res if "error" in r]
    if bad:
        return bad[0]
    out = dict(res[0])
    out["rate"] = sum(r["rate"] for r in res) / len(res)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--bodies", type=int, default=2000)
    ap.add_argument("--variants", default=";".join(v for v, _ in VARIANTS), help="names separated by ;")
    ap.add_argument("--code", help="run this checkout's voxperm instead (e.g. a git worktree of an "
                                   "older commit, to compare in one run)")
    ap.add_argument("--json")
    args = ap.parse_args()
    want = [v.strip() for v in args.variants.split(";")]
    rows = []
    for name, env in VARIANTS:
        if name not in want:
            continue
        row = dict(variant=name, code=args.code or "this checkout")
        env = dict(env, PYTHONPATH=args.code) if args.code else env
        for mode in (None, "spin", "twin"):
            row[mode or "idle"] = run(env, args.bodies, args.steps, busy=mode)
        rows.append(row)
        print(rows[-1], flush=True)
    print()
    print(f"{'variant':14} {'layer':10} {'alone M/s':>9} {'beside a busy core':>18} {'ratio':>6} "
          f"{'two runs at once, each':>22} {'ratio':>6}")
    for r in rows:
        i, b, t = r["idle"], r["spin"], r["twin"]
        err = next((x["error"] for x in (i, b, t) if "error" in x), None)
        if err:
            print(f"{r['variant']:14} {'':10} error: {err}")
            continue
        print(f"{r['variant']:14} {i['layer']:10} {i['rate'] / 1e6:9.2f} {b['rate'] / 1e6:18.2f} "
              f"{b['rate'] / i['rate']:6.2f} {t['rate'] / 1e6:22.2f} {t['rate'] / i['rate']:6.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()

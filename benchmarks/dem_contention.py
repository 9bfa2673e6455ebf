"""DEM throughput alone and beside a busy core, per numba threading layer.

A pluviation of 2000 spheres (the paper's 9 µm grains in water, released 10 µm above the
floor so most steps are spent in contact) runs a fixed number of steps from the same
release, in a fresh process per variant (a threading layer is chosen once per process):

- ``omp``: numba's OpenMP layer (what numba picks here by default), threads spin at barriers;
- ``omp passive``: the same with ``OMP_WAIT_POLICY=PASSIVE`` (waiting threads sleep);
- ``tbb``: Intel TBB's work-stealing scheduler;
- ``workqueue``: numba's own simple layer.

Each variant is timed idle and with a second process keeping one core busy (a pure-Python
spin loop, started before the timing and killed after). Particle-steps per second =
bodies x steps / seconds of the timed run (after a warm-up run that compiles).

    .venv/bin/python benchmarks/dem_contention.py [--steps 4000] [--bodies 2000] [--json out.json]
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
            ("tbb", {"NUMBA_THREADING_LAYER": "tbb"}),
            ("workqueue", {"NUMBA_THREADING_LAYER": "workqueue"})]


def run(env_extra, n, steps, busy):
    env = dict(os.environ, **env_extra)
    spinner = None
    if busy:
        spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        time.sleep(0.5)
    try:
        p = subprocess.run([sys.executable, "-c", CHILD, str(n), str(steps)], env=env,
                           capture_output=True, text=True, timeout=1800)
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    if p.returncode != 0:
        return dict(error=p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--bodies", type=int, default=2000)
    ap.add_argument("--variants", default=",".join(v for v, _ in VARIANTS))
    ap.add_argument("--json")
    args = ap.parse_args()
    want = args.variants.split(",")
    rows = []
    for name, env in VARIANTS:
        if name not in want:
            continue
        idle = run(env, args.bodies, args.steps, busy=False)
        busy = run(env, args.bodies, args.steps, busy=True)
        rows.append(dict(variant=name, idle=idle, busy=busy))
        print(rows[-1], flush=True)
    print()
    print(f"{'variant':14} {'layer':10} {'idle M/s':>9} {'busy M/s':>9} {'busy/idle':>9}")
    for r in rows:
        i, b = r["idle"], r["busy"]
        if "error" in i or "error" in b:
            print(f"{r['variant']:14} {'':10} error: {i.get('error') or b.get('error')}")
            continue
        print(f"{r['variant']:14} {i['layer']:10} {i['rate'] / 1e6:9.2f} {b['rate'] / 1e6:9.2f} "
              f"{b['rate'] / i['rate']:9.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()

"""The DEM step's per-body and per-pair loops hold no reference counts.

numba counts references to the arrays a compiled function uses. Inside a parallel loop it
can drop the counting only where it sees the whole life of each array reference; a call
that numba does not inline and that may raise (any division does) or an inlined helper
whose early returns it cannot pair up makes it keep an atomic increment and decrement per
array and iteration. Both threads then update the same counters: on the 2000-sphere
pluviation that cost the first pass about as much as its arithmetic and made two threads
no faster than one. These tests compile the step's three parallel passes afresh (the
cached code cannot be inspected) and count the reference-count calls in their loop bodies
in the LLVM IR: zero, a property of the code, not of the machine. Each fresh parallel
compilation takes 40-50 s, so the force passes, which never had such counts, are checked
under ``-m slow``; the first pass, which had 48, in the default run.
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import loop_refcounts

from voxperm.dem import _forces, _motion
from voxperm.dem.config import PackConfig
from voxperm.dem.pluviation import make_simulation, release_assembly

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


@pytest.fixture(scope="module")
def sim():
    cfg = PackConfig(n_particles=40, box_size=(40e-6, 40e-6), periodic=True,
                     release_height=2e-6, seed=1)
    s = make_simulation(cfg, *release_assembly(cfg))
    s.run(3)
    return s


def test_first_pass_loop_holds_no_reference_counts(sim):
    (pos, vel, angmom, quat, force, torque, omega, mass, inertia, weight, drag_d, drag_coef,
     bradius, kn_b, ks_b, zeta_b, mu_b, mur_b, is_sphere, fixed, fixed_rot, pstart) = sim._bodies()
    ppos, prad, pbody, poff, pf, pt = sim._pebbles()
    ref = sim.nlist[9]
    fac = np.zeros((len(mass), _motion.DRAG_COLUMNS))
    args = (pos.copy(), vel.copy(), angmom.copy(), quat.copy(), force, torque, mass, inertia,
            is_sphere, fixed, fixed_rot, fac, 0.1, omega.copy(), 0.0, sim.lo, sim.hi,
            sim.periodic, pstart, poff, ppos.copy(), vel.copy(), angmom.copy(), ref)
    assert loop_refcounts(_motion.kick_drift_predict, args)[0] == 0


@pytest.mark.slow
def test_force_passes_hold_no_reference_counts(sim):
    (pos, vel, angmom, quat, force, torque, omega, mass, inertia, weight, drag_d, drag_coef,
     bradius, kn_b, ks_b, zeta_b, mu_b, mur_b, is_sphere, fixed, fixed_rot, pstart) = sim._bodies()
    ppos, prad, pbody, poff, pf, pt = sim._pebbles()
    start, nbr, hist, rstart, rk, pconst, fc, tq, ov, ref = sim.nlist
    (wall_p, wall_n, wall_v, wall_kn, wall_mu, whist, wf, wov, servo,
     measured) = sim._walls()
    box = sim.hi - sim.lo
    law, nu = int(sim.contact[0]), float(sim.contact[1])
    pair_args = (ppos, prad, pbody, pos, vel, omega, is_sphere, pconst, start, nbr,
                 hist.copy(), fc.copy(), tq.copy(), ov.copy(), box, sim.periodic, 0.0, law)
    assert loop_refcounts(_forces.pair_forces, pair_args, FASTMATH)[0] == 0
    fac = np.zeros((len(mass), _motion.DRAG_COLUMNS))
    motion = (pstart, weight, np.array([0.0, 0.0, -9.81]), force.copy(), torque.copy(),
              vel.copy(), angmom.copy(), quat, inertia, is_sphere, fixed, fixed_rot, fac, 0.1)
    gather_args = (ppos, prad, pbody, pos, vel, omega.copy(), mass, kn_b, ks_b, zeta_b, mu_b,
                   mur_b, start, rstart, rk, fc, tq, ov, hist, wall_p, wall_n, wall_v, wall_kn,
                   wall_mu, whist.copy(), wf.copy(), wov.copy(), box, sim.periodic, 0.0, pf.copy(),
                   pt.copy(), 0.5 * drag_d, law, nu, motion, True)
    assert loop_refcounts(_forces.gather, gather_args)[0] == 0

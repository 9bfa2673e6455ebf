"""Contact forces: pebble pairs of the Verlet list and pebble-wall contacts.

Each pair is evaluated once (half list) into per-pair arrays; the pebble sums
are then gathered through the forward and reverse lists.  No two threads write
the same element, so the sums are deterministic and independent of the thread
count, and Newton's third law holds exactly.
"""
from __future__ import annotations

import math

import numba as nb

from ._contact import BOND_T, contact_springs, linear_contact, spring_overlap, wall_constants
from ._motion import kick_body, omega_body, sums_body

#: columns of the pair history array: tangential spring (0:3), rolling moment (3:6),
#: contact-bond strengths (``BOND_T``, ``BOND_S`` of :mod:`voxperm.dem._contact`)
HIST = 8


@nb.njit(cache=True, inline="always")
def _wrap(d, L, per):
    """Minimum-image component (displacements are below one period)."""
    if per:
        if d > 0.5 * L:
            return d - L
        if d < -0.5 * L:
            return d + L
    return d


# fast-math without the no-NaN/no-Inf assumptions: NaN still propagates to the checks
@nb.njit(cache=True, parallel=True, fastmath={"nsz", "arcp", "contract", "afn", "reassoc"})
def pair_forces(ppos, prad, pbody, bpos, bvel, bomega, bsphere, pconst, start, nbr, hist, fc,
                tq, ov, box, periodic, dt, law):
    """Evaluate every listed pair; writes the force on ``i`` (``fc``), the
    torques on the bodies of ``i`` and ``j`` about
    their centres (``tq[k, 0:3]``, ``tq[k, 3:6]``, rolling moment included) and
    the overlap (``ov``, <= 0 when apart).  ``pconst`` holds the pair constants
    of :func:`voxperm.dem._contact.pair_constants` for the contact law ``law``."""
    n = ppos.shape[0]
    Lx, Ly, Lz = box[0], box[1], box[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for i in nb.prange(n):
        bi = pbody[i]
        ri = prad[i]
        xi0 = ppos[i, 0]
        xi1 = ppos[i, 1]
        xi2 = ppos[i, 2]
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            d0 = _wrap(ppos[j, 0] - xi0, Lx, px)
            d1 = _wrap(ppos[j, 1] - xi1, Ly, py)
            d2 = _wrap(ppos[j, 2] - xi2, Lz, pz)
            rj = prad[j]
            rr = ri + rj
            dd = d0 * d0 + d1 * d1 + d2 * d2
            if dd == 0.0 or (dd >= rr * rr and hist[k, BOND_T] <= 0.0):
                if ov[k] > 0.0:            # the contact just opened: forget its history
                    for a in range(HIST):
                        hist[k, a] = 0.0
                ov[k] = rr - math.sqrt(dd) if dd > 0.0 else rr   # coincident: flagged by the overlap check
                continue
            dist = math.sqrt(dd)
            overlap = rr - dist
            ov[k] = overlap
            bj = pbody[j]
            inv = 1.0 / dist
            n0 = d0 * inv
            n1 = d1 * inv
            n2 = d2 * inv
            a = ri - 0.5 * overlap
            c0 = xi0 + a * n0
            c1 = xi1 + a * n1
            c2 = xi2 + a * n2
            # lever arms from the two bodies' centres (a sphere is its own pebble)
            if bsphere[bi]:
                li0 = a * n0
                li1 = a * n1
                li2 = a * n2
            else:
                li0 = _wrap(c0 - bpos[bi, 0], Lx, px)
                li1 = _wrap(c1 - bpos[bi, 1], Ly, py)
                li2 = _wrap(c2 - bpos[bi, 2], Lz, pz)
            if bsphere[bj]:
                b_ = a - dist
                lj0 = b_ * n0
                lj1 = b_ * n1
                lj2 = b_ * n2
            else:
                lj0 = _wrap(c0 - bpos[bj, 0], Lx, px)
                lj1 = _wrap(c1 - bpos[bj, 1], Ly, py)
                lj2 = _wrap(c2 - bpos[bj, 2], Lz, pz)
            wi0, wi1, wi2 = bomega[bi, 0], bomega[bi, 1], bomega[bi, 2]
            wj0, wj1, wj2 = bomega[bj, 0], bomega[bj, 1], bomega[bj, 2]
            v0 = bvel[bi, 0] + wi1 * li2 - wi2 * li1 - bvel[bj, 0] - (wj1 * lj2 - wj2 * lj1)
            v1 = bvel[bi, 1] + wi2 * li0 - wi0 * li2 - bvel[bj, 1] - (wj2 * lj0 - wj0 * lj2)
            v2 = bvel[bi, 2] + wi0 * li1 - wi1 * li0 - bvel[bj, 2] - (wj0 * lj1 - wj1 * lj0)
            kn, ks, cn, ct = contact_springs(law, pconst[k, 0], pconst[k, 1], pconst[k, 2],
                                             pconst[k, 3], pconst[k, 6],
                                             spring_overlap(law, pconst[k, 6], overlap,
                                                            hist[k, BOND_T] > 0.0))
            fn, f0, f1, f2, m0, m1, m2 = linear_contact(
                n0, n1, n2, overlap, v0, v1, v2, wi0 - wj0, wi1 - wj1, wi2 - wj2, dt,
                kn, ks, cn, ct, pconst[k, 4], pconst[k, 5], pconst[k, 6], hist, k)
            if overlap <= 0.0 and hist[k, BOND_T] <= 0.0:
                # a bond in tension broke this step: no force, and the contact starts
                # afresh if it closes again
                for a in range(HIST):
                    hist[k, a] = 0.0
                f0 = 0.0
                f1 = 0.0
                f2 = 0.0
                m0 = 0.0
                m1 = 0.0
                m2 = 0.0
            fc[k, 0] = f0
            fc[k, 1] = f1
            fc[k, 2] = f2
            tq[k, 0] = li1 * f2 - li2 * f1 + m0
            tq[k, 1] = li2 * f0 - li0 * f2 + m1
            tq[k, 2] = li0 * f1 - li1 * f0 + m2
            tq[k, 3] = -(lj1 * f2 - lj2 * f1) - m0
            tq[k, 4] = -(lj2 * f0 - lj0 * f2) - m1
            tq[k, 5] = -(lj0 * f1 - lj1 * f0) - m2


@nb.njit(cache=True, parallel=True)
def gather(ppos, prad, pbody, bpos, bvel, bomega, bmass, kn_b, ks_b, zeta_b, mu_b, mur_b,
           start, rstart, rk, fc, tq, ov, hist, wall_p, wall_n, wall_v, wall_kn, wall_mu,
           whist, wf, wov, box, periodic, dt, pf, pt, rv_b, law, nu, motion, kick):
    """Per-pebble force ``pf`` and torque about its body's centre ``pt``, then per body the
    force and torque, and with ``kick`` the closing half kick; one parallel region, body
    by body.

    A pebble gets the pair forces (+ on ``i``, - on ``j``) with their torques (of the
    touching pairs and of the bonded ones, ``hist`` the pair history), and its wall
    contacts (evaluated here; force on wall ``w`` from pebble ``p`` goes to ``wf[p, w]``).
    ``whist`` is the wall history as rows ``p * n_walls + w``; ``rv_b``, ``law`` and ``nu``
    as in :func:`voxperm.dem._contact.pair_constants`.  A pebble's sums read only the pair
    arrays, which nothing writes here, so the order of the bodies does not matter.

    ``motion = (pstart, weight, gravity, force, torque, vel, angmom, quat, inertia,
    is_sphere, fixed, fixed_rot, fac, local_damping)``: body force = sum of its pebbles'
    + ``weight * gravity`` (weight = true mass minus displaced fluid mass), torque = sum of
    its pebbles'; with ``kick`` the half kick of :mod:`voxperm.dem._motion` follows, ``bvel``
    and ``bomega`` being the velocities predicted at the end of the step (``bomega`` is
    the angular velocity array of the bodies, which the kick refreshes first under local
    damping)."""
    (pstart, weight, gravity, force, torque, vel, angmom, quat, inertia, is_sphere, fixed,
     fixed_rot, fac, local_damping) = motion
    nw = wall_p.shape[0]
    Lx, Ly, Lz = box[0], box[1], box[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for b in nb.prange(pstart.shape[0] - 1):
        bx, by, bz = bpos[b, 0], bpos[b, 1], bpos[b, 2]
        w0, w1, w2 = bomega[b, 0], bomega[b, 1], bomega[b, 2]
        for p in range(pstart[b], pstart[b + 1]):
            F0 = 0.0
            F1 = 0.0
            F2 = 0.0
            T0 = 0.0
            T1 = 0.0
            T2 = 0.0
            for t in range(start[p], start[p + 1]):
                if ov[t] > 0.0 or hist[t, BOND_T] > 0.0:
                    F0 += fc[t, 0]
                    F1 += fc[t, 1]
                    F2 += fc[t, 2]
                    T0 += tq[t, 0]
                    T1 += tq[t, 1]
                    T2 += tq[t, 2]
            for t in range(rstart[p], rstart[p + 1]):
                k = rk[t]
                if ov[k] > 0.0 or hist[k, BOND_T] > 0.0:
                    F0 -= fc[k, 0]
                    F1 -= fc[k, 1]
                    F2 -= fc[k, 2]
                    T0 += tq[k, 3]
                    T1 += tq[k, 4]
                    T2 += tq[k, 5]
            for w in range(nw):
                dist = ((ppos[p, 0] - wall_p[w, 0]) * wall_n[w, 0]
                        + (ppos[p, 1] - wall_p[w, 1]) * wall_n[w, 1]
                        + (ppos[p, 2] - wall_p[w, 2]) * wall_n[w, 2])
                overlap = prad[p] - dist
                was = wov[p, w]
                wov[p, w] = overlap
                row = p * nw + w
                if overlap <= 0.0:
                    if was > 0.0:      # just opened (apart before: all zero already)
                        for a in range(HIST):
                            whist[row, a] = 0.0
                        for a in range(3):
                            wf[p, w, a] = 0.0
                    continue
                n0 = -wall_n[w, 0]
                n1 = -wall_n[w, 1]
                n2 = -wall_n[w, 2]
                a = prad[p] - 0.5 * overlap
                l0 = _wrap(ppos[p, 0] + a * n0 - bx, Lx, px)
                l1 = _wrap(ppos[p, 1] + a * n1 - by, Ly, py)
                l2 = _wrap(ppos[p, 2] + a * n2 - bz, Lz, pz)
                v0 = bvel[b, 0] + w1 * l2 - w2 * l1 - wall_v[w, 0]
                v1 = bvel[b, 1] + w2 * l0 - w0 * l2 - wall_v[w, 1]
                v2 = bvel[b, 2] + w0 * l1 - w1 * l0 - wall_v[w, 2]
                c0, c1, c2, c3 = wall_constants(law, nu, kn_b[b], ks_b[b], wall_kn[w], zeta_b[b],
                                                bmass[b], rv_b[b])
                kn, ks, cn, ct = contact_springs(law, c0, c1, c2, c3, prad[p], overlap)
                mu = mu_b[b] if wall_mu[w] < 0.0 else wall_mu[w]
                fn, f0, f1, f2, m0, m1, m2 = linear_contact(
                    n0, n1, n2, overlap, v0, v1, v2, w0, w1, w2, dt, kn, ks, cn, ct, mu,
                    mur_b[b], prad[p], whist, row)
                F0 += f0
                F1 += f1
                F2 += f2
                T0 += l1 * f2 - l2 * f1 + m0
                T1 += l2 * f0 - l0 * f2 + m1
                T2 += l0 * f1 - l1 * f0 + m2
                wf[p, w, 0] = -f0
                wf[p, w, 1] = -f1
                wf[p, w, 2] = -f2
            pf[p, 0] = F0
            pf[p, 1] = F1
            pf[p, 2] = F2
            pt[p, 0] = T0
            pt[p, 1] = T1
            pt[p, 2] = T2
        sums_body(b, pf, pt, pstart, weight, gravity, force, torque)
        if kick:
            if local_damping > 0.0:
                omega_body(b, quat, angmom, inertia, is_sphere, fixed_rot, bomega)
            kick_body(b, vel, angmom, quat, force, torque, bmass, is_sphere, fixed, fixed_rot,
                       fac, local_damping, bomega, vel, angmom)

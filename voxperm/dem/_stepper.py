"""The time loop (numba): kick, drift, neighbour rebuild, forces, kick; checks.

Called by :meth:`voxperm.dem.simulation.Simulation.run` in chunks of steps; all
state is passed in and returned, nothing is global.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._contact import (BOND_T, HERTZ, pair_constants, rigid_dashpots, series,
                       tangent_stiffnesses, wall_moduli)
from ._forces import HIST, gather, pair_forces
from ._motion import DRAG_COLUMNS, drag_factors, kick_drift_predict, omega_world
from ._neighbors import carry_history, reverse_list, verlet_list

# status codes returned by advance()
OK = 0
BLOWUP_OVERLAP = 1
BLOWUP_NONFINITE = 2
BLOWUP_ENERGY = 3

CHECK_EVERY = 32

# columns of the servo table (one row per wall)
SERVO_ON, SERVO_TARGET, SERVO_AREA, SERVO_GAIN, SERVO_VMAX = 0, 1, 2, 3, 4
SERVO_INTEGRAL_STEPS = 50.0


@nb.njit(cache=True)
def servo_walls(wf, wov, pbody, kn_b, wall_n, wall_kn, wall_v, servo, measured, dt, prad, rv_b,
                law, nu):
    """Servo control of the walls with ``servo[w, SERVO_ON] > 0``.

    The wall stress ``sigma = -(sum of grain forces on the wall) . n / A``
    (compression positive, ``n`` the wall's inward normal) is driven to the
    target by the wall velocity ``v n``, a proportional-integral law on the
    stress error ``e = sigma_target - sigma``::

        v = G (e + I / N_I),   G = alpha A / (K dt),   I = sum of e over steps

    ``K`` the summed stiffness of the wall's contacts (Hertz: their tangent
    stiffness at the current overlap; the proportional gain is
    PFC's and Yade's), ``N_I = SERVO_INTEGRAL_STEPS``; the integral lets the
    wall follow a bed that yields (whose stiffness is far below ``K``) and is
    reset when the error changes sign (no wind-up).  ``|v| <= vmax``; without
    contacts the wall advances at ``vmax``.  ``measured[w]`` gets (sigma, K,
    n_contacts, I) for every wall.
    """
    nw = wall_n.shape[0]
    for w in range(nw):
        f = 0.0
        K = 0.0
        nc = 0
        for p in range(wf.shape[0]):
            if wov[p, w] > 0.0:
                f += wf[p, w, 0] * wall_n[w, 0] + wf[p, w, 1] * wall_n[w, 1] + wf[p, w, 2] * wall_n[w, 2]
                b = pbody[p]
                if law == HERTZ:
                    es, gs = wall_moduli(kn_b[b], rv_b[b], nu)
                    K += tangent_stiffnesses(law, es, gs, prad[p], wov[p, w])[0]
                else:
                    K += kn_b[b] if wall_kn[w] <= 0.0 else series(kn_b[b], wall_kn[w])
                nc += 1
        area = servo[w, SERVO_AREA]
        sigma = -f / area if area > 0.0 else 0.0
        measured[w, 0] = sigma
        measured[w, 1] = K
        measured[w, 2] = nc
        if servo[w, SERVO_ON] <= 0.0:
            continue
        vmax = servo[w, SERVO_VMAX]
        e = servo[w, SERVO_TARGET] - sigma
        if K > 0.0:
            I = measured[w, 3]
            if I * e < 0.0:
                I = 0.0
            I += e
            measured[w, 3] = I
            v = servo[w, SERVO_GAIN] * area / (K * dt) * (e + I / SERVO_INTEGRAL_STEPS)
            v = min(vmax, max(-vmax, v))
        else:
            measured[w, 3] = 0.0
            v = vmax
        for a in range(3):
            wall_v[w, a] = v * wall_n[w, a]


@nb.njit(cache=True)
def _max_disp2(ppos, ref, box, periodic):
    best = 0.0
    for i in range(ppos.shape[0]):
        s = 0.0
        for a in range(3):
            d = ppos[i, a] - ref[i, a]
            if periodic[a]:
                d -= box[a] * np.rint(d / box[a])
            s += d * d
        if s > best:
            best = s
    return best


@nb.njit(cache=True)
def list_bounds(ppos, prad, lo, hi, periodic, pad):
    """Cell-grid bounds: the box on periodic axes, the pebbles' extent otherwise."""
    glo = lo.copy()
    ghi = hi.copy()
    for a in range(3):
        if not periodic[a]:
            mn = np.inf
            mx = -np.inf
            for i in range(ppos.shape[0]):
                mn = min(mn, ppos[i, a])
                mx = max(mx, ppos[i, a])
            glo[a] = mn - pad
            ghi[a] = mx + pad
    return glo, ghi


@nb.njit(cache=True)
def build_list(ppos, prad, pbody, lo, hi, periodic, skin, cell, start_old, nbr_old, hist_old, bpos,
               pstart, brad):
    glo, ghi = list_bounds(ppos, prad, lo, hi, periodic, 1e-12 + 0.5 * cell)
    start, nbr = verlet_list(ppos, prad, pbody, glo, ghi, periodic, skin, cell, bpos, pstart, brad)
    hist = np.zeros((nbr.shape[0], HIST))
    carry_history(start_old, nbr_old, hist_old, start, nbr, hist)
    rstart, rk = reverse_list(start, nbr, ppos.shape[0])
    return start, nbr, hist, rstart, rk


DAMPED_MARGIN = 0.8
"""The step is at most this share of the damped stability limit (see :func:`critical_dt`)."""


@nb.njit(cache=True, inline="always")
def damped_limit_factor(zeta):
    """``sqrt(1 + 4 zeta^2) - 2 zeta``: the stable step of this engine's integrator for an
    oscillator of damping ratio ``zeta``, as a share of the undamped ``2 / w``.

    The dashpots act on the velocity predicted at the end of the step with the previous
    step's acceleration (:func:`voxperm.dem._motion.kick_drift_predict`); the amplification matrix of
    that velocity-Verlet step has spectral radius 1 at this step, which is the
    central-difference limit ``sqrt(1 + zeta^2) - zeta`` (Belytschko, Liu & Moran 2000,
    Nonlinear Finite Elements, sec. 6.2) with the damping doubled: 0.66 at zeta = 0.22
    (restitution 0.5), 0.24 at zeta = 1 (critical damping: e = 0, wet grains).  One
    sphere resting on a floor, bisected in the engine itself, is stable to within 1e-3 of
    this step for zeta from 0.03 to 1 (``tests/test_dem_timestep.py`` checks 3 % either
    side)."""
    return math.sqrt(1.0 + 4.0 * zeta * zeta) - 2.0 * zeta


@nb.njit(cache=True)
def critical_dt(pbody, prad, pstart, mass, inertia, is_sphere, fixed_rot, bradius, kn_b, ks_b,
                zeta_b, start, nbr, ov, hist, wov, wall_kn, pconst, rv_b, law, nu, safety):
    """The automatic time step: over bodies, the smaller of ``safety / w`` and
    ``DAMPED_MARGIN * sqrt(2) * damped_limit_factor(z) / w``.

    ``w^2 = k_t / m + k_r / I_min`` with ``k_t`` the body's summed contact stiffness
    (translation, ``ks * lever^2`` for rotation; Hertz: the tangent stiffnesses at the
    current overlaps, see :func:`voxperm.dem._contact.tangent_stiffnesses`); a body
    without contacts counts one contact with a rigid wall.  ``sqrt(2) / w`` is about the
    undamped limit of a body against a neighbour moving the other way (both bounds are
    conservative: dry beds diverge above a safety of about 0.9).  ``z`` is the body's
    damping ratio: that of its most damped contact, or, when larger, that of its
    contacts together in one direction, ``c / sqrt(2 m k) / sqrt(3)`` with ``c`` and ``k``
    its summed normal (or tangential) dashpots and springs (n equal contacts of ratio
    zeta spread over three directions: ``sqrt(n / 3) zeta``).  Dry beds of equal
    spheres of restitution 0.5 are at ``safety / w`` once at rest, though the bound binds
    now and then while they deposit (150 spheres: another realisation, porosity 0.437
    against 0.439); beds with walls and mixed sizes may take a few per cent smaller steps
    at rest (a light grain among heavy ones
    counts as damped against moving partners); dense dry clump beds, whose grains touch
    through several pebble pairs, get steps about 20 % smaller; critically damped
    (wet) beds get steps 3-5 times smaller, without which they chatter instead of
    settling.  See :mod:`voxperm.dem.timestep`."""
    nb_ = mass.shape[0]
    kt = np.zeros(nb_)
    kr = np.zeros(nb_)
    kn_sum = np.zeros(nb_)
    cn_sum = np.zeros(nb_)
    cs_sum = np.zeros(nb_)
    zmax = np.zeros(nb_)
    for i in range(prad.shape[0]):
        bi = pbody[i]
        for k in range(start[i], start[i + 1]):
            if ov[k] <= 0.0 and hist[k, BOND_T] <= 0.0:
                continue
            bj = pbody[nbr[k]]
            kn, ks = tangent_stiffnesses(law, pconst[k, 0], pconst[k, 1], pconst[k, 6], ov[k])
            if law == HERTZ:
                cn, cs = pconst[k, 2] * math.sqrt(kn), pconst[k, 3] * math.sqrt(ks)
            else:
                cn, cs = pconst[k, 2], pconst[k, 3]
            z = 0.5 * (zeta_b[bi] + zeta_b[bj])
            for b in (bi, bj):
                kt[b] += kn + ks
                kr[b] += ks * bradius[b] ** 2
                kn_sum[b] += kn
                cn_sum[b] += cn
                cs_sum[b] += cs
                zmax[b] = max(zmax[b], z)
        for w in range(wov.shape[1]):
            if wov[i, w] > 0.0:
                if law == HERTZ:
                    es, gs = wall_moduli(kn_b[bi], rv_b[bi], nu)
                    kn, ks = tangent_stiffnesses(law, es, gs, prad[i], wov[i, w])
                else:
                    kn = kn_b[bi] if wall_kn[w] <= 0.0 else series(kn_b[bi], wall_kn[w])
                    ks = ks_b[bi]
                cn, cs = rigid_dashpots(law, zeta_b[bi], mass[bi], kn, ks)
                kt[bi] += kn + ks
                kr[bi] += ks * bradius[bi] ** 2
                kn_sum[bi] += kn
                cn_sum[bi] += cn
                cs_sum[bi] += cs
                zmax[bi] = max(zmax[bi], zeta_b[bi])
    best = np.inf
    best_damped = np.inf
    for b in range(nb_):
        k_t = kt[b]
        k_r = kr[b]
        k_n, c_n, c_s = kn_sum[b], cn_sum[b], cs_sum[b]
        if k_t == 0.0:
            if law == HERTZ:
                es, gs = wall_moduli(kn_b[b], rv_b[b], nu)
                kn, ks = tangent_stiffnesses(law, es, gs, rv_b[b], 0.0)
            else:
                kn = kn_b[b]
                ks = ks_b[b]
            k_t = kn + ks
            k_r = ks * bradius[b] ** 2
            k_n = kn
            c_n, c_s = rigid_dashpots(law, zeta_b[b], mass[b], kn, ks)
            zmax[b] = zeta_b[b]
        w2 = k_t / mass[b]
        if not fixed_rot[b]:
            imin = inertia[b, 0] if is_sphere[b] else min(inertia[b, 0], min(inertia[b, 1], inertia[b, 2]))
            w2 += k_r / imin
        if w2 > 0.0:
            z = zmax[b]
            if k_n > 0.0:
                z = max(z, c_n / math.sqrt(6.0 * mass[b] * k_n))
            if k_t > k_n:
                z = max(z, c_s / math.sqrt(6.0 * mass[b] * (k_t - k_n)))
            inv_w = 1.0 / math.sqrt(w2)
            best = min(best, inv_w)
            best_damped = min(best_damped, DAMPED_MARGIN * math.sqrt(2.0) * damped_limit_factor(z) * inv_w)
    return min(safety * best, best_damped)


@nb.njit(cache=True)
def _check(vel, ppos, prad, nbr, start, ov, max_overlap):
    for b in range(vel.shape[0]):
        for a in range(3):
            if not math.isfinite(vel[b, a]):
                return BLOWUP_NONFINITE, float(b)
    worst = 0.0
    for i in range(prad.shape[0]):
        for k in range(start[i], start[i + 1]):
            if ov[k] > 0.0:
                r = min(prad[i], prad[nbr[k]])
                worst = max(worst, ov[k] / r)
    if worst > max_overlap:
        return BLOWUP_OVERLAP, worst
    return OK, worst


@nb.njit(cache=True)
def advance(nsteps, dt, t, step, bodies, pebbles, nlist, walls, fluid, gravity,
            lo, hi, periodic, skin, cell, safety, auto_dt, max_overlap, ke_limit, contact,
            final_omega=True):
    """Run ``nsteps`` velocity-Verlet steps.  Returns
    ``(status, info, dt, t, step, nlist)``; ``status`` is OK or a BLOWUP code
    (then ``step`` is the failing step and ``info`` the offending value).
    ``contact`` = (law, Poisson ratio), see :mod:`voxperm.dem._contact`.
    ``final_omega``: set the angular velocities from the final angular momenta at the
    end (what a caller reads); False leaves the loop's own, so a run split into calls
    continues exactly as one call (the local damping takes its sign from them)."""
    (pos, vel, angmom, quat, force, torque, omega, mass, inertia, weight, drag_d, drag_coef, bradius,
     kn_b, ks_b, zeta_b, mu_b, mur_b, is_sphere, fixed, fixed_rot, pstart) = bodies
    ppos, prad, pbody, poff, pf, pt = pebbles
    start, nbr, hist, rstart, rk, pconst, fc, tq, ov, ref = nlist
    wall_p, wall_n, wall_v, wall_kn, wall_mu, whist, wf, wov, servo, measured = walls
    any_servo = False
    for w in range(servo.shape[0]):
        if servo[w, SERVO_ON] > 0.0:
            any_servo = True
    fluid_rho, fluid_mu, local_damping = fluid[0], fluid[1], fluid[2]
    law = int(contact[0])
    nu = contact[1]
    rv_b = 0.5 * drag_d
    box = hi - lo
    status = OK
    info = 0.0
    vpred = np.empty_like(vel)
    lpred = np.empty_like(angmom)
    fac = np.empty((vel.shape[0], DRAG_COLUMNS))
    motion = (pstart, weight, gravity, force, torque, vel, angmom, quat, inertia, is_sphere, fixed,
              fixed_rot, fac, local_damping)
    h_rot = -1.0
    for s in range(nsteps):
        h = 0.5 * dt
        # drag factors: refreshed every CHECK_EVERY steps (the finite-Reynolds
        # factor follows the speed with that lag) and whenever dt changes
        if h != h_rot or step % CHECK_EVERY == 0:
            drag_factors(vel, mass, inertia, is_sphere, drag_d, drag_coef, fluid_rho, fluid_mu, h,
                         fac, h != h_rot)
            h_rot = h
        # half kick, drift, pebbles, and the velocities predicted at the end of the step
        # (for the dashpots); the largest pebble displacement since the list was built
        disp2 = kick_drift_predict(pos, vel, angmom, quat, force, torque, mass, inertia,
                                   is_sphere, fixed, fixed_rot, fac, local_damping, omega, dt, lo,
                                   hi, periodic, pstart, poff, ppos, vpred, lpred, ref)
        for w in range(wall_p.shape[0]):
            for a in range(3):
                wall_p[w, a] += wall_v[w, a] * dt
        rebuilt = False
        if 4.0 * disp2 > skin * skin:
            start, nbr, hist, rstart, rk = build_list(ppos, prad, pbody, lo, hi, periodic, skin,
                                                      cell, start, nbr, hist, pos, pstart,
                                                      bradius)
            pconst = pair_constants(pbody, prad, nbr, start, mass, kn_b, ks_b, zeta_b, mu_b, mur_b,
                                    rv_b, law, nu)
            K = nbr.shape[0]
            fc = np.zeros((K, 3))
            tq = np.zeros((K, 6))
            ov = np.ones(K)      # "was touching": the first evaluation clears stale history
            ref = ppos.copy()
            rebuilt = True
        pair_forces(ppos, prad, pbody, pos, vpred, omega, is_sphere, pconst, start, nbr, hist, fc, tq, ov,
                    box, periodic, dt, law)
        # pebble sums, wall contacts, body sums and the closing half kick
        gather(ppos, prad, pbody, pos, vpred, omega, mass, kn_b, ks_b, zeta_b, mu_b, mur_b,
               start, rstart, rk, fc, tq, ov, hist, wall_p, wall_n, wall_v, wall_kn, wall_mu,
               whist, wf, wov, box, periodic, dt, pf, pt, rv_b, law, nu, motion, True)
        if any_servo:
            servo_walls(wf, wov, pbody, kn_b, wall_n, wall_kn, wall_v, servo, measured, dt, prad,
                        rv_b, law, nu)
        t += dt
        step += 1
        if rebuilt or step % CHECK_EVERY == 0:
            status, info = _check(vel, ppos, prad, nbr, start, ov, max_overlap)
            if status == OK and ke_limit > 0.0:
                ke = 0.0
                for b in range(vel.shape[0]):
                    ke += 0.5 * mass[b] * (vel[b, 0] ** 2 + vel[b, 1] ** 2 + vel[b, 2] ** 2)
                if ke > ke_limit:
                    status = BLOWUP_ENERGY
                    info = ke
            if status != OK:
                break
        if auto_dt and (rebuilt or step % CHECK_EVERY == 0):
            dt = critical_dt(pbody, prad, pstart, mass, inertia, is_sphere, fixed_rot,
                             bradius, kn_b, ks_b, zeta_b, start, nbr, ov, hist, wov, wall_kn,
                             pconst, rv_b, law, nu, safety)
    if final_omega:
        omega_world(quat, angmom, inertia, is_sphere, fixed_rot, omega)
    return status, info, dt, t, step, (start, nbr, hist, rstart, rk, pconst, fc, tq, ov, ref)

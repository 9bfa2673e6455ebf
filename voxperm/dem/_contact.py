"""The contact law: linear spring-dashpot with Coulomb friction and rolling resistance.

Everything a contact does is in :func:`linear_contact`; the pair and wall loops
in :mod:`voxperm.dem._forces` only gather the geometry and velocities and call it.
Change the law here.

Conventions for one contact between a particle *i* and a partner *j* (another
pebble or a wall):

* ``n`` is the unit normal from *i* towards *j*, ``overlap`` > 0 the
  interpenetration, ``vrel`` the velocity of *i* relative to *j* at the contact
  point, ``wrel`` the relative angular velocity.
* Normal force on *i*: ``-(kn*overlap + cn*vn) n`` with ``vn = vrel.n`` (> 0 when
  approaching).  The dashpot acts in tension too (PFC's "full" dashpot mode), so
  the coefficient of restitution is exactly ``exp(-pi zeta / sqrt(1 - zeta^2))``.
* Tangential: the stored spring displacement ``xi`` is first rotated into the
  current tangent plane (its length kept), then incremented by ``vt*dt``; force
  ``-ks xi - ct vt`` limited to ``mu*max(fn, 0)``.  On slip the spring is reset
  to the value consistent with the limit (as LAMMPS' ``hooke/history``).
* Rolling resistance (optional, ``mur > 0``): an elastic-plastic spring moment
  (Ai et al. 2011, type C without viscous part): ``kr = 2.25 kn mur^2 R*^2``,
  moment on *i* ``-kr * integral(wrel_t dt)`` limited to ``mur R* fn``.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def damping_ratio(restitution):
    """Critical damping ratio zeta of a linear dashpot giving restitution e."""
    if restitution >= 1.0:
        return 0.0
    if restitution <= 0.0:
        return 1.0
    le = math.log(restitution)
    return -le / math.sqrt(math.pi * math.pi + le * le)


@nb.njit(cache=True, inline="always")
def linear_contact(n0, n1, n2, overlap, v0, v1, v2, w0, w1, w2, dt, kn, ks, cn, ct, mu,
                   mur, rstar, hist, k):
    """Force and rolling moment on particle *i* from one contact.

    Parameters
    ----------
    n0, n1, n2 : unit normal from *i* to *j*.
    overlap : float, > 0.
    v0, v1, v2 / w0, w1, w2 : relative velocity at the contact point and
        relative angular velocity (*i* minus *j*).
    dt : time step (0 leaves the tangential spring unchanged).
    kn, ks : normal and tangential stiffness of the contact (N/m).
    cn, ct : normal and tangential dashpot coefficients (kg/s),
        ``2 zeta sqrt(meff k)`` (see :func:`dashpots`).
    mu, mur : sliding and rolling friction coefficients.
    rstar : effective rolling radius ``ri rj / (ri + rj)`` (``ri`` for a wall).
    hist, k : history row ``hist[k]`` = tangential spring (0:3) and rolling
        moment (3:6), updated in place.

    Returns
    -------
    (fn, f0, f1, f2, m0, m1, m2) : normal force magnitude (positive in
    compression), force and rolling moment on *i*.
    """
    vn = v0 * n0 + v1 * n1 + v2 * n2
    fn = kn * overlap + cn * vn
    vt0 = v0 - vn * n0
    vt1 = v1 - vn * n1
    vt2 = v2 - vn * n2
    # rotate the stored spring into the current tangent plane, keeping its length
    x0 = hist[k, 0]
    x1 = hist[k, 1]
    x2 = hist[k, 2]
    old = x0 * x0 + x1 * x1 + x2 * x2
    if old > 0.0:
        xn = x0 * n0 + x1 * n1 + x2 * n2
        x0 -= xn * n0
        x1 -= xn * n1
        x2 -= xn * n2
        new = x0 * x0 + x1 * x1 + x2 * x2
        if new > 0.0:
            s = math.sqrt(old / new)
            x0 *= s
            x1 *= s
            x2 *= s
    x0 += vt0 * dt
    x1 += vt1 * dt
    x2 += vt2 * dt
    f0 = -ks * x0 - ct * vt0
    f1 = -ks * x1 - ct * vt1
    f2 = -ks * x2 - ct * vt2
    fmax = mu * fn if fn > 0.0 else 0.0
    ft2 = f0 * f0 + f1 * f1 + f2 * f2
    if ft2 > fmax * fmax:
        ft = math.sqrt(ft2)
        s = fmax / ft
        f0 *= s
        f1 *= s
        f2 *= s
        if ks > 0.0:
            x0 = -(f0 + ct * vt0) / ks
            x1 = -(f1 + ct * vt1) / ks
            x2 = -(f2 + ct * vt2) / ks
        else:
            x0 = 0.0
            x1 = 0.0
            x2 = 0.0
    hist[k, 0] = x0
    hist[k, 1] = x1
    hist[k, 2] = x2
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    if mur > 0.0:
        wn = w0 * n0 + w1 * n1 + w2 * n2
        kr = 2.25 * kn * mur * mur * rstar * rstar
        mn = hist[k, 3] * n0 + hist[k, 4] * n1 + hist[k, 5] * n2
        m0 = hist[k, 3] - mn * n0 - kr * (w0 - wn * n0) * dt
        m1 = hist[k, 4] - mn * n1 - kr * (w1 - wn * n1) * dt
        m2 = hist[k, 5] - mn * n2 - kr * (w2 - wn * n2) * dt
        mmax = mur * rstar * fn if fn > 0.0 else 0.0
        mm = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
        if mm > mmax and mm > 0.0:
            s = mmax / mm
            m0 *= s
            m1 *= s
            m2 *= s
        hist[k, 3] = m0
        hist[k, 4] = m1
        hist[k, 5] = m2
    return fn, -fn * n0 + f0, -fn * n1 + f1, -fn * n2 + f2, m0, m1, m2


@nb.njit(cache=True, inline="always")
def dashpots(zeta, meff, kn, ks):
    """Normal and tangential dashpot coefficients ``2 zeta sqrt(meff k)``."""
    return 2.0 * zeta * math.sqrt(meff * kn), 2.0 * zeta * math.sqrt(meff * ks)


@nb.njit(cache=True, parallel=True)
def pair_constants(pbody, prad, nbr, start, bmass, kn_b, ks_b, zeta_b, mu_b, mur_b):
    """Per-pair contact constants, computed once per neighbour-list build:
    columns kn, ks, cn, ct, mu, mur, rstar (the combination rules live here:
    stiffnesses in series, mean damping ratio, smaller friction)."""
    n = prad.shape[0]
    out = np.empty((nbr.shape[0], 7))
    for i in nb.prange(n):
        bi = pbody[i]
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            bj = pbody[j]
            kn = series(kn_b[bi], kn_b[bj])
            ks = series(ks_b[bi], ks_b[bj])
            meff = bmass[bi] * bmass[bj] / (bmass[bi] + bmass[bj])
            cn, ct = dashpots(0.5 * (zeta_b[bi] + zeta_b[bj]), meff, kn, ks)
            out[k, 0] = kn
            out[k, 1] = ks
            out[k, 2] = cn
            out[k, 3] = ct
            out[k, 4] = min(mu_b[bi], mu_b[bj])
            out[k, 5] = min(mur_b[bi], mur_b[bj])
            out[k, 6] = prad[i] * prad[j] / (prad[i] + prad[j])
    return out


@nb.njit(cache=True, inline="always")
def series(a, b):
    """Two springs in series (per-particle stiffnesses to a contact stiffness)."""
    if a <= 0.0 or b <= 0.0:
        return 0.0
    return a * b / (a + b)


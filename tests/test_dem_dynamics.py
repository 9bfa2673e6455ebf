"""Conservation laws and rigid-body rotation of the DEM integrator."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from voxperm.dem import Assembly, Material, Settings, Simulation, Walls, ellipsoid_clump
from voxperm.geometry import quat_to_matrix
from voxperm.dem.pluviation import _rsa

R = 4.5e-6


def test_elastic_gas_energy():
    # 500 frictionless, undamped spheres in a rigid box, no gravity: velocity
    # Verlet has no secular energy drift; the error per collision is O(dt^2)
    # and of random sign.  Issue target: |drift| < 0.1 % over 100k steps.
    rng = np.random.default_rng(7)
    L = 100e-6          # solid fraction 0.2
    pos, _ = _rsa(np.full(500, R), [0, 0, 0], [L, L, L], False, rng)
    mat = Material(kn=1.0, restitution=1.0, friction=0.0)
    asm = Assembly.spheres(pos, R, mat)
    asm.velocity[:] = rng.normal(0, 1e-3, (500, 3))
    sim = Simulation(asm, Walls.box([0, 0, 0], [L, L, L]), settings=Settings(gravity=(0, 0, 0)))
    e0 = sim.energy()["total"]
    n_coll = 0
    for _ in range(10):
        sim.run(10_000)
        n_coll += len(sim.pair_contacts()["i"])
    e1 = sim.energy()["total"]
    assert sim.step == 100_000
    assert n_coll > 0, "the gas must collide"
    assert abs(e1 - e0) / e0 < 1e-3


def _free_clump(omega_body, wdt=2e-3):
    shp = ellipsoid_clump(4 * R, 2 * R, 1 * R, 20)
    mat = Material(kn=1.0)
    rng = np.random.default_rng(1)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    asm = Assembly.from_shapes([shp], [[0, 0, 0]], [q], material=mat, class_names=["plate"])
    Rm = quat_to_matrix(q)
    asm.angular_velocity[0] = Rm @ np.asarray(omega_body, float)
    w = np.linalg.norm(omega_body)
    sim = Simulation(asm, settings=Settings(gravity=(0, 0, 0), dt=wdt / w))
    return sim, shp


def test_free_clump_conserves_energy_and_momentum():
    # Splitting rotation (Dullweber et al. 1997): space-frame angular momentum
    # is exact to round-off, the energy error is O((w dt)^2) and bounded; with
    # w dt = 2e-3 it stays below 1e-6 of the energy over 1e5 steps.
    sim, shp = _free_clump([3.0, 1.0, 2.0])
    L0 = sim.angmom[0].copy()
    E0 = sim.energy()["rotational"]
    worst = 0.0
    for _ in range(20):
        sim.run(5_000)
        worst = max(worst, abs(sim.energy()["rotational"] - E0) / E0)
        # L recomputed from the body-frame rotation (R I R^T omega)
        Rm = quat_to_matrix(sim.quat[0])
        om = sim.angular_velocity()[0]
        L = Rm @ (sim.inertia[0] * (Rm.T @ om))
        assert np.allclose(L, L0, rtol=1e-10, atol=1e-10 * np.linalg.norm(L0))
    assert worst < 1e-6
    assert sim.step == 100_000


def _euler_reference(I, w0, t):
    def f(_, w):
        return [(I[1] - I[2]) / I[0] * w[1] * w[2], (I[2] - I[0]) / I[1] * w[2] * w[0],
                (I[0] - I[1]) / I[2] * w[0] * w[1]]
    return solve_ivp(f, (0, t[-1]), w0, t_eval=t, rtol=1e-11, atol=1e-14).y.T


def test_intermediate_axis_flips_as_euler_equations_say():
    # Rotation about the intermediate axis is unstable (tennis-racket theorem):
    # omega_2 reverses periodically; the body-frame angular velocity must follow
    # Euler's equations (reference: scipy to 1e-11) through the flips.
    w0 = np.array([1e-3, 1.0, 1e-3]) * 2e4
    sim, shp = _free_clump(w0, wdt=1e-3)
    I = sim.inertia[0]
    times, body = [0.0], [w0.copy()]
    for _ in range(40):
        sim.run(1000)
        Rm = quat_to_matrix(sim.quat[0])
        body.append(Rm.T @ sim.angular_velocity()[0])
        times.append(sim.t)
    body = np.array(body)
    ref = _euler_reference(I, w0, np.array(times))
    assert body[:, 1].min() < -0.9 * w0[1], "omega_2 must reverse"
    err = np.abs(body - ref).max() / np.linalg.norm(w0)
    assert err < 1e-2


@pytest.mark.parametrize("axis", [0, 2])
def test_major_and_minor_axes_are_stable(axis):
    w0 = np.full(3, 1e-3)
    w0[axis] = 1.0
    w0 *= 2e4
    sim, _ = _free_clump(w0, wdt=1e-3)
    for _ in range(20):
        sim.run(2000)
        Rm = quat_to_matrix(sim.quat[0])
        wb = Rm.T @ sim.angular_velocity()[0]
        assert wb[axis] / w0[axis] > 0.99

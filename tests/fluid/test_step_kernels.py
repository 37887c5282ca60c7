"""The fused numba kernels of the fluid step (fluid/_step_kernels.py) and the pipelined
smoother (fluid/_pressure_kernels.py) against the numpy code they replace.

Kernels with the same operations in the same order must agree bit for bit; where a kernel
multiplies by 1/h instead of dividing by h, or calls libm's exp/log instead of numpy's, the
tolerance is round-off, stated at each check.  The numpy references of the solver's small
stages are the code the kernels replaced, written out here."""
import numpy as np
import pytest

from fluid import _pressure_kernels as pressure_kernels
from fluid import _step_kernels as step_kernels
from fluid import advection
from fluid.constants import GRAVITY_M_S2
from fluid.contributions import FaceDensities, Gravity
from fluid.solid_force import cell_force_density, solid_face_force
from fluid.stencils import avg_bwd, diff_bwd, diff_fwd
from fluid.viscous import viscous_force

BUILDS = pytest.mark.parametrize("build", [step_kernels.SERIAL, step_kernels.PARALLEL], ids=["serial", "parallel"])
SHAPE = (11, 10, 9)  # padded: every index class (ghost, boundary, interior) along every axis
INNER = (slice(2, -2),) * 3  # the nodes the momentum stencil reaches


def _fields(seed):
    rng = np.random.default_rng(seed)
    return rng, [rng.normal(size=SHAPE) for _ in range(3)]


@BUILDS
@pytest.mark.parametrize("limiter", list(advection.LIMITERS))
def test_momentum_stage_matches_numpy_transport_and_viscous(monkeypatch, build, limiter):
    """rho* and (rho u)* of the fused stage against transport_momentum + viscous_force + body
    force - grad p.  The kernel multiplies differences by 1/h where numpy divides by h (<= 1 ulp per
    operation) and sums the ~30 terms of a node in another grouping: 1e-14 of the largest
    term's size is round-off; a wrong stencil entry is O(1) off."""
    monkeypatch.setattr(step_kernels, "kernels", lambda: build)
    rng, velocity = _fields(1)
    velocity[1][3:5] = 0.0  # ties and flat stretches exercise the limiter's s = 0 branch
    rho_face = [rng.uniform(1.2, 1000.0, size=SHAPE) for _ in range(3)]
    mu = rng.uniform(1.8e-5, 1e-3, size=SHAPE)
    pressure = rng.normal(size=SHAPE)
    body_force = [rng.normal(size=SHAPE) for _ in range(3)]
    h, dt = (0.1, 0.2, 0.15), 1e-3
    rho_new, momentum_new = advection.momentum_stage(velocity, rho_face, pressure, mu, body_force, dt, h, limiter)
    rho_ref, momentum_ref = advection.transport_momentum(velocity, rho_face, dt, h, limiter)
    visc = viscous_force(velocity, mu, h)
    for a in range(3):
        momentum_ref[a] += dt * (visc[a] + body_force[a] - diff_bwd(pressure, a) / h[a])
        np.testing.assert_allclose(rho_new[a][INNER], rho_ref[a][INNER], rtol=1e-14 * 1000)
        scale = np.max(np.abs(momentum_ref[a][INNER]))
        np.testing.assert_allclose(momentum_new[a][INNER], momentum_ref[a][INNER], rtol=0, atol=1e-14 * scale)
        # Outer layers: the input rho and rho u (finite placeholders the ghost filler replaces).
        outer = np.ones(SHAPE, bool)
        outer[INNER] = False
        assert np.array_equal(rho_new[a][outer], rho_face[a][outer])
        assert np.array_equal(momentum_new[a][outer], (rho_face[a] * velocity[a])[outer])


@BUILDS
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_vof_sweep_matches_numpy_twin(monkeypatch, build, axis):
    """phi after one sweep and the face fluxes: THINC's exp/log from libm (numba) and from
    numpy's own routines differ by an ulp or so; on fractions in [0, 1] that is 1e-15, so
    1e-14 absolute is round-off.  Interface cells, full/empty cells and both flow signs occur."""
    monkeypatch.setattr(step_kernels, "kernels", lambda: build)
    rng = np.random.default_rng(10 + axis)
    phi = np.clip(rng.uniform(-0.5, 1.5, size=SHAPE), 0.0, 1.0)
    full = (phi > 0.5).astype(float)
    u_axis = rng.normal(size=SHAPE)
    u_axis[2:4] = 0.0
    h = (0.5, 0.4, 0.3)
    dt = 0.45 * h[axis] / np.max(np.abs(u_axis))
    phi_new, flux, clipped = advection.vof_sweep(phi, full, u_axis, axis, dt, h)
    phi_ref, flux_ref, clipped_ref = advection.vof_sweep_numpy(phi, full, u_axis, axis, dt, h)
    cells = [slice(None)] * 3
    cells[axis] = slice(2, -2)
    faces = [slice(None)] * 3
    faces[axis] = slice(1, -2)
    np.testing.assert_allclose(phi_new[tuple(cells)], phi_ref[tuple(cells)], rtol=0, atol=1e-14)
    np.testing.assert_allclose(flux[tuple(faces)], flux_ref[tuple(faces)], rtol=0, atol=1e-14)
    np.testing.assert_allclose(clipped[tuple(cells)], clipped_ref[tuple(cells)], rtol=0, atol=1e-14)
    # With the indicator c the wrong way round (1 - H(phi - 1/2)) the Weymouth-Yue bounds no
    # longer hold and the clip acts: `clipped` is the unclipped update minus phi_new, of the
    # sign of the side it was clipped on, in both builds alike.
    phi_new, _, clipped = advection.vof_sweep(phi, 1.0 - full, u_axis, axis, dt, h)
    phi_ref, _, clipped_ref = advection.vof_sweep_numpy(phi, 1.0 - full, u_axis, axis, dt, h)
    inside = tuple(cells)
    np.testing.assert_allclose(clipped[inside], clipped_ref[inside], rtol=0, atol=1e-14)
    assert np.count_nonzero(clipped[inside] > 0.0) > 0 and np.count_nonzero(clipped[inside] < 0.0) > 0
    assert np.all(phi_new[inside][clipped[inside] > 0.0] == 1.0)
    assert np.all(phi_new[inside][clipped[inside] < 0.0] == 0.0)


@BUILDS
def test_small_stage_kernels_match_the_numpy_they_replaced(build):
    """Same operations in the same order: bit for bit."""
    k = build
    rng, velocity = _fields(2)
    phi = rng.uniform(size=SHAPE)
    alpha = np.where(rng.uniform(size=SHAPE) < 0.5, 0.0, rng.uniform(size=SHAPE))
    forced = alpha * rng.uniform(size=SHAPE)
    rho_solid = rng.uniform(2000.0, 3000.0, size=SHAPE)
    u_solid = [rng.normal(size=SHAPE) for _ in range(3)]
    rw, ra, mw, ma, ms = 998.2, 1.204, 1.002e-3, 1.813e-5, 2e-3

    rho, rho_fluid, mu = (np.empty(SHAPE) for _ in range(3))
    k.cell_properties(phi, alpha, rho_solid, rw, ra, mw, ma, ms, rho, rho_fluid, mu)
    fluid_ref = phi * rw + (1.0 - phi) * ra
    assert np.array_equal(rho_fluid, fluid_ref)
    assert np.array_equal(rho, alpha * rho_solid + (1.0 - alpha) * fluid_ref)
    assert np.array_equal(mu, alpha * ms + (1.0 - alpha) * (phi * mw + (1.0 - phi) * ma))

    for a in range(3):
        alpha_face, u_face, forced_face = (np.empty(SHAPE) for _ in range(3))
        k.solid_on_faces(alpha, u_solid[a], forced, a, alpha_face, u_face, forced_face)
        alpha_low = np.roll(alpha, 1, axis=a)
        weight = alpha_low + alpha
        weighted = alpha_low * np.roll(u_solid[a], 1, axis=a) + alpha * u_solid[a]
        assert np.array_equal(alpha_face, 0.5 * weight)
        assert np.array_equal(u_face, np.where(weight > 0, weighted / np.where(weight > 0, weight, 1.0), 0.0))
        assert np.array_equal(forced_face, 0.5 * (np.roll(forced, 1, axis=a) + forced))

        out = np.empty(SHAPE)
        k.forcing(velocity[a], forced_face, u_face, out)
        assert np.array_equal(out, (1.0 - forced_face) * velocity[a] + forced_face * u_face)

        dp = rng.normal(size=SHAPE)
        rho_face = rng.uniform(1.0, 1000.0, size=SHAPE)
        k.project_axis(velocity[a], rho_face, dp, 1e-3, 0.1, a, out)
        assert np.array_equal(out, velocity[a] - 1e-3 / rho_face * diff_bwd(dp, a) / 0.1)

        # The face densities (stencils.avg_bwd), the gravity contribution on them, and the
        # Shu-Osher stage means, which for SSP-RK2's a = b = 1/2 are the Heun mean of the step.
        face, fluid_face = np.empty(SHAPE), np.empty(SHAPE)
        k.face_means(rho, rho_fluid, a, face, fluid_face)
        assert np.array_equal(face, avg_bwd(rho, a))
        assert np.array_equal(fluid_face, avg_bwd(rho_fluid, a))
        faces = FaceDensities((face,) * 3, (fluid_face,) * 3, (face,) * 3)
        force = Gravity((0.0, 0.0, -GRAVITY_M_S2)).face_force_density(faces)
        assert np.array_equal(force[2], avg_bwd(rho_fluid, a) * -GRAVITY_M_S2)
        rho_stage, momentum_stage = rng.uniform(1.0, 1000.0, size=SHAPE), rng.normal(size=SHAPE)
        rho_end = np.empty(SHAPE)
        k.stage_mean(rho_face, rho_stage, 0.5, 1.0, rho_end)
        assert np.array_equal(rho_end, 0.5 * (rho_face + rho_stage))
        k.stage_velocity(rho_face, velocity[a], momentum_stage, rho_end, 0.5, 1.0, out)
        assert np.array_equal(out, 0.5 * (rho_face * velocity[a] + momentum_stage) / rho_end)
        k.stage_mean(rho_face, rho_stage, 0.75, 1.0 / 3.0, rho_end)
        assert np.array_equal(rho_end, 0.75 * (rho_face + 1.0 / 3.0 * rho_stage))

    h = (0.1, 0.2, 0.15)
    out = np.empty(SHAPE)
    k.divergence(*velocity, *h, out)
    below_last = (slice(0, -1),) * 3
    assert np.array_equal(out[below_last], sum(diff_fwd(velocity[a], a) / h[a] for a in range(3))[below_last])

    forced_face = [avg_bwd(forced, a) for a in range(3)]
    u_face = [avg_bwd(u_solid[a], a) for a in range(3)]
    interior = tuple(slice(2, n - 3) for n in SHAPE)
    inner_shape = tuple(n - 5 for n in SHAPE)
    rate, nu = np.empty(inner_shape), np.empty(inner_shape)
    k.stable_dt_rates(*velocity, *forced_face, *u_face, mu, rho, *h, rate, nu)
    rate_ref = np.zeros(inner_shape)
    nu_ref = mu / rho
    for a in range(3):
        speed = np.abs((1.0 - forced_face[a]) * velocity[a] + forced_face[a] * u_face[a])
        rate_ref += np.maximum(speed, np.abs(np.roll(speed, -1, axis=a)))[interior] / h[a]
        nu_ref = np.maximum(nu_ref, np.maximum(mu, np.roll(mu, 1, axis=a)) / (0.5 * (rho + np.roll(rho, 1, axis=a))))
    assert np.array_equal(rate, rate_ref)
    assert np.array_equal(nu, nu_ref[interior])


@BUILDS
@pytest.mark.parametrize("with_before", [False, True])
def test_solid_force_kernel_matches_face_and_cell_functions(build, with_before):
    """solid_force_axis = cell_force_density(solid_face_force(...)) on the cells two layers
    inside, bit for bit (the same operations in the same order)."""
    rng, velocity = _fields(3)
    alpha = np.where(rng.uniform(size=SHAPE) < 0.4, 0.0, rng.uniform(size=SHAPE))
    start = [rng.normal(size=SHAPE) for _ in range(3)]
    for a in range(3):
        alpha_face = avg_bwd(alpha, a)
        forced_face = alpha_face * rng.uniform(size=SHAPE)
        before = forced_face * rng.uniform(size=SHAPE) if with_before else None
        u_face, rho_face, rho_fluid_face = rng.normal(size=SHAPE), rng.uniform(1, 2650, SHAPE), rng.uniform(1, 1000, SHAPE)
        out = np.empty(SHAPE)
        build.solid_force_axis(alpha, velocity[a], start[a], 1e-3, alpha_face, forced_face,
                               forced_face if before is None else before, with_before, u_face, rho_face,
                               rho_fluid_face, -9.81, a, out)
        face = solid_face_force(velocity[a], start[a], 1e-3, alpha_face, forced_face, before, u_face, rho_face,
                                rho_fluid_face, -9.81)
        expected = cell_force_density(alpha, face, a)
        assert np.array_equal(out[INNER], expected[INNER])
        assert np.count_nonzero(out[INNER]) > 0


@pytest.mark.parametrize("shape", [(6, 5, 4), (7, 6, 9)])
@pytest.mark.parametrize("sweeps", [1, 2, 4])
@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_pipelined_smoother_equals_separate_colour_passes(shape, sweeps, order):
    """One pipelined pass = the colour passes one after the other, bit for bit, when the
    ghosts stay fixed (here: random, never refilled)."""
    rng = np.random.default_rng(sum(shape) + sweeps)
    p_pad = rng.normal(size=tuple(n + 2 for n in shape))
    f = rng.normal(size=shape)
    nx, ny, nz = shape
    wx, wy, wz = (rng.uniform(0.1, 1000.0, size=s) for s in ((nx + 1, ny, nz), (nx, ny + 1, nz), (nx, ny, nz + 1)))
    planes = pressure_kernels.plane_layout(f, wx, wy, wz)
    expected = p_pad.copy()
    for colour in order * sweeps:
        pressure_kernels.SERIAL.smooth_colour(expected, *planes, colour)
    got = p_pad.copy()
    pressure_kernels.smooth_pipelined(got, *planes, np.array(order * sweeps, dtype=np.int64))
    assert np.array_equal(got, expected)
    # The same on x-slabs at once (one per thread), slabs thinner than the passes' reach included.
    for build in (pressure_kernels.SERIAL, pressure_kernels.PARALLEL):
        for n_slabs in (2, 3, nx):
            got = p_pad.copy()
            build.smooth_pipelined_slabs(got, *planes, np.array(order * sweeps, dtype=np.int64), n_slabs)
            assert np.array_equal(got, expected), (build.parallel, n_slabs)


@BUILDS
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_finite_and_minimum_checks_find_one_bad_entry_anywhere(monkeypatch, build, bad):
    """all_finite (a 0 * q sum, NaN iff some entry is not finite) against np.isfinite, with one
    bad entry at every position of a small array and of a strided view; minimum against np.min."""
    monkeypatch.setattr(step_kernels, "kernels", lambda: build)
    rng = np.random.default_rng(7)
    q = rng.normal(size=(4, 3, 5)) * 1e300       # huge but finite values must pass
    assert step_kernels.all_finite(q)
    assert build.minimum(q) == np.min(q)
    for index in np.ndindex(q.shape):
        trial = q.copy()
        trial[index] = bad
        assert not step_kernels.all_finite(trial)
        assert not step_kernels.all_finite(trial[:, ::-1, :])
    view = q[1:3, :, 1:4]
    assert step_kernels.all_finite(view) and build.minimum(view) == np.min(view)

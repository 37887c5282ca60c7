"""The abrasion engine against its definition, the contact law and the paper's claims.

Every test builds a small real YADE scene (tests/abrasion/scenes.py), so the whole file
runs in well under a minute on one core.
"""
import math
import os

import numpy as np
import pytest

import scenes
from yade import O, utils
from yade.minieigenHP import Matrix3, Vector3
from yade.wrapper import PyRunner
from yade_scripts import abrasion, bonds


def _run(n_steps):
    for _ in range(n_steps):
        O.step()


class BruteForce:
    """The definition, evaluated naively: every step, every interaction that touches a
    concrete sphere (bonds included), dE_n = -F_n . 1/2 (dv_{n-1/2} + dv_{n+1/2}) dt (the
    leapfrog's own work, dv = v2c - v1c), 1/2 beta dE to each concrete partner, summed apart
    for the bonds present at install and for everything else.  Installed as a PyRunner next
    to the engine's; it keeps F_n and dv_{n-1/2} of every contact in a dict."""

    def __init__(self, concrete_ids, beta):
        self.index = {bid: k for k, bid in enumerate(concrete_ids)}
        self.energy_contact_j = np.zeros(len(concrete_ids))
        self.energy_bond_j = np.zeros(len(concrete_ids))
        self.beta = beta
        self.prev = {}
        self.bond_keys = {(I.id1, I.id2) for I in O.interactions
                          if I.id1 in self.index and I.id2 in self.index and not I.phys.cohesionBroken}
        self.bond_offset_bound_j = 0.0

    def _book(self, key, de):
        target = self.energy_bond_j if key in self.bond_keys else self.energy_contact_j
        for k in (self.index.get(key[0]), self.index.get(key[1])):
            if k is not None:
                target[k] += 0.5 * self.beta * de

    def step(self):
        half_dt = 0.5 * O.dt
        seen = {}
        bound = 0.0
        for I in O.interactions:
            key = (I.id1, I.id2)
            if key[0] not in self.index and key[1] not in self.index:
                continue
            f = I.phys.normalForce + I.phys.shearForce
            dv = I.geom.incidentVel(I, False)
            if key in self.prev:
                f_prev, dv_prev = self.prev[key]
                self._book(key, -f_prev.dot(dv_prev + dv) * half_dt)
            if key in self.bond_keys and not I.phys.cohesionBroken:
                bound += f.norm() * dv.norm() * O.dt
            seen[key] = (f, dv)
        for key, (f_prev, dv_prev) in self.prev.items():
            if key not in seen:    # ended: close with dv_{n-1/2} for both halves, as the engine does
                self._book(key, -f_prev.dot(dv_prev) * O.dt)
        self.prev = seen
        # Eq. (1) summed over a linear spring is 1/2 k x_n x_{n+1}-like, the sampled U is
        # 1/2 k x_n^2: they differ by at most |F_n| |dv| dt per bond (both halves booked).
        self.bond_offset_bound_j = self.beta * bound


def _install_brute_force(concrete_ids, beta):
    ref = BruteForce(concrete_ids, beta)
    import sys
    sys.modules["__main__"].__dict__["_abrasion_test_reference"] = ref
    engines = list(O.engines)
    engines.insert(len(engines) - 1, PyRunner(command="_abrasion_test_reference.step()", iterPeriod=1, initRun=True))
    O.engines = engines
    return ref


def test_single_normal_impact_books_half_the_dashpot_loss():
    """Gravel sphere hits one fixed concrete sphere head-on.  A linear spring-dashpot at
    damping ratio zeta has e = exp(-pi zeta / sqrt(1 - zeta^2)), and the contact dissipates
    (1 - e^2) 1/2 m v^2; the concrete books half of it (beta = 1)."""
    ids = scenes.build_invert(nx=3, ny=3, nz=1, fix_all=True)
    r_g, v0 = 0.02, 1.0
    g = scenes.add_gravel((0.02, 0.02, 0.01 + r_g + 2e-4), r_g, (0, 0, -v0))
    engine = abrasion.install(ids, abrasion.AbrasionParams(acceleration_beta=1.0))
    _run(2000)
    m = O.bodies[g].state.mass
    phys_cn_ratio = 0.3   # FrictViscoMat.betan of the gravel in scenes.py
    e = math.exp(-math.pi * phys_cn_ratio / math.sqrt(1 - phys_cn_ratio**2))
    predicted_j = 0.5 * (1 - e**2) * 0.5 * m * v0**2
    ke_loss_j = 0.5 * m * v0**2 - 0.5 * m * O.bodies[g].state.vel.squaredNorm()
    booked_j = engine.energy_j().sum()
    assert O.bodies[g].state.vel[2] > 0, "the gravel did not rebound"
    # Measured: booked / predicted - 1 = 3.0e-4 (the leapfrog's damped oscillator against the
    # continuous one, ~130 steps of contact: O(dt)), booked / (ke_loss/2) - 1 = 8.0e-5 (eq. 1
    # is the integrator's own kinetic energy loss; what is left is the O(dt^2) closure of the
    # last step, where the dashpot force is not zero).  Tolerances 2e-3 and 5e-4.
    assert booked_j == pytest.approx(predicted_j, rel=2e-3)
    assert booked_j == pytest.approx(0.5 * ke_loss_j, rel=5e-4)


def _rolling_gravel_scene(beta, c_w, scan_period):
    """Dynamic bonded invert (bottom layer fixed), two gravel spheres thrown along it."""
    ids = scenes.build_invert(nx=8, ny=4, nz=3, gravity_m_s2=9.81)
    scenes.add_gravel((0.02, 0.03, 0.01 + 0.015 + 1e-4), 0.015, (1.5, 0.0, -0.3))
    scenes.add_gravel((0.12, 0.02, 0.01 + 0.012 + 1e-3), 0.012, (-1.0, 0.3, -0.5))
    params = abrasion.AbrasionParams(acceleration_beta=beta, abrasion_coeff_m3_per_j=c_w,
                                     bond_scan_period_steps=scan_period, tensile_strength0_pa=2.7e6)
    return ids, params


def test_engine_matches_the_definition_evaluated_on_every_contact():
    """The cached list of moving contacts and the sampled bond energies against the
    brute-force definition (every interaction touching concrete, every step)."""
    ids, params = _rolling_gravel_scene(beta=4800.0, c_w=1.1e-7, scan_period=20)
    engine = abrasion.install(ids, params)
    ref = _install_brute_force(ids, params.acceleration_beta)
    _run(1500)
    engine.sample_bonds()   # the bonds' energies at the comparison time
    assert ref.energy_contact_j.sum() > 0 and engine.summary()["n_bonds_intact"] == engine.bond_pairs.shape[0]
    # Moving contacts: the same formula over the same contacts (measured: bitwise equal).
    np.testing.assert_allclose(engine.energy_contact_j, ref.energy_contact_j, rtol=1e-9,
                               atol=1e-12 * np.abs(ref.energy_contact_j).max())
    # Bonds: U(F_n) against eq. 1's running sum, which differs from it by less than
    # |F| |dv| dt per bond and does not accumulate (measured: 0.011 J of 4.06 J booked on
    # bonds, 0.018 of the bound).
    offset = abs(engine.energy_bond_j().sum() - ref.energy_bond_j.sum())
    assert offset <= ref.bond_offset_bound_j


def test_engine_books_breaking_bonds_like_the_definition():
    """As above with C_w raised until 29 bonds break and 2 spheres detach (total booked
    energy compared)."""
    ids, params = _rolling_gravel_scene(beta=4800.0, c_w=3e-5, scan_period=20)
    engine = abrasion.install(ids, params)
    ref = _install_brute_force(ids, params.acceleration_beta)
    _run(1500)
    engine.sample_bonds()
    summary = engine.summary()
    n_breaks = engine.bond_pairs.shape[0] - summary["n_bonds_intact"]
    assert n_breaks > 10
    # Measured: 2 of 29 breaks happened in bonds not watched at the time (booked with the
    # energy estimated from their limit).
    assert summary["unwatched_breaks"] <= 0.1 * n_breaks
    ours = engine.energy_j()
    theirs = ref.energy_contact_j + ref.energy_bond_j
    total_err = abs(ours.sum() - theirs.sum()) / theirs.sum()
    # A break books the bond's stored energy, ~1/2 f_b^2/kn, up to ~10 % of the total here
    # (beta = 4800) each: a watched bond books it as sampled one step before the break (the
    # reference: eq. 1 up to then); an unwatched one (2 of 29) books the estimate from the
    # limit we set, right to within a step's force increment; a bond broken in shear misses
    # one step of work.  3 % total, 2 % on the worst sphere.
    assert total_err < 3e-2
    assert np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)) < 2e-2


def test_abraded_volume_identity_with_capped_spheres():
    """sum(gamma_f V) == C_w (sum E - excluded) to round-off, with a C_w so large that the
    hit spheres saturate (gamma_f = 1) and their surplus goes to the excluded energy."""
    ids, params = _rolling_gravel_scene(beta=4800.0, c_w=1e-3, scan_period=10)
    engine = abrasion.install(ids, params)
    _run(800)
    gamma = engine.gamma_f()
    assert np.any(gamma == 1.0) and np.any((gamma > 0) & (gamma < 1))
    excluded = engine.excluded_energy_j().sum()
    assert excluded > 0
    lhs = engine.abraded_volume_energy_m3()
    rhs = params.abrasion_coeff_m3_per_j * (engine.energy_j().sum() - excluded)
    assert lhs == pytest.approx(rhs, rel=1e-12)


def test_sum_de_matches_yade_tracked_dissipation():
    """Frictional gravel (no dashpot) sliding and rolling on fixed concrete: the contacts'
    sum of dE (gravel and concrete halves) equals YADE's own plastDissip + elastPotential."""
    ids = scenes.build_invert(nx=8, ny=4, nz=1, fix_all=True, gravity_m_s2=9.81)
    O.materials["gravel"].betan = 0.0
    for x, vx in ((0.02, 1.0), (0.10, -0.8)):
        # resting on the two concrete rows y = 0.02, 0.04 (centre distance 0.025 m)
        g = scenes.add_gravel((x, 0.03, math.sqrt(0.025**2 - 0.01**2) + 1e-5), 0.015, (vx, 0.0, 0.0))
        O.bodies[g].state.angVel = (0.0, 0.0, 30.0)
    O.trackEnergy = True
    engine = abrasion.install(ids, abrasion.AbrasionParams(acceleration_beta=1.0))
    _run(3000)
    yade_j = O.energy["plastDissip"] + O.energy["elastPotential"]
    ours_j = 2.0 * engine.energy_j().sum()     # each gravel-concrete dE was booked half on the concrete
    assert yade_j > 1e-3
    # Measured: ours / yade - 1 = 2.3e-3 (yade 5.5e-3 J).  YADE books a slip's dissipation as
    # (trial - capped force)/ks . capped force at the end of the step; eq. 1 books the
    # work of the average force over the step: they agree to O(dt) per slip.  1 % allowed.
    assert ours_j == pytest.approx(yade_j, rel=1e-2)


def _settled_heap():
    ids = scenes.build_invert(nx=8, ny=6, nz=3, gravity_m_s2=9.81)
    for x, y, z, r in ((0.05, 0.04, 0.03, 0.02), (0.09, 0.05, 0.03, 0.02), (0.07, 0.045, 0.062, 0.015)):
        scenes.add_gravel((x, y, z), r)
    return ids


def test_static_heap_abrades_nothing_but_moving_gravel_does():
    """The paper's point against force-based models: a heap at rest books no growing energy."""
    ids = _settled_heap()
    newton = O.engines[-1]
    newton.damping = 0.5         # settle the heap and the invert (numerical damping, not a contact)
    _run(18000)                  # kinetic energy left: 3e-11 J (6000 steps left 1e-3 J, still ringing)
    newton.damping = 0.0
    engine = abrasion.install(ids, abrasion.AbrasionParams())
    _run(500)
    e_early = engine.energy_j().sum()
    _run(4000)
    engine.sample_bonds()
    e_late = engine.energy_j().sum()
    static_growth = e_late - e_early
    # Move the same gravel: give every gravel sphere 1 m/s along x.
    for b in O.bodies:
        if b.id not in set(ids):
            b.state.vel = (1.0, 0.0, 0.0)
    _run(4000)
    engine.sample_bonds()
    moving_growth = engine.energy_j().sum() - e_late
    # Measured: static growth over 4000 steps ~1e-6 J (it fluctuates in sign: residual
    # ringing of the undamped bonds), the same gravel moving at 1 m/s: ~70 J.
    assert moving_growth > 1.0
    assert abs(static_growth) < 1e-5 * moving_growth


def test_strength_reduction_halves_the_break_force():
    """Two bonded spheres driven to gamma_f = 0.5 each: the bond breaks in a pull test at
    f_b = A (sigma_i + sigma_j)/2 = 0.5 A sigma_t0 (eqs. 2-4)."""
    ids = scenes.build_invert(nx=2, ny=1, nz=1, fix_all=True)
    # beta tiny: the elastic energy the pull stores in the bond (1/2 f^2/kn, booked like any
    # other dE) must not raise gamma_f further during the test.
    params = abrasion.AbrasionParams(tensile_strength0_pa=2.7e6, bond_scan_period_steps=1, acceleration_beta=1e-12)
    engine = abrasion.install(ids, params)
    r = scenes.CONCRETE_RADIUS_M
    full_n = float(bonds.bond_tensile_limit_n(2.7e6, 2.7e6, r))
    assert O.interactions[ids[0], ids[1]].phys.normalAdhesion == pytest.approx(full_n, rel=1e-12)
    # Drive both spheres to gamma_f = 0.5 by booking E = 0.5 V / C_w on each.
    engine.energy_contact_j[:] = 0.5 * engine.volume_m3 / params.abrasion_coeff_m3_per_j
    O.step()
    assert engine.gamma_f() == pytest.approx([0.5, 0.5], rel=1e-12)
    kn = O.interactions[ids[0], ids[1]].phys.kn
    pull_m_s = 1e-3 * full_n / kn / O.dt       # force grows by 0.1 % of f_b0 per step
    O.bodies[ids[1]].state.vel = (pull_m_s, 0, 0)
    max_tension_n = 0.0
    while O.interactions.has(ids[0], ids[1]) and O.interactions[ids[0], ids[1]].isReal:
        i = O.interactions[ids[0], ids[1]]
        max_tension_n = max(max_tension_n, -i.phys.normalForce.dot(i.geom.normal))   # Fn < 0 in tension
        O.step()
        assert O.iter < 5000
    # The bond breaks at the first step whose trial force passes f_b, so the largest force
    # it carried is within one increment (0.1 % of f_b0 = 0.2 % of f_b) below f_b: 1 %.
    assert max_tension_n == pytest.approx(0.5 * full_n, rel=1e-2)
    assert max_tension_n <= 0.5 * full_n


def test_plain_save_and_load_continue_bitwise(tmp_path):
    ids, params = _rolling_gravel_scene(beta=4800.0, c_w=3e-5, scan_period=20)
    engine = abrasion.install(ids, params)
    _run(337)
    path = str(tmp_path / "scene.yade")
    O.save(path)
    _run(400)
    ref = {k: np.array(v) for k, v in engine.state_dict().items()}
    O.load(path)
    again = abrasion.attach(params.label)
    _run(400)
    got = again.state_dict()
    for key, value in ref.items():
        assert np.array_equal(np.asarray(got[key]), value), key
    assert np.array_equal(again.energy_j(), engine.energy_j())


def test_depth_grid_sums_to_the_abraded_volume():
    ids, params = _rolling_gravel_scene(beta=4800.0, c_w=3e-5, scan_period=20)
    freed = []
    engine = abrasion.install(ids, params, on_detach=freed.extend)
    _run(1500)
    assert sorted(freed) == sorted(engine.concrete_ids[engine.detached].tolist())
    x_edges = np.linspace(-0.01, 0.15, 9)
    y_edges = np.linspace(-0.01, 0.07, 5)
    depth = engine.abrasion_depth_m(x_edges, y_edges)
    area = np.outer(np.diff(x_edges), np.diff(y_edges))
    assert depth.shape == (8, 4)
    assert (depth * area).sum() == pytest.approx(engine.abraded_volume_m3(), rel=1e-12)
    detached = engine.detached
    assert detached.any()
    bonded_part = np.sum((engine.gamma_f() * engine.volume_m3)[~detached])
    assert engine.abraded_volume_m3() == pytest.approx(bonded_part + engine.volume_m3[detached].sum(), rel=1e-12)
    with pytest.raises(ValueError, match="x_edges_m"):
        engine.abrasion_depth_m([0.0, 0.0], y_edges)


@pytest.mark.parametrize("field, value", [("abrasion_coeff_m3_per_j", -1.0), ("tensile_strength0_pa", 0.0),
                                          ("acceleration_beta", float("nan")), ("bond_scan_period_steps", 0),
                                          ("watch_load_ratio", 1.5), ("strength_update_tol", 0.0), ("label", "a b")])
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        abrasion.AbrasionParams(**{field: value})


@pytest.mark.parametrize("moment_law", [False, True])
def test_bond_energy_balances_kinetic_energy(moment_law):
    """A free concrete sphere bonded to a fixed one, given a velocity and a spin: the bond is
    the only force, so what the engine books (beta = 1, both halves) equals the kinetic
    energy lost, with the moment terms 1/2 M^2/kr when the moment law is on."""
    ids = scenes.build_invert(nx=2, ny=1, nz=1, fixed_layers=0)
    O.bodies[ids[0]].state.blockedDOFs = "xyzXYZ"
    for I in O.interactions:
        I.phys.momentRotationLaw = moment_law
        I.phys.kr = I.phys.ks * scenes.CONCRETE_RADIUS_M**2 if moment_law else 0.0
        I.phys.ktw = I.phys.kr
    engine = abrasion.install(ids, abrasion.AbrasionParams(acceleration_beta=1.0, bond_scan_period_steps=7))
    s = O.bodies[ids[1]].state
    s.vel = (0.002, 0.003, -0.001)
    s.angVel = (0.5, -0.2, 0.3)

    def step_and_leapfrog_kinetic_j():
        # Leapfrog's energy at step n pairs the bond energy U(x_n) with
        # 1/2 m v_{n-1/2} . v_{n+1/2} (+ rotation): the energy it conserves to round-off
        # for a linear spring; KE at a half step alone is off by O(omega dt) of the energy.
        v0, w0 = Vector3(s.vel), Vector3(s.angVel)
        O.step()
        return 0.5 * s.mass * v0.dot(s.vel) + 0.5 * s.inertia[0] * w0.dot(s.angVel)

    _run(50)
    ke_a = step_and_leapfrog_kinetic_j()
    engine.sample_bonds()
    booked_a = engine.energy_j().sum()
    _run(283)
    ke_b = step_and_leapfrog_kinetic_j()
    engine.sample_bonds()
    booked_b = engine.energy_j().sum()
    assert O.interactions[ids[0], ids[1]].phys.cohesionBroken is False
    # Measured: 1.2e-5 (no moments), 4.5e-6 (bending and twist moments): U = 1/2 F^2/k is
    # the leapfrog's own potential energy of a linear spring, so only the O(dt^2) rotation
    # of the shear force and normal separates them.  1e-4.
    assert booked_b - booked_a == pytest.approx(ke_a - ke_b, rel=1e-4)


def test_clump_impact_books_half_its_kinetic_energy_loss():
    """An asymmetric two-sphere gravel clump hits fixed concrete tumbling: its contacts are
    with member spheres whose velocities are the rigid-body ones, so the booked energy is half
    the clump's loss of translational + rotational kinetic energy."""
    ids = scenes.build_invert(nx=5, ny=5, nz=1, fix_all=True)
    members = [utils.sphere((0.03, 0.04, 0.0262), 0.015, material="gravel"),
               utils.sphere((0.055, 0.04, 0.032), 0.01, material="gravel")]
    clump_id, member_ids = O.bodies.appendClumped(members)
    s = O.bodies[clump_id].state
    s.vel = (0.2, 0.0, -0.8)
    spin = Vector3(0.0, 6.0, 0.0)
    rot = s.ori.toRotationMatrix()
    inertia_world = rot * Matrix3(s.inertia[0], 0, 0, 0, s.inertia[1], 0, 0, 0, s.inertia[2]) * rot.transpose()
    s.angMom = inertia_world * spin     # a clump integrates angMom (YADE-NOTES section 1)

    def kinetic_j():
        w_local = s.ori.conjugate() * s.angVel
        return 0.5 * s.mass * s.vel.squaredNorm() + 0.5 * sum(s.inertia[i] * w_local[i] ** 2 for i in range(3))

    engine = abrasion.install(ids, abrasion.AbrasionParams(acceleration_beta=1.0))
    O.step()
    ke0 = kinetic_j()
    _run(3000)
    loss_j = ke0 - kinetic_j()
    booked_j = engine.energy_j().sum()
    assert loss_j > 0.1 * ke0
    assert not any(O.interactions.withBody(m) for m in member_ids), "the clump should have bounced off"
    # Measured: booked / (loss/2) - 1 = 1.3e-4: the closure of the last step as for one
    # sphere, and NewtonIntegrator's aspherical rotation update, whose rotational energy is
    # not exactly the leapfrog's torque . average spin.  1e-3.
    assert booked_j == pytest.approx(0.5 * loss_j, rel=1e-3)


def test_kernels_on_pinned_numbers():
    # U = 1/2 (4/2 + 9/3) + 1/2 (1/1) + 0 (a moment term with zero stiffness carries none) = 3.
    assert abrasion.stored_bond_energy_j(4.0, 9.0, 1.0, 5.0, 2.0, 3.0, 1.0, 0.0) == pytest.approx(3.0, rel=1e-15)
    # V / C_w = 2 J: E = -1, 1, 5 J abrade 0, 1, 2 J.
    np.testing.assert_array_equal(abrasion.effective_energy_j(np.array([-1.0, 1.0, 5.0]), 2e-7, 1e-7), [0.0, 1.0, 2.0])


def test_contact_made_real_again_is_read_afresh():
    """A gravel sphere bouncing in a pocket of fixed concrete: each landing makes the same
    (still potential) Interaction real again with a new phys and geom, which the engine must
    fetch instead of reusing the wrappers it cached (keyed on iterMadeReal).  The booked
    energy must equal the definition evaluated on every contact (same formula, so the
    tolerance is round-off: rtol 1e-9, as in the rolling test)."""
    ids = scenes.build_invert(nx=4, ny=4, nz=2, fix_all=True, gravity_m_s2=9.81)
    r_c, r_g = scenes.CONCRETE_RADIUS_M, 0.015
    z_touch = math.sqrt((r_c + r_g) ** 2 - 2 * r_c**2)   # centre height touching the 4 spheres of a pocket
    gravel = scenes.add_gravel((3 * r_c, 3 * r_c, z_touch + 2e-4), r_g)
    engine = abrasion.install(ids, abrasion.AbrasionParams(acceleration_beta=1.0))
    ref = _install_brute_force(ids, 1.0)
    key = (ids[4 * 4 + 4 + 1], gravel)          # a pocket sphere of the top layer, at (2 r_c, 2 r_c, 0)
    collider_runs_at_landing, was_real = [], False
    for _ in range(3000):
        O.step()
        real = O.interactions.has(*key) and O.interactions[key].isReal
        if real and not was_real:
            collider_runs_at_landing.append(engine._collider.numAction)
        was_real = real
    # Two landings with no collider run between them: the same Interaction object (hence the
    # engine's cached list, not rebuilt) was made real again.
    assert any(a == b for a, b in zip(collider_runs_at_landing, collider_runs_at_landing[1:])), \
        collider_runs_at_landing
    assert ref.energy_contact_j.sum() > 0
    np.testing.assert_allclose(engine.energy_contact_j, ref.energy_contact_j, rtol=1e-9,
                               atol=1e-12 * np.abs(ref.energy_contact_j).max())


def test_non_fragile_bond_is_refused_at_install():
    """The engine books a bond as a linear spring's stored energy and reads Fn as
    kn * penetrationDepth, which holds for fragile bonds only (a non-fragile one yields
    plastically: unp != 0, and the plastic work is not stored energy)."""
    ids = scenes.build_invert(nx=2, ny=1, nz=1, fix_all=True)
    O.interactions[ids[0], ids[1]].phys.fragile = False
    with pytest.raises(ValueError, match="fragile"):
        abrasion.install(ids, abrasion.AbrasionParams())


def test_bond_normal_force_is_kn_times_overlap():
    """The bond scan reads Fn = kn * penetrationDepth instead of normalForce . normal
    (Law2_ScGeom6D_CohFrictPhys_CohesionMoment sets normalForce = kn (un - unp) n, and unp
    stays 0 on a fragile bond).  Checked on every bond of a loaded invert, in tension and in
    compression: equal to round-off (|n| = 1 to ~1e-16; tolerance 1e-12 of the largest force)."""
    ids, params = _rolling_gravel_scene(beta=4800.0, c_w=1.1e-7, scan_period=20)
    abrasion.install(ids, params)
    _run(300)
    index = set(ids)
    pairs = [(I.phys.kn * I.geom.penetrationDepth, I.phys.normalForce.dot(I.geom.normal)) for I in O.interactions
             if I.id1 in index and I.id2 in index and not I.phys.cohesionBroken]
    ours, yade = np.array(pairs).T
    assert (yade > 0).any() and (yade < 0).any()
    np.testing.assert_allclose(ours, yade, rtol=0, atol=1e-12 * np.abs(yade).max())

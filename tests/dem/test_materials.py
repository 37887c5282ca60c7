"""Contact law (restitution, full normal force), DEM time step stability, engine order and gravity."""
import math

import numpy as np
import pytest

from yade_scripts import gravel, invert_builder, materials
from yade import O, utils
from fluid.constants import GRAVITY_M_S2

GRAVEL = materials.ContactMaterial(young_pa=1e9, poisson=0.3, friction_angle_rad=math.radians(35),
                                   density_kg_m3=2650.0, restitution=0.5)
CONCRETE = materials.ContactMaterial(young_pa=1e9, poisson=0.3, friction_angle_rad=math.radians(35),
                                     density_kg_m3=2400.0)


@pytest.fixture(autouse=True)
def fresh_scene():
    O.reset()
    yield
    O.reset()


def test_damping_ratio_from_restitution_inverts_the_dashpot_formula():
    e = np.array([0.1, 0.5, 0.9, 1.0])
    beta = materials.damping_ratio_from_restitution(e)
    assert np.allclose(np.exp(-beta * math.pi / np.sqrt(1 - beta ** 2)), e, rtol=1e-12)
    with pytest.raises(ValueError, match="restitution"):
        materials.damping_ratio_from_restitution(0.0)


def contact_time_s(mass_kg, kn, restitution):
    beta = float(materials.damping_ratio_from_restitution(restitution))
    return math.pi / (math.sqrt(kn / mass_kg) * math.sqrt(1 - beta ** 2))


def run_collision(moving_ids, dt_s, n_max=100000):
    """Step until every contact has ended after the first one began; returns the summed impulse of
    i.phys.normalForce on the first moving body."""
    impulse = np.zeros(3)
    touched = False
    for _ in range(n_max):
        O.step()
        real = [i for i in O.interactions if i.isReal]
        if real:
            touched = True
            for i in real:
                f = np.array(list(i.phys.normalForce))
                # normalForce is the force on id2 along the normal (penetration > 0 pushes id2 away)
                impulse += dt_s * (f if i.id2 == moving_ids[0] else -f)
        elif touched:
            return impulse
    raise AssertionError("the collision did not end")


def drop_on_fixed_concrete(dt_fraction, restitution=GRAVEL.restitution):
    """Central impact of a gravel sphere (1 m/s) on a fixed concrete sphere; returns (v_out, impulse, mass)."""
    gm = materials.add_gravel_material(materials.ContactMaterial(
        GRAVEL.young_pa, GRAVEL.poisson, GRAVEL.friction_angle_rad, GRAVEL.density_kg_m3, restitution))
    cm = materials.add_concrete_material(CONCRETE)
    materials.assemble_engines((0, 0, 0))
    r_g, r_c = 0.02, 0.01
    O.bodies.append(utils.sphere((0, 0, 0), r_c, material=cm, fixed=True))
    g = materials.gravel_sphere((0, 0, r_c + r_g + 1e-9), r_g, gm)
    O.bodies[g].state.vel = (0, 0, -1.0)
    mass = O.bodies[g].state.mass
    kn = materials.normal_stiffness_n_m(GRAVEL.young_pa, r_g, CONCRETE.young_pa, r_c)
    O.dt = dt_fraction * contact_time_s(mass, kn, restitution)
    impulse = run_collision([g], O.dt)
    return O.bodies[g].state.vel[2], impulse, mass


def test_restitution_sphere_on_fixed_concrete():
    # e_measured = |v_out| / |v_in|.  The law's error is first order in dt / t_contact (next test):
    # measured +1.35 % at dt = 0.02 t_c for e = 0.5 (+0.39 % for e = 0.9), so 2 % at 0.02 t_c.
    v_out, impulse, mass = drop_on_fixed_concrete(0.02)
    assert abs(v_out / GRAVEL.restitution - 1) < 0.02
    # i.phys.normalForce is the whole normal force (spring + dashpot): its impulse is the momentum change
    # (0.1 %: only the step in which the contact opens is inexact).  Without the dashpot part the impulse
    # would be (1 + 1) m v_in instead of (1 + e) m v_in, 33 % more.
    assert abs(impulse[2] / (mass * (v_out + 1.0)) - 1) < 1e-3


def test_restitution_error_is_first_order_in_the_step():
    # halving dt halves the error (first order: the dashpot reads the mid-step velocity and the contact
    # ends on the first step with a gap); measured ratios 2.1-2.2.  Bounds 1.7-2.6 for first order.
    errors = []
    for fraction in (0.04, 0.02, 0.01):
        O.reset()
        v_out, _, _ = drop_on_fixed_concrete(fraction)
        errors.append(v_out / GRAVEL.restitution - 1)
    assert all(err > 0 for err in errors)
    assert 1.7 < errors[0] / errors[1] < 2.6 and 1.7 < errors[1] / errors[2] < 2.6


@pytest.mark.xfail(reason="Law2_ScGeom_FrictViscoPhys_CundallStrackVisco is first order in dt: at dt = 0.1 t_c "
                          "e = 0.5 comes out 0.541 (+8.3 %) and e = 0.9 comes out 0.921 (+2.4 %); at 0.2 t_c "
                          "+21 % / +6.5 %.  2 % needs dt <= 0.025 t_c (e = 0.5) or 0.08 t_c (e = 0.9)",
                   strict=True)
def test_restitution_within_2_percent_at_a_tenth_of_the_contact_time():
    v_out, _, _ = drop_on_fixed_concrete(0.1)
    assert abs(v_out / GRAVEL.restitution - 1) < 0.02


def test_restitution_two_free_gravel_spheres():
    gm = materials.add_gravel_material(GRAVEL)
    materials.assemble_engines((0, 0, 0))
    r1, r2 = 0.02, 0.03
    a = materials.gravel_sphere((0, 0, 0), r1, gm)
    b = materials.gravel_sphere((r1 + r2 + 1e-9, 0, 0), r2, gm)
    O.bodies[a].state.vel = (1.5, 0, 0)
    O.bodies[b].state.vel = (-0.5, 0, 0)
    m1, m2 = O.bodies[a].state.mass, O.bodies[b].state.mass
    kn = materials.normal_stiffness_n_m(GRAVEL.young_pa, r1, GRAVEL.young_pa, r2)
    O.dt = 0.02 * contact_time_s(m1 * m2 / (m1 + m2), kn, GRAVEL.restitution)
    run_collision([a, b], O.dt)
    v1, v2 = O.bodies[a].state.vel[0], O.bodies[b].state.vel[0]
    assert abs((v2 - v1) / 2.0 / GRAVEL.restitution - 1) < 0.02
    assert abs(m1 * v1 + m2 * v2 - (m1 * 1.5 - m2 * 0.5)) < 1e-9


def test_restitution_clump_end_on_fixed_concrete():
    # An elongated clump falling along its long axis hits through its centre of mass: a central impact
    # of the clump's mass.  This holds only because the feeder stores the clump's mass on the members
    # (with the member's own mass the dashpot is sqrt(2.37) too weak here: measured e = 0.641).
    gm = materials.add_gravel_material(GRAVEL)
    cm = materials.add_concrete_material(CONCRETE)
    materials.assemble_engines((0, 0, 0))
    O.bodies.append(utils.sphere((0, 0, 0), 0.01, material=cm, fixed=True))
    upright = np.array([math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])      # 90 deg about y: long axis along z
    plan = gravel.GravelPlan(size_m=np.array([0.04]), shape_index=np.array([gravel.SHAPE_NAMES.index("elongated")]),
                             orientation_wxyz=upright[None], mass_kg=np.array([2650 * gravel._unit_shape_properties(
                                 "elongated")[0] * 0.04 ** 3]), shape_names=gravel.SHAPE_NAMES)
    [(cid, mids)] = gravel.feed_clumps(plan, [0], (-0.05, -0.05, 0.0101), (0.05, 0.05, 0.2), (0, 0, -1.0), gm,
                                       np.random.default_rng(0))
    state = O.bodies[cid].state
    # put the clump right above the concrete sphere, its lowest member just clear of it
    lowest = min(O.bodies[m].state.pos[2] - O.bodies[m].shape.radius for m in mids)
    state.pos = (0.0, 0.0, state.pos[2] - lowest + 0.01 + 1e-9)
    kn = materials.normal_stiffness_n_m(GRAVEL.young_pa, O.bodies[mids[0]].shape.radius, CONCRETE.young_pa, 0.01)
    O.dt = 0.02 * contact_time_s(state.mass, kn, GRAVEL.restitution)
    run_collision([mids[0]], O.dt)
    assert abs(state.vel[2] / 1.0 / GRAVEL.restitution - 1) < 0.02
    assert np.linalg.norm(np.array(list(state.angVel))) < 1e-6


def bonded_block(safety, inertia_factor):
    cm = materials.add_concrete_material(CONCRETE)
    materials.assemble_engines((0, 0, -GRAVITY_M_S2), concrete_damping=0.0)     # undamped: the harder stability test
    section = invert_builder.InvertSection(bottom_width_m=0.12, depth_m=0.08, reach_length_m=0.12)
    inv = invert_builder.build_invert(section, 0.01, cm, 2.7e6, CONCRETE.friction_angle_rad,
                                      inertia_factor=inertia_factor, dynamic_layers=3)
    O.dt = materials.dem_time_step_s(1e9, 0.01, GRAVEL.young_pa, CONCRETE.young_pa, 0.01,
                                     CONCRETE.density_kg_m3, inertia_factor, safety=safety)
    free = [O.bodies[int(i)].state for i, d in zip(inv.ids, inv.dynamic) if d]
    v_max = 0.0
    for step in range(3000):
        O.step()
        if step % 10 == 0:
            v_max = max(v_max, max(s.vel.norm() for s in free))
    inv.check_bonds(np.arange(len(inv.bond_pairs)))
    return inv, v_max


def rest_speed_bound_m_s(inertia_factor=1.0):
    """Energy bound for the block started at rest under gravity (undamped, linear): the kinetic energy
    never exceeds the elastic energy of the static state, U = N_col * 7 (m g)^2 / k for columns of
    three free spheres on a fixed one (bond forces 3mg, 2mg, mg; lateral bonds unloaded), so any sphere
    moves slower than g sqrt(14 N_col m / k).  With the inertia factor f the weight stays m g (the excess
    is held off) while the mass is f m: the bound becomes g sqrt(14 N_col m / (f k))."""
    m = CONCRETE.density_kg_m3 * 4 / 3 * math.pi * 0.01 ** 3
    k = CONCRETE.young_pa * 0.01
    return GRAVITY_M_S2 * math.sqrt(14 * 36 * m / (inertia_factor * k))


@pytest.mark.parametrize("inertia_factor", [1.0, invert_builder.DEFAULT_INERTIA_FACTOR])
def test_bonded_block_at_rest_stays_at_rest_at_the_default_safety(inertia_factor):
    inv, v_max = bonded_block(materials.DEFAULT_TIME_STEP_SAFETY, inertia_factor)
    assert len(inv.ids) == 144 and (~inv.dynamic).sum() == 36
    assert v_max < rest_speed_bound_m_s(inertia_factor)   # factor 1: measured 9.3e-4 m/s, bound 7.0e-3 m/s
    assert inv.bond_intact.all()


def test_bonded_block_blows_up_with_too_large_a_step():
    # the same check fails at safety 1.0 (measured: unstable above 0.80-0.85): it is not toothless.
    # (The factor scales every mass alike, so the limit on sqrt(f m / k) is the same with it.)
    inv, v_max = bonded_block(1.0, 1.0)
    assert v_max > 100 * rest_speed_bound_m_s()
    assert not inv.bond_intact.all()


def test_time_step_takes_each_body_with_the_stiffest_spring_it_meets():
    e_g, e_c, r_c, rho_c = 1e8, 3e10, 0.01, 2400.0
    mass = np.array([0.05, 2.0])                # a light stone with small members, a heavy one with large
    member = np.array([0.01, 0.05])
    m_c = rho_c * 4 / 3 * math.pi * r_c**3

    def kn(e1, r1, e2, r2):
        return 2 * e1 * r1 * e2 * r2 / (e1 * r1 + e2 * r2)
    stones = min(m / max(kn(e_g, r, e_g, 0.05), kn(e_g, r, e_c, r_c)) for m, r in zip(mass, member))
    concrete = 300 * m_c / max(kn(e_c, r_c, e_c, r_c), kn(e_g, 0.05, e_c, r_c))
    fragment = m_c / max(kn(e_g, r_c, e_g, 0.05), kn(e_g, r_c, e_c, r_c))
    args = (mass, member, e_g, e_c, r_c, rho_c, 300.0)
    assert materials.dem_time_step_s(*args, safety=1.0) == pytest.approx(math.sqrt(min(stones, concrete)), rel=1e-12)
    assert materials.dem_time_step_s(*args, with_fragments=True, safety=1.0) == pytest.approx(
        math.sqrt(min(stones, concrete, fragment)), rel=1e-12)
    with pytest.raises(ValueError, match="safety"):
        materials.dem_time_step_s(*args, safety=0.0)
    with pytest.raises(ValueError, match="one entry per stone"):
        materials.dem_time_step_s(mass, member[:1], e_g, e_c, r_c, rho_c)


def test_engines_in_order_with_a_hook_and_tilted_gravity():
    from yade.wrapper import PyRunner
    slope = math.atan(1 / 20)
    g = GRAVITY_M_S2 * np.array([math.sin(slope), 0.0, -math.cos(slope)])
    labels = materials.assemble_engines(g, hooks_before_newton=[PyRunner(command="pass", label="abrasion")])
    assert labels == ["force_resetter", "collider", "interaction_loop", "abrasion", "newton"]
    assert O.engines[-1].damping == materials.DEFAULT_CONCRETE_DAMPING
    # a free sphere accelerates along the tilted gravity
    gm = materials.add_gravel_material(GRAVEL)
    s = materials.gravel_sphere((0, 0, 1), 0.02, gm)        # gravel is not damped: free fall is exact
    O.dt = 1e-4
    for _ in range(100):
        O.step()
    assert np.allclose(np.array(list(O.bodies[s].state.vel)), g * 100 * O.dt, rtol=1e-10)
    with pytest.raises(ValueError, match="gravity_m_s2"):
        materials.assemble_engines((0, GRAVITY_M_S2))

"""The bonded concrete invert: geometry, the dynamic skin and its exposure, bond limits from bonds.py,
breaking at f_b, run-time weakening, fragments."""
import math

import numpy as np
import pytest

from yade_scripts import bonds, invert_builder, materials
from yade import O

CONCRETE = materials.ContactMaterial(young_pa=1e9, poisson=0.3, friction_angle_rad=math.radians(35),
                                     density_kg_m3=2400.0)
R_M = 0.01
SIGMA_T0_PA = 2.7e6                      # the paper's initial tensile strength
F_B_N = 4 * R_M ** 2 * SIGMA_T0_PA       # 1080 N


@pytest.fixture(autouse=True)
def fresh_scene():
    O.reset()
    yield
    O.reset()


def build(section, gravity=(0, 0, 0), dynamic_layers=invert_builder.DEFAULT_DYNAMIC_LAYERS):
    """True-mass spheres: these tests load the bonds slowly, and the bond law does not depend on mass."""
    cm = materials.add_concrete_material(CONCRETE)
    materials.assemble_engines(gravity)
    return invert_builder.build_invert(section, R_M, cm, SIGMA_T0_PA, CONCRETE.friction_angle_rad, inertia_factor=1.0,
                                       dynamic_layers=dynamic_layers)


def _face_pairs(site):
    index = {tuple(s): k for k, s in enumerate(site.tolist())}
    return [(k, index[(i + di, j + dj, m + dm)]) for k, (i, j, m) in enumerate(site.tolist())
            for di, dj, dm in ((1, 0, 0), (0, 1, 0), (0, 0, 1)) if (i + di, j + dj, m + dm) in index]


def test_flat_slab_moves_its_skin_and_bonds_what_moves():
    inv = build(invert_builder.InvertSection(bottom_width_m=0.1, depth_m=0.08, reach_length_m=0.2))
    assert len(inv.ids) == 10 * 5 * 4
    z = inv.centres_m[:, 2]
    assert np.allclose(np.unique(z), [-0.07, -0.05, -0.03, -0.01])
    assert np.all(inv.foundation == np.isclose(z, -0.07))
    # the skin: the two layers under the surface (the reach's ends and sides are not exposed faces)
    assert np.all(inv.dynamic == (z > -0.04))
    for k in range(len(inv.ids)):
        assert O.bodies[int(inv.ids[k])].dynamic == bool(inv.dynamic[k])
    # every face-neighbour pair with a dynamic end is bonded, no other
    expected = {p for p in _face_pairs(inv.site) if inv.dynamic[p[0]] or inv.dynamic[p[1]]}
    assert set(map(tuple, inv.bond_pairs.tolist())) == expected
    d = np.linalg.norm(inv.centres_m[inv.bond_pairs[:, 0]] - inv.centres_m[inv.bond_pairs[:, 1]], axis=1)
    assert np.allclose(d, 2 * R_M)
    for inter in inv.bond_interactions:
        assert inter.phys.normalAdhesion == pytest.approx(F_B_N, rel=1e-12)
        assert inter.phys.shearAdhesion == pytest.approx(F_B_N * math.tan(CONCRETE.friction_angle_rad), rel=1e-12)
    for k in range(len(inv.ids)):
        assert np.all(np.any(inv.bond_pairs[inv.bonds_of([k])] == k, axis=1))


def test_fixed_pairs_cost_nothing():
    # fixed-fixed pairs are neither bonded nor found by the collider (mask bits)
    inv = build(invert_builder.InvertSection(bottom_width_m=0.1, depth_m=0.08, reach_length_m=0.2))
    O.dt = 1e-6
    O.step()
    fixed_ids = set(inv.ids[~inv.dynamic].tolist())
    assert not [i for i in O.interactions if i.id1 in fixed_ids and i.id2 in fixed_ids]
    assert O.interactions.countReal() == len(inv.bond_pairs)


def test_removing_a_sphere_exposes_the_ones_under_and_beside_it():
    inv = build(invert_builder.InvertSection(bottom_width_m=0.1, depth_m=0.1, reach_length_m=0.2))
    top = int(np.flatnonzero(np.isclose(inv.centres_m[:, 2], -0.01) & np.isclose(inv.centres_m[:, 0], 0.11)
                             & np.isclose(inv.centres_m[:, 1], 0.0))[0])
    third = int(inv.site_grid[tuple(inv.site[top] + 1 - (0, 0, 2))])
    assert not inv.dynamic[third]
    n_bonds = len(inv.bond_pairs)
    inv.remove([top])
    assert not inv.present[top] and O.bodies[int(inv.ids[top])].mask == 0
    newly, new_bonds = inv.update_exposure()
    assert newly.tolist() == [third]                 # now two steps from the hole
    assert O.bodies[int(inv.ids[third])].dynamic
    # bonded to its fixed neighbours (four beside it, one under it); to the one above it already was
    assert len(new_bonds) == 5 and len(inv.bond_pairs) == n_bonds + 5
    assert np.all(np.any(inv.bond_pairs[new_bonds] == third, axis=1))
    assert inv.intact_bond_count()[third] == 6
    assert not inv.bond_intact[inv.bonds_of([top])].any()


def test_sloped_section_follows_the_surface():
    section = invert_builder.InvertSection(bottom_width_m=0.2, depth_m=0.04, reach_length_m=0.04,
                                           side_slope_deg=30.0, side_height_m=0.06)
    centres, _ = invert_builder.lattice_centres(section, R_M)
    bottom, top = section.column_span_m(centres[:, 1])
    assert np.all(centres[:, 2] + R_M <= top + 1e-12) and np.all(centres[:, 2] - R_M >= bottom - 1e-12)
    assert centres[:, 2].max() > 0.02                     # the sides rise above the bottom
    walls = invert_builder.InvertSection(bottom_width_m=0.2, depth_m=0.04, reach_length_m=0.04,
                                         side_slope_deg=90.0, side_height_m=0.06, wall_thickness_m=0.02)
    c_walls, _ = invert_builder.lattice_centres(walls, R_M)
    assert np.isclose(np.abs(c_walls[:, 1]).max(), 0.11) and np.isclose(c_walls[:, 2].max(), 0.05)
    with pytest.raises(ValueError, match="wall_thickness_m"):
        invert_builder.InvertSection(0.2, 0.04, 0.04, side_slope_deg=90.0, side_height_m=0.06)


def pull_until_break(inv, top_index, velocity_m_s, on_step=None):
    """Move sphere top_index with an imposed velocity until its bond to the fixed sphere below breaks
    (tension: erased, phys gone; shear: cohesionBroken).  Returns the largest tensile normal force seen,
    and (Fn, |Fs|) of the last intact step (Fn > 0 in compression), and the step of the break."""
    top = O.bodies[int(inv.ids[top_index])]
    top.state.blockedDOFs = "xyzXYZ"
    top.state.vel = velocity_m_s
    inter = inv.bond_interactions[0]
    largest_tension = 0.0
    last = (0.0, 0.0)
    for step in range(200000):
        if on_step is not None:
            on_step(step)
        O.step()
        if inter.phys is None or not inter.isReal or inter.phys.cohesionBroken:
            return largest_tension, last, step
        fn = inter.phys.normalForce.dot(inter.geom.normal)
        last = (fn, inter.phys.shearForce.norm())
        largest_tension = max(largest_tension, -fn)
    raise AssertionError("the bond did not break")


def column_pair():
    """Two spheres in one column: the lower fixed, the upper free, one vertical bond."""
    inv = build(invert_builder.InvertSection(bottom_width_m=0.02, depth_m=0.04, reach_length_m=0.02))
    assert len(inv.ids) == 2 and len(inv.bond_pairs) == 1
    O.dt = 1e-6
    return inv, int(np.nonzero(inv.dynamic)[0][0])


def test_bond_breaks_in_tension_at_f_b():
    # force grows kn v dt = 1e7 * 0.01 * 1e-6 = 0.1 N per step, 1e-4 of f_b: tolerance 1 % as asked
    inv, top = column_pair()
    largest, _, _ = pull_until_break(inv, top, (0, 0, 0.01))
    assert abs(largest / F_B_N - 1) < 0.01
    # an erased bond: rewriting its limits is harmless, and it no longer counts as intact
    assert inv.check_bonds([0]).tolist() == [0] and not inv.bond_intact[0] and inv.bond_broken_by_load[0]


def test_lowered_strength_breaks_at_the_lower_limit():
    # at step 3000 (load 300 N) the upper sphere's strength drops to 0.5 sigma_t0:
    # f_b = 4 r^2 (sigma_t0 + 0.5 sigma_t0) / 2 = 0.75 * 1080 N = 810 N (eq. 3), within 1 %
    inv, top = column_pair()
    strength = np.full(len(inv.ids), SIGMA_T0_PA)

    def weaken(step):
        if step == 3000:
            strength[top] = 0.5 * SIGMA_T0_PA
            inv.write_limits(inv.bonds_of([top]), strength)
    largest, _, step = pull_until_break(inv, top, (0, 0, 0.01), on_step=weaken)
    expected = float(bonds.bond_tensile_limit_n(SIGMA_T0_PA, 0.5 * SIGMA_T0_PA, R_M))
    assert expected == pytest.approx(0.75 * F_B_N)
    assert step > 3000 and abs(largest / expected - 1) < 0.01


def test_bond_breaks_in_shear_at_the_mohr_coulomb_limit():
    # sheared sideways at fixed height: |Fs| <= (f_b + Fn) tan(phi) (bonds.py); the pair also stretches
    # (x^2 / 2d), so Fn is a small tension at the break (measured -16 N against f_b tan(phi) = 756 N).
    # Shear grows ks v dt = 0.03 N per step: within 1 % of the limit at the last intact Fn.
    inv, top = column_pair()
    _, (fn, fs), _ = pull_until_break(inv, top, (0.01, 0, 0))
    tan_phi = math.tan(CONCRETE.friction_angle_rad)
    assert fn < 0
    assert abs(fs / ((F_B_N + fn) * tan_phi) - 1) < 0.01
    # a shear-broken bond is found and then left alone by later strength updates
    assert inv.check_bonds([0]).tolist() == [0]
    inv.write_limits([0], np.full(len(inv.ids), SIGMA_T0_PA))
    assert inv.bond_interactions[0].phys.normalAdhesion == 0.0


def load_block(load_fraction):
    """A 3 x 3 x 4 block (bottom layer fixed) whose top spheres are pulled up by a force ramped from 0
    to load_fraction * f_b over 50 periods of the block's slowest mode, then held 20 periods.  Each
    column carries its top force in every vertical bond.  Returns (intact mask, load at first break)."""
    inv = build(invert_builder.InvertSection(bottom_width_m=0.06, depth_m=0.08, reach_length_m=0.06),
                dynamic_layers=3)
    m = CONCRETE.density_kg_m3 * 4 / 3 * math.pi * R_M ** 3
    k = CONCRETE.young_pa * R_M
    O.dt = materials.dem_time_step_s(1.0, R_M, CONCRETE.young_pa, CONCRETE.young_pa, R_M,
                                     CONCRETE.density_kg_m3)
    # slowest mode of a 3-mass chain on a fixed end: omega = 2 sqrt(k/m) sin(pi / 14)
    period = 2 * math.pi / (2 * math.sqrt(k / m) * math.sin(math.pi / 14))
    ramp_steps = int(50 * period / O.dt)
    hold_steps = int(20 * period / O.dt)
    top_ids = [int(i) for i, z in zip(inv.ids, inv.centres_m[:, 2]) if np.isclose(z, inv.centres_m[:, 2].max())]
    n_bonds = len(inv.bond_pairs)
    load_at_break = None
    for step in range(ramp_steps + hold_steps):
        if step % 10 == 0:
            force = load_fraction * F_B_N * min(1.0, step / ramp_steps)
            for b in top_ids:
                O.forces.setPermF(b, (0, 0, force))
        O.step()
        if load_at_break is None and O.interactions.countReal() < n_bonds:
            load_at_break = force
            break
    inv.check_bonds(np.arange(n_bonds))
    return inv.bond_intact, load_at_break


def test_block_under_half_its_breaking_load_stays_intact():
    intact, load_at_break = load_block(0.5)
    assert intact.all() and load_at_break is None


def test_block_above_its_breaking_load_breaks_at_f_b():
    # slow ramp: the dynamic overshoot is < 1 %; the first bond goes within 2 % of f_b per column
    intact, load_at_break = load_block(1.2)
    assert not intact.all()
    assert abs(load_at_break / F_B_N - 1) < 0.02


def test_released_fragment_is_a_new_free_body_of_true_mass():
    """A sphere that came loose leaves the invert as a new body (higher id than every invert sphere, so
    that YADE dispatches the stone law in the order it needs): true mass and inertia, the fragment's
    material, no weight-holding force, no lattice damping, the velocity it had.  It then falls freely
    with g (explicit Newton: exact)."""
    cm = materials.add_concrete_material(CONCRETE)
    gravel = materials.add_gravel_material(materials.ContactMaterial(1e8, 0.25, math.radians(30), 2650.0, 0.5))
    g = np.array([0.5, 0.0, -9.8])
    materials.assemble_engines(g)
    section = invert_builder.InvertSection(bottom_width_m=0.06, depth_m=0.04, reach_length_m=0.06)
    inv = invert_builder.build_invert(section, R_M, cm, SIGMA_T0_PA, CONCRETE.friction_angle_rad, inertia_factor=300.0)
    top = int(np.flatnonzero(inv.dynamic)[-1])
    old = O.bodies[int(inv.ids[top])]
    true_mass = CONCRETE.density_kg_m3 * 4 / 3 * math.pi * R_M ** 3
    assert old.state.mass == pytest.approx(300.0 * true_mass, rel=1e-12)
    old.state.pos = old.state.pos + (0, 0, 1.0)      # clear of the others
    old.state.vel = (0.1, 0.2, 0.3)
    (body_id,) = inv.release_fragment([top], gravel).tolist()
    assert O.bodies[int(inv.ids[top])].mask == 0 and not inv.present[top]
    assert body_id > inv.ids.max()
    body = O.bodies[body_id]
    assert body.state.mass == pytest.approx(true_mass, rel=1e-12) and not body.state.isDamped
    assert body.material.id == gravel and O.forces.permF(body_id).norm() == 0.0
    O.dt = 1e-4
    for _ in range(20):
        O.step()
    np.testing.assert_allclose(np.array(list(body.state.vel)), np.array([0.1, 0.2, 0.3]) + g * 20 * O.dt, rtol=1e-9)

"""yade_scripts/energy_budget.py against answers known without it: free flight across a periodic
cell's seams on a slope (gravity's work is the kinetic energy gained, exactly, for the leapfrog),
and a sphere launched sliding on a plane that ends rolling (friction takes 2/7 of its energy)."""
import math

import numpy as np
import pytest

from yade import O, utils

from yade_scripts import energy_budget, gravel, invert_scene, materials

GRAVEL = materials.ContactMaterial(young_pa=1e8, poisson=0.25, friction_angle_rad=math.radians(30.0),
                                   density_kg_m3=2650.0, restitution=0.5)


@pytest.fixture(autouse=True)
def fresh_scene():
    O.reset()
    yield
    O.reset()


def _run(budget, steps):
    for _ in range(steps):
        O.step()
        budget.step()
        budget.after_changes()


def test_free_flight_across_the_periodic_seams_gains_exactly_the_work_of_gravity():
    """A spinning clump flies down a 1:20 slope through a 0.3 m periodic cell, wrapping round it
    more than five times.  With a constant acceleration the leapfrog is exact: v_N = v_0 + N dt g,
    so the work of gravity must be 1/2 m (v_N^2 - v_0^2), and it must equal m g . (x_N - x_0) -
    1/2 m g . (v_N - v_0) dt along the unwrapped path (YADE does not wrap state.pos).  The clump's
    free rotation is the only other term (the integrator's own energy change)."""
    O.periodic = True
    O.cell.setBox(0.3, 0.3, 20.0)
    gravity = invert_scene.gravity_in_channel_frame(1.0 / 20.0)
    material = materials.add_gravel_material(GRAVEL)
    materials.assemble_engines(gravity)
    plan = gravel.plan_gravel(1.0, (0.1,), (1.0,), GRAVEL.density_kg_m3, np.random.default_rng(3), shape_names=("angular",))
    (clump_id, _), = gravel.feed_clumps(plan, [0], (0.0, 0.0, 9.0), (0.3, 0.3, 9.3), (3.0, 0.5, 1.0), material,
                                        np.random.default_rng(4))
    state = O.bodies[clump_id].state
    rot = np.array([[state.ori.toRotationMatrix()[i, j] for j in range(3)] for i in range(3)])
    state.angMom = tuple((rot @ np.diag(state.inertia.__getinitargs__()) @ rot.T @ np.array([20.0, -10.0, 5.0])).tolist())
    O.dt = 2e-5
    x0, v0, m = np.array(state.pos), np.array(state.vel), state.mass
    budget = energy_budget.EnergyBudget(None, [clump_id])
    steps = 25000
    _run(budget, steps)
    result, terms = budget.budget()
    x1, v1 = np.array(state.pos), np.array(state.vel)
    assert x1[0] - x0[0] > 5 * 0.3                                   # it went round the cell more than five times
    assert v1 == pytest.approx(v0 + steps * O.dt * gravity, rel=1e-12, abs=1e-12)   # the leapfrog's exactness
    expected = 0.5 * m * (v1 @ v1 - v0 @ v0)
    # every term is a sum of 25 000 steps of numbers of order 1e-3 J: round-off ~1e-12 relative
    assert terms["gravity_j"] == pytest.approx(expected, rel=1e-10)
    assert terms["gravity_j"] == pytest.approx(m * gravity @ (x1 - x0) - 0.5 * m * gravity @ (v1 - v0) * O.dt, rel=1e-10)
    assert result["work_in_j"] == terms["gravity_j"]
    d = result["dissipated_j"]
    assert all(d[k] == 0.0 for k in energy_budget.PAIR_KEYS + ("lattice_damping_j", "carried_out_j", "released_in_j"))
    assert d["clump_rotation_integrator_j"] != 0.0
    assert abs(result["residual_j"]) <= 1e-10 * result["work_in_j"]


def test_a_sphere_launched_sliding_on_a_plane_loses_two_sevenths_of_its_energy_to_friction():
    """A solid sphere set sliding at v0 without spin on a plane with Coulomb friction rolls at
    5/7 v0 once the slip stops, whatever the friction coefficient: friction took 2/7 of 1/2 m v0^2
    (the rotation took 2/7 x 5/7 of it).  The sphere first settles on the wall (the budget starts
    after that), then is launched: the launch is kinetic energy imposed from outside."""
    material = materials.add_gravel_material(GRAVEL)
    materials.assemble_engines((0.0, 0.0, -9.81), walls=True)
    O.bodies.append(utils.wall(0.0, axis=2, material=material, mask=materials.STONE_BIT))
    radius = 0.02
    sphere = materials.gravel_sphere((0.0, 0.0, radius), radius, material)
    O.dt = 1e-5
    for _ in range(20000):              # settle: the dashpot damps the bounce on the spring
        O.step()
    state = O.bodies[sphere].state
    assert abs(state.vel[2]) < 1e-6
    budget = energy_budget.EnergyBudget(None, [sphere])
    v0 = 1.0
    state.vel = (v0, 0.0, 0.0)
    budget.after_changes()
    launch_j = 0.5 * state.mass * v0 ** 2
    # sliding lasts 2 v0 / (7 mu g) = 0.05 s; run 0.1 s
    _run(budget, 10000)
    result, terms = budget.budget()
    assert terms["imposed_j"] == pytest.approx(launch_j, rel=1e-12)
    assert state.vel[0] == pytest.approx(5.0 / 7.0 * v0, rel=1e-3)
    friction_j = result["dissipated_j"]["other_contacts_j"]       # the sphere-wall contact
    # 1e-4: what the rigid-body answer leaves out is the shear spring: once the slip stops it holds
    # up to (mu m g)^2 / (2 k_s) (measured 4.4e-7 J, 3.5e-5 of the loss) and trades energy with the
    # sphere's motion as it rings (which is why the speed is 5/7 v0 only to 2e-4, measured); the
    # slip ends within one step, at a slip speed below (7/2) mu g dt = 2e-4 m/s, so the loss's
    # timing error is below mu m g x 2e-4 m/s x dt = 1e-9 J.  Measured: 4.5e-6 off 2/7.
    assert friction_j == pytest.approx(2.0 / 7.0 * launch_j, rel=1e-4)
    assert abs(result["residual_j"]) <= 1e-9 * launch_j

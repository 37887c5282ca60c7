"""The coupled loop while bodies enter and leave between its steps (stones fed, fragments released,
the outflow), on real YADE and the real fluid.

Still water fills a closed 40 mm box (16^3 cells of 2.5 mm); gravity is off in both codes, so a
body at rest in still water feels nothing, and what the fluid sees of the bodies is their volume
alone.  Spheres of 10 mm (4 cells across) enter at rest, one in the first step, one later, and one
leaves.
"""
import math

import numpy as np
import pytest

import yade_scripts  # noqa: F401  (OMP_NUM_THREADS before yade)
from yade import O, utils
from yade.wrapper import ForceResetter, FrictMat, NewtonIntegrator

from coupling.loop import CoupledLoop, DemOnFirstRank
from fluid.boundary import FreeSlipWall
from fluid.grid import MacGrid
from fluid.solver import FluidSolver, PhaseProperties
from yade_scripts.dem_driver import YadeDem

H_M = 0.0025
CELLS = (16, 16, 16)
RADIUS_M = 0.005
SPHERE_VOLUME_M3 = 4.0 / 3.0 * math.pi * RADIUS_M ** 3


def _loop():
    grid = MacGrid((0.0, 0.0, 0.0), (H_M,) * 3, CELLS)
    fluid = FluidSolver(grid, {face: FreeSlipWall() for face in ("x-", "x+", "y-", "y+", "z-", "z+")},
                        (0.0, 0.0, 0.0), PhaseProperties(rho_water_kg_m3=1000.0, mu_water_pa_s=1e-3))
    fluid.set_phi(np.ones(CELLS))
    O.reset()
    O.materials.append(FrictMat(young=1e7, poisson=0.3, density=2650.0))
    O.engines = [ForceResetter(), NewtonIntegrator(gravity=(0.0, 0.0, 0.0), damping=0.0)]
    O.dt = 1e-4
    dem = YadeDem([], dt_max_s=1e-4)
    return fluid, dem, CoupledLoop(fluid, DemOnFirstRank(dem), dt_max_s=2e-3)


def _solid_volume_m3(fluid):
    return float(fluid.alpha_s.sum()) * fluid.grid.cell_volume_m3


def test_bodies_enter_and_leave_between_steps():
    """The loop starts with no body; a sphere appended to the scene and added to the DEM just before
    a step is in the fluid's solid at that step (its sampled volume within 1 % of the sphere's: the
    x-y sampling's error at 4 cells across) and gets a load held on it (a body appended since the
    last YADE step cannot take a permanent force until the force container is grown: this would abort
    YADE); a second one enters; the first leaves, and the fluid sees only the second.  At rest in still
    water without gravity the loads are zero to round-off, and their work too."""
    fluid, dem, loop = _loop()
    report = loop.step()
    assert report.force_n.shape == (0, 3) and _solid_volume_m3(fluid) == 0.0

    first = O.bodies.append(utils.sphere((0.02, 0.02, 0.02), RADIUS_M))
    dem.add_bodies([first])
    report = loop.step()
    assert report.force_n.shape == (1, 3)
    assert _solid_volume_m3(fluid) == pytest.approx(SPHERE_VOLUME_M3, rel=0.01)
    one_sphere_m3 = _solid_volume_m3(fluid)

    second = O.bodies.append(utils.sphere((0.01, 0.01, 0.03), RADIUS_M))
    dem.add_bodies([second])
    report = loop.step()
    assert report.force_n.shape == (2, 3)
    assert _solid_volume_m3(fluid) == pytest.approx(2 * one_sphere_m3, rel=0.01)

    dem.remove_bodies([first])
    report = loop.step()
    assert report.force_n.shape == (1, 3) and dem.body_ids == [second]
    assert _solid_volume_m3(fluid) == pytest.approx(one_sphere_m3, rel=0.01)
    np.testing.assert_allclose(report.force_n, 0.0, atol=1e-12)
    assert abs(loop.fluid_work_j) < 1e-15
    assert tuple(O.forces.permF(first)) == (0.0, 0.0, 0.0), "a body that left keeps no fluid load"


def test_fluid_work_is_force_times_displacement():
    """A sphere launched at 0.1 m/s through still water: over one coupling step the loop's work sum is
    F . (x1 - x0) for the held force F (the torque is zero by symmetry up to round-off); checked
    against the positions read before and after, to round-off."""
    fluid, dem, loop = _loop()
    sphere = O.bodies.append(utils.sphere((0.015, 0.02, 0.02), RADIUS_M))
    dem.add_bodies([sphere])
    loop.step()                                         # the sphere enters the fluid at rest
    O.bodies[sphere].state.vel = (0.1, 0.0, 0.0)
    x0 = np.array(O.bodies[sphere].state.pos)
    work0 = loop.fluid_work_j
    report = loop.step()
    x1 = np.array(O.bodies[sphere].state.pos)
    assert report.force_n[0, 0] < 0, "the water resists the moving sphere"
    assert loop.fluid_work_j - work0 == pytest.approx(float(report.force_n[0] @ (x1 - x0)), rel=1e-9, abs=1e-18)


def test_adding_a_body_twice_is_refused():
    _, dem, _ = _loop()
    sphere = O.bodies.append(utils.sphere((0.02, 0.02, 0.02), RADIUS_M))
    dem.add_bodies([sphere])
    with pytest.raises(ValueError, match="already coupled"):
        dem.add_bodies([sphere])
    with pytest.raises(ValueError, match="not coupled"):
        dem.remove_bodies([sphere + 1])


def test_a_driver_made_anew_over_the_scene_shows_its_bodies():
    """The invert case makes a new DEM driver over the same bodies after it reloads the scene at a
    checkpoint, then stones enter.  Whatever changes the two drivers went through, the loop sees
    every body of the new one: a driver's geometry versions are never ones another driver has
    given (were they counted per driver, the new driver's second version could be the one the
    loop last saw from the old, and the loop would keep the old bodies' geometry)."""
    fluid, dem, loop = _loop()
    first = O.bodies.append(utils.sphere((0.012, 0.02, 0.02), RADIUS_M))
    dem.add_bodies([first])
    smaller = O.bodies.append(utils.sphere((0.02, 0.012, 0.02), 0.6 * RADIUS_M))
    dem.add_bodies([smaller])                          # two changes in the old driver
    loop.step()
    dem.remove_bodies([smaller])
    O.bodies.erase(smaller)
    renewed = YadeDem([first], dt_max_s=1e-4)          # as after the scene is reloaded
    loop.dem.dem = renewed
    second = O.bodies.append(utils.sphere((0.028, 0.02, 0.02), RADIUS_M))
    renewed.add_bodies([second])
    report = loop.step()
    assert report.force_n.shape == (2, 3)
    assert _solid_volume_m3(fluid) == pytest.approx(2 * SPHERE_VOLUME_M3, rel=0.02)
    versions = {dem.geometry_version, renewed.geometry_version, YadeDem([], dt_max_s=1e-4).geometry_version}
    assert len(versions) == 3

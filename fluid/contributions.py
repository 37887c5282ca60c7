"""Contributions that FluidSolver.step takes at two of its stages, so that a source term joins the
step without the step being edited.

Body forces (the acceleration stage).  A body force is an object with

    face_force_density(faces) -> (f_x, f_y, f_z)

N per m^3 of the mixture on the faces normal to x, y and z (padded face arrays, fluid/grid.py),
evaluated once per step from the densities at t^n (`FaceDensities`) and added, as gravity is, in
every momentum stage (advection.momentum_stage).  A body force acts on the whole mixture of a face,
so the solid's share of it reaches the solid through the momentum the step exchanges with it
(fluid/solid_force.py): a mean pressure gradient pushes the gravel as it pushes the water.  The one
exception is `Gravity`, which the solver always holds first: the solid's weight is the DEM's, so
gravity acts on the fluid phases only and the solid force leaves it out (fluid/solver.py's module
doc).  Body forces do not limit the time step; a case that adds a large one caps dt itself.

Viscosity contributions (the properties stage).  An object with

    cell_viscosity(solver, velocity, rho_cell) -> mu (padded cell array, ghosts filled, Pa s)

is added to the mixture viscosity of the cells for every momentum stage (on that stage's velocity)
and for the viscous time-step limit (on the velocity at t^n).  The Smagorinsky model is one
(SolverSettings.les registers it).
"""
from dataclasses import dataclass

import numpy as np

from .viscous import smagorinsky_viscosity


@dataclass(frozen=True)
class FaceDensities:
    """Per axis a, the padded arrays on the faces normal to a at the start of the step: the
    mixture density `rho`, the fluid phases' density `rho_fluid` (phi rho_w + (1 - phi) rho_a,
    without the solid) and the solid fraction `alpha_solid` (the face mean of alpha_s)."""
    rho: tuple
    rho_fluid: tuple
    alpha_solid: tuple


def _vector(value, name):
    """`value` as 3 finite floats; a ValueError naming `name` otherwise."""
    vector = np.asarray(value, dtype=float)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} must be 3 finite numbers (got {value!r})")
    return vector


class Gravity:
    """g on the fluid phases: rho_fluid,f g_a on every face normal to a (module doc)."""

    def __init__(self, gravity_m_s2):
        self.gravity_m_s2 = _vector(gravity_m_s2, "gravity_m_s2")

    def face_force_density(self, faces):
        return tuple(faces.rho_fluid[a] * float(self.gravity_m_s2[a]) for a in range(3))


class UniformForceDensity:
    """A force per unit volume, the same on every face and at every time: e.g. the mean pressure
    gradient -dP/dx that drives the flow through a periodic reach (then f = (-dP/dx, 0, 0))."""

    def __init__(self, force_density_n_m3):
        self.force_density_n_m3 = _vector(force_density_n_m3, "force_density_n_m3")

    def face_force_density(self, faces):
        return tuple(np.full_like(faces.rho[a], self.force_density_n_m3[a]) for a in range(3))


class SmagorinskyViscosity:
    """The Smagorinsky eddy viscosity rho (C_s Delta)^2 |S| (viscous.smagorinsky_viscosity)."""

    def __init__(self, constant):
        if not constant >= 0:
            raise ValueError(f"smagorinsky_constant must be >= 0 (got {constant!r})")
        self.constant = constant

    def cell_viscosity(self, solver, velocity, rho_cell):
        mu_t = smagorinsky_viscosity(velocity, rho_cell, solver.grid.spacing_m, self.constant)
        return solver.ghosts.fill_centre(mu_t, "scalar")

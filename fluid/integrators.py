"""Explicit time integrators of the momentum stages, as data: Shu-Osher tables of strong-stability-
preserving Runge-Kutta schemes.

FluidSolver.step advances the mass-consistent state q = (rho_f, rho_f u) on the faces by the stages
of the chosen integrator, each followed by a projection (incremental pressure, p += dp):

    q_0 = q^n,    q_k = a_k q^n + b_k (q_{k-1} + dt L(q_{k-1})),   k = 1 .. s,    q^{n+1} = q_s,

L the advection, viscous, body-force and -grad p terms of one forward-Euler momentum stage
(advection.momentum_stage).  A row with a_k = 0 is a plain forward-Euler stage; a row with a_k > 0
is combined by _step_kernels.stage_mean / stage_velocity as a_k (q^n + (b_k / a_k) q*), which for
a_k = b_k is the Heun mean (q^n + q*) / 2 to the last bit.  Each scheme is SSP (a convex combination
of forward-Euler steps), so Koren's TVD transport stays TVD under the CFL condition forward Euler
needs.  tests/fluid/test_convergence.py measures every registered scheme's order in time.
"""
from dataclasses import dataclass

from .registry import Registry


@dataclass(frozen=True)
class TimeIntegrator:
    name: str
    order: int          # the temporal order the step reaches with it (measured, tests/fluid)
    stages: tuple       # ((a_1, b_1), ..., (a_s, b_s)): a_1 = 0, b_1 = 1, a_k + b_k = 1
    source: str

    def __post_init__(self):
        if not self.stages or self.stages[0] != (0.0, 1.0):
            raise ValueError(f"{self.name}: the first stage must be (0, 1), a forward-Euler stage")
        for a, b in self.stages:
            if not (0 <= a < 1 and 0 < b <= 1 and a + b == 1.0):
                raise ValueError(f"{self.name}: stage ({a}, {b}) is not a convex combination")


TIME_INTEGRATORS = Registry("time_integrator", (
    TimeIntegrator("ssp-rk2", 2, ((0.0, 1.0), (0.5, 0.5)),
                   "Heun's method, the optimal two-stage SSP Runge-Kutta scheme: Shu & Osher (1988), "
                   "J. Comput. Phys. 77, 439-471; Gottlieb & Shu (1998), Math. Comp. 67, 73-85"),
    TimeIntegrator("euler", 1, ((0.0, 1.0),),
                   "forward Euler, the base step of every SSP scheme: Gottlieb, Shu & Tadmor (2001), "
                   "SIAM Review 43, 89-112"),
))

"""The one-fluid solver: water, air and solid as one incompressible fluid of variable density.

Mixture closures, per cell (arithmetic volume averages of the phases):

    rho = alpha_s rho_s + (1 - alpha_s) (phi rho_w + (1 - phi) rho_a)
    mu  = alpha_s mu_s  + (1 - alpha_s) (phi mu_w  + (1 - phi) mu_a)   (+ rho nu_t with LES)

Face values are means of the two cells; the edge viscosity is the harmonic mean of the four
cells around the edge (viscous.py says why).  mu_s only acts in partly solid cells (fully
solid cells are forced to the rigid velocity); it defaults to mu_w so that the viscous
time-step limit is the water's.

One step, in order (Basilisk-like stages; each is a method below):
 1. solid:      take alpha_s, u_solid, rho_s from the coupling (_stage_solid);
 2. properties: rho, mu at t^n (_cell_properties), their face means (_face_means), and the
                registered viscosity contributions (the Smagorinsky model with `les`) on each
                stage's velocity (_viscosity);
 3. forcing:    direct forcing of the face velocities towards u_solid (_stage_forcing, see below);
 4. acceleration: the registered body forces at t^n, gravity first (_body_force;
                fluid/contributions.py);
 5. momentum:   the stages of the registered time integrator (fluid/integrators.py; SSP-RK2 by
                default); each stage is advection of (rho_f, rho_f u) with the same fluxes
                (advection.py), viscous stress divergence, body forces, minus grad p (incremental
                pressure) (_stage_momentum), then the Shu-Osher combination (_stage_combination)
                and a projection (_stage_projection).  The advection carries the fluid phases'
                density only; the solid's excess a (rho_s - rho_fluid) stays on its faces (below);
 6. vof:        advance phi with u^{n+1} (Weymouth & Yue split sweeps, WLIC-weighted THINC fluxes,
                conservative, bounded; _stage_vof);
 7. solid force: the force density the fluid puts on the solid in each cell (_stage_solid_force).

Gravity acts on the FLUID phases only, with force density (phi rho_w + (1 - phi) rho_a) g on
each face: the solid's weight is applied by the DEM.  With this and the incremental pressure,
water at rest around a solid at rest is an exact discrete steady state in which p is the
water's hydrostatic pressure inside the solid too, so the solid receives exactly rho_w V g.

Direct forcing (Kajishima et al. 2001; Uhlmann 2005 family), split off at the start of the
step: u <- (1 - b_f) u + b_f u_s,f on every face, b_f the face mean of alpha_forced (the
hydrodynamic body, alpha_s unless the coupling gives a smaller one; fluid/solid_force.py) and
u_s,f the alpha-weighted face mean of u_solid.  The solid part of each face thus starts the
step at the rigid velocity; advection, viscous stress, gravity and pressure then act on it as
on a fluid of density rho_s (the one-fluid model of the APM code, Fukuoka et al. 2014), and
the projection comes last, so the field that advects phi is exactly divergence-free.

The solid's mass moves with the DEM, not with the fluid's advection: each momentum stage
advects the fluid phases' face density and adds the solid's excess e_f = rho_f - rho_fluid,f
back unmoved, so rho_f* = A(rho_fluid) + e_f and (rho u)* = A(rho_fluid u) + e_f u.  (A solid
lighter than the fluid around it has no excess, e_f = 0, and is advected with the mixture, which
keeps every face density positive however the fluid phases move.)  Advecting
the mixture instead would smear a heavy body's density onto the fluid faces ahead of it, and the
next step, which takes the densities from the body's new position, would keep their velocity but
not their mass: the water would gain momentum from the body's density, which its equations do
not contain (tests/fluid/test_solid_force.py holds both to the neutral body's).
Forcing before the accelerations rather than overriding the predicted velocity is what makes
the still-water state exact: an override would leave the pressure inside a solid undetermined
by the momentum equation (an undamped mode), and an RK-stage forcing term would relax a moving
solid only half-way per step.

Force on the solid (returned as `solid_force_density`, N per m^3 of cell): the momentum the
step exchanged with the solid's share of every face (fluid/solid_force.py): pressure, viscous
stress, buoyancy, the drag of the forcing in partly solid faces and the momentum of the faces
a moving body covers and uncovers, without the solid's weight.
"""
from dataclasses import dataclass

import numpy as np

from . import advection
from ._builds import threaded
from ._step_kernels import all_finite, kernels
from .boundary import GhostFiller, Periodic
from .checks import require_positive
from .contributions import FaceDensities, Gravity, SmagorinskyViscosity
from .grid import CENTRE, GHOST_LAYERS
from .integrators import TIME_INTEGRATORS
from .parallel import SlabDecomposition
from .pressure import PressureSolver, PressureNotConverged
from .viscous import SMAGORINSKY_CONSTANT


class FluidStepError(RuntimeError):
    """A step could not be taken; the message names the cause, the step and the cell.
    The solver's state is left as it was before the step."""


@dataclass(frozen=True)
class PhaseProperties:
    rho_water_kg_m3: float = 998.2    # 20 C
    rho_air_kg_m3: float = 1.204
    mu_water_pa_s: float = 1.002e-3
    mu_air_pa_s: float = 1.813e-5
    rho_solid_kg_m3: float = 2650.0   # gravel (quartz) default when the coupling gives none
    mu_solid_pa_s: float = None       # None: same as water (see module doc)

    def __post_init__(self):
        require_positive(self, "rho_water_kg_m3", "rho_air_kg_m3", "mu_water_pa_s", "mu_air_pa_s", "rho_solid_kg_m3")
        if self.mu_solid_pa_s is None:
            object.__setattr__(self, "mu_solid_pa_s", self.mu_water_pa_s)
        require_positive(self, "mu_solid_pa_s")


@dataclass(frozen=True)
class SolverSettings:
    cfl: float = 0.45               # on sum_a |u_a| dt / h_a; the split VOF needs <= 0.5 per direction
    viscous_safety: float = 0.8     # fraction of the explicit diffusion limit
    dt_min_s: float = 1e-9          # a stable step below this is an error, not a crawl
    limiter: str = "koren"          # a name in advection.LIMITERS
    time_integrator: str = "ssp-rk2"  # a name in integrators.TIME_INTEGRATORS
    les: bool = False
    smagorinsky_constant: float = SMAGORINSKY_CONSTANT
    pressure_rel_tol: float = 1e-8
    pressure_max_iterations: int = 200

    def __post_init__(self):
        if not 0 < self.cfl <= 0.5:
            raise ValueError(f"cfl must be in (0, 0.5] (got {self.cfl!r})")
        if not 0 < self.viscous_safety <= 1:
            raise ValueError(f"viscous_safety must be in (0, 1] (got {self.viscous_safety!r})")
        if not self.dt_min_s > 0:
            raise ValueError(f"dt_min_s must be > 0 (got {self.dt_min_s!r})")
        advection.LIMITERS.entry(self.limiter)
        TIME_INTEGRATORS.entry(self.time_integrator)
        if not self.smagorinsky_constant >= 0:
            raise ValueError(f"smagorinsky_constant must be >= 0 (got {self.smagorinsky_constant!r})")


@dataclass(frozen=True)
class StepReport:
    step_index: int                 # index of the step just taken (0 for the first)
    time_s: float                   # time at the end of the step
    dt_s: float
    dt_limit_s: float               # the largest stable dt at the start of the step
    pressure_iterations: tuple      # per projection (one per stage of the time integrator)
    pressure_residual: float        # largest relative residual of the projections
    max_divergence_per_s: float     # max |div u| after the step
    max_velocity_m_s: float
    water_volume_m3: float
    water_inflow_m3: float          # net water volume that entered through the boundary this step
    vof_clip_removed_m3: float = 0.0  # water the VOF sweeps' clip to phi <= 1 removed this step
    vof_clip_added_m3: float = 0.0    # water the clip to phi >= 0 added this step


class FluidSolver:
    """One-fluid solver on a MacGrid, cut into slabs along x over MPI ranks (fluid/parallel.py).

    `grid` is the whole grid; `decomposition` its cut (None: one rank, the whole grid).  Each rank
    works on its slab, `self.grid`; every public state array (`phi`, `velocity`, ... and the
    arrays `step` and `set_*` take) is the slab's part of the whole, in the convention shapes of
    `self.grid`, so that on one rank they are the whole grid's.  `step`, `state_dict`,
    `load_state_dict`, `gather_fields` and `water_volume_m3` are collective: every rank calls them."""

    def __init__(self, grid, boundaries, gravity_m_s2, properties=PhaseProperties(),
                 settings=SolverSettings(), decomposition=None):
        if decomposition is None:
            decomposition = SlabDecomposition(grid, periodic_x=isinstance(boundaries.get("x-"), Periodic))
        self.decomposition = decomposition
        self.global_grid = grid
        self.ghosts = GhostFiller(grid, boundaries, decomposition)
        self.grid = grid = decomposition.block
        gravity = Gravity(gravity_m_s2)
        self.gravity_m_s2 = gravity.gravity_m_s2
        self.properties = properties
        self.settings = settings
        self.integrator = TIME_INTEGRATORS.entry(settings.time_integrator)
        self.body_forces = [gravity]        # fluid/contributions.py; gravity always first
        self.viscosity_contributions = [SmagorinskyViscosity(settings.smagorinsky_constant)] if settings.les else []
        self._pressure = PressureSolver(self.global_grid.shape, grid.spacing_m, self.ghosts.pressure_boundary(),
                                        rel_tol=settings.pressure_rel_tol,
                                        max_iterations=settings.pressure_max_iterations, parallel=threaded(),
                                        decomposition=decomposition if decomposition.size > 1 else None)
        self._velocity = [grid.zeros() for _ in range(3)]
        self._phi = grid.zeros()
        self._pressure_field = grid.zeros()
        self._alpha_s = grid.zeros()
        self._alpha_forced = grid.zeros()   # the share the forcing acts on (<= alpha_s)
        self._u_solid = [grid.zeros() for _ in range(3)]
        self._rho_solid = np.full(grid.padded_shape, properties.rho_solid_kg_m3)
        self._solid_force = np.zeros((3,) + grid.shape)
        self._alpha_face_before = None      # the face fractions of the previous step
        self.time_s = 0.0
        self.step_index = 0
        self.water_inflow_total_m3 = 0.0

    # --- contributions ----------------------------------------------------------------------
    def add_body_force(self, contribution):
        """Register a body force (fluid/contributions.py) for every later step."""
        if not callable(getattr(contribution, "face_force_density", None)):
            raise TypeError(f"a body force needs a face_force_density(faces) method (got {contribution!r})")
        self.body_forces.append(contribution)

    def add_viscosity(self, contribution):
        """Register a viscosity contribution (fluid/contributions.py) for every later step."""
        if not callable(getattr(contribution, "cell_viscosity", None)):
            raise TypeError(f"a viscosity contribution needs a cell_viscosity(solver, velocity, rho_cell) "
                            f"method (got {contribution!r})")
        self.viscosity_contributions.append(contribution)

    # --- state access -----------------------------------------------------------------------
    @property
    def velocity(self):
        """(u on x-faces, v on y-faces, w on z-faces), copies."""
        return tuple(self.grid.from_padded(self._velocity[a], a) for a in range(3))

    @property
    def phi(self):
        return self.grid.from_padded(self._phi, CENTRE)

    @property
    def pressure_pa(self):
        return self.grid.from_padded(self._pressure_field, CENTRE)

    @property
    def alpha_s(self):
        return self.grid.from_padded(self._alpha_s, CENTRE)

    @property
    def solid_force_density(self):
        """(3, nx, ny, nz) N/m^3 the fluid exerts on the solid in each cell, from the last step."""
        return self._solid_force.copy()

    def set_phi(self, phi):
        phi = np.asarray(phi, dtype=float)
        padded = self.grid.to_padded(phi, CENTRE, "phi")
        self._raise_first([self._outside("phi", phi, 0.0, 1.0)], ValueError)
        self._phi = self.ghosts.fill_centre(padded, "phi")

    def set_velocity(self, u_x, u_y, u_z):
        self._velocity = [self.grid.to_padded(q, a, name)
                          for a, (q, name) in enumerate(zip((u_x, u_y, u_z), ("u_x", "u_y", "u_z")))]
        self.ghosts.fill_velocity(self._velocity)

    def water_volume_m3(self):
        """Water volume in the whole grid (collective)."""
        return self.decomposition.sum(float(np.sum(self.phi))) * self.grid.cell_volume_m3

    def gather_fields(self, root=0):
        """The whole grid's public fields on `root` (None elsewhere), for output: u, v, w on their
        faces, phi, pressure_pa, alpha_s (nx, ny, nz), solid_force_density (3, nx, ny, nz).
        Collective."""
        d = self.decomposition
        u, v, w = self.velocity
        fields = {"u": d.gather_x(u, extra_last=1, root=root), "v": d.gather_x(v, root=root),
                  "w": d.gather_x(w, root=root), "phi": d.gather_x(self.phi, root=root),
                  "pressure_pa": d.gather_x(self.pressure_pa, root=root),
                  "alpha_s": d.gather_x(self.alpha_s, root=root),
                  "solid_force_density": d.gather_x(self._solid_force, x_axis=1, root=root)}
        return fields if d.rank == root else None

    def _outside(self, name, value, low, high, bounds=None):
        """The message for the first cell of this slab's array `value` (nx, ny, nz) that is not finite
        or lies outside [low, high] (its index in the whole grid), or None.  bounds: how to write the
        range (default the numbers)."""
        bad = ~np.isfinite(value) | (value < low) | (value > high)
        if not np.any(bad):
            return None
        cell = tuple(int(i) for i in np.argwhere(bad)[0])
        if bounds is None:
            bounds = "be finite" if np.isinf(low) and np.isinf(high) else f"lie in [{low:g}, {high:g}]"
        return f"{name} must {bounds}; cell {self.decomposition.global_cell(cell)} has {value[cell]!r}"

    def _raise_first(self, messages, error):
        """Collective: every rank raises the first message of the lowest rank that has one."""
        message = self.decomposition.first_problem(next((m for m in messages if m is not None), None))
        if message is not None:
            raise error(message)

    # --- checkpoint -------------------------------------------------------------------------
    _ARRAYS = ("velocity_x", "velocity_y", "velocity_z", "phi", "pressure", "alpha_s",
               "u_solid", "rho_solid", "solid_force_density", "alpha_face_before",
               "alpha_forced")

    _PADDED = ("velocity_x", "velocity_y", "velocity_z", "phi", "pressure", "alpha_s", "alpha_forced",
               "rho_solid")

    def state_dict(self, root=0):
        """Everything a bitwise resume needs, as numpy arrays of the WHOLE grid (padded, fluid/grid.py),
        on `root` (None elsewhere): the layout does not depend on the rank count, so a state saved
        by N ranks resumes on M.  Collective."""
        d = self.decomposition
        padded = [self._velocity[0], self._velocity[1], self._velocity[2], self._phi, self._pressure_field,
                  self._alpha_s, self._alpha_forced, self._rho_solid]
        whole = {key: d.gather_padded(q, root) for key, q in zip(self._PADDED, padded)}
        whole["u_solid"] = [d.gather_padded(q, root) for q in self._u_solid]
        whole["solid_force_density"] = d.gather_x(self._solid_force, x_axis=1, root=root)
        whole["alpha_face_before"] = (None if self._alpha_face_before is None
                                      else [d.gather_padded(q, root) for q in self._alpha_face_before])
        if d.rank != root:
            return None
        whole["u_solid"] = np.stack(whole["u_solid"])
        whole["alpha_face_before"] = (np.zeros((0,)) if whole["alpha_face_before"] is None
                                      else np.stack(whole["alpha_face_before"]))
        whole.update(time_s=np.array(self.time_s), step_index=np.array(self.step_index),
                     water_inflow_total_m3=np.array(self.water_inflow_total_m3))
        return whole

    def load_state_dict(self, state, root=0):
        """Resume from `state_dict()`'s dict, given on `root` (the other ranks may pass None).
        Collective."""
        d = self.decomposition
        problem = None
        if d.rank == root:
            expected = self.global_grid.padded_shape
            missing = [key for key in self._ARRAYS if key not in state]
            wrong = [key for key in self._PADDED if key not in missing and np.shape(state[key]) != expected]
            if missing:
                problem = (KeyError, f"state dict lacks {missing[0]!r}")
            elif wrong:
                problem = (ValueError, f"state[{wrong[0]!r}] must have shape {expected} "
                                       f"(got {np.shape(state[wrong[0]])})")
        problem = d.comm.bcast(problem, root=root)
        if problem is not None:
            raise problem[0](problem[1])
        get = (lambda key: state[key]) if d.rank == root else (lambda key: None)
        slabs = {key: d.scatter_padded(get(key), root) for key in self._PADDED}
        self._velocity = [slabs["velocity_x"], slabs["velocity_y"], slabs["velocity_z"]]
        self._phi, self._pressure_field = slabs["phi"], slabs["pressure"]
        self._alpha_s, self._alpha_forced, self._rho_solid = slabs["alpha_s"], slabs["alpha_forced"], slabs["rho_solid"]
        self._u_solid = [d.scatter_padded(None if d.rank != root else state["u_solid"][a], root) for a in range(3)]
        self._solid_force = d.scatter_x(get("solid_force_density"), x_axis=1, root=root)
        has_before = d.comm.bcast(None if d.rank != root else int(np.size(state["alpha_face_before"]) > 0), root)
        self._alpha_face_before = None if not has_before else [
            d.scatter_padded(None if d.rank != root else state["alpha_face_before"][a], root) for a in range(3)]
        scalars = d.comm.bcast(None if d.rank != root else (float(state["time_s"]), int(state["step_index"]),
                                                          float(state["water_inflow_total_m3"])), root)
        self.time_s, self.step_index, self.water_inflow_total_m3 = scalars

    # --- time-step control ------------------------------------------------------------------
    def stable_dt_s(self):
        """(largest stable dt, which limit, the cell that sets it).

        Advection: dt <= cfl / sum_a(|u_a| / h_a) with face speeds taken at the cell's lower faces
        and upper faces (the larger), on the velocity the step advects: the one after the
        step-start forcing towards the solid's velocity (a body set moving through still liquid
        must limit dt by its own speed).  Diffusion: explicit stress-form diffusion is stable for
        dt <= 1 / (2 nu (sum_a 1/h_a^2 + max_a 1/h_a^2)) (the normal stress carries 2 mu).
        Gravity: see below."""
        grid, h = self.grid, self.grid.spacing_m
        _, u_solid_face, forced_face = self._solid_on_faces()
        rho_c, _, mu_c = self._cell_properties(self._phi, self._alpha_s, self._rho_solid)
        mu_c = self._viscosity(mu_c, self._velocity, rho_c)
        # Kinematic viscosity seen by each face's momentum: the larger viscosity of its two
        # cells over the face density (the momentum of a face next to water, in air, must not
        # be diffused explicitly with the water's viscosity over the air's density).
        rate, nu = np.empty(grid.shape), np.empty(grid.shape)
        kernels().stable_dt_rates(*self._velocity, *forced_face, *u_solid_face, mu_c, rho_c, *h, rate, nu)
        inv_h2 = sum(1.0 / hh ** 2 for hh in h) + max(1.0 / hh ** 2 for hh in h)
        dt_visc = self.settings.viscous_safety / (2.0 * nu * inv_h2)
        with np.errstate(divide="ignore"):
            dt_adv = np.where(rate > 0, self.settings.cfl / np.where(rate > 0, rate, 1.0), np.inf)
        # Gravity: a parcel starting from rest must not fall more than cfl cells in one step,
        # g dt^2 <= cfl h  (the usual body-force limit of explicit VOF codes, e.g. Kang et al. 2000).
        g_rate = max((abs(self.gravity_m_s2[a]) / h[a] for a in range(3)), default=0.0)
        dt_grav = np.full(grid.shape, np.sqrt(self.settings.cfl / g_rate) if g_rate > 0 else np.inf)
        candidates = (("advection (CFL)", dt_adv), ("viscous diffusion", dt_visc), ("gravity", dt_grav))
        best = None
        for name, field in candidates:
            cell = np.unravel_index(int(np.argmin(field)), field.shape)
            if best is None or field[cell] < best[0]:
                best = (float(field[cell]), name, self.decomposition.global_cell(cell))
        # The smallest over the ranks; ties go to the lowest rank, so every rank agrees.
        return min(self.decomposition.allgather(best), key=lambda limit: limit[0])

    # --- the step ---------------------------------------------------------------------------
    def step(self, dt_s=None, alpha_s=None, u_solid=None, rho_solid=None, dt_max_s=np.inf, alpha_forced=None):
        """Advance by dt_s (None: the stable limit, seen with the new solid in place, capped at
        dt_max_s).  alpha_s (nx,ny,nz) in [0, 1], u_solid (3,nx,ny,nz) m/s, rho_solid scalar or
        (nx,ny,nz) kg/m^3; None keeps the previous value.  alpha_forced (nx,ny,nz), 0 <= it <=
        alpha_s: the share the direct forcing acts on, the hydrodynamic body (module doc); None
        with a new alpha_s: alpha_s itself."""
        if not dt_max_s > 0:
            raise ValueError(f"dt_max_s must be > 0 (got {dt_max_s!r})")
        n = self.step_index
        self._stage_solid(alpha_s, u_solid, rho_solid, alpha_forced)
        self.ghosts.fill_velocity(self._velocity)
        self.ghosts.fill_centre(self._phi, "phi")
        self.ghosts.fill_centre(self._pressure_field, "pressure")
        dt_limit, reason, cell = self.stable_dt_s()
        if dt_limit < self.settings.dt_min_s:
            raise FluidStepError(f"step {n}: the {reason} limit {dt_limit:.3e} s at cell {cell} is "
                                 f"below dt_min_s {self.settings.dt_min_s:.3e} s: the CFL limit cannot be met")
        if dt_s is None:
            dt_s = min(dt_limit, dt_max_s)
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be > 0 (got {dt_s!r})")
        if dt_s > dt_limit * (1.0 + 1e-12):
            raise FluidStepError(f"step {n}: dt_s {dt_s:.6e} s exceeds the {reason} limit "
                                 f"{dt_limit:.6e} s set by cell {cell}")

        rho_c, rho_fluid_c, mu_c = self._cell_properties(self._phi, self._alpha_s, self._rho_solid)
        rho_face, rho_fluid_face = self._face_means(rho_c, rho_fluid_c)
        solid_excess = [np.maximum(r - f, 0.0) for r, f in zip(rho_face, rho_fluid_face)]
        if not any(np.any(e) for e in solid_excess):     # ghosts included: a neighbour's solid counts
            solid_excess = None
        alpha_face, u_solid_face, forced_face = self._solid_on_faces()
        velocity0 = self._stage_forcing(forced_face, u_solid_face)
        body_force = self._body_force(FaceDensities(tuple(rho_face), tuple(rho_fluid_face), tuple(alpha_face)))

        velocity, rho, pressure, infos = velocity0, rho_face, self._pressure_field, []
        for k, (a, b) in enumerate(self.integrator.stages):
            rho_stage, momentum = self._stage_momentum(velocity, rho, pressure, mu_c, rho_c, body_force, dt_s,
                                                       solid_excess)
            if a == 0.0:
                rho, velocity = rho_stage, [m / r for m, r in zip(momentum, rho_stage)]
            else:
                rho, velocity = self._stage_combination(a, b, rho_face, velocity0, rho_stage, momentum)
            dp, info = self._stage_projection(velocity, rho, dt_s, n, str(k + 1))
            pressure = pressure + dp
            infos.append(info)
        self.ghosts.fill_centre(pressure, "pressure")

        phi_new, inflow_m3, (clip_removed_m3, clip_added_m3) = self._stage_vof(velocity, dt_s)
        solid_force = self._stage_solid_force(velocity, dt_s, alpha_face, forced_face, u_solid_face, rho_face,
                                              rho_fluid_face)
        self._check_finite(n, velocity, phi_new, pressure)

        self._velocity, self._phi, self._pressure_field = velocity, phi_new, pressure
        self._solid_force = solid_force
        self._alpha_face_before = forced_face
        self.time_s += dt_s
        self.step_index += 1
        self.water_inflow_total_m3 += inflow_m3
        divergence = self._divergence(velocity)[self.grid.interior(CENTRE)]
        d = self.decomposition
        return StepReport(
            step_index=n, time_s=self.time_s, dt_s=float(dt_s), dt_limit_s=dt_limit,
            pressure_iterations=tuple(info.iterations for info in infos),
            pressure_residual=float(max(info.relative_residual for info in infos)),
            max_divergence_per_s=d.max(float(np.max(np.abs(divergence)))),
            max_velocity_m_s=d.max(float(max(np.max(np.abs(self.grid.from_padded(velocity[a], a)))
                                            for a in range(3)))),
            water_volume_m3=self.water_volume_m3(), water_inflow_m3=inflow_m3,
            vof_clip_removed_m3=clip_removed_m3, vof_clip_added_m3=clip_added_m3)

    # --- stages -----------------------------------------------------------------------------
    def _stage_solid(self, alpha_s, u_solid, rho_solid, alpha_forced=None):
        """Take the solid's fields (None keeps the previous); all are checked, in one collective,
        before any is taken, so that a bad one leaves the solver as it was."""
        grid = self.grid
        problems = []
        alpha = forced = rho = None
        if alpha_s is not None:
            alpha = np.asarray(alpha_s, dtype=float)
            grid.to_padded(alpha, CENTRE, "alpha_s")  # shape check
            problems.append(self._outside("alpha_s", alpha, 0.0, 1.0))
        if alpha_forced is not None:
            forced = np.asarray(alpha_forced, dtype=float)
            grid.to_padded(forced, CENTRE, "alpha_forced")
            upper = (self.alpha_s if alpha is None else alpha) * (1.0 + 1e-12)
            problems.append(self._outside("alpha_forced", forced, 0.0, upper, bounds="lie in [0, alpha_s]"))
        if u_solid is not None:
            u_solid = np.asarray(u_solid, dtype=float)
            if u_solid.shape != (3,) + grid.shape:
                raise ValueError(f"u_solid must have shape {(3,) + grid.shape} (got {u_solid.shape})")
            problems.append(self._outside("u_solid", np.max(np.abs(u_solid), axis=0), -np.inf, np.inf))
        if rho_solid is not None:
            rho = np.broadcast_to(np.asarray(rho_solid, dtype=float), grid.shape) if np.ndim(rho_solid) == 0 \
                else np.asarray(rho_solid, dtype=float)
            if rho.shape != grid.shape:
                raise ValueError(f"rho_solid must be a scalar or have shape {grid.shape} (got {rho.shape})")
            problems.append(self._outside("rho_solid", rho, np.nextafter(0.0, 1.0), np.inf, bounds="be > 0"))
        self._raise_first(problems, ValueError)
        if alpha is not None:
            self._alpha_s = self.ghosts.fill_centre(grid.to_padded(alpha, CENTRE, "alpha_s"), "scalar")
            self._alpha_forced = self._alpha_s
        if forced is not None:
            self._alpha_forced = self.ghosts.fill_centre(grid.to_padded(forced, CENTRE, "alpha_forced"), "scalar")
        if u_solid is not None:
            self._u_solid = [self.ghosts.fill_centre(grid.to_padded(u_solid[a], CENTRE, "u_solid"), "scalar")
                             for a in range(3)]
        if rho is not None:
            self._rho_solid = self.ghosts.fill_centre(grid.to_padded(rho, CENTRE, "rho_solid"), "scalar")

    def _cell_properties(self, phi, alpha, rho_solid):
        pp = self.properties
        rho, rho_fluid, mu = np.empty_like(phi), np.empty_like(phi), np.empty_like(phi)
        kernels().cell_properties(phi, alpha, rho_solid, pp.rho_water_kg_m3, pp.rho_air_kg_m3, pp.mu_water_pa_s,
                                  pp.mu_air_pa_s, pp.mu_solid_pa_s, rho, rho_fluid, mu)
        return rho, rho_fluid, mu

    def _viscosity(self, mu_c, velocity, rho_c):
        """mu_c plus every registered viscosity contribution on `velocity` (module doc, stage 2)."""
        for contribution in self.viscosity_contributions:
            mu_c = mu_c + contribution.cell_viscosity(self, velocity, rho_c)
        return mu_c

    def _body_force(self, faces):
        """Per axis, the sum of the registered body forces on the faces (N/m^3), gravity first."""
        total = None
        for contribution in self.body_forces:
            force = contribution.face_force_density(faces)
            total = list(force) if total is None else [t + f for t, f in zip(total, force)]
        return total

    def _solid_on_faces(self):
        """(alpha_f, u_s,f, forced alpha_f): face means of the cells' solid fractions, the
        alpha-weighted face mean of u_solid."""
        alpha_face, u_face, forced_face = [], [], []
        for a in range(3):
            alpha_face.append(np.empty_like(self._alpha_s))
            u_face.append(np.empty_like(self._alpha_s))
            forced_face.append(np.empty_like(self._alpha_s))
            kernels().solid_on_faces(self._alpha_s, self._u_solid[a], self._alpha_forced, a, alpha_face[a], u_face[a],
                                     forced_face[a])
        return alpha_face, u_face, forced_face

    def _stage_vof(self, velocity, dt_s):
        """Split THINC/Weymouth-Yue sweeps with the END-of-step velocity u^{n+1}: updating the
        interface with the new velocity (symplectic Euler) keeps the gravity-wave mode of the
        interface neutral; advancing it with u^n (forward Euler) makes it grow by about
        (omega dt)^2 / 2 per step, which still water at dt ~ sqrt(h/g) shows within 100 steps.
        The sweeps are sub-cycled so that each keeps |u| dt / h <= 1/2 (the Weymouth-Yue bound).
        Returns phi^{n+1}, the net water volume that entered through the boundary, and the water
        volumes (removed, added) by the sweeps' clip of phi to [0, 1] (the Weymouth-Yue bounds
        make both zero in exact arithmetic; what remains is round-off and the projection's
        divergence residual)."""
        g, shape, h = GHOST_LAYERS, self.grid.shape, self.grid.spacing_m
        courant = self.decomposition.max(
            max(float(np.max(np.abs(velocity[a][self.grid.interior(a)]))) * dt_s / h[a] for a in range(3)))
        substeps = max(1, int(np.ceil(courant / 0.5)))
        dt_sub = dt_s / substeps
        phi = self._phi.copy()
        inflow_cells, removed_cells, added_cells = 0.0, 0.0, 0.0
        cells = self.grid.interior(CENTRE)
        for sub in range(substeps):
            full = (phi > 0.5).astype(float)
            for axis in advection.sweep_order(self.step_index + sub):
                phi, flux, clipped = advection.vof_sweep(phi, full, velocity[axis], axis, dt_sub, h)
                clipped = clipped[cells]
                removed_cells += float(np.sum(np.maximum(clipped, 0.0)))
                added_cells -= float(np.sum(np.minimum(clipped, 0.0)))
                name = "xyz"[axis]
                if not isinstance(self.ghosts.boundaries[name + "-"], Periodic):
                    interior = list(self.grid.interior(CENTRE))
                    low, high = list(interior), list(interior)
                    low[axis], high[axis] = g - 1, g + shape[axis] - 1
                    d = self.decomposition
                    if axis != 0 or d.has_lower_boundary:
                        inflow_cells += float(np.sum(flux[tuple(low)]))
                    if axis != 0 or d.has_upper_boundary:
                        inflow_cells -= float(np.sum(flux[tuple(high)]))
                self.ghosts.fill_centre(phi, "phi")
        d, volume = self.decomposition, self.grid.cell_volume_m3
        removed, added = d.sum_array(np.array([removed_cells, added_cells])) * volume
        return phi, d.sum(inflow_cells) * volume, (float(removed), float(added))

    def _stage_momentum(self, velocity, rho_face, pressure, mu_c, rho_c, body_force, dt_s, solid_excess):
        """Advection (mass-consistent), viscous, body forces and -grad p over dt_s, forward Euler.
        solid_excess: per axis the solid's excess face density, left in place (module doc; None:
        no solid).  Returns (rho_face*, momentum*)."""
        mu_total = self._viscosity(mu_c, velocity, rho_c)
        advected = rho_face if solid_excess is None else [r - e for r, e in zip(rho_face, solid_excess)]
        rho_new, momentum = advection.momentum_stage(velocity, advected, pressure, mu_total, body_force, dt_s,
                                                     self.grid.spacing_m, self.settings.limiter)
        if solid_excess is not None:
            rho_new = [r + e for r, e in zip(rho_new, solid_excess)]
            momentum = [m + e * u for m, e, u in zip(momentum, solid_excess, velocity)]
        for a in range(3):
            self.ghosts.fill_face_scalar(rho_new[a], a)
        return rho_new, momentum

    def _face_means(self, rho_c, rho_fluid_c):
        """Per axis: the mixture density on the faces (ghosts filled like every advected field:
        the transport's limited stencil reads two faces beyond a slab's first face, at a cut the
        neighbour's) and the fluid-phase density on them (ghosts filled too: the advection
        carries it, _stage_momentum)."""
        rho_face, rho_fluid_face = [], []
        for a in range(3):
            face, fluid = np.empty_like(rho_c), np.empty_like(rho_c)
            kernels().face_means(rho_c, rho_fluid_c, a, face, fluid)
            rho_face.append(self.ghosts.fill_face_scalar(face, a))
            rho_fluid_face.append(self.ghosts.fill_face_scalar(fluid, a))
        return rho_face, rho_fluid_face

    def _stage_combination(self, a, b, rho_face, velocity0, rho_stage, momentum):
        """A Shu-Osher stage a q^n + b q* (fluid/integrators.py): rho = a (rho^n + (b/a) rho*)
        (ghosts filled) and u = a (rho^n u^n + (b/a) (rho u)*) / rho, before its projection; for
        SSP-RK2's last stage the Heun mean (rho^n + rho*) / 2, (rho^n u^n + (rho u)*) / 2 / rho."""
        rho_end, velocity = [], []
        for axis in range(3):
            rho = np.empty_like(rho_face[axis])
            kernels().stage_mean(rho_face[axis], rho_stage[axis], float(a), float(b / a), rho)
            rho_end.append(self.ghosts.fill_face_scalar(rho, axis))
            u = np.empty_like(rho)
            kernels().stage_velocity(rho_face[axis], velocity0[axis], momentum[axis], rho_end[axis], float(a),
                                     float(b / a), u)
            velocity.append(u)
        return rho_end, velocity

    def _stage_forcing(self, alpha_face, u_solid_face):
        """Direct forcing: u <- (1 - alpha_f) u + alpha_f u_s,f on every face."""
        velocity = [np.empty_like(self._velocity[a]) for a in range(3)]
        for a in range(3):
            kernels().forcing(self._velocity[a], alpha_face[a], u_solid_face[a], velocity[a])
        return self.ghosts.fill_velocity(velocity)

    def _divergence(self, velocity):
        out = np.empty_like(velocity[0])
        kernels().divergence(*velocity, *self.grid.spacing_m, out)
        return out

    def _stage_projection(self, velocity, rho_face, dt_s, step, stage):
        """Solve div(beta grad dp) = div(u*) / dt, beta = 1/rho_f; u = u* - dt beta grad dp."""
        grid, h = self.grid, self.grid.spacing_m
        self.ghosts.fill_velocity(velocity)
        interior = grid.interior(CENTRE)
        rhs = self._divergence(velocity)[interior] / dt_s
        d = self.decomposition
        message = None
        if not all_finite(rhs):
            cell = d.global_cell(np.argwhere(~np.isfinite(rhs))[0])
            message = (f"step {step}, projection {stage}: the velocity divergence is not "
                       f"finite at cell {cell}; state kept at t = {self.time_s:.6g} s")
        message = d.first_problem(message)
        if message is not None:
            raise FluidStepError(message)
        beta = [1.0 / rho_face[a][grid.interior(a)] for a in range(3)]
        try:
            dp, info = self._pressure.solve(rhs, *beta)
        except PressureNotConverged as exc:  # raised on every rank alike (the residual is global)
            local = np.unravel_index(int(np.argmax(np.abs(rhs))), rhs.shape)
            cell = max(d.allgather((float(np.abs(rhs[local])), d.global_cell(local))))[1]
            raise FluidStepError(f"step {step}, projection {stage}: pressure solve did not converge "
                                 f"({exc}); the largest divergence source is at cell {cell}") from exc
        dp_padded = self.ghosts.fill_centre(grid.to_padded(dp, CENTRE, "pressure increment"), "pressure")
        for a in range(3):
            corrected = np.empty_like(velocity[a])
            kernels().project_axis(velocity[a], rho_face[a], dp_padded, float(dt_s), h[a], a, corrected)
            velocity[a] = corrected
        self.ghosts.fill_velocity(velocity)
        return dp_padded, info

    def _stage_solid_force(self, velocity_end, dt_s, alpha_face, forced_face, u_solid_face, rho_face,
                           rho_fluid_face):
        """The momentum the step exchanged with the solid, on cells (fluid/solid_force.py);
        self._velocity is still u^n, the velocity before the forcing."""
        interior = self.grid.interior(CENTRE)
        before = self._alpha_face_before
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0 (got {dt_s!r})")
        force = np.empty((3,) + self.grid.shape)
        cell_force = np.empty_like(self._alpha_s)
        for a in range(3):
            kernels().solid_force_axis(self._alpha_s, velocity_end[a], self._velocity[a], float(dt_s), alpha_face[a],
                                       forced_face[a], forced_face[a] if before is None else before[a],
                                       before is not None, u_solid_face[a], rho_face[a], rho_fluid_face[a],
                                       float(self.gravity_m_s2[a]), a, cell_force)
            force[a] = cell_force[interior]
        return force

    def _check_finite(self, step, velocity, phi, pressure):
        fields = [("u_x", velocity[0], 0), ("u_y", velocity[1], 1), ("u_z", velocity[2], 2),
                  ("phi", phi, CENTRE), ("pressure", pressure, CENTRE)]
        message = None
        for name, field, location in fields:
            inner = field[self.grid.interior(location)]
            if not all_finite(inner):
                index = self.decomposition.global_cell(np.argwhere(~np.isfinite(inner))[0])
                message = (f"step {step}: {name} is not finite at index {index} "
                           f"(location {'cell' if location is CENTRE else 'face'}); state kept at "
                           f"t = {self.time_s:.6g} s")
                break
        message = self.decomposition.first_problem(message)
        if message is not None:
            raise FluidStepError(message)

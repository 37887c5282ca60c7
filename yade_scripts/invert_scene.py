"""What the invert cases share: the parameters of the concrete, the gravel and the abrasion model
(defaults: the paper's, and the assumptions stated beside them), and the scene they build.

The numbers the paper gives (section 4.1): concrete spheres of 0.02 m, C_w = 1.1e-7 m3/J,
sigma_t0 = 2.7e6 Pa (1/12 of the compressive strength), beta = 4800 (33.3 h in 25 s), gravel of
five sizes 0.04-0.15 m.  What it leaves open, assumed here:
- Contact stiffness: gravel E = 1e8 Pa, far below the real ~5e10 Pa, so that the DEM step is
  ~3e-5 s instead of ~1e-6 s.  The energy a contact loses, which drives abrasion, does not depend
  on the stiffness for a given restitution and friction (a dashpot loses (1 - e^2) of the normal
  impact energy whatever k is); peak contact forces scale as sqrt(k), so single-impact fracture is
  under-predicted.  The concrete's bonds have the real concrete's E = 3e10 Pa (invert_builder).
- Grading: Fig. 7 gives the curve, not numbers; the mass fractions are read off it roughly.
- Restitution 0.5 of a stone on concrete, friction angles 30 deg (stone) and 35 deg (bonds).
"""
import math
from dataclasses import dataclass

import numpy as np

from coupling.case import require, require_positive
from fluid.constants import GRAVITY_M_S2
from yade import O
from yade_scripts import abrasion, materials
from yade_scripts.invert_builder import DEFAULT_DYNAMIC_LAYERS, DEFAULT_INERTIA_FACTOR, build_invert


@dataclass(frozen=True)
class Concrete:
    sphere_diameter_m: float = 0.02      # paper
    density_kg_m3: float = 2300.0
    young_pa: float = 3.0e10             # real concrete: the bonds' stiffness
    poisson: float = 0.2
    friction_angle_deg: float = 35.0     # friction angle of the bonds' Mohr-Coulomb line (assumed)
    sigma_t0_pa: float = 2.7e6           # paper: 1/12 of the compressive strength
    inertia_factor: float = DEFAULT_INERTIA_FACTOR   # invert_builder's docstring
    dynamic_layers: int = DEFAULT_DYNAMIC_LAYERS
    lattice_damping: float = materials.DEFAULT_CONCRETE_DAMPING

    def __post_init__(self):
        require_positive(self, "sphere_diameter_m", "density_kg_m3", "young_pa", "sigma_t0_pa")
        require(0 < self.poisson < 0.5, "poisson", "must lie in (0, 0.5)", self.poisson)
        require(0 <= self.friction_angle_deg < 90, "friction_angle_deg", "must lie in [0, 90)", self.friction_angle_deg)
        require(self.inertia_factor >= 1, "inertia_factor", "must be >= 1", self.inertia_factor)
        require(self.dynamic_layers >= 1, "dynamic_layers", "must be >= 1", self.dynamic_layers)
        require(0 <= self.lattice_damping < 1, "lattice_damping", "must lie in [0, 1)", self.lattice_damping)


@dataclass(frozen=True)
class Gravel:
    sizes_m: tuple[float, ...] = (0.04, 0.05, 0.075, 0.1, 0.15)     # paper
    mass_fractions: tuple[float, ...] = (0.10, 0.15, 0.25, 0.30, 0.20)  # assumed, read off Fig. 7
    density_kg_m3: float = 2650.0
    young_pa: float = 1.0e8              # reduced stiffness (module docstring)
    poisson: float = 0.25
    restitution: float = 0.5             # normal restitution of a stone on concrete (assumed)
    friction_angle_deg: float = 30.0     # stone-stone and stone-concrete sliding friction (assumed)

    def __post_init__(self):
        require(len(self.sizes_m) == len(self.mass_fractions) > 0, "mass_fractions",
                "must give one fraction per size", self.mass_fractions)
        require(all(s > 0 for s in self.sizes_m), "sizes_m", "must be > 0", self.sizes_m)
        require(all(f >= 0 for f in self.mass_fractions) and math.isclose(sum(self.mass_fractions), 1, rel_tol=1e-6),
                "mass_fractions", "must be >= 0 and sum to 1", self.mass_fractions)
        require_positive(self, "density_kg_m3", "young_pa")
        require(0 < self.restitution <= 1, "restitution", "must lie in (0, 1]", self.restitution)
        require(0 <= self.friction_angle_deg < 90, "friction_angle_deg", "must lie in [0, 90)", self.friction_angle_deg)
        require(0 < self.poisson < 0.5, "poisson", "must lie in (0, 0.5)", self.poisson)


@dataclass(frozen=True)
class Abrasion:
    abrasion_coeff_m3_per_j: float = 1.1e-7   # C_w (paper, after Ishibashi 1983)
    acceleration_beta: float = 4800.0         # beta: 25 s simulated stand for 33.3 h (paper)
    map_cell_m: float = 0.02             # plan-view cell of the abrasion-depth map

    def __post_init__(self):
        require_positive(self, "abrasion_coeff_m3_per_j", "acceleration_beta", "map_cell_m")


@dataclass(frozen=True)
class Run:
    """How long, how often to write, the DEM step's safety factor (materials), the random seed."""
    end_time_s: float = 1.0
    output_interval_s: float = 0.05
    time_step_safety: float = materials.DEFAULT_TIME_STEP_SAFETY
    seed: int = 1

    def __post_init__(self):
        require_positive(self, "end_time_s", "output_interval_s")
        require(0 < self.time_step_safety < materials.UNSTABLE_TIME_STEP_SAFETY, "time_step_safety",
                f"must lie in (0, {materials.UNSTABLE_TIME_STEP_SAFETY:g}): above it the DEM step exceeds the stable "
                "limit (yade_scripts/materials.py)", self.time_step_safety)


def gravity_in_channel_frame(bed_slope):
    """x down the bed, z normal to it: g (sin a, 0, -cos a) for a slope tan a."""
    angle = math.atan(bed_slope)
    return np.array([GRAVITY_M_S2 * math.sin(angle), 0.0, -GRAVITY_M_S2 * math.cos(angle)])


def add_materials(concrete, gravel):
    """The gravel and concrete materials in O.materials: (gravel id, concrete id)."""
    gravel_id = materials.add_gravel_material(materials.ContactMaterial(
        young_pa=gravel.young_pa, poisson=gravel.poisson, friction_angle_rad=math.radians(gravel.friction_angle_deg),
        density_kg_m3=gravel.density_kg_m3, restitution=gravel.restitution))
    concrete_id = materials.add_concrete_material(materials.ContactMaterial(
        young_pa=concrete.young_pa, poisson=concrete.poisson,
        friction_angle_rad=math.radians(concrete.friction_angle_deg), density_kg_m3=concrete.density_kg_m3))
    return gravel_id, concrete_id


def build_concrete(section, concrete, concrete_id, origin_m=(0.0, 0.0, 0.0)):
    return build_invert(section, 0.5 * concrete.sphere_diameter_m, concrete_id, concrete.sigma_t0_pa,
                        math.radians(concrete.friction_angle_deg), origin_m=origin_m,
                        inertia_factor=concrete.inertia_factor, dynamic_layers=concrete.dynamic_layers)


def time_steps_s(plan, gravel, concrete, safety):
    """(dt, dt while fragments are present) for the stones of `plan` on this concrete."""
    from yade_scripts import gravel as gravel_lib
    largest_member = np.array([gravel_lib.shape(plan.shape_names[k])[1].max() * size
                               for k, size in zip(plan.shape_index.tolist(), plan.size_m.tolist())])
    args = (plan.mass_kg, largest_member, gravel.young_pa, concrete.young_pa, 0.5 * concrete.sphere_diameter_m,
            concrete.density_kg_m3, concrete.inertia_factor)
    return (materials.dem_time_step_s(*args, safety=safety),
            materials.dem_time_step_s(*args, with_fragments=True, safety=safety))


def abrasion_engine(invert, params, gravel_id, time_steps, on_removed=None, sets_time_step=True):
    return abrasion.AbrasionEngine(
        invert, abrasion.AbrasionParams(abrasion_coeff_m3_per_j=params.abrasion.abrasion_coeff_m3_per_j,
                                        tensile_strength0_pa=params.concrete.sigma_t0_pa,
                                        acceleration_beta=params.abrasion.acceleration_beta),
        gravel_id, time_steps_s=time_steps, on_removed=on_removed, sets_time_step=sets_time_step)


def lattice_columns_worn(engine):
    """Per lattice column (i, j): how many of its spheres are gone (worn through or fractured)."""
    inv = engine.invert
    gone = engine.fate != abrasion.IN_PLACE
    counts = np.zeros(inv.site[:, :2].max(axis=0) + 1, dtype=np.int64)
    np.add.at(counts, (inv.site[gone, 0], inv.site[gone, 1]), 1)
    return counts


def energy_budget_j(engine):
    """What YADE's energy tracker counts (O.trackEnergy must be on from the start), beside the abrasion
    model's own sums: the lattice's strain and damping are there, apart from the booked energy."""
    budget = {f"yade_{name}": float(value) for name, value in O.energy.items()}
    budget.update(contacts_lost_j=engine.lost_energy_j, booked_on_concrete_j=engine.booked_energy_total_j())
    return budget

"""The settling sphere (cases/settling_sphere.py) against ten Cate et al. (2002), run E4.

Ten Cate, Nieuwstad, Derksen & Van den Akker (2002), Phys. Fluids 14, 4012: D = 15 mm,
rho_s = 1120 kg/m3 in silicone oil rho_f = 960 kg/m3, mu = 0.058 Pa s (E4), box 100 x 100 x
160 mm, released 127.5 mm above the floor; the sphere reaches u_inf = 0.128 m/s (Re 31.9) before
the floor slows it.  Compared: the largest settling speed of the run.
"""
import importlib.util
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from coupling.case import apply_overrides
from fluid.constants import GRAVITY_M_S2

CASE = Path(__file__).resolve().parents[2] / "cases" / "settling_sphere.py"
_spec = importlib.util.spec_from_file_location("settling_sphere_case", CASE)
settling = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(settling)

U_INF_E4_MS = 0.128


def _max_settling_speed(tmp_path, overrides):
    params = apply_overrides(settling.Params(), overrides)
    summary = settling.run(params, tmp_path, quiet=True)
    with h5py.File(tmp_path / "sphere.h5", "r") as series:
        t, z, w = series["t"][:], series["z"][:], series["w"][:]
    assert len(t) == len(z) == len(w) == summary["coupling_steps"] + 1
    assert np.all(np.diff(t) > 0) and np.all(np.diff(z) < 0)     # it falls all the way
    assert summary["stopped"].startswith("gap to the floor")
    _check_energy_budget(tmp_path, params, summary, z[0] - z[-1])
    return float(np.max(-w))


def _check_energy_budget(out_dir, params, summary, drop_m):
    """energy_budget.json: the sphere's side exact (gravity and the liquid's pull against its kinetic
    energy: round-off, |residual| < 1e-9 of the work); the liquid's potential energy rises by what
    the sphere displaces, rho_f V g drop, measured from the fields (within 2e-2: the volume the map
    gives the sphere is within 7.7e-3 of its own, tests/coupling/test_maps.py, and at the release
    height z0 = 0.13 m an error dV moves the potential by rho_f g dV z0, 0.9 % of it); and what the scheme
    dissipates beyond the resolved 2 mu S:S (the remainder) is at most a tenth of the work the
    sphere does on the liquid, and not negative (the scheme may not make energy).  Measured at 4
    cells/D: the liquid's potential +1.951e-3 J against 1.973e-3 J (-1.1 %), the remainder
    1.37e-4 J, 6.0 % of the 2.29e-3 J, the resolved viscous loss 1.61e-4 J."""
    budget = json.loads((out_dir / "energy_budget.json").read_text())
    assert set(budget) == {"work_in_j", "kinetic_potential_change_j", "dissipated_j", "residual_j"}
    assert abs(summary["energy_dem_residual_over_work_in"]) < 1e-9
    fluid = summary["energy_fluid_j"]
    radius = 0.5 * params.sphere.diameter_m
    displaced_j = params.liquid.density_kg_m3 * 4 / 3 * math.pi * radius ** 3 * GRAVITY_M_S2 * drop_m
    assert fluid["potential_change_j"] == pytest.approx(displaced_j, rel=2e-2)
    work_on_liquid_j = -summary["energy_water_work_on_sphere_j"]
    assert 0.0 <= fluid["numerical_j"] <= 0.1 * work_on_liquid_j
    assert abs(summary["energy_coupled_residual_j"]) < 1e-12 * summary["energy_gravity_work_on_sphere_j"] + 1e-18


def test_e4_coarse(tmp_path):
    """4 cells per diameter (28 x 28 x 44 cells; about 30 s).  Measured 0.1239 m/s (-3.2 %)
    at the case's coupling step (the 0.01 s cap here; the result moves with the step:
    docs/validation.md).
    Tolerance 15 %: immersed-boundary
    methods of this kind carry a drag error of order h/D in the effective diameter (Breugem
    2012, J. Comput. Phys. 231, 4469: without correction ~ +-10 % at D/h = 4-8), and the
    terminal velocity at Re 30 goes as D^0.8 or so."""
    w_max = _max_settling_speed(tmp_path, ["grid.cells_per_diameter=4"])
    assert w_max == pytest.approx(U_INF_E4_MS, rel=0.15)


@pytest.mark.slow
def test_e4_eight_cells_per_diameter(tmp_path):
    """The brief's run: 8 cells per diameter (56 x 56 x 88 cells; about 4 min on one core).
    Measured max |w| 0.1269 m/s (-0.8 %) at the case's step (docs/validation.md: the result
    moves with the step).
    Tolerance 7 %: ten Cate's own lattice-Boltzmann runs were within a few % at this resolution
    (8 nodes per diameter is their middle resolution), and their experimental spread is ~2 %."""
    w_max = _max_settling_speed(tmp_path, ["grid.cells_per_diameter=8"])
    assert w_max == pytest.approx(U_INF_E4_MS, rel=0.07)

"""Runs under real `mpirun` on 1, 2 and 4 ranks give the same answers (issue: parallel runs).

What can differ between rank counts, and so the tolerance: the fluid solver does the same
arithmetic on every rank count (the halo exchange copies the neighbour's values; the pressure
multigrid's levels, smoother colours and coarse solve are those of one rank, fluid/pressure.py)
except the order in which the global sums (CG dot products, the per-body force over slabs, the
water volume) add the ranks' parts: round-off, ~1e-16 relative per sum.  Over the few dozen steps
run here that was measured at 1e-15 .. 1e-13 relative to each field's largest value (dam break,
10 steps: velocity 2e-13 m/s of 2.1, pressure 6e-11 Pa of 3300; crossing sphere: 4e-15).  The
tests demand 1e-10: a thousand times the measured round-off, and far below what any error in the
halo exchange or the ownership of faces gives (a wrong halo plane was measured at 1e-5 relative
within 3 steps while this code was written).

4 ranks on this 2-core machine need `--oversubscribe`.
"""
import json
import os
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

from fluid.parallel import slab_starts
from fluid.constants import GRAVITY_M_S2

ROOT = Path(__file__).resolve().parents[2]
RELATIVE_TOLERANCE = 1e-10
ENV = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1",
           OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


def run_ranks(n_ranks, *args, timeout_s=600):
    """`mpirun -n N /usr/bin/python3 ARGS`; fails the test with the output if a rank fails."""
    command = ["mpirun", "--oversubscribe", "-n", str(n_ranks), "/usr/bin/python3", *map(str, args)]
    done = subprocess.run(command, cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, f"{' '.join(command)} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


def assert_same(reference, other, what):
    reference, other = np.asarray(reference), np.asarray(other)
    assert reference.shape == other.shape, f"{what}: shapes {reference.shape} and {other.shape}"
    scale = max(float(np.max(np.abs(reference))), 1e-300)
    error = float(np.max(np.abs(reference - other))) / scale
    assert error <= RELATIVE_TOLERANCE, f"{what}: differs by {error:.3e} of its largest value"


def last_fields(path):
    with h5py.File(path, "r") as f:
        steps = f["steps"]
        last = steps[sorted(steps.keys())[-1]]
        assert last.attrs["complete"]
        return {name: last[name][()] for name in ("phi", "pressure_pa", "velocity_m_s")}, float(last.attrs["time_s"])


DAM_BREAK = [ROOT / "cases" / "dam_break.py", "--set", "grid.cells_per_a=8"]
T_PER_S = float(np.sqrt(2 * GRAVITY_M_S2 / 0.05715))   # Martin & Moyce's T = t sqrt(2 g / a), a = 2.25 in


@pytest.fixture(scope="module")
def dam_break_runs(tmp_path_factory):
    """The dam break to T = 0.6 (6 steps of a 40 x 1 x 20 tank) on 1, 2 and 4 ranks."""
    out = tmp_path_factory.mktemp("dam_break")
    for n_ranks in (1, 2, 4):
        run_ranks(n_ranks, *DAM_BREAK, "--set", f"run.end_time_s={0.6 / T_PER_S!r}", "--out", out / f"ranks{n_ranks}")
    return out


def test_dam_break_same_on_1_2_4_ranks(dam_break_runs):
    reference, t_ref = last_fields(dam_break_runs / "ranks1" / "fields.h5")
    with h5py.File(dam_break_runs / "ranks1" / "front.h5", "r") as f:
        front_ref = f["Z"][()]
    for n_ranks in (2, 4):
        folder = dam_break_runs / f"ranks{n_ranks}"
        fields, t = last_fields(folder / "fields.h5")
        assert t == pytest.approx(t_ref, rel=1e-14)
        for name in reference:
            assert_same(reference[name], fields[name], f"{name} on {n_ranks} ranks")
        with h5py.File(folder / "front.h5", "r") as f:
            assert_same(front_ref, f["Z"][()], f"front on {n_ranks} ranks")
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["provenance"]["ranks"] == n_ranks and summary["steps"] == len(front_ref) - 1


def test_state_saved_on_2_ranks_continues_on_4_and_on_1(dam_break_runs, tmp_path):
    """The 2-rank run's state.h5 at T = 0.6 is continued to T = 1.0 on 4 ranks and on 1: the same
    fields.  And it holds the same whole-grid arrays as the 1-rank run's state (layout and values)."""
    state_2 = dam_break_runs / "ranks2" / "state.h5"
    with h5py.File(state_2, "r") as two, h5py.File(dam_break_runs / "ranks1" / "state.h5", "r") as one:
        assert sorted(two.keys()) == sorted(one.keys())
        for key in one.keys():
            if one[key].ndim > 0 and one[key].size > 0:
                assert_same(one[key][()], two[key][()], f"state {key}")
    continued = {}
    for n_ranks in (4, 1):
        out = tmp_path / f"from2_on{n_ranks}"
        run_ranks(n_ranks, *DAM_BREAK, "--set", f"run.end_time_s={1.0 / T_PER_S!r}",
                  "--set", f"run.start_state={state_2}", "--out", out)
        continued[n_ranks], t = last_fields(out / "fields.h5")
        assert t * T_PER_S == pytest.approx(1.0, rel=1e-12)
    for name in continued[1]:
        assert_same(continued[1][name], continued[4][name], f"{name} continued on 4 ranks")


def test_settling_sphere_same_on_1_2_4_ranks(tmp_path):
    """ten Cate's E4 at 4 cells per diameter (28 x 28 x 44 cells), 4 coupling steps.  The sphere
    (x from 12 to 16 cells) is cut through its centre by the slab boundary at 14 on 2 ranks."""
    args = [ROOT / "cases" / "settling_sphere.py", "--set", "grid.cells_per_diameter=4",
            "--set", "run.end_time_s=0.04"]
    assert slab_starts(28, 2) == (0, 14, 28)
    series = {}
    for n_ranks in (1, 2, 4):
        run_ranks(n_ranks, *args, "--out", tmp_path / f"ranks{n_ranks}")
        with h5py.File(tmp_path / f"ranks{n_ranks}" / "sphere.h5", "r") as f:
            series[n_ranks] = {key: f[key][()] for key in ("t", "z", "w", "force_z_n")}
    assert series[1]["w"][-1] < -0.02  # it has started to fall
    for n_ranks in (2, 4):
        for key in ("t", "z", "w", "force_z_n"):
            assert_same(series[1][key], series[n_ranks][key], f"{key} on {n_ranks} ranks")


def test_fixed_sphere_drag_same_on_1_and_2_ranks(tmp_path):
    """The discharge inflow on rank 0's face, the free outflow on the last rank's, a fixed sphere
    whose centre is the cut (x = 4 D of the 8 D box, 32 cells cut at 16): the same drag coefficient
    (Re 10, 4 cells per diameter, 0.5 D/U: 8 steps)."""
    args = [ROOT / "cases" / "fixed_sphere_drag.py", "--set", "flow.reynolds=10",
            "--set", "geometry.cells_per_diameter=4", "--set", "geometry.upstream_diameters=4.0",
            "--set", "run.end_time_s=0.5"]     # D/U = 1 s
    drag = {}
    for n_ranks in (1, 2):
        run_ranks(n_ranks, *args, "--out", tmp_path / f"ranks{n_ranks}")
        with h5py.File(tmp_path / f"ranks{n_ranks}" / "drag.h5", "r") as f:
            drag[n_ranks] = f["cd"][()]
    assert slab_starts(32, 2) == (0, 16, 32) and len(drag[1]) > 0
    assert_same(drag[1], drag[2], "Cd on 2 ranks")


def test_sphere_crossing_slab_boundaries(tmp_path):
    """A gravel sphere launched through still water (tests/parallel/crossing_sphere.py) crosses the
    cut at x = 0.04 m on 2 ranks and on 4; its path, speed and fluid force are those of 1 rank."""
    runs = {}
    for n_ranks in (1, 2, 4):
        path = tmp_path / f"ranks{n_ranks}.h5"
        run_ranks(n_ranks, ROOT / "tests" / "parallel" / "crossing_sphere.py", path, 40)
        with h5py.File(path, "r") as f:
            runs[n_ranks] = {key: f[key][()] for key in ("t", "x", "u", "force_x_n")}
            runs[n_ranks]["cuts_m"] = f.attrs["slab_starts"][1:-1] * f.attrs["h_m"]
            radius_m = 0.5 * f.attrs["diameter_m"]
    for n_ranks in (2, 4):
        x = runs[n_ranks]["x"]
        crossed = [cut for cut in runs[n_ranks]["cuts_m"] if x[0] + radius_m < cut < x[-1] - radius_m]
        assert crossed, f"on {n_ranks} ranks the sphere ({x[0]:.4f} -> {x[-1]:.4f} m) crossed no cut"
        for key in ("x", "u", "force_x_n"):
            assert_same(runs[1][key], runs[n_ranks][key], f"{key} on {n_ranks} ranks")
    assert np.all(np.diff(runs[1]["u"]) < 0) and runs[1]["u"][-1] > 0  # drag slows it, it keeps going


@pytest.mark.parametrize("shape, kind, cut_levels", [((64, 32, 64), "walls", (4, 2, 2)),
                                                     ((50, 20, 30), "periodic", (3, 1, 0))])
def test_pressure_solve_is_the_same_on_1_2_4_ranks(tmp_path, shape, kind, cut_levels):
    """Same iteration count and the same solution (to round-off) on 1, 2 and 4 ranks, whether the
    multigrid keeps two levels cut (64 x 32 x 64) or must gather the finest (50 cells on 4 ranks:
    slabs of 12-13, odd starts, so no coarse block fits a slab).  cut_levels: the levels kept cut on
    1, 2, 4 ranks (on one rank all of them: nothing is gathered)."""
    solved = {}
    for n_ranks in (1, 2, 4):
        path = tmp_path / f"ranks{n_ranks}.h5"
        run_ranks(n_ranks, ROOT / "tests" / "parallel" / "pressure_solve.py", path, *shape, kind)
        with h5py.File(path, "r") as f:
            solved[n_ranks] = (f["p"][()], int(f.attrs["iterations"]), int(f.attrs["cut_levels"]))
    for n_ranks, expected_cut in zip((1, 2, 4), cut_levels):
        p, iterations, cut = solved[n_ranks]
        assert cut == expected_cut
        assert iterations == solved[1][1]
        assert_same(solved[1][0], p, f"p on {n_ranks} ranks")


def test_slab_cuts_balance_and_align():
    """Cuts on multiples of a power of two while every slab stays within 10 % of the mean."""
    assert slab_starts(100, 1) == (0, 100)
    assert slab_starts(128, 4) == (0, 32, 64, 96, 128)
    starts = slab_starts(100, 2)
    assert starts[1] % 4 == 0 and abs(starts[1] - 50) <= 5
    sizes = np.diff(slab_starts(4500, 64))
    assert sizes.max() <= 1.1 * 4500 / 64 and sizes.min() >= 3
    with pytest.raises(ValueError, match="at most 3 ranks"):
        slab_starts(10, 4)

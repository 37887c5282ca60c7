"""OpenFOAM interFoam reference run of a 3D dam break, for the fluid benchmark.

What it does. Writes a complete interFoam case from scratch (no tutorial files are
copied): a uniform box grid of exactly nx*ny*nz cells, a water column in the corner
x < a, z < c (full width, or y < b), gravity -z, no-slip walls all round and an open
atmosphere on top (the damBreak tutorial's boundary conditions), water/air of rho 1000 / 1
and nu 1e-6 / 1.48e-5, a fixed time step, the damBreak tutorial's PIMPLE and MULES
settings and GAMG for p_rgh. It then runs blockMesh, setFields, (decomposePar and
``mpirun -np 2`` for two ranks) and interFoam, and reports

* the time per step with start-up left out: the ``ExecutionTime`` (CPU seconds of rank 0)
  printed after every step, differenced between the end of the warm-up and the
  second-to-last step (the last step writes the fields), divided by the steps between;
  the same from wall-clock stamps this script puts on the log lines as they arrive;
* cell-steps per second from both;
* the share of the step spent solving for p_rgh, from OpenFOAM's own profiling
  (``profiling { active true; }`` in controlDict, written to ``<time>/uniform/profiling``
  at the final step, rank 0's on two ranks): the inclusive wall-clock time of the GAMG
  solver (``lduMatrix::solver.p_rgh``, p_rgh and p_rghFinal together) and of the whole
  ``fvMatrix::solve.p_rgh`` call, each over the time loop (all steps, warm-up included);
* the water front along the floor, x_front(t), from a ``sets`` function object (a cloud
  of points) that samples alpha.water at the cell centres of the floor row (the cell
  layer on the floor, in the middle of the water column's width) every
  ``sample_every_steps`` steps; the front is where that row's alpha crosses 0.5 for the
  last time (linear between cell centres). It is given in Martin & Moyce's (1952) form
  Z = x_front / a against T = t sqrt(2 g / a).

The reference data are Martin & Moyce's, J. C. Martin and W. J. Moyce, "An experimental
study of the collapse of liquid columns on a rigid horizontal plane", Phil. Trans. R. Soc.
Lond. A 244 (882), 312-324 (1952), Fig. 3, surge front of a square water column of height
2a (their n^2 = 2), for a = 1.125 in and a = 2.25 in, as digitised in PySPH
(pysph/examples/db_exp_data.py).

How to run (OpenFOAM is not installed by scripts/setup.sh: this benchmark is run on
purpose). On Debian 12, as root::

    apt-get install -y --no-install-recommends openfoam
    /usr/bin/python3 bench/interfoam_dam_break.py            # 0.77 M cells, 1 and 2 ranks
    /usr/bin/python3 bench/interfoam_dam_break.py --small    # 40x10x30 cells, front curve

The default run (41 interFoam steps of 0.77 M cells, on 1 rank and then on 2) takes
about 5 minutes on an idle 2-core machine, far longer on a busy one; ``--small`` takes
under a minute (``--cells-per-a 16``: 96 000 cells, about 3 minutes of CPU); ``--ranks 2``
times one rank count only. Debian's OpenFOAM binaries only need
WM_PROJECT_DIR=/usr/share/openfoam in the environment (sourcing its etc/bashrc fails);
this script sets it when it is missing.
"""
import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fluid.constants import GRAVITY_M_S2

DEBIAN_WM_PROJECT_DIR = "/usr/share/openfoam"
INSTALL_HINT = (
    "OpenFOAM's interFoam was not found on PATH. On Debian 12 install it with\n"
    "    apt-get install -y --no-install-recommends openfoam\n"
    "(the project's scripts/setup.sh does not install it on purpose)."
)
ALPHA_FRONT_THRESHOLD = 0.5

# Martin & Moyce (1952), Fig. 3, n^2 = 2, digitised in PySPH's db_exp_data.py:
# columns T = t sqrt(2 g / a), Z = x_front / a.
MARTIN_MOYCE_1952 = {
    "a=1.125in": np.array([
        [0.849, 1.245], [1.212, 1.443], [1.602, 1.884], [2.283, 2.689], [2.950, 3.728],
        [3.598, 4.528], [3.905, 4.999], [4.592, 5.841], [4.961, 6.271], [5.316, 6.717],
    ]),
    "a=2.25in": np.array([
        [0.832, 1.217], [1.219, 1.474], [1.997, 2.292], [2.547, 2.995], [3.345, 4.134],
        [4.034, 4.944], [4.418, 5.881], [5.091, 6.980], [5.685, 7.945], [6.306, 8.966],
        [6.822, 9.986], [7.439, 10.963], [8.031, 11.977], [8.633, 13.005], [9.237, 13.970],
    ]),
}
INCH_M = 0.0254


class OpenFOAMMissing(RuntimeError):
    """interFoam (or another OpenFOAM tool this benchmark needs) is not installed."""


def openfoam_environment():
    """Environment for Debian's OpenFOAM tools; raises OpenFOAMMissing if absent."""
    for tool in ("blockMesh", "setFields", "interFoam"):
        if shutil.which(tool) is None:
            raise OpenFOAMMissing(INSTALL_HINT)
    env = dict(os.environ)
    env.setdefault("WM_PROJECT_DIR", DEBIAN_WM_PROJECT_DIR)
    env["OMP_NUM_THREADS"] = "1"
    return env


def _foam_file(path, foam_class, foam_object, body, location=None):
    """Write one OpenFOAM dictionary with its FoamFile header."""
    location_line = f'    location    "{location}";\n' if location else ""
    header = (
        "FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
        f"    class       {foam_class};\n{location_line}    object      {foam_object};\n}}\n"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + body)


def _check_inputs(cells, size_m, water_column_m, dt_s, n_steps, ranks):
    """Validate the case parameters; each error names the parameter."""
    if len(cells) != 3 or any(int(n) != n or n < 1 for n in cells):
        raise ValueError(f"cells must be three positive integers (nx, ny, nz), got {cells!r}")
    if len(size_m) != 3 or any(not (length > 0) for length in size_m):
        raise ValueError(f"size_m must be three positive lengths (Lx, Ly, Lz), got {size_m!r}")
    if len(water_column_m) != 3:
        raise ValueError(f"water_column_m must be (a, b, c) with b=None for full width, "
                         f"got {water_column_m!r}")
    a_m, b_m, c_m = water_column_m
    b_m = size_m[1] if b_m is None else b_m
    spacing_m = [length / n for length, n in zip(size_m, cells)]
    for name, extent_m, box_m, h_m in (("a", a_m, size_m[0], spacing_m[0]),
                                       ("b", b_m, size_m[1], spacing_m[1]),
                                       ("c", c_m, size_m[2], spacing_m[2])):
        if not (0 < extent_m <= box_m):
            raise ValueError(f"water_column_m {name}={extent_m!r} must lie in (0, {box_m}]")
        # setFields' boxToCell takes cells by their centres: a column edge that is not on a
        # cell face would make the water volume differ from a*b*c.
        whole_cells = extent_m / h_m
        if abs(whole_cells - round(whole_cells)) > 1e-6:
            raise ValueError(f"water_column_m {name}={extent_m!r} is not a whole number of "
                             f"cells (cell size {h_m!r} m)")
    if not (dt_s > 0):
        raise ValueError(f"dt_s must be positive, got {dt_s!r}")
    if int(n_steps) != n_steps or n_steps < 3:
        raise ValueError(f"n_steps must be an integer >= 3, got {n_steps!r}")
    if ranks not in (1, 2):
        raise ValueError(f"ranks must be 1 or 2, got {ranks!r}")
    return (float(a_m), float(b_m), float(c_m)), spacing_m


def write_case(case_dir, cells, size_m, water_column_m, dt_s, n_steps, ranks=1,
               sample_every_steps=1):
    """Write every dictionary of the dam-break case into case_dir.

    Returns the sampling line's cell-centre x coordinates (m). The final step writes the
    fields (binary) so that the profiling totals are written with them.
    """
    (a_m, b_m, c_m), (dx_m, dy_m, dz_m) = _check_inputs(cells, size_m, water_column_m,
                                                        dt_s, n_steps, ranks)
    if int(sample_every_steps) != sample_every_steps or sample_every_steps < 1:
        raise ValueError(f"sample_every_steps must be a positive integer, "
                         f"got {sample_every_steps!r}")
    nx, ny, nz = (int(n) for n in cells)
    lx_m, ly_m, lz_m = size_m
    case = Path(case_dir)
    system, constant, zero = case / "system", case / "constant", case / "0"

    # One hex block: blockMesh numbers cells x fastest, then y, then z.
    _foam_file(system / "blockMeshDict", "dictionary", "blockMeshDict", f"""
scale 1;
vertices
(
    (0 0 0) ({lx_m!r} 0 0) ({lx_m!r} {ly_m!r} 0) (0 {ly_m!r} 0)
    (0 0 {lz_m!r}) ({lx_m!r} 0 {lz_m!r}) ({lx_m!r} {ly_m!r} {lz_m!r}) (0 {ly_m!r} {lz_m!r})
);
blocks ( hex (0 1 2 3 4 5 6 7) ({nx} {ny} {nz}) simpleGrading (1 1 1) );
edges ();
boundary
(
    walls
    {{
        type wall;
        faces ( (0 4 7 3) (1 2 6 5) (0 1 5 4) (3 7 6 2) (0 3 2 1) );
    }}
    atmosphere
    {{
        type patch;
        faces ( (4 5 6 7) );
    }}
);
mergePatchPairs ();
""")

    # A cell is water when its centre is inside the box; the column edges are on faces.
    _foam_file(system / "setFieldsDict", "dictionary", "setFieldsDict", f"""
defaultFieldValues ( volScalarFieldValue alpha.water 0 );
regions
(
    boxToCell
    {{
        box (-1 -1 -1) ({a_m!r} {b_m!r} {c_m!r});
        fieldValues ( volScalarFieldValue alpha.water 1 );
    }}
);
""")

    # Floor row: first cell layer, middle cell of the column's width, every cell centre.
    j_mid = min(int(round(b_m / dy_m)) // 2, ny - 1)
    y_sample_m = (j_mid + 0.5) * dy_m
    z_sample_m = 0.5 * dz_m
    x_centres_m = (np.arange(nx) + 0.5) * dx_m
    # A 'cloud' of the cell centres, not a 'uniform' line: in OpenFOAM 1912 the line's
    # tracking stops at the first processor boundary when the case is decomposed.
    floor_points = " ".join(f"({x!r} {y_sample_m!r} {z_sample_m!r})" for x in x_centres_m)
    end_time_s = n_steps * dt_s
    _foam_file(system / "controlDict", "dictionary", "controlDict", f"""
application     interFoam;
startFrom       startTime;
startTime       0;
stopAt          endTime;
endTime         {end_time_s!r};
deltaT          {dt_s!r};
writeControl    timeStep;
writeInterval   {int(n_steps)};
purgeWrite      0;
writeFormat     binary;
writePrecision  8;
writeCompression off;
timeFormat      general;
timePrecision   10;
runTimeModifiable no;
adjustTimeStep  no;
maxCo           1;
maxAlphaCo      1;
maxDeltaT       1;

profiling
{{
    active      true;
    cpuInfo     false;
    memInfo     false;
    sysInfo     false;
}}

functions
{{
    floorAlpha
    {{
        type                sets;
        libs                (sampling);
        writeControl        timeStep;
        writeInterval       {int(sample_every_steps)};
        setFormat           raw;
        interpolationScheme cell;
        fields              (alpha.water);
        sets
        (
            floor
            {{
                type    cloud;
                axis    x;
                points  ({floor_points});
            }}
        );
    }}
}}
""", location="system")

    _foam_file(system / "fvSchemes", "dictionary", "fvSchemes", """
ddtSchemes { default Euler; }
gradSchemes { default Gauss linear; }
divSchemes
{
    div(rhoPhi,U)  Gauss linearUpwind grad(U);
    div(phi,alpha)  Gauss vanLeer;
    div(phirb,alpha) Gauss linear;
    div(((rho*nuEff)*dev2(T(grad(U))))) Gauss linear;
}
laplacianSchemes { default Gauss linear corrected; }
interpolationSchemes { default linear; }
snGradSchemes { default corrected; }
""", location="system")

    # The damBreak tutorial's solution settings, with GAMG (DIC smoother) for p_rgh.
    _foam_file(system / "fvSolution", "dictionary", "fvSolution", """
solvers
{
    "alpha.water.*"
    {
        nAlphaCorr      2;
        nAlphaSubCycles 1;
        cAlpha          1;
        MULESCorr       yes;
        nLimiterIter    5;
        solver          smoothSolver;
        smoother        symGaussSeidel;
        tolerance       1e-8;
        relTol          0;
    }
    "pcorr.*"
    {
        solver          PCG;
        preconditioner  DIC;
        tolerance       1e-5;
        relTol          0;
    }
    p_rgh
    {
        solver          GAMG;
        smoother        DIC;
        tolerance       1e-07;
        relTol          0.05;
    }
    p_rghFinal
    {
        $p_rgh;
        relTol          0;
    }
    U
    {
        solver          smoothSolver;
        smoother        symGaussSeidel;
        tolerance       1e-06;
        relTol          0;
    }
}
PIMPLE
{
    momentumPredictor   no;
    nOuterCorrectors    1;
    nCorrectors         3;
    nNonOrthogonalCorrectors 0;
}
relaxationFactors { equations { ".*" 1; } }
""", location="system")

    if ranks == 2:
        # Cut across the axis with the most cells: the smallest interface between ranks.
        split = ["1", "1", "1"]
        split[int(np.argmax(cells))] = "2"
        _foam_file(system / "decomposeParDict", "dictionary", "decomposeParDict", f"""
numberOfSubdomains 2;
method          simple;
coeffs
{{
    n           ({' '.join(split)});
}}
""")

    _foam_file(constant / "transportProperties", "dictionary", "transportProperties", """
phases (water air);
water { transportModel Newtonian; nu 1e-06; rho 1000; }
air { transportModel Newtonian; nu 1.48e-05; rho 1; }
sigma 0.07;
""", location="constant")
    _foam_file(constant / "g", "uniformDimensionedVectorField", "g", f"""
dimensions      [0 1 -2 0 0 0 0];
value           (0 0 {-GRAVITY_M_S2!r});
""", location="constant")
    _foam_file(constant / "turbulenceProperties", "dictionary", "turbulenceProperties",
               "\nsimulationType laminar;\n", location="constant")

    _foam_file(zero / "alpha.water", "volScalarField", "alpha.water", """
dimensions      [0 0 0 0 0 0 0];
internalField   uniform 0;
boundaryField
{
    walls { type zeroGradient; }
    atmosphere { type inletOutlet; inletValue uniform 0; value uniform 0; }
}
""", location="0")
    _foam_file(zero / "U", "volVectorField", "U", """
dimensions      [0 1 -1 0 0 0 0];
internalField   uniform (0 0 0);
boundaryField
{
    walls { type noSlip; }
    atmosphere { type pressureInletOutletVelocity; value uniform (0 0 0); }
}
""", location="0")
    _foam_file(zero / "p_rgh", "volScalarField", "p_rgh", """
dimensions      [1 -1 -2 0 0 0 0];
internalField   uniform 0;
boundaryField
{
    walls { type fixedFluxPressure; value uniform 0; }
    atmosphere { type totalPressure; p0 uniform 0; }
}
""", location="0")
    return x_centres_m


def _run_tool(args, case_dir, env, log_name):
    """Run one OpenFOAM tool in case_dir; its output goes to log_name; raise on failure."""
    log_path = Path(case_dir) / log_name
    with open(log_path, "w") as log:
        completed = subprocess.run(args, cwd=case_dir, env=env, stdout=log,
                                   stderr=subprocess.STDOUT)
    if completed.returncode != 0:
        tail = log_path.read_text().splitlines()[-20:]
        raise RuntimeError(f"{' '.join(args)} failed (exit {completed.returncode}) in "
                           f"{case_dir}; last log lines:\n" + "\n".join(tail))
    return log_path


def _run_solver_stamped(args, case_dir, env, log_name):
    """Run interFoam, stamping each log line with the wall clock when it arrives.

    Writes the log to log_name and returns [(wall seconds since start, line)]. The stamps
    are as fine as the solver's flushing: OpenFOAM's Info flushes at every ``endl``.
    """
    log_path = Path(case_dir) / log_name
    stamped = []
    start_s = time.perf_counter()
    with open(log_path, "w") as log:
        process = subprocess.Popen(args, cwd=case_dir, env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True, bufsize=1)
        for line in process.stdout:
            stamped.append((time.perf_counter() - start_s, line))
            log.write(line)
        returncode = process.wait()
    if returncode != 0:
        tail = [line for _, line in stamped[-20:]]
        raise RuntimeError(f"{' '.join(args)} failed (exit {returncode}) in {case_dir}; "
                           "last log lines:\n" + "".join(tail))
    return stamped


_TIME_LINE = re.compile(r"^Time = ([0-9.eE+-]+)\s*$")
_EXEC_LINE = re.compile(r"^ExecutionTime = ([0-9.eE+-]+) s\s+ClockTime = ([0-9.eE+-]+) s")


def parse_step_times(stamped_lines):
    """Per step: (simulated time s, ExecutionTime CPU s, wall stamp s) from interFoam's log.

    A step's record is the ``ExecutionTime`` line that closes it, paired with the
    ``Time =`` line that opened it.
    """
    steps = []
    current_time_s = None
    for wall_s, line in stamped_lines:
        match_time = _TIME_LINE.match(line)
        if match_time:
            current_time_s = float(match_time.group(1))
            continue
        match_exec = _EXEC_LINE.match(line)
        if match_exec and current_time_s is not None:
            steps.append((current_time_s, float(match_exec.group(1)), wall_s))
            current_time_s = None
    return np.array(steps).reshape(-1, 3)


def step_seconds(steps, n_warmup):
    """Mean seconds per step between the end of warm-up step n_warmup and the end of the
    second-to-last step (the last one writes the fields).

    Returns (CPU s per step from ExecutionTime, wall s per step from the stamps, steps).
    """
    n_steps = len(steps)
    first, last = n_warmup - 1, n_steps - 2
    if last - first < 1:
        raise ValueError(f"n_warmup={n_warmup} leaves no timed steps out of {n_steps}")
    cpu_s = (steps[last, 1] - steps[first, 1]) / (last - first)
    wall_s = (steps[last, 2] - steps[first, 2]) / (last - first)
    return cpu_s, wall_s, last - first


def _profiling_entries(text):
    """(description, totalTime s, calls) of every entry in an OpenFOAM profiling file."""
    entries = []
    for block in re.finditer(r"\{([^{}]*)\}", text):
        body = block.group(1)
        description = re.search(r'description\s+"([^"]*)"', body)
        total = re.search(r"totalTime\s+([0-9.eE+-]+);", body)
        calls = re.search(r"calls\s+([0-9]+);", body)
        if description and total and calls:
            entries.append((description.group(1), float(total.group(1)), int(calls.group(1))))
    return entries


def pressure_solve_share(profiling_path):
    """Shares of the time loop spent on p_rgh, from OpenFOAM's profiling file.

    OpenFOAM 1912 names the entries ``time.run() <case>`` (the whole time loop, all steps),
    ``fvMatrix::solve.p_rgh`` (the p_rgh and p_rghFinal solves with their boundary
    updates and residual checks) and, inside it, ``lduMatrix::solver.p_rgh`` (the GAMG
    solver alone). Times are inclusive. Returns a dict: loop_s, p_rgh_solver_s,
    p_rgh_fvsolve_s, solver_share, fvsolve_share, p_rgh_calls.
    """
    entries = _profiling_entries(Path(profiling_path).read_text())
    found = {}
    for description, total_s, calls in entries:
        if description.startswith("time.run()"):
            found["loop"] = (total_s, calls)
        elif description in ("lduMatrix::solver.p_rgh", "fvMatrix::solve.p_rgh"):
            found[description] = (total_s, calls)
    missing = {"loop", "lduMatrix::solver.p_rgh", "fvMatrix::solve.p_rgh"} - set(found)
    if missing:
        raise RuntimeError(f"profiling file {profiling_path} lacks {sorted(missing)}")
    loop_s = found["loop"][0]
    solver_s, calls = found["lduMatrix::solver.p_rgh"]
    fvsolve_s = found["fvMatrix::solve.p_rgh"][0]
    return {"loop_s": loop_s, "p_rgh_solver_s": solver_s, "p_rgh_fvsolve_s": fvsolve_s,
            "solver_share": solver_s / loop_s, "fvsolve_share": fvsolve_s / loop_s,
            "p_rgh_calls": calls}


def _read_floor_samples(case_dir):
    """{time s: alpha.water along the floor row} from the sets function object's files."""
    root = Path(case_dir) / "postProcessing" / "floorAlpha"
    samples = {}
    for time_dir in root.iterdir():
        files = list(time_dir.glob("floor*alpha.water*"))
        if len(files) != 1:
            raise RuntimeError(f"expected one floor sample file in {time_dir}, found {files}")
        data = np.loadtxt(files[0], ndmin=2)
        samples[float(time_dir.name)] = data[:, 0], data[:, 1]
    return dict(sorted(samples.items()))


def front_position_m(x_m, alpha, wall_x_m=0.0, threshold=ALPHA_FRONT_THRESHOLD):
    """Front along a row of cell centres: where alpha crosses threshold for the last time.

    Linear between the last centre with alpha >= threshold and the next one. With no
    wet cell the front is the wall (wall_x_m); with the whole row wet, the last centre.
    """
    wet = np.flatnonzero(alpha >= threshold)
    if wet.size == 0:
        return wall_x_m
    i = wet[-1]
    if i == len(x_m) - 1:
        return float(x_m[i])
    weight = (alpha[i] - threshold) / (alpha[i] - alpha[i + 1])
    return float(x_m[i] + weight * (x_m[i + 1] - x_m[i]))


def run_interfoam_dam_break(work_dir, cells, size_m, water_column_m, dt_s, n_steps,
                            ranks=1, n_warmup=5, sample_every_steps=1):
    """Write, mesh, initialise and run the dam break; return its figures.

    work_dir: folder for the case (created; must not hold another case).
    cells: (nx, ny, nz); size_m: (Lx, Ly, Lz) in m; water_column_m: (a, b, c) in m with
    b=None for the full width; each a whole number of cells. dt_s: fixed step.
    n_steps: interFoam steps; n_warmup: leading steps left out of the timing.
    Returns a dict: cells_total, ranks, steps_timed, cpu_s_per_step, wall_s_per_step,
    cell_steps_per_s_cpu, cell_steps_per_s_wall, pressure (the dict of
    pressure_solve_share), front (rows of t_s, x_front_m, T, Z), setup_wall_s,
    solver_wall_s.
    """
    env = openfoam_environment()
    _check_inputs(cells, size_m, water_column_m, dt_s, n_steps, ranks)
    case_dir = Path(work_dir)
    if (case_dir / "system").exists():
        raise ValueError(f"work_dir={str(work_dir)!r} already holds a case")
    if int(n_warmup) != n_warmup or not (1 <= n_warmup <= n_steps - 3):
        raise ValueError(f"n_warmup must be an integer in [1, n_steps-3], got {n_warmup!r}")
    if ranks == 2 and shutil.which("mpirun") is None:
        raise OpenFOAMMissing("mpirun not found: apt-get install -y openmpi-bin")
    x_centres_m = write_case(case_dir, cells, size_m, water_column_m, dt_s, n_steps,
                             ranks, sample_every_steps)
    a_m = water_column_m[0]

    setup_start_s = time.perf_counter()
    _run_tool(["blockMesh"], case_dir, env, "log.blockMesh")
    _run_tool(["setFields"], case_dir, env, "log.setFields")
    if ranks == 2:
        _run_tool(["decomposePar"], case_dir, env, "log.decomposePar")
        # No core binding: on a shared machine a pinned rank cannot move off a busy core.
        solver = ["mpirun", "-np", "2", "--allow-run-as-root", "--bind-to", "none",
                  "interFoam", "-parallel"]
    else:
        solver = ["interFoam"]
    setup_wall_s = time.perf_counter() - setup_start_s

    solver_start_s = time.perf_counter()
    stamped = _run_solver_stamped(solver, case_dir, env, "log.interFoam")
    solver_wall_s = time.perf_counter() - solver_start_s

    steps = parse_step_times(stamped)
    if len(steps) != n_steps:
        raise RuntimeError(f"interFoam log shows {len(steps)} steps, expected {n_steps}")
    cpu_s, wall_s, steps_timed = step_seconds(steps, n_warmup)
    cells_total = int(np.prod(cells))

    final_dir = (case_dir / "processor0") if ranks == 2 else case_dir
    profiling = [p for p in final_dir.glob("*/uniform/profiling")]
    if len(profiling) != 1:
        raise RuntimeError(f"expected one profiling file under {final_dir}, found {profiling}")
    pressure = pressure_solve_share(profiling[0])

    front = []
    for t_s, (x_m, alpha) in _read_floor_samples(case_dir).items():
        # The raw set file prints x to about 7 digits; a thousandth of a cell is exact enough.
        if x_m.shape != x_centres_m.shape or not np.allclose(
                x_m, x_centres_m, rtol=0, atol=1e-3 * (x_centres_m[1] - x_centres_m[0])):
            raise RuntimeError("floor samples are not at the cell centres")
        x_front_m = front_position_m(x_m, alpha)
        front.append((t_s, x_front_m, t_s * math.sqrt(2 * GRAVITY_M_S2 / a_m),
                      x_front_m / a_m))
    return {
        "cells_total": cells_total,
        "ranks": ranks,
        "steps_timed": steps_timed,
        "cpu_s_per_step": cpu_s,
        "wall_s_per_step": wall_s,
        "cell_steps_per_s_cpu": cells_total / cpu_s,
        "cell_steps_per_s_wall": cells_total / wall_s,
        "pressure": pressure,
        "front": np.array(front).reshape(-1, 4),
        "setup_wall_s": setup_wall_s,
        "solver_wall_s": solver_wall_s,
    }


def _load():
    """The 1-, 5- and 15-minute load averages, for the record of a timing."""
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def _print_timing(label, result):
    print(f"{label}: {result['cells_total']} cells, {result['ranks']} rank(s), "
          f"{result['steps_timed']} timed steps")
    print(f"  wall {result['wall_s_per_step']:.3f} s/step -> "
          f"{result['cell_steps_per_s_wall'] / 1e6:.3f} M cell-steps/s")
    print(f"  CPU (ExecutionTime, rank 0) {result['cpu_s_per_step']:.3f} s/step -> "
          f"{result['cell_steps_per_s_cpu'] / 1e6:.3f} M cell-steps/s")
    pressure = result["pressure"]
    print(f"  p_rgh share of the time loop (profiling, all steps): GAMG solver "
          f"{pressure['solver_share']:.3f}, whole fvMatrix::solve "
          f"{pressure['fvsolve_share']:.3f} ({pressure['p_rgh_solver_s']:.2f} s and "
          f"{pressure['p_rgh_fvsolve_s']:.2f} s of {pressure['loop_s']:.2f} s, "
          f"{pressure['p_rgh_calls']} solves)")
    print(f"  set-up (blockMesh, setFields, decomposePar) {result['setup_wall_s']:.1f} s, "
          f"interFoam process {result['solver_wall_s']:.1f} s")


def _martin_moyce_at(t_nondim):
    """Martin & Moyce's Z at T, linear between their points (a = 2.25 in series), or nan
    outside the measured range."""
    data = MARTIN_MOYCE_1952["a=2.25in"]
    return np.interp(t_nondim, data[:, 0], data[:, 1], left=np.nan, right=np.nan)


def _print_front(result):
    print("  front along the floor (Z = x/a, T = t sqrt(2g/a)); Martin & Moyce 1952 "
          "a = 2.25 in, n^2 = 2, interpolated:")
    print("      t_s      T       Z   Z_MM1952")
    for t_s, _, t_nondim, z_nondim in result["front"]:
        print(f"   {t_s:7.4f} {t_nondim:6.3f} {z_nondim:7.3f} {_martin_moyce_at(t_nondim):8.3f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--small", action="store_true",
                        help="40x10x30 cells run to T = 3, for the front position curve")
    parser.add_argument("--cells-per-a", type=int, default=8,
                        help="with --small: cells across the column width a (a multiple of "
                             "4; default 8, i.e. 40x10x30 cells)")
    parser.add_argument("--ranks", type=int, nargs="+", choices=(1, 2), default=(1, 2),
                        help="without --small: which rank counts to time (default: 1 2)")
    parser.add_argument("--work-dir", default=None,
                        help="folder for the cases (default: a temporary folder, removed)")
    args = parser.parse_args(argv)
    if args.cells_per_a < 4 or args.cells_per_a % 4:
        parser.error(f"--cells-per-a must be a positive multiple of 4, got {args.cells_per_a}")
    try:
        openfoam_environment()
    except OpenFOAMMissing as missing:
        print(missing, file=sys.stderr)
        return 2

    work_root = Path(args.work_dir) if args.work_dir else Path(tempfile.mkdtemp("_interfoam"))
    try:
        if args.small:
            # Martin & Moyce's larger column: a = 2.25 in, height 2a (n^2 = 2), full width,
            # in a 5a x 1.25a x 3.75a box. dt = 8 ms / cells_per_a keeps the Courant number
            # under about 0.3 for speeds up to Ritter's front speed 2 sqrt(2 g a) = 2.1 m/s.
            a_m = 2.25 * INCH_M
            n_a = args.cells_per_a
            cells = (5 * n_a, 5 * n_a // 4, 15 * n_a // 4)
            t_end_s = 3.0 / math.sqrt(2 * GRAVITY_M_S2 / a_m)
            dt_s = 8e-3 / n_a
            n_steps = int(math.ceil(t_end_s / dt_s))
            print(f"small dam break, {_load()}")
            result = run_interfoam_dam_break(
                work_root / f"small{n_a}", cells=cells,
                size_m=(5 * a_m, 1.25 * a_m, 3.75 * a_m), water_column_m=(a_m, None, 2 * a_m),
                dt_s=dt_s, n_steps=n_steps, sample_every_steps=max(1, n_steps // 16))
            _print_timing("small", result)
            _print_front(result)
        else:
            # 160 x 40 x 120 = 768 000 cells of 4 mm; column 0.16 m wide, 0.32 m high.
            # 5 warm-up steps, 35 timed, the last (which writes) left out.
            spec = dict(cells=(160, 40, 120), size_m=(0.64, 0.16, 0.48),
                        water_column_m=(0.16, None, 0.32), dt_s=1e-3, n_steps=41,
                        n_warmup=5, sample_every_steps=10)
            for ranks in args.ranks:
                print(f"{ranks} rank(s), before: {_load()}")
                result = run_interfoam_dam_break(work_root / f"ranks{ranks}", ranks=ranks,
                                                 **spec)
                print(f"{ranks} rank(s), after: {_load()}")
                _print_timing(f"{ranks} rank(s)", result)
    finally:
        if args.work_dir is None:
            shutil.rmtree(work_root)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where one step of the 3D dam break goes: exclusive wall time per stage of FluidSolver.step.

Each stage method (and the module functions it calls) is wrapped by a timer that subtracts
the time of the wrapped calls nested inside it, so the rows add up to the step.  Run it with
one thread for figures comparable between versions:

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 /usr/bin/python3 bench/profile_step.py --cells 100

Stage times are CPU seconds of the process (time.process_time), which a busy machine
inflates less than wall time; the step is given in both.  Prints the load average beside the
table: the machine is shared and the figures are noisy.
"""
import argparse
import functools
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_dam_break import dam_break_solver  # noqa: E402
from fluid import solver as solver_module  # noqa: E402
from fluid.boundary import GhostFiller  # noqa: E402
from fluid.pressure import PressureSolver  # noqa: E402
from fluid.solver import FluidSolver  # noqa: E402

# (owner, attribute, stage name): the outermost wrapped call in a stack names the time.
WRAPPED = (
    (FluidSolver, "stable_dt_s", "stable_dt"),
    (FluidSolver, "_cell_properties", "properties"),
    (FluidSolver, "_solid_on_faces", "forcing (solid on faces)"),
    (FluidSolver, "_stage_forcing", "forcing (solid on faces)"),
    (FluidSolver, "_stage_momentum", "momentum (rest)"),
    (FluidSolver, "_body_force", "body forces"),
    (solver_module.advection, "momentum_stage", "momentum: advection, viscous, forces, grad p"),
    (FluidSolver, "_stage_projection", "projection (rhs, correction)"),
    (PressureSolver, "solve", "pressure solve"),
    (FluidSolver, "_stage_vof", "VOF"),
    (FluidSolver, "_stage_solid_force", "solid force"),
    (FluidSolver, "_check_finite", "checks, report"),
    (FluidSolver, "_divergence", "checks, report"),
    (GhostFiller, "fill_velocity", "ghost fills"),
    (GhostFiller, "fill_centre", "ghost fills"),
    (GhostFiller, "fill_face_scalar", "ghost fills"),
)


class StageTimer:
    def __init__(self):
        self.exclusive_s = {}
        self._stack = []   # [child time] per open call

    def wrap(self, owner, attribute, name):
        original = getattr(owner, attribute)

        @functools.wraps(original)
        def timed(*args, **kwargs):
            self._stack.append(0.0)
            start = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                total = time.process_time() - start
                children = self._stack.pop()
                self.exclusive_s[name] = self.exclusive_s.get(name, 0.0) + total - children
                if self._stack:
                    self._stack[-1] += total
        setattr(owner, attribute, timed)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cells", type=int, default=100, help="cells per side (default 100: 1 M cells)")
    parser.add_argument("--steps", type=int, default=3)
    args = parser.parse_args()
    fluid = dam_break_solver(args.cells)
    for _ in range(2):  # numba compilation, first pressure solves
        fluid.step()
    timer = StageTimer()
    for owner, attribute, name in WRAPPED:
        timer.wrap(owner, attribute, name)
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(args.steps):
        fluid.step()
    wall_s = (time.perf_counter() - start) / args.steps
    step_s = (time.process_time() - start_cpu) / args.steps
    print(f"{args.cells ** 3} cells, {args.steps} steps, threads {os.environ.get('NUMBA_NUM_THREADS', 'default')}, "
          f"load average {os.getloadavg()[0]:.2f}: {wall_s:.3f} s/step wall, {step_s:.3f} s/step CPU, "
          f"{args.cells ** 3 / step_s / 1e6:.3f} M cell-steps per CPU second")
    listed = 0.0
    for name, seconds in sorted(timer.exclusive_s.items(), key=lambda item: -item[1]):
        per_step = seconds / args.steps
        listed += per_step
        print(f"  {name:46s} {per_step * 1e3:8.1f} ms CPU  {100 * per_step / step_s:5.1f} %")
    print(f"  {'(step body, unlisted)':46s} {(step_s - listed) * 1e3:8.1f} ms CPU  {100 * (step_s - listed) / step_s:5.1f} %")


if __name__ == "__main__":
    main()

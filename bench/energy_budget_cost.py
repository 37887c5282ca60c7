"""Cost of the energy budget (yade_scripts/energy_budget.py) against the DEM step it books, side by side.

Builds cases/wear_strip.py's scene at its defaults and runs its DEM loop for --time-s simulated
seconds, timing in the same loop each part of a step: YADE's O.step, the budget's step (and within
it the dynamic concrete spheres' per-body reads), the abrasion engine with the water pull, and the
budget's after_changes.  One thread.  Prints ms per step of each part and the ratios.

    OMP_NUM_THREADS=1 /usr/bin/python3 bench/energy_budget_cost.py [--time-s 0.15]
"""
import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("OMP_NUM_THREADS", "1")

import yade_scripts  # noqa: E402,F401
from yade import O  # noqa: E402

from yade_scripts import energy_budget  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--time-s", type=float, default=0.15)
    args = parser.parse_args()
    spec = importlib.util.spec_from_file_location("wear_strip", REPO / "cases" / "wear_strip.py")
    case = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(case)
    p = case.WearStripCase()
    engine, stones, pull, length, width = case.build_scene(p, np.random.default_rng(p.run.seed))
    fragments = case.Fragments(engine, pull, length, p.concrete.density_kg_m3)
    budget = energy_budget.EnergyBudget(engine, stones)
    spent = dict(yade_step=0.0, budget_step=0.0, budget_concrete=0.0, abrasion_and_pull=0.0, budget_after_changes=0.0)
    concrete_step = budget._step_concrete

    def timed_concrete(dt):
        t0 = time.perf_counter()
        out = concrete_step(dt)
        spent["budget_concrete"] += time.perf_counter() - t0
        return out

    budget._step_concrete = timed_concrete
    clock = time.perf_counter
    steps = 0
    while O.time < args.time_s:
        t0 = clock()
        O.step()
        t1 = clock()
        budget.step()
        t2 = clock()
        engine.step()
        pull.step()
        if O.iter % case.DemBlock.FRAGMENT_PERIOD_STEPS == 0:
            fragments.update()
        t3 = clock()
        budget.after_changes()
        t4 = clock()
        spent["yade_step"] += t1 - t0
        spent["budget_step"] += t2 - t1
        spent["abrasion_and_pull"] += t3 - t2
        spent["budget_after_changes"] += t4 - t3
        steps += 1
    result, _ = budget.budget()
    per_step = {k: 1e3 * v / steps for k, v in spent.items()}
    print(f"wear_strip defaults, {steps} DEM steps to {O.time:.3f} s, {len(budget._c_ids)} dynamic concrete spheres "
          f"at the end, load average {os.getloadavg()[0]:.2f}")
    for key, value in per_step.items():
        print(f"  {key:22s} {value:7.3f} ms/step")
    budget_ms = per_step["budget_step"] + per_step["budget_after_changes"]
    print(f"  budget / YADE step            {budget_ms / per_step['yade_step']:.2f}")
    print(f"  budget / (YADE + abrasion + pull) {budget_ms / (per_step['yade_step'] + per_step['abrasion_and_pull']):.2f}")
    print(f"  of which the concrete spheres' per-body reads: {per_step['budget_concrete'] / budget_ms:.0%}")
    print(f"  residual {result['residual_j']:.3e} J of work in {result['work_in_j']:.4f} J")
    # the alternative: per-contact reads of every real interaction (bonds included), what a
    # per-contact work needs (force, contact point, periodic shift), timed over 10 passes
    t0 = clock()
    for _ in range(10):
        count = 0
        for I in O.interactions:
            if I.isReal:
                phys = I.phys
                (phys.normalForce + phys.shearForce).__getinitargs__()
                I.geom.contactPoint.__getinitargs__()
                I.cellDist.__getinitargs__()
                count += 1
    per_pass = 1e3 * (clock() - t0) / 10
    print(f"  per-contact reads of all {count} real interactions: {per_pass:.2f} ms per pass = "
          f"{per_pass / per_step['yade_step']:.1f} x the YADE step")


if __name__ == "__main__":
    main()

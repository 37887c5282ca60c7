"""The paper's full invert-abrasion case (Fukuda & Fukuoka, section 4.1; experiment of Fukuoka et al. 2004).

The same model as cases/invert.py (read its docstring for the physics and every assumption), with
the paper's extent: the whole 45 m channel on its 1:20 slope and 25 s of simulated time, which the
acceleration factor beta = 4800 (= 33.3 h x 3600 s/h / 25 s) stretches to the experiment's first
33.3 hours.  Every other value is already the paper's in cases/invert.py (0.5 m3/s of water,
0.0083 m3/s of gravel of sizes 0.04-0.15 m, 0.02 m concrete spheres, C_w = 1.1e-7 m3/J,
sigma_t0 = 2.7e6 Pa).  Gauge sections every 5 m, as the paper reads its Figs. 9 and 10 at x = 10 m
and over 10-20 m.

It is a cluster job (the cost estimate is in docs/parallel.md): about 4.9e5 concrete spheres over
the 45 m reach (45 times the default reach's 10,950), the fluid cut over the ranks, the DEM on rank 0.
    mpirun -n N /usr/bin/python3 cases/invert_paper.py [--set key=value ...] [--out DIR]
"""
from yade_scripts.launcher import leave_yade_launcher

leave_yade_launcher()

import dataclasses
import sys

from invert import InvertCase, main     # cases/invert.py, beside this file (sys.path[0])

PAPER = InvertCase()
PAPER = dataclasses.replace(
    PAPER,
    channel=dataclasses.replace(PAPER.channel, reach_length_m=45.0),
    gauges=dataclasses.replace(PAPER.gauges, section_spacing_m=5.0),
    run=dataclasses.replace(PAPER.run, end_time_s=25.0, output_interval_s=0.5),
)

if __name__ == "__main__":
    main(sys.argv[1:], defaults=PAPER, case_name="invert_paper", default_out="runs/invert_paper", description=__doc__)

"""Designs of the bonded invert compared on one impact: restitution against a rigid bed, and the share
of the contact force that the hit sphere's bonds carry at the impact's peak.

Run:  /usr/bin/python3 bench/invert_impact.py        (about a minute, one core)
Prints one row per design: e and the bond share for a 0.04 m and a 0.15 m stone at 1 and 3 m/s, and
the DEM step each design allows.  The scene is tests/dem/impact_scene.py (gravity off, unbreakable
bonds, gravel E = 1e8 Pa, e = 0.5).
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "dem"))

from impact_scene import Design, drop  # noqa: E402

DESIGNS = {
    "rigid bed, concrete E 3e10": Design(rigid=True),
    "rigid bed, concrete E 1e8": Design(concrete_young_pa=1e8, rigid=True),
    "soft bonds (E 1e8), inertia x1e5, YADE dashpot": Design(concrete_young_pa=1e8, inertia_factor=1e5,
                                                             dynamic_layers=99, dashpot_on_stone_mass=False),
    "stiff bonds (E 3e10), true mass, YADE dashpot": Design(inertia_factor=1.0, dynamic_layers=99,
                                                           dashpot_on_stone_mass=False),
    "stiff bonds, true mass, stone dashpot": Design(inertia_factor=1.0, dynamic_layers=99),
    "stiff bonds, inertia x300, YADE dashpot": Design(dashpot_on_stone_mass=False),
    "stiff bonds, inertia x300, stone dashpot, 2 layers dynamic (default)": Design(),
    "stiff bonds, inertia x300, stone dashpot, 1 layer dynamic": Design(dynamic_layers=1),
    "stiff bonds, inertia x1000, stone dashpot": Design(inertia_factor=1000.0),
}

if __name__ == "__main__":
    cases = [(0.04, 1.0), (0.04, 3.0), (0.15, 1.0), (0.15, 3.0)]
    print("design | " + " | ".join(f"{d} m at {v:g} m/s: e, bond share" for d, v in cases) + " | dt (s)")
    for name, design in DESIGNS.items():
        rows = [drop(design, d, v) for d, v in cases]
        print(f"{name} | " + " | ".join(f"{r['e']:.3f}, {r['bond_share']:.2f}" for r in rows)
              + f" | {min(r['dt_s'] for r in rows):.2e}", flush=True)

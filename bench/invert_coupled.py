"""Cost of the coupled invert case: its wall time, split by part, and the coupled step against YADE's.

    OMP_NUM_THREADS=1 /usr/bin/python3 bench/invert_coupled.py [case arguments ...]

runs `cases/invert.py` (the default reach unless arguments say otherwise) into a temporary folder and
prints, from its summary.json: the wall time and its split (fluid, dem, abrasion, exchange, output,
setup), the DEM steps and coupling steps, and the ratio of the whole coupled stepping (fluid,
exchange, YADE, abrasion engine, feeding and output) to YADE's own steps with the abrasion engine
for the same bodies in the same run; and the size of a checkpoint and the wall time of writing one
(the run's checkpoint time over the checkpoints it wrote, the reload of the scene included).  Beside it, the machine's one-core copy bandwidth (numpy copy
of 64 MB arrays, best of 5) and the load average, so that absolute times can be compared.
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def copy_bandwidth_gb_s():
    source = np.ones(8 * 1024 * 1024)
    target = np.empty_like(source)
    best = float("inf")
    for _ in range(5):
        started = time.perf_counter()
        np.copyto(target, source)
        best = min(best, time.perf_counter() - started)
    return 2 * source.nbytes / best / 1e9


def main(argv):
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run"
        env = dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"))
        subprocess.run(["/usr/bin/python3", str(ROOT / "cases" / "invert.py"), *argv, "--out", str(out)],
                       cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL)
        s = json.loads((out / "summary.json").read_text())
        latest = out / "checkpoints" / (out / "checkpoints" / "LATEST").read_text().strip()
        parts = {f.name: f.stat().st_size for f in latest.iterdir()}
        params = json.loads((out / "params.json").read_text())["parameters"]
        checkpoints = int(s["simulated_time_s"] / params["run"]["checkpoint_every_s"] + 1e-9)
    split = s["wall_time_split_s"]
    yade_s = split["dem"] + split["abrasion"]
    stepping_s = sum(v for k, v in split.items() if k != "setup")      # feeding and the outflow included
    print(f"load average {os.getloadavg()[0]:.2f}, one-core copy bandwidth {copy_bandwidth_gb_s():.1f} GB/s")
    print(f"simulated {s['simulated_time_s']:.3f} s in {s['coupling_steps']} coupling steps, {s['dem_steps']} DEM steps; "
          f"wall {s['wall_time_s']:.1f} s")
    print("| part | wall s | share |")
    print("| --- | --- | --- |")
    for name, seconds in sorted(split.items(), key=lambda item: -item[1]):
        print(f"| {name} | {seconds:.1f} | {100 * seconds / s['wall_time_s']:.1f} % |")
    print(f"YADE step with the abrasion engine: {1e3 * yade_s / s['dem_steps']:.2f} ms per DEM step "
          f"({1e3 * split['dem'] / s['dem_steps']:.2f} ms without the engine)")
    print(f"coupled stepping / YADE's steps for the same bodies: {stepping_s / yade_s:.3f}x "
          f"(fluid {split['fluid'] / yade_s:.3f}, exchange {split['exchange'] / yade_s:.4f}, "
          f"output {split['output'] / yade_s:.4f} of YADE's time)")
    print(f"checkpoint: {sum(parts.values()) / 1e6:.1f} MB (" + ", ".join(
        f"{name} {size / 1e6:.2f} MB" for name, size in sorted(parts.items(), key=lambda item: -item[1])[:3])
        + f"), {split.get('checkpoint', 0.0) / max(checkpoints, 1):.2f} s to write ({checkpoints} written)")
    print(f"abrasion: {s['worn_through_spheres']} spheres worn through, {s['fractured_spheres']} fractured, "
          f"{s['abraded_volume_m3']:.3g} m3; centre depth per passed sediment "
          f"{1e3 * (s['centre_depth_per_passed_sediment_m_per_m3'] or float('nan')):.3g} mm/m3")


if __name__ == "__main__":
    main(sys.argv[1:])

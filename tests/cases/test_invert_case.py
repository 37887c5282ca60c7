"""The default invert case end to end, through the `yade` launcher users type, and its bad input.

While it runs, no process of the run may hold a listening socket (the launcher opens a console on
TCP 9000 and an XML-RPC server on 21000 before it runs the script; the case leaves the launcher at
once, see yade_scripts/launcher.py).
"""
import json
import os
import re
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SHORT = ["--set", "run.end_time_s=0.3", "--set", "channel.reach_length_m=0.5", "--set", "sediment.feed_interval_s=0.02"]


def _listening_pids():
    """PIDs that hold a listening TCP socket (from `ss -ltnpH`: users:(("yade",pid=123,fd=5)))."""
    out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
    return {int(pid) for pid in re.findall(r"pid=(\d+)", out)}


def test_socket_check_sees_the_launchers_servers(tmp_path):
    """Control: a script that stays inside the launcher is seen listening, so the check can fail."""
    script = tmp_path / "stay.py"
    script.write_text("import time\ntime.sleep(300)\n")
    proc = subprocess.Popen(["yade", "-x", str(script)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # The launcher starts its servers within a second on an idle machine, and took over 5 s at
        # load 9: a generous limit, the script is killed as soon as they are seen.
        deadline = time.monotonic() + 120.0
        while proc.pid not in _listening_pids():
            assert time.monotonic() < deadline, "the launcher's servers were never seen"
            time.sleep(0.2)
    finally:
        proc.kill()
        proc.wait()


def test_default_case_runs_through_yade_without_listening(tmp_path):
    out_dir = tmp_path / "run"
    proc = subprocess.Popen(["yade", "-x", "cases/invert.py", *SHORT, "--out", str(out_dir)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, OMP_NUM_THREADS="1"))
    started = time.monotonic()
    left_launcher_after_s = None
    checks = 0
    while proc.poll() is None:
        try:
            cmdline = Path(f"/proc/{proc.pid}/cmdline").read_bytes()
        except FileNotFoundError:
            break
        if left_launcher_after_s is None and cmdline.startswith(b"/usr/bin/python3\0"):
            left_launcher_after_s = time.monotonic() - started      # exec'd into /usr/bin/python3 case.py
        if left_launcher_after_s is not None:
            assert proc.pid not in _listening_pids(), "the run holds a listening socket after leaving the launcher"
            checks += 1
        time.sleep(0.25)
    log = proc.stdout.read()
    assert proc.returncode == 0, log
    assert checks > 0, "the run ended before the socket check could see it; lengthen it"
    # The launcher's servers live only while YADE imports (~1 s idle); allow for a loaded machine.
    assert left_launcher_after_s < 15.0
    assert "leaving the yade launcher" in log and "done." in log

    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["stones_fed"] > 0 and summary["fed_volume_m3"] > 0
    assert summary["concrete_spheres"] > 0 and 0 < summary["dynamic_spheres"] < summary["concrete_spheres"]
    assert summary["excluded_energy_j"] == 0.0
    params = json.loads((out_dir / "params.json").read_text())
    assert params["parameters"]["channel"]["reach_length_m"] == 0.5
    with h5py.File(out_dir / "series.h5") as series:
        assert series["time_s"][-1] == pytest.approx(summary["simulated_time_s"])
        assert (series["fed_volume_m3"][1:] >= series["fed_volume_m3"][:-1]).all()
        assert json.loads(series.attrs["parameters"])["run"]["end_time_s"] == 0.3
    frames = (out_dir / "gravel.pvd").read_text().count("<DataSet")
    assert frames == len(list(out_dir.glob("gravel_*.vtu"))) >= 2
    with h5py.File(out_dir / "series.h5") as series:
        depth = series["abrasion_depth_m"][-1]
        cell_area = np.diff(series.attrs["map_x_edges_m"])[:, None] * np.diff(series.attrs["map_y_edges_m"])[None, :]
        # the depth map holds the whole abraded volume (every sphere centre lies inside the map)
        assert (depth * cell_area).sum() == pytest.approx(summary["abraded_volume_m3"], rel=1e-9, abs=1e-15)
    assert summary["booked_energy_j"] != 0.0, "stones on the invert book energy"

    subprocess.run(["/usr/bin/python3", "cases/plot_invert.py", str(out_dir)], cwd=REPO, check=True,
                   capture_output=True)
    assert (out_dir / "abrasion_depth.png").stat().st_size > 0 and (out_dir / "abrasion_speed.png").exists()


def test_mpirun_entry_point_runs_on_rank_0_without_listening(tmp_path):
    """`mpirun -n 2 yade -x cases/invert.py`: the case's processes (the ranks, before and after they
    leave the launcher) never hold a listening socket (mpirun's own runtime sockets are MPI's), rank 0
    runs the DEM half and rank 1 waits for it."""
    out_dir = tmp_path / "mpi"
    env = dict(os.environ, OMP_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    proc = subprocess.Popen(["mpirun", "--oversubscribe", "-np", "2", "yade", "-x", "cases/invert.py", *SHORT,
                             "--out", str(out_dir)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env)
    checks = 0
    while proc.poll() is None:
        for pid in _listening_pids():
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except FileNotFoundError:
                continue
            is_rank = any(b"cases/invert.py" in a for a in argv) and not argv[0].endswith(b"mpirun")
            assert not is_rank, f"rank process {pid} ({argv[:3]}) holds a listening socket"
        checks += 1
        time.sleep(0.25)
    log = proc.stdout.read()
    assert proc.returncode == 0, log
    assert checks > 4
    assert log.count("done.") == 1, "only rank 0 runs the case"
    assert json.loads((out_dir / "summary.json").read_text())["stones_fed"] > 0


@pytest.mark.parametrize("override, words", [
    ("sediment.feed_rate_m3_s=abc", "sediment.feed_rate_m3_s=abc: expected a number"),
    ("sediment.feed_rate_m3_s=-1", "feed_rate_m3_s must be > 0"),
    ("gravel.colour=red", "unknown parameter 'gravel.colour'"),
])
def test_bad_parameter_stops_before_writing(tmp_path, override, words):
    out_dir = tmp_path / "never"
    result = subprocess.run(["yade", "-x", "cases/invert.py", "--set", override, "--out", str(out_dir)],
                            cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 2
    assert words in result.stderr
    assert not out_dir.exists()


def test_paper_case_is_the_full_channel():
    result = subprocess.run(["/usr/bin/python3", "cases/invert_paper.py", "--help"], cwd=REPO,
                            capture_output=True, text=True, check=True)
    for line in ("channel.reach_length_m = 45.0", "run.end_time_s = 25.0", "channel.bed_slope = 0.05",
                 "flow.discharge_m3_s = 0.5", "sediment.feed_rate_m3_s = 0.0083", "concrete.sigma_t0_pa = 2700000.0",
                 "gravel.sizes_m = (0.04, 0.05, 0.075, 0.1, 0.15)", "concrete.sphere_diameter_m = 0.02"):
        assert line in result.stdout
    assert "45 m channel" in result.stdout

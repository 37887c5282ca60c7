"""The coupled invert case survives faults: killed, damaged, interrupted, it resumes to the answer of
the run that was not; its guards stop it with a diagnostic checkpoint.

A short variant (a 0.5 m reach, 0.08 s, a checkpoint every 0.02 s) on one rank and one thread, so
a resumed run must equal the uninterrupted one bit for bit: the checkpoint holds the whole state
(the fluid's fields, the YADE scene and the abrasion engine's sums, the stones, the generator, the
gauges, the energy budget's sums and its bodies' last states, and the driver's schedule), and
nothing of a run depends on the wall clock.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
ARGS = ["--set", "run.end_time_s=0.08", "--set", "channel.reach_length_m=0.5", "--set", "run.output_interval_s=0.01",
        "--set", "sediment.feed_interval_s=0.01", "--set", "run.checkpoint_every_s=0.02"]
ENV = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")


def _case(out_dir, *extra):
    return ["/usr/bin/python3", "cases/invert.py", *ARGS, "--out", str(out_dir), *extra]


def _run(out_dir, *extra):
    done = subprocess.run(_case(out_dir, *extra), cwd=REPO, env=ENV, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run."""
    out_dir = tmp_path_factory.mktemp("resume") / "reference"
    _run(out_dir)
    return out_dir


def _latest(out_dir):
    try:
        return (out_dir / "checkpoints" / "LATEST").read_text().strip()
    except FileNotFoundError:
        return None


def _start_and_wait_for_a_new_checkpoint(out_dir, *extra):
    """Start the run (or its resume) and return the process once it has written a checkpoint."""
    before = _latest(out_dir)
    proc = subprocess.Popen(_case(out_dir, *extra), cwd=REPO, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600
    while _latest(out_dir) in (None, before):
        assert proc.poll() is None, proc.stderr.read()[-3000:]
        assert time.monotonic() < deadline, "no checkpoint was written"
        time.sleep(0.05)
    return proc


def _close(reference, other, tolerance, what):
    reference, other = np.asarray(reference), np.asarray(other)
    assert reference.shape == other.shape, what
    if tolerance == 0:
        np.testing.assert_array_equal(reference, other, err_msg=what)
    elif reference.size:
        scale = max(float(np.max(np.abs(reference))), 1e-300)
        error = float(np.max(np.abs(reference - other))) / scale
        assert error <= tolerance, f"{what} differs by {error:.3e} of its largest value"


def _assert_same_energy_budget(reference, other, tolerance):
    """The energy budget's files: bit for bit (the budget's sums and its bodies' last states go
    through the checkpoint), or every term of each budget to `tolerance` of the energy it turns
    over (the sum of its terms' sizes)."""
    for name in ("energy_budget.json", "energy_budget_dem.json", "energy_budget_terms.json"):
        a = json.loads((reference / name).read_text())
        b = json.loads((other / name).read_text())
        if tolerance == 0:
            assert a == b, name
        elif name != "energy_budget_terms.json":
            flat_a, flat_b = dict(a.pop("dissipated_j"), **a), dict(b.pop("dissipated_j"), **b)
            scale = sum(abs(v) for v in flat_a.values())
            for key, value in flat_a.items():
                assert abs(flat_b[key] - value) <= tolerance * scale, f"{name} {key}"


def _assert_same_run(reference, other, tolerance=0.0, tolerances=None):
    """Every frame's every dataset and every gauge, bit for bit (or to `tolerance` of each one's
    largest value; `tolerances`: other tolerances for some frame datasets and gauges); the summary's
    figures and the energy budget."""
    tolerances = tolerances or {}
    with h5py.File(reference / "run.h5") as a, h5py.File(other / "run.h5") as b:
        assert sorted(a["frames"]) == sorted(b["frames"]), "the same frames, none duplicated or missing"

        def datasets(group, prefix=""):
            for key, item in group.items():
                if isinstance(item, h5py.Group):
                    yield from datasets(item, prefix + key + "/")
                else:
                    yield prefix + key
        for frame in a["frames"]:
            _close(a["frames"][frame].attrs["time_s"], b["frames"][frame].attrs["time_s"], tolerance, f"{frame} time_s")
            names = sorted(datasets(a["frames"][frame]))
            assert names == sorted(datasets(b["frames"][frame])), frame
            for name in names:
                _close(a["frames"][frame][name][()], b["frames"][frame][name][()],
                       tolerances.get(name, tolerance), f"frame {frame} {name}")
        assert sorted(a["gauges"]) == sorted(b["gauges"])
        for name in a["gauges"]:
            if tolerance and name.endswith("energy_residual_j"):
                # an energy budget's residual is round-off itself: bounded (docs/energy.md's 1e-6 of
                # the work in, tests/cases/test_invert_case.py), not compared
                work = a["gauges"][name.replace("residual_j", "work_in_j")][()]
                assert np.max(np.abs(b["gauges"][name][()])) <= 1e-6 * np.max(np.abs(work)), f"gauge {name}"
                continue
            _close(a["gauges"][name][()], b["gauges"][name][()], tolerances.get(name, tolerance), f"gauge {name}")
        impacts_a, impacts_b = a["tables/impacts"], b["tables/impacts"]     # each event once, none lost
        assert sorted(impacts_a) == sorted(impacts_b)
        if not tolerance:
            for name in impacts_a:
                assert np.array_equal(impacts_a[name][()], impacts_b[name][()]), f"impacts {name}"
    summary_a = json.loads((reference / "summary.json").read_text())
    summary_b = json.loads((other / "summary.json").read_text())
    for key, value in summary_a.items():
        if key in ("provenance", "wall_time_s", "wall_time_split_s", "steps"):
            continue
        if tolerance and key == "water_volume_error_m3":       # round-off itself: bounded, not compared
            assert abs(summary_b[key]) < 1e-12 * summary_b["water_volume_m3"]
            continue
        if tolerance and isinstance(value, float):
            assert summary_b[key] == pytest.approx(value, rel=tolerance, abs=1e-300), key
        elif isinstance(value, dict):
            continue
        else:
            assert summary_b[key] == value, key
    _assert_same_energy_budget(reference, other, tolerance)


def test_runs_killed_at_random_moments_resume_to_the_uninterrupted_answer(reference, tmp_path):
    """SIGKILL twice, each at a random moment within 2 s after a new checkpoint appeared (the run writes
    one every ~5 s of wall time here, so a kill can land in a step, in an output or in a checkpoint's
    write); each time the run is resumed with --resume, and the last resume runs to the end."""
    out_dir = tmp_path / "killed"
    rng = np.random.default_rng(2026)
    extra = ()
    for kill in range(2):
        proc = _start_and_wait_for_a_new_checkpoint(out_dir, *extra)
        time.sleep(rng.uniform(0.0, 2.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert proc.returncode == -signal.SIGKILL, f"kill {kill} came after the run ended"
        assert not (out_dir / "summary.json").exists()
        extra = ("--resume",)
    _run(out_dir, "--resume")
    _assert_same_run(reference, out_dir)


STALLED = textwrap.dedent("""
    import sys
    import time
    sys.path.insert(0, "cases")
    import invert
    from coupling.checkpoint import CheckpointStore
    commit = CheckpointStore.commit

    def stalled(self, partial):
        if self._complete():                  # a complete checkpoint is there to fall back on
            (partial.parent.parent / "stalling").write_text(partial.name)
            time.sleep(600)                   # every part written, the manifest and rename not yet
        return commit(self, partial)
    CheckpointStore.commit = stalled
    invert.main(sys.argv[1:])
""")


def test_a_kill_in_the_middle_of_a_checkpoints_write_resumes_from_the_one_before(reference, tmp_path):
    """The kill proves it landed mid-write: the writer is held after writing every part of the
    second checkpoint and before sealing it (manifest, fsync, rename); SIGKILL then leaves a
    `.partial` folder with the parts on disk and the pointer on the first checkpoint.  The resume
    discards the partial one, continues from the first and ends with the uninterrupted answer."""
    out_dir = tmp_path / "mid_write"
    proc = subprocess.Popen(["/usr/bin/python3", "-c", STALLED, *ARGS, "--out", str(out_dir)], cwd=REPO, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600
    while not (out_dir / "stalling").exists():
        assert proc.poll() is None, proc.stderr.read()[-3000:]
        assert time.monotonic() < deadline, "the second checkpoint was never written"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = out_dir / "checkpoints" / (out_dir / "stalling").read_text()
    assert partial.name.endswith(".partial") and partial.is_dir()
    assert {"fluid.h5", "scene.yade", "case.npz"} <= {f.name for f in partial.iterdir()}
    assert _latest(out_dir) + ".partial" != partial.name and (out_dir / "checkpoints" / _latest(out_dir)).is_dir()
    _run(out_dir, "--resume")
    assert not partial.exists()
    _assert_same_run(reference, out_dir)


def test_a_damaged_checkpoint_is_passed_over_for_the_previous_one(reference, tmp_path):
    """The newest checkpoint's fluid file cut short (a full disk, a bad copy): the resume says so,
    takes the previous checkpoint, and still ends with the uninterrupted answer."""
    out_dir = tmp_path / "damaged"
    shutil.copytree(reference, out_dir)
    (out_dir / "summary.json").unlink()
    newest = out_dir / "checkpoints" / _latest(out_dir)
    fluid = newest / "fluid.h5"
    fluid.write_bytes(fluid.read_bytes()[: fluid.stat().st_size // 2])
    done = _run(out_dir, "--resume")
    assert f"checkpoint {newest.name}: fluid.h5 has" in done.stderr and "using an older one" in done.stderr
    _assert_same_run(reference, out_dir)


def test_sigterm_writes_a_checkpoint_and_stops_cleanly(reference, tmp_path):
    """SIGTERM (a batch system's time limit): the run finishes its step, checkpoints, stops with status
    0 saying how to resume, and the resume runs to the end.  Up to the stop every record is the
    uninterrupted run's bit for bit, and the whole series has every record once.  After it the two
    differ at round-off that impacts amplify: this checkpoint falls between the scheduled ones, where
    the uninterrupted run did not reload its scene (docs/yade.md: a scene continued after O.load departs
    at round-off from the one continued in memory once new contacts form), so only the structure of the
    series is compared there."""
    out_dir = tmp_path / "terminated"
    proc = _start_and_wait_for_a_new_checkpoint(out_dir)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr[-3000:]
    assert "interrupted by SIGTERM" in stderr and "resume with --resume" in stderr
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["stopped"].startswith("interrupted by SIGTERM")
    stop_s = summary["simulated_time_s"]
    assert stop_s < 0.08
    stop_checkpoint = out_dir / "checkpoints" / _latest(out_dir)
    assert json.loads((stop_checkpoint / "driver.json").read_text())["time_s"] == stop_s
    _run(out_dir, "--resume")
    assert json.loads((out_dir / "summary.json").read_text())["stopped"] == "end_time_s reached"
    with h5py.File(reference / "run.h5") as a, h5py.File(out_dir / "run.h5") as b:
        assert sorted(a["frames"]) == sorted(b["frames"]), "every frame once"
        times_a, times_b = a["gauges/time_s"][()], b["gauges/time_s"][()]
        assert times_a.shape == times_b.shape and np.all(np.diff(times_b) > 0), "every record once, in order"
        before = times_a <= stop_s
        assert before.sum() >= 2
        for name in a["gauges"]:
            np.testing.assert_array_equal(a["gauges"][name][()][before], b["gauges"][name][()][before],
                                          err_msg=f"gauge {name} before the stop")
        np.testing.assert_allclose(b["gauges/water_volume_m3"][()] - b["gauges/water_volume_m3"][0],
                                   b["gauges/water_inflow_total_m3"][()], rtol=0,
                                   atol=1e-12 * b["gauges/water_volume_m3"][0])


def test_resume_is_refused_when_the_parameters_differ(reference, tmp_path):
    done = subprocess.run(["/usr/bin/python3", "cases/invert.py", *ARGS, "--set", "flow.discharge_m3_s=0.4",
                           "--out", str(reference), "--resume"], cwd=REPO, env=ENV, capture_output=True, text=True)
    assert done.returncode == 2
    assert "flow.discharge_m3_s: 0.5 in the folder, 0.4 now" in done.stderr


GUARDED = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    sys.path.insert(0, "cases")
    import invert
    from coupling.case import apply_overrides
    p = apply_overrides(invert.InvertCase(), ["run.end_time_s=0.04", "channel.reach_length_m=0.5",
                                              "run.output_interval_s=0.01", "sediment.feed_interval_s=0.01"])
    fault = sys.argv[2]
    if fault == "stone_falls_out":
        update = invert.Traffic.update

        def falling(self):
            from yade import O
            if self.stones:                       # a stone falls through the bed (a lost contact, say)
                O.bodies[min(self.stones)].state.pos = (0.1, 0.0, -2.0)
            return update(self)
        invert.Traffic.update = falling
    elif fault == "stone_state_lost":
        update = invert.Traffic.update

        def lost(self):
            from yade import O
            if self.stones:                       # a stone's state blows up
                O.bodies[min(self.stones)].state.pos = (float("nan"), 0.0, 0.0)
            return update(self)
        invert.Traffic.update = lost
    elif fault == "lattice_breaks":
        update = invert.Traffic.update

        def kicked(self):
            from yade import O
            inv = self.engine.invert
            if not getattr(self, "kicked", False):  # the skin sphere farthest downstream jumps, far from any stone
                far = max(np.flatnonzero(inv.dynamic & inv.present), key=lambda k: inv.centres_m[k, 0])
                O.bodies[int(inv.ids[far])].state.vel = (0.0, 0.0, 5.0)
                self.kicked = True
            return update(self)
        invert.Traffic.update = kicked
    elif fault == "water_drifts":
        invert.WATER_BALANCE_TOLERANCE = -1.0     # any imbalance at all, even round-off, trips it
    invert.run(p, Path(sys.argv[1]), quiet=True)
""")


@pytest.mark.parametrize("fault, words", [
    ("stone_falls_out", "left the domain other than through the outflow: its centre is at x = 0.100 m, z = -2.000 m"),
    ("water_drifts", "the water volume drifted by"),
    ("stone_state_lost", "position is not finite (nan, 0.0): the DEM state is lost"),
    ("lattice_breaks", "broke under load with no moving body within one sphere of either end, the first between "
                       "spheres"),
])
def test_a_guard_stops_the_run_with_a_diagnostic_checkpoint(tmp_path, fault, words):
    out_dir = tmp_path / fault
    done = subprocess.run(["/usr/bin/python3", "-c", GUARDED, str(out_dir), fault], cwd=REPO, env=ENV,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode != 0
    assert "GuardError" in done.stderr and words in done.stderr
    assert "step " in done.stderr and "t = " in done.stderr, "the message names the step and the time"
    diagnostics = list((out_dir / "checkpoints").glob("diagnostic-*"))
    assert len(diagnostics) == 1 and f"diagnostic checkpoint written to {diagnostics[0]}" in done.stderr
    assert {"fluid.h5", "scene.yade", "case.npz", "driver.json"} <= {f.name for f in diagnostics[0].iterdir()}
    assert _latest(out_dir) != diagnostics[0].name, "a diagnostic checkpoint is never resumed from"


def test_a_one_rank_checkpoint_resumes_on_two_ranks(reference, tmp_path):
    """A state saved on one rank continues under `mpirun -n 2` (the fluid's state file is laid out as on
    one rank, the DEM is rank 0's): from the checkpoint at 0.06 s to the end, the frames agree with the
    one-rank run to 1e-6 of each field's largest value, the tolerance of tests/cases/test_invert_case.py
    for two ranks once stones hit the concrete (measured here: 3.5e-8 at most, the concrete's booked
    energy), and every record is there once.  The fragments' velocities to 1e-3: a fragment is one 0.02 m concrete sphere in stiff contacts,
    whose velocity swings within a contact's period, so a position that agrees to 1.4e-12 shows a
    velocity that agrees to 6.4e-5 (measured).  For the same reason the two gauges made of the
    concrete spheres' velocities, the kinetic energy carried out as spheres leave the dynamic set
    and the lattice's damping work, to 1e-4 (measured 2.0e-6 and 1.9e-6 of their largest values,
    while the gravel's velocities agree to 8e-11)."""
    out_dir = tmp_path / "two_ranks"
    shutil.copytree(reference, out_dir)
    (out_dir / "summary.json").unlink()
    newest = out_dir / "checkpoints" / _latest(out_dir)
    shutil.rmtree(newest)                      # the run's last checkpoint is gone: resume from the one before
    env = dict(ENV, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    done = subprocess.run(["mpirun", "--oversubscribe", "-n", "2", *_case(out_dir, "--resume")], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert json.loads((out_dir / "summary.json").read_text())["provenance"]["ranks"] == 2
    _assert_same_run(reference, out_dir, tolerance=1e-6, tolerances={"fragments/velocity_m_s": 1e-3,
                                                                     "energy_carried_out_j": 1e-4,
                                                                     "energy_lattice_damping_j": 1e-4})

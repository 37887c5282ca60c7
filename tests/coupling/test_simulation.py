"""The one driver of every case (coupling/simulation.py): schedule, end, records, clean abort."""
import json
import os
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy
import pytest

from coupling.simulation import Simulation, code_version

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Params:
    end_time_s: float = 2.0


def _clock(step_s):
    state = {"t": 0.0}

    def step():
        state["t"] += step_s
        return state["t"]
    return step


def test_actions_run_at_the_start_and_after_each_interval(tmp_path):
    """Steps of 0.3 s, an action every 1 s, end at 2 s: the action runs at t = 0, after the first step
    past 1 s (1.2) and after the first past 2 s (2.1), where the run ends."""
    sim = Simulation("demo", Params(), tmp_path, quiet=True)
    seen = []
    sim.every(1.0, seen.append, "record")
    assert sim.run(_clock(0.3), end_time_s=2.0) == "end_time_s reached"
    assert seen == pytest.approx([0.0, 1.2, 2.1])
    assert sim.steps == 7 and sim.time_s == pytest.approx(2.1)


def test_params_and_summary_carry_the_provenance(tmp_path):
    sim = Simulation("demo", Params(), tmp_path, seeds={"run.seed": 7}, quiet=True)
    with sim.timed("fluid"):
        pass
    sim.run(_clock(0.5), end_time_s=1.0)
    record = sim.finish({"answer_m": numpy.float64(4.2), "count": numpy.int64(3)})
    params = json.loads((tmp_path / "params.json").read_text())
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert params["parameters"] == {"end_time_s": 2.0} and params["case"] == "demo"
    for written in (params["provenance"], summary["provenance"]):
        assert written["code_version"] == code_version() != "unknown"
        assert written["ranks"] == 1 and written["seeds"] == {"run.seed": 7}
        assert written["libraries"]["numpy"] == numpy.__version__
    assert summary["answer_m"] == 4.2 and summary["count"] == 3 and summary["wall_time_s"] == record["wall_time_s"]
    assert summary["simulated_time_s"] == 1.0 and summary["steps"] == 2 and summary["stopped"] == "end_time_s reached"
    assert set(summary["wall_time_split_s"]) == {"fluid"}


def test_code_version_is_git_describe():
    described = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    assert code_version() == described


def test_a_case_can_stop_early(tmp_path):
    sim = Simulation("demo", Params(), tmp_path, quiet=True)
    step = _clock(0.25)

    def stepping():
        t = step()
        if t >= 0.5:
            sim.stop("the wear reached the lowest layer")
        return t
    assert sim.run(stepping, end_time_s=10.0) == "the wear reached the lowest layer"
    assert sim.time_s == 0.5
    assert sim.finish({})["stopped"] == "the wear reached the lowest layer"


def test_an_error_on_one_rank_raises_as_it_is(tmp_path):
    sim = Simulation("demo", Params(), tmp_path, quiet=True)

    def failing():
        raise FloatingPointError("pressure solve diverged")
    with pytest.raises(FloatingPointError, match="pressure solve diverged"):
        sim.run(failing, end_time_s=1.0)


def test_an_error_on_one_rank_aborts_every_rank(tmp_path):
    """Under mpirun -n 2, rank 1 fails in its third step while rank 0 waits for it in a collective:
    the run must end (not hang) with a failure status and the failing rank's traceback."""
    script = tmp_path / "fails.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from dataclasses import dataclass
        from fluid.parallel import world
        from coupling.simulation import Simulation

        @dataclass(frozen=True)
        class P:
            end_time_s: float = 1.0

        comm = world()
        sim = Simulation("fails", P(), {str(tmp_path / "out")!r}, comm=comm, quiet=True)
        state = {{"t": 0.0}}

        def step():
            state["t"] += 0.1
            if comm.rank == 1 and state["t"] > 0.25:
                raise RuntimeError("rank 1 found a NaN")
            comm.bcast(None, root=1)        # rank 0 waits here for rank 1
            return state["t"]
        sim.run(step, end_time_s=1.0)
    """))
    env = dict(os.environ, OMP_NUM_THREADS="1", OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    done = subprocess.run(["mpirun", "--oversubscribe", "-n", "2", sys.executable, str(script)], env=env,
                          capture_output=True, text=True, timeout=120)
    output = done.stdout + done.stderr
    assert done.returncode != 0
    assert "rank 1 of 2: fails failed" in output and "rank 1 found a NaN" in output


def test_bad_interval_is_refused(tmp_path):
    sim = Simulation("demo", Params(), tmp_path, quiet=True)
    with pytest.raises(ValueError, match="record: the interval must be > 0"):
        sim.every(0.0, print, "record")


def test_checkpoints_on_simulated_and_on_wall_time(tmp_path):
    """Every 1 s simulated (scheduled: the case may continue from what it saved) and, with every_wall_s,
    also once that much wall time has passed (not scheduled); a resumed driver goes on with the
    schedule the checkpoint recorded."""
    sim = Simulation("demo", Params(), tmp_path, quiet=True)
    saved = []

    def save(folder, scheduled):
        (folder / "part.txt").write_text(f"{sim.time_s}\n")
        saved.append((round(sim.time_s, 6), scheduled))
    sim.checkpoints(1.0, save, every_wall_s=0.15)
    step = _clock(0.25)

    def slow_step():
        time.sleep(0.06)
        return step()
    sim.run(slow_step, end_time_s=2.0)
    assert [t for t, scheduled in saved if scheduled] == [1.0, 2.0]
    unscheduled = [t for t, scheduled in saved if not scheduled]
    assert len(unscheduled) >= 2, "about one every 0.15 s of wall time besides the scheduled ones"
    assert len(list((tmp_path / "checkpoints").glob("step-*"))) == 2, "the last two kept"
    resumed = Simulation("demo", Params(), tmp_path, quiet=True, resume=True)
    resumed.checkpoints(1.0, save)
    assert resumed.resume_from.name == (tmp_path / "checkpoints" / "LATEST").read_text().strip()
    resumed.run(_clock(0.25), end_time_s=2.0)
    assert resumed.time_s == pytest.approx(2.0) and resumed.steps == 8, "nothing left to do after 2.0 s"


def test_bad_wall_interval_is_refused(tmp_path):
    sim = Simulation("demo", Params(), tmp_path, quiet=True)
    with pytest.raises(ValueError, match="run.checkpoint_every_wall_s must be >= 0"):
        sim.checkpoints(1.0, lambda folder, scheduled: None, every_wall_s=-1.0)

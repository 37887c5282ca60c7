"""The one driver every case runs under: the step, the scheduled actions, the end, the records.

A case gives its parameters, builds its scene and its gauges, and hands the driver a `step`
callable (a coupling step, a DEM step block or a fluid step: it advances the clock and returns the
new time) and the actions it schedules on simulated time (feed, remove, record, ...):

    sim = Simulation("invert", params, out_dir)
    sim.every(params.run.output_interval_s, record, "output")
    sim.run(step, end_time_s=params.run.end_time_s)
    sim.finish(summary)

What the driver owns, so that no case writes it again:
- the rank-0 writes: `params.json` at the start, `summary.json` at the end (both atomic), each
  with the run's provenance (`provenance()`: code version, ranks and threads, library versions,
  seeds, host, command line);
- the schedule: an action registered with `every(interval_s, ...)` runs at t = 0 and then once the
  clock has passed each multiple of its interval (the step is not cut to hit it: a case that needs
  output at exact times caps its step, e.g. the coupled loop's dt_max_s);
- the end: the run stops at the first step that reaches end_time_s (to 1e-12 relative), or when
  the case calls `stop(reason)` (from its step or an action; e.g. the wear reached the lowest
  layer), and summary.json says which (`stopped`);
- wall time, split by the names the case times with `timed(name)` (fluid, dem, abrasion, exchange,
  output, ...) and the progress line;
- a clean abort: an exception on any rank under mpirun prints its traceback with the rank and
  aborts every rank (MPI_Abort), so that no rank waits for ever in a collective; on one rank
  it is raised as it is;
- for a case that runs on one process (the DEM-only ones), `run_on_first_rank`: under mpirun
  rank 0 runs it and the other ranks wait for it asleep.
"""
import contextlib
import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

from fluid.parallel import SingleRank, import_mpi, launched_ranks, wait_asleep

from .case import write_params, write_summary
from .progress import ProgressLog

REPOSITORY = Path(__file__).resolve().parents[1]


def code_version():
    """`git describe --always --dirty --tags` of the checkout this code runs from, or 'unknown'
    (an installed copy without its git history)."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=REPOSITORY,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def library_versions():
    """Versions of the libraries a result depends on (those already imported, plus the core ones)."""
    versions = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "h5py", "numba", "mpi4py"):
        try:
            module = __import__(name)
        except ImportError:
            continue
        versions[name] = getattr(module, "__version__", "unknown")
    if "yade" in sys.modules:
        try:
            from yade.config import version as yade_version
            versions["yade"] = str(yade_version)
        except ImportError:
            versions["yade"] = "unknown"
    return versions


def provenance(comm=None, seeds=None):
    """What is needed to rerun and to trust a result: code version, ranks, threads, libraries, seeds."""
    comm = SingleRank() if comm is None else comm
    threads = {key: os.environ.get(key) for key in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS")}
    if "yade" in sys.modules:
        from yade import O
        threads["yade_openmp_threads"] = int(O.numThreads)
    return {"code_version": code_version(), "ranks": int(comm.size), "threads": threads,
            "libraries": library_versions(), "seeds": dict(seeds or {}), "host": platform.node(),
            "argv": list(sys.argv), "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


@dataclasses.dataclass
class _Action:
    interval_s: float
    action: object
    name: str
    next_time_s: float = 0.0


class Simulation:
    """One run of a case (module doc).  comm: the ranks (None: one); params: the case's frozen
    parameters (dataclass), written to params.json; seeds: the random seeds to record."""

    def __init__(self, case_name, params, out_dir, comm=None, seeds=None, quiet=False):
        self.case_name = case_name
        self.params = params
        self.out_dir = Path(out_dir)
        self.comm = SingleRank() if comm is None else comm
        self.writes = self.comm.rank == 0
        self.quiet = quiet
        self.provenance = provenance(self.comm, seeds)
        self.wall_split_s = {}
        self._actions = []
        self._started = time.perf_counter()
        self.time_s = 0.0
        self.steps = 0
        self.progress = None
        self.stopped = None
        if self.writes:
            write_params(self.out_dir, params, case_name, provenance=self.provenance)

    # --- timing ----------------------------------------------------------------------------
    @contextlib.contextmanager
    def timed(self, name):
        """Add the wall time of the block to wall_split_s[name]."""
        started = time.perf_counter()
        try:
            yield
        finally:
            self.add_wall_time(name, time.perf_counter() - started)

    def add_wall_time(self, name, seconds):
        self.wall_split_s[name] = self.wall_split_s.get(name, 0.0) + seconds

    @property
    def wall_time_s(self):
        return time.perf_counter() - self._started

    # --- schedule ---------------------------------------------------------------------------
    def every(self, interval_s, action, name):
        """Run action(time_s) at t = 0 and after each step that passes a multiple of interval_s."""
        if not interval_s > 0:
            raise ValueError(f"{name}: the interval must be > 0 s (got {interval_s!r})")
        self._actions.append(_Action(float(interval_s), action, name))

    def _due(self, time_s):
        for item in self._actions:
            if time_s >= item.next_time_s * (1 - 1e-12) - 1e-15:
                item.action(time_s)
                while item.next_time_s <= time_s * (1 + 1e-12) + 1e-15:
                    item.next_time_s += item.interval_s

    # --- the run ----------------------------------------------------------------------------
    def stop(self, reason):
        """End the run after the current step and its actions (the reason goes to summary.json).
        Under mpirun every rank must call it at the same step (from a value they share)."""
        if self.stopped is None:
            self.stopped = str(reason)

    def run(self, step, end_time_s, progress=None):
        """Take step() until the clock reaches end_time_s, running the due actions after each step.
        progress(): the quantities (a dict) shown on the progress line beside time and wall time.
        Returns the reason the run stopped."""
        self.end_time_s = float(end_time_s)
        if self.writes and not self.quiet:
            self.progress = ProgressLog(self.end_time_s)
        with self.aborting_all_ranks():
            self._due(self.time_s)
            while self.stopped is None and self.time_s < self.end_time_s * (1 - 1e-12):
                self.time_s = float(step())
                self.steps += 1
                self._due(self.time_s)
                if self.progress is not None:
                    self.progress.report(self.time_s, **(progress() if progress else {}))
            if self.progress is not None:
                self.progress.report(self.time_s, force=True, **(progress() if progress else {}))
        if self.stopped is None:
            self.stopped = "end_time_s reached"
        return self.stopped

    @contextlib.contextmanager
    def aborting_all_ranks(self):
        """On one rank: nothing.  Under mpirun: an exception on this rank is printed with the rank and
        every rank is aborted (the others may be waiting in a collective for this one)."""
        if self.comm.size == 1:
            yield
            return
        try:
            yield
        except BaseException:
            sys.stderr.write(f"rank {self.comm.rank} of {self.comm.size}: {self.case_name} failed at "
                             f"t = {self.time_s:.6g} s; aborting all ranks\n{traceback.format_exc()}")
            sys.stderr.flush()
            self.comm.Abort(1)
            raise

    def finish(self, summary):
        """Write summary.json (rank 0) with the common figures and the provenance; returns it."""
        record = {"case": self.case_name, "stopped": self.stopped, "simulated_time_s": self.time_s, "steps": self.steps,
                  "wall_time_s": self.wall_time_s, "wall_time_split_s": dict(self.wall_split_s)}
        record.update(summary)
        record["provenance"] = self.provenance
        if self.writes:
            write_summary(self.out_dir, record)
        return record


def run_on_first_rank(main, *args):
    """Run main(*args) on rank 0 only (a case that is not decomposed: the DEM-only ones); under
    mpirun the other ranks wait, asleep, until it is done (a polled non-blocking barrier: a blocking
    MPI barrier spins and would take a core from rank 0), and return None.  A failure on rank 0
    aborts every rank."""
    rank, size = launched_ranks()
    if size == 1:
        return main(*args)
    comm = import_mpi().COMM_WORLD
    if rank > 0:
        wait_asleep(comm, poll_s=0.05)       # the wait lasts the whole run
        return None
    try:
        result = main(*args)
    except BaseException:
        sys.stderr.write(f"rank 0 of {size}: failed; aborting all ranks\n{traceback.format_exc()}")
        sys.stderr.flush()
        comm.Abort(1)
        raise
    wait_asleep(comm, poll_s=0.05)
    return result

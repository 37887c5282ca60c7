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
  rank 0 runs it and the other ranks wait for it asleep;
- checkpoints (`checkpoints(every_s, save, every_wall_s)`): every `every_s` of simulated time,
  after the other actions of that step, the case's `save(folder, scheduled=True)` writes its parts
  (collectively) into a folder of `DIR/checkpoints` (coupling/checkpoint.py: atomic, the last two
  kept, checksummed) beside the driver's own state (clock, step count, the actions' next times);
  and, with `every_wall_s`, also once that much wall time has passed since the last one
  (`scheduled=False`: a case that continues from what it saved does so only on the schedule, so
  that its answer does not depend on the wall clock).  A resumed run
  (`Simulation(..., resume=True)`) finds the newest checkpoint whose files are as written
  (`resume_from`; an older one, saying why, when the newest is damaged); the case loads its
  parts from it, and `run` restores the driver's state, so the schedule goes on as if the run had
  not stopped;
- SIGINT and SIGTERM: the run finishes its step, writes a checkpoint and stops, saying how to
  resume;
- on an error: a diagnostic checkpoint (`DIR/checkpoints/diagnostic-<step>`, never resumed from)
  when the error is one every rank raises together (`GuardError`, or any error on one rank), then
  the error, naming it.
"""
import contextlib
import dataclasses
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

from fluid.parallel import SingleRank, import_mpi, launched_ranks, wait_asleep

from .case import write_params, write_summary
from .checkpoint import CheckpointStore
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


class GuardError(RuntimeError):
    """A check of the run's health failed (a particle left the domain, water was lost, ...); raised
    on every rank at the same step, so that a diagnostic checkpoint can be written before the stop.
    The message names the quantity, the step and the place."""


@dataclasses.dataclass
class _Action:
    interval_s: float
    action: object
    name: str
    next_time_s: float = 0.0


class Simulation:
    """One run of a case (module doc).  comm: the ranks (None: one); params: the case's frozen
    parameters (dataclass), written to params.json; seeds: the random seeds to record."""

    def __init__(self, case_name, params, out_dir, comm=None, seeds=None, quiet=False, resume=False):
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
        self.store = CheckpointStore(self.out_dir / "checkpoints", keep=2)
        self._save = None
        self._every_wall_s = 0.0
        self._signal = None
        self.resume_from = None
        if resume:
            self.resume_from = self._find_checkpoint()
        elif self.writes:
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

    # --- checkpoints ------------------------------------------------------------------------
    def checkpoints(self, every_s, save, every_wall_s=0.0):
        """Checkpoint every `every_s` of simulated time, and every `every_wall_s` of wall time if > 0
        (module doc); save(folder, scheduled): the case's parts, called on every rank with the same
        folder."""
        if not every_s > 0:
            raise ValueError(f"run.checkpoint_every_s must be > 0 (got {every_s!r})")
        if not every_wall_s >= 0:
            raise ValueError(f"run.checkpoint_every_wall_s must be >= 0 (got {every_wall_s!r})")
        self._save = save
        self._every_wall_s = float(every_wall_s)
        self._last_checkpoint_wall = time.perf_counter()
        self._checkpoint_action = _Action(float(every_s), self.checkpoint, "checkpoint", float(every_s))

    def _find_checkpoint(self):
        """The newest checkpoint whose files are as written (rank 0 looks, every rank gets it)."""
        found = None
        if self.writes:
            notes, found = [], None
            for folder, problem in self.store.usable():
                if problem is None:
                    found = folder
                    break
                notes.append(f"{folder.name}: {problem}")
            for note in notes:
                print(f"{self.case_name}: checkpoint {note}; using an older one", file=sys.stderr, flush=True)
            found = str(found) if found else f"no usable checkpoint in {self.store.folder} ({'; '.join(notes) or 'none'})"
        found = self.comm.bcast(found, root=0)
        if not Path(found).is_dir():
            raise FileNotFoundError(found)
        if self.writes and not self.quiet:
            print(f"{self.case_name}: resuming from {found}", flush=True)
        return Path(found)

    def checkpoint(self, _time_s=None, folder=None, scheduled=True):
        """Write a checkpoint now (collective): the case's parts, then the driver's state.  folder: a
        diagnostic checkpoint's (not committed to the store); scheduled: on the simulated-time schedule."""
        if self._save is None:
            return None
        self._last_checkpoint_wall = time.perf_counter()
        with self.timed("checkpoint"):
            diagnostic = folder is not None
            if self.writes and folder is None:
                folder = self.store.begin(self.steps)
            folder = Path(self.comm.bcast(None if folder is None else str(folder), root=0))
            if self.writes:
                folder.mkdir(parents=True, exist_ok=True)
            wait_asleep(self.comm)
            self._save(folder, scheduled=scheduled and not diagnostic)
            wait_asleep(self.comm)
            if self.writes:
                state = {"time_s": self.time_s, "steps": self.steps,
                         "next_time_s": {a.name: a.next_time_s for a in self._schedule()}}
                (folder / "driver.json").write_text(json.dumps(state, indent=1) + "\n")
                if not diagnostic:
                    folder = self.store.commit(folder)
            return folder

    def _schedule(self):
        return self._actions + ([self._checkpoint_action] if self._save is not None else [])

    def _restore(self, folder):
        state = json.loads((Path(folder) / "driver.json").read_text())
        self.time_s, self.steps = float(state["time_s"]), int(state["steps"])
        for action in self._schedule():
            if action.name not in state["next_time_s"]:
                raise KeyError(f"{folder}: the checkpoint has no schedule for {action.name!r}")
            action.next_time_s = float(state["next_time_s"][action.name])

    # --- schedule ---------------------------------------------------------------------------
    def every(self, interval_s, action, name):
        """Run action(time_s) at t = 0 and after each step that passes a multiple of interval_s."""
        if not interval_s > 0:
            raise ValueError(f"{name}: the interval must be > 0 s (got {interval_s!r})")
        self._actions.append(_Action(float(interval_s), action, name))

    def _due(self, time_s):
        for item in self._schedule():
            if time_s >= item.next_time_s * (1 - 1e-12) - 1e-15:
                # the next time first: a checkpoint taken by this or a later action records it
                while item.next_time_s <= time_s * (1 + 1e-12) + 1e-15:
                    item.next_time_s += item.interval_s
                item.action(time_s)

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
        handlers = self._catch_signals()
        try:
            with self.aborting_all_ranks(), self._diagnosing():
                if self.resume_from is not None:
                    self._restore(self.resume_from)
                else:
                    self._due(self.time_s)
                while self.stopped is None and self.time_s < self.end_time_s * (1 - 1e-12):
                    self.time_s = float(step())
                    self.steps += 1
                    self._due(self.time_s)
                    if self.progress is not None:
                        self.progress.report(self.time_s, **(progress() if progress else {}))
                    self._on_signal()
                if self.progress is not None:
                    self.progress.report(self.time_s, force=True, **(progress() if progress else {}))
        finally:
            for number, handler in handlers.items():
                signal.signal(number, handler)
        if self.stopped is None:
            self.stopped = "end_time_s reached"
        return self.stopped

    def _catch_signals(self):
        """SIGINT and SIGTERM set a flag the loop reads after the step (module doc)."""
        def note(number, _frame):
            self._signal = signal.Signals(number).name
        handlers = {}
        for number in (signal.SIGINT, signal.SIGTERM):
            try:
                handlers[number] = signal.signal(number, note)
            except ValueError:          # not the main thread: leave the defaults
                pass
        return handlers

    def _on_signal(self):
        """After a step: a signal received stops the run with a checkpoint; a wall-time checkpoint
        that is due is written (rank 0's clock and signals decide for every rank)."""
        wall_due = self._save is not None and self._every_wall_s > 0 and \
            time.perf_counter() - self._last_checkpoint_wall >= self._every_wall_s
        received, wall_due = (self._signal, wall_due) if self.comm.size == 1 else \
            self.comm.bcast((self._signal, wall_due), root=0)
        if received is None:
            if wall_due:
                self.checkpoint(scheduled=False)
            return
        if self._save is not None:
            folder = self.checkpoint(scheduled=False)
            how = f"resume with --resume (checkpoint {folder})"
        else:
            how = "this case writes no checkpoints: it cannot be resumed"
        self.stop(f"interrupted by {received} at t = {self.time_s:.6g} s; {how}")
        if self.writes:
            print(f"{self.case_name}: {self.stopped}", file=sys.stderr, flush=True)

    @contextlib.contextmanager
    def _diagnosing(self):
        """Before an error stops the run: a diagnostic checkpoint, where every rank can take part."""
        try:
            yield
        except Exception as err:
            if self._save is None or not (self.comm.size == 1 or isinstance(err, GuardError)):
                raise
            folder = self.store.folder / f"diagnostic-{self.steps:09d}"
            try:
                if self.writes and folder.exists():
                    shutil.rmtree(folder)
                self.checkpoint(folder=folder, scheduled=False)
                note = f"diagnostic checkpoint written to {folder}"
            except Exception as failed:          # the state may be what is broken
                note = f"no diagnostic checkpoint ({type(failed).__name__}: {failed})"
            err.add_note(f"{self.case_name}: {note}")
            if self.writes:
                print(f"{self.case_name}: {type(err).__name__} at step {self.steps}, t = {self.time_s:.6g} s: {err}; "
                      f"{note}", file=sys.stderr, flush=True)
            raise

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

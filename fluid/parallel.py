"""The fluid grid cut into slabs along x, one per MPI rank, and everything ranks exchange.

Why slabs along x: the channels this code is for are long in x (45 m against a cross-section of
a few metres), so a cut along x alone gives every rank a compact block with only two neighbours
and one halo message each way, and the rows along y and z (the multigrid's and the kernels'
inner loops) stay whole.  The price is a rank count limited to nx / 3 (a slab needs at least
GHOST_LAYERS + 1 cells); docs/parallel.md ("Cost model") works out where that bites.

A serial run is a one-rank run of the same code: `SingleRank` stands in for an MPI
communicator with one rank, so a serial run never loads MPI (and never opens a socket).

Ownership.  Rank r owns cells [x_start, x_start + nx_local) and, for face fields normal to x,
faces [x_start, x_start + nx_local) too: its upper face is the upper neighbour's first face
and is refreshed from there by every halo exchange (the last rank owns the domain's last
face).  Halos are exchanged on the padded arrays (fluid/grid.py): the GHOST_LAYERS planes below
the slab come from the lower neighbour's last interior planes, the GHOST_LAYERS + 1 planes
from the slab's upper face up come from the upper neighbour's first planes.  Padded x-planes
are contiguous in memory (x is the slowest index), so each message is one plain buffer.
"""
import contextlib
import os
import time

import numpy as np

from .grid import GHOST_LAYERS, MacGrid


def import_mpi():
    """mpi4py's MPI, initialised so that the ranks do not listen on the network: OpenMPI's TCP
    transport otherwise opens a listening socket on all interfaces in every rank (measured with
    `ss -ltnp`).  On one machine shared memory does the work (btl self,vader); a run across nodes
    sets OMPI_MCA_btl itself (e.g. to self,vader,tcp with btl_tcp_if_include naming its cluster
    network), and that setting is kept."""
    os.environ.setdefault("OMPI_MCA_btl", "self,vader")
    from mpi4py import MPI
    return MPI


# How MPI launchers tell a process that it is one of several: the variable that holds the rank
# count, per launcher.  A process none of these (nor _LAUNCHER_HINTS) marks is a serial run.
_LAUNCHER_SIZES = {
    "OMPI_COMM_WORLD_SIZE": "Open MPI's mpirun",
    "PMI_SIZE": "a PMI launcher (MPICH or Intel MPI mpiexec, srun --mpi=pmi2)",
    "MV2_COMM_WORLD_SIZE": "MVAPICH2's mpirun",
}
# Prefixes of variables that launchers set without a rank count this code can read (PMIx, Cray's
# PALS and ALPS, MPICH's Hydra): under them only MPI itself can say how many ranks there are.
_LAUNCHER_HINTS = ("PMIX_RANK", "PMI_RANK", "OMPI_COMM_WORLD_RANK", "HYDRA_", "PALS_RANKID", "ALPS_APP_PE",
                   "MPI_LOCALNRANKS")


class LauncherError(RuntimeError):
    """The process was started by a launcher whose ranks MPI does not see as one world: running on
    would make independent serial copies that overwrite each other's output."""


def launched_ranks():
    """(rank, size) of this process: (0, 1) without a launcher, and then MPI is never loaded (a
    serial run opens no socket); under a launcher, MPI's own COMM_WORLD (mpi4py).

    Raises LauncherError when a launcher announced N > 1 ranks and MPI sees another count (the
    launcher belongs to another MPI library than mpi4py's), or when an unidentified launcher
    started the process and MPI sees a single rank."""
    sizes = {name: os.environ[name] for name in _LAUNCHER_SIZES if name in os.environ}
    hints = sorted(name for name in os.environ if name.startswith(_LAUNCHER_HINTS))
    if not sizes and not hints:
        return 0, 1
    mpi = import_mpi()
    rank, size = mpi.COMM_WORLD.Get_rank(), mpi.COMM_WORLD.Get_size()
    library = mpi.Get_library_version().splitlines()[0].strip()
    for name, announced in sizes.items():
        if announced.strip() != str(size):
            raise LauncherError(f"{_LAUNCHER_SIZES[name]} started this process as one of {name}={announced} ranks, "
                                f"but MPI ({library}) sees {size}: start the case with the mpirun of the MPI "
                                f"that mpi4py was built with")
    if not sizes and size == 1:
        raise LauncherError(f"an MPI launcher this code cannot identify started this process ({', '.join(hints)} "
                            f"set), and MPI ({library}) sees one rank: the processes would run as serial "
                            f"copies; start the case with the mpirun of the MPI that mpi4py was built with, or "
                            f"without a launcher for a serial run")
    return rank, size


class SingleRank:
    """The subset of an mpi4py communicator the project uses, for one rank."""
    rank = 0
    size = 1

    def allreduce(self, value, op=None):
        return value

    def allgather(self, value):
        return [value]

    def bcast(self, value, root=0):
        return value

    def gather(self, value, root=0):
        return [value]

    def Barrier(self):
        pass


def world():
    """COMM_WORLD under a launcher (launched_ranks), else a SingleRank."""
    _, size = launched_ranks()
    return import_mpi().COMM_WORLD if size > 1 else SingleRank()


def _op(comm, name):
    """The MPI reduction operation `name` ('SUM', 'MAX', 'MIN'), None for a SingleRank."""
    return None if isinstance(comm, SingleRank) else getattr(import_mpi(), name)


def wait_asleep(comm, poll_s=0.0005):
    """A barrier that sleeps while it waits: OpenMPI's blocking calls spin on a core, which the
    ranks that wait for the DEM (on rank 0) would take from it.  poll_s: the sleep between tests
    (a wake-up costs a few microseconds)."""
    if comm.size == 1:
        return
    request = comm.Ibarrier()
    while not request.Test():
        time.sleep(poll_s)


def slab_starts(nx, n_ranks):
    """First x-cell of each rank's slab (n_ranks + 1 entries, the last is nx).

    The cuts are put on multiples of the largest power of two that keeps every slab within 10 %
    (and one cell) of nx / n_ranks: the pressure multigrid halves x on every level, and a slab
    that starts on a multiple of 2^k keeps k coarse levels distributed before they are gathered
    (fluid/pressure.py)."""
    if n_ranks < 1:
        raise ValueError(f"the rank count must be >= 1 (got {n_ranks})")
    if n_ranks == 1:
        return (0, nx)
    if nx < n_ranks * (GHOST_LAYERS + 1):
        raise ValueError(f"{nx} x-cells cannot be cut into {n_ranks} slabs of at least "
                         f"{GHOST_LAYERS + 1} cells: run on at most {nx // (GHOST_LAYERS + 1)} ranks")
    ideal = nx / n_ranks
    best = None
    multiple = 1
    while multiple <= nx:
        starts = [0] + [int(round(r * ideal / multiple)) * multiple for r in range(1, n_ranks)] + [nx]
        sizes = np.diff(starts)
        if np.all(sizes >= GHOST_LAYERS + 1) and sizes.max() <= max(1.1 * ideal, ideal + 1):
            best = starts
        multiple *= 2
    if best is None:  # the plain split is always admissible
        best = [int(round(r * ideal)) for r in range(n_ranks)] + [nx]
    return tuple(best)


class SlabDecomposition:
    """The global MacGrid cut along x into one slab per rank of `comm`.

    `block` is this rank's own MacGrid (its origin moved to the slab's first cell); the fluid
    solver works on it as if it were the whole grid, with the halo exchange below at the cuts.
    `periodic_x`: the x-direction wraps (rank 0's lower neighbour is the last rank)."""

    def __init__(self, global_grid, comm=None, periodic_x=False):
        self.comm = SingleRank() if comm is None else comm
        self.global_grid = global_grid
        self.rank, self.size = self.comm.rank, self.comm.size
        self.starts = slab_starts(global_grid.shape[0], self.size)
        self.x_start = self.starts[self.rank]
        self.nx_local = self.starts[self.rank + 1] - self.x_start
        nx, ny, nz = global_grid.shape
        origin = list(global_grid.origin_m)
        origin[0] += self.x_start * global_grid.spacing_m[0]
        self.block = MacGrid(tuple(origin), global_grid.spacing_m, (self.nx_local, ny, nz))
        self.periodic_x = bool(periodic_x)
        last = self.size - 1
        if self.size == 1:
            self.lower, self.upper = None, None
        else:
            self.lower = self.rank - 1 if self.rank > 0 else (last if periodic_x else None)
            self.upper = self.rank + 1 if self.rank < last else (0 if periodic_x else None)
        # The faces of the domain this slab holds (the others are cuts between ranks).
        self.has_lower_boundary = self.rank == 0
        self.has_upper_boundary = self.rank == last
        self.communication_s = 0.0  # wall time in exchanges and reductions (waits for slower ranks included)
        self.halo_bytes_sent = 0    # by this rank, in halo exchanges of the solver's fields and the pressure levels
        self.halo_messages_sent = 0
        self.reductions = 0         # global sums, maxima and gathers of small objects

    @contextlib.contextmanager
    def timed(self, reduction=False):
        """Count the enclosed communication in `communication_s` (and in `reductions`)."""
        self.reductions += reduction
        start = time.perf_counter()
        try:
            yield
        finally:
            self.communication_s += time.perf_counter() - start

    # --- halo exchange ----------------------------------------------------------------------
    def exchange_halo(self, q):
        """Fill the x-halo planes of padded array q (x first) from the neighbouring slabs (at the
        domain's ends only where x is periodic across ranks).  Collective over the ranks."""
        if self.size == 1:
            return q
        if not q.flags.c_contiguous:
            raise ValueError("halo exchange needs C-contiguous padded arrays")
        with self.timed():
            self._exchange_halo(q)
        return q

    def _exchange_halo(self, q):
        g, n = GHOST_LAYERS, self.nx_local
        mpi = import_mpi()
        null = mpi.PROC_NULL
        lower = null if self.lower is None else self.lower
        upper = null if self.upper is None else self.upper
        # Upward: my last g interior planes become the upper neighbour's lower ghosts.
        self.halo_bytes_sent += (q[:g].nbytes if self.upper is not None else 0) + \
            (q[g + n:].nbytes if self.lower is not None else 0)
        self.halo_messages_sent += (self.upper is not None) + (self.lower is not None)
        received = np.empty_like(q[:g])
        self.comm.Sendrecv(np.ascontiguousarray(q[n:n + g]), dest=upper, sendtag=1,
                           recvbuf=received, source=lower, recvtag=1)
        if self.lower is not None:
            q[:g] = received
        # Downward: my first g + 1 planes (from my lower face up) become the lower neighbour's
        # upper face and ghosts.
        received = np.empty_like(q[g + n:])
        self.comm.Sendrecv(np.ascontiguousarray(q[g:2 * g + 1]), dest=lower, sendtag=2,
                           recvbuf=received, source=upper, recvtag=2)
        if self.upper is not None:
            q[g + n:] = received

    # --- reductions -------------------------------------------------------------------------
    def sum(self, value):
        with self.timed(reduction=True):
            return self.comm.allreduce(value, op=_op(self.comm, "SUM"))

    def max(self, value):
        with self.timed(reduction=True):
            return self.comm.allreduce(value, op=_op(self.comm, "MAX"))

    def allgather(self, value):
        """A small Python object from every rank, on every rank."""
        with self.timed(reduction=True):
            return self.comm.allgather(value)

    def sum_array(self, array):
        """Element-wise sum of a numpy array over the ranks (a copy on every rank)."""
        array = np.ascontiguousarray(array, dtype=float)
        if self.size == 1:
            return array.copy()
        out = np.empty_like(array)
        with self.timed(reduction=True):
            self.comm.Allreduce(array, out, op=import_mpi().SUM)
        return out

    def global_cell(self, local_cell):
        """Index of a cell (or face) of this slab in the global grid."""
        return (int(local_cell[0]) + self.x_start,) + tuple(int(i) for i in local_cell[1:])

    def first_problem(self, message):
        """Collective: the message of the lowest rank that has one (None where no rank has), so that
        every rank raises the same error together instead of leaving the others waiting."""
        messages = self.allgather(message)
        return next((m for m in messages if m is not None), None)

    # --- gathering and scattering whole fields ---------------------------------------------
    def gather_x(self, local, x_axis=0, extra_last=0, root=0):
        """The global array from every rank's slab of it, on `root` (None elsewhere).  `x_axis`:
        the axis along x; `extra_last`: entries beyond the cells the last rank adds (1 for a field
        on x-faces, whose last face only the last rank owns).  Collective."""
        local = np.moveaxis(np.asarray(local, dtype=float), x_axis, 0)
        own = local[:self.nx_local + (extra_last if self.has_upper_boundary else 0)]
        if self.size == 1:
            return np.moveaxis(own.copy(), 0, x_axis)
        pieces = self.comm.gather(np.ascontiguousarray(own), root=root)
        if self.rank != root:
            return None
        return np.moveaxis(np.concatenate(pieces, axis=0), 0, x_axis)

    def gather_padded(self, local, root=0):
        """A padded global array (fluid/grid.py layout) from the slabs' padded arrays, ghosts of the
        domain's ends included, on `root` (None elsewhere).  Collective."""
        g, n = GHOST_LAYERS, self.nx_local
        lower = g if self.has_lower_boundary else 0
        own = local[g - lower:g + n + (g + 1 if self.has_upper_boundary else 0)]
        if self.size == 1:
            return np.array(own)
        pieces = self.comm.gather(np.ascontiguousarray(own), root=root)
        return None if self.rank != root else np.concatenate(pieces, axis=0)

    def scatter_padded(self, global_padded, root=0):
        """This rank's padded slab of a padded global array given on `root` (ignored elsewhere):
        the slab with its halos, exactly as the halo exchange would fill them.  Collective."""
        g = GHOST_LAYERS
        if self.size == 1:
            return np.array(global_padded, dtype=float)
        if self.rank == root:
            global_padded = np.ascontiguousarray(global_padded, dtype=float)
            for rank in range(self.size):
                start, stop = self.starts[rank], self.starts[rank + 1] + 2 * g + 1
                piece = global_padded[start:stop]
                if rank == root:
                    mine = piece.copy()
                else:
                    self.comm.send(piece.shape[1:], dest=rank, tag=3)
                    self.comm.Send(np.ascontiguousarray(piece), dest=rank, tag=4)
            return mine
        tail = self.comm.recv(source=root, tag=3)
        mine = np.empty((self.nx_local + 2 * g + 1,) + tuple(tail))
        self.comm.Recv(mine, source=root, tag=4)
        return mine

    def scatter_x(self, global_array, x_axis=0, extra_last=0, root=0):
        """This rank's part of an unpadded global array given on `root`: its cells along x_axis (and
        the upper face, extra_last = 1, for a field on x-faces).  Collective."""
        if self.size == 1:
            return np.array(global_array, dtype=float)
        shape_info = None
        if self.rank == root:
            global_array = np.moveaxis(np.asarray(global_array, dtype=float), x_axis, 0)
            shape_info = global_array.shape[1:]
        shape_info = self.comm.bcast(shape_info, root=root)
        if self.rank == root:
            for rank in range(self.size):
                piece = np.ascontiguousarray(global_array[self.starts[rank]:self.starts[rank + 1] + extra_last])
                if rank == root:
                    mine = piece.copy()
                else:
                    self.comm.Send(piece, dest=rank, tag=5)
        else:
            mine = np.empty((self.nx_local + extra_last,) + tuple(shape_info))
            self.comm.Recv(mine, source=root, tag=5)
        return np.moveaxis(mine, 0, x_axis)

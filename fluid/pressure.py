"""Variable-density pressure Poisson solver: conjugate gradients preconditioned by one
geometric multigrid V-cycle (MG-PCG).

The projection step needs, on cell centres,

    div(beta grad p) = rhs,        beta = 1/rho on the faces,

discretised with the standard 7-point finite-volume stencil

    sum_axes [ beta_{f+} (p_{c+1} - p_c) - beta_{f-} (p_c - p_{c-1}) ] / h_axis^2 = rhs_c
    (an open face, p = 0 on it, has p_nb - p_c = -p_c over h/2 instead of h).

With rho = 2650 : 1000 : 1.2 (solid, water, air) beta jumps by ~800x across the free
surface within one cell. Plain multigrid with geometric coarsening loses its grid-independent
rate at such jumps; used as the preconditioner of conjugate gradients it keeps a small,
grid-independent iteration count (the MG-PCG of Tatebe 1993 and of Kershaw-type
variable-coefficient solvers, e.g. Sussman et al. 1999, J. Comput. Phys. 148, 81).

Choices and why:
* The solved matrix is K = -V A (V the cell volume: the stencil in flux form, face weights
  beta A_f / d_f), which is symmetric positive (semi-)definite, so CG applies. Boundary
  conditions enter only through face weights and ghosts (see ``_pressure_kernels``):
  wall -> zero weight, open -> p = 0 on the face, periodic -> wrapped ghosts.
* Coarse levels pair the cells of every axis that is at least 4 cells long and not
  already much coarser than the finest axis (semi-coarsening keeps coarse cells
  near-isotropic, which the point smoother needs); an odd axis ends in a block of three,
  so any grid coarsens. Coarse cells then differ in width, which the flux-form weights
  (face area over centre distance) take as they come. Coarsening stops at <= 1000 cells,
  solved exactly by a sparse LU factorisation. So 96 x 40 x 24 goes 48x20x12, 24x10x6,
  12x5x3 (a direct solve of 180 unknowns), and 97 x 41 x 23 goes 48x20x11, 24x10x5, 12x5x2.
* Coarse face coefficients: the coarse face's beta is the arithmetic mean of the fine faces
  that make it up, with the coarse area and centre distance. With the piecewise-constant
  transfers below, when all axes are paired, this is the Galerkin operator P^T K P scaled
  by 1/2: the over-correction that aggregation multigrid needs for its coarse correction
  to have the right size on smooth errors (Braess 1995, Computing 55, 379). Measured on a
  wavy water/air surface (ratio 833, 2 sweeps on every level): 7, 9, 10, 10 PCG iterations
  at 16^3 .. 128^3, where a series/parallel average (harmonic along the normal over the
  three fine faces of the coarse link, arithmetic across) gave 12, 25, 32 at 16^3 .. 64^3:
  it makes links that touch the surface water-like. With 4 sweeps on the coarse levels
  (the default) the counts are 7, 8, 8, 8.
* Transfers: piecewise-constant prolongation P and its adjoint P^T (block sum) as
  restriction, so the coarse correction P K_c^-1 P^T is symmetric.
* Smoother: red-black Gauss-Seidel, pre-smoothing red then black, post-smoothing black then
  red, so the V-cycle is a symmetric positive definite operator, as CG requires.
* Precision: the V-cycle runs in float32 on every level but the coarsest (float64, its LU),
  the CG in float64 (residual, operator, iterates).  The preconditioner then differs from a
  float64 V-cycle by rounding (~1e-7 relative), which CG absorbs: on the wavy surface at 128^3
  the iteration count (8) and the final residual are unchanged and p agrees to 7e-14.
* Smoother storage: each level keeps f, the face weights and the diagonal padded per x-plane
  like p_pad (``plane_layout``), so that a colour pass sums every cell of a plane in two loops
  LLVM vectorises and then writes back its colour; bit for bit the one-cell formula.  The CG's
  vectors are padded like p, so that its updates and dot products are flat loops (the solve's
  time: bench/README.md).
* Set-up per beta field: face weights and the coarse betas in one numba pass each
  (``face_weights``, ``coarsen_faces``).
* All-wall/periodic domains: K is singular with the constants as null space; the mean is
  projected out of rhs, of every preconditioned residual and of the result, and the
  coarsest LU grounds one unknown.

Use (one solver per grid, reused every step; p_initial = last step's pressure):

    solver = PressureSolver((nx, ny, nz), (dx, dy, dz), boundary)
    p, info = solver.solve(div_u_star / dt, 1/rho_x, 1/rho_y, 1/rho_z, p_initial=p)
    gx, gy, gz = solver.face_gradient(p)      # u = u* - dt * beta * g on each face
"""

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from fluid import _pressure_kernels as kernels
from fluid._step_kernels import all_finite, kernels as step_kernels
from fluid.parallel import import_mpi

_SIDES = ("x-", "x+", "y-", "y+", "z-", "z+")
_KINDS = ("wall", "periodic", "open")
# Levels at or below this many cells are solved directly (sparse LU of a few hundred to a
# thousand unknowns costs less than one fine-level sweep).
_DIRECT_SOLVE_CELLS = 1000
# Levels with fewer cells than this run the serial kernels even when parallel=True.
_MIN_THREADED_CELLS = 32**3
# An axis is coarsened only while its spacing is at most this times the smallest spacing.
_MAX_COARSE_ASPECT = 1.5
# Under a cut into slabs, levels of at most this many cells are gathered whole onto every rank:
# smoothing them in place would cost a halo exchange per colour pass for a few cells per rank.
_GATHER_CELLS = 16**3
# The V-cycle (the preconditioner) smooths in single precision: a preconditioner only needs to
# approximate K^-1, and float32 halves the bytes its passes move.  The CG's residual, operator
# and iterates stay float64, so the solution meets rel_tol as before (iteration counts
# unchanged, measured), and the coarsest level, solved directly, stays float64: a grid that is
# its own coarsest level is solved exactly in one iteration.
_CYCLE_DTYPE = np.float32


class PressureNotConverged(RuntimeError):
    """The MG-PCG iteration did not reach the relative tolerance in the allowed iterations."""

    def __init__(self, relative_residual, iterations, rel_tol):
        self.relative_residual = relative_residual
        self.iterations = iterations
        self.rel_tol = rel_tol
        super().__init__(
            f"pressure solve did not converge: relative residual {relative_residual:.3e} "
            f"after {iterations} iterations (the max_iterations limit), tolerance rel_tol={rel_tol:.3e}"
        )


@dataclass(frozen=True)
class PressureSolveInfo:
    iterations: int
    relative_residual: float


class _GhostFiller:
    """Fills the one-cell ghost layer of a padded block.

    Non-periodic ghosts at the domain's faces stay zero: a wall face has zero weight and an
    open face (p = 0 on the face) reads a zero ghost through a weight over the half-cell
    distance, so only periodic axes need copying.  A block that is one rank's slab of a level
    (``halo`` given) gets its x-ghosts from the neighbouring slabs instead: one plane each way.
    """

    def __init__(self, periodic_axes, halo=None):
        self.periodic_axes = tuple(a for a in periodic_axes if not (a == 0 and halo is not None))
        self.halo = halo  # (decomposition, lower rank or None, upper rank or None)

    @property
    def static(self):
        """True when fill() changes nothing (no periodic axis): the smoother may then run
        its colour passes as one pipelined pass.  A halo-exchanging filler must say False."""
        return not self.periodic_axes and self.halo is None

    def fill(self, p_pad):
        if self.halo is not None:
            decomposition, lower, upper = self.halo
            with decomposition.timed():
                _exchange_planes(p_pad, decomposition.comm, lower, upper)
            decomposition.halo_bytes_sent += p_pad[0].nbytes * ((lower is not None) + (upper is not None))
            decomposition.halo_messages_sent += (lower is not None) + (upper is not None)
        for axis in self.periodic_axes:
            p = np.moveaxis(p_pad, axis, 0)
            p[0] = p[-2]
            p[-1] = p[1]


def _exchange_planes(p_pad, comm, lower, upper):
    """One-plane halo exchange along x between neighbouring slabs of a level."""
    null = import_mpi().PROC_NULL
    received = np.empty_like(p_pad[0])
    comm.Sendrecv(np.ascontiguousarray(p_pad[-2]), dest=null if upper is None else upper, sendtag=11,
                  recvbuf=received, source=null if lower is None else lower, recvtag=11)
    if lower is not None:
        p_pad[0] = received
    received = np.empty_like(p_pad[-1])
    comm.Sendrecv(np.ascontiguousarray(p_pad[1]), dest=null if lower is None else lower, sendtag=12,
                  recvbuf=received, source=null if upper is None else upper, recvtag=12)
    if upper is not None:
        p_pad[-1] = received


def _pair_blocks(n):
    """Coarse index of each of n fine cells when an axis is coarsened: pairs, with the last
    block a triple when n is odd (so any n >= 2 coarsens, to n // 2 cells)."""
    return np.minimum(np.arange(n) // 2, n // 2 - 1)


def _centre_distances(widths, minus, plus):
    """Distance between the centres each face of an axis joins (n + 1 faces): half a cell at
    a wall or open face, across the wrap on a periodic axis."""
    n = len(widths)
    distance = np.empty(n + 1)
    distance[1:n] = 0.5 * (widths[1:] + widths[:-1])
    if minus == "periodic":
        distance[0] = distance[n] = 0.5 * (widths[0] + widths[-1])
    else:
        distance[0] = 0.5 * widths[0]
        distance[n] = 0.5 * widths[-1]
    return distance


class _Level:
    """One multigrid level, or one rank's slab of it: its grid (cell widths per axis: uniform
    on the finest level, non-uniform below where an odd axis was coarsened), face weights and
    work arrays.

    ``widths_m`` are the whole level's; ``x_range`` = (first, end) the x-cells this block
    holds (the whole axis unless the level is cut into slabs, then ``halo`` is given)."""

    def __init__(self, widths_m, side_kinds, x_range=None, halo=None, dtype=np.float64):
        self.dtype = dtype  # of p_pad, f and the weights
        full = tuple(np.asarray(w, dtype=np.float64) for w in widths_m)
        self.global_shape = tuple(len(w) for w in full)
        self.x_range = (0, self.global_shape[0]) if x_range is None else tuple(x_range)
        first, end = self.x_range
        self.widths_m = (full[0][first:end],) + full[1:]
        self.shape = tuple(len(w) for w in self.widths_m)
        self.side_kinds = side_kinds  # ((minus, plus) per axis) of the whole domain
        self._x_distance = _centre_distances(full[0], *side_kinds[0])[first:end + 1]
        self.holds_x_minus = first == 0
        self.holds_x_plus = end == self.global_shape[0]
        periodic = [a for a in range(3) if side_kinds[a][0] == "periodic"]
        self.ghosts = _GhostFiller(periodic, halo)
        nx, ny, nz = self.shape
        self.p_pad = np.zeros((nx + 2, ny + 2, nz + 2), dtype=dtype)
        # f, the face weights and the diagonal in the smoother's plane layout
        # (_pressure_kernels.plane_layout); `f` and `weights` are the plain arrays, as views.
        self.f_plane = np.zeros((nx, ny + 2, nz + 2), dtype=dtype)
        self.f = self.f_plane[:, 1:-1, 1:-1]
        self.weight_planes = kernels.weight_planes_of_shape(self.shape, dtype)
        self.weights = kernels.plain_weights(self.weight_planes)  # of the V-cycle
        self.diagonal = np.ones((nx, ny + 2, nz + 2), dtype=dtype)
        self.exact_weights = None  # float64, of the CG's operator (finest level only; and its planes)
        self.exact_weight_planes = None
        self.blocks = None  # fine-to-coarse index map per axis (this block's), set by the hierarchy
        self.coarsened = None  # which axes the next level coarsens
        self.start_x = None  # first fine x-plane of each coarse x-plane, and nx at the end
        self.lu = None
        self.kernels = None  # serial or threaded build, chosen by the solver

    @property
    def colour_shift(self):
        """Red-black colours follow the global cell index (i + j + k) % 2."""
        return self.x_range[0] % 2

    def set_beta(self, betas, keep_exact=False):
        """Face weights w_f = beta_f A_f / d_f: A_f the face area, d_f the distance between
        the centres it joins (half the cell width at an open face); wall faces 0.  Computed in
        float64 and kept in _CYCLE_DTYPE for the V-cycle; `keep_exact` also keeps the float64
        ones (the CG's operator)."""
        self.betas = betas
        if keep_exact and self.exact_weights is None:
            if self.dtype == np.float64:
                self.exact_weight_planes, self.exact_weights = self.weight_planes, self.weights
            else:
                self.exact_weight_planes = kernels.weight_planes_of_shape(self.shape, np.float64)
                self.exact_weights = kernels.plain_weights(self.exact_weight_planes)
        for axis in range(3):
            minus, plus = self.side_kinds[axis]
            if axis == 0:
                distance = self._x_distance
                wall_minus = minus == "wall" and self.holds_x_minus
                wall_plus = plus == "wall" and self.holds_x_plus
            else:
                distance = _centre_distances(self.widths_m[axis], minus, plus)
                wall_minus, wall_plus = minus == "wall", plus == "wall"
            factors = list(self.widths_m)  # the face area's two widths ...
            factors[axis] = 1.0 / distance  # ... and 1/d_f, zero at walls
            if wall_minus:
                factors[axis][0] = 0.0
            if wall_plus:
                factors[axis][-1] = 0.0
            if keep_exact:
                self.kernels.face_weights(betas[axis], *factors, self.exact_weights[axis])
                if self.exact_weights is not self.weights:
                    self.weights[axis][...] = self.exact_weights[axis]
            else:
                self.kernels.face_weights(betas[axis], *factors, self.weights[axis])
        self.kernels.diagonal(*self.weight_planes, self.diagonal)


def _coarsen_beta(beta, axis, blocks, kernel_set):
    """Coarse face beta for the faces normal to ``axis``: the arithmetic mean of the
    (equal-area) fine faces that make up the coarse face. ``blocks[a]`` maps fine to coarse
    indices along axis a, or is None where a is not coarsened. ``beta`` has length n+1
    along ``axis``; on a periodic axis coarse entries 0 and n come from fine entries 0 and
    n, which are equal."""
    maps, scales = [], []
    for a in range(3):
        n = beta.shape[a]
        if blocks[a] is None:  # kept: coarse index = fine index
            block, scale = np.arange(n), np.ones(n)
        else:
            starts = np.flatnonzero(np.diff(blocks[a], prepend=-1))
            if a == axis:  # the faces at block boundaries, and the last face
                kept = np.append(starts, n - 1)
                block = np.full(n, -1)
                block[kept] = np.arange(kept.size)
                scale = np.ones(kept.size)
            else:  # the mean over each block's faces
                block = np.asarray(blocks[a])
                scale = 1.0 / np.diff(np.append(starts, n))
        if a == 0:  # x as ranges of fine indices per coarse index (blocks are contiguous)
            fine = np.flatnonzero(block >= 0)
            last_of_block = np.append(np.flatnonzero(np.diff(block[fine])), fine.size - 1)
            x_end = fine[last_of_block] + 1
            x_first = fine[np.append(0, last_of_block[:-1] + 1)]
        maps.append(np.ascontiguousarray(block, dtype=np.int64))
        scales.append(scale)
    coarse = np.empty((x_first.size, scales[1].size, scales[2].size))
    kernel_set.coarsen_faces(beta, x_first, x_end, maps[1], maps[2], *scales, coarse)
    return coarse


def _assemble_matrix(level):
    """Sparse K on a level (for the coarsest, direct solve)."""
    nx, ny, nz = level.shape
    index = np.arange(nx * ny * nz).reshape(level.shape)
    rows, cols, vals = [], [], []
    diagonal = np.zeros(level.shape)
    for axis in range(3):
        w = level.weights[axis]
        w_minus = np.take(w, range(0, level.shape[axis]), axis=axis)
        w_plus = np.take(w, range(1, level.shape[axis] + 1), axis=axis)
        diagonal += w_minus + w_plus
        # Off-diagonal couplings through the "plus" face of each cell.
        n = level.shape[axis]
        if level.side_kinds[axis][0] == "periodic":
            neighbour = np.roll(index, -1, axis=axis)
            coupling = w_plus
            own = index
        else:
            neighbour = np.take(index, range(1, n), axis=axis)
            own = np.take(index, range(0, n - 1), axis=axis)
            coupling = np.take(w, range(1, n), axis=axis)
        rows += [own.ravel(), neighbour.ravel()]
        cols += [neighbour.ravel(), own.ravel()]
        vals += [-coupling.ravel(), -coupling.ravel()]
    rows.append(index.ravel())
    cols.append(index.ravel())
    vals.append(diagonal.ravel())
    size = nx * ny * nz
    return scipy.sparse.coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size)
    ).tocsc()


def multigrid_plan(shape, spacing_m):
    """The coarsening of a whole grid: (cell widths per axis of every level, finest first;
    (blocks, coarsened) from each level to the next).  Each axis at least 4 cells long and not
    already much coarser than the finest is paired (module doc); the coarsest level has at most
    _DIRECT_SOLVE_CELLS cells or no axis left to coarsen."""
    widths = [[np.full(n, h) for n, h in zip(shape, spacing_m)]]
    plans = []
    while True:
        level_widths = widths[-1]
        level_shape = tuple(len(w) for w in level_widths)
        if np.prod(level_shape) <= _DIRECT_SOLVE_CELLS:
            break
        spacing = [float(w.mean()) for w in level_widths]
        coarsened = [n >= 4 and h <= _MAX_COARSE_ASPECT * min(spacing) for n, h in zip(level_shape, spacing)]
        if not any(coarsened):
            break
        blocks = [_pair_blocks(n) if c else np.arange(n) for n, c in zip(level_shape, coarsened)]
        plans.append((blocks, coarsened))
        widths.append([np.bincount(b, weights=w) for b, w in zip(blocks, level_widths)])
    return widths, plans


def cut_level_starts(widths, plans, slab_starts):
    """The slab starts on every level that stays cut over the ranks, finest first, plus those of the
    first whole level's pieces (so n_cut = len - 1 levels stay cut).  A level stays cut while it has
    more than _GATHER_CELLS cells and its restriction maps every slab onto whole coarse blocks."""
    cut_starts = [list(slab_starts)]
    while len(cut_starts) < len(widths):
        depth = len(cut_starts) - 1
        if np.prod([len(w) for w in widths[depth]]) <= _GATHER_CELLS:
            break
        block_x = plans[depth][0][0]
        first = cut_starts[depth][:-1]
        if any(s > 0 and block_x[s] == block_x[s - 1] for s in first):
            break  # a coarse block would straddle two slabs
        cut_starts.append([int(block_x[s]) for s in first] + [len(widths[depth + 1][0])])
    return cut_starts


class PressureSolver:
    """MG-PCG solver for div(beta grad p) = rhs on a cell-centred block.

    shape (nx, ny, nz); spacing_m (dx, dy, dz); boundary maps each of 'x-', 'x+', 'y-',
    'y+', 'z-', 'z+' to 'wall' (zero normal gradient), 'open' (p = 0 on the face) or
    'periodic' (both sides of an axis).

    ``smoothing_sweeps`` red-black sweeps are made before and after each coarse correction
    on the finest level, ``coarse_smoothing_sweeps`` on the coarser ones (cheap there:
    measured on the three-phase field, 2 and 4 take 8 iterations where 2 and 2 take 10,
    ~10% less time per solve). ``parallel`` runs the kernels of the larger levels on numba
    threads (``numba.set_num_threads`` sets how many). numba's OpenMP threads spin while
    idle: on a machine whose cores are shared, set OMP_WAIT_POLICY=PASSIVE before numba
    starts its threads (spinning threads that wait for a core slow every kernel's join).

    A solver is built once per grid and reused every time step: ``solve`` takes the new
    beta field each call and rebuilds the coarse coefficients (a few percent of a solve).
    """

    def __init__(
        self,
        shape,
        spacing_m,
        boundary,
        *,
        rel_tol=1e-8,
        max_iterations=200,
        smoothing_sweeps=2,
        coarse_smoothing_sweeps=4,
        parallel=False,
        decomposition=None,
    ):
        self.global_shape = _check_shape(shape)
        self.spacing_m = _check_spacing(spacing_m)
        self.side_kinds = _check_boundary(boundary)
        if not (isinstance(rel_tol, (float, int)) and 0.0 < rel_tol < 1.0):
            raise ValueError(f"rel_tol must be a number in (0, 1), got {rel_tol!r}")
        if not (isinstance(max_iterations, (int, np.integer)) and max_iterations >= 1):
            raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")
        sweep_counts = (("smoothing_sweeps", smoothing_sweeps), ("coarse_smoothing_sweeps", coarse_smoothing_sweeps))
        for name, value in sweep_counts:
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if decomposition is not None and decomposition.global_grid.shape != self.global_shape:
            raise ValueError(f"the decomposition is of a {decomposition.global_grid.shape} grid, "
                             f"not of shape {self.global_shape}")
        self.decomposition = decomposition
        self.comm = None if decomposition is None or decomposition.size == 1 else decomposition.comm
        self.rel_tol = float(rel_tol)
        self.max_iterations = int(max_iterations)
        self.smoothing_sweeps = int(smoothing_sweeps)
        self.coarse_smoothing_sweeps = int(coarse_smoothing_sweeps)
        self.singular = all(kind != "open" for pair in self.side_kinds for kind in pair)
        self.gathered_bytes = 0  # received by this rank in gathers of whole levels
        self.levels = self._build_hierarchy()
        self.shape = self.levels[0].shape  # this rank's block
        self.n_cells_global = int(np.prod(self.global_shape))
        for level in self.levels + [c for c in self._cycle_levels if c not in self.levels]:
            # Threads only where a kernel call has enough work to pay for the fork/join
            # (~10 us); a pass over a 16^3 level takes about as long.
            threaded = parallel and np.prod(level.shape) >= _MIN_THREADED_CELLS
            level.kernels = kernels.PARALLEL if threaded else kernels.SERIAL
        self.kernels = self.levels[0].kernels  # for the CG's fine-grid vector operations
        # The CG's vectors, padded like p (their kernels run over whole padded arrays: r and K d
        # stay 0 on the ghosts).
        padded = tuple(n + 2 for n in self.shape)
        self._d_pad, self._kd_pad, self._r_pad, self._x_pad = (np.zeros(padded) for _ in range(4))

    def _build_hierarchy(self):
        """The levels, finest first.  The coarsening is decided on the whole grid, the same for
        every rank count.  Under a cut into slabs (fluid/parallel.py) the levels stay cut while
        every slab boundary falls between two coarse blocks; from the first level where one does
        not (or that has at most _GATHER_CELLS cells, or is the coarsest) every rank holds the
        whole level, gathered once per V-cycle, and works it alone: the same arithmetic as one
        rank, so the iteration count does not depend on the rank count."""
        widths, plans = multigrid_plan(self.global_shape, self.spacing_m)
        n_levels = len(widths)
        dtypes = [_CYCLE_DTYPE] * (n_levels - 1) + [np.float64]  # the coarsest is solved directly
        if self.comm is None:
            self.n_cut_levels = n_levels  # one rank: nothing is ever gathered
            levels = [_Level(w, self.side_kinds, dtype=d) for w, d in zip(widths, dtypes)]
            for level, (blocks, coarsened) in zip(levels, plans):
                self._set_plan(level, blocks, coarsened)
            self._cycle_levels = levels
            return levels
        rank, decomposition = self.comm.rank, self.decomposition
        halo = (decomposition, decomposition.lower, decomposition.upper)
        cut_starts = cut_level_starts(widths, plans, decomposition.starts)
        # Levels 0 .. n_cut - 1 stay cut; the restriction from the last of them makes this rank's
        # piece of level n_cut, which is then gathered.  With n_cut = 0 the V-cycle runs whole from
        # the finest level (the CG's vectors stay cut).
        n_cut = len(cut_starts) - 1
        self.n_cut_levels = n_cut
        levels, cycle = [], []
        for depth in range(n_levels):
            if depth < max(n_cut, 1):
                starts = cut_starts[depth]
                level = _Level(widths[depth], self.side_kinds, (starts[rank], starts[rank + 1]), halo, dtypes[depth])
                levels.append(level)
                if depth < n_cut:
                    cycle.append(level)
            if depth >= n_cut:
                cycle.append(_Level(widths[depth], self.side_kinds, dtype=dtypes[depth]))
                if depth > 0:
                    levels.append(cycle[-1])
        for level, (blocks, coarsened) in zip(cycle, plans):
            self._set_plan(level, blocks, coarsened)
        self._cycle_levels = cycle
        starts = cut_starts[n_cut]
        piece_shape = (starts[rank + 1] - starts[rank],) + tuple(len(w) for w in widths[n_cut][1:])
        self._gathered_piece = (starts[rank], starts[rank + 1], np.zeros(piece_shape, dtype=dtypes[n_cut]))
        return levels

    @staticmethod
    def _set_plan(level, blocks, coarsened):
        """The fine-to-coarse maps of `level`'s own cells (x renumbered from its first cell)."""
        first, end = level.x_range
        block_x = blocks[0][first:end] - blocks[0][first]
        level.blocks = (block_x,) + tuple(blocks[1:])
        level.coarsened = tuple(coarsened)
        level.start_x = np.append(np.flatnonzero(np.diff(block_x, prepend=-1)), len(block_x))

    @property
    def level_shapes(self):
        """Grid shape of every multigrid level (the whole grid's), finest first."""
        return [level.global_shape for level in self.levels]

    # ---- reductions over the ranks (identity on one rank) ----

    def _sum(self, value):
        if self.comm is None:
            return value
        return self.decomposition.sum(value)

    def _remove_mean(self, q):
        """q -= its mean over the whole grid (the null space of an all-wall/periodic K)."""
        q -= self._sum(float(q.sum())) / self.n_cells_global

    def _gather_whole(self, piece, x_faces=False):
        """The whole level from this rank's x-slab of it (on every rank); `x_faces`: an array on
        x-faces, whose slabs share their end faces."""
        last = self.comm.rank == self.comm.size - 1
        own = piece if (not x_faces or last) else piece[:-1]
        self.gathered_bytes += own.nbytes * (self.comm.size - 1)
        return np.concatenate(self.decomposition.allgather(np.ascontiguousarray(own)), axis=0)

    # ---- set-up for one beta field ----

    def _set_coefficients(self, betas):
        self.levels[0].set_beta(betas, keep_exact=True)
        cycle = self._cycle_levels
        if cycle[0] is not self.levels[0]:  # the V-cycle runs whole from the finest level
            cycle[0].set_beta([self._gather_whole(b, x_faces=(a == 0)) for a, b in enumerate(betas)])
        for depth, (fine, coarse) in enumerate(zip(cycle[:-1], cycle[1:])):
            maps = [block if c else None for block, c in zip(fine.blocks, fine.coarsened)]
            coarse_betas = [_coarsen_beta(fine.betas[a], a, maps, fine.kernels) for a in range(3)]
            if depth + 1 == self.n_cut_levels:  # this rank's piece of the first whole level
                coarse_betas = [self._gather_whole(b, x_faces=(a == 0)) for a, b in enumerate(coarse_betas)]
            coarse.set_beta(coarse_betas)
        coarsest = cycle[-1]
        matrix = _assemble_matrix(coarsest)
        if self.singular:
            # Ground unknown 0: the reduced matrix is SPD; the mean is projected out later.
            matrix = matrix[1:, 1:]
        coarsest.lu = scipy.sparse.linalg.splu(matrix.tocsc())

    # ---- multigrid V-cycle (the preconditioner) ----

    def _smooth(self, level, sweeps, order):
        k = level.kernels
        arrays = (level.p_pad, level.f_plane, *level.weight_planes, level.diagonal)
        if level.ghosts.static:
            colours = np.array([colour ^ level.colour_shift for colour in order] * sweeps, dtype=np.int64)
            if k.parallel:
                k.smooth_pipelined_slabs(*arrays, colours, numba.get_num_threads())
            else:
                kernels.smooth_pipelined(*arrays, colours)
            return
        for _ in range(sweeps):
            for colour in order:
                level.ghosts.fill(level.p_pad)
                k.smooth_colour(*arrays, colour ^ level.colour_shift)

    def _coarse_solve(self, level):
        f = level.f.ravel().astype(np.float64)
        interior = level.p_pad[1:-1, 1:-1, 1:-1]
        if self.singular:
            x = np.zeros_like(f)
            x[1:] = level.lu.solve(f[1:])
            interior[...] = x.reshape(level.shape)
        else:
            interior[...] = level.lu.solve(f).reshape(level.shape)

    def _v_cycle(self, depth):
        """Correction for the residual in ``level.f``, left in ``level.p_pad``."""
        cycle = self._cycle_levels
        level = cycle[depth]
        if depth == len(cycle) - 1:
            self._coarse_solve(level)
            return
        k = level.kernels
        sweeps = self.smoothing_sweeps if depth == 0 else self.coarse_smoothing_sweeps
        level.p_pad.fill(0.0)
        self._smooth(level, sweeps, (0, 1))
        level.ghosts.fill(level.p_pad)
        coarse = cycle[depth + 1]
        gathers = depth + 1 == self.n_cut_levels
        if gathers:
            first, end, piece = self._gathered_piece
            k.residual_restrict(level.p_pad, level.f_plane, *level.weight_planes, piece, level.start_x,
                                *level.blocks[1:])
            coarse.f[...] = self._gather_whole(piece)
        else:
            k.residual_restrict(level.p_pad, level.f_plane, *level.weight_planes, coarse.f, level.start_x,
                                *level.blocks[1:])
        self._v_cycle(depth + 1)
        coarse_pad = coarse.p_pad[first:end + 2] if gathers else coarse.p_pad
        k.prolong_add(coarse_pad, level.p_pad, *level.blocks)
        self._smooth(level, sweeps, (1, 0))

    def _precondition(self, r):
        """z = M r, M one symmetric V-cycle: r (float64) goes into the finest level's ``f``
        (in _CYCLE_DTYPE) and z is left in its ``p_pad``."""
        finest = self.levels[0]
        finest.f[...] = r
        if self.n_cut_levels == 0:
            # Too few cells to cut the V-cycle's finest level: every rank runs it whole.
            first, end, _ = self._gathered_piece
            whole = self._cycle_levels[0]
            whole.f[...] = self._gather_whole(finest.f)
            self._v_cycle(0)
            finest.p_pad[1:-1] = whole.p_pad[first + 1:end + 1]
        else:
            self._v_cycle(0)
        if self.singular:
            self._remove_mean(finest.p_pad[1:-1, 1:-1, 1:-1])

    def _apply_dot(self, d_pad, kd_pad):
        """kd_pad = K d (padded, 0 on the ghosts); returns <d, K d> (d given padded, ghosts filled here)."""
        finest = self.levels[0]
        finest.ghosts.fill(d_pad)
        return self._sum(self.kernels.neg_laplacian_dot(d_pad, *finest.exact_weight_planes, kd_pad))

    # ---- the solve ----

    def solve(self, rhs, beta_x, beta_y, beta_z, p_initial=None):
        """Solve div(beta grad p) = rhs; returns (p, PressureSolveInfo).

        rhs (nx, ny, nz); beta_x (nx+1, ny, nz), beta_y (nx, ny+1, nz), beta_z (nx, ny, nz+1)
        = 1/rho on the faces (entries on wall faces ignored; on periodic axes entry 0 must
        equal entry n), all of this rank's block (the whole grid on one rank; under a cut
        beta_x includes the slab's upper face). Raises PressureNotConverged when rel_tol is
        not reached within max_iterations.  Collective over the ranks.
        """
        rhs = _check_array("rhs", rhs, self.shape)
        betas = []
        for axis, (name, beta) in enumerate(zip(("beta_x", "beta_y", "beta_z"), (beta_x, beta_y, beta_z))):
            expected = list(self.shape)
            expected[axis] += 1
            betas.append(self._check_beta(name, beta, axis, tuple(expected)))
        if p_initial is not None:
            p_initial = _check_array("p_initial", p_initial, self.shape)
        self._set_coefficients(betas)

        # Preconditioned CG (e.g. Saad, Iterative Methods for Sparse Linear Systems, 2003,
        # alg. 9.1) on K p = b with K = -A, b = -rhs. The preconditioned residual z lives in
        # the finest level's p_pad, where the V-cycle leaves it.
        k = self.kernels
        finest = self.levels[0]
        # The weights are in flux form (K = -volume * A), so the right-hand side carries the
        # cell volume too; the relative residual is unchanged by the uniform scale.
        b = rhs * -float(np.prod(self.spacing_m))
        if self.singular:
            self._remove_mean(b)
        b_norm = float(np.sqrt(self._sum(float(np.vdot(b, b)))))
        if b_norm == 0.0:
            return np.zeros(self.shape), PressureSolveInfo(iterations=0, relative_residual=0.0)
        r_pad, x_pad, d_pad = self._r_pad, self._x_pad, self._d_pad
        r, x = r_pad[1:-1, 1:-1, 1:-1], x_pad[1:-1, 1:-1, 1:-1]
        d_pad.fill(0.0)
        if p_initial is None:
            x_pad.fill(0.0)
            r[...] = b
        else:
            x[...] = p_initial
            d_pad[1:-1, 1:-1, 1:-1] = x
            finest.ghosts.fill(d_pad)
            k.residual(d_pad, b, *finest.exact_weights, r)
            if self.singular:
                self._remove_mean(r)
        relative = float(np.sqrt(self._sum(float(np.vdot(r, r))))) / b_norm
        iterations = 0
        if relative > self.rel_tol:
            z_pad = finest.p_pad
            self._precondition(r)
            rz = self._sum(k.dot_interior(r_pad, z_pad))
            d_pad[...] = z_pad
            while True:
                alpha = rz / self._apply_dot(d_pad, self._kd_pad)
                rr = self._sum(k.cg_update(x_pad, r_pad, d_pad, self._kd_pad, alpha))
                if self.singular:
                    self._remove_mean(r)
                    rr = self._sum(float(np.vdot(r, r)))
                iterations += 1
                relative = float(np.sqrt(rr)) / b_norm
                if relative <= self.rel_tol:
                    break
                if iterations >= self.max_iterations:
                    raise PressureNotConverged(relative, iterations, self.rel_tol)
                self._precondition(r)
                rz_new = self._sum(k.dot_interior(r_pad, z_pad))
                k.cg_direction(z_pad, d_pad, rz_new / rz)
                rz = rz_new
        x = x.copy()
        if self.singular:
            self._remove_mean(x)
        return x, PressureSolveInfo(iterations=iterations, relative_residual=relative)

    def face_gradient(self, p):
        """grad p on the faces, consistent with the solved stencil: returns (gx, gy, gz) of
        shapes (nx+1, ny, nz), (nx, ny+1, nz), (nx, ny, nz+1) with

            g_f = (p_c+1 - p_c) / h            inner and periodic faces (entry 0 == entry n),
            g_f = 0                            wall faces,
            g_f = -+ p_c / (h/2)               open faces (p = 0 on the face; - on the + side),

        so that div(beta g) of it equals the left-hand side solved for, and the projection
        u = u* - dt beta g leaves a discretely divergence-free u and wall-face u unchanged.
        """
        if self.comm is not None:
            raise ValueError("face_gradient needs the whole grid on one rank")
        p = _check_array("p", p, self.shape)
        gradients = []
        for axis in range(3):
            h = self.spacing_m[axis]
            q = np.moveaxis(p, axis, 0)
            n = q.shape[0]
            g = np.zeros((n + 1,) + q.shape[1:])
            g[1:n] = (q[1:] - q[:-1]) / h
            minus, plus = self.side_kinds[axis]
            if minus == "periodic":
                g[0] = g[n] = (q[0] - q[-1]) / h
            else:
                if minus == "open":
                    g[0] = q[0] / (0.5 * h)
                if plus == "open":
                    g[n] = -q[-1] / (0.5 * h)
            gradients.append(np.ascontiguousarray(np.moveaxis(g, 0, axis)))
        return tuple(gradients)

    def _check_beta(self, name, beta, axis, expected_shape):
        beta = np.array(beta, dtype=np.float64)
        if beta.shape != expected_shape:
            raise ValueError(f"{name} must have shape {expected_shape}, got {beta.shape}")
        view = np.moveaxis(beta, axis, 0)
        minus, plus = self.side_kinds[axis]
        if axis == 0 and self.comm is not None:  # this slab holds the domain's x-faces only at its ends
            finest = self.levels[0]
            minus = minus if finest.holds_x_minus else "cut"
            plus = plus if finest.holds_x_plus else "cut"
        # Wall-face entries are ignored (their weight is zeroed on every level): overwrite them
        # with a placeholder so that NaN or junk there can neither fail the check below nor
        # reach the coarse averages.
        if minus == "wall":
            view[0] = 1.0
        if plus == "wall":
            view[-1] = 1.0
        if not (all_finite(beta) and step_kernels().minimum(beta) > 0.0):
            raise ValueError(f"{name} must be finite and > 0 on all non-wall faces")
        if minus == "periodic" and plus == "periodic":
            if not np.allclose(view[0], view[-1], rtol=1e-10, atol=0.0):
                raise ValueError(
                    f"{name}: on the periodic axis entry 0 and entry n are the same face and "
                    "must be equal"
                )
            view[-1] = view[0]
        return beta


def _check_shape(shape):
    try:
        shape = tuple(int(n) for n in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be three positive integers, got {shape!r}") from None
    if len(shape) != 3 or any(n < 1 for n in shape):
        raise ValueError(f"shape must be three positive integers, got {shape!r}")
    return shape


def _check_spacing(spacing_m):
    try:
        spacing = tuple(float(h) for h in spacing_m)
    except (TypeError, ValueError):
        raise ValueError(f"spacing_m must be three positive lengths, got {spacing_m!r}") from None
    if len(spacing) != 3 or not all(np.isfinite(h) and h > 0.0 for h in spacing):
        raise ValueError(f"spacing_m must be three positive finite lengths, got {spacing_m!r}")
    return spacing


def _check_boundary(boundary):
    if not isinstance(boundary, dict) or set(boundary) != set(_SIDES):
        raise ValueError(f"boundary must be a dict with exactly the keys {_SIDES}, got {boundary!r}")
    for side in _SIDES:
        if boundary[side] not in _KINDS:
            raise ValueError(f"boundary[{side!r}] must be one of {_KINDS}, got {boundary[side]!r}")
    side_kinds = tuple((boundary[a + "-"], boundary[a + "+"]) for a in "xyz")
    for axis, (minus, plus) in zip("xyz", side_kinds):
        if (minus == "periodic") != (plus == "periodic"):
            raise ValueError(
                f"boundary[{axis + '-'!r}] and boundary[{axis + '+'!r}] must both be 'periodic' or neither"
            )
    return side_kinds


def _check_array(name, value, expected_shape):
    array = np.asarray(value, dtype=np.float64)
    if array.shape != expected_shape:
        raise ValueError(f"{name} must have shape {expected_shape}, got {array.shape}")
    if not all_finite(array):
        raise ValueError(f"{name} contains non-finite values")
    return np.ascontiguousarray(array)

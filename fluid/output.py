"""Fluid fields to one HDF5 file per run, with an XDMF file beside it that ParaView opens
and animates (cell data on a 3DCoRectMesh).

Crash safety: the HDF5 file is opened, written and closed for every output step, so between
steps it is a complete, closed file; a step is written under `/steps/NNNNNN` and only after
the file is closed again is the XDMF rewritten (to a temporary name, then an atomic
`os.replace`).  A crash in the middle of a write can only lose that step: the XDMF never
lists it, and a reader that opens the HDF5 finds `/steps/NNNNNN` marked complete by its
`complete` attribute, written last.

XDMF orders array dimensions slowest first and calls them (Z, Y, X); our arrays are indexed
[i, j, k] with x slowest, so the datasets are stored transposed, [k, j, i], and the mesh
origin and spacing are written as (z, y, x).  Velocity is interpolated to the cell centres
(mean of the two faces) and written as a 3-vector.  The functions that lay out a cell field and
write the XDMF are shared with coupling.run_output, whose one file per run holds these fields
beside the particles.

Under MPI the fields are gathered onto rank 0, which alone writes (one file for the whole grid,
laid out as on one rank, so that a run on N ranks is read back by one on M).  Gathered rather than
parallel HDF5: Debian's h5py is the serial build, and one output step of the paper's 10^7 cells
is 80 MB a field on rank 0, written every few hundred steps.
"""
import os
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import h5py
import numpy as np


def cell_field_kind(name, value, shape):
    """XDMF attribute type of a whole-grid cell field: "Scalar" for shape (nx, ny, nz), "Vector" for
    (3, nx, ny, nz); any other shape is an error naming the field."""
    value_shape = np.shape(value)
    if value_shape == tuple(shape):
        return "Scalar"
    if value_shape == (3,) + tuple(shape):
        return "Vector"
    raise ValueError(f"field {name!r} must have shape {tuple(shape)} or {(3,) + tuple(shape)} (got {value_shape})")


def to_xdmf_order(value, kind):
    """A cell field as stored in HDF5: float64, indexed [k, j, i] (a vector [k, j, i, component]),
    XDMF's slowest-first (Z, Y, X) order for our [i, j, k] arrays."""
    value = np.asarray(value, dtype=np.float64)
    return value.transpose(2, 1, 0) if kind == "Scalar" else value.transpose(3, 2, 1, 0)


def cell_mesh_xdmf(grid, name, data_path, kinds, time_s=None):
    """XDMF lines of one uniform grid: the 3DCoRectMesh of `grid` (origin and spacing in XDMF's
    (z, y, x) order, declared float64: undeclared, XDMF reads them as float32) with cell-centred
    float64 attributes `kinds` (field -> "Scalar" | "Vector") whose data are the datasets
    `data_path`/<field> ("file.h5:/group").  time_s: a <Time> of its own, for a grid that is a
    member of a temporal collection."""
    nx, ny, nz = grid.shape
    ox, oy, oz = grid.origin_m
    dx, dy, dz = grid.spacing_m
    lines = [f'<Grid Name={quoteattr(name)} GridType="Uniform">']
    if time_s is not None:
        lines.append(f'<Time Value="{float(time_s)!r}"/>')
    lines += [f'<Topology TopologyType="3DCoRectMesh" Dimensions="{nz + 1} {ny + 1} {nx + 1}"/>',
              '<Geometry GeometryType="ORIGIN_DXDYDZ">',
              f'<DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">{oz!r} {oy!r} {ox!r}</DataItem>',
              f'<DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">{dz!r} {dy!r} {dx!r}</DataItem>',
              "</Geometry>"]
    for field, kind in kinds.items():
        dims = f"{nz} {ny} {nx}" + (" 3" if kind == "Vector" else "")
        lines += [f'<Attribute Name={quoteattr(field)} AttributeType="{kind}" Center="Cell">',
                  f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="8" Format="HDF">'
                  f"{escape(f'{data_path}/{field}')}</DataItem>",
                  "</Attribute>"]
    lines.append("</Grid>")
    return lines


def write_xdmf(path, name, members):
    """Write `path` as one temporal collection `name` of the grids given as XDMF lines `members`,
    atomically (a temporary name, then os.replace), so a reader never sees a half file.

    The elements written are XDMF 2's, and the file says so (Version="2.0"): VTK's vtkXdmfReader
    (ParaView's "XDMF Reader") is an XDMF 2 reader, and ParaView's XDMF 3 readers read XDMF 2 too."""
    path = Path(path)
    lines = ['<?xml version="1.0" ?>', '<Xdmf Version="2.0">', "<Domain>",
             f'<Grid Name={quoteattr(name)} GridType="Collection" CollectionType="Temporal">',
             *members, "</Grid>", "</Domain>", "</Xdmf>"]
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text("\n".join(lines) + "\n")
    os.replace(temporary, path)


class FieldWriter:
    """Append time steps of cell fields to `path` (.h5) and keep `path` with .xdmf beside it.

    grid: the whole grid.  rank: this process's MPI rank; only rank 0 writes, the others take part
    in `write_solver`'s gathering and ignore `write`."""

    def __init__(self, path, grid, rank=0):
        self.path = Path(path)
        if self.path.suffix not in (".h5", ".hdf5"):
            raise ValueError(f"path must end in .h5 or .hdf5 (got {str(path)!r})")
        self.grid = grid
        self.writes = rank == 0
        self.xdmf_path = self.path.with_suffix(".xdmf")
        self._steps = []  # (name, time_s, {field: kind})
        if not self.writes:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(self.path, "w") as f:
            f.attrs["origin_m"] = grid.origin_m
            f.attrs["spacing_m"] = grid.spacing_m
            f.attrs["shape"] = grid.shape
            f.create_group("steps")
        self._write_xdmf()

    def write_solver(self, solver, extra=None):
        """Write phi, pressure, velocity (at centres), alpha_s and solid force of a FluidSolver
        (collective: every rank calls it).  extra: more whole-grid fields, given on rank 0."""
        whole = solver.gather_fields()
        if not self.writes:
            return
        u, v, w = whole["u"], whole["v"], whole["w"]
        velocity = np.stack([0.5 * (u[1:] + u[:-1]), 0.5 * (v[:, 1:] + v[:, :-1]),
                             0.5 * (w[:, :, 1:] + w[:, :, :-1])])
        fields = {"phi": whole["phi"], "pressure_pa": whole["pressure_pa"], "velocity_m_s": velocity,
                  "alpha_s": whole["alpha_s"], "solid_force_density_n_m3": whole["solid_force_density"]}
        fields.update(extra or {})
        self.write(solver.time_s, fields)

    def write(self, time_s, fields):
        """fields: name -> (nx, ny, nz) scalar or (3, nx, ny, nz) vector array of the whole grid
        (ignored on ranks other than 0)."""
        if not self.writes:
            return
        kinds = {name: cell_field_kind(name, value, self.grid.shape) for name, value in fields.items()}
        step_name = f"{len(self._steps):06d}"
        with h5py.File(self.path, "a") as f:
            group = f["steps"].create_group(step_name)
            group.attrs["time_s"] = float(time_s)
            for name, value in fields.items():
                group.create_dataset(name, data=to_xdmf_order(value, kinds[name]))
            group.attrs["complete"] = True
            f.flush()
        self._steps.append((step_name, float(time_s), kinds))
        self._write_xdmf()

    def _write_xdmf(self):
        members = []
        for step_name, time_s, kinds in self._steps:
            members += cell_mesh_xdmf(self.grid, f"step{step_name}", f"{self.path.name}:/steps/{step_name}",
                                      kinds, time_s=time_s)
        write_xdmf(self.xdmf_path, "fluid", members)


def save_state(path, solver):
    """Write the solver's whole state (FluidSolver.state_dict: the whole grid, padded) to one HDF5
    file, atomically (a temporary name, then os.replace).  Collective; rank 0 writes.  The file does
    not depend on the rank count: a state saved by N ranks is loaded by M (load_state)."""
    state = solver.state_dict()
    if state is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".tmp")
    with h5py.File(temporary, "w") as f:
        f.attrs["shape"] = solver.global_grid.shape
        f.attrs["spacing_m"] = solver.global_grid.spacing_m
        f.attrs["origin_m"] = solver.global_grid.origin_m
        for key, value in state.items():
            f.create_dataset(key, data=value)
    os.replace(temporary, path)


def load_state(path, solver):
    """Resume `solver` from a save_state file (collective; rank 0 reads).  The file's grid must be
    the solver's."""
    state = None
    if solver.decomposition.rank == 0:
        with h5py.File(path, "r") as f:
            grid = solver.global_grid
            if tuple(f.attrs["shape"]) != grid.shape or not np.allclose(f.attrs["spacing_m"], grid.spacing_m):
                state = {"grid mismatch": f"{path} holds a {tuple(f.attrs['shape'])} grid of spacing "
                                          f"{tuple(f.attrs['spacing_m'])} m, not the case's {grid.shape} of "
                                          f"{grid.spacing_m} m"}
            else:
                state = {key: f[key][()] for key in f.keys()}
    problem = solver.decomposition.comm.bcast(state.get("grid mismatch") if state else None, root=0)
    if problem is not None:
        raise ValueError(problem)
    solver.load_state_dict(state)

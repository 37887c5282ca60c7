"""The uniform staggered (MAC) grid.

Public arrays follow the project convention: cell (i, j, k) spans
[origin + i*dx, origin + (i+1)*dx) etc.; u lives on x-faces with shape (nx+1, ny, nz), v on
y-faces (nx, ny+1, nz), w on z-faces (nx, ny, nz+1); scalars at centres (nx, ny, nz).

Inside the solver every field, whatever its location, is stored in one padded shape
(nx+1+2G, ny+1+2G, nz+1+2G) with G ghost layers.  Padded index m along an axis is cell m-G
for a centred quantity and face m-G for a face quantity, so face m is the LOWER face of cell m.
One index space for all locations makes every stencil a plain shift: the divergence of a
face field at cell m is q[m+1]-q[m], the gradient of a cell field at face m is q[m]-q[m-1].
The last padded index is unused by centred fields (it is kept finite by the ghost filler).
"""
from dataclasses import dataclass

import numpy as np

GHOST_LAYERS = 2  # the limited advection stencils reach two nodes upwind
CENTRE = None     # location tag of a cell-centred field; a face field is tagged by its axis 0, 1, 2


@dataclass(frozen=True)
class MacGrid:
    """Uniform Cartesian grid: lower corner `origin_m`, cell sizes `spacing_m`, cell counts `shape`."""
    origin_m: tuple
    spacing_m: tuple
    shape: tuple

    def __post_init__(self):
        origin = tuple(float(v) for v in np.ravel(self.origin_m))
        spacing = tuple(float(v) for v in np.ravel(self.spacing_m))
        shape = tuple(np.ravel(self.shape))
        if len(origin) != 3 or not all(np.isfinite(origin)):
            raise ValueError(f"origin_m must be 3 finite numbers (got {self.origin_m!r})")
        if len(spacing) != 3 or not all(np.isfinite(s) and s > 0 for s in spacing):
            raise ValueError(f"spacing_m must be 3 finite numbers > 0 (got {self.spacing_m!r})")
        if len(shape) != 3 or not all(isinstance(n, (int, np.integer)) and n >= 1 for n in shape):
            raise ValueError(f"shape must be 3 integers >= 1 (got {self.shape!r})")
        object.__setattr__(self, "origin_m", origin)
        object.__setattr__(self, "spacing_m", spacing)
        object.__setattr__(self, "shape", tuple(int(n) for n in shape))

    @property
    def cell_volume_m3(self):
        return self.spacing_m[0] * self.spacing_m[1] * self.spacing_m[2]

    @property
    def padded_shape(self):
        return tuple(n + 1 + 2 * GHOST_LAYERS for n in self.shape)

    def public_shape(self, location):
        """Shape of the public array at `location` (CENTRE or a face axis)."""
        shape = list(self.shape)
        if location is not CENTRE:
            shape[location] += 1
        return tuple(shape)

    def interior(self, location):
        """Slices of the padded array that hold the public array at `location`."""
        g = GHOST_LAYERS
        return tuple(slice(g, g + n) for n in self.public_shape(location))

    def zeros(self):
        return np.zeros(self.padded_shape)

    def to_padded(self, array, location, name):
        """Copy a public array into a fresh padded array (ghosts zero until filled)."""
        array = np.asarray(array, dtype=float)
        expected = self.public_shape(location)
        if array.shape != expected:
            raise ValueError(f"{name} must have shape {expected} (got {array.shape})")
        padded = self.zeros()
        padded[self.interior(location)] = array
        return padded

    def from_padded(self, padded, location):
        return padded[self.interior(location)].copy()

    def cell_centres_m(self, axis):
        n = self.shape[axis]
        return self.origin_m[axis] + (np.arange(n) + 0.5) * self.spacing_m[axis]

    def face_positions_m(self, axis):
        n = self.shape[axis]
        return self.origin_m[axis] + np.arange(n + 1) * self.spacing_m[axis]

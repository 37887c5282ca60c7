"""Gravel as clumps of overlapping spheres: shapes, grading plan, mass properties and the feeder.

Shapes are sets of overlapping spheres with no gaps (every member overlaps another and the overlap
graph is connected), as the paper's APM code builds its gravel.  Each shape is written in its own
frame with the long axis a along x, the intermediate b along y and the short c along z, scaled so
that b = 1.  **Nominal size = the sieve size = the intermediate axis b**: a stone passes a square mesh
of side b (it threads through with its a axis normal to the mesh and its c axis, no longer than b,
across it), the usual sieve convention for gravel.  A stone of nominal size D is the shape times D.

Mass and inertia are those of the solid union (overlaps not counted twice).  YADE's
`appendClumped(..., discretization=N)` integrates them on a grid; `union_mass_properties` below is an
independent numpy integration used to plan masses and to test YADE's numbers.
"""
import functools
import math
from dataclasses import dataclass

import numpy as np

from yade import O, utils

from yade_scripts.materials import INTERACT_BIT, STONE_BIT, make_free_body

_RAW_SHAPES = {
    # a core with six lobes, slightly longer in x than y than z: near-equant
    "round": (np.array([[0.0, 0.0, 0.0], [0.22, 0, 0], [-0.22, 0, 0], [0, 0.19, 0], [0, -0.19, 0],
                        [0, 0, 0.16], [0, 0, -0.16]]),
              np.array([0.45, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3])),
    # three spheres in a row, a : b : c = 2 : 1 : 1
    "elongated": (np.array([[-0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]), np.array([0.5, 0.5, 0.5])),
    # a 3 x 2 raft in the x-y plane, a : b : c = 1.4 : 1 : 0.6
    "flat": (np.array([[x, y, 0.0] for x in (-0.4, 0.0, 0.4) for y in (-0.2, 0.2)]), np.full(6, 0.3)),
    # a core with four smaller spheres poking out towards the corners of a squashed tetrahedron
    "angular": (np.array([[0.0, 0.0, 0.0], [0.42, 0.3, 0.12], [-0.42, 0.3, -0.12],
                          [0.25, -0.36, -0.14], [-0.25, -0.36, 0.14]]),
                np.array([0.42, 0.24, 0.24, 0.24, 0.24])),
}
SHAPE_NAMES = tuple(_RAW_SHAPES)


def axis_extents(rel_positions, rel_radii):
    """Extent of a union of spheres along x, y, z of its own frame."""
    return (rel_positions + rel_radii[:, None]).max(axis=0) - (rel_positions - rel_radii[:, None]).min(axis=0)


def shape(name):
    """(rel_positions (n,3), rel_radii (n,)) of a library shape, intermediate axis (y) = 1."""
    if name not in _RAW_SHAPES:
        raise ValueError(f"shape name must be one of {SHAPE_NAMES}, got {name!r}")
    positions, radii = _RAW_SHAPES[name]
    b = axis_extents(positions, radii)[1]
    return positions / b, radii / b


def union_mass_properties(positions_m, radii_m, density_kg_m3, n_cells=120):
    """Mass, centre of mass (3,) and inertia tensor about it (3,3) of a union of spheres.

    Midpoint rule on a regular grid of n_cells along the longest side of the bounding box: a cell
    counts if its centre is inside any sphere.  The error is a surface effect of relative size
    ~ (cell / radius)^2 after the first-order terms cancel on average; the tests quantify it."""
    positions = np.asarray(positions_m, dtype=float)
    radii = np.asarray(radii_m, dtype=float)
    low = (positions - radii[:, None]).min(axis=0)
    high = (positions + radii[:, None]).max(axis=0)
    h = (high - low).max() / n_cells
    axes = [low[d] + h * (np.arange(int(math.ceil((high[d] - low[d]) / h))) + 0.5) for d in range(3)]
    gx, gy = np.meshgrid(axes[0], axes[1], indexing="ij")
    mass = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))
    for z in axes[2]:                                     # one z slab at a time keeps memory small
        pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])
        inside = np.zeros(len(pts), dtype=bool)
        for p, r in zip(positions, radii):
            inside |= np.sum((pts - p) ** 2, axis=1) <= r * r
        q = pts[inside]
        mass += len(q)
        first += q.sum(axis=0)
        second += q.T @ q
    cell_mass = density_kg_m3 * h ** 3
    centre = first / mass
    second_central = second / mass - np.outer(centre, centre)
    mass *= cell_mass
    # cells are cubes of side h, not points: each adds h^2/12 to every <x_i^2>
    second_central = second_central + np.eye(3) * h * h / 12.0
    inertia = mass * (np.trace(second_central) * np.eye(3) - second_central)
    return mass, centre, inertia


@functools.lru_cache(maxsize=None)
def _unit_shape_properties(name):
    """(volume, centroid (3,), bounding radius about the centroid, inertia tensor at unit density)
    of a shape of nominal size 1 (a memo of a pure function: 0.1-0.3 s per shape, once)."""
    positions, radii = shape(name)
    volume, centre, inertia = union_mass_properties(positions, radii, 1.0, n_cells=160)
    bounding = float(np.max(np.linalg.norm(positions - centre, axis=1) + radii))
    return volume, centre, bounding, inertia


@dataclass(frozen=True)
class GravelPlan:
    """Stones to place: nominal (sieve) size, shape (index into shape_names), orientation as a unit
    quaternion (w, x, y, z) turning the shape's frame into the world frame, and solid mass."""
    size_m: np.ndarray
    shape_index: np.ndarray
    orientation_wxyz: np.ndarray
    mass_kg: np.ndarray
    shape_names: tuple


def random_quaternions(n, rng):
    """n uniformly distributed rotations as unit quaternions (w, x, y, z): normalised 4-D Gaussians."""
    q = rng.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def plan_gravel(total_mass_kg, sizes_m, mass_fractions, density_kg_m3, rng, shape_names=SHAPE_NAMES,
                shape_fractions=None):
    """Draw stones whose mass per size class matches mass_fractions of total_mass_kg.

    Each class k takes stones (shape drawn with shape_fractions, by number) until its mass is the one
    closest to f_k M that whole stones allow, so each class is within half a stone of its target.
    The stones are then shuffled, so that a feeder taking them in order gets the grading at every
    stage.  rng: a numpy Generator."""
    sizes = np.asarray(sizes_m, dtype=float)
    fractions = np.asarray(mass_fractions, dtype=float)
    if sizes.ndim != 1 or sizes.shape != fractions.shape or sizes.size == 0:
        raise ValueError("sizes_m and mass_fractions must be 1-D arrays of the same, non-zero length")
    if np.any(sizes <= 0):
        raise ValueError(f"sizes_m must be positive, got {sizes_m!r}")
    if np.any(fractions < 0) or not math.isclose(fractions.sum(), 1.0, rel_tol=1e-6):
        raise ValueError(f"mass_fractions must be >= 0 and sum to 1, got {mass_fractions!r}")
    if not total_mass_kg > 0:
        raise ValueError(f"total_mass_kg must be positive, got {total_mass_kg!r}")
    if not density_kg_m3 > 0:
        raise ValueError(f"density_kg_m3 must be positive, got {density_kg_m3!r}")
    names = tuple(shape_names)
    weights = np.full(len(names), 1.0 / len(names)) if shape_fractions is None else np.asarray(shape_fractions, float)
    if weights.shape != (len(names),) or np.any(weights < 0) or not math.isclose(weights.sum(), 1.0, rel_tol=1e-6):
        raise ValueError("shape_fractions must give one weight >= 0 per shape name, summing to 1")
    unit_volume = np.array([_unit_shape_properties(n)[0] for n in names])
    size_list, shape_list, mass_list = [], [], []
    for size, fraction in zip(sizes.tolist(), fractions.tolist()):
        target = fraction * total_mass_kg
        accumulated = 0.0
        while True:
            k = int(rng.choice(len(names), p=weights))
            stone = density_kg_m3 * unit_volume[k] * size ** 3
            if abs(accumulated + stone - target) >= abs(accumulated - target):
                break
            accumulated += stone
            size_list.append(size)
            shape_list.append(k)
            mass_list.append(stone)
    order = rng.permutation(len(size_list))
    return GravelPlan(size_m=np.asarray(size_list)[order], shape_index=np.asarray(shape_list, dtype=np.int64)[order],
                      orientation_wxyz=random_quaternions(len(order), rng), mass_kg=np.asarray(mass_list)[order],
                      shape_names=names)


def rotate(q_wxyz, vectors):
    """Rotate (n,3) vectors by the unit quaternion (w, x, y, z)."""
    w, u = q_wxyz[0], np.asarray(q_wxyz[1:])
    v = np.asarray(vectors, dtype=float)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _rotation_matrix(q_wxyz):
    return rotate(q_wxyz, np.eye(3)).T


def bounding_radius_m(plan):
    """Radius about each stone's centroid of a sphere that contains the stone."""
    return np.array([_unit_shape_properties(plan.shape_names[k])[2] for k in plan.shape_index]) * plan.size_m


def depth_below_centroid_m(plan, n):
    """How far stone n of the plan reaches below its centroid (along -z) in its planned orientation."""
    name = plan.shape_names[plan.shape_index[n]]
    rel_pos, rel_r = shape(name)
    centroid = _unit_shape_properties(name)[1]
    offsets = rotate(plan.orientation_wxyz[n], (rel_pos - centroid) * plan.size_m[n])
    return float(np.max(rel_r * plan.size_m[n] - offsets[:, 2]))


def _place_centres(radii, box_min, box_max, rng, obstacle_centres, obstacle_radii, max_tries):
    """Random, non-overlapping centres for bounding spheres of the given radii inside the box."""
    placed_c = list(obstacle_centres)
    placed_r = list(obstacle_radii)
    out = np.empty((len(radii), 3))
    for n, r in enumerate(radii):
        low, high = box_min + r, box_max - r
        if np.any(low > high):
            raise ValueError(f"the feed box {box_min.tolist()}..{box_max.tolist()} is smaller than a stone "
                             f"of bounding radius {r:.4g} m")
        centres_arr = np.asarray(placed_c).reshape(-1, 3)
        radii_arr = np.asarray(placed_r)
        for _ in range(max_tries):
            c = rng.uniform(low, high)
            if centres_arr.size == 0 or np.all(np.linalg.norm(centres_arr - c, axis=1) >= radii_arr + r):
                break
        else:
            raise ValueError(f"could not place stone {n} of {len(radii)} in the feed box after {max_tries} tries: "
                             "make the box larger or the batch smaller")
        out[n] = c
        placed_c.append(c)
        placed_r.append(r)
    return out


def set_member_masses_to_clump_mass(clump_id):
    """Store the clump's mass on each member.

    The Ip2 functors of the FrictVisco law take the dashpot's reduced mass from the bodies in contact,
    which for a clump are its members; members' own masses play no other part once the clump exists
    (NewtonIntegrator moves members with the clump, gravity acts on the clump's mass).  Note:
    `O.bodies.updateClumpProperties` without discretization would sum these member masses."""
    clump = O.bodies[clump_id]
    for member_id in clump.shape.members.keys():
        O.bodies[member_id].state.mass = clump.state.mass


def feed_clumps(plan, indices, box_min_m, box_max_m, velocity_m_s, material_id, rng, discretization=20,
                obstacle_centres_m=None, obstacle_radii_m=None, max_tries=200):
    """Place the plan's stones `indices` in a box, not overlapping each other nor the given obstacle
    spheres (e.g. clumps fed earlier: their centres and bounding radii), all with one velocity.

    Returns [(clump_id, [member ids]), ...].  YADE's grid integration (discretization points across the
    smallest member) fixes the clump's principal frame; its mass and moments are then replaced by the
    shape's own (union_mass_properties at 160 cells, 0.03 % accurate), because YADE's were measured
    up to 1 % (mass) and 2 % (moments) off, not converging with N (tests/dem/test_gravel.py)."""
    idx = np.asarray(indices, dtype=np.int64)
    box_min = np.asarray(box_min_m, dtype=float)
    box_max = np.asarray(box_max_m, dtype=float)
    if box_min.shape != (3,) or box_max.shape != (3,) or np.any(box_max <= box_min):
        raise ValueError(f"box_min_m < box_max_m must be 3-vectors, got {box_min_m!r}, {box_max_m!r}")
    velocity = tuple(float(v) for v in velocity_m_s)
    if len(velocity) != 3:
        raise ValueError(f"velocity_m_s must be a 3-vector, got {velocity_m_s!r}")
    obstacles_c = (np.zeros((0, 3)) if obstacle_centres_m is None
                   else np.asarray(obstacle_centres_m, float).reshape(-1, 3))
    obstacles_r = np.zeros(0) if obstacle_radii_m is None else np.asarray(obstacle_radii_m, float).ravel()
    if len(obstacles_c) != len(obstacles_r):
        raise ValueError("obstacle_centres_m and obstacle_radii_m must have the same length")
    radii = bounding_radius_m(plan)[idx]
    centres = _place_centres(radii, box_min, box_max, rng, obstacles_c, obstacles_r, max_tries)
    created = []
    for n, centre in zip(idx.tolist(), centres):
        name = plan.shape_names[plan.shape_index[n]]
        rel_pos, rel_r = shape(name)
        _, centroid, _, unit_inertia = _unit_shape_properties(name)
        size = plan.size_m[n]
        pos = centre + rotate(plan.orientation_wxyz[n], (rel_pos - centroid) * size)
        members = [utils.sphere(tuple(p), float(r), material=material_id, mask=INTERACT_BIT | STONE_BIT)
                   for p, r in zip(pos.tolist(), (rel_r * size).tolist())]
        clump_id, member_ids = O.bodies.appendClumped(members, discretization=discretization)
        state = O.bodies[clump_id].state
        rot_world = _rotation_matrix(plan.orientation_wxyz[n])
        to_clump = np.array(state.ori.toRotationMatrix()).T @ rot_world
        density = plan.mass_kg[n] / (_unit_shape_properties(name)[0] * size ** 3)
        inertia = density * size ** 5 * (to_clump @ unit_inertia @ to_clump.T)
        state.mass = float(plan.mass_kg[n])
        state.inertia = tuple(np.diag(inertia).tolist())
        state.vel = velocity
        make_free_body(clump_id)
        set_member_masses_to_clump_mass(clump_id)
        created.append((clump_id, list(member_ids)))
    return created

"""The YADE <-> numpy bridge: member geometry, state read-out and held loads, on real YADE."""
import numpy as np
import pytest

import yade_scripts  # noqa: F401
from yade import O, utils
from yade.wrapper import ForceResetter, InsertionSortCollider, Bo1_Sphere_Aabb, NewtonIntegrator

from yade_scripts.bridge import BodyBridge


@pytest.fixture
def scene():
    O.reset()
    O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb()]), NewtonIntegrator(gravity=(0, 0, 0), damping=0)]
    O.dt = 1e-4
    clump_id, _ = O.bodies.appendClumped([utils.sphere((0, 0, 0), 0.01), utils.sphere((0.015, 0, 0), 0.008)])
    lone_id = O.bodies.append(utils.sphere((1, 0, 0), 0.02))
    yield clump_id, lone_id
    O.reset()


def test_members_reconstruct_world_positions(scene):
    clump_id, lone_id = scene
    bridge = BodyBridge([clump_id, lone_id])
    assert bridge.member_body.tolist() == [0, 0, 1]
    state = bridge.read()
    from scipy.spatial.transform import Rotation
    w, x, y, z = state.orientation_wxyz[0]
    rotation = Rotation.from_quat([x, y, z, w])
    world = state.centre_m[0] + rotation.apply(bridge.member_offset_m[:2])
    members = [O.bodies[m] for m in O.bodies[clump_id].shape.members]
    expected = np.array(sorted([tuple(b.state.pos) for b in members]))
    np.testing.assert_allclose(np.array(sorted(map(tuple, world))), expected, atol=1e-12)
    np.testing.assert_allclose(sorted(bridge.member_radius_m[:2]), [0.008, 0.01])


def test_loads_are_held_over_substeps(scene):
    """A held force F on a free body for n steps gives dv = n F dt / m exactly (explicit Newton)."""
    clump_id, lone_id = scene
    bridge = BodyBridge([clump_id, lone_id])
    force = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1]])
    bridge.apply_loads(force, np.zeros((2, 3)))
    for _ in range(10):
        O.step()
    mass = O.bodies[lone_id].state.mass
    np.testing.assert_allclose(bridge.read().velocity_m_s[1], 10 * force[1] * O.dt / mass, rtol=1e-12)


def test_remove_keeps_order(scene):
    clump_id, lone_id = scene
    bridge = BodyBridge([clump_id, lone_id])
    bridge.remove([clump_id])
    assert bridge.body_ids == [lone_id]
    assert bridge.member_body.tolist() == [0]
    np.testing.assert_allclose(bridge.read().centre_m[0], [1, 0, 0])

import numpy as np

from plausible.pipeline.geometry.transforms import quat_to_matrix
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.workers.physics.collision_shapes import BodySpec
from plausible.workers.physics.world import PhysicsWorld


def _box(h):
    return BodySpec(np.array(h, float), None, np.zeros(3), 0.2, 0.6, 0.0)


def test_floating_box_falls_to_rest_on_table():
    plain = PhysicsWorld(PhysicsConfig.plain())  # Bullet simulates the fall
    plain.set_bodies([_box([0.05, 0.04, 0.03])])
    out, settled, t = plain.project(np.array([[0.0, 0.0, 0.2, 1, 0, 0, 0]]))
    assert settled and 0.1 < t < 1.0
    assert abs(out[0, 2] - 0.03) < 0.002
    plain.close()
    w = PhysicsWorld()  # the default drops it analytically, then simulates until at rest
    w.set_bodies([_box([0.05, 0.04, 0.03])])
    fast, settled, t_fast = w.project(np.array([[0.0, 0.0, 0.2, 1, 0, 0, 0]]))
    assert settled and t_fast < 0.1
    assert np.allclose(fast[:, :3], out[:, :3], atol=0.002)
    w.close()


def test_a_box_on_its_corner_rolls_onto_a_face_and_rests():
    w = PhysicsWorld()
    w.set_bodies([_box([0.05, 0.04, 0.03])])
    q = np.array([0.88, 0.28, 0.36, 0.14])
    out, settled, _ = w.project(np.array([[0.1, 0.0, 0.3, *(q / np.linalg.norm(q))]]))
    R = quat_to_matrix(out[0, 3:])
    assert settled and np.max(np.abs(R[2])) > 0.999  # a face on the table
    check = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0, min_time_s=1.0))
    check.set_bodies([_box([0.05, 0.04, 0.03])])
    after, _, _ = check.project(out)
    assert np.linalg.norm(after[0, :3] - out[0, :3]) < 0.002  # at rest for Bullet's own dynamics too
    check.close()
    w.close()


def test_stack_rests_on_hidden_support_and_projection_is_history_free():
    w = PhysicsWorld()
    w.set_bodies([_box([0.03, 0.03, 0.02]), _box([0.1, 0.1, 0.02])])
    state = np.array([[0.0, 0.0, 0.021, 1, 0, 0, 0], [0.0, 0.0, 0.062, 1, 0, 0, 0]])
    a, _, _ = w.project(state)
    assert abs(a[1, 2] - 0.06) < 0.003  # the lid stays up on the small box
    w.project(state + [0.05, 0, 0.1, 0, 0, 0, 0])  # something else in between
    b, _, _ = w.project(state)
    assert np.array_equal(a, b)
    w.close()


def test_penetration_depths():
    w = PhysicsWorld()
    w.set_bodies([_box([0.05, 0.05, 0.05]), _box([0.05, 0.05, 0.05])])
    pen = w.penetration_depths(np.array([[0, 0, 0.05, 1, 0, 0, 0], [0.08, 0, 0.05, 1, 0, 0, 0]]))
    assert np.all(np.abs(pen - 0.02) < 0.002)
    ok = w.penetration_depths(np.array([[0, 0, 0.051, 1, 0, 0, 0], [0.2, 0, 0.051, 1, 0, 0, 0]]))
    assert np.all(ok < 1e-3)
    w.close()


def test_support_gaps_see_floating_and_side_touching_objects():
    w = PhysicsWorld()
    w.set_bodies([_box([0.05, 0.05, 0.05]), _box([0.05, 0.05, 0.05]), _box([0.02, 0.02, 0.02])])
    # two boxes side by side floating 2 cm, a small one resting on the first
    gaps = w.support_gaps(np.array([[0, 0, 0.07, 1, 0, 0, 0], [0.1, 0, 0.07, 1, 0, 0, 0], [0, 0, 0.14, 1, 0, 0, 0]]))
    assert np.allclose(gaps[:2], 0.02, atol=1e-3) and gaps[2] < 1e-3
    w.close()


def test_a_body_whose_centre_of_mass_is_off_its_origin_rests_on_the_table_not_in_it():
    # a 10 x 10 x 5 cm hull whose centre of mass is 2 cm above its model origin
    h = np.array([0.05, 0.05, 0.025])
    hull = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
    spec = BodySpec(None, hull, np.array([0.0, 0.0, 0.02]), 0.3, 0.6, 0.0)
    w = PhysicsWorld()
    w.set_bodies([spec])
    out, settled, _ = w.project(np.array([[0.0, 0.0, 0.2, 1, 0, 0, 0]]))
    assert settled and abs(out[0, 2] - 0.025) < 0.002  # the hull's bottom on the table
    assert w.penetration_depths(out)[0] < 0.002
    assert np.allclose(w.get_states(), out)  # what is read back is the model frame, as set
    w.close()

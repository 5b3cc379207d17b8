"""The hand-vectorised quaternion helpers agree with scipy's Rotation."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sitl import quat

angles = st.floats(-3.1, 3.1)


def _scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])  # scipy is scalar-last


@given(angles, st.floats(-1.5, 1.5), angles, angles, st.floats(-1.5, 1.5), angles)
@settings(max_examples=200, deadline=None)
def test_euler_matrix_and_product_match_scipy(r1, p1, y1, r2, p2, y2):
    a = quat.from_euler(np.array([r1]), np.array([p1]), np.array([y1]))
    b = quat.from_euler(np.array([r2]), np.array([p2]), np.array([y2]))
    ref_a = Rotation.from_euler("ZYX", [y1, p1, r1])
    np.testing.assert_allclose(quat.to_matrix(a)[0], ref_a.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(quat.body_z(a)[0], ref_a.as_matrix()[:, 2], atol=1e-12)
    np.testing.assert_allclose(quat.world_z_in_body(a)[0], ref_a.as_matrix()[2, :], atol=1e-12)
    product = quat.multiply(a, b)
    np.testing.assert_allclose(quat.to_matrix(product)[0], (_scipy(a[0]) * _scipy(b[0])).as_matrix(), atol=1e-12)
    back = quat.from_matrix(quat.to_matrix(a))
    assert min(np.abs(back - a).max(), np.abs(back + a).max()) < 1e-9
    roll, pitch, yaw = quat.to_euler(a)
    np.testing.assert_allclose([roll[0], pitch[0], yaw[0]], [r1, p1, y1], atol=1e-9)


@given(st.lists(st.floats(-20, 20), min_size=3, max_size=3), st.floats(1e-4, 0.05))
@settings(max_examples=200, deadline=None)
def test_integrate_is_the_exponential_map(rate, dt):
    q0 = quat.from_euler(np.array([0.3]), np.array([-0.2]), np.array([1.0]))
    omega = np.array([rate])
    q1 = quat.integrate(q0, omega, dt)
    expected = _scipy(q0[0]) * Rotation.from_rotvec(omega[0] * dt)
    np.testing.assert_allclose(quat.to_matrix(q1)[0], expected.as_matrix(), atol=1e-10)
    assert abs(np.linalg.norm(q1) - 1.0) < 1e-12


def test_cross_matches_numpy():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
    np.testing.assert_allclose(quat.cross(a, b), np.cross(a, b), atol=1e-12)

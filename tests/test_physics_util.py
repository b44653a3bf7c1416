"""Object orientation from MuJoCo quaternions against scipy's ``Rotation`` (an independent implementation).

MuJoCo stores quaternions as (w, x, y, z); scipy's default order is (x, y, z, w).
"""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim import physics_util


def _mujoco(rotation: Rotation) -> np.ndarray:
    return rotation.as_quat()[:, [3, 0, 1, 2]]


def _designed():
    """Yaw over two full turns (to test unwrapping) about the world z, after a growing tilt about y."""
    t = np.linspace(0.0, 1.0, 400)
    yaw, tilt = 4 * np.pi * t - 0.3, 1.2 * t
    return yaw, tilt, Rotation.from_euler("ZY", np.column_stack([yaw, tilt]))  # intrinsic: R = Rz(yaw) Ry(tilt)


def test_yaw_and_tilt_of_a_designed_motion():
    yaw, tilt, rotation = _designed()
    found_yaw, found_tilt = physics_util.yaw_and_tilt(_mujoco(rotation))
    # Rz(yaw) Ry(tilt) turns the body z axis by exactly tilt from the vertical and heads its x axis at yaw.
    np.testing.assert_allclose(found_tilt, tilt, atol=1e-7)
    np.testing.assert_allclose(found_yaw, yaw - yaw[0], atol=1e-9)  # counted from the first sample


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_yaw_and_tilt_equal_scipy_on_random_orientations(sign):
    rotation = Rotation.random(200, random_state=3)
    # q and -q are the same orientation.
    found_yaw, found_tilt = physics_util.yaw_and_tilt(sign * _mujoco(rotation))
    z_axis, x_axis = rotation.apply([0.0, 0.0, 1.0]), rotation.apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(found_tilt, np.arccos(np.clip(z_axis[:, 2], -1, 1)), atol=1e-7)
    heading = np.arctan2(x_axis[:, 1], x_axis[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (found_yaw - (heading - heading[0])))), 0.0, atol=1e-9)


def test_euler_zyx_equals_scipy():
    rotation = Rotation.from_euler("ZYX", np.column_stack([np.linspace(-3, 3, 50), np.linspace(-1.2, 1.2, 50),
                                                           np.linspace(2.5, -2.5, 50)]))
    expected = rotation.as_euler("ZYX")  # columns z, y, x
    np.testing.assert_allclose(physics_util.euler_zyx(_mujoco(rotation)), expected[:, ::-1], atol=1e-9)


def test_mean_rate_is_the_least_squares_slope_inside_the_window():
    t = np.arange(100) / 10.0
    values = 3.0 * t + np.where(t >= 5.0, 100.0 * (t - 5.0), 0.0)  # slope 3 before 5 s, 103 after
    assert physics_util.mean_rate(t, values, 1.0, 5.0) == pytest.approx(3.0)
    assert physics_util.mean_rate(t, values, 5.0, 9.95) == pytest.approx(103.0)
    assert np.isnan(physics_util.mean_rate(t, values, 2.0, 2.05))  # one sample

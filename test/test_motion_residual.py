"""The one-pass camera residual equals camera_flow, numpy's subtraction and square bit for bit."""

import numpy as np
import pytest
from vspeed_ros.core.motion.motion_evidence import camera_flow
from vspeed_ros.core.motion.residual_kernels import camera_residual


def reference(flow: np.ndarray, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the residual and its square as the evidence computed them before the kernel."""
    residual = np.subtract(flow, camera_flow(transform, flow.shape[:2]))
    return residual, residual[:, :, 0] * residual[:, :, 0] + residual[:, :, 1] * residual[:, :, 1]


@pytest.mark.parametrize('shape', [(1, 1), (3, 7), (120, 160), (361, 641)])
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_camera_residual_is_bit_identical_to_numpy(shape, seed):
    rng = np.random.default_rng(seed)
    flow = (rng.standard_normal(shape + (2,)) * 3.0).astype(np.float32)
    angle, scale = rng.normal(0.0, 0.01), 1.0 + rng.normal(0.0, 0.003)
    c, s = scale * np.cos(angle), scale * np.sin(angle)
    transform = np.array([[c, -s, rng.normal(0.0, 2.0)], [s, c, rng.normal(0.0, 2.0)]])
    residual, squared = camera_residual(flow, transform)
    expected_residual, expected_squared = reference(flow, transform)
    assert residual.dtype == squared.dtype == np.float32
    np.testing.assert_array_equal(residual, expected_residual)
    np.testing.assert_array_equal(squared, expected_squared)


def test_camera_residual_of_the_camera_flow_is_zero():
    transform = np.array([[1.001, -0.002, 0.5], [0.002, 1.001, -0.25]])
    flow = camera_flow(transform, (48, 64))
    residual, squared = camera_residual(flow, transform)
    assert not residual.any() and not squared.any()
    # A non-contiguous flow (a view) gives the same numbers.
    wide = np.zeros((48, 64, 4), np.float32)
    wide[:, :, :2] = flow + 1.0
    np.testing.assert_array_equal(camera_residual(wide[:, :, :2], transform)[1],
                                  reference(wide[:, :, :2].copy(), transform)[1])


def test_camera_residual_rejects_another_layout():
    with pytest.raises(ValueError, match='float32'):
        camera_residual(np.zeros((4, 4, 2), np.float64), np.eye(2, 3))
    with pytest.raises(ValueError, match='float32'):
        camera_residual(np.zeros((4, 4), np.float32), np.eye(2, 3))

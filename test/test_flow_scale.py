"""Tests of ``flow.scale``: flow computed on downscaled frames, returned at full size."""

import cv2
import numpy as np
import pytest

from vspeed_ros.core.flow.estimator import make_flow_estimator
from vspeed_ros.core.pipeline.frame_pipeline import FlowStep
from vspeed_ros.core.pipeline.params import group_options, validate_params

WIDTH, HEIGHT = 320, 240
SHIFT = (4, -2)  # true flow (u, v), px/frame at full resolution


def texture(seed: int = 7, width: int = 400, height: int = 320) -> np.ndarray:
    """Return a smooth seeded random uint8 texture larger than the frames."""
    rng = np.random.default_rng(seed)
    noise = rng.random((height, width)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 2.0)
    smooth -= smooth.min()
    return np.round(255 * smooth / smooth.max()).astype(np.uint8)


def shifted_frames(count: int, width: int = WIDTH, height: int = HEIGHT) -> list[np.ndarray]:
    """Return frames of the texture moving by exactly SHIFT per frame."""
    tex = texture()
    x0, y0 = 40, 40
    du, dv = SHIFT
    # Frame k shows the texture moved by k * (du, dv): I_k(x, y) = I_0(x - k du, y - k dv).
    return [tex[y0 - k * dv:y0 - k * dv + height, x0 - k * du:x0 - k * du + width].copy()
            for k in range(count)]


def interior_median(flow: np.ndarray, margin: int = 24) -> np.ndarray:
    """Return the median (u, v) away from the border."""
    return np.median(flow[margin:-margin, margin:-margin].reshape(-1, 2), axis=0)


def test_half_scale_recovers_the_full_resolution_shift():
    frames = shifted_frames(2)
    step = FlowStep({'flow.scale': 0.5})
    assert step.process(frames[0]) is None
    flow = step.process(frames[1])
    assert flow.shape == (HEIGHT, WIDTH, 2)
    assert flow.dtype == np.float32
    np.testing.assert_allclose(interior_median(flow), SHIFT, atol=0.1)


def test_half_scale_with_warm_start_keeps_the_shift():
    frames = shifted_frames(4)
    step = FlowStep({'flow.scale': 0.5, 'flow.hs_pyramid.warm_start': True})
    flows = [step.process(frame) for frame in frames]
    assert flows[0] is None
    for flow in flows[1:]:
        assert flow.shape == (HEIGHT, WIDTH, 2)
        np.testing.assert_allclose(interior_median(flow), SHIFT, atol=0.1)


@pytest.mark.parametrize('colour', [False, True], ids=['mono', 'bgr'])
def test_scale_one_is_bit_identical_to_the_estimator(colour):
    # FlowStep converts each frame to intensity once and reuses it as the next prev.
    frames = shifted_frames(3)
    if colour:
        frames = [cv2.merge([f, np.roll(f, 3, axis=1), 255 - f]) for f in frames]
    values = validate_params({'flow.scale': 1.0})
    estimator = make_flow_estimator(values['flow.method'],
                                    **group_options(values, f'flow.{values["flow.method"]}'))
    step = FlowStep(values)
    assert step.process(frames[0]) is None
    for prev, image in zip(frames, frames[1:]):
        np.testing.assert_array_equal(step.process(image), estimator.compute(prev, image))


def test_a_bad_frame_is_refused_and_not_remembered():
    frames = shifted_frames(3)
    step = FlowStep({'flow.method': 'dis'})
    reference = FlowStep({'flow.method': 'dis'})
    step.process(frames[0])
    reference.process(frames[0])
    bad = np.full((HEIGHT, WIDTH), np.nan, np.float32)
    with pytest.raises(ValueError, match='NaN'):
        step.process(bad)
    # The next frame pairs with the last good one, as if the bad one never came.
    np.testing.assert_array_equal(step.process(frames[1]), reference.process(frames[1]))


def test_odd_size_maps_back_with_the_size_ratio():
    step = FlowStep({'flow.scale': 0.5, 'flow.method': 'dis'})
    assert step.flow_size(321, 241) == (160, 120)
    frames = shifted_frames(2, width=321, height=241)
    step.process(frames[0])
    flow = step.process(frames[1])
    assert flow.shape == (241, 321, 2)


def test_size_change_restarts_the_sequence():
    step = FlowStep({'flow.scale': 0.5})
    assert step.process(shifted_frames(1)[0]) is None
    # 322 x 242 downscales to 161 x 121, a different full size: no flow across it.
    assert step.process(shifted_frames(1, width=322, height=242)[0]) is None


@pytest.mark.parametrize('value', [0.05, 0.0, -0.5, 1.5, float('nan'), 'half', True])
def test_bad_scale_is_refused(value):
    with pytest.raises(ValueError, match='flow.scale'):
        FlowStep({'flow.scale': value})

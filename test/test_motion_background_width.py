"""The background model of a wide frame on the frame downscaled (background_width)."""

import cv2
import numpy as np
import pytest
from vspeed_ros.core.motion.motion_evidence import MotionEvidence

BOX = (24, 48)
SPEED = 2
# The box enters once the background model has learnt the road (MOG2 learns fast at first).
START = 100
FRAMES = 140


def scene(width: int, height: int, frames: int, seed: int = 0):
    """Yield (flow, image) of a textured road under sensor noise and one box crossing it."""
    rng = np.random.default_rng(seed)
    road = cv2.GaussianBlur(rng.uniform(60, 190, (height, width)).astype(np.float32), (0, 0), 2)
    box = cv2.GaussianBlur(rng.uniform(0, 80, BOX).astype(np.float32), (0, 0), 2)
    top = height // 2 - BOX[0] // 2
    for k in range(frames):
        image = road + rng.normal(0, 2.0, road.shape).astype(np.float32)
        flow = rng.normal(0, 0.05, (height, width, 2)).astype(np.float32)
        left = 40 + SPEED * (k - START)
        if k >= START and left + BOX[1] < width:
            image[top:top + BOX[0], left:left + BOX[1]] = box
            flow[top:top + BOX[0], left:left + BOX[1], 0] = SPEED
        yield flow, cv2.cvtColor(np.clip(image, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


def masks(width: int, height: int, frames: int, background_width: int) -> list[np.ndarray]:
    """Return the evidence masks of the scene."""
    evidence = MotionEvidence(background_width=background_width)
    return [evidence.process(flow, image) for flow, image in scene(width, height, frames)]


@pytest.mark.parametrize('width, factor', [(1280, 2), (1279, 1), (1920, 3), (640, 1), (768, 1)])
def test_factor_is_the_integer_ratio_to_the_width(width, factor):
    assert MotionEvidence(background_width=640).background_factor(width) == factor
    assert MotionEvidence(background_width=0).background_factor(width) == 1


def test_a_frame_narrower_than_twice_the_width_is_modelled_as_before():
    for full, small in zip(masks(320, 160, START + 10, 0), masks(320, 160, START + 10, 200)):
        np.testing.assert_array_equal(full, small)


@pytest.mark.parametrize('background_width', [0, 160])
def test_a_downscaled_model_finds_the_vehicle_the_full_one_finds(background_width):
    # 320x160 frames, background_width 160: the model sees 160x80 frames.
    found = masks(320, 160, FRAMES, background_width)
    full = masks(320, 160, FRAMES, 0)
    top = 80 - BOX[0] // 2
    for k in range(START + 15, FRAMES):
        mask = found[k]
        assert mask.shape == (160, 320) and mask.dtype == np.uint8
        left = 40 + SPEED * (k - START)
        inside = np.s_[top:top + BOX[0], left:left + BOX[1]]
        assert (mask[inside] > 0).mean() > 0.8, k
        # Nothing far from the vehicle.
        outside = mask.copy()
        outside[top - 6:top + BOX[0] + 6, left - 6:left + BOX[1] + 6] = 0
        assert not outside.any(), k
        both = np.logical_and(full[k] > 0, mask > 0).sum()
        either = np.logical_or(full[k] > 0, mask > 0).sum()
        assert both / either > 0.85, k


@pytest.mark.parametrize('bad', [-1, 1.5])
def test_bad_width_is_refused(bad):
    with pytest.raises(ValueError, match='background_width'):
        MotionEvidence(background_width=bad)

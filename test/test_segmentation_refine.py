"""Half-maximum refinement of motion regions: blurred flow steps with known edges."""

import cv2
import numpy as np
import pytest

from vspeed_ros.core.motion.blobs import find_blobs
from vspeed_ros.core.motion.segmentation import MotionSegmenter, refine_half_max


def blurred_square(shape=(80, 100), box=(30, 20, 24, 16), speed=2.0, sigma=3.0):
    """Return the flow of a square moving right, |V| blurred by a Gaussian."""
    magnitude = np.zeros(shape, np.float32)
    x0, y0, w, h = box
    magnitude[y0:y0 + h, x0:x0 + w] = speed
    magnitude = cv2.GaussianBlur(magnitude, (0, 0), sigma)
    flow = np.zeros(shape + (2,), np.float32)
    flow[:, :, 0] = magnitude
    return flow


def box_of(mask):
    """Return the (x0, y0, w, h) box of the non-zero pixels."""
    blobs = find_blobs(mask, None)
    assert len(blobs) == 1
    return tuple(int(blobs[name][0]) for name in ('x0', 'y0', 'w', 'h'))


def test_half_maximum_recovers_the_true_outline_of_a_blurred_step():
    flow = blurred_square()
    magnitude = flow[:, :, 0] ** 2
    spilled = np.where(magnitude >= 0.01, np.uint8(255), np.uint8(0))
    x0, y0, w, h = box_of(spilled)
    assert w > 24 + 8 and h > 16 + 8                    # the spill: several px per side
    refined = refine_half_max(spilled, magnitude, fraction=0.5, percentile=100.0)
    rx0, ry0, rw, rh = box_of(refined)
    # A symmetric blur of a step crosses half its height at the edge: the
    # box comes back to the square's (30, 20, 24, 16) within a pixel.
    assert abs(rx0 - 30) <= 1 and abs(ry0 - 20) <= 1
    assert abs(rw - 24) <= 1 and abs(rh - 16) <= 1


def test_each_region_is_refined_at_its_own_peak():
    slow = blurred_square(box=(10, 10, 20, 20), speed=0.5)
    fast = blurred_square(box=(60, 40, 20, 20), speed=4.0)
    magnitude = (slow[:, :, 0] + fast[:, :, 0]) ** 2
    spilled = np.where(magnitude >= 0.01, np.uint8(255), np.uint8(0))
    refined = refine_half_max(spilled, magnitude, fraction=0.5, percentile=100.0)
    blobs = find_blobs(refined, None)
    assert len(blobs) == 2
    boxes = sorted(tuple(int(b[n]) for n in ('x0', 'y0', 'w', 'h')) for b in blobs)
    for got, true in zip(boxes, [(10, 10, 20, 20), (60, 40, 20, 20)]):
        assert np.abs(np.subtract(got, true)).max() <= 1


def test_segmenter_option_tightens_the_blob():
    flow = blurred_square()
    plain = MotionSegmenter(factor=0.0, floor=0.01).segment(flow)
    tight = MotionSegmenter(factor=0.0, floor=0.01, refine_fraction=0.5,
                            refine_percentile=100.0).segment(flow)
    assert box_of(plain)[2] > 32
    assert abs(box_of(tight)[2] - 24) <= 1
    # The centroid of the symmetric spill and of the tight blob agree.
    c_plain = find_blobs(plain, None)['u'][0]
    c_tight = find_blobs(tight, None)['u'][0]
    assert c_tight == pytest.approx(c_plain, abs=0.5)


def test_empty_mask_is_returned_unchanged():
    mask = np.zeros((10, 12), np.uint8)
    out = refine_half_max(mask, np.ones((10, 12), np.float32))
    assert not out.any()


@pytest.mark.parametrize('kwargs, message', [
    ({'fraction': 0.0}, 'fraction'),
    ({'fraction': 1.0}, 'fraction'),
    ({'percentile': 0.0}, 'percentile'),
])
def test_bad_refinement_arguments(kwargs, message):
    mask = np.zeros((4, 4), np.uint8)
    with pytest.raises(ValueError, match=message):
        refine_half_max(mask, np.zeros((4, 4), np.float32), **kwargs)


def test_bad_shapes_and_segmenter_options():
    with pytest.raises(ValueError, match='must be'):
        refine_half_max(np.zeros((4, 4), np.uint8), np.zeros((4, 5), np.float32))
    with pytest.raises(ValueError, match='refine_fraction'):
        MotionSegmenter(refine_fraction=1.5)
    with pytest.raises(ValueError, match='refine_percentile'):
        MotionSegmenter(refine_percentile=0.0)

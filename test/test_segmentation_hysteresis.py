"""Hysteresis of the motion threshold: regions grown from strong pixels, with known outlines."""

import numpy as np
import pytest

from vspeed_ros.core.motion.blobs import find_blobs
from vspeed_ros.core.motion.segmentation import hysteresis_mask, MotionSegmenter


def boxes_of(mask):
    """Return the sorted (x0, y0, w, h) boxes of a mask's blobs."""
    blobs = find_blobs(mask, None)
    return sorted(tuple(int(b[n]) for n in ('x0', 'y0', 'w', 'h')) for b in blobs)


def test_weak_regions_are_kept_whole_only_where_they_hold_a_strong_pixel():
    weak = np.zeros((40, 60), np.uint8)
    weak[5:15, 5:25] = 255          # holds the strong pixel below
    weak[25:35, 30:50] = 255        # no strong pixel: dropped
    strong = np.zeros_like(weak)
    strong[8, 10] = 255
    out = hysteresis_mask(strong, weak)
    assert out.dtype == np.uint8
    assert boxes_of(out) == [(5, 5, 20, 10)]
    assert int(out[5:15, 5:25].min()) == 255 and int(out[25:, :].max()) == 0


def test_strong_pixels_outside_the_weak_mask_still_count():
    weak = np.zeros((20, 20), np.uint8)
    strong = np.zeros_like(weak)
    strong[3:6, 3:6] = 255
    assert boxes_of(hysteresis_mask(strong, weak)) == [(3, 3, 3, 3)]


def test_mismatched_masks_are_refused():
    with pytest.raises(ValueError, match='one size'):
        hysteresis_mask(np.zeros((4, 4), np.uint8), np.zeros((4, 5), np.uint8))


def slow_vehicle_scene():
    """
    Return ``|V|^2`` of a fast vehicle and a slow one whose core alone passes.

    The frame mean is known, so the threshold ``T = factor * mean`` is too.
    """
    magnitude = np.zeros((100, 120), np.float32)
    magnitude[10:40, 10:40] = 9.0       # fast vehicle: 3 px/frame
    magnitude[60:80, 70:100] = 1.0      # slow vehicle body: 1 px/frame
    magnitude[68:72, 83:87] = 4.0       # its textured core, above T
    return magnitude


def test_segmenter_grows_the_slow_vehicle_to_its_outline():
    magnitude = slow_vehicle_scene()
    mean = float(magnitude.mean())
    factor = 2.0 / mean                 # T = 2: the slow body (1.0) is below it
    options = {'factor': factor, 'floor': 0.01, 'median_size': 1, 'close_size': 0,
               'open_size': 0}
    plain = MotionSegmenter(**options).segment(magnitude)
    assert boxes_of(plain) == [(10, 10, 30, 30), (83, 68, 4, 4)]
    # low = 0.4 T = 0.8 <= 1.0: the whole slow body joins its core.
    grown = MotionSegmenter(low_factor=0.4, **options).segment(magnitude)
    assert boxes_of(grown) == [(10, 10, 30, 30), (70, 60, 30, 20)]


def test_segmenter_hysteresis_adds_no_region_without_a_strong_pixel():
    magnitude = slow_vehicle_scene()
    magnitude[68:72, 83:87] = 1.0       # no core above T any more
    factor = 2.0 / float(magnitude.mean())
    options = {'factor': factor, 'floor': 0.01, 'median_size': 1, 'close_size': 0,
               'open_size': 0}
    grown = MotionSegmenter(low_factor=0.4, **options).segment(magnitude)
    assert boxes_of(grown) == [(10, 10, 30, 30)]


def test_hysteresis_never_goes_below_the_floor():
    magnitude = slow_vehicle_scene()
    factor = 2.0 / float(magnitude.mean())
    # low = max(0.4 * 2, 1.5) = 1.5 > 1.0: the slow body stays out.
    options = {'factor': factor, 'floor': 1.5, 'median_size': 1, 'close_size': 0,
               'open_size': 0}
    grown = MotionSegmenter(low_factor=0.4, **options).segment(magnitude)
    assert boxes_of(grown) == [(10, 10, 30, 30), (83, 68, 4, 4)]


@pytest.mark.parametrize('low_factor', [0.0, -0.5, 1.5, float('nan')])
def test_bad_low_factor_is_refused(low_factor):
    with pytest.raises(ValueError, match='low_factor'):
        MotionSegmenter(low_factor=low_factor)

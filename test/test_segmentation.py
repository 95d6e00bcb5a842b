"""Motion segmentation: the seed's threshold, filters and ROI on known flow fields."""

import numpy as np
import pytest

from vspeed_ros.core.flow import make_flow_estimator
from vspeed_ros.core.flow.synthetic import shifted_pair, vehicle_pair
from vspeed_ros.core.motion.blobs import find_blobs
from vspeed_ros.core.motion.segmentation import MotionSegmenter


def moving_box(shape=(60, 80), box=(20, 15, 30, 20), flow=(3.0, 0.0)):
    """Return a zero flow field with one rectangle of constant flow."""
    field = np.zeros(shape + (2,), np.float32)
    x0, y0, w, h = box
    field[y0:y0 + h, x0:x0 + w] = flow
    return field


def raw_segmenter(**kwargs):
    """Return a segmenter without filters, so the threshold alone is seen."""
    return MotionSegmenter(median_size=1, close_size=0, open_size=0, **kwargs)


def test_threshold_is_factor_times_running_mean():
    seg = raw_segmenter(factor=0.5, floor=0.0)
    first = moving_box()                          # |V|^2 = 9 on 600 of 4800 px
    second = moving_box(flow=(0.0, 2.0))          # |V|^2 = 4 on 600 px
    seg.segment(first)
    assert seg.threshold == pytest.approx(0.5 * 9 * 600 / 4800)
    mask = seg.segment(second)
    # Running mean over both frames: (1.125 + 0.5) / 2.
    assert seg.threshold == pytest.approx(0.5 * (1.125 + 0.5) / 2)
    assert mask.dtype == np.uint8 and set(np.unique(mask)) == {0, 255}
    assert np.array_equal(mask > 0, np.linalg.norm(second, axis=2) > 0)


def test_exponential_running_mean_and_reset():
    seg = raw_segmenter(factor=1.0, floor=0.0, running_weight=0.25)
    seg.segment(moving_box())                     # M = 1.125
    seg.segment(np.zeros((60, 80, 2), np.float32))
    assert seg.threshold == pytest.approx(0.75 * 1.125)
    seg.reset()
    seg.segment(moving_box(flow=(0.0, 2.0)))
    assert seg.threshold == pytest.approx(0.5)


def test_floor_keeps_static_scene_empty():
    seg = MotionSegmenter(floor=0.25)
    noise = np.random.default_rng(0).normal(0, 0.1, (60, 80, 2)).astype(np.float32)
    mask = seg.segment(noise)
    assert seg.threshold == 0.25 and not mask.any()


def test_median_removes_salt_and_pepper():
    field = moving_box()
    rng = np.random.default_rng(1)
    rows, cols = rng.integers(0, 60, 40), rng.integers(55, 80, 40)
    field[rows, cols] = (3.0, 0.0)                # isolated specks right of the box
    mask = MotionSegmenter(median_size=5, close_size=0, open_size=0, floor=1.0).segment(field)
    assert not mask[:, 55:].any()
    assert mask[17:33, 22:48].all()


def test_closing_joins_a_split_vehicle():
    field = moving_box()
    field[:, 34:36] = 0.0                          # a 2 px gap through the box
    seg = MotionSegmenter(median_size=1, close_size=5, open_size=0, floor=1.0)
    assert len(find_blobs(seg.segment(field), field, min_area=1)) == 1
    seg = raw_segmenter(floor=1.0)
    assert len(find_blobs(seg.segment(field), field, min_area=1)) == 2


def test_roi_polygon_masks_motion_outside():
    roi = [(0, 0), (39, 0), (39, 59), (0, 59)]    # the left half, columns 0..39
    seg = raw_segmenter(floor=1.0, roi=roi)
    mask = seg.segment(moving_box())
    assert mask[15:35, 20:40].all() and not mask[:, 40:].any()
    assert seg.roi_mask((60, 80)).sum() == 40 * 60 * 255
    assert raw_segmenter().roi_mask((60, 80)) is None


def test_nan_flow_counts_as_static():
    field = moving_box()
    field[0:10, 0:10] = np.nan
    mask = raw_segmenter(floor=1.0).segment(field)
    assert not mask[0:10, 0:10].any() and mask[15:35, 20:50].all()


def test_zero_motion_gives_no_blobs():
    prev, _ = shifted_pair((60, 80), (0.0, 0.0), seed=3)
    flow = make_flow_estimator('hs_pyramid').compute(prev, prev.copy())
    assert len(find_blobs(MotionSegmenter().segment(flow), flow, min_area=1)) == 0


def test_vehicle_found_end_to_end():
    prev, next_, truth = vehicle_pair((120, 160), box=(40, 45, 48, 30), speed=4)
    flow = make_flow_estimator('hs_pyramid').compute(prev, next_)
    blobs = find_blobs(MotionSegmenter().segment(flow), flow, min_area=100)
    assert len(blobs) == 1
    # The vehicle's centre in the first frame is (63.5, 59.5).
    assert abs(blobs['u'][0] - 63.5) <= 3 and abs(blobs['v'][0] - 59.5) <= 3
    # The blob also holds the smoothed flow just outside the vehicle (the
    # seed's threshold is low), which pulls the mean below 4 px/frame.
    assert 3.0 <= blobs['flow_u'][0] <= 4.1
    assert abs(blobs['flow_v'][0]) <= 0.2


@pytest.mark.parametrize('kwargs, message', [
    ({'factor': -1.0}, 'factor'),
    ({'floor': float('nan')}, 'floor'),
    ({'running_weight': 0.0}, 'running_weight'),
    ({'median_size': 4}, 'median_size'),
    ({'close_size': -1}, 'close_size'),
    ({'roi': [(0, 0), (1, 1)]}, 'roi'),
    ({'roi': [(0, 0), (1, np.nan), (2, 0)]}, 'roi'),
])
def test_bad_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MotionSegmenter(**kwargs)


@pytest.mark.parametrize('flow, message', [
    (np.zeros((4, 4, 3), np.float32), 'expected shape'),
    (np.zeros((4, 4, 2), np.int16), 'float'),
    (np.zeros((0, 4, 2), np.float32), 'empty'),
])
def test_bad_flow(flow, message):
    with pytest.raises(ValueError, match=message):
        MotionSegmenter().segment(flow)

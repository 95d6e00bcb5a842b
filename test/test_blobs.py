"""Blob analysis on synthetic masks with exact centroids, boxes and areas."""

import numpy as np
import pytest
from scipy import ndimage

from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.motion.blobs import find_blobs


def mask_with(*boxes, shape=(60, 80)):
    """Return a uint8 mask with filled (x0, y0, w, h) rectangles."""
    mask = np.zeros(shape, np.uint8)
    for x0, y0, w, h in boxes:
        mask[y0:y0 + h, x0:x0 + w] = 255
    return mask


def test_exact_centroid_box_area_and_mean_flow():
    mask = mask_with((10, 20, 6, 4))
    flow = np.zeros((60, 80, 2), np.float32)
    flow[20:24, 10:16] = (2.0, -1.0)
    flow[20, 10] = (8.0, 5.0)                      # one pixel pulls the mean
    blobs = find_blobs(mask, flow, min_area=1)
    assert blobs.dtype == BLOB_DTYPE and len(blobs) == 1
    blob = blobs[0]
    assert (blob['u'], blob['v']) == (12.5, 21.5)
    assert (blob['x0'], blob['y0'], blob['w'], blob['h'], blob['area']) == (10, 20, 6, 4, 24)
    assert blob['flow_u'] == pytest.approx((23 * 2.0 + 8.0) / 24)
    assert blob['flow_v'] == pytest.approx((23 * -1.0 + 5.0) / 24)
    assert blob['clipped'] == 0


def test_l_shape_centroid():
    mask = mask_with((10, 10, 4, 2), (10, 12, 2, 2))    # 8 + 4 pixels
    blob = find_blobs(mask, None, min_area=1)[0]
    cols, rows = np.nonzero(mask.T)
    assert blob['area'] == 12
    assert blob['u'] == pytest.approx(cols.mean()) and blob['v'] == pytest.approx(rows.mean())
    assert (blob['w'], blob['h']) == (4, 4)
    assert (blob['flow_u'], blob['flow_v']) == (0.0, 0.0)


def test_touching_vehicles_merge_separate_ones_do_not():
    touching = mask_with((10, 10, 10, 8), (20, 12, 10, 8))
    separate = mask_with((10, 10, 10, 8), (21, 12, 10, 8))
    diagonal = mask_with((10, 10, 5, 5), (15, 15, 5, 5))  # corner contact: 8-connected
    assert len(find_blobs(touching, None, min_area=1)) == 1
    assert find_blobs(touching, None, min_area=1)['area'][0] == 160
    two = find_blobs(separate, None, min_area=1)
    assert len(two) == 2 and list(two['x0']) == [10, 21]
    assert len(find_blobs(diagonal, None, min_area=1)) == 1


def test_min_and_max_area_filter():
    mask = mask_with((2, 2, 3, 3), (20, 20, 10, 10), (40, 5, 20, 20))
    areas = find_blobs(mask, None, min_area=10, max_area=200)['area']
    assert list(areas) == [100]
    assert len(find_blobs(mask, None, min_area=1)) == 3
    assert len(find_blobs(mask, None, min_area=401)) == 0


def test_image_border_and_roi_clip():
    mask = mask_with((0, 10, 5, 5), (30, 10, 10, 10), (60, 40, 10, 10))
    roi = np.zeros((60, 80), np.uint8)
    roi[:, :65] = 255                               # the third box is cut by the ROI edge
    blobs = find_blobs(mask, None, min_area=1, roi_mask=roi)
    assert list(blobs['clipped']) == [1, 0, 1]
    assert blobs['w'][2] == 5 and blobs['area'][2] == 50
    assert list(find_blobs(mask, None, min_area=1)['clipped']) == [1, 0, 0]


def test_a_border_margin_clips_blobs_that_near_the_border_or_the_roi_edge():
    # Boxes 2 px from the left, 2 px inside the ROI edge, 3 px from the bottom
    # (in the table's order: by the row of their first pixel).
    mask = mask_with((2, 10, 5, 5), (50, 20, 10, 10), (30, 47, 10, 10))
    roi = np.zeros((60, 80), np.uint8)
    roi[:, :62] = 255
    assert list(find_blobs(mask, None, roi_mask=roi)['clipped']) == [0, 0, 0]
    assert list(find_blobs(mask, None, roi_mask=roi, border_px=2)['clipped']) == [1, 1, 0]
    assert list(find_blobs(mask, None, roi_mask=roi, border_px=3)['clipped']) == [1, 1, 1]


def test_nan_flow_ignored_in_mean_and_bool_mask():
    mask = mask_with((10, 10, 2, 2)) > 0
    flow = np.zeros((60, 80, 2), np.float32)
    flow[10:12, 10:12] = (1.0, 1.0)
    flow[10, 10] = np.nan
    blob = find_blobs(mask, flow, min_area=1)[0]
    assert (blob['flow_u'], blob['flow_v'], blob['area']) == (1.0, 1.0, 4)


@pytest.mark.parametrize('seed', range(4))
def test_random_masks_match_scipy_labelling(seed):
    # Blobs anywhere (borders, corners, a small cluster far from the origin) against
    # an independent labelling: scipy's, 8-connected (its order is by first pixel).
    rng = np.random.default_rng(seed)
    shape = (90, 120)
    mask = (ndimage.gaussian_filter(rng.random(shape), 1.5) > 0.55).astype(np.uint8)
    if seed == 3:
        mask[:] = 0
        mask[50:53, 70:75] = 1
        mask[60, 100] = 1
    flow = rng.normal(size=shape + (2,)).astype(np.float32)
    roi = np.zeros(shape, np.uint8)
    roi[5:85, 3:110] = 1
    labels, count = ndimage.label(mask * roi, structure=np.ones((3, 3)))
    blobs = find_blobs(mask, flow, min_area=1, roi_mask=roi)
    assert len(blobs) == count > 0
    inner = ndimage.binary_erosion(roi, np.ones((3, 3)), border_value=1)
    for k in range(1, count + 1):
        rows, cols = np.nonzero(labels == k)
        blob, = blobs[(blobs['x0'] == cols.min()) & (blobs['y0'] == rows.min())
                      & (blobs['area'] == rows.size)]
        assert blob['area'] == rows.size
        assert blob['u'] == pytest.approx(cols.mean()) and blob['v'] == pytest.approx(rows.mean())
        assert (blob['x0'], blob['y0']) == (cols.min(), rows.min())
        assert (blob['w'], blob['h']) == (np.ptp(cols) + 1, np.ptp(rows) + 1)
        assert blob['flow_u'] == pytest.approx(flow[rows, cols, 0].mean(), abs=1e-5)
        assert blob['flow_v'] == pytest.approx(flow[rows, cols, 1].mean(), abs=1e-5)
        at_edge = (cols.min() == 0 or rows.min() == 0 or cols.max() == shape[1] - 1
                   or rows.max() == shape[0] - 1 or not inner[rows, cols].all())
        assert blob['clipped'] == at_edge


def test_empty_mask_gives_empty_table():
    blobs = find_blobs(np.zeros((8, 8), np.uint8), None, min_area=1)
    assert blobs.dtype == BLOB_DTYPE and len(blobs) == 0


@pytest.mark.parametrize('mask, flow, kwargs, message', [
    (np.zeros((8, 8), np.float32), None, {}, 'dtype'),
    (np.zeros((0, 8), np.uint8), None, {}, 'non-empty'),
    (np.zeros((8, 8), np.uint8), np.zeros((8, 9, 2), np.float32), {}, 'match the mask'),
    (np.zeros((8, 8), np.uint8), None, {'roi_mask': np.zeros((9, 8), np.uint8)}, 'differs'),
    (np.zeros((8, 8), np.uint8), None, {'min_area': 10, 'max_area': 5}, 'min_area'),
    (np.zeros((8, 8), np.uint8), None, {'border_px': -1}, 'border_px'),
])
def test_bad_input(mask, flow, kwargs, message):
    with pytest.raises(ValueError, match=message):
        find_blobs(mask, flow, **kwargs)

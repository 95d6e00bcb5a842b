"""
Blob analysis of a motion mask: one table row per moving region.

Connected regions (8-connectivity) are labelled with OpenCV's Grana
block-based algorithm (``CCL_GRANA``) inside the bounding box of the moving
pixels, which also returns each region's area, bounding box and centroid;
the mean flow inside each region is a weighted ``bincount`` over the labels.
"""

import cv2
import numpy as np

from vspeed_ros.core.formats.tables import BLOB_DTYPE, empty_blobs


def _check_mask(mask: np.ndarray) -> np.ndarray:
    if not isinstance(mask, np.ndarray):
        raise ValueError(f'mask: expected a numpy array, got {type(mask).__name__}')
    if mask.ndim != 2 or mask.shape[0] == 0 or mask.shape[1] == 0:
        raise ValueError(f'mask: expected a non-empty (H, W) array, got shape {mask.shape}')
    if mask.dtype == np.bool_:
        return mask.view(np.uint8)
    if mask.dtype != np.uint8:
        raise ValueError(f'mask: expected dtype uint8 or bool, got {mask.dtype}')
    return mask


def find_blobs(mask: np.ndarray, flow: np.ndarray | None, *, min_area: int = 1,
               max_area: int | None = None, roi_mask: np.ndarray | None = None,
               border_px: int = 0) -> np.ndarray:
    """
    Find the connected moving regions of a mask and measure them.

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 (non-zero = moving) or bool motion mask.
    flow : numpy.ndarray or None
        ``(H, W, 2)`` flow in px/frame for the mean flow of each blob
        (NaN pixels ignored); None gives zero mean flow.
    min_area, max_area : int
        Blobs with fewer than ``min_area`` or more than ``max_area`` pixels
        are dropped (``max_area=None``: no upper limit).
    roi_mask : numpy.ndarray or None
        ``(H, W)`` uint8/bool region of interest: motion outside is ignored
        and a blob touching its boundary is marked ``clipped``.
    border_px : int
        A blob whose box comes within this many pixels of the image border
        (or of the ROI boundary) is ``clipped`` too: the flow and the
        filters fade near a border, so a vehicle half out of view often
        leaves a gap there.

    Returns
    -------
    numpy.ndarray
        Structured array of :data:`vspeed_ros.core.formats.tables.BLOB_DTYPE`, one
        row per blob, in the label order of Grana's algorithm on the whole
        frame (by the 2x2 block holding a blob's first pixel, top to bottom
        and left to right). ``u, v`` is the centroid of the blob's
        pixels, ``x0, y0, w, h`` its bounding box, ``clipped`` 1 when it
        touches the image border or the ROI boundary (within ``border_px``).

    Raises
    ------
    ValueError
        On malformed inputs or sizes that differ.

    """
    mask = _check_mask(mask)
    height, width = mask.shape
    if int(border_px) != border_px or border_px < 0:
        raise ValueError(f'border_px: expected an integer >= 0, got {border_px}')
    if min_area < 0 or (max_area is not None and max_area < min_area):
        raise ValueError(f'min_area/max_area: need 0 <= min_area <= max_area, got '
                         f'{min_area}, {max_area}')
    if flow is not None:
        if not isinstance(flow, np.ndarray) or flow.shape != (height, width, 2):
            shape = getattr(flow, 'shape', None)
            raise ValueError(f'flow: expected shape {(height, width, 2)} to match the mask, '
                             f'got {shape}')
    border = None
    if roi_mask is not None:
        roi = _check_mask(roi_mask)
        if roi.shape != mask.shape:
            raise ValueError(f'roi_mask: shape {roi.shape} differs from the mask {mask.shape}')
        roi = np.where(roi > 0, np.uint8(1), np.uint8(0))
        mask = cv2.bitwise_and(mask, mask, mask=roi)
        # ROI boundary band: ROI pixels with a neighbour outside the ROI
        # (inside the image; the image border is tested from the box).
        side = 2 * int(border_px) + 3
        eroded = cv2.erode(roi, np.ones((side, side), np.uint8),
                           borderType=cv2.BORDER_REPLICATE)
        border = roi > eroded
    # Label only the bounding box of the moving pixels (vehicles cover a small part
    # of a frame), its corner on even coordinates so that Grana's 2x2 blocks, and the
    # label order, are those of the whole frame; positions are shifted back below.
    left, top, box_w, box_h = cv2.boundingRect(mask)
    if box_w == 0 or box_h == 0:
        return empty_blobs()
    box_w, box_h = box_w + (left & 1), box_h + (top & 1)
    left, top = left & ~1, top & ~1
    rows, cols = slice(top, top + box_h), slice(left, left + box_w)
    count, labels, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(
        np.ascontiguousarray(mask[rows, cols]), 8, cv2.CV_32S, cv2.CCL_GRANA)
    if count <= 1:
        return empty_blobs()
    # Label 0 is the background.
    area = stats[1:, cv2.CC_STAT_AREA]
    keep = area >= min_area
    if max_area is not None:
        keep &= area <= max_area
    if not keep.any():
        return empty_blobs()
    blobs = np.zeros(int(keep.sum()), dtype=BLOB_DTYPE)
    selected = np.flatnonzero(keep) + 1
    x0 = stats[selected, cv2.CC_STAT_LEFT] + left
    y0 = stats[selected, cv2.CC_STAT_TOP] + top
    w = stats[selected, cv2.CC_STAT_WIDTH]
    h = stats[selected, cv2.CC_STAT_HEIGHT]
    blobs['u'] = centroids[selected, 0] + left
    blobs['v'] = centroids[selected, 1] + top
    blobs['x0'], blobs['y0'], blobs['w'], blobs['h'] = x0, y0, w, h
    blobs['area'] = stats[selected, cv2.CC_STAT_AREA]
    if flow is not None:
        # Only the pixels inside some blob are gathered.
        inside = labels > 0
        label_of = labels[inside]
        u = flow[rows, cols, 0][inside]
        v = flow[rows, cols, 1][inside]
        finite = np.isfinite(u) & np.isfinite(v)
        label_of, u, v = label_of[finite], u[finite], v[finite]
        # Mean flow of blob b = sum of the flow over its valid pixels / their count.
        n = np.bincount(label_of, minlength=count)[selected]
        su = np.bincount(label_of, weights=u, minlength=count)[selected]
        sv = np.bincount(label_of, weights=v, minlength=count)[selected]
        safe = np.maximum(n, 1)
        blobs['flow_u'] = np.where(n > 0, su / safe, 0.0)
        blobs['flow_v'] = np.where(n > 0, sv / safe, 0.0)
    m = int(border_px)
    clipped = (x0 <= m) | (y0 <= m) | (x0 + w >= width - m) | (y0 + h >= height - m)
    if border is not None:
        on_border = np.bincount(labels[border[rows, cols]], minlength=count) > 0
        clipped |= on_border[selected]
    blobs['clipped'] = clipped
    return blobs

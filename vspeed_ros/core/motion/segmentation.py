"""
Motion segmentation, the seed's "Thresholding and Region Filtering" block.

For every frame the squared flow magnitude ``|V|^2`` is compared with a
threshold made of the mean velocity of the frame and its running mean over
time, as the seed computes them (a Mean block over the frame feeding a
running Mean block)::

    m_k = mean over the frame of |V|^2                   (frame mean)
    M_k = (m_1 + ... + m_k) / k                          (running mean)
      or M_k = (1 - w) M_(k-1) + w m_k                   (running_weight w)
    T_k = max(factor * M_k, floor)
    mask = |V|^2 >= T_k
      or, with hysteresis (low_factor l < 1), every connected region of
      |V|^2 >= max(l T_k, floor) that holds a pixel of |V|^2 >= T_k

followed by a median filter against salt-and-pepper noise, a morphological
closing (joins the parts of one vehicle) and opening (drops specks), and an
optional region-of-interest polygon.

Horn-Schunck's smoothness term spreads a vehicle's flow beyond its outline,
so the thresholded region grows with the vehicle's image speed. Each region
is then tightened to its half maximum (:func:`refine_half_max`): a step of
height ``P`` blurred by a symmetric kernel crosses ``P / 2`` at the step's
edge, so within each region only pixels with ``|V| >= fraction * P`` stay,
``P`` a robust peak (a high percentile) of ``|V|`` in the region.

One threshold for the whole frame cuts slow vehicles short: the running mean
is raised by the fast, near ones, and a far vehicle's flow (or the middle of
a large, textureless truck side) lies partly below it, so its blob keeps
only a fragment that wanders over the vehicle. Hysteresis
(:func:`hysteresis_mask`, as in Canny's edge detector) keeps the whole
region above a lower threshold wherever it holds a pixel above ``T_k``.

With a calibration the threshold is in road units instead
(:class:`vspeed_ros.core.camera.road_scale.RoadScale`): every pixel's image motion
``V`` is turned into its road speed ``S = |J V| / dt`` (``J`` the
image-to-road Jacobian, ``dt`` the frame interval) and::

    P = {|V|^2 >= road_pixel_floor}         (above the flow's noise, in pixels)
    r_k = mean of S^2 over P,  M_k its running mean (as above)
    T_k = max(road_factor * M_k, road_floor^2)                  ((m/s)^2)
    mask = (S^2 >= T_k) and P

so a far vehicle, whose few pixels of motion are as many metres per second
as a near one's, passes the same threshold. The mean is over ``P`` only:
near the horizon a pixel covers metres of road and the flow's noise there
would otherwise dominate it. Hysteresis and refinement then work on ``S^2``.

A low threshold in the far field also lets in the flow's own noise where the
background makes it (aliased texture, brightness drift), and that noise is
persistent at the same pixels while vehicles pass. A per-pixel noise level
``B`` is tracked as the running median of ``|V|^2`` by the approximate-median
update (McFarlane and Schofield, 1995), which vehicles occupying a pixel less
than half the time do not move::

    B <- B + step * sign(|V|^2 - B)
    mask &= |V|^2 >= noise_factor * B        (noise_factor 0: off)
"""

from typing import Callable

import cv2
import numpy as np


class MotionSegmenter:
    """
    Turn flow fields into binary motion masks, one frame after another.

    Parameters
    ----------
    factor : float
        Threshold as a multiple of the running mean of ``|V|^2``; the seed
        uses 0.5.
    floor : float
        Absolute lower bound of the threshold, px^2/frame^2 (keeps a static
        scene, whose mean is noise, from turning into motion).
    running_weight : float or None
        ``None``: running mean over all frames since the last reset (the
        seed's). A value ``w`` in (0, 1]: exponential running mean with
        weight ``w`` for the newest frame (time constant ``1/w`` frames).
    median_size : int
        Side of the median filter, odd, 1 disables.
    close_size, open_size : int
        Sides of the square structuring elements of the closing and the
        opening, 0 or 1 disables.
    roi : array_like or None
        ``(N, 2)`` polygon ``(u, v)`` in pixels; motion outside is ignored.
    refine_fraction : float
        Half-maximum refinement of each region (:func:`refine_half_max`):
        keep pixels with ``|V| >= refine_fraction * peak``; 0 disables, 0.5
        is the half maximum.
    refine_percentile : float
        Percentile of ``|V|`` in a region taken as its peak.
    low_factor : float
        Hysteresis: regions of ``|V|^2 >= max(low_factor * T_k, floor)``
        that hold a pixel of ``|V|^2 >= T_k`` are kept whole; 1 disables.
    road_factor : float
        Road-unit threshold (when :meth:`segment` is given road speeds): a
        multiple of the running mean of the squared road speed; 0 leaves
        only ``road_floor``.
    road_floor : float
        Lowest road speed counted as motion, m/s (road-unit threshold).
    road_pixel_floor : float
        Road-unit threshold: lowest ``|V|^2`` counted as motion,
        (px/frame)^2 (the flow's noise floor; replaces ``floor``).
    noise_factor : float
        A pixel moves only where ``|V|^2 >= noise_factor * B``, ``B`` its
        running median of ``|V|^2``; 0 disables.
    noise_step : float
        Step of the running median per frame, (px/frame)^2.

    Raises
    ------
    ValueError
        On an out-of-range parameter or a malformed polygon.

    """

    def __init__(self, *, factor: float = 0.5, floor: float = 0.25,
                 running_weight: float | None = None, median_size: int = 5,
                 close_size: int = 5, open_size: int = 3,
                 roi: np.ndarray | list | None = None, refine_fraction: float = 0.0,
                 refine_percentile: float = 90.0, low_factor: float = 1.0,
                 road_factor: float = 0.0, road_floor: float = 5.0,
                 road_pixel_floor: float = 0.5,
                 noise_factor: float = 0.0, noise_step: float = 0.02) -> None:
        if not np.isfinite(factor) or factor < 0:
            raise ValueError(f'factor must be finite and >= 0, got {factor}')
        if not np.isfinite(floor) or floor < 0:
            raise ValueError(f'floor must be finite and >= 0, got {floor}')
        if running_weight is not None and not 0.0 < running_weight <= 1.0:
            raise ValueError(f'running_weight must be in (0, 1] or None, got {running_weight}')
        check_filter_sizes(median_size, close_size, open_size)
        if not 0.0 <= refine_fraction < 1.0:
            raise ValueError(f'refine_fraction must be in [0, 1), got {refine_fraction}')
        if not 0.0 < refine_percentile <= 100.0:
            raise ValueError(f'refine_percentile must be in (0, 100], got {refine_percentile}')
        if not 0.0 < low_factor <= 1.0:
            raise ValueError(f'low_factor must be in (0, 1], got {low_factor}')
        for name, value in (('road_factor', road_factor), ('road_floor', road_floor),
                            ('road_pixel_floor', road_pixel_floor),
                            ('noise_factor', noise_factor), ('noise_step', noise_step)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f'{name} must be finite and >= 0, got {value}')
        self.road_factor = float(road_factor)
        self.road_floor = float(road_floor)
        self.road_pixel_floor = float(road_pixel_floor)
        self.noise_factor = float(noise_factor)
        self.noise_step = float(noise_step)
        self.factor = float(factor)
        self.low_factor = float(low_factor)
        self.floor = float(floor)
        self.refine_fraction = float(refine_fraction)
        self.refine_percentile = float(refine_percentile)
        self.running_weight = running_weight
        self.median_size = int(median_size)
        self._close = structuring_element(int(close_size))
        self._open = structuring_element(int(open_size))
        self.roi = None if roi is None else self._check_polygon(roi)
        self._roi_cache: tuple[tuple[int, int], np.ndarray] | None = None
        self.reset()

    @staticmethod
    def _check_polygon(roi) -> np.ndarray:
        try:
            polygon = np.asarray(roi, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f'roi: not a numeric (N, 2) polygon: {err}') from err
        if polygon.ndim != 2 or polygon.shape[1] != 2 or polygon.shape[0] < 3:
            raise ValueError(f'roi: expected an (N, 2) polygon with N >= 3, got shape '
                             f'{polygon.shape}')
        if not np.isfinite(polygon).all():
            raise ValueError('roi: polygon contains NaN or infinite coordinates')
        return polygon

    def reset(self) -> None:
        """Forget the running mean (start of a new sequence)."""
        self._running_mean = 0.0
        self._frames = 0
        #: Per-pixel running median of |V|^2 (noise level), (px/frame)^2.
        self.noise_level: np.ndarray | None = None
        #: Threshold used on the last frame, px^2/frame^2 or (m/s)^2 in road
        #: units (diagnostics).
        self.threshold = float('nan')

    def roi_mask(self, shape: tuple[int, ...]) -> np.ndarray | None:
        """
        Return the region of interest rasterised for an image size.

        Parameters
        ----------
        shape : tuple of int
            ``(H, W)`` (further entries are ignored).

        Returns
        -------
        numpy.ndarray or None
            ``(H, W)`` uint8 mask, 255 inside the polygon, or None when no
            ROI is set.

        """
        if self.roi is None:
            return None
        size = (int(shape[0]), int(shape[1]))
        if self._roi_cache is None or self._roi_cache[0] != size:
            mask = np.zeros(size, np.uint8)
            cv2.fillPoly(mask, [np.round(self.roi).astype(np.int32)], 255)
            self._roi_cache = (size, mask)
        return self._roi_cache[1]

    def segment(self, flow: np.ndarray, road_speed2: np.ndarray | None = None) -> np.ndarray:
        """
        Segment one frame's flow into moving and static pixels.

        Parameters
        ----------
        flow : numpy.ndarray
            ``(H, W, 2)`` flow in px/frame, or ``(H, W)`` ``|V|^2`` directly.
            NaN (invalid) pixels count as static.
        road_speed2 : numpy.ndarray, optional
            ``(H, W)`` squared road speed of each pixel's motion, (m/s)^2
            (:meth:`RoadScale.speed_squared`): the threshold is then
            ``max(road_factor * M_k, road_floor^2)`` on it, and ``floor`` on
            ``|V|^2``. None: the threshold is on ``|V|^2`` (px/frame)^2.

        Returns
        -------
        numpy.ndarray
            ``(H, W)`` uint8 mask, 255 where moving, 0 elsewhere.

        Raises
        ------
        ValueError
            If the input has the wrong shape or dtype or is empty.

        """
        magnitude = self._magnitude(flow)
        factor, floor, noise = self.factor, self.floor, None
        if road_speed2 is not None:
            if road_speed2.shape != magnitude.shape:
                raise ValueError(f'road_speed2: shape {road_speed2.shape} differs from the '
                                 f'flow {magnitude.shape[:2]}')
            # Road units: P = |V|^2 >= road_pixel_floor (the flow's noise in pixels).
            noise = cv2.compare(magnitude, self.road_pixel_floor, cv2.CMP_GE)
        if self.noise_factor > 0.0:
            above = cv2.compare(magnitude, self._update_noise(magnitude), cv2.CMP_GE)
            noise = above if noise is None else cv2.bitwise_and(noise, above)
        if road_speed2 is not None:
            magnitude = road_speed2.astype(np.float32, copy=False)
            factor, floor = self.road_factor, self.road_floor * self.road_floor
            # r_k: mean of S^2 over P (0 when nothing moves).
            frame_mean = cv2.mean(magnitude, mask=noise)[0] if cv2.countNonZero(noise) else 0.0
        else:
            # Frame mean m_k of |V|^2; NaN (invalid) pixels count as static.
            frame_mean = cv2.mean(magnitude)[0]
            if not np.isfinite(frame_mean):
                magnitude = np.nan_to_num(magnitude, nan=0.0, posinf=0.0)
                frame_mean = cv2.mean(magnitude)[0]
        self._frames += 1
        if self.running_weight is None:
            # Cumulative mean, M_k = M_(k-1) + (m_k - M_(k-1)) / k.
            self._running_mean += (frame_mean - self._running_mean) / self._frames
        elif self._frames == 1:
            self._running_mean = frame_mean
        else:
            self._running_mean += self.running_weight * (frame_mean - self._running_mean)
        self.threshold = max(factor * self._running_mean, floor)
        # mask = 255 where |V|^2 >= T_k, else 0.
        mask = cv2.compare(magnitude, self.threshold, cv2.CMP_GE)
        if noise is not None:
            mask = cv2.bitwise_and(mask, noise)
        if self.low_factor < 1.0:
            low = max(self.low_factor * self.threshold, floor)
            weak = cv2.compare(magnitude, low, cv2.CMP_GE)
            if noise is not None:
                weak = cv2.bitwise_and(weak, noise)
            mask = hysteresis_mask(mask, weak)
        if self.median_size > 1:
            mask = cv2.medianBlur(mask, self.median_size)
        if self._close is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close)
        if self._open is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open)
        if self.refine_fraction > 0.0:
            mask = refine_half_max(mask, magnitude, fraction=self.refine_fraction,
                                   percentile=self.refine_percentile)
            if self.median_size > 1:
                mask = cv2.medianBlur(mask, self.median_size)
        roi = self.roi_mask(mask.shape)
        if roi is not None:
            mask = cv2.bitwise_and(mask, roi)
        return mask

    def _update_noise(self, magnitude: np.ndarray) -> np.ndarray:
        """Step the running median ``B`` of ``|V|^2``; return ``noise_factor * B``."""
        values = np.nan_to_num(magnitude, nan=0.0, posinf=0.0)
        if self.noise_level is None or self.noise_level.shape != values.shape:
            self.noise_level = np.zeros(values.shape, np.float32)
        level = self.noise_level
        # B <- B + step * sign(|V|^2 - B), the approximate median.
        level += np.float32(self.noise_step) * np.sign(values - level)
        np.maximum(level, 0.0, out=level)
        return level * np.float32(self.noise_factor)

    @staticmethod
    def _magnitude(flow: np.ndarray) -> np.ndarray:
        if not isinstance(flow, np.ndarray):
            raise ValueError(f'flow: expected a numpy array, got {type(flow).__name__}')
        if flow.dtype.kind != 'f':
            raise ValueError(f'flow: expected a float array, got dtype {flow.dtype}')
        if flow.ndim == 3 and flow.shape[2] == 2:
            u = flow[:, :, 0].astype(np.float32, copy=False)
            v = flow[:, :, 1].astype(np.float32, copy=False)
            magnitude = u * u + v * v
        elif flow.ndim == 2:
            magnitude = flow.astype(np.float32, copy=False)
        else:
            raise ValueError(f'flow: expected shape (H, W, 2) or (H, W), got {flow.shape}')
        if magnitude.shape[0] == 0 or magnitude.shape[1] == 0:
            raise ValueError(f'flow: empty field (shape {flow.shape})')
        return magnitude


def check_filter_sizes(median_size: int, close_size: int, open_size: int) -> None:
    """
    Check the sides of a mask's median filter, closing and opening.

    Parameters
    ----------
    median_size : int
        Median filter side: odd, >= 1 (1: off).
    close_size, open_size : int
        Structuring element sides: >= 0 (0 or 1: off).

    Raises
    ------
    ValueError
        Naming the side that is out of range.

    """
    if int(median_size) != median_size or median_size < 1 or median_size % 2 == 0:
        raise ValueError(f'median_size must be an odd integer >= 1, got {median_size}')
    for name, size in (('close_size', close_size), ('open_size', open_size)):
        if int(size) != size or size < 0:
            raise ValueError(f'{name} must be an integer >= 0, got {size}')


def structuring_element(size: int) -> np.ndarray | None:
    """
    Return a square structuring element for a closing or opening.

    Parameters
    ----------
    size : int
        Side in pixels.

    Returns
    -------
    numpy.ndarray or None
        ``(size, size)`` uint8 ones, or None for sizes 0 and 1 (off).

    """
    if size <= 1:
        return None
    return cv2.getStructuringElement(cv2.MORPH_RECT, (size, size))


def hysteresis_mask(strong: np.ndarray, weak: np.ndarray) -> np.ndarray:
    """
    Keep the connected regions of a weak mask that hold a strong pixel.

    Parameters
    ----------
    strong : numpy.ndarray
        ``(H, W)`` uint8 mask of ``|V|^2 >= T_high`` (non-zero set).
    weak : numpy.ndarray
        ``(H, W)`` uint8 mask of ``|V|^2 >= T_low``, ``T_low <= T_high``.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` uint8 mask, 255 on every 8-connected region of ``weak``
        that contains a non-zero pixel of ``strong``, else 0.

    Raises
    ------
    ValueError
        On masks of different shapes.

    """
    if strong.shape != weak.shape or strong.ndim != 2:
        raise ValueError(f'hysteresis_mask: masks {strong.shape} and {weak.shape} must be '
                         f'(H, W) of one size')
    # A strong pixel outside the weak mask (T_low > T_high) still counts.
    weak = cv2.bitwise_or(weak, strong)
    out = np.zeros_like(weak)
    # Every region lies inside the box of the weak pixels: label only that
    # (the regions, and so the result, are those of the whole frame).
    regions = box_labels(weak)
    if regions is None:
        return out
    box, labels, count = regions
    points = cv2.findNonZero(strong[box])
    if points is None:
        return out
    points = points.reshape(-1, 2)
    # 255 for each region that holds a strong pixel, read per pixel by np.take
    # (a uint8 table: 3x faster than a boolean one and np.where).
    seeded = np.zeros(count, np.uint8)
    seeded[labels[points[:, 1], points[:, 0]]] = 255
    seeded[0] = 0
    out[box] = np.take(seeded, labels)
    return out


def nonzero_box(mask: np.ndarray, margin: int = 0) -> tuple[slice, slice] | None:
    """
    Return the bounding box of a mask's non-zero pixels, grown by a margin.

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 mask.
    margin : int
        Pixels added on every side (clipped to the image).

    Returns
    -------
    tuple of slice or None
        ``(rows, cols)`` of the box, None for a mask without a non-zero pixel.

    """
    left, top, width, height = cv2.boundingRect(mask)
    if width == 0 or height == 0:
        return None
    rows = slice(max(0, top - margin), min(mask.shape[0], top + height + margin))
    cols = slice(max(0, left - margin), min(mask.shape[1], left + width + margin))
    return rows, cols


def box_labels(mask: np.ndarray) -> tuple[tuple[slice, slice], np.ndarray, int] | None:
    """
    Label a mask's 8-connected regions inside the bounding box of its pixels.

    The regions lie in the box, and their pixels keep their raster order
    there, so a sum, a sort or a table over them is the whole frame's.

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 mask.

    Returns
    -------
    tuple or None
        ``(box, labels, count)``: the box (``(rows, cols)``), the int32
        labels of the box (0 off the mask) and the number of labels
        (background included); None when the mask holds no region.

    """
    box = nonzero_box(mask)
    if box is None:
        return None
    count, labels = cv2.connectedComponents(np.ascontiguousarray(mask[box]), connectivity=8,
                                            ltype=cv2.CV_32S)
    return None if count <= 1 else (box, labels, count)


def in_nonzero_box(mask: np.ndarray, margin: int,
                   operation: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """
    Apply a mask filter only to the bounding box of the mask's pixels.

    Exact (the whole frame's result) for a filter whose output is zero
    wherever its input is zero within ``margin`` pixels, and which reads at
    most ``margin`` pixels away from an output pixel as far as those pixels
    matter: a median filter or an opening of side ``k`` with ``margin >= k // 2
    + 1``, a closing of side ``k`` with ``margin >= k`` (its erosion reads the
    dilation's zeros beyond the box). The box meets the image border where the
    image's does, so the filter's border rule applies there as on the frame.

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 mask.
    margin : int
        Pixels around the mask's bounding box that the filter may set or read.
    operation : callable
        The filter, ``(h, w)`` uint8 to ``(h, w)`` uint8.

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` uint8, the filter's output in the grown box, 0 elsewhere.

    """
    out = np.zeros_like(mask)
    box = nonzero_box(mask, margin)
    if box is not None:
        out[box] = operation(np.ascontiguousarray(mask[box]))
    return out


def refine_half_max(mask: np.ndarray, magnitude: np.ndarray, *, fraction: float = 0.5,
                    percentile: float = 90.0) -> np.ndarray:
    """
    Tighten every connected region of a motion mask to its half maximum.

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 motion mask, non-zero where moving.
    magnitude : numpy.ndarray
        ``(H, W)`` float32 squared flow magnitude ``|V|^2`` (NaN as static).
    fraction : float
        Share of the region's peak ``|V|`` a pixel needs to stay, in (0, 1);
        0.5 is the half maximum, where a blurred step crosses its edge.
    percentile : float
        Percentile of ``|V|`` over the region used as its peak ``P`` (robust
        to a few outliers), in (0, 100].

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` uint8 mask, 255 where ``mask`` is set and
        ``|V|^2 >= fraction^2 P^2`` of the pixel's region, else 0.

    Raises
    ------
    ValueError
        On shapes that differ or a fraction / percentile out of range.

    """
    if mask.shape != magnitude.shape[:2] or magnitude.ndim != 2:
        raise ValueError(f'refine_half_max: mask {mask.shape} and magnitude '
                         f'{magnitude.shape} must be (H, W) of one size')
    if not 0.0 < fraction < 1.0 or not 0.0 < percentile <= 100.0:
        raise ValueError(f'refine_half_max: need 0 < fraction < 1 and 0 < percentile <= 100, '
                         f'got {fraction}, {percentile}')
    regions = box_labels(mask)
    if regions is None:
        return mask
    box, labels, count = regions
    inside = labels > 0
    label_of = labels[inside]
    values = np.nan_to_num(magnitude[box][inside], nan=0.0)
    # Per-region percentile of |V|^2 (= the percentile of |V| squared, the
    # map being monotone): sort by region, then by value, and index each
    # region's run at q (n - 1).
    if values.dtype != np.float32 or np.signbit(values).any():
        ordered = values[np.lexsort((values, label_of))]
    else:
        # Non-negative float32 values order as their bit patterns: one sort of
        # the 64-bit keys (region << 32 | bits) orders them as the lexsort
        # does, 10x faster.
        key = (label_of.astype(np.uint64) << np.uint64(32)) | values.view(np.uint32)
        key.sort()
        ordered = key.astype(np.uint32).view(np.float32)
    n = np.bincount(label_of, minlength=count)
    start = np.concatenate(([0], np.cumsum(n)[:-1]))
    q = np.floor(percentile / 100.0 * np.maximum(n - 1, 0)).astype(np.int64)
    peak = np.zeros(count, np.float64)
    has = n > 0
    peak[has] = ordered[start[has] + q[has]]
    # Keep |V| >= fraction * P, i.e. |V|^2 >= fraction^2 * P^2.
    keep = values >= (fraction * fraction) * peak[label_of]
    out = np.zeros_like(mask)
    out[box][inside] = np.where(keep, np.uint8(255), np.uint8(0))
    return out

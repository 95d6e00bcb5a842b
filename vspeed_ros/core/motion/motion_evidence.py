"""
Motion evidence: from a flow field and its image to a motion mask that holds on a real camera.

The seed thresholds ``|V|^2`` against the frame mean
(:class:`vspeed_ros.core.motion.segmentation.MotionSegmenter`, kept as the ``seed``
mode). On footage nobody tuned to that floods: flow over flat sky and road is
noise, trees sway, a pole shakes the whole image, compression changes every
frame. :class:`MotionEvidence` puts four cues between the flow and the mask,
each one measured against something the frame itself shows:

1. **Camera motion.** The dominant background motion is a similarity
   transform ``p -> A p + b`` (4 degrees of freedom) fitted by least median
   of squares (``cv2.estimateAffinePartial2D``, LMedS, robust to up to half
   outliers) to the flow at textured pixels outside the last frame's mask::

       q_i = p_i + V(p_i)          (where each sample moved to)
       V_cam(p) = A p + b - p      (the camera's flow field)
       R = V - V_cam               (the residual: motion against the scene)

   A frame whose camera motion exceeds ``reset_px`` (a PTZ move, a bump)
   resets the noise and background models, which no longer describe the
   view.
2. **Confidence.** Flow is only measured where the image has texture: the
   smaller eigenvalue ``lambda_min`` of the structure tensor over a 5x5 block
   (Shi and Tomasi, 1994; ``cv2.cornerMinEigenVal``) against the image noise
   ``sigma`` (Immerkaer, 1996, with a median for robustness to texture)::

       sigma = 1.4826 median |I * N| / 6,  N = [[1,-2,1],[-2,4,-2],[1,-2,1]]
       confident = lambda_min >= confidence * sigma^2

   For pure noise ``lambda_min`` has median ``0.5 sigma^2`` and rarely
   exceeds ``2 sigma^2`` (measured), so flat sky, grass and road carry no
   motion, and neither does the flow that Horn-Schunck's smoothness term
   spreads from a vehicle onto the flat road around it.
3. **Per-pixel noise.** Each pixel's squared residual ``r = |R|^2`` has a
   running median ``B`` (multiplicative steps, so it needs no scale; time
   constant ``noise_frames``), learnt only away from the moving regions, so
   passing vehicles and the flow spread around them (within ``W / 16``)
   never raise it, and a pixel moves only against its own history::

       B <- B exp(+eta / 2) if r >= B else B exp(-eta / 2)
       moving = r >= max(floor, noise_k B)

   Swaying leaves, flicker and a flag raise ``B`` where they are.
4. **Background.** OpenCV's MOG2 subtractor (Zivkovic, 2004) gives the
   pixels that differ from the learnt background, the uniform body of a
   vehicle included, where flow sees only edges. Its shadow test is off: it
   takes dark vehicles on a light road for shadows and cut them to pieces.
   The frame's exposure (auto-exposure, a cloud) is matched to the still
   scene's first, by a tone curve (a quadratic through the median still
   grey level of each of the frame's grey-level bins); a change over most
   of the view that no tone curve describes restarts the model. The model
   learns the still scene, not the vehicles, under the last mask (a
   selective update), so slow vehicles and lanes of look-alike vehicles
   never become background.
   The model must not learn a vehicle that stays over the same pixels:
   MOG2 takes a colour into the background once the road's weight there
   falls under its background ratio (0.9), after about ``0.105 / alpha``
   frames at learning rate ``alpha``, so a slow vehicle (a 1:20 toy at 5
   cm/s covers a pixel for 60 frames) loses its rear to the background and
   reads slow. With ``dwell_factor`` above 0 the rate is held under the
   *dwell* of the moving regions of the last frames, each region's length
   along its own motion over its image speed (frames a pixel stays
   covered), ``D``::

       alpha = min(1 / min(2 n, history), 1 / (dwell_factor D))

   (``n`` the frames seen; the first term is MOG2's own schedule), so the
   road keeps ``1 - 1 / dwell_factor`` of its weight under any vehicle the
   view holds, toy or truck, fast or slow. Only regions moving one way at
   0.1 px/frame or more count, dwelling up to a quarter of the history,
   and the rate stays at 1 / (4 history) or more. Off by default: the
   replicas then read within 0.2 %, but on the real clips the slower
   learning keeps the first frames' false regions (docs/accuracy.md).
   It is a second cue: a foreground region counts only where it holds moving
   flow evidence (hysteresis, :func:`hysteresis_mask`), so shake edges and
   lighting changes alone never make a vehicle::

       mask = regions of foreground that hold moving pixels

   Within each region the pixels of ``|R| >= refine_fraction * peak`` are
   kept (the flow Horn-Schunck spreads onto compression blocks and ghosts
   beside a vehicle is weaker), and the mask becomes the convex hull of
   what is kept in each region of the foreground closed over gaps of
   ``W / 48`` (one vehicle's pieces: windows, wheels, a slow uniform body
   moving only at its edges). A region that holds vehicles side by side
   gets one hull per vehicle
   (:func:`~vspeed_ros.core.motion.vehicle_hulls.vehicle_hulls`: the
   deepest valley of its marks across its motion, once it lasted), but no
   vehicle is cut from its shadow
   (:class:`~vspeed_ros.core.motion.shadows.ShadowTest`, against the
   background model's image).

followed by a median filter, a closing and an opening, as the seed filters,
the cuts between vehicles side by side, and a cut of every region whose flow
runs both ways
(:func:`split_by_direction`: two vehicles passing each other).
"""

import cv2
import numpy as np

from vspeed_ros.core.motion.residual_kernels import camera_residual
from vspeed_ros.core.motion.segmentation import box_labels, check_filter_sizes, \
    hysteresis_mask, in_nonzero_box, refine_half_max, structuring_element
from vspeed_ros.core.motion.shadows import ShadowTest
from vspeed_ros.core.motion.vehicle_hulls import apply_cuts, vehicle_hulls

# No camera motion, [A | b] = [I | 0] (read-only).
_IDENTITY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_IDENTITY.flags.writeable = False
# A camera motion beyond reset_px is believed when this share of the corners fits it.
_RESET_SUPPORT = 0.6
# A background foreground over more than this share of the view is a change of
# the whole scene (exposure, light), not vehicles: the model starts again.
_GLOBAL_CHANGE = 0.6
# A new model's first frames give no foreground (it calls most pixels that).
_GLOBAL_WARMUP = 5
# The noise model learns only outside the moving regions dilated by a square of
# side W / _SPREAD_DIVISOR (farther than W / 16 from them): Horn-Schunck's
# smoothness spreads a vehicle's flow that far over the road around it (20 px
# and more at 320x240).
_SPREAD_DIVISOR = 8
# Exposure gain from the pixels outside the last mask while they are at least
# this share of the view, else from every pixel.
_STILL_SHARE = 0.25
# Lowest weight of a frame in the running mean of the still scene.
_STILL_MEAN_RATE = 0.02
# Exposure tone curve: grey-level bin width, and fewest pixels of a bin used.
_TONE_BIN = 8
_TONE_MIN_COUNT = 20
# ...and the median grey-level change below which the frame is left as it is.
_TONE_MIN_CHANGE = 2.5
# Immerkaer's noise kernel: a difference of two Laplacians, zero on planes; its
# L2 norm is 6.
_NOISE_KERNEL = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
# Scale of the median absolute deviation to a Gaussian sigma.
_MAD_TO_SIGMA = 1.4826
# The dwell of a region counts only from this image speed, px/frame (below it
# the flow is noise, and a stopped vehicle would stop all learning).
_DWELL_MIN_SPEED = 0.1
# ...and only for a region moving one way: the length of its mean flow at least
# this share of its mean flow speed (1 for a translation, near 0 for noise).
_DWELL_COHERENCE = 0.8
# ...and up to this share of the history (a longer one is a queue or a flood of
# the first frames, which the model must learn).
_DWELL_MOST_HISTORIES = 0.25
# ...and the learning rate is held at 1 / (this times the history) at least.
_DWELL_MAX_HISTORIES = 4
# Camera motion: at most this many corners.
_SAMPLES = 400
# A camera-motion fit needs this many tracked corners.
_MIN_SAMPLES = 30


def image_noise_sigma(gray: np.ndarray) -> float:
    """
    Estimate the standard deviation of an image's additive noise.

    Parameters
    ----------
    gray : numpy.ndarray
        ``(H, W)`` grey image, uint8 or float32, at least 3x3.

    Returns
    -------
    float
        ``sigma`` in grey levels: ``1.4826 median |I * N| / 6`` with
        Immerkaer's kernel ``N`` (zero on any plane, so shading does not
        count; the median keeps edges and texture from counting).

    Raises
    ------
    ValueError
        For an image that is not 2-D or smaller than 3x3.

    """
    if gray.ndim != 2 or gray.shape[0] < 3 or gray.shape[1] < 3:
        raise ValueError(f'gray: expected an (H, W) image of at least 3x3, got {gray.shape}')
    response = cv2.filter2D(gray.astype(np.float32, copy=False), -1, _NOISE_KERNEL)
    return float(_MAD_TO_SIGMA * np.median(np.abs(response[1:-1, 1:-1])) / 6.0)


def camera_flow(transform: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """
    Return the flow field of a camera motion.

    Parameters
    ----------
    transform : numpy.ndarray
        ``(2, 3)`` affine map ``[A | b]`` of image points, frame k-1 to k.
    shape : tuple of int
        ``(H, W)``.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 2)`` float32, ``A p + b - p`` at every pixel ``p = (u, v)``.

    """
    height, width = shape
    a = np.asarray(transform, np.float64)
    u = np.arange(width, dtype=np.float32)
    v = np.arange(height, dtype=np.float32)
    out = np.empty((height, width, 2), np.float32)
    # V_cam(u, v) = (a00 - 1) u + a01 v + b0, a10 u + (a11 - 1) v + b1: separable
    # sums, in float64 and rounded once into the output (no (H, W) float64 array).
    np.add(((a[0, 0] - 1.0) * u)[None, :], (a[0, 1] * v + a[0, 2])[:, None], out=out[:, :, 0])
    np.add((a[1, 0] * u)[None, :], ((a[1, 1] - 1.0) * v + a[1, 2])[:, None], out=out[:, :, 1])
    return out


def fit_camera_motion(prev_gray: np.ndarray, gray: np.ndarray,
                      usable: np.ndarray | None = None, *, max_width: int = 320
                      ) -> tuple[np.ndarray, float]:
    """
    Fit the dominant (background) motion between two frames from tracked corners.

    Dense Horn-Schunck flow cannot give it: its smoothness term carries a
    large vehicle's motion over a flat road, so over asphalt most of the
    field moves with the vehicle. Corners spread over the frame
    (Shi-Tomasi, ``cv2.goodFeaturesToTrack``, at least ``W / 25`` apart)
    are tracked by pyramidal Lucas-Kanade (``cv2.calcOpticalFlowPyrLK``)
    and a similarity ``q = A p + b`` is fitted to them by RANSAC
    (``cv2.estimateAffinePartial2D``, 0.3 px), so the background, which
    holds most corners of a fixed camera's view, wins over any one vehicle.
    Frames wider than ``max_width`` are fitted downscaled by
    ``s = max_width / W`` (``cv2.INTER_AREA``); a fit ``q' = A p' + b'`` of
    the small frames is ``q = A p + b' / s`` of the full ones (Lucas-Kanade
    is sub-pixel at either size; finding corners costs 9 ms at 640x480).

    Parameters
    ----------
    prev_gray, gray : numpy.ndarray
        ``(H, W)`` uint8 grey frames k-1 and k.
    usable : numpy.ndarray, optional
        ``(H, W)`` uint8, non-zero where corners may be taken in frame k-1
        (outside the moving regions); None: everywhere.
    max_width : int
        Widest frame fitted at full size, pixels.

    Returns
    -------
    transform : numpy.ndarray
        ``(2, 3)`` similarity ``[A | b]`` mapping frame k-1 points to frame
        k; the identity when fewer than 30 corners are tracked or the fit
        fails.
    support : float
        Share of the tracked corners that fit it (0 for the identity
        returned for lack of corners).

    """
    identity = _IDENTITY.copy()
    scale = min(1.0, max_width / gray.shape[1])
    if scale < 1.0:
        size = (max(1, round(scale * gray.shape[1])), max(1, round(scale * gray.shape[0])))
        prev_gray = cv2.resize(prev_gray, size, interpolation=cv2.INTER_AREA)
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
        if usable is not None:
            usable = cv2.resize(usable, size, interpolation=cv2.INTER_NEAREST)
    spacing = max(3.0, gray.shape[1] / 25.0)
    corners = cv2.goodFeaturesToTrack(prev_gray, maxCorners=_SAMPLES, qualityLevel=0.001,
                                      minDistance=spacing, mask=usable, blockSize=5)
    if corners is None or len(corners) < _MIN_SAMPLES:
        return identity, 0.0
    moved, status, _ = cv2.calcOpticalFlowPyrLK(prev_gray, gray, corners, None,
                                                winSize=(15, 15), maxLevel=3)
    ok = status.ravel() == 1
    if ok.sum() < _MIN_SAMPLES:
        return identity, 0.0
    p, q = corners[ok].reshape(-1, 2), moved[ok].reshape(-1, 2)
    transform, inliers = cv2.estimateAffinePartial2D(p, q, method=cv2.RANSAC,
                                                     ransacReprojThreshold=0.3)
    if transform is None or not np.isfinite(transform).all():
        return identity, 0.0
    transform[:, 2] /= scale
    return transform, float(inliers.mean())


def split_by_direction(mask: np.ndarray, flow: np.ndarray, *, share: float = 0.2
                       ) -> np.ndarray:
    """
    Cut each moving region whose flow runs both ways along its axis in two.

    Two vehicles passing each other in opposite directions touch in the
    image and form one region; its flow vectors then lie on both sides of
    the origin along their principal axis ``e`` (the major eigenvector of
    the second moments ``sum V V^T`` over the region, at the angle
    ``theta = atan2(2 S_uv, S_uu - S_vv) / 2``). Pixels with ``s = V . e``
    of at least half the region's RMS flow count as moving one way or the
    other; a region with at least ``share`` of its pixels on each side is
    cut along the sign of ``s`` (the pixels in between, and the positive
    pixels that touch negative ones, go).

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 motion mask.
    flow : numpy.ndarray
        ``(H, W, 2)`` float32 (residual) flow, px/frame.
    share : float
        Share of a region's pixels each direction needs for a cut, in (0, 0.5].

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` uint8 mask, the regions that hold two directions cut.

    """
    # The regions lie in the box of the mask, in raster order: every sum below
    # is the whole frame's.
    regions = box_labels(mask)
    if regions is None:
        return mask
    box, labels, count = regions
    inside = labels > 0
    label_of = labels[inside]
    u = flow[box][:, :, 0][inside].astype(np.float64)
    v = flow[box][:, :, 1][inside].astype(np.float64)
    s_uu = np.bincount(label_of, u * u, count)
    s_uv = np.bincount(label_of, u * v, count)
    s_vv = np.bincount(label_of, v * v, count)
    theta = 0.5 * np.arctan2(2.0 * s_uv, s_uu - s_vv)
    s = u * np.cos(theta)[label_of] + v * np.sin(theta)[label_of]
    n = np.bincount(label_of, minlength=count)
    rms = np.sqrt((s_uu + s_vv) / np.maximum(n, 1))
    clear = np.abs(s) >= 0.5 * rms[label_of]
    forward = np.bincount(label_of, clear & (s > 0), count)
    backward = np.bincount(label_of, clear & (s < 0), count)
    cut = (forward >= share * n) & (backward >= share * n)
    cut[0] = False
    if not cut.any():
        return mask
    sign = np.zeros(labels.shape, np.int8)
    sign[inside] = np.where(cut[label_of] & clear, np.sign(s), 0).astype(np.int8)
    positive = (sign > 0).view(np.uint8) * np.uint8(255)
    negative = (sign < 0).view(np.uint8) * np.uint8(255)
    out = mask.copy()
    inner = out[box]
    inner[...] = np.where(cut[labels], cv2.bitwise_or(positive, negative), mask[box])
    # The two sides must not touch: positive pixels beside a negative one go
    # (outside the box there are neither).
    inner[cv2.bitwise_and(positive, cv2.dilate(negative, np.ones((3, 3), np.uint8))) > 0] = 0
    return out


def longest_dwell(mask: np.ndarray, flow: np.ndarray, r: np.ndarray,
                  moving: np.ndarray | None = None, most: float = np.inf) -> float:
    """
    Return the longest time a pixel stays covered by one of a mask's regions.

    A region moving at ``s`` px/frame (the median ``|R|`` of its moving
    pixels: a uniform body moves in the flow only at its edges) along the
    direction ``d`` of their mean flow covers a pixel for ``D = l / s``
    frames, ``l = w |d_u| + h |d_v|`` its bounding box's extent along ``d``.

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 motion mask.
    flow : numpy.ndarray
        ``(H, W, 2)`` float32 residual flow, px/frame.
    r : numpy.ndarray
        ``(H, W)`` float32 ``|flow|^2``.
    moving : numpy.ndarray, optional
        ``(H, W)`` uint8, non-zero where the flow is above its noise (every
        pixel of the mask when None).
    most : float
        Longest dwell counted, frames (a region dwelling longer is left out).

    Returns
    -------
    float
        The largest ``D`` up to ``most`` over the regions moving one way
        (their mean flow at least :data:`_DWELL_COHERENCE` of their mean
        flow speed) at :data:`_DWELL_MIN_SPEED` px/frame or more, frames; 0
        when there is none.

    """
    labelled = box_labels(mask)
    if labelled is None:
        return 0.0
    box, labels, count = labelled
    rows, cols = box
    longest = 0.0
    for label in range(1, count):
        vs, us = np.nonzero(labels == label)
        if len(vs) == 0:
            continue
        vs, us = vs + rows.start, us + cols.start
        extent_u, extent_v = us.max() - us.min() + 1, vs.max() - vs.min() + 1
        if moving is not None:
            keep = moving[vs, us] > 0
            vs, us = vs[keep], us[keep]
            if len(vs) == 0:
                continue
        speed = float(np.sqrt(np.median(r[vs, us])))
        if speed < _DWELL_MIN_SPEED:
            continue
        mean = flow[vs, us].astype(np.float64).mean(axis=0)
        norm = float(np.hypot(mean[0], mean[1]))
        if norm < _DWELL_COHERENCE * float(np.sqrt(r[vs, us]).mean()) or norm <= 0.0:
            # Not one motion: flow noise, a flood, two vehicles passing.
            continue
        extent = (extent_u * abs(mean[0]) + extent_v * abs(mean[1])) / norm
        if extent / speed <= most:
            longest = max(longest, extent / speed)
    return longest


class MotionEvidence:
    """
    Motion masks from flow and image, one frame after another.

    Parameters
    ----------
    compensate : bool
        Subtract the fitted camera motion from the flow (cue 1).
    confidence : float
        Without the background cue: texture a pixel needs for its flow to
        count, as a multiple of the image noise variance ``sigma^2`` (cue
        2); 0: every pixel.
    noise_k : float
        A pixel moves where ``r >= noise_k B``, ``B`` the running median of
        its own squared residual flow (cue 3); 0: off.
    noise_frames : float
        Time constant of the running median, frames.
    floor : float
        Lowest squared residual flow counted as motion, (px/frame)^2.
    background : bool
        Take the shapes of moving regions from the MOG2 foreground (cue 4).
    background_history : int
        MOG2 history, frames.
    background_var : float
        MOG2 variance threshold (squared Mahalanobis distance).
    background_width : int
        A frame at least twice this wide is modelled by MOG2 downscaled by
        the integer factor ``k = W // background_width`` (pixel-area mean),
        with the model's variance bounds divided by ``k^2``; 0: always at
        full size. Its foreground is upsampled to ``W x H``.
    selective : bool
        The background model learns the still scene, not the vehicles, under
        the last mask (a selective update).
    dwell_factor : float
        The background model's learning rate is at most ``1 / (dwell_factor
        D)``, ``D`` the longest dwell of the moving regions (frames a pixel
        stays covered: a region's length along its motion over its image
        speed, held as it decays by a frame per frame); 0: MOG2's own
        schedule.
    reset_px : float
        Camera motion, px/frame at the image corners, that resets the models.
    refine_fraction : float
        Within each foreground region keep the pixels whose residual flow
        ``|R|`` is at least this share of the region's peak (90th
        percentile; :func:`refine_half_max`); 0: off.
    median_size : int
        Median filter side of the mask (odd; 1: off).
    close_size, open_size : int
        Closing and opening structuring element sides (0 or 1: off).

    Raises
    ------
    ValueError
        On an out-of-range parameter.

    """

    def __init__(self, *, compensate: bool = True, confidence: float = 3.0,
                 noise_k: float = 6.0, noise_frames: float = 50.0, floor: float = 0.04,
                 background: bool = True, background_history: int = 500,
                 background_var: float = 16.0, background_width: int = 0,
                 selective: bool = False, dwell_factor: float = 0.0, reset_px: float = 4.0,
                 refine_fraction: float = 0.5, median_size: int = 5, close_size: int = 5,
                 open_size: int = 3) -> None:
        for name, value in (('confidence', confidence), ('noise_k', noise_k),
                            ('floor', floor), ('background_var', background_var),
                            ('dwell_factor', dwell_factor)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f'{name} must be finite and >= 0, got {value}')
        if not np.isfinite(noise_frames) or noise_frames < 1:
            raise ValueError(f'noise_frames must be >= 1, got {noise_frames}')
        if not np.isfinite(reset_px) or reset_px <= 0:
            raise ValueError(f'reset_px must be > 0, got {reset_px}')
        if int(background_width) != background_width or background_width < 0:
            raise ValueError(f'background_width must be an integer >= 0, got '
                             f'{background_width}')
        if int(background_history) != background_history or background_history < 1:
            raise ValueError(f'background_history must be an integer >= 1, got '
                             f'{background_history}')
        check_filter_sizes(median_size, close_size, open_size)
        if not 0.0 <= refine_fraction < 1.0:
            raise ValueError(f'refine_fraction must be in [0, 1), got {refine_fraction}')
        self.compensate = bool(compensate)
        self.confidence = float(confidence)
        self.noise_k = float(noise_k)
        self.noise_frames = float(noise_frames)
        self.floor = float(floor)
        self.background = bool(background)
        self.background_history = int(background_history)
        self.background_var = float(background_var)
        self.background_width = int(background_width)
        self.selective = bool(selective)
        self.dwell_factor = float(dwell_factor)
        self.reset_px = float(reset_px)
        self.refine_fraction = float(refine_fraction)
        self.median_size = int(median_size)
        self._close = structuring_element(int(close_size))
        self._open = structuring_element(int(open_size))
        #: How far the closing and opening may grow a shape, px.
        self.close_margin = int(close_size) + int(open_size)
        self.reset()

    def reset(self) -> None:
        """Forget every model (a new sequence, or the camera moved)."""
        #: Per-pixel running median of the squared residual flow, (px/frame)^2.
        self._level: np.ndarray | None = None
        self._frames = 0
        self._subtractor = None
        self._bg_frames = 0
        #: Longest dwell of the last frames' moving regions, frames (0: none).
        self.dwell = 0.0
        self._still_mean: np.ndarray | None = None
        self._reference: np.ndarray | None = None
        self._last_mask: np.ndarray | None = None
        self._last_objects: np.ndarray | None = None
        self._prev_gray: np.ndarray | None = None
        #: Size of the last frame the background model saw, ``(H, W)``.
        self._last_shape: tuple[int, int] | None = None
        #: The cuts between vehicles abreast proposed on the last frames (vehicle_hulls).
        self._cut_history: list = []
        #: Camera motion of the last frame, ``(2, 3)`` ``[A | b]`` (the identity
        #: when none was fitted).
        self.transform = _IDENTITY
        #: Camera motion of the last frame at the image centre, ``(du, dv)`` px/frame.
        self.shake = (0.0, 0.0)
        #: Image noise of the last frame the confidence cue saw, grey levels.
        self.noise_sigma = float('nan')
        #: Model resets for large camera motion since construction.
        self.resets = 0
        #: Background-model resets for a change over most of the view.
        self.global_resets = 0

    @staticmethod
    def _gray(image: np.ndarray) -> np.ndarray:
        """Return a frame as uint8 grey."""
        if image.ndim == 3:
            return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return image

    def background_factor(self, width: int) -> int:
        """
        Return the factor the background model downscales a frame by.

        Parameters
        ----------
        width : int
            Frame width, pixels.

        Returns
        -------
        int
            ``W // background_width`` (1: full size; always 1 when
            ``background_width`` is 0).

        """
        if self.background_width <= 0:
            return 1
        return max(1, width // self.background_width)

    def _foreground(self, image: np.ndarray, gray: np.ndarray) -> np.ndarray:
        """
        Return MOG2's foreground of the frame with its exposure compensated.

        ``gray`` is the frame's grey image (for the tone curve), converted once.
        A wide frame is modelled downscaled by :meth:`background_factor` ``k``
        (MOG2 costs about 20 ms a 1280x720 BGR frame, a quarter of it at
        640x360): the pixel-area mean of ``k x k`` pixels has ``1 / k^2`` of
        their independent noise variance, so the model's variance bounds
        (initial, least, largest) are divided by ``k^2`` and its Mahalanobis
        test, ``background_var``, means what it means at full size. The
        foreground is upsampled bilinearly and thresholded at half.
        """
        height, width = image.shape[:2]
        self._last_shape = (height, width)
        factor = self.background_factor(width)
        if self._subtractor is None:
            # No shadow test: it takes dark vehicles on a light road for shadows.
            self._subtractor = cv2.createBackgroundSubtractorMOG2(
                history=self.background_history, varThreshold=self.background_var,
                detectShadows=False)
            if factor > 1:
                scale = 1.0 / (factor * factor)
                self._subtractor.setVarInit(self._subtractor.getVarInit() * scale)
                self._subtractor.setVarMin(self._subtractor.getVarMin() * scale)
                self._subtractor.setVarMax(self._subtractor.getVarMax() * scale)
            self._reference = None
            self._bg_frames = 0
        self._bg_frames += 1
        curve = self._tone_curve(gray)
        if factor > 1:
            image = cv2.resize(image, (width // factor, height // factor),
                               interpolation=cv2.INTER_AREA)
        if curve is not None:
            image = cv2.LUT(image, curve)
        if not self.selective or self._bg_frames == 1:
            rate = self._learning_rate()
            foreground = (self._subtractor.apply(image) if rate is None
                          else self._subtractor.apply(image, learningRate=rate))
            self._still_mean = image.astype(np.float32)
        else:
            foreground = self._subtractor.apply(image, learningRate=0.0)
            self._learn_background(image)
        if self._bg_frames <= _GLOBAL_WARMUP:
            # A new model calls most of the frame foreground: nothing yet.
            return np.zeros((height, width), np.uint8)
        if cv2.countNonZero(foreground) > _GLOBAL_CHANGE * foreground.size:
            # Most of the view changed at once (exposure stepped in a way the
            # gain does not describe, a light switched): no vehicle covers half
            # the frame; the model no longer describes the scene, learn anew.
            self.global_resets += 1
            self._subtractor = None
            return np.zeros((height, width), np.uint8)
        if factor > 1:
            foreground = cv2.compare(
                cv2.resize(foreground, (width, height), interpolation=cv2.INTER_LINEAR),
                127, cv2.CMP_GT)
        return foreground

    def _background_gray(self) -> np.ndarray | None:
        """Return the background model's image, grey, at the frame's size (None: no model)."""
        if self._subtractor is None or self._last_shape is None:
            return None
        background = self._subtractor.getBackgroundImage()
        if background is None or background.size == 0:
            return None
        background = self._gray(background)
        height, width = self._last_shape
        if background.shape != (height, width):
            background = cv2.resize(background, (width, height), interpolation=cv2.INTER_LINEAR)
        return background

    def _learning_rate(self) -> float | None:
        """
        Return the background model's learning rate held under the dwell, or None.

        None when MOG2's own schedule ``1 / min(2 n, history)`` is under
        ``1 / (dwell_factor D)`` (or no region dwells): the model then steps
        as OpenCV steps it.
        """
        if self.dwell_factor <= 0.0 or self.dwell <= 0.0 or self._bg_frames <= 1:
            return None
        schedule = 1.0 / min(2 * self._bg_frames, self.background_history)
        limit = max(1.0 / (self.dwell_factor * self.dwell),
                    1.0 / (_DWELL_MAX_HISTORIES * self.background_history))
        return None if schedule <= limit else limit

    def _learn_background(self, image: np.ndarray) -> None:
        """
        Step the background model on the frame with its vehicles taken out.

        A selective update: where the last frame's moving foreground regions
        (dilated) held vehicles the model learns the running mean of the
        still scene there instead of the vehicle, so a slow vehicle, or a
        lane whose vehicles all look alike, never becomes background.
        Elsewhere it learns the frame. The learning
        rate follows MOG2's own schedule, ``1 / min(2 n, history)``.
        """
        rate = self._learning_rate()
        if rate is None:
            rate = 1.0 / min(2 * self._bg_frames, self.background_history)
        still = None
        objects = self._last_objects
        if objects is not None and objects.shape != image.shape[:2]:
            # The model's frame is downscaled (background_width): so are the regions.
            objects = cv2.resize(objects, image.shape[1::-1], interpolation=cv2.INTER_NEAREST)
        if objects is not None:
            moving = cv2.dilate(objects, structuring_element(max(5, image.shape[1] // 32) | 1))
            still = cv2.bitwise_not(moving)
        if still is None or self._still_mean.shape != image.shape:
            self._still_mean = image.astype(np.float32)
            self._subtractor.apply(image, learningRate=rate)
            return
        cv2.accumulateWeighted(image, self._still_mean, max(rate, _STILL_MEAN_RATE), mask=still)
        scene = image.copy()
        under = moving > 0
        scene[under] = self._still_mean[under].astype(np.uint8)
        self._subtractor.apply(scene, learningRate=rate)

    def _tone_curve(self, gray: np.ndarray) -> np.ndarray | None:
        """
        Return the lookup table that maps the frame's grey levels onto the still scene's.

        Auto-exposure and passing clouds change the whole frame at once, and
        not by a gain alone (a camera's tone curve bends as its exposure
        moves); a background model takes that for foreground everywhere. The
        camera is still, so each pixel outside the moving regions (on the
        grey frame ``gray`` downscaled 4x) pairs its grey level ``g`` with
        ``M``, the exponential mean (weight 0.05) of the frames already
        mapped, at the same place. The curve is the quadratic
        ``M = c0 + c1 g + c2 g^2`` fitted to the median ``M`` of each
        grey-level bin (weights: the bins' pixel counts): a vehicle entering
        unmasked is a minority of its bins, and the median passes it by. None
        unless the median pixel is :data:`_TONE_MIN_CHANGE` grey levels from
        ``M`` or more and the curve halves that.

        The bins' statistics take one sort: the key ``256 j + M`` (``j`` the
        bin, ``0 <= M <= 255``) orders the pixels by bin, then by ``M``
        within it (exact in float64, and ``M`` is the key less ``256 j``), so
        bin ``j``'s run ``[a, b)`` of the sorted ``M`` holds its median at
        ``(M[a + (n - 1) // 2] + M[a + n // 2]) / 2``, ``n = b - a`` (as
        ``np.median`` takes it); the mean grey level of a bin is its sum
        (``np.bincount``, exact: integer levels) over ``n``, rounded to
        float32 as the float32 mean is.
        """
        small8 = cv2.resize(gray, (max(1, gray.shape[1] // 4), max(1, gray.shape[0] // 4)),
                            interpolation=cv2.INTER_AREA)
        small = small8.astype(np.float32)
        if self._reference is None or self._reference.shape != small.shape:
            self._reference = small
            return None
        still = np.ones(small.shape, bool)
        if self._last_mask is not None and self._last_mask.shape == gray.shape:
            still = cv2.resize(self._last_mask, small.shape[::-1],
                               interpolation=cv2.INTER_NEAREST) == 0
        if still.sum() < _STILL_SHARE * still.size:
            # The last mask covers most of the view: pixels under it are then
            # a minority of their bins, which the medians pass by.
            still = np.ones(small.shape, bool)
        level, target = small[still], self._reference[still]
        # Integer grey levels: their bins by integer division (float // costs 10x).
        bins = (small8[still] // np.uint8(_TONE_BIN)).astype(np.intp)
        counts = np.bincount(bins)
        full = counts >= _TONE_MIN_COUNT
        if full.sum() < 3:
            return None
        # One sort by (bin, M): the key 256 j + M, then M = key - 256 j.
        ordered = np.sort(256.0 * bins + target.astype(np.float64))
        ordered -= np.repeat(256.0 * np.arange(counts.size), counts)
        starts = np.cumsum(counts) - counts
        a, n = starts[full], counts[full]
        lower = ordered[a + (n - 1) // 2].astype(np.float32)
        upper = ordered[a + n // 2].astype(np.float32)
        m = ((lower + upper) / np.float32(2.0)).astype(np.float64)
        g = (np.bincount(bins, level)[full] / n).astype(np.float32).astype(np.float64)
        coeffs = np.polyfit(g, m, 2, w=np.sqrt(counts[full]))
        grey = np.arange(256, dtype=np.float64)
        curve = np.polyval(coeffs, grey)
        # Only a curve that halves the median pixel's distance to the still
        # scene, from over the noise of compressed video, is an exposure
        # change (not a vehicle, not noise, not a flicker of a grey level: a
        # curve then costs more in quantisation than it saves).
        before = np.median(np.abs(target - level))
        after = np.median(np.abs(target - np.polyval(coeffs, level)))
        if before < _TONE_MIN_CHANGE or after > 0.5 * before:
            curve = None
        else:
            curve = np.clip(np.maximum.accumulate(curve), 0, 255).round().astype(np.uint8)
            small = cv2.LUT(small.astype(np.uint8), curve).astype(np.float32)
        self._reference[still] += 0.05 * (small[still] - self._reference[still])
        return curve

    def _noise_threshold(self, r: np.ndarray) -> np.ndarray:
        """Return ``max(floor, noise_k B)``, ``B`` the history before this frame."""
        if self._level is None or self._level.shape != r.shape:
            # No history yet: the first frame is the noise (nothing moves on it).
            self._level = np.maximum(r, np.float32(self.floor / self.noise_k))
            self._frames = 1
            return np.full_like(r, np.inf)
        return np.maximum(self._level * np.float32(self.noise_k), np.float32(self.floor))

    def _learn_noise(self, r: np.ndarray, mask: np.ndarray) -> None:
        """Step the per-pixel running median ``B`` of ``r`` outside the moving regions."""
        self._frames += 1
        # B <- B exp(+eta / 2) where r >= B, B exp(-eta / 2) elsewhere: a median
        # tracker whose step is a share of B, so it is scale-free; eta = 2/k
        # while the history is short, then 2 / noise_frames.
        eta = 2.0 / min(self._frames, self.noise_frames)
        up, down = np.float32(np.exp(0.5 * eta)), np.float32(np.exp(-0.5 * eta))
        # Vehicles and the flow Horn-Schunck spreads around them (W / 16 and
        # more) are not noise: on a busy lane they would otherwise be most of
        # every pixel's history, and a vehicle there would pass no threshold.
        width = mask.shape[1]
        spread = structuring_element(max(5, width // _SPREAD_DIVISOR) | 1)
        # Exact on the box of the mask grown by half the square (in_nonzero_box).
        near = in_nonzero_box(mask, spread.shape[0] // 2 + 1, lambda m: cv2.dilate(m, spread))
        # The step by a lookup: code 0 (r < B) down, 1 (r >= B) up, 255 (near
        # the mask) 1; numpy's where() over the frame costs 8x more.
        code = cv2.min(cv2.compare(r, self._level, cv2.CMP_GE), 1)
        cv2.bitwise_or(code, cv2.compare(near, 0, cv2.CMP_GT), dst=code)
        steps = np.ones(256, np.float32)
        steps[0], steps[1] = down, up
        self._level *= cv2.LUT(code, steps)
        cv2.max(self._level, float(np.float32(1e-3 * self.floor)), dst=self._level)

    def confident(self, gray: np.ndarray) -> np.ndarray:
        """
        Return where an image has the texture to measure flow (cue 2).

        Parameters
        ----------
        gray : numpy.ndarray
            ``(H, W)`` uint8 grey frame.

        Returns
        -------
        numpy.ndarray
            ``(H, W)`` uint8, 255 where ``lambda_min >= confidence sigma^2``
            (``sigma`` at least half a grey level, the quantisation's).

        """
        self.noise_sigma = image_noise_sigma(gray)
        # Float input: OpenCV scales 8-bit derivatives by 1/255.
        texture = cv2.cornerMinEigenVal(gray.astype(np.float32), 5, 3)
        level = self.confidence * max(self.noise_sigma, 0.5) ** 2
        return cv2.compare(texture, level, cv2.CMP_GE)

    def _compensate(self, flow: np.ndarray, gray: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray | None]:
        """
        Fit the camera motion since the last frame; return the flow less it.

        Returns the residual flow and its squared length (None where no
        motion is subtracted: the flow is then the residual).
        """
        shape = gray.shape
        self.transform, self.shake = _IDENTITY, (0.0, 0.0)
        if self._prev_gray is None or self._prev_gray.shape != shape:
            return flow, None
        usable = None
        if self._last_mask is not None and self._last_mask.shape == shape:
            usable = cv2.bitwise_not(cv2.dilate(self._last_mask, structuring_element(9)))
        transform, support = fit_camera_motion(self._prev_gray, gray, usable)
        h, w = shape
        # V_cam(p) = A p + b - p is affine: its value at the four corners and
        # the centre needs no field.
        a = np.asarray(transform, np.float64)
        points = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1],
                           [w // 2, h // 2]], np.float64)
        cam = points @ (a[:, :2] - np.eye(2)).T + a[:, 2]
        if np.hypot(cam[:4, 0], cam[:4, 1]).max() > self.reset_px:
            if support < _RESET_SUPPORT:
                # A large motion only part of the view makes: vehicles, not the camera.
                return flow, None
            # The view moved (a PTZ move, a bump): the models no longer describe it.
            self.resets += 1
            self._level = None
            self._subtractor = None
        self.transform = transform
        self.shake = (float(np.float32(cam[4, 0])), float(np.float32(cam[4, 1])))
        # R = V - V_cam and |R|^2 in one pass (bit-identical to camera_flow,
        # a subtraction and the square).
        return camera_residual(flow, transform)

    def process(self, flow: np.ndarray, image: np.ndarray | None = None) -> np.ndarray:
        """
        Turn one frame's flow (and image) into a motion mask.

        Parameters
        ----------
        flow : numpy.ndarray
            ``(H, W, 2)`` float32 flow from the previous frame to this one,
            px/frame.
        image : numpy.ndarray, optional
            This frame, ``(H, W)`` mono or ``(H, W, 3)`` BGR uint8. Without it
            there is no camera-motion compensation, confidence or background
            cue.

        Returns
        -------
        numpy.ndarray
            ``(H, W)`` uint8 mask, 255 where moving.

        Raises
        ------
        ValueError
            On a flow that is not ``(H, W, 2)`` float or an image of another
            size.

        """
        if (not isinstance(flow, np.ndarray) or flow.ndim != 3 or flow.shape[2] != 2
                or flow.dtype.kind != 'f' or 0 in flow.shape):
            raise ValueError(f'flow: expected a non-empty (H, W, 2) float array, got '
                             f'{getattr(flow, "shape", type(flow).__name__)}')
        shape = flow.shape[:2]
        if image is not None and image.shape[:2] != shape:
            raise ValueError(f'image: size {image.shape[:2]} differs from the flow {shape}')
        flow = flow.astype(np.float32, copy=False)
        if not np.isfinite(flow).all():
            # Only a flow with NaN or inf pays for the copy that zeroes them.
            flow = np.nan_to_num(flow, nan=0.0, posinf=0.0, neginf=0.0)
        if image is not None and image.dtype != np.uint8:
            raise ValueError(f'image: expected uint8 pixels, got {image.dtype}')
        gray = None if image is None else self._gray(image)
        residual, r = flow, None
        if self.compensate and gray is not None:
            residual, r = self._compensate(flow, gray)
        # Without this frame the next fit would span two frames: start again.
        self._prev_gray = gray
        if r is None:
            r = residual[:, :, 0] * residual[:, :, 0] + residual[:, :, 1] * residual[:, :, 1]
        # (cv2.compare takes a float32 image or a float: the scalar is rounded
        # to float32 as numpy's comparison with np.float32(floor) does.)
        threshold = (self._noise_threshold(r) if self.noise_k > 0
                     else float(np.float32(self.floor)))
        moving = cv2.compare(r, threshold, cv2.CMP_GE)
        objects = None
        cuts: list = []
        if self.background and image is not None:
            # The shape is the foreground's, the motion the flow's: keep each
            # foreground region that holds moving pixels.
            foreground = self._foreground(image, gray)
            size = self.median_size
            if size > 1:
                # Filters of the mask work on the box of its pixels (exact:
                # in_nonzero_box).
                foreground = in_nonzero_box(foreground, size,
                                            lambda m: cv2.medianBlur(m, size))
            mask = hysteresis_mask(cv2.bitwise_and(moving, foreground), foreground)
            # Whole foreground regions that move: what the background model
            # must not learn on the next frame (a uniform vehicle entering the
            # view moves only at its front edge).
            objects = mask
            if self.refine_fraction > 0.0:
                # Horn-Schunck spreads a vehicle's flow over the foreground beside
                # it (compression blocks, a ghost): keep |R| >= fraction * peak,
                # then the foreground inside the hull of what is kept, so a slow,
                # uniform vehicle whose flow is strong only at its front and back
                # edges stays whole.
                refined = refine_half_max(mask, r, fraction=self.refine_fraction)
                if size > 1:
                    refined = in_nonzero_box(refined, size, lambda m: cv2.medianBlur(m, size))
                # Pieces of one vehicle (windows, wheels and dark sides are often
                # background or shadow to MOG2) join across gaps of W / 48.
                join = structuring_element(max(5, shape[1] // 48) | 1)
                # Vehicles abreast are cut apart, but not from their shadows.
                mask, cuts = vehicle_hulls(refined, in_nonzero_box(
                    mask, join.shape[0], lambda m: cv2.morphologyEx(m, cv2.MORPH_CLOSE, join)),
                    residual, body=mask, history=self._cut_history,
                    shadow=ShadowTest(gray, self._background_gray))
        else:
            if gray is not None and self.confidence > 0.0:
                moving = cv2.bitwise_and(moving, self.confident(gray))
            mask = cv2.medianBlur(moving, self.median_size) if self.median_size > 1 else moving
        close, opening = self._close, self._open
        if close is not None:
            mask = in_nonzero_box(mask, close.shape[0],
                                  lambda m: cv2.morphologyEx(m, cv2.MORPH_CLOSE, close))
        if opening is not None:
            mask = in_nonzero_box(mask, opening.shape[0],
                                  lambda m: cv2.morphologyEx(m, cv2.MORPH_OPEN, opening))
        # Last, so no closing joins them again: vehicles side by side, and
        # vehicles passing each other.
        if cuts:
            mask = apply_cuts(mask, cuts, margin=self.close_margin)
        mask = split_by_direction(mask, residual)
        if self.noise_k > 0:
            self._learn_noise(r, mask)
        self._last_mask = mask
        self._last_objects = mask if objects is None else cv2.bitwise_or(mask, objects)
        if self.background and self.dwell_factor > 0.0:
            most = _DWELL_MOST_HISTORIES * self.background_history
            self.dwell = max(longest_dwell(mask, residual, r, moving, most), self.dwell - 1.0)
        return mask

"""
Vehicle shapes from the strong-flow marks of each foreground region.

The motion evidence keeps, in each foreground region, the pixels of strong
flow (``|R| >= fraction * peak``) and fills their convex hull: one vehicle's
pieces (windows, wheels, the front and back edges of a slow uniform body)
become one shape. Two vehicles side by side in adjacent lanes share a
region (their foreground touches, or the closing over gaps joins it), and
one hull over both is one blob on two vehicles, which no later step parts.

Their marks lie apart *across* the motion, where one vehicle's do not: a
vehicle's strong flow sits at its edges along the motion (its front and
back) and on its texture, all within its extent across the motion. So each
region's marks are projected on the normal ``n`` of the region's motion
axis ``e`` (the principal axis of its flow, ``theta = atan2(2 S_uv, S_uu -
S_vv) / 2`` as in
:func:`~vspeed_ros.core.motion.motion_evidence.split_by_direction`), and
the profile of that projection (marks per ``BIN_PX`` pixels, smoothed over
``SMOOTH_BINS`` bins) is cut at its deepest valley when the valley holds
less than ``VALLEY`` of the lower of the two peaks beside it and each side
holds at least ``SIDE_SHARE`` of the marks. Each side is cut again the same
way (three vehicles abreast), up to ``MAX_CUTS`` cuts. Each part gets its own
hull, and each cut is a straight line ``n . x = c`` that :func:`apply_cuts`
clears, after the mask's closing and opening, in a band of ``CUT_HALF_WIDTH``
on either side across the parts' box: wider than ``sqrt(2) / 2``, so no
8-connected path crosses it, and no closing joins the parts again.

A region is cut only when each of its cuts was also proposed on
``LASTING_FRAMES - 1`` of the last ``MEMORY_FRAMES`` frames (a box
overlapping by ``SAME_BOX_IOU``, a normal within ``SAME_ANGLE``): vehicles
abreast stay abreast for many frames, while a gap across one close vehicle
(the foreground of its roof and of its lower body apart) comes and goes.
Until then the region keeps its one hull: a mask that shrinks where the
vehicle is lets the background model learn the vehicle (its ghost fed back
into the masks of the urban scene).

A vehicle's cast shadow and its own shaded side (a truck's, a van's) lie
beside it across the motion for as long as it is in view, with a valley of
marks between them: no cut is made beside a part that the shadow test
(:mod:`vspeed_ros.core.motion.shadows`) takes for a shadow.
"""

from typing import Callable, NamedTuple

import cv2
import numpy as np

from vspeed_ros.core.motion.segmentation import box_labels

#: Width of a bin of the profile across the motion, px.
BIN_PX = 2.0
#: Bins of the box filter that smooths the profile.
SMOOTH_BINS = 3
#: A valley is a cut when it holds less than this share of the lower peak beside it.
VALLEY = 0.25
#: Each side of a cut holds at least this share of the marks.
SIDE_SHARE = 0.2
#: Most cuts of one region.
MAX_CUTS = 2
#: Each side of a cut holds at least this share of the frame's pixels in marks: far
#: vehicles (a few hundred pixels) are not cut, their tracks too short to follow apart
#: (1/2000: hd's far pairs at 200 m switched ids, highway's far queue read 0.02 km/h worse).
SIDE_MIN_FRAME_SHARE = 1.0 / 1000.0
#: Half the width of the band a cut clears, px (over sqrt(2) / 2: 8-connectivity).
CUT_HALF_WIDTH = 1.0
#: A cut is made when found on this frame and ``LASTING_FRAMES - 1`` of the ...
LASTING_FRAMES = 3
#: ... last frames remembered (vehicles abreast stay abreast; their valley may flicker).
MEMORY_FRAMES = 3
#: Two frames' cuts are one when their boxes overlap this much (intersection over union) ...
SAME_BOX_IOU = 0.3
#: ... and their normals differ by less than this, rad.
SAME_ANGLE = 0.3


class Cut(NamedTuple):
    """A straight cut ``nx u + ny v = c`` between two vehicles, within a box."""

    nx: float
    ny: float
    c: float
    box: tuple[int, int, int, int]


def _counts(values: np.ndarray, low: float, bins: int) -> np.ndarray:
    """Return the count of ``values`` per ``BIN_PX`` bin from ``low`` (outliers out)."""
    index = ((values - low) // BIN_PX).astype(np.intp)
    index = index[(index >= 0) & (index < bins)]
    return np.bincount(index, minlength=bins)


def _smooth(counts: np.ndarray) -> np.ndarray:
    """Return counts smoothed over ``SMOOTH_BINS`` bins."""
    return np.convolve(counts, np.ones(SMOOTH_BINS) / SMOOTH_BINS, mode='same')


def profile_cut(across: np.ndarray, body: np.ndarray | None = None, valley: float = VALLEY,
                side_share: float = SIDE_SHARE, side_min: int = 0) -> float | None:
    """
    Find where to cut a set of marks across the motion, if anywhere.

    Parameters
    ----------
    across : numpy.ndarray
        ``(N,)`` the marks' coordinates across the motion, px.
    body : numpy.ndarray, optional
        The same coordinate of the region's foreground pixels: a cut must
        also be a valley of theirs (between two vehicles lies road; between
        the roof line and the wheels of one lies its uniform body, which is
        foreground).
    valley : float, optional
        Largest valley, as a share of the lower peak beside it (of the marks,
        and of the body).
    side_share : float, optional
        Least share of the marks on each side.
    side_min : int, optional
        Least number of marks on each side.

    Returns
    -------
    float or None
        The cut (marks below it go one way), or None: one vehicle.

    """
    if len(across) < 2:
        return None
    low = float(across.min())
    bins = int((float(across.max()) - low) // BIN_PX) + 1
    if bins < 3:
        return None
    counts = _counts(across, low, bins)
    profile = _smooth(counts)
    if body is not None:
        # The deeper of the two valleys decides nothing: both must be valleys.
        fill = _smooth(_counts(body, low, bins))
        profile = np.maximum(profile / max(profile.max(), 1e-9), fill / max(fill.max(), 1e-9))
    # Peaks on either side of each bin: running maxima from the left and right.
    left = np.maximum.accumulate(profile)
    right = np.maximum.accumulate(profile[::-1])[::-1]
    below = np.cumsum(counts)
    total = below[-1]
    k = np.arange(bins)
    least = max(side_share * total, side_min)
    ok = ((below - counts >= least) & (total - below >= least)
          & (k > 0) & (k < bins - 1))
    depth = profile / np.maximum(np.minimum(left, right), 1e-9)
    depth[~ok] = np.inf
    best = int(np.argmin(depth))
    if not depth[best] < valley:
        return None
    return low + (best + 0.5) * BIN_PX


def _cut_lines(across: np.ndarray, body: np.ndarray | None, cuts_left: int,
               side_min: int = 0) -> list[float]:
    """Return the cuts of a set of marks, at most ``cuts_left``, in increasing order."""
    if cuts_left <= 0:
        return []
    cut = profile_cut(across, body, side_min=side_min)
    if cut is None:
        return []
    lower = across < cut
    below = above = None
    if body is not None:
        below, above = body[body < cut], body[body >= cut]
    low_cuts = _cut_lines(across[lower], below, cuts_left - 1, side_min)
    high_cuts = _cut_lines(across[~lower], above, cuts_left - 1 - len(low_cuts), side_min)
    return low_cuts + [cut] + high_cuts


def _by_region(mask: np.ndarray, labels: np.ndarray, count: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Return a mask's pixels in the regions, grouped by region.

    Returns
    -------
    tuple
        ``(us, vs, region, starts)``: box coordinates and region of each
        pixel, sorted by region (raster order kept within one), and where
        each region's pixels start (``count + 1`` entries).

    """
    vs, us = np.nonzero(mask)
    region_of = labels[vs, us]
    # A stable sort keeps each region's pixels in raster order; on 16-bit labels
    # numpy's stable sort is a radix sort.
    order = np.argsort(region_of.astype(np.uint16) if count <= 1 << 16 else region_of,
                       kind='stable')
    region_of = region_of[order]
    return us[order], vs[order], region_of, np.searchsorted(region_of, np.arange(count + 1))


def _without_shadows(lines: list[float], across: np.ndarray, us: np.ndarray, vs: np.ndarray,
                     shadow: Callable[[np.ndarray, np.ndarray], bool]) -> list[float]:
    """Return the cuts, in order, less every cut beside a part that is a shadow."""
    ordered = sorted(lines)
    # Part k lies between cut k - 1 and cut k (at a cut: above it, as _cut_lines).
    part = np.searchsorted(ordered, across, side='right')
    dark = [shadow(us[part == k], vs[part == k]) for k in range(len(ordered) + 1)]
    return [cut for k, cut in enumerate(ordered) if not (dark[k] or dark[k + 1])]


def vehicle_hulls(points: np.ndarray, regions: np.ndarray, flow: np.ndarray,
                  body: np.ndarray | None = None, history: list[list[Cut]] | None = None,
                  shadow: Callable[[np.ndarray, np.ndarray], bool] | None = None
                  ) -> tuple[np.ndarray, list[Cut]]:
    """
    Fill, within each region, the convex hull of each part of its marks.

    Parameters
    ----------
    points : numpy.ndarray
        ``(H, W)`` uint8, non-zero at the marks (pixels of strong flow);
        marks outside every region are ignored.
    regions : numpy.ndarray
        ``(H, W)`` uint8 mask whose 8-connected regions group the marks.
    flow : numpy.ndarray
        ``(H, W, 2)`` float flow (px/frame) that gives each region its
        motion axis.
    body : numpy.ndarray, optional
        ``(H, W)`` uint8 foreground (the vehicles' bodies): a cut must lie
        in a valley of it too (see :func:`profile_cut`).
    history : list of list of Cut, optional
        The cuts proposed on the previous frames, oldest first: a region is
        cut only when each of its cuts was proposed on ``LASTING_FRAMES - 1``
        of them (vehicles abreast stay abreast; a gap
        inside one vehicle comes and goes). This frame's proposals are
        appended (the list keeps ``MEMORY_FRAMES``). None: no such test.
    shadow : callable, optional
        ``shadow(us, vs)``: whether the pixels at columns ``us`` and rows
        ``vs`` (a part's foreground, or its marks without ``body``) are a
        shadow (:class:`~vspeed_ros.core.motion.shadows.ShadowTest`). A
        cut beside a shadow is not made (nor proposed): a vehicle's shadow
        and shaded side are part of it. None: no such test.

    Returns
    -------
    mask : numpy.ndarray
        ``(H, W)`` uint8, 255 inside the hulls.
    cuts : list of Cut
        The lines between the parts of a region, for :func:`apply_cuts`
        (the hulls of one region's parts may overlap until then).

    """
    out = np.zeros_like(regions)
    cuts: list[Cut] = []
    proposed: list[Cut] = []
    labelled = box_labels(regions)
    if labelled is None:
        return _remember(out, cuts, proposed, history)
    box, labels, count = labelled
    side_min = int(SIDE_MIN_FRAME_SHARE * regions.shape[0] * regions.shape[1])
    us, vs, region_of, starts = _by_region(points[box], labels, count)
    if len(us) == 0:
        return _remember(out, cuts, proposed, history)
    if body is not None:
        body_us, body_vs, _, body_starts = _by_region(body[box], labels, count)
    u = flow[box][vs, us, 0].astype(np.float64)
    v = flow[box][vs, us, 1].astype(np.float64)
    s_uu = np.bincount(region_of, u * u, count)
    s_uv = np.bincount(region_of, u * v, count)
    s_vv = np.bincount(region_of, v * v, count)
    theta = 0.5 * np.arctan2(2.0 * s_uv, s_uu - s_vv)
    coords = np.stack([us + box[1].start, vs + box[0].start], axis=1).astype(np.int32)
    for region in range(1, count):
        mine = coords[starts[region]:starts[region + 1]]
        if len(mine) == 0:
            continue
        # n . x with n = (-sin theta, cos theta): the position across the motion.
        nx, ny = -float(np.sin(theta[region])), float(np.cos(theta[region]))
        across_body = None
        across = nx * mine[:, 0] + ny * mine[:, 1]
        if body is not None:
            a, b = body_starts[region], body_starts[region + 1]
            body_u, body_v = body_us[a:b] + box[1].start, body_vs[a:b] + box[0].start
            across_body = nx * body_u + ny * body_v
        lines = _cut_lines(across, across_body, MAX_CUTS, side_min)
        if lines and shadow is not None:
            if body is None:
                lines = _without_shadows(lines, across, mine[:, 0], mine[:, 1], shadow)
            else:
                lines = _without_shadows(lines, across_body, body_u, body_v, shadow)
        if lines:
            # Part k lies between cut k - 1 and cut k (at a cut: above it).
            part = np.searchsorted(lines, across, side='right')
            hulls = [cv2.convexHull(mine[part == p]) for p in range(part.max() + 1)
                     if np.any(part == p)]
            x0, y0, w, h = cv2.boundingRect(np.concatenate(hulls))
            found = [Cut(nx, ny, c, (x0, y0, x0 + w, y0 + h)) for c in lines]
            proposed.extend(found)
            if history is None or all(_lasting(cut, history) for cut in found):
                for hull in hulls:
                    cv2.fillConvexPoly(out, hull, 255)
                cuts.extend(found)
                continue
        # One vehicle (or a cut not yet seen on enough frames): the region's hull.
        cv2.fillConvexPoly(out, cv2.convexHull(mine), 255)
    return _remember(out, cuts, proposed, history)


def _remember(out: np.ndarray, cuts: list[Cut], proposed: list[Cut],
              history: list[list[Cut]] | None) -> tuple[np.ndarray, list[Cut]]:
    """Append this frame's proposed cuts to the history (kept short); return the result."""
    if history is not None:
        history.append(proposed)
        del history[:-MEMORY_FRAMES]
    return out, cuts


def apply_cuts(mask: np.ndarray, cuts: list[Cut], margin: int = 0) -> np.ndarray:
    """
    Clear each cut's band in a mask, within the cut's box.

    Parameters
    ----------
    mask : numpy.ndarray
        ``(H, W)`` uint8 mask (changed in place).
    cuts : list of Cut
        From :func:`vehicle_hulls`.
    margin : int, optional
        Pixels added to each side of a cut's box (what the filters after
        :func:`vehicle_hulls` may have grown a shape by).

    Returns
    -------
    numpy.ndarray
        ``mask``, with ``|nx u + ny v - c| <= CUT_HALF_WIDTH`` cleared in
        each cut's box.

    """
    height, width = mask.shape
    for cut in cuts:
        x0, y0 = max(0, cut.box[0] - margin), max(0, cut.box[1] - margin)
        x1, y1 = min(width, cut.box[2] + margin), min(height, cut.box[3] + margin)
        if x1 <= x0 or y1 <= y0:
            continue
        us = np.arange(x0, x1, dtype=np.float64)[None, :]
        vs = np.arange(y0, y1, dtype=np.float64)[:, None]
        band = np.abs(cut.nx * us + cut.ny * vs - cut.c) <= CUT_HALF_WIDTH
        mask[y0:y1, x0:x1][band] = 0
    return mask


def _same(a: Cut, b: Cut) -> bool:
    """Tell whether two frames' cuts are one cut (overlapping boxes, similar normals)."""
    ix = min(a.box[2], b.box[2]) - max(a.box[0], b.box[0])
    iy = min(a.box[3], b.box[3]) - max(a.box[1], b.box[1])
    if ix <= 0 or iy <= 0:
        return False
    inter = ix * iy
    union = ((a.box[2] - a.box[0]) * (a.box[3] - a.box[1])
             + (b.box[2] - b.box[0]) * (b.box[3] - b.box[1]) - inter)
    return inter >= SAME_BOX_IOU * union and abs(a.nx * b.nx + a.ny * b.ny) >= np.cos(SAME_ANGLE)


def _lasting(cut: Cut, history: list[list[Cut]]) -> bool:
    """Tell whether a cut was proposed on ``LASTING_FRAMES - 1`` of the frames remembered."""
    return sum(any(_same(cut, old) for old in frame) for frame in history) >= LASTING_FRAMES - 1

"""
The per-frame pipeline, in three steps that also run one per node.

``FlowStep`` (flow_node): optical flow between the previous and this frame,
px/frame. ``BlobStep`` (blob_node): threshold of ``|V|^2`` and a median
filter (the motion mask), then blob analysis. ``TrackingStep`` (speed_node):
stamp checks, tracking on the road and, per vehicle, the speed over its
well-measured span. :class:`MotionPipeline` chains them for ``estimate`` and
the single-process ``pipeline`` node, so every way of running computes the
same numbers.
"""

from dataclasses import dataclass, field
from typing import Any, Mapping

import cv2
import numpy as np

from vspeed_ros.core.camera.road_scale import RoadScale
from vspeed_ros.core.flow.estimator import make_flow_estimator
from vspeed_ros.core.flow.validation import to_intensity
from vspeed_ros.core.formats.tables import empty_blobs, empty_vehicles
from vspeed_ros.core.intake.frame import Frame
from vspeed_ros.core.intake.timebase import StampVerdict, Timebase
from vspeed_ros.core.motion.blobs import find_blobs
from vspeed_ros.core.motion.motion_evidence import MotionEvidence
from vspeed_ros.core.motion.segmentation import MotionSegmenter
from vspeed_ros.core.output.overlay import draw_overlay
from vspeed_ros.core.output.report import vehicle_record
from vspeed_ros.core.pipeline.params import group_options, validate_params
from vspeed_ros.core.tracking.measure_point import plane_height
from vspeed_ros.core.tracking.speed import vehicle_speed
from vspeed_ros.core.tracking.tracking import Tracker, TrackHistory

# Verdicts under which a frame is used.
_USED = (StampVerdict.OK, StampVerdict.RESET)


def _params(params: Mapping[str, Any] | None) -> dict[str, Any]:
    """Return validated parameters (defaults for those not given)."""
    return validate_params(params or {})


class FlowStep:
    """
    Optical flow of each frame against the previous one.

    With ``flow.scale`` s < 1 the flow is computed on both frames downscaled
    to ``round(s W) x round(s H)`` (``cv2.INTER_AREA``, the pixel-area mean),
    then upsampled to ``W x H`` (``cv2.INTER_LINEAR``) and multiplied by the
    size ratio ``W / w``, ``H / h`` (1/s), so it is in px/frame of the full
    image whatever the method. The estimator (and its warm start) only ever
    sees the small frames.

    Parameters
    ----------
    params : mapping, optional
        Pipeline parameters (``flow.method``, ``flow.scale`` and
        ``flow.<method>.*``); any subset, validated.

    """

    def __init__(self, params: Mapping[str, Any] | None = None) -> None:
        values = _params(params)
        self.method = values['flow.method']
        self.scale = values['flow.scale']
        options = group_options(values, f'flow.{self.method}')
        self.estimator = make_flow_estimator(self.method, **options)
        self._prev: np.ndarray | None = None
        self._prev_shape: tuple[int, ...] | None = None

    def reset(self) -> None:
        """Forget the previous frame (a new sequence starts)."""
        self._prev = None
        self._prev_shape = None
        self.estimator.reset()

    def flow_size(self, width: int, height: int) -> tuple[int, int]:
        """
        Return the image size the flow is computed at.

        Parameters
        ----------
        width, height : int
            Full image size in pixels.

        Returns
        -------
        tuple of int
            ``(w, h) = (round(s W), round(s H))``, at least 1 pixel each.

        """
        return (max(1, round(self.scale * width)), max(1, round(self.scale * height)))

    def _intensity(self, image: np.ndarray) -> np.ndarray:
        """
        Return the frame's float32 intensity at :meth:`flow_size`.

        Converted once per frame: it is the next frame's ``prev`` as it is
        (at 1280x720 BGR the conversion is a few ms, a tenth of the flow).
        Intensity is linear in the channels, so downscaling after the
        conversion is downscaling the colour frame, without its uint8
        rounding.
        """
        intensity = to_intensity(image, 'image')
        height, width = intensity.shape
        size = self.flow_size(width, height)
        if size == (width, height):
            return intensity
        return cv2.resize(intensity, size, interpolation=cv2.INTER_AREA)

    def _upscale(self, flow: np.ndarray, width: int, height: int) -> np.ndarray:
        """Return a small-image flow at ``W x H`` in full-resolution px/frame."""
        small_h, small_w = flow.shape[:2]
        if (small_w, small_h) == (width, height):
            return flow
        full = cv2.resize(flow, (width, height), interpolation=cv2.INTER_LINEAR)
        # A displacement of d small pixels spans d * W / w full pixels (W / w = 1/s).
        full *= np.array([width / small_w, height / small_h], np.float32)
        return full

    def process(self, image: np.ndarray) -> np.ndarray | None:
        """
        Return the flow from the previous image to this one.

        Parameters
        ----------
        image : numpy.ndarray
            ``(H, W)`` mono or ``(H, W, 3)`` BGR frame.

        Returns
        -------
        numpy.ndarray or None
            ``(H, W, 2)`` float32 flow in px/frame of the full image, or None
            for the first frame (and the first after a size change or
            :meth:`reset`).

        """
        small = self._intensity(image)
        prev, prev_shape = self._prev, self._prev_shape
        self._prev, self._prev_shape = small, image.shape
        if prev is None or prev_shape != image.shape:
            if prev is not None:
                self.estimator.reset()
            return None
        height, width = image.shape[:2]
        return self._upscale(self.estimator.compute(prev, small), width, height)


def roi_mask_from_polygon(polygon: tuple[float, ...], width: int, height: int
                          ) -> np.ndarray | None:
    """
    Rasterise the ``blobs.roi`` polygon.

    Parameters
    ----------
    polygon : tuple of float
        ``u1, v1, u2, v2, ...`` in pixels; empty for no region of interest.
    width, height : int
        Image size.

    Returns
    -------
    numpy.ndarray or None
        ``(H, W)`` uint8 mask, 255 inside, or None without a polygon.

    """
    if not polygon:
        return None
    mask = np.zeros((height, width), np.uint8)
    points = np.round(np.asarray(polygon, np.float64).reshape(-1, 2)).astype(np.int32)
    cv2.fillPoly(mask, [points], 255)
    return mask


class BlobStep:
    """
    Motion mask and blobs from a flow field.

    Parameters
    ----------
    params : mapping, optional
        Pipeline parameters (``segmentation.*``, ``blobs.*``).
    mapping : object, optional
        ``image_to_road(u, v, height=0.0)`` of the calibration. With it and
        ``segmentation.space: road`` the threshold is on each pixel's road
        speed (:class:`vspeed_ros.core.camera.road_scale.RoadScale`, on the plane of
        ``tracking.point_height_m`` for ``centroid_at_height``, else the
        road); None (or ``space: image``): on ``|V|^2`` in pixels.

    """

    def __init__(self, params: Mapping[str, Any] | None = None, mapping: Any = None) -> None:
        values = _params(params)
        opts = {name: value for name, value in group_options(values, 'segmentation').items()
                if '.' not in name}
        # running_weight 0 stands for the seed's mean over all frames (None).
        opts['running_weight'] = opts['running_weight'] or None
        space = opts.pop('space')
        mode = opts.pop('mode')
        self.roi = values['blobs.roi']
        polygon = np.asarray(self.roi, np.float64).reshape(-1, 2) if self.roi else None
        self.segmenter = MotionSegmenter(roi=polygon, **opts)
        #: The motion-evidence stage (``segmentation.mode: evidence``), else None.
        self.evidence = None
        if mode == 'evidence':
            self.evidence = MotionEvidence(
                median_size=opts['median_size'], close_size=opts['close_size'],
                open_size=opts['open_size'],
                **group_options(values, 'segmentation.evidence'))
        self.min_area = values['blobs.min_area']
        self.max_area = values['blobs.max_area']
        self._roi_mask: np.ndarray | None = None
        #: The calibration mapping used for road-unit thresholds (None: image units).
        self.mapping = mapping if space == 'road' else None
        self.plane_height = plane_height(values['tracking.measure_point'],
                                         values['tracking.point_height_m'])
        self._scale: RoadScale | None = None

    def road_scale(self, width: int, height: int) -> RoadScale | None:
        """
        Return the road scale of an image size (computed once per size).

        Parameters
        ----------
        width, height : int
            Image size in pixels.

        Returns
        -------
        RoadScale or None
            None when the threshold is in image units.

        """
        if self.mapping is None:
            return None
        if self._scale is None or self._scale.shape != (height, width):
            self._scale = RoadScale.from_mapping(self.mapping, width, height,
                                                 plane_height=self.plane_height)
        return self._scale

    def reset(self) -> None:
        """Forget the running statistics and models (a new sequence starts)."""
        self.segmenter.reset()
        if self.evidence is not None:
            self.evidence.reset()

    def process(self, flow: np.ndarray, dt: float | None = None,
                image: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """
        Segment a flow field and find its blobs.

        Parameters
        ----------
        flow : numpy.ndarray
            ``(H, W, 2)`` float32 flow in px/frame.
        dt : float, optional
            Time between the flow's two frames, seconds (their stamps'
            difference); needed for road-unit thresholds (seed mode).
        image : numpy.ndarray, optional
            The flow's second frame (mono or BGR uint8), for the motion
            evidence's camera motion and background model; without it the
            evidence mode uses the flow alone (no camera-motion
            compensation).

        Returns
        -------
        mask : numpy.ndarray
            ``(H, W)`` uint8 motion mask (255 moving).
        blobs : numpy.ndarray
            Blob table (:data:`BLOB_DTYPE`); ``clipped`` set for blobs on the
            image border or cut by the region of interest.

        Raises
        ------
        ValueError
            If road-unit thresholds are on and ``dt`` is missing or not
            positive.

        """
        height, width = flow.shape[:2]
        if self.roi and (self._roi_mask is None or self._roi_mask.shape != (height, width)):
            self._roi_mask = roi_mask_from_polygon(self.roi, width, height)
        if self.evidence is not None:
            mask = self.evidence.process(flow, image)
            # The background model and the filters leave a gap of a few pixels
            # at the border: a vehicle that close is taken as cut by it.
            return mask, find_blobs(mask, flow, min_area=self.min_area, max_area=self.max_area,
                                    roi_mask=self._roi_mask, border_px=max(2, width // 100))
        scale = self.road_scale(width, height)
        road_speed2 = None
        if scale is not None:
            if dt is None:
                raise ValueError('dt: the frame interval is needed for a road-unit threshold '
                                 '(segmentation.space: road)')
            road_speed2 = scale.speed_squared(flow, dt)
        mask = self.segmenter.segment(flow, road_speed2)
        blobs = find_blobs(mask, flow, min_area=self.min_area, max_area=self.max_area,
                           roi_mask=self._roi_mask)
        return mask, blobs


class TrackingStep:
    """
    Stamp checks, tracking and per-vehicle speeds.

    Parameters
    ----------
    params : mapping, optional
        Pipeline parameters (``tracking.*``, ``speed.*``).
    mapping : object, optional
        ``image_to_road(u, v, height=0.0)`` of the calibration; None tracks
        in image space (pixels, px/s).

    """

    def __init__(self, params: Mapping[str, Any] | None = None, mapping: Any = None) -> None:
        values = _params(params)
        opts = group_options(values, 'tracking')
        self.timebase = Timebase(backward_reset_s=opts.pop('backward_reset_s'))
        self.tracker = Tracker(mapping, **opts)
        self.units = 'px' if mapping is None else 'm'
        self.speed_options = {'method': values['speed.method'],
                              'min_frames': values['speed.min_measured_frames'],
                              'min_duration_s': values['speed.min_duration_s']}
        self.last_verdict: StampVerdict | None = None
        self._finished: list[TrackHistory] = []

    def process(self, blobs: np.ndarray, stamp: float, frame_index: int) -> np.ndarray | None:
        """
        Track a frame's blobs.

        Parameters
        ----------
        blobs : numpy.ndarray
            The frame's blobs (:data:`BLOB_DTYPE`).
        stamp : float
            The frame's stamp in seconds.
        frame_index : int
            The frame's index in its input.

        Returns
        -------
        numpy.ndarray or None
            Live tracks (:data:`VEHICLE_DTYPE`), or None when the frame is
            dropped for a duplicate, backward or invalid stamp (see
            :attr:`last_verdict` and ``timebase.counts``). A jump far back
            in time ends every track first.

        """
        self.last_verdict = verdict = self.timebase.check(stamp)
        if verdict not in _USED:
            return None
        if verdict is StampVerdict.RESET:
            self._finished.extend(self.tracker.finish())
        vehicles = self.tracker.update(blobs, stamp, frame_index)
        self._finished.extend(self.tracker.pop_finished())
        return vehicles

    def pop_finished(self) -> list[TrackHistory]:
        """
        Return the vehicles whose tracks ended since the last call.

        Returns
        -------
        list of TrackHistory
            Ended tracks that had an id.

        """
        done, self._finished = self._finished, []
        return done

    def finish(self) -> list[TrackHistory]:
        """
        End every track (end of input) and return every unreported vehicle.

        Returns
        -------
        list of TrackHistory
            Ended tracks not yet returned by :meth:`pop_finished`.

        """
        self._finished.extend(self.tracker.finish())
        return self.pop_finished()

    def vehicle_entry(self, history: TrackHistory) -> dict[str, Any]:
        """
        Return a vehicle's report entry, its speed over the well-measured span.

        Parameters
        ----------
        history : TrackHistory
            An ended (or live) track.

        Returns
        -------
        dict
            See :func:`vspeed_ros.core.output.report.vehicle_record`.

        """
        a = history.arrays()
        estimate = vehicle_speed(a['t'], a['x'], a['y'], a['measured'], **self.speed_options)
        return vehicle_record(history, estimate, self.units)

    def draw(self, image: np.ndarray, vehicles: np.ndarray | None,
             blobs: np.ndarray | None = None, trail: int = 60) -> np.ndarray:
        """
        Draw the live tracks on a frame (the overlay).

        Parameters
        ----------
        image : numpy.ndarray
            The frame (mono or BGR uint8).
        vehicles : numpy.ndarray or None
            The frame's :meth:`process` result.
        blobs : numpy.ndarray, optional
            The frame's blobs, drawn thin.
        trail : int
            Number of past points drawn per track.

        Returns
        -------
        numpy.ndarray
            BGR image.

        """
        if vehicles is None:
            vehicles = empty_vehicles()
        boxes, trails = {}, {}
        for hist in self.tracker.live_histories:
            boxes[hist.track_id] = hist.boxes[-1]
            trails[hist.track_id] = list(zip(hist.u[-trail:], hist.v[-trail:]))
        return draw_overlay(image, vehicles, boxes, trails, blobs, self.units)


@dataclass
class PipelineResult:
    """
    Everything the pipeline made of one frame.

    Attributes
    ----------
    frame : Frame
        The input frame.
    verdict : StampVerdict
        The stamp check; for dropped frames nothing else is computed.
    flow : numpy.ndarray or None
        ``(H, W, 2)`` px/frame (None for the first frame and dropped ones).
    mask : numpy.ndarray or None
        ``(H, W)`` uint8 motion mask.
    blobs : numpy.ndarray
        Blob table (empty without flow).
    vehicles : numpy.ndarray or None
        Live tracks; None for a dropped frame.
    finished : list of TrackHistory
        Vehicles whose tracks ended at this frame.

    """

    frame: Frame
    verdict: StampVerdict
    flow: np.ndarray | None = None
    mask: np.ndarray | None = None
    blobs: np.ndarray = field(default_factory=empty_blobs)
    vehicles: np.ndarray | None = None
    finished: list = field(default_factory=list)

    @property
    def dropped(self) -> bool:
        """
        Tell whether the frame was dropped for its stamp.

        Returns
        -------
        bool
            True for duplicate, backward and invalid stamps.

        """
        return self.verdict not in _USED


class MotionPipeline:
    """
    Flow, blobs and tracking of a frame sequence, in one call per frame.

    Parameters
    ----------
    params : mapping, optional
        Pipeline parameters (any subset of :data:`vspeed_ros.core.pipeline.params.PARAMS`).
    mapping : object, optional
        The calibration's ``image_to_road`` mapping; None for image space.

    """

    def __init__(self, params: Mapping[str, Any] | None = None, mapping: Any = None) -> None:
        self.params = _params(params)
        self.flow = FlowStep(self.params)
        self.blobs = BlobStep(self.params, mapping)
        self.tracking = TrackingStep(self.params, mapping)
        self._flow_stamp = float('nan')

    def process(self, frame: Frame) -> PipelineResult:
        """
        Run one frame through every step.

        Parameters
        ----------
        frame : Frame
            The next frame of the sequence.

        Returns
        -------
        PipelineResult
            Flow, mask, blobs, live vehicles and the vehicles that ended.

        """
        verdict = self.tracking.timebase.peek(frame.stamp)
        if verdict not in _USED:
            self.tracking.process(empty_blobs(), frame.stamp, frame.index)
            return PipelineResult(frame, verdict)
        if verdict is StampVerdict.RESET:
            self.flow.reset()
            self.blobs.reset()
        flow = self.flow.process(frame.image)
        # The flow spans the previous used frame to this one: dt = their stamps' difference.
        dt, self._flow_stamp = frame.stamp - self._flow_stamp, frame.stamp
        mask, blobs = ((None, empty_blobs()) if flow is None
                       else self.blobs.process(flow, dt, frame.image))
        vehicles = self.tracking.process(blobs, frame.stamp, frame.index)
        return PipelineResult(frame, verdict, flow, mask, blobs, vehicles,
                              self.tracking.pop_finished())

    def finish(self) -> list[TrackHistory]:
        """
        End every track at the end of the input.

        Returns
        -------
        list of TrackHistory
            The vehicles still live.

        """
        return self.tracking.finish()

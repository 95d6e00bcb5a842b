"""
speed_node: blobs (+ image_raw, camera_info) -> vehicles, markers, overlay, diagnostics, report.

Each ``blobs`` table is tracked by the core
(:class:`vspeed_ros.core.pipeline.frame_pipeline.TrackingStep`: stamp checks, Kalman
tracking on the road through the calibration, speed over the well-measured
span) at its ``header.stamp``. Published per frame, with the header of the
image: ``vehicles`` (PointCloud2, one point per live track, fields of
:data:`vspeed_ros.core.formats.tables.VEHICLE_DTYPE`), ``markers`` (RViz boxes,
trajectories and speed labels) and ``overlay`` (the image_raw frame of the
same stamp with boxes, ids, speeds and trajectories; drawn only while
subscribed). Each finished vehicle is logged in one line and the report (the
JSON of DESIGN.md, plus CSV) is rewritten with it; on shutdown every live
track is ended and written too.

Frame indices (the report's ``frame``) count the messages of
``frame_index.topic`` before the frame's stamp: ``image_raw`` (subscribed
all the time) or ``camera_info`` (one small message per frame with the
image's header, as intake_node and camera drivers publish). With
``camera_info`` the 2.7 MB frames of 1280x720 are not received at all while
nobody subscribes to ``overlay``: image_raw is subscribed only while
``overlay`` is, and from the moment a camera_info publisher is matched (at
the start, or a camera restarted) to its first message, so a source that
waits for its image_raw subscribers (intake_node's ``wait_for_subscribers``)
waits for this node too.
"""

from collections import OrderedDict
import math
import sys
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.core.output.report import build_report
from vspeed_ros.core.output.report_rotation import RotatingReport
from vspeed_ros.core.pipeline.frame_pipeline import TrackingStep
from vspeed_ros.core.pipeline.params import ParamSpec
from vspeed_ros.core.tracking.measure_point import road_plane_fallback
from vspeed_ros.core.tracking.tracking import TrackHistory
from vspeed_ros.ros.codec import CAMERA_ENCODINGS, cloud_to_table, numpy_to_image, \
    stamp_to_seconds, table_to_cloud, to_bgr
from vspeed_ros.ros.markers import VehicleMarkers
from vspeed_ros.ros.node_diagnostics import Diagnostics
from vspeed_ros.ros.node_links import decode_image, Fanout, stamp_key
from vspeed_ros.ros.node_main import node_main
from vspeed_ros.ros.node_params import CoreParameters, declare_specs
from vspeed_ros.ros.node_qos import qos_from_values, subscribe_input, subscription_events, \
    table_qos
from vspeed_ros.ros.node_specs import core_specs, DIAGNOSTICS_SPECS, INPUT_SPECS, QOS_SPECS

#: Choices of ``frame_index.topic``.
FRAME_INDEX_TOPICS = ('image_raw', 'camera_info')
#: Seconds between checks of whether image_raw must be subscribed (camera_info numbering).
IMAGE_CHECK_PERIOD_S = 0.1

#: speed_node's own parameters (all fixed at start).
SPEED_NODE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('calibration_path', '',
              'Calibration YAML (DESIGN.md format) mapping the image to the road; empty: '
              'track in image space (pixels, px/s).', read_only=True),
    ParamSpec('report.path', '',
              'JSON report rewritten on each finished vehicle and on shutdown; empty: no '
              'report file.', read_only=True),
    ParamSpec('report.overwrite', False,
              'Replace report files (JSON, CSV) that exist and were not written by this '
              'node; false: refuse to start.', read_only=True),
    ParamSpec('report.csv', True,
              'Also write the per-vehicle CSV beside the JSON (same name, .csv).',
              read_only=True),
    ParamSpec('report.max_vehicles', 200,
              'Vehicles per report JSON: when report.json holds this many it is renamed '
              'report-0001.json (then -0002...) and a new report.json starts, so memory '
              'and rewrite time stay bounded on long runs; the CSV is appended, all '
              'vehicles in one file.', min=1, max=1000000, read_only=True),
    ParamSpec('report.source', '',
              'The "source" recorded in the report; empty: the blobs topic name.',
              read_only=True),
    ParamSpec('frame_index.topic', 'image_raw',
              'The topic whose messages number the frames (the frame indices of the '
              'report): image_raw, subscribed all the time, or camera_info (one per frame '
              'with the header of the image, as intake_node publishes), with image_raw then '
              'subscribed only while overlay is (and from the match of a camera_info '
              'publisher to its first message).',
              choices=FRAME_INDEX_TOPICS, read_only=True),
    ParamSpec('overlay.buffer', 30,
              'image_raw frames kept to match the overlay to blobs by stamp.',
              min=1, max=1000, read_only=True),
    ParamSpec('markers.trajectory_points', 200,
              'Longest trajectory strip per vehicle in markers.', min=2, max=100000,
              read_only=True),
    ParamSpec('road_frame_id', '',
              "frame_id of vehicles and markers (the road frame); empty: the image's.",
              read_only=True),
)
LOCAL_SPECS = SPEED_NODE_SPECS + INPUT_SPECS + QOS_SPECS + DIAGNOSTICS_SPECS
CORE_SPECS = core_specs(('tracking', 'speed'))
ALL_SPECS = CORE_SPECS + LOCAL_SPECS
DESCRIPTION = ("Track the blobs of each frame on the road and measure every vehicle's "
               'speed: publishes vehicles (PointCloud2), markers (MarkerArray), overlay '
               '(bgr8) and /diagnostics, and writes the per-vehicle report (JSON + CSV).')
# Frame indices remembered per image stamp (for the report's "frame").
_INDEX_MEMORY = 10_000


class SpeedNode(Node):
    """
    Vehicles and their speeds from per-frame blob tables.

    Parameters
    ----------
    node_name : str
        Name of the node.
    subscribe : bool
        Subscribe to ``blobs`` and ``image_raw`` (or ``camera_info``, see
        ``frame_index.topic``); the ``pipeline`` passes False and calls
        :meth:`process_blobs` and :meth:`remember_image`.
    **kwargs
        Passed to :class:`rclpy.node.Node`.

    Raises
    ------
    ValueError
        When a parameter or the calibration file is invalid.

    """

    def __init__(self, node_name: str = 'speed_node', *, subscribe: bool = True,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        local = declare_specs(self, LOCAL_SPECS)
        self.local = local
        self.calibration = None
        if local['calibration_path']:
            try:
                self.calibration = load_calibration(local['calibration_path'])
            except ValueError as err:
                raise ValueError(f'parameter calibration_path: {err}') from err
        self.frames = 0
        self._last_index = -1
        self._first_stamp: float | None = None
        self._last_stamp: float | None = None
        self._stamp_drops: dict[str, int] = {}
        # The report files: refused now if they cannot be written or would replace a
        # file this node did not create; rotated every report.max_vehicles vehicles.
        self.reports = RotatingReport(
            local['report.path'] or None, local['report.max_vehicles'], self._build_report,
            csv=local['report.csv'], overwrite=local['report.overwrite'],
            what='parameter report.path', overwrite_hint='report.overwrite:=true',
            on_error=lambda message: self.get_logger().error(message))
        self.step: TrackingStep | None = None
        self.parameters = CoreParameters(self, CORE_SPECS, self._configure)
        qos = qos_from_values(local)
        tables = table_qos(local)
        self.diagnostics = Diagnostics(self, local['diagnostics.period_s'], self._extra)
        self.markers = VehicleMarkers(local['markers.trajectory_points'],
                                      kmh=self.calibration is not None)
        self.vehicles_out = Fanout(self.create_publisher(PointCloud2, 'vehicles', tables))
        self.markers_out = Fanout(self.create_publisher(MarkerArray, 'markers', tables))
        self.overlay_out = Fanout(self.create_publisher(Image, 'overlay', qos))
        self._images: OrderedDict[int, np.ndarray] = OrderedDict()
        self._indices: OrderedDict[int, int] = OrderedDict()
        self._image_count = 0
        self.source = local['report.source'] or self.resolve_topic_name('blobs')
        # Overlays whose image had not arrived yet: stamp -> (vehicles, blobs, header).
        self._pending: OrderedDict[int, tuple[np.ndarray, np.ndarray, Any]] = OrderedDict()
        self._qos = qos
        #: The image_raw subscription (None while it is not needed, camera_info numbering).
        self.image_sub = None
        #: The camera_info subscription numbering the frames (None: image_raw numbers them).
        self.info_sub = None
        self._numbers_on_info = local['frame_index.topic'] == 'camera_info'
        # Whether image_raw is held for a newly matched camera_info publisher until
        # its first message.
        self._hold_images = False
        if subscribe:
            # Indices first: an executor serves ready subscriptions in creation order.
            drops = self.diagnostics.drops
            if self._numbers_on_info:
                events = subscription_events(self, 'camera_info', drops)
                events.matched = self._on_info_matched
                self.info_sub = self.create_subscription(
                    CameraInfo, 'camera_info', self.on_camera_info, qos, event_callbacks=events)
                # The steady clock: with use_sim_time the node clock waits for /clock.
                self.create_timer(IMAGE_CHECK_PERIOD_S, self._update_image_subscription,
                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
            else:
                self.image_sub = subscribe_input(self, Image, 'image_raw', self.on_image, qos,
                                                 drops)
            subscribe_input(self, PointCloud2, 'blobs', self.on_blobs, tables, drops)

    # -- parameters and report ------------------------------------------------------

    def _configure(self, values: dict[str, Any]) -> None:
        """
        Build the tracking step for a validated parameter set.

        On an update the running tracks are ended and reported first (the
        new step starts with no tracks).

        Parameters
        ----------
        values : dict
            Every core parameter.

        """
        mapping = None if self.calibration is None else self.calibration.mapping
        if self.calibration is not None:
            values, warning = road_plane_fallback(values, self.calibration.camera is not None)
            if warning is not None:
                self.get_logger().warning(warning)
        step = TrackingStep(values, mapping)
        if self.step is not None:
            self._report(self.step.finish())
        self.step = step

    def _extra(self) -> dict[str, Any]:
        """Return speed_node's own diagnostics values."""
        tracker = None if self.step is None else self.step.tracker
        live = 0 if tracker is None else len(tracker.live_histories)
        stitched = 0 if tracker is None else tracker.n_stitched
        return {'live_tracks': live, 'vehicles_reported': self.vehicles_total,
                'tracks_stitched': stitched}

    def _report(self, finished: list[TrackHistory]) -> list[str]:
        """
        Record finished vehicles, rewrite the report files and log one line each.

        Parameters
        ----------
        finished : list of TrackHistory
            Vehicles whose tracks ended.

        Returns
        -------
        list of str
            The vehicle lines. They are logged here while the context is
            valid; after a signal has shut it down they are returned unlogged
            (the rosout publisher would fail), for :meth:`destroy_node` to log
            once the node is gone.

        """
        lines = []
        if not finished:
            return lines
        for history in finished:
            entry = self.step.vehicle_entry(history)
            self.reports.add(entry)
            lines.append(vehicle_line(entry, self.step.units))
        if self.reports.vehicles:  # (a rotation has just written an empty part)
            self.reports.write()
        if self.context.ok():
            for line in lines:
                self.get_logger().info(line)
            return []
        return lines

    @property
    def vehicles_done(self) -> list[dict[str, Any]]:
        """Vehicles of the current report part (at most ``report.max_vehicles``)."""
        return self.reports.vehicles

    @property
    def vehicles_total(self) -> int:
        """Vehicles reported since the start, over every report part."""
        return self.reports.total

    @property
    def parts_written(self) -> int:
        """Report parts closed so far (``report-0001.json``...)."""
        return self.reports.parts_written

    def report(self) -> dict[str, Any]:
        """
        Return the report of the vehicles of the current part.

        Returns
        -------
        dict
            The DESIGN.md report (see :func:`vspeed_ros.core.output.report.build_report`).

        """
        return self.reports.report()

    def _build_report(self, vehicles: list[dict[str, Any]]) -> dict[str, Any]:
        """
        Return the report of some vehicles, with this run's source, frames and stamps.

        Parameters
        ----------
        vehicles : list of dict
            Report entries (a report part).

        Returns
        -------
        dict
            The DESIGN.md report (see :func:`vspeed_ros.core.output.report.build_report`).

        """
        fps = None
        if self._first_stamp is not None and self._last_stamp > self._first_stamp \
                and self.frames > 1:
            # Mean frame rate of stamp time over the frames tracked.
            fps = (self.frames - 1) / (self._last_stamp - self._first_stamp)
        calibration = None
        if self.calibration is not None:
            calibration = {'mode': self.calibration.mode,
                           'reprojection_error_px': (
                               math.nan if self.calibration.reprojection_error_px is None
                               else self.calibration.reprojection_error_px)}
        stamps = None if self.step is None else vars(self.step.timebase.counts)
        return build_report(self.source, fps, self._last_index + 1, calibration,
                            vehicles, units=self.step.units, stamps=stamps)

    def write_report(self) -> None:
        """Rewrite the JSON report of the current part and append new rows to the CSV."""
        self.reports.write()

    def destroy_node(self) -> None:
        """
        End every live track, write the report, then destroy the node.

        After SIGINT/SIGTERM the context is already shut down: the vehicle
        lines are then logged after the node is destroyed, when its logger
        no longer publishes on ``/rosout`` (console only, no error).
        """
        lines = []
        if self.step is not None:
            lines = self._report(self.step.finish())
            self.write_report()
        logger = self.get_logger()
        super().destroy_node()
        for line in lines:
            logger.info(line)

    # -- frames --------------------------------------------------------------------

    def _images_needed(self) -> bool:
        """
        Tell whether image_raw must be subscribed while camera_info numbers the frames.

        Returns
        -------
        bool
            True while ``overlay`` is wanted, and from the moment a new
            camera_info publisher is matched (the node's start, a camera
            restarted) until a camera_info message comes: the source may be
            waiting for its image_raw subscribers before its first frame.

        """
        return self._hold_images or self.overlay_out.wanted()

    def _update_image_subscription(self) -> None:
        """Subscribe to image_raw, or unsubscribe, as :meth:`_images_needed` says."""
        needed = self._images_needed()
        if needed and self.image_sub is None:
            self.image_sub = subscribe_input(self, Image, 'image_raw', self.on_image,
                                             self._qos, self.diagnostics.drops)
        elif not needed and self.image_sub is not None:
            self.destroy_subscription(self.image_sub)
            self.image_sub = None
            self._images.clear()
            self._pending.clear()

    def _on_info_matched(self, event: Any) -> None:
        """
        Hold image_raw for a newly matched camera_info publisher (matched event).

        Parameters
        ----------
        event : rclpy matched status
            ``total_count_change`` > 0 when a publisher was matched (since the last
            event, even if another one left meanwhile).

        """
        if event.total_count_change > 0:
            self._hold_images = True
            self._update_image_subscription()

    def on_camera_info(self, msg: CameraInfo) -> None:
        """
        Count a frame by its ``camera_info`` message (``frame_index.topic: camera_info``).

        Parameters
        ----------
        msg : sensor_msgs.msg.CameraInfo
            The frame's camera_info (only its header is read).

        """
        self._hold_images = False
        self.remember_image(None, msg.header)

    def on_image(self, msg: Image) -> None:
        """
        Remember an ``image_raw`` frame: its pixels for the overlay, and its index.

        The index only when image_raw numbers the frames (``frame_index.topic``).

        Parameters
        ----------
        msg : sensor_msgs.msg.Image
            The frame.

        """
        image = None
        if self.overlay_out.wanted():
            image = decode_image(msg, self.diagnostics.drops, cause='overlay_image',
                                 max_pixels=self.local['max_pixels'], encodings=CAMERA_ENCODINGS)
            image = None if image is None else to_bgr(image, msg.encoding)
        if self._numbers_on_info:
            if image is not None:
                self._keep_image(image, stamp_key(msg.header.stamp))
            return
        self.remember_image(image, msg.header)

    def remember_image(self, image: np.ndarray | None, header: Any,
                       index: int | None = None) -> None:
        """
        Record the index of an image (by stamp) and keep it for the overlay.

        Parameters
        ----------
        image : numpy.ndarray or None
            BGR or mono uint8 frame, or None when no overlay is drawn.
        header : std_msgs.msg.Header
            Its header.
        index : int, optional
            Its frame index; by default the count of images seen.

        """
        key = stamp_key(header.stamp)
        self._indices[key] = self._image_count if index is None else index
        self._image_count += 1
        while len(self._indices) > _INDEX_MEMORY:
            self._indices.popitem(last=False)
        if image is not None:
            self._keep_image(image, key)

    def _keep_image(self, image: np.ndarray, key: int) -> None:
        """
        Keep a frame for the overlay, and draw the overlay waiting for it.

        Parameters
        ----------
        image : numpy.ndarray
            BGR or mono uint8 frame.
        key : int
            Its stamp (:func:`stamp_key`).

        """
        self._images[key] = image
        while len(self._images) > self.local['overlay.buffer']:
            self._images.popitem(last=False)
        pending = self._pending.pop(key, None)
        if pending is not None:
            self._publish_overlay(image, *pending)

    def _publish_overlay(self, image: np.ndarray, vehicles: np.ndarray, blobs: np.ndarray,
                         header: Any) -> None:
        """
        Draw the tracks on a frame and publish it on ``overlay``.

        Parameters
        ----------
        image : numpy.ndarray
            The frame (BGR or mono uint8).
        vehicles : numpy.ndarray
            Its vehicle table.
        blobs : numpy.ndarray
            Its blob table.
        header : std_msgs.msg.Header
            Its header.

        """
        try:
            overlay = self.step.draw(image, vehicles, blobs)
        except ValueError as err:
            self.diagnostics.drops.drop('overlay_image', str(err))
            return
        self.overlay_out.publish(lambda: numpy_to_image(overlay, 'bgr8', header), overlay,
                                 header)

    def on_blobs(self, msg: PointCloud2) -> None:
        """
        Decode a ``blobs`` table and process it.

        Parameters
        ----------
        msg : sensor_msgs.msg.PointCloud2
            The frame's blobs.

        """
        try:
            blobs = cloud_to_table(msg, BLOB_DTYPE)
        except ValueError as err:
            self.diagnostics.drops.drop('blobs', str(err))
            return
        self.process_blobs(blobs, msg.header)

    def process_blobs(self, blobs: np.ndarray, header: Any, index: int | None = None) -> None:
        """
        Track one frame and publish its vehicles, markers and overlay.

        Parameters
        ----------
        blobs : numpy.ndarray
            The frame's blob table (:data:`BLOB_DTYPE`).
        header : std_msgs.msg.Header
            Header of the frame's image.
        index : int, optional
            The frame's index in its input; by default the index of the
            image_raw frame of the same stamp, else the next one.

        """
        key = stamp_key(header.stamp)
        if index is None:
            index = self._indices.get(key, self._last_index + 1)
        stamp = stamp_to_seconds(header.stamp)
        vehicles = self.step.process(blobs, stamp, index)
        if vehicles is None:
            verdict = self.step.last_verdict.value
            self.diagnostics.drops.drop(f'stamp_{verdict}', f'stamp {stamp:.6f} s is {verdict}')
            return
        self.frames += 1
        self._last_index = max(self._last_index, index)
        if self._first_stamp is None:
            self._first_stamp = stamp
        self._last_stamp = stamp
        out_header = header
        if self.local['road_frame_id']:
            out_header = Header(stamp=header.stamp, frame_id=self.local['road_frame_id'])
        self.vehicles_out.publish(lambda: table_to_cloud(vehicles, out_header), vehicles,
                                  header, index)
        if self.markers_out.wanted():
            self.markers_out.publish(self.markers.build(vehicles, out_header))
        if self.overlay_out.wanted():
            image = self._images.get(key)
            if image is not None:
                self._publish_overlay(image, vehicles, blobs, header)
            else:
                # The image of this stamp is still on its way: draw when it comes.
                self._pending[key] = (vehicles, blobs, header)
                while len(self._pending) > self.local['overlay.buffer']:
                    self._pending.popitem(last=False)
        self._report(self.step.pop_finished())
        self.diagnostics.frame_done(header.stamp)


def vehicle_line(entry: dict[str, Any], units: str) -> str:
    """
    Return the one log line of a finished vehicle.

    Parameters
    ----------
    entry : dict
        Its report entry.
    units : str
        ``'m'`` or ``'px'``.

    Returns
    -------
    str
        Id, speed with its 95 % interval, heading, distance, duration and frames.

    """
    def num(value: Any, spec: str) -> str:
        return '-' if value is None else format(value, spec)

    interval = entry.get('speed_interval_mps') or (None, None)
    within = f'95 % {num(interval[0], ".2f")}-{num(interval[1], ".2f")}'
    if units == 'm':
        speed = (f'{num(entry["speed_kmh"], ".1f")} km/h ({num(entry["speed_mps"], ".2f")} m/s, '
                 f'{within} m/s)')
        distance = f'{num(entry["distance_m"], ".1f")} m'
    else:
        speed = f'{num(entry["speed_mps"], ".1f")} px/s ({within} px/s)'
        distance = f'{num(entry["distance_m"], ".1f")} px'
    return (f'vehicle {entry["id"]}: {speed}, heading {num(entry["heading_deg"], ".1f")} deg, '
            f'{distance} in {num(entry["duration_s"], ".2f")} s, frames '
            f'{entry["first_frame"]}-{entry["last_frame"]}')


#: The program: run speed_node until Ctrl-C (exit status 0, or 1 for a bad parameter or file).
main = node_main(SpeedNode, 'speed_node', DESCRIPTION, ALL_SPECS)


if __name__ == '__main__':
    sys.exit(main())
